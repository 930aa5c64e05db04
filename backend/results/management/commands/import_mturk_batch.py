"""python manage.py import_mturk_batch batch.csv --study SLUG

Reads a legacy MTurk batch-results CSV into a study so it can be re-analysed. Expected columns are
documented in backend/results/mturk.py and in the README (Results section)."""
from pathlib import Path

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError

from backend.results.importing import ImportRefused, import_batch
from backend.results.mturk import parse_batch
from backend.studies.models import Study


class Command(BaseCommand):
    help = "Import a legacy Amazon MTurk batch-results CSV (Input.* / Answer.* columns) into a study."

    def add_arguments(self, parser):
        parser.add_argument("csv", help="the batch results file downloaded from the MTurk requester site")
        parser.add_argument("--study", required=True, help="slug of the study to import into")
        parser.add_argument("--create-study", action="store_true",
                            help="create the study when it does not exist (needs --owner; title from --title)")
        parser.add_argument("--owner", help="username of the new study's owner")
        parser.add_argument("--title", help="title of a new study")
        parser.add_argument("--item-column", default="Input.item_id", help="column holding the item id")
        parser.add_argument("--ranking-column", default="Answer.ranking",
                            help="column holding the comma list of 1-based display positions, best first")
        parser.add_argument("--system-prefix", default="Input.system_",
                            help="prefix of the columns naming the system shown at position k (…1 … …N)")
        parser.add_argument("--no-create", action="store_true",
                            help="refuse rows whose item, system or candidate does not exist yet")
        parser.add_argument("--skip-bad-rows", action="store_true",
                            help="import the good rows and list the bad ones (default: refuse the whole file)")

    def handle(self, *args, **o):
        path = Path(o["csv"])
        if not path.exists():
            raise CommandError(f"{path}: no such file")
        study = Study.objects.filter(slug=o["study"]).first()
        if study is None:
            if not o["create_study"]:
                raise CommandError(f"no study with slug {o['study']!r} (use --create-study --owner USER to make one)")
            owner = get_user_model().objects.filter(username=o["owner"] or "").first()
            if owner is None:
                raise CommandError("--create-study needs --owner with an existing username")
            study = Study.objects.create(slug=o["study"], title=o["title"] or f"Imported MTurk batch {path.name}",
                                         owner=owner, provider=Study.Provider.MTURK_LEGACY, status=Study.Status.CLOSED)
            self.stdout.write(f"created study {study.slug}")
        parsed = parse_batch(path.read_bytes(), item_column=o["item_column"], ranking_column=o["ranking_column"],
                             system_prefix=o["system_prefix"])
        if parsed.file_errors:
            raise CommandError(f"{path.name} cannot be imported: " + "; ".join(parsed.file_errors))
        try:
            report = import_batch(study, parsed, source=path.name, create_missing=not o["no_create"],
                                  skip_bad_rows=o["skip_bad_rows"])
        except ImportRefused as exc:
            for e in exc.errors:
                self.stderr.write(e)
            raise CommandError(f"{len(exc.errors)} problem(s); nothing was imported "
                               "(fix the rows, or pass --skip-bad-rows to import the others)")
        for e in report.skipped_rows:
            self.stderr.write(f"skipped {e}")
        self.stdout.write(self.style.SUCCESS(
            f"imported {report.tasks_created} rankings into {study.slug} ({report.accepted} accepted, "
            f"{report.rejected} rejected on MTurk, {report.partial} partial lists); {report.already_imported} already "
            f"imported; created {report.items_created} items, {report.systems_created} systems, "
            f"{report.candidates_created} candidates, {report.raters_created} raters; "
            f"{len(report.skipped_rows)} rows skipped"))
