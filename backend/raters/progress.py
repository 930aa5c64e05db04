"""Live numbers of a study for the researcher's progress page and its JSON endpoint (read-only queries)."""
from django.db.models import Count, Q

from backend.raters import answers
from backend.raters.models import Assignment, Task
from backend.studies.models import Item, Study
from backend.studies.ordering import natural_key

T = Task.Status


def study_progress(study: Study) -> dict:
    """Assignments by outcome, task outcomes, and per-item coverage (accepted ratings vs ratings wanted)."""
    by_status = dict(Assignment.objects.filter(study=study).values_list("status").annotate(n=Count("id")))
    assignments = {s.value: by_status.get(s.value, 0) for s in Assignment.Status}
    assignments["started"] = sum(by_status.values())

    tasks = Task.objects.filter(assignment__study=study)
    task_counts = dict(tasks.values_list("status").annotate(n=Count("id")))
    by_purpose = {(p, st): n for p, st, n in tasks.values_list("purpose", "status").annotate(n=Count("id"))}
    rating = Q(tasks__purpose=Task.Purpose.RATING)
    # Coverage is about the items rated for the results: gold (quiz) items and attention checks are not.
    items = Item.objects.regular().filter(study=study, is_gold=False).annotate(
        accepted=Count("tasks", filter=rating & Q(tasks__status=T.ACCEPTED)),
        too_fast=Count("tasks", filter=rating & Q(tasks__status=T.REJECTED_TOO_FAST)),
        pending=Count("tasks", filter=rating & Q(tasks__status=T.PENDING)),
        abandoned=Count("tasks", filter=rating & Q(tasks__status=T.ABANDONED)),
        rejected=Count("tasks", filter=rating & Q(tasks__status=T.REJECTED_BY_RESEARCHER)),
    )
    items = sorted(items, key=lambda i: natural_key(i.external_id))  # synth_2 before synth_10
    wanted = study.ratings_per_item
    rows, done = [], 0
    for i in items:
        covered = min(i.accepted, wanted)
        done += covered
        rows.append({
            "item_id": i.external_id, "accepted": i.accepted, "wanted": wanted, "in_progress": i.pending,
            "too_fast": i.too_fast, "abandoned": i.abandoned, "rejected_by_researcher": i.rejected,
            "coverage": round(covered / wanted, 4) if wanted else 1.0,
        })
    total = len(rows) * wanted
    return {
        "study": study.slug,
        "status": study.status,
        "assignments": assignments,
        # Accepted ratings only; passed attention checks and qualification answers are counted apart, so
        # "Accepted" here matches the accepted ratings above (before the per-item cap).
        "tasks": {
            "accepted": by_purpose.get((Task.Purpose.RATING, T.ACCEPTED), 0),
            "attention_passed": by_purpose.get((Task.Purpose.ATTENTION, T.ACCEPTED), 0),
            "qualification": sum(n for (purpose, _), n in by_purpose.items() if purpose == Task.Purpose.QUIZ),
            "rejected_too_fast": task_counts.get(T.REJECTED_TOO_FAST, 0),
            "failed_attention_check": task_counts.get(T.FAILED_ATTENTION, 0),
            "rejected_by_researcher": task_counts.get(T.REJECTED_BY_RESEARCHER, 0),
            "abandoned": task_counts.get(T.ABANDONED, 0),
            "pending": task_counts.get(T.PENDING, 0),
        },
        "ratings": {"done": done, "wanted": total, "fraction": round(done / total, 4) if total else 0.0},
        "items_complete": sum(1 for r in rows if r["accepted"] >= wanted),
        # A choice study's accepted answers in words, per question (backend/raters/answers.py).
        "answers": answers.tally(study, tasks.filter(purpose=Task.Purpose.RATING, status=T.ACCEPTED)
                                 .only("answer", "ranking")),
        "items": rows,
    }
