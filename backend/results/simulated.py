"""The simulated study: a finished caption-ranking study whose rankings are drawn from a known Plackett–Luce
model, to try the results page (`manage.py seed_simulated_study`) and for screenshots. It ships in the product
because that command builds it at run time; the tests build their finished studies with it too (not a copy in
tests/fixtures), so what they check is what a researcher sees."""
from __future__ import annotations

from datetime import timedelta

import numpy as np
from django.db import transaction
from django.utils import timezone

from backend.raters.models import Assignment, Rater, Task
from backend.studies.models import Candidate, Item, Study, System

from .models import MetricScore

SIMULATED_SYSTEMS = [
    ("Ground truth", System.Kind.GROUND_TRUTH, 1.0),
    ("TM2T beam 4", System.Kind.BUILTIN, 0.6),
    ("TM2T top-k 3", System.Kind.BUILTIN, 0.2),
    ("TM2T greedy", System.Kind.BUILTIN, -0.1),
    ("Seq2Seq (imported)", System.Kind.IMPORTED, -0.6),
    ("Language2Pose (imported)", System.Kind.IMPORTED, -1.1),
]
ACTIONS = ["walks forward and waves", "jumps twice", "turns left and sits down", "kicks with the right leg",
           "runs in a circle", "bows", "climbs stairs", "throws a ball", "crouches and stands up", "dances"]


