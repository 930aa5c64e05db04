"""A victim study owned by one researcher with real work in it, an outsider researcher, and a fingerprint of
everything the study apps store (to assert that a refused request changed nothing)."""
import hashlib
from dataclasses import dataclass

from django.apps import apps

from backend.raters.models import Task
from backend.results.simulated import build_simulated_study
from backend.studies.forms import StudyForm
from backend.studies.models import Study
from tests.fixtures import accounts

TITLE = "Private gait study 7Q"


@dataclass
class Victim:
    owner: object
    outsider: object
    study: Study
    assignment: object
    task: object
    form_data: dict
    job: object = None


def make_victim() -> Victim:
    owner, outsider = accounts.researcher("alice"), accounts.researcher("bob")
    study = build_simulated_study(owner, slug="alice-private", n_items=4, raters_per_item=2, items_per_rater=2,
                             title=TITLE)
    task = Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING).first() or \
        Task.objects.filter(assignment__study=study).first()
    form = StudyForm(instance=study)
    data = {k: ("" if v is None else v) for k, v in form.initial.items() if k in form.fields}
    data = {k: v for k, v in data.items() if v is not False}  # an unchecked box is absent from a real POST
    from backend.generation.models import GenerationJob

    job = GenerationJob.objects.create(study=study, requested_by=owner, task_name="worker.generate",
                                       checkpoint="demo", state=GenerationJob.State.FAILED, total=1)
    return Victim(owner, outsider, study, task.assignment, task, data, job)


def fingerprint() -> str:
    """A hash of every row of the study, rater and result tables."""
    h = hashlib.sha256()
    for label in ("studies", "raters", "results", "generation"):
        for model in sorted(apps.get_app_config(label).get_models(), key=lambda m: m.__name__):
            for row in model.objects.order_by("pk").values_list():
                h.update(repr(row).encode())
    return h.hexdigest()
