"""Create the built-in systems (decoding presets) for every checkpoint the model workers hold.

`make run` calls it once its model worker answers, so the demo models appear as "TM2T beam 2", "TM2T top-k 3",
"TM2T text2motion sample" … on every study page; official checkpoints found by the workers get their own."""
import time

from django.core.management.base import BaseCommand, CommandError

from backend import broker
from backend.generation import systems


class Command(BaseCommand):
    help = "Register built-in systems for the checkpoints the model workers report."

    def add_arguments(self, parser):
        parser.add_argument("--wait", type=float, default=0, help="seconds to wait for a model worker to answer")

    def handle(self, *args, wait, **options):
        deadline = time.monotonic() + wait
        while True:
            try:
                inventories = systems.worker_checkpoints()
            except Exception as exc:
                raise CommandError(f"generation service unavailable: {exc}") from exc
            if inventories or time.monotonic() >= deadline:
                break
            time.sleep(1)
        if not inventories:
            raise CommandError(f"no batch worker is running; {broker.start_hint(broker.BATCH)}")
        made = []
        for offer in systems.offers(inventories):
            try:
                system = systems.system_for(offer)
            except ValueError as exc:
                self.stderr.write(str(exc))
                continue
            made.append(f"{system.name} [{offer.checkpoint}]")
        self.stdout.write("Built-in systems: " + (", ".join(made) or "none (no usable checkpoint)"))