@transaction.atomic
def build_simulated_study(owner, slug="demo-results", n_items=20, raters_per_item=3, items_per_rater=5, seed=7,
                          theta=None, n_systems=6, excluded=True, attention=True, metrics=True, title=None) -> Study:
    rng = np.random.default_rng(seed)
    items_per_rater = max(1, min(items_per_rater, n_items))
    specs = SIMULATED_SYSTEMS[:n_systems]
    theta = np.array([t for _, _, t in specs] if theta is None else theta, dtype=float)
    _remove_previous(slug)
    study = Study.objects.create(slug=slug, title=title or "Caption ranking (simulated)", owner=owner,
                                 kind=Study.Kind.CAPTION_RANKING, status=Study.Status.CLOSED,
                                 candidates_per_item=len(specs), ratings_per_item=raters_per_item,
                                 items_per_assignment=items_per_rater, seed=seed)
    systems = [System.objects.get_or_create(name=name, defaults={"kind": kind})[0] for name, kind, _ in specs]
    items, cands = [], []
    for i in range(n_items):
        item = Item.objects.create(study=study, external_id=f"M{i + 1:03d}", text=f"a person {ACTIONS[i % len(ACTIONS)]}")
        items.append(item)
        cands.append([Candidate.objects.create(item=item, system=s, text=f"{s.name}: the person {ACTIONS[(i + k) % len(ACTIONS)]}")
                      for k, s in enumerate(systems)])
    n = len(systems)
    slots = [(i, r) for i in range(n_items) for r in range(raters_per_item)]
    n_raters = int(np.ceil(len(slots) / items_per_rater))
    # Rater j takes slot r of items in blocks so that no rater sees an item twice.
    bundles = [[] for _ in range(n_raters)]
    for k, (i, r) in enumerate(sorted(slots, key=lambda s: (s[1], s[0]))):
        bundles[k // items_per_rater].append(i)
    start = timezone.now() - timedelta(days=2)
    item_theta = theta[None, :] + 0.3 * rng.standard_normal((n_items, n))
    for j, bundle in enumerate(bundles):
        rater = Rater.objects.get_or_create(provider=Study.Provider.PROLIFIC, external_id=f"{slug}-P{j + 1:03d}")[0]
        a = Assignment.objects.create(study=study, rater=rater, status=Assignment.Status.COMPLETED,
                                      review=Assignment.Review.APPROVED, completion_code="DEMO")
        t = start + timedelta(minutes=7 * j)
        for pos, i in enumerate(bundle):
            shift = int(rng.integers(n))
            order = [(k + shift) % n for k in range(n)]
            shown = [cands[i][k].id for k in order]
            noise = item_theta[i] + rng.gumbel(size=n)
            best = list(np.argsort(-noise))          # system indices best-first
            ranking = [order.index(s) for s in best]  # display indices best-first
            secs = float(rng.lognormal(np.log(45), 0.35))
            Task.objects.create(assignment=a, item=items[i], position=pos, shown_order=shown, shift=shift,
                                first_served_at=t, submitted_at=t + timedelta(seconds=secs), ranking=ranking,
                                ranked_candidates=[shown[d] for d in ranking], status=Task.Status.ACCEPTED,
                                events={"touched": True})
            t += timedelta(seconds=secs + 5)
    if excluded:
        _excluded_work(study, items, cands, n, rng, start)
    if attention:
        _attention(study, systems, rng, start)
    if metrics:
        _metrics(study, items, systems, theta, rng)
    return study


def _remove_previous(slug):
    """A re-run replaces the earlier simulated study: its tasks protect its items, so they go first."""
    old = Study.objects.filter(slug=slug).first()
    if old is not None:
        with transaction.atomic():
            Task.objects.filter(assignment__study=old).delete()
            old.delete()


def _excluded_work(study, items, cands, n, rng, start):
    plan = [("too-fast", Task.Status.REJECTED_TOO_FAST, 3), ("abandoned", Task.Status.ABANDONED, 2),
            ("rejected", Task.Status.REJECTED_BY_RESEARCHER, 2)]
    for tag, status, count in plan:
        rater = Rater.objects.get_or_create(provider=Study.Provider.PROLIFIC, external_id=f"{study.slug}-{tag}")[0]
        a = Assignment.objects.create(study=study, rater=rater, status=Assignment.Status.COMPLETED,
                                      review=Assignment.Review.REJECTED if status == Task.Status.REJECTED_BY_RESEARCHER
                                      else Assignment.Review.PENDING)
        for pos in range(count):
            i = int(rng.integers(len(items)))
            while Task.objects.filter(assignment=a, item=items[i]).exists():
                i = (i + 1) % len(items)
            shown = [c.id for c in cands[i]]
            done = status != Task.Status.ABANDONED
            ranking = list(range(n)) if done else None
            Task.objects.create(assignment=a, item=items[i], position=pos, shown_order=shown, first_served_at=start,
                                submitted_at=start + timedelta(seconds=6 if status == Task.Status.REJECTED_TOO_FAST else 50) if done else None,
                                ranking=ranking, ranked_candidates=shown if done else None, status=status,
                                status_reason={"too-fast": "submitted 6 s after the item was served (minimum 20 s)",
                                               "rejected": "straight-lined every item"}.get(tag, ""))


def _attention(study, systems, rng, start):
    distractor = System.objects.get_or_create(name="Attention distractor", defaults={"kind": System.Kind.ATTENTION})[0]
    source = study.items.order_by("id").first()
    check = Item.objects.create(study=study, external_id="CHECK-1", text=source.text, check_kind=Item.Check.FROZEN,
                                check_source=source)
    gt = Candidate.objects.create(item=check, system=systems[0], text="ground truth caption")
    bad = Candidate.objects.create(item=check, system=distractor, text="a caption of another clip")
    for k, a in enumerate(study.assignments.filter(review=Assignment.Review.APPROVED).order_by("id")):
        failed = k == 1
        shown = [bad.id, gt.id] if k % 2 else [gt.id, bad.id]
        ranked = [bad.id, gt.id] if failed else [gt.id, bad.id]
        Task.objects.create(assignment=a, item=check, purpose=Task.Purpose.ATTENTION, position=99, shown_order=shown,
                            first_served_at=start, submitted_at=start + timedelta(seconds=30),
                            ranking=[shown.index(c) for c in ranked], ranked_candidates=ranked,
                            status=Task.Status.FAILED_ATTENTION if failed else Task.Status.ACCEPTED)


def _metrics(study, items, systems, theta, rng):
    rows = []
    for item in items:
        for s, th in zip(systems, theta):
            rows.append(MetricScore(study=study, item=item, system=s, metric="BLEU-4",
                                    value=float(np.clip(0.25 + 0.08 * th + 0.08 * rng.standard_normal(), 0, 1))))
    for s, th in zip(systems, theta):
        rows.append(MetricScore(study=study, item=None, system=s, metric="FID", higher_is_better=False,
                                value=float(max(0.05, 1.5 - th + 0.3 * rng.standard_normal()))))
    MetricScore.objects.bulk_create(rows)
