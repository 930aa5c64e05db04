from django.core.management.base import BaseCommand

from backend.raters import pool
from backend.studies import access


class Command(BaseCommand):
    help = "Mark pending tasks past their expiry as abandoned, so their items return to the pool."

    def add_arguments(self, parser):
        parser.add_argument("--study", help="slug of one study (default: all studies, or all that --as may edit)")
        access.add_as_argument(parser)

    def handle(self, *args, study=None, as_user=None, **options):
        if study:
            n = pool.expire_tasks(access.command_study(study, as_user, access.EDIT))
        elif as_user:
            n = sum(pool.expire_tasks(s) for s in access.studies_for(access.command_user(as_user), access.EDIT))
        else:
            n = pool.expire_tasks(None)
        self.stdout.write(f"{n} task{'s' if n != 1 else ''} expired and returned to the pool.")
