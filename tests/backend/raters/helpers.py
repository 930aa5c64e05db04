"""A rater's moves through the test client: join a study, follow it to the next task, rank and answer. The
studies they act on come from tests/fixtures/studies.py."""
from backend.raters import clock
from backend.raters.models import Task
from backend.studies.models import System


def join(client, study, consent="agree", **params):
    """Open the study link (with provider parameters) and answer the consent form."""
    client.get(f"/r/{study.slug}/", params)
    return client.post(f"/r/{study.slug}/consent/", {"consent": consent})


def next_task(client, study) -> Task | None:
    """Follow /next/ to the current task (served with a GET); None when the assignment is over."""
    response = client.get(f"/r/{study.slug}/next/")
    url = response["Location"]
    if "/task/" not in url:
        return None
    client.get(url)
    return Task.objects.get(pk=int(url.rstrip("/").split("/")[-1]))


def gt_first(task: Task) -> str:
    """A ranking with the ground truth first and the attention distractor (if any) last."""
    kinds = {c.pk: c.system.kind for c in task.item.candidates.select_related("system")}
    order = sorted(range(len(task.shown_order)), key=lambda k: {System.Kind.GROUND_TRUTH: 0, System.Kind.ATTENTION: 2}
                   .get(kinds[task.shown_order[k]], 1))
    return ",".join(map(str, order))


def gt_last(task: Task) -> str:
    """A ranking with the attention distractor first and the ground truth last: fails a check."""
    return ",".join(reversed(gt_first(task).split(",")))


def answer(client, task: Task, ranking: str | None = None, wait: float = 25, events: str = ""):
    """Wait `wait` seconds on the server clock, then post the ranking."""
    clock.advance(wait)
    return client.post(f"/r/{task.assignment.study.slug}/task/{task.pk}/",
                       {"ranking": ranking if ranking is not None else gt_first(task), "events": events})


def answer_pairs(client, study, n: int, wait: float = 25):
    """Answer the rater's next `n` tasks of a one-question pairwise study, picking A and B in turn."""
    for k in range(n):
        task = next_task(client, study)
        clock.advance(wait)
        client.post(f"/r/{study.slug}/task/{task.pk}/", {"choice-overall": str(k % 2), "events": ""})
