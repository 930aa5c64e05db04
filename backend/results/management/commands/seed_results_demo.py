"""python manage.py seed_results_demo [--slug demo-results] — a finished study with PL-simulated rankings."""
from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand

from backend.results.demo import build_demo_study


class Command(BaseCommand):
    help = "Create a finished caption-ranking study with simulated rankings, to look at the results page."

    def add_arguments(self, parser):
        parser.add_argument("--slug", default="demo-results")
        parser.add_argument("--items", type=int, default=20)
        parser.add_argument("--raters-per-item", type=int, default=3)
        parser.add_argument("--seed", type=int, default=7)
        parser.add_argument("--owner", default="researcher")

    def handle(self, *args, **o):
        User = get_user_model()
        owner, made = User.objects.get_or_create(username=o["owner"], defaults={"is_staff": True})
        if made:
            owner.set_unusable_password()
            owner.save()
        study = build_demo_study(owner, slug=o["slug"], n_items=o["items"], raters_per_item=o["raters_per_item"],
                                 seed=o["seed"])
        self.stdout.write(self.style.SUCCESS(f"study {study.slug}: /results/{study.slug}/"))
