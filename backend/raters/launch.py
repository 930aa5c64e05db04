"""Launch: the rater side of publishing a study. prepare_launch says what stops raters from working on it
(and builds the attention checks when nothing does); publish runs the study's structure checks, then these,
and makes the study live, all in one transaction."""
from django.db import transaction
from django.utils import timezone

from backend.raters import attention
from backend.raters.pool import MAX_CHECK_RATE, check_items, gold_items, regular_items
from backend.studies import previews
from backend.studies.models import Study
from backend.studies.publishing import structure_problems


def _some(items, limit: int = 5) -> str:
    names = [i.external_id for i in items[:limit]]
    return ", ".join(names) + (f" and {len(items) - limit} more" if len(items) > limit else "")


def prepare_launch(study: Study) -> list[str]:
    """The rater engine's launch checks (empty: launchable as far as raters are concerned).

    The study's structure (candidates per item, motions, captions) is checked first by
    backend.studies.publishing.structure_problems, which publish runs before this. When nothing is wrong
    and the study asks for attention checks, builds them from the media (once).
    """
    problems: list[str] = []
    has_items = regular_items(study).exists()
    if not has_items:
        problems.append("The study has no items to rate (gold items are only quiz questions): import items first.")

    if study.requires_qualification and study.quiz_size > 0:
        golds = list(gold_items(study).prefetch_related("candidates__system"))
        if not golds:
            problems.append("The qualification quiz needs gold items (mark items as gold), or set the quiz size to 0 "
                            "to qualify raters by approval record only.")
        no_gt = [i for i in golds if attention.ground_truth(i) is None]
        if no_gt:
            problems.append(f"{len(no_gt)} gold items do not have exactly one ground-truth candidate: {_some(no_gt)}.")

    if study.attention_check_rate > MAX_CHECK_RATE:
        problems.append(f"An attention-check rate above {MAX_CHECK_RATE:.0%} leaves too little real work; use at most {MAX_CHECK_RATE}.")
    elif study.attention_check_rate > 0 and has_items and not attention.eligible_sources(study):
        problems.append("Attention checks are built from items with exactly one ground-truth candidate; there are none.")

    if study.provider == Study.Provider.PROLIFIC:
        missing = [name for name, value in (("completed", study.completion_code),
                                            ("failed attention check", study.code_failed_attention),
                                            ("no consent", study.code_no_consent)) if not value]
        if missing:
            problems.append("Prolific needs a completion code for each outcome; missing: " + ", ".join(missing) + ".")

    if not problems and study.attention_check_rate > 0 and not check_items(study).exists():
        try:
            made = attention.build_attention_checks(study)
        except (OSError, ValueError) as exc:
            return [f"Could not build attention checks from the clips: {exc}"]
        if made == 0:
            problems.append("No attention checks could be built from these items (caption ranking needs two items with "
                            "different ground-truth captions).")
    return problems


class _Refused(Exception):
    def __init__(self, problems):
        self.problems = problems


def publish(study: Study) -> list[str]:
    """Make the study live. Returns the problems that refused it (empty: it is live now)."""
    try:
        with transaction.atomic():
            study = Study.objects.select_for_update().get(pk=study.pk)
            problems = structure_problems(study) or prepare_launch(study)
            if problems:
                raise _Refused(problems)  # rolls back whatever prepare_launch built
            study.status = Study.Status.LIVE
            study.published_at = timezone.now()
            study.save(update_fields=["status", "published_at"])
    except _Refused as refused:
        return refused.problems
    previews.queue_study_previews(study)  # the launch may have added attention-check clips
    return []
