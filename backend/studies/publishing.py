"""The study's own side of publishing: its structure checks (what stops it from going live).

Going live also needs the raters' launch checks, so publishing itself lives with them
(backend.raters.launch.publish); the status moves (draft ⇄ ready by these checks, live, closed) are
backend/studies/status.py's.
"""
from django.db.models import Count, Q

from backend.studies import duplicates, protocols
from backend.studies.models import Candidate, Item, Study, System
from backend.studies.ordering import natural_key

MAX_LISTED = 10  # per kind of problem; the rest are counted


def _listed(prefix: str, names: list[str]) -> str:
    shown = ", ".join(names[:MAX_LISTED])
    more = f" and {len(names) - MAX_LISTED} more" if len(names) > MAX_LISTED else ""
    return f"{prefix}: {shown}{more}"


def structure_problems(study: Study) -> list[str]:
    """What stops a study from going live, in words a researcher can act on."""
    if not study.is_editable:
        return [f"the study is {study.get_status_display().lower()}; only draft or ready studies can be published"]
    return readiness_problems(study)


def readiness_problems(study: Study) -> list[str]:
    """What its items and settings lack to go live, whatever the status (a study is ready when this is empty)."""
    problems = []
    items = Item.objects.filter(study=study).regular().annotate(
        n_cand=Count("candidates"),
        n_text=Count("candidates", filter=~Q(candidates__text="")),
        n_motion=Count("candidates", filter=Q(candidates__motion__isnull=False)),
        n_gt=Count("candidates", filter=Q(candidates__system__kind=System.Kind.GROUND_TRUTH)),
    )
    items = sorted(items, key=lambda i: natural_key(i.external_id))
    if not items:
        return ["the study has no items yet: import motions or descriptions first"]
    n = study.candidates_per_item
    fewer = [f"{i.external_id} ({i.n_cand})" for i in items if i.n_cand < n]
    more = [f"{i.external_id} ({i.n_cand})" for i in items if i.n_cand > n]
    if fewer:
        problems.append(_listed(f"{len(fewer)} item(s) have fewer than {n} candidates", fewer))
    if more:
        problems.append(_listed(f"{len(more)} item(s) have more than the {n} candidates shown per item", more))
    if study.kind == Study.Kind.CAPTION_RANKING:
        no_motion = [i.external_id for i in items if not i.motion_id]
        if no_motion:
            problems.append(_listed(f"{len(no_motion)} item(s) have no motion to show", no_motion))
        no_text = [i.external_id for i in items if i.n_text < i.n_cand]
        if no_text:
            problems.append(_listed(f"{len(no_text)} item(s) have candidates without a caption", no_text))
    else:
        no_text = [i.external_id for i in items if not i.text.strip()]
        if no_text:
            problems.append(_listed(f"{len(no_text)} item(s) have no description", no_text))
        no_motion = [i.external_id for i in items if i.n_motion < i.n_cand]
        if no_motion:
            problems.append(_listed(f"{len(no_motion)} item(s) have candidates without a motion", no_motion))
    two_gt = [i.external_id for i in items if i.n_gt > 1]
    if two_gt:
        problems.append(_listed(f"{len(two_gt)} item(s) have more than one ground-truth candidate", two_gt))
    if not study.keep_duplicate_candidates:
        twice = duplicates.report(study)["shown_twice"]
        if twice:
            what = "caption" if study.kind == Study.Kind.CAPTION_RANKING else "motion"
            problems.append(_listed(f"{len(twice)} item(s) would show the same {what} twice (press “Merge identical "
                                    f"candidates” to show it once and credit every system, or keep them apart with "
                                    f"the setting “keep duplicate candidates”)", [str(d) for d in twice]))
    if study.ratings_per_item < 1:
        problems.append("ratings per item must be at least 1")
    problems += settings_problems(study, items)
    if study.provider == Study.Provider.PROLIFIC:
        missing = [outcome for outcome, code in (("completed", study.completion_code),
                                                 ("failed attention check", study.code_failed_attention),
                                                 ("no consent", study.code_no_consent)) if not code]
        if missing:
            problems.append("Prolific studies need a completion code per outcome; missing: " + ", ".join(missing))
    return problems


def settings_problems(study: Study, items) -> list[str]:
    """Design settings the study's items cannot meet (the rater's introduction would promise what the pool
    cannot give)."""
    problems = []
    rated = sum(1 for i in items if not i.is_gold)
    if study.items_per_assignment > rated:
        gold = len(items) - rated
        problems.append(f"each assignment is set to {study.items_per_assignment} items, but the study has only "
                        f"{rated} item(s) to rate{f' ({gold} gold item(s) are quiz questions only)' if gold else ''}, "
                        f"and a rater never rates an item twice: set “items per assignment” to at most {rated} or "
                        f"import more items")
    problems += protocol_problems(study, items)
    if study.min_seconds >= study.assignment_timeout_minutes * 60:
        problems.append(f"the minimum of {study.min_seconds} s per task is not shorter than the assignment timeout "
                        f"({study.assignment_timeout_minutes} min), so no task could be submitted in time: lower the "
                        f"minimum or raise the timeout")
    return problems


def protocol_summary(study: Study) -> str:
    """The protocol in one sentence for the publish summary and the study page."""
    text = study.get_protocol_display()
    if study.protocol == Study.Protocol.BEST_OF_N:
        text += f"; {study.shown_per_task or protocols.BEST_OF_N_MAX} candidates side by side per task"
    if study.criteria:
        text += f"; {len(study.criteria)} questions per task: " + "; ".join(f"“{c['question']}”" for c in study.criteria)
    return text


def protocol_problems(study: Study, items) -> list[str]:
    """Protocol settings the items cannot meet: best of N showing more candidates than an item has (after
    identical ones are merged), a pair of one candidate."""
    problems = []
    if study.protocol == Study.Protocol.RANKING:
        return problems
    want = protocols.PAIRWISE_SHOWN if study.protocol == Study.Protocol.PAIRWISE else (
        study.shown_per_task or protocols.BEST_OF_N_MAX)
    shown: dict = {}
    for item_id in Candidate.objects.filter(item__in=items, merged_into__isnull=True).values_list("item_id", flat=True):
        shown[item_id] = shown.get(item_id, 0) + 1
    short = [f"{i.external_id} ({shown.get(i.pk, 0)})" for i in items if shown.get(i.pk, 0) < want]
    if study.protocol == Study.Protocol.BEST_OF_N and study.shown_per_task and study.shown_per_task > study.candidates_per_item:
        problems.append(f"best of N is set to show {study.shown_per_task} candidates per task, but each item has "
                        f"{study.candidates_per_item}: set “candidates shown per task” to at most "
                        f"{study.candidates_per_item}")
    elif short:
        what = "a pair" if study.protocol == Study.Protocol.PAIRWISE else f"the {want} candidates best of N shows per task"
        problems.append(_listed(f"{len(short)} item(s) have too few distinct candidates for {what}", short))
    return problems
