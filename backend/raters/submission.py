"""Submissions: the server-side rules for one POST of a task. All of them are enforced here (the browser
only helps):

- an answer follows the study's protocol for every criterion (backend/raters/answers.py: a ranking is a
  permutation of exactly the displayed indices; a choice is a shown candidate or one of the protocol's
  verdicts), or it is refused and nothing is stored;
- a submission sooner than study.min_seconds after the task was first served (server clock, reloads do
  not reset it) is stored as rejected_too_fast, leaves the results, and its item goes back to the pool
  (the paper's rule); with study.show_submit_countdown the page shows when Submit becomes possible and an
  earlier submission is refused like a malformed ranking: nothing stored, the task kept;
- a task is counted once however often it is posted; an expired task is not counted;
- attention checks mark a rater's work; after max_failed_checks failures the assignment ends. A check is
  judged on the first criterion: a ranking fails when the distractor is ranked above the ground truth; a
  choice fails when the distractor is picked, or when the rater says the candidates are all alike ("about the
  same" in a pair, "all good" in best of N), since one of them is deliberately wrong ("both/all bad" passes);
- with require_full_playback, a submission whose events show a clip not played through is refused.
"""
import math
from dataclasses import dataclass, field

from django.db import transaction

from backend.raters import adaptive, answers, clock, lookups
from backend.raters.assignments import finish
from backend.raters.models import Assignment, Task
from backend.raters.pool import ACCEPTED, PENDING
from backend.studies.models import Study, System
from backend.studies.playback_rules import check_full_playback, clean_events  # the one parse of `events`


def clip_keys(study: Study, n: int) -> list[str]:
    """Keys of the playback events (the players' labels): "main" for the one motion, "0".."N-1" for the motion
    grid of a ranking, "A".."D" for a choice protocol's."""
    if study.kind == Study.Kind.CAPTION_RANKING:
        return ["main"]
    return [answers.label(k) if answers.is_choice(study) else str(k) for k in range(n)]


@dataclass
class Outcome:
    """What happened to a submission. kind: invalid | playback | wait | duplicate | expired (nothing stored),
    too_fast | accepted | failed_check | quiz (stored). `wait` (only with study.show_submit_countdown) carries
    the seconds left in `wait_seconds`."""

    kind: str
    problems: list[str] = field(default_factory=list)
    message: str = ""
    seconds: float | None = None
    wait_seconds: float | None = None

    @property
    def stored(self) -> bool:
        return self.kind in {"too_fast", "accepted", "failed_check", "quiz"}


def timed(task: Task) -> bool:
    """Whether the minimum time applies to the task (the qualification quiz is untimed)."""
    return task.purpose != Task.Purpose.QUIZ


def seconds_until_submit(task: Task, study: Study) -> float | None:
    """With study.show_submit_countdown, how long until a submission of this task counts (0 when it may be
    sent now); None when the page shows no countdown. A task never served (the researcher's preview) waits
    the whole minimum."""
    if not study.show_submit_countdown or not timed(task):
        return None
    if task.first_served_at is None:
        return float(study.min_seconds)
    return max(0.0, study.min_seconds - (clock.now() - task.first_served_at).total_seconds())


def _took(seconds: float) -> str:
    """Whole seconds, rounded down, so 19.6 s never reads as the 20 s it was short of."""
    n = max(0, math.floor(seconds))
    return f"{n} second{'s' if n != 1 else ''}"


def too_fast_message(seconds: float, min_seconds: int, word: str = "ranking") -> str:
    return (f"Your last {word} was not counted: you submitted it {_took(seconds)} after the task was first shown, "
            f"sooner than the {min_seconds} seconds this study requires for every task ({word}s sent within "
            f"{min_seconds} s of a task appearing are rejected automatically, as the rules said). That item went to "
            f"another rater. Please take your time with this one.")


def wait_message(seconds: float, min_seconds: int, word: str = "ranking") -> str:
    left = max(1, math.ceil(min_seconds - seconds))
    return (f"Not sent yet: you submitted {_took(seconds)} after the task was first shown, and this study needs at "
            f"least {min_seconds} seconds per task. Your {word} is kept; submit it again in {left} "
            f"second{'s' if left != 1 else ''}.")


def word(study: Study) -> str:
    """What the rater's messages call an answer: the paper's "ranking", or "answer" for a choice protocol."""
    return "answer" if answers.is_choice(study) else "ranking"


def _kinds(task: Task) -> dict[int, str]:
    return dict(task.item.candidates.values_list("id", "system__kind"))


def _distractor_loses(task: Task, ranked: list[int]) -> bool:
    kinds = _kinds(task)
    gt = [pk for pk in ranked if kinds[pk] == System.Kind.GROUND_TRUTH]
    bad = [pk for pk in ranked if kinds[pk] == System.Kind.ATTENTION]
    return not (gt and bad) or ranked.index(gt[0]) < ranked.index(bad[0])


def _check_passed(task: Task, study: Study, answer) -> bool:
    """The attention-check rule on the first criterion's answer (module docstring)."""
    if not answers.is_choice(study):
        return _distractor_loses(task, [task.shown_order[i] for i in answer])
    kinds = _kinds(task)
    shows_distractor = any(kinds.get(pk) == System.Kind.ATTENTION for pk in task.shown_order)
    if answer["verdict"] in ("same", "all_good"):
        return not shows_distractor
    return answer["verdict"] != "pick" or kinds.get(task.shown_order[answer["pick"]]) != System.Kind.ATTENTION


