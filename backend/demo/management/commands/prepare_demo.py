"""Make what the visitor demo's pages show before the first visitor asks: the corpus gallery clips (about 6 s of
the pure-NumPy corpus generator on a small box, which the first visitor of /demo/ would otherwise wait for)."""
from django.core.management.base import BaseCommand

from backend.demo.gallery import gallery


class Command(BaseCommand):
    help = "Create the demo's gallery clips (idempotent)."

    def handle(self, *args, **options):
        clips = gallery()
        self.stdout.write(f"Demo gallery: {len(clips)} corpus clips ready.")
