"""Seed the embedded install with a researcher account and a live example study that a person can rate
end to end: motions from the project's own synthetic corpus (MotionEval-Synth), captions imported from the
shipped example file through the same import path researchers use. Idempotent: running it again changes
nothing that exists."""
import csv
import io
import secrets
import zipfile
from pathlib import Path

import numpy as np
from django.conf import settings
from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError
from django.db import transaction

from backend.raters.launch import publish
from backend.studies.imports.applying import ImportProblems, import_now
from backend.studies.models import Study
from backend.studies.ordering import natural_key

EXAMPLE_CAPTIONS = Path(settings.ROOT) / "examples" / "demo_captions.csv"
EXAMPLE_SLUG = "demo-captions"  # the slug (and rater link) installations already hold


def researcher_password() -> str:
    """One password per installation, kept under var/ (in the file named demo_password, which installations
    already have) so the README's instructions stay true."""
    path = Path(settings.VAR) / "demo_password"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(secrets.token_urlsafe(9))
    return path.read_text().strip()


def example_rows() -> list[dict]:
    with open(EXAMPLE_CAPTIONS, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def motions_zip(item_ids: list[str]) -> bytes:
    """The example items' motions, regenerated from their synth seeds (item id synth_<seed>)."""
    from worker.motion.synth.clip import make_clip

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for item_id in item_ids:
            clip = make_clip(int(item_id.removeprefix("synth_")))
            npy = io.BytesIO()
            np.save(npy, clip.joints.astype(np.float32), allow_pickle=False)
            zf.writestr(f"{item_id}.npy", npy.getvalue())
    return buf.getvalue()


class Command(BaseCommand):
    help = "Create the researcher account and the live example study (idempotent)."

    def handle(self, *args, **options):
        User = get_user_model()
        password = researcher_password()
        user, created = User.objects.get_or_create(username="researcher", defaults={"is_staff": True, "is_superuser": True})
        if created:
            user.set_password(password)
            user.save()
        if not Study.objects.filter(slug=EXAMPLE_SLUG).exists():
            self.seed_study(user)
        self.stdout.write(
            f"Researcher login: researcher / {password if created or user.check_password(password) else '(changed)'}  "
            f"-> /studies/   Rater link: /r/{EXAMPLE_SLUG}/"
        )

    @transaction.atomic
    def seed_study(self, owner):
        rows = example_rows()
        item_ids = sorted({r["item_id"] for r in rows}, key=natural_key)  # synth_2 before synth_10
        study = Study.objects.create(
            slug=EXAMPLE_SLUG,
            title="Which description fits the motion? (example study)",
            kind=Study.Kind.CAPTION_RANKING,
            owner=owner,
            instructions=(
                "You will watch short animations of a stick figure. For each one, read the six descriptions "
                "and rank them from the one that describes the motion best to the one that describes it worst."
            ),
            candidates_per_item=6,
            ratings_per_item=3,
            items_per_assignment=5,
            min_seconds=20,
            attention_check_rate=0.2,
            seed=2022,
        )
        for filename, data in (("demo_motions.zip", motions_zip(item_ids)), (EXAMPLE_CAPTIONS.name, EXAMPLE_CAPTIONS.read_bytes())):
            try:
                import_now(study, filename, data)
            except ImportProblems as e:
                raise CommandError(f"example import {filename} failed: {e}") from e
        problems = publish(study)
        if problems:
            raise CommandError("example study could not be published: " + "; ".join(problems))
        self.stdout.write(f"Seeded study '{study.slug}' with {len(item_ids)} items.")
