"""Which candidates a pairwise or best-of-N task shows (backend/raters/pool.py): every candidate equally often,
in every screen position equally often, A/B swapped across raters, k distinct raters per item; checks and quiz
questions always show their ground truth (and a check its distractor)."""
from collections import Counter

import pytest
from django.test import Client

from backend.raters import attention, pool
from backend.raters.models import Assignment, Rater, Task
from backend.studies.models import Study, System
from tests.backend.raters.helpers import join, next_task
from tests.fixtures.studies import live_study

pytestmark = pytest.mark.django_db


def _balance(c: int, m: int, slots: int):
    base = list(range(100, 100 + c))
    shown = [pool.choice_window(base, m, s, ("seed", "order", 1)) for s in range(slots)]
    assert all(len(w) == m and len(set(w)) == m for w in shown)
    appear = Counter(pk for w in shown for pk in w)
    where = Counter((pk, pos) for w in shown for pos, pk in enumerate(w))
    return shown, appear, where


@pytest.mark.parametrize("c, m", [(6, 2), (5, 2), (3, 2), (6, 4), (5, 3), (4, 4), (2, 2), (7, 4)])
def test_one_block_shows_every_candidate_in_every_position_equally_often(c, m):
    slots = pool.choice_slots(c, m, 1)
    _, appear, where = _balance(c, m, slots)
    assert len(set(appear.values())) == 1 and set(appear) == set(range(100, 100 + c))
    assert len(set(where.values())) == 1 and len(where) == c * m


def test_pairs_swap_sides_and_later_blocks_pair_anew():
    shown, _, _ = _balance(6, 2, 12)
    first_lap = shown[:3]
    assert shown[3:6] == [list(reversed(w)) for w in first_lap]  # the next lap: A and B swapped
    assert {frozenset(w) for w in shown[6:12]} != {frozenset(w) for w in first_lap}  # a fresh order


def test_ranking_tasks_are_unchanged_by_protocols():
    """The ranking protocol's tasks: cyclic shifts of the base order, exactly as before protocols existed."""
    study = live_study(n_items=1, ratings_per_item=6)
    item = pool.regular_items(study).get()
    base = pool.base_order(item, study.seed)
    orders = []
    for r in range(6):
        c = Client()
        join(c, study, PROLIFIC_PID=f"rk{r}")
        orders.append(next_task(c, study).shown_order)
    assert orders == [pool.shifted(base, s) for s in range(6)]


@pytest.mark.parametrize("protocol, shown, per_item", [(Study.Protocol.PAIRWISE, None, 6), (Study.Protocol.BEST_OF_N, 3, 4)])
def test_raters_of_an_item_see_a_counterbalanced_design(protocol, shown, per_item):
    study = live_study(n_items=1, n_candidates=6 if protocol == Study.Protocol.PAIRWISE else 4, ratings_per_item=per_item,
                       items_per_assignment=1, protocol=protocol, shown_per_task=shown)
    for r in range(per_item):
        c = Client()
        join(c, study, PROLIFIC_PID=f"p{r}")
        next_task(c, study)
    m = 2 if protocol == Study.Protocol.PAIRWISE else 3
    for item in pool.regular_items(study):
        tasks = list(Task.objects.filter(item=item))
        assert len(tasks) == per_item and len({t.assignment.rater_id for t in tasks}) == per_item
        assert all(len(t.shown_order) == m for t in tasks)
        appear = Counter(pk for t in tasks for pk in t.shown_order)
        assert max(appear.values()) - min(appear.values()) <= 1 and len(appear) == item.candidates.count()
        assert sorted(t.shift for t in tasks) == list(range(per_item))


def test_checks_show_the_ground_truth_and_the_distractor():
    study = live_study(n_items=6, attention_check_rate=0.3, protocol=Study.Protocol.PAIRWISE, ratings_per_item=4)
    attention.build_attention_checks(study)
    check = pool.check_items(study).first()
    sides = []
    for r in range(4):
        rater = Rater.objects.create(provider=Study.Provider.INHOUSE, external_id=f"c{r}")
        assignment = Assignment.objects.create(study=study, rater=rater)
        task = pool.make_task(assignment, check, Task.Purpose.ATTENTION, pool.clock.now())
        kinds = [System.objects.get(candidates=pk).kind for pk in task.shown_order]
        assert sorted(kinds) == sorted([System.Kind.GROUND_TRUTH, System.Kind.ATTENTION])
        sides.append(kinds[0])
    assert Counter(sides) == {System.Kind.GROUND_TRUTH: 2, System.Kind.ATTENTION: 2}  # each side equally often


def test_quiz_questions_show_the_ground_truth():
    study = live_study(n_items=2, gold=2, requires_qualification=True, quiz_size=2, protocol=Study.Protocol.BEST_OF_N,
                       shown_per_task=3)
    c = Client()
    join(c, study)
    quiz = next_task(c, study)
    assert quiz.purpose == Task.Purpose.QUIZ and len(quiz.shown_order) == 3
    assert attention.ground_truth(quiz.item).pk in quiz.shown_order
