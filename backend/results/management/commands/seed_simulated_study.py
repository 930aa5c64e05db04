"""python manage.py seed_simulated_study [--slug demo-results] — a finished study with PL-simulated rankings."""
from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError

from backend.results.simulated import build_simulated_study
from backend.studies import access
from backend.studies.models import Study


class Command(BaseCommand):
    help = "Create a finished caption-ranking study with simulated rankings, to look at the results page."

    def add_arguments(self, parser):
        parser.add_argument("--slug", default="demo-results")  # the slug installations already hold: a re-run replaces it
        parser.add_argument("--items", type=int, default=20)
        parser.add_argument("--raters-per-item", type=int, default=3)
        parser.add_argument("--seed", type=int, default=7)
        parser.add_argument("--owner", help="owner of the simulated study (default: the --as user, else 'researcher')")
        access.add_as_argument(parser)

    def handle(self, *args, **o):
        User = get_user_model()
        acting = access.command_user(o["as_user"])
        name = o["owner"] or (acting.username if acting else "researcher")
        if acting is not None and name != acting.username and not acting.is_superuser:
            raise CommandError(f"--as {acting.username} can only seed studies owned by {acting.username}")
        existing = Study.objects.filter(slug=o["slug"]).select_related("owner").first()
        if existing is not None and existing.owner.username != name:
            # Seeding replaces the study of that slug: never someone else's.
            raise CommandError(f"study {o['slug']!r} belongs to {existing.owner.username}, not {name}: "
                               "choose another --slug")
        owner, made = User.objects.get_or_create(username=name, defaults={"is_staff": True})
        if made:
            owner.set_unusable_password()
            owner.save()
        study = build_simulated_study(owner, slug=o["slug"], n_items=o["items"], raters_per_item=o["raters_per_item"],
                                 seed=o["seed"])
        self.stdout.write(self.style.SUCCESS(f"study {study.slug}: /results/{study.slug}/"))
