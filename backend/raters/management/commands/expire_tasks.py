from django.core.management.base import BaseCommand, CommandError

from backend.raters import engine
from backend.studies.models import Study


class Command(BaseCommand):
    help = "Mark pending tasks past their expiry as abandoned, so their items return to the pool."

    def add_arguments(self, parser):
        parser.add_argument("--study", help="slug of one study (default: all studies)")

    def handle(self, *args, study=None, **options):
        target = None
        if study:
            target = Study.objects.filter(slug=study).first()
            if target is None:
                raise CommandError(f"no study with slug {study!r}")
        n = engine.expire_tasks(target)
        self.stdout.write(f"{n} task{'s' if n != 1 else ''} expired and returned to the pool.")
