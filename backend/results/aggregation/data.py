"""The compact input every aggregation function takes: accepted rankings as integer arrays.

A ranking lists system indices best-first. Lists may be partial (a legacy import that lacks some
candidates): they are padded on the right with -1 and rank only the systems they list, so a partial list
says nothing about the systems it leaves out (it is a ranking of a subset, not a top-k list).

Ties: when several systems produced the same candidate, raters saw it once (backend/studies/duplicates.py)
and its place is shared by all of them. `ties[k, j]` is True when system rankings[k, j] shares its place with
rankings[k, j - 1]; a tie group is a run of consecutive columns. Each statistic treats ties by a stated rule
(docs/results.md, "Merged candidates"): `shared_positions` gives tied systems the best place of their group
(competition ranking, 1-2-2-4), `positions` gives them its mid-rank (1-2.5-2.5-4, the mean over the orderings
of the tie).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PAD = -1


@dataclass(frozen=True)
class RankingData:
    """m accepted rankings of (subsets of) n_systems systems.

    rankings  (m, L) int, system indices best-first, -1 padded on the right (L <= n_systems)
    raters    (m,) int, rater index of each ranking (0 .. n_raters-1)
    items     (m,) int, item index of each ranking (0 .. n_items-1)
    shown     (m, L) int or None, system index shown at each display position (-1 padded), for position bias
    seconds   (m,) float or None, time taken per task (NaN when unknown)
    ties      (m, L) bool or None, True where a system shares its place with the one listed before it
    """

    rankings: np.ndarray
    raters: np.ndarray
    items: np.ndarray
    n_systems: int
    n_raters: int = 0
    n_items: int = 0
    shown: np.ndarray | None = None
    seconds: np.ndarray | None = None
    ties: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        r = np.asarray(self.rankings, dtype=np.int64)
        if r.ndim == 1 and r.size == 0:
            r = r.reshape(0, max(self.n_systems, 1))
        if r.ndim != 2:
            raise ValueError("rankings must be a 2-d array (m, L)")
        m = r.shape[0]
        raters = np.asarray(self.raters, dtype=np.int64).reshape(-1)
        items = np.asarray(self.items, dtype=np.int64).reshape(-1)
        if raters.shape != (m,) or items.shape != (m,):
            raise ValueError(f"raters and items need one entry per ranking ({m}); got {raters.shape}, {items.shape}")
        if self.n_systems < 1:
            raise ValueError("n_systems must be at least 1")
        if r.shape[1] > self.n_systems:
            raise ValueError(f"rankings have {r.shape[1]} columns but there are only {self.n_systems} systems")
        if m and (r.min() < PAD or r.max() >= self.n_systems):
            raise ValueError("ranking entries must be system indices 0..n_systems-1 or -1 padding")
        valid = r >= 0
        # Padding only on the right: once -1 appears, the rest of the row is -1.
        if m and np.any(valid[:, 1:] & ~valid[:, :-1]):
            raise ValueError("-1 padding must come after the listed systems")
        for row in r:
            listed = row[row >= 0]
            if len(np.unique(listed)) != len(listed):
                raise ValueError(f"a ranking lists a system twice: {listed.tolist()}")
        object.__setattr__(self, "rankings", r)
        object.__setattr__(self, "raters", raters)
        object.__setattr__(self, "items", items)
        object.__setattr__(self, "n_raters", int(max(self.n_raters, raters.max() + 1 if m else 0)))
        object.__setattr__(self, "n_items", int(max(self.n_items, items.max() + 1 if m else 0)))
        if self.shown is not None:
            s = np.asarray(self.shown, dtype=np.int64)
            if s.shape[0] != m:
                raise ValueError("shown needs one row per ranking")
            object.__setattr__(self, "shown", s)
        if self.seconds is not None:
            sec = np.asarray(self.seconds, dtype=float).reshape(-1)
            if sec.shape != (m,):
                raise ValueError("seconds needs one entry per ranking")
            object.__setattr__(self, "seconds", sec)
        if self.ties is not None:
            t = np.asarray(self.ties, dtype=bool)
            if t.shape != r.shape:
                raise ValueError(f"ties needs the shape of rankings {r.shape}; got {t.shape}")
            if m and (t[:, 0].any() or (t & ~valid).any()):
                raise ValueError("a tie joins a listed system to the one listed before it (never the first column "
                                 "or padding)")
            object.__setattr__(self, "ties", t if t.any() else None)

    # ---- derived views (cached; the object is immutable) ----
    @property
    def m(self) -> int:
        return int(self.rankings.shape[0])

    @property
    def lengths(self) -> np.ndarray:
        return (self.rankings >= 0).sum(axis=1)

    @property
    def has_ties(self) -> bool:
        return self.ties is not None

    @property
    def tied_rankings(self) -> np.ndarray:
        """(m,) bool: the ranking shares a place between systems."""
        return np.zeros(self.m, dtype=bool) if self.ties is None else self.ties.any(axis=1)

    @property
    def column_ranks(self) -> tuple[np.ndarray, np.ndarray]:
        """((m, L) shared, (m, L) mid) 1-based rank of the system in each column: the first place of its tie
        group, and the mean place of the group; both are the column + 1 without ties. NaN on padding."""
        if "column_ranks" not in self._cache:
            self._cache["column_ranks"] = tie_ranks(self.rankings, self.ties)
        return self._cache["column_ranks"]

    def _by_system(self, col_values: np.ndarray) -> np.ndarray:
        pos = np.full((self.m, self.n_systems), np.nan)
        rows, cols = np.nonzero(self.rankings >= 0)
        pos[rows, self.rankings[rows, cols]] = col_values[rows, cols]
        return pos

    @property
    def positions(self) -> np.ndarray:
        """(m, n_systems) float: 1-based rank of each system in each ranking, NaN where not listed; tied systems
        get their group's mid-rank."""
        if "positions" not in self._cache:
            self._cache["positions"] = self._by_system(self.column_ranks[1])
        return self._cache["positions"]

    @property
    def shared_positions(self) -> np.ndarray:
        """As `positions`, but tied systems share the best place of their group (1, 2, 2, 4)."""
        if "shared_positions" not in self._cache:
            self._cache["shared_positions"] = self._by_system(self.column_ranks[0])
        return self._cache["shared_positions"]

    @property
    def present(self) -> np.ndarray:
        """(m, n_systems) bool: the system is listed in the ranking."""
        return ~np.isnan(self.positions)

    @property
    def appearances(self) -> np.ndarray:
        return self.present.sum(axis=0)

    @property
    def ranked_systems(self) -> np.ndarray:
        """Indices of the systems that appear in at least one ranking of length >= 2."""
        ok = self.present & (self.lengths >= 2)[:, None]
        return np.flatnonzero(ok.any(axis=0))

    def complete_mask(self, systems=None) -> np.ndarray:
        """Rankings that list every system in `systems` (default: every ranked system)."""
        systems = self.ranked_systems if systems is None else np.asarray(systems)
        if len(systems) == 0:
            return np.zeros(self.m, dtype=bool)
        return self.present[:, systems].all(axis=1)

    def subset(self, mask) -> RankingData:
        mask = np.asarray(mask)
        return RankingData(
            rankings=self.rankings[mask], raters=self.raters[mask], items=self.items[mask],
            n_systems=self.n_systems, n_raters=self.n_raters, n_items=self.n_items,
            shown=None if self.shown is None else self.shown[mask],
            seconds=None if self.seconds is None else self.seconds[mask],
            ties=None if self.ties is None else self.ties[mask],
        )

    @classmethod
    def from_lists(cls, rankings, raters=None, items=None, n_systems=None, shown=None, seconds=None) -> RankingData:
        """Build from Python lists of system indices (any lengths); a tuple or list inside a ranking is a tie
        group: [0, (1, 2), 3] ranks 0 first, 1 and 2 tied second, 3 last."""
        flat, tie_rows = [], []
        for r in rankings:
            row, tie = [], []
            for entry in r:
                group = list(entry) if isinstance(entry, (tuple, list)) else [entry]
                for g, s in enumerate(group):
                    row.append(int(s))
                    tie.append(g > 0)
            flat.append(row)
            tie_rows.append(tie)
        rankings = flat
        m = len(rankings)
        if n_systems is None:
            n_systems = 1 + max((max(r) for r in rankings if r), default=0)
        width = max((len(r) for r in rankings), default=n_systems) or 1
        arr = np.full((m, width), PAD, dtype=np.int64)
        ties = np.zeros((m, width), dtype=bool)
        for k, r in enumerate(rankings):
            arr[k, : len(r)] = r
            ties[k, : len(r)] = tie_rows[k]
        sh = None
        if shown is not None:
            sh = np.full((m, max((len(s) for s in shown), default=1)), PAD, dtype=np.int64)
            for k, s in enumerate(shown):
                sh[k, : len(s)] = s
        return cls(
            rankings=arr,
            raters=np.zeros(m, dtype=np.int64) if raters is None else raters,
            items=np.arange(m) if items is None else items,
            n_systems=int(n_systems), shown=sh, seconds=seconds, ties=ties if ties.any() else None,
        )


