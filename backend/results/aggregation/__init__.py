"""Pure aggregation of accepted rankings (NumPy, SciPy, choix; no Django).

Input is a `RankingData`: rankings as an int array (m, L) of system indices best-first (-1 padded for
partial lists), with rater and item indices per ranking. Each module is small and tested on its own:

- counts         rank histogram, mean rank, Borda, pairwise win rates (vectorised over distinct rankings)
- plackett_luce  PL worths (choix.ilsr_rankings) and a batched, weighted, warm-started I-LSR for resamples
- bootstrap      two-way cluster bootstrap over raters and items (never over pairs)
- significance   Friedman over items, Nemenyi CD, Wilcoxon signed-rank with Holm
- agreement      Kendall's W, leave-one-out rater agreement, time per task, position bias
- metrics        Kendall τ between human and automatic-metric orderings
- summary        analyse(): everything in one JSON-ready dict
- simulate       rankings from a known PL model
- pairwise       Bradley–Terry with ties (Davidson) for the pairwise protocol
- best_of_n      Plackett–Luce top-1 and the all good / all bad shares for best of N
- criteria       worths compared across questions and across studies (τ_b, ρ with intervals)
- preferences    the (chosen, rejected) pairs each protocol's answer implies
- resampling     the cluster bootstrap for weighted rows of any protocol
"""
from .data import PAD, RankingData
from .summary import analyse, clean

__all__ = ["PAD", "RankingData", "analyse", "clean"]