def submit(task: Task, data, events_raw: str | None) -> Outcome:
    """Handle one POST of a task; `data` is the submitted form (a mapping, field names in
    backend/raters/answers.py), or for a study of one ranking question its ranking text alone (scripts).
    Only the outcomes with `stored` change anything."""
    if isinstance(data, str) or data is None:
        data = {"ranking": data}
    study = task.assignment.study
    now = clock.now()
    if task.status == Task.Status.ABANDONED:
        return Outcome("expired", message="That task had expired and went to another rater; here is a new one.")
    if task.status != PENDING:
        return Outcome("duplicate")
    if task.expires_at and now >= task.expires_at:
        Task.objects.filter(pk=task.pk, status=PENDING).update(
            status=Task.Status.ABANDONED, status_reason="Not submitted before the task expired.")
        return Outcome("expired", message="That task had expired and went to another rater; here is a new one.")

    n = len(task.shown_order)
    try:
        answer = answers.parse_answer(study, data, n)
    except answers.AnswerError as exc:
        return Outcome("invalid", problems=exc.problems)
    first = answer[answers.first_key(study)]
    events = clean_events(events_raw)
    events["submitted_text"] = (data.get(answers.field_name(study, answers.first_key(study))) or "")[:200]
    if study.require_full_playback:
        problems = list(check_full_playback(events, clip_keys(study, n)))
        if problems:
            return Outcome("playback", problems=problems)

    seconds = (now - task.first_served_at).total_seconds() if task.first_served_at else 0.0
    if study.show_submit_countdown and timed(task) and seconds < study.min_seconds:
        # The rater was shown when Submit becomes possible: an early one (no JavaScript, or a script) is
        # refused and the task kept, instead of the paper's silent rejection.
        return Outcome("wait", problems=[wait_message(seconds, study.min_seconds, word(study))], seconds=seconds,
                       wait_seconds=study.min_seconds - seconds)
    # Task.ranking keeps the first criterion's ranking for every reader of rankings; a choice protocol has none.
    ranking = None if answers.is_choice(study) else first
    ranked = None if ranking is None else [task.shown_order[i] for i in ranking]
    reason, kind, message = "", "accepted", ""
    status = ACCEPTED
    if task.purpose == Task.Purpose.QUIZ:
        kind = "quiz"  # the quiz is untimed; it is scored when its last question is answered
    elif seconds < study.min_seconds:
        status, kind = Task.Status.REJECTED_TOO_FAST, "too_fast"
        reason = (f"Submitted {math.floor(seconds)} s after the task was first shown; "
                  f"the minimum is {study.min_seconds} s.")
        message = too_fast_message(seconds, study.min_seconds, word(study))
    elif task.purpose == Task.Purpose.ATTENTION and not _check_passed(task, study, first):
        status, kind = Task.Status.FAILED_ATTENTION, "failed_check"
        reason = ("A deliberately wrong candidate was chosen, or called as good as the others."
                  if answers.is_choice(study) else "A deliberately wrong candidate was ranked above the ground truth.")

    updated = lookups.update_pending(task.pk, status=status, status_reason=reason, ranking=ranking,
                                     ranked_candidates=ranked, answer=answer, submitted_at=now, events=events)
    if not updated:  # posted twice at once: the other request counted it
        return Outcome("duplicate")
    if kind == "failed_check":
        message = _after_failed_check(task.assignment, now)
    if kind == "accepted" and task.purpose == Task.Purpose.RATING and study.adaptive_allocation:
        transaction.on_commit(lambda: adaptive.refit_if_due(study))
    return Outcome(kind, message=message, seconds=seconds)


def stored_outcome(task: Task) -> Outcome:
    """What an earlier run of this same request stored, told again: the server ran the request a second time
    after its database connection dropped (backend/dbretry.py), and the first run's write had gone through."""
    seconds = task.seconds_taken
    if task.status == Task.Status.ACCEPTED:
        return Outcome("quiz" if task.purpose == Task.Purpose.QUIZ else "accepted", seconds=seconds)
    if task.status == Task.Status.REJECTED_TOO_FAST:
        study = task.assignment.study
        return Outcome("too_fast", message=too_fast_message(seconds or 0.0, study.min_seconds, word(study)),
                       seconds=seconds)
    if task.status == Task.Status.FAILED_ATTENTION and task.purpose == Task.Purpose.ATTENTION:
        return Outcome("failed_check", seconds=seconds)
    return Outcome("duplicate")


def _after_failed_check(assignment: Assignment, now) -> str:
    study = assignment.study
    failed = assignment.tasks.filter(purpose=Task.Purpose.ATTENTION, status=Task.Status.FAILED_ATTENTION).count()
    if study.max_failed_checks and failed >= study.max_failed_checks:
        # The rater's ratings leave the results and their items go back to the pool.
        assignment.tasks.filter(purpose=Task.Purpose.RATING, status=ACCEPTED).update(
            status=Task.Status.FAILED_ATTENTION, status_reason=f"The assignment failed {failed} attention checks.")
        assignment.tasks.filter(status=PENDING).update(status=Task.Status.ABANDONED, status_reason="Assignment ended.")
        finish(assignment, Assignment.Status.FAILED_ATTENTION, now)
        return ""
    what = ("a deliberately wrong candidate was chosen, or called as good as the others" if answers.is_choice(study)
            else "a deliberately wrong candidate was ranked above the right one")
    if study.max_failed_checks:
        left = study.max_failed_checks - failed
        return (f"Your last answer failed an attention check: {what}. "
                f"{left} more failed check{'s' if left != 1 else ''} will end the study.")
    return f"Your last answer failed an attention check: {what}."
