"""python manage.py export_study SLUG --out DIR [--as USERNAME] — the results page's exports, written offline."""
from pathlib import Path

from django.core.management.base import BaseCommand, CommandError

from backend.results import exports, figures, service
from backend.studies import access


class Command(BaseCommand):
    help = "Write a study's exports (rankings, summary, paper tables, snapshot, figures) to a folder."

    def add_arguments(self, parser):
        parser.add_argument("slug")
        parser.add_argument("--out", required=True, help="folder to write into (created if missing)")
        parser.add_argument("--no-figures", action="store_true", help="skip the SVG/PNG figures")
        access.add_as_argument(parser)

    def handle(self, *args, **o):
        study = access.command_study(o["slug"], o["as_user"], access.VIEW)
        out = Path(o["out"])
        out.mkdir(parents=True, exist_ok=True)
        result, sd = service.get_results(study, inline=True)
        if result.status != result.Status.DONE:
            raise CommandError(f"aggregation failed: {result.error}")
        payload = result.payload
        written = []

        def write(name, content):
            path = out / name
            if isinstance(content, bytes):
                path.write_bytes(content)
            else:
                path.write_text(content, encoding="utf-8")
            written.append(name)

        write("rankings.csv", exports.rankings_csv(study))
        write("rankings.json", exports.rankings_json(study))
        write("snapshot.json", exports.snapshot_json(study, sd.params))
        write("answers.csv", exports.answers_csv(study))
        write("answers.json", exports.answers_json(study))
        write("preferences.jsonl", exports.preferences_jsonl(study))
        if payload.get("protocol_results"):
            write("protocol_summary.json", exports.protocol_summary_json(payload))
        if payload.get("summary") and payload.get("win"):
            write("summary.csv", exports.summary_csv(payload))
            write("summary.json", exports.summary_json(payload))
            for style in ("histogram", "pairwise"):
                write(f"paper_{style}.csv", exports.paper_csv(payload, style))
                write(f"paper_{style}.tex", exports.paper_latex(payload, style))
        if not o["no_figures"]:
            for name in figures.available(payload):
                fig = figures.build(payload, name)
                write(f"{name}.svg", figures.standalone_svg(figures.to_svg(fig, name)))
                write(f"{name}.png", figures.to_png(fig))
        for m in payload.get("messages", []):
            self.stdout.write(f"note: {m['text']}")
        self.stdout.write(self.style.SUCCESS(f"wrote {len(written)} files to {out}: {', '.join(written)}"))
