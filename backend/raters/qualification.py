"""Qualification ("master" raters): a rater qualifies for a study by their approval record across studies
or by passing its quiz of gold items (the ground truth ranked first)."""
import math
from dataclasses import dataclass

from backend.raters import answers, attention
from backend.raters.models import Assignment, Qualification, Rater, Task
from backend.raters.pool import ACCEPTED, gold_items, make_task, seeded_rng
from backend.studies.models import Item, Study


@dataclass
class ApprovalRecord:
    approved: int
    rejected: int

    @property
    def rate(self) -> float:
        reviewed = self.approved + self.rejected
        return self.approved / reviewed if reviewed else 0.0

    def qualifies(self, study: Study) -> bool:
        return self.approved >= max(1, study.qualify_min_approved_tasks) and self.rate >= study.qualify_min_approval_rate


def approval_record(rater: Rater) -> ApprovalRecord:
    """Reviewed rating tasks across all studies: approved vs rejected by researchers (returns count neither way)."""
    tasks = Task.objects.filter(assignment__rater=rater, purpose=Task.Purpose.RATING)
    return ApprovalRecord(approved=tasks.filter(status=ACCEPTED, review=Assignment.Review.APPROVED).count(),
                          rejected=tasks.filter(review=Assignment.Review.REJECTED).count())


def quiz_required_correct(n_questions: int, pass_fraction: float) -> int:
    """The fair pass rule: a question is correct when the ground truth is ranked first; a rater passes with
    at least ceil(pass_fraction × questions) correct (1.0: all of them; 2/3 of 3 questions: 2)."""
    return max(1, math.ceil(n_questions * pass_fraction - 1e-9)) if n_questions else 0


def _gt_id(item: Item) -> int | None:
    gt = attention.ground_truth(item)
    return gt.pk if gt else None


def quiz_score(assignment: Assignment) -> tuple[int, int]:
    """(correct, questions) for the answered quiz."""
    quiz = list(assignment.tasks.filter(purpose=Task.Purpose.QUIZ).select_related("item"))
    chosen = [(answers.first_choice(assignment.study, t), _gt_id(t.item)) for t in quiz]
    correct = sum(1 for c, gt in chosen if c is not None and c == gt)
    return correct, len(quiz)


def qualification_step(assignment: Assignment, study: Study, now):
    """True when qualified, False when not, or the quiz task to answer next."""
    rater = assignment.rater
    q = Qualification.objects.filter(rater=rater, study=study).first()
    if q is not None:
        return q.passed
    record = approval_record(rater)
    if record.qualifies(study):
        Qualification.objects.create(rater=rater, study=study, passed=True, via=Qualification.Via.APPROVAL_RECORD,
                                     score=record.rate)
        return True
    quiz = assignment.tasks.filter(purpose=Task.Purpose.QUIZ)
    if not quiz.exists():
        golds = [g for g in gold_items(study).prefetch_related("candidates__system") if attention.ground_truth(g)]
        if not golds or study.quiz_size == 0:
            return False
        chosen = seeded_rng(study.seed, "quiz", assignment.pk).sample(golds, min(study.quiz_size, len(golds)))
        tasks = [make_task(assignment, g, Task.Purpose.QUIZ, now) for g in chosen]
        return tasks[0]
    correct, total = quiz_score(assignment)
    passed = correct >= quiz_required_correct(total, study.quiz_pass_fraction)
    Qualification.objects.create(rater=rater, study=study, passed=passed, via=Qualification.Via.QUIZ,
                                 score=correct / total if total else 0.0)
    return passed
