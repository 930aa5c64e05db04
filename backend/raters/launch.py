"""Launch: the rater side of publishing a study. prepare_launch says what stops raters from working on it
(and builds the attention checks when nothing does); publish runs the study's structure checks, then these,
and makes the study live, all in one transaction."""
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

from django.db import transaction

from backend.raters import attention
from backend.raters.pool import MAX_CHECK_RATE, check_items, gold_items, regular_items
from backend.studies import duplicates, previews, protocols, status
from backend.studies.models import Candidate, Study
from backend.studies.publishing import protocol_summary, structure_problems

# The planning estimate of a task's time (docs/platform.md, "Publish"): the rater plays the clip(s) once and spends
# this long per candidate reading or watching it and placing it; never less than the study's minimum seconds.
SECONDS_PER_CANDIDATE = 5


def _some(items, limit: int = 5) -> str:
    names = [i.external_id for i in items[:limit]]
    return ", ".join(names) + (f" and {len(items) - limit} more" if len(items) > limit else "")


def prepare_launch(study: Study) -> list[str]:
    """The rater engine's launch checks (empty: launchable as far as raters are concerned).

    The study's structure (candidates per item, motions, captions) is checked first by
    backend.studies.publishing.structure_problems, which publish runs before this. When nothing is wrong
    and the study asks for attention checks, builds them from the media (once).
    """
    problems = launch_problems(study)
    if not problems and study.attention_check_rate > 0 and not check_items(study).exists():
        try:
            made = attention.build_attention_checks(study)
        except (OSError, ValueError) as exc:
            return [f"Could not build attention checks from the clips: {exc}"]
        if made == 0:
            problems.append("No attention checks could be built from these items (caption ranking needs two items with "
                            "different ground-truth captions).")
    return problems


def launch_problems(study: Study) -> list[str]:
    """prepare_launch's checks alone: reads, builds nothing."""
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
            status.go_live(study)
    except _Refused as refused:
        return refused.problems
    previews.queue_study_previews(study)  # the launch may have added attention-check clips
    return []


@dataclass
class LaunchSummary:
    """What Publish asks the researcher to confirm: the design as the items make it, and what it takes."""

    items: int                 # items rated for the results
    gold: int                  # quiz-only items
    candidates_per_item: int
    shown_min: int             # candidates a rater sees per item, after merging identical ones
    shown_max: int
    ratings_per_item: int
    ratings_wanted: int        # items × ratings per item
    items_per_assignment: int
    checks_per_assignment: int
    quiz_questions: int        # raters qualified by their approval record skip these
    tasks_per_assignment: int  # items + attention checks (the quiz comes before)
    raters_needed: int         # ⌈ratings wanted / items per assignment⌉: recruit a few more (docs/platform.md)
    seconds_per_task: float    # the planning estimate, averaged over the items
    minutes_per_rater: float
    provider: str
    merged: list = field(default_factory=list)       # duplicates.ItemDuplicates shown once
    shown_twice: list = field(default_factory=list)  # identical candidates kept apart (or not merged yet)
    problems: list = field(default_factory=list)     # what refuses Publish now
    protocol: str = ""         # the protocol in words (publishing.protocol_summary): confirmed with the rest

    @property
    def fingerprint(self) -> str:
        """Of everything the researcher confirms: a confirm applies only to the summary that was shown."""
        doc = {k: v for k, v in asdict(self).items() if k != "problems"}
        doc["merged"] = [str(d) for d in self.merged]
        doc["shown_twice"] = [str(d) for d in self.shown_twice]
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _checks_per_assignment(study: Study) -> int:
    """As backend.raters.pool.plan will make them once the checks are built."""
    rate = min(study.attention_check_rate, MAX_CHECK_RATE)
    if rate <= 0:
        return 0
    return max(1, round(study.items_per_assignment * rate / (1 - rate)))


def _seconds_per_task(study: Study, items) -> float:
    """Mean over the items of max(minimum seconds, playback + SECONDS_PER_CANDIDATE × candidates shown);
    playback is the item's clip (caption ranking) or its longest candidate clip (motion ranking, played in sync)."""
    if not items:
        return float(study.min_seconds)
    counts: dict = {}
    longest: dict = {}
    for item_id, frames, fps in (Candidate.objects.filter(item__in=items, merged_into__isnull=True)
                                 .values_list("item_id", "motion__n_frames", "motion__fps")):
        counts[item_id] = counts.get(item_id, 0) + 1
        if frames and fps:
            longest[item_id] = max(longest.get(item_id, 0.0), frames / fps)
    total = 0.0
    for item in items:
        if study.kind == Study.Kind.CAPTION_RANKING:
            play = item.motion.duration_s if item.motion_id else 0.0
        else:
            play = longest.get(item.pk, 0.0)
        # A pair or best-of-N task shows only some of the item's candidates.
        shown = protocols.shown_per_task(study, counts.get(item.pk, 0))
        total += max(float(study.min_seconds), play + SECONDS_PER_CANDIDATE * shown)
    return total / len(items)


def launch_summary(study: Study) -> LaunchSummary:
    """The summary Publish shows before it asks for confirmation, with the problems that refuse it now."""
    rated = list(regular_items(study).select_related("motion"))
    n_gold = gold_items(study).count()
    per_item = {}
    for item_id in Candidate.objects.filter(item__in=rated, merged_into__isnull=True).values_list("item_id", flat=True):
        per_item[item_id] = per_item.get(item_id, 0) + 1
    shown = [per_item.get(i.pk, 0) for i in rated]
    checks = _checks_per_assignment(study)
    quiz = min(study.quiz_size, n_gold) if study.requires_qualification else 0
    tasks = study.items_per_assignment + checks
    per_task = _seconds_per_task(study, rated)
    wanted = len(rated) * study.ratings_per_item
    dups = duplicates.report(study)
    problems = structure_problems(study) or launch_problems(study)
    return LaunchSummary(
        items=len(rated), gold=n_gold, candidates_per_item=study.candidates_per_item,
        shown_min=min(shown, default=0), shown_max=max(shown, default=0), ratings_per_item=study.ratings_per_item,
        ratings_wanted=wanted, items_per_assignment=study.items_per_assignment, checks_per_assignment=checks,
        quiz_questions=quiz, tasks_per_assignment=tasks,
        raters_needed=math.ceil(wanted / study.items_per_assignment) if study.items_per_assignment else 0,
        seconds_per_task=round(per_task, 1), minutes_per_rater=round((tasks + quiz) * per_task / 60, 1),
        provider=study.get_provider_display(), merged=dups["merged"], shown_twice=dups["shown_twice"],
        problems=problems, protocol=protocol_summary(study))