def tie_ranks(rankings: np.ndarray, ties: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """((m, L) shared, (m, L) mid) 1-based ranks per column: a tie group's first place, and its mean place."""
    rankings = np.asarray(rankings)
    m, L = rankings.shape
    valid = rankings >= 0
    col = np.broadcast_to(np.arange(1, L + 1, dtype=float), (m, L))
    if ties is None or not np.any(ties):
        out = np.where(valid, col, np.nan)
        return out, out.copy()
    ties = np.asarray(ties, dtype=bool) & valid
    starts = np.where(~ties, col, 0.0)
    shared = np.maximum.accumulate(starts, axis=1)
    # The group's last column: the column before the next group start (or the last listed column).
    nxt = np.concatenate([~ties[:, 1:] | ~valid[:, 1:], np.ones((m, 1), dtype=bool)], axis=1)
    ends = np.where(nxt & valid, col, np.inf)
    last = np.minimum.accumulate(ends[:, ::-1], axis=1)[:, ::-1]
    mid = (shared + last) / 2
    return np.where(valid, shared, np.nan), np.where(valid, mid, np.nan)


def tie_groups(row: np.ndarray, tie_row: np.ndarray | None) -> list[list[int]]:
    """One ranking row (-1 padded) as its groups best-first: [[0], [1, 2], [3]]."""
    groups: list[list[int]] = []
    for j, s in enumerate(row):
        if s < 0:
            break
        if groups and tie_row is not None and tie_row[j]:
            groups[-1].append(int(s))
        else:
            groups.append([int(s)])
    return groups
