"""python manage.py import_mturk_batch batch.csv --study SLUG [--as USERNAME]

Reads a legacy MTurk batch-results CSV into a study so it can be re-analysed. Expected columns are
documented in backend/results/mturk.py and in docs/results.md."""
from pathlib import Path

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError
from django.db import transaction

from backend.results.importing import ImportRefused, import_batch
from backend.results.mturk import parse_batch
from backend.studies import access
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
                            help="column holding the list of display positions, best first (base: see --positions)")
        parser.add_argument("--system-prefix", default="Input.system_",
                            help="prefix of the columns naming the system shown at position k (…1 … …N)")
        parser.add_argument("--no-create", action="store_true",
                            help="refuse rows whose item, system or candidate does not exist yet")
        parser.add_argument("--skip-bad-rows", action="store_true",
                            help="import the good rows and list the bad ones (default: refuse the whole file)")
        parser.add_argument("--positions", type=int, choices=[0, 1],
                            help="Answer.ranking positions are 0-based or 1-based (default: detected per file)")
        parser.add_argument("--keep-mturk-status", action="store_true",
                            help="keep MTurk's Approved/Submitted status even below the study's minimum seconds "
                                 "(default: such rows are stored as rejected too fast, as the study's rule says)")
        access.add_as_argument(parser)

    def handle(self, *args, **o):
        path = Path(o["csv"])
        if not path.exists():
            raise CommandError(f"{path}: no such file")
        parsed = parse_batch(path.read_bytes(), item_column=o["item_column"], ranking_column=o["ranking_column"],
                             system_prefix=o["system_prefix"], positions=o["positions"])
        if parsed.file_errors:
            raise CommandError(f"{path.name} cannot be imported: " + "; ".join(parsed.file_errors))
        with transaction.atomic():  # a refused import leaves no study behind either
            study = self.study(o, path)
            try:
                report = import_batch(study, parsed, source=path.name, create_missing=not o["no_create"],
                                      skip_bad_rows=o["skip_bad_rows"], keep_mturk_status=o["keep_mturk_status"])
            except ImportRefused as exc:
                for e in exc.errors:
                    self.stderr.write(e)
                raise CommandError(f"{len(exc.errors)} problem(s); nothing was imported "
                                   "(fix the rows, or pass --skip-bad-rows to import the others)") from exc
        for e in report.skipped_rows:
            self.stderr.write(f"skipped {e}")
        for e in report.too_fast:
            self.stdout.write(f"rejected too fast: {e}")
        if parsed.positions is not None:
            self.stdout.write(f"positions in {o['ranking_column']} read as {parsed.positions_reason}")
        if parsed.kept_columns:
            self.stdout.write("kept with each task (not interpreted): " + ", ".join(parsed.kept_columns))
        self.stdout.write(self.style.SUCCESS(
            f"imported {report.tasks_created} rankings into {study.slug} ({report.accepted} accepted, "
            f"{len(report.too_fast)} rejected too fast (under {study.min_seconds} s), {report.rejected} rejected on "
            f"MTurk, {report.partial} partial lists); {report.already_imported} already "
            f"imported; created {report.items_created} items, {report.systems_created} systems, "
            f"{report.candidates_created} candidates, {report.raters_created} raters; "
            f"{len(report.skipped_rows)} rows skipped"))

    def study(self, o, path):
        acting = access.command_user(o["as_user"])
        if Study.objects.filter(slug=o["study"]).exists():
            return access.command_study(o["study"], o["as_user"], access.EDIT)
        if not o["create_study"]:
            raise CommandError(f"no study with slug {o['study']!r} (use --create-study --owner USER to make one)")
        owner = get_user_model().objects.filter(username=o["owner"] or (acting.username if acting else "")).first()
        if owner is None:
            raise CommandError("--create-study needs --owner with an existing username")
        if acting is not None and owner != acting and not acting.is_superuser:
            raise CommandError(f"--as {acting.username} can only create studies owned by {acting.username}")
        study = Study.objects.create(slug=o["study"], title=o["title"] or f"Imported MTurk batch {path.name}",
                                     owner=owner, provider=Study.Provider.MTURK_LEGACY, status=Study.Status.CLOSED)
        self.stdout.write(f"created study {study.slug}")
        return study
