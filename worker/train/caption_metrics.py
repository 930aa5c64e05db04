"""Motion→text caption metrics with the official reference handling (TM2T ``final_evaluations_m2t.py``).

- Candidates: the model's words joined by spaces (lemmatised, lower-case: the vocabulary's own words).
- References: each motion's captions rebuilt from their tokens — the word part of ``word/POS``, i.e.
  lemmatised token strings, not the raw captions — forced to exactly 3 per motion (more: the first 3;
  2: the first repeated; 1: three times).
- BLEU-1…4, ROUGE-L and CIDEr are the ``pycocoevalcap`` scorers that nlg-eval wraps, called as nlg-eval calls
  them (no PTB tokenizer, so no Java; METEOR and the embedding metrics are left out as the official script
  leaves them out). Scores are corpus-level, on the 0–1 scale (CIDEr on its own 0–10 scale).
- BERTScore (official: ``bert_score.score(cands, refs, lang='en', rescale_with_baseline=True, idf=True)``,
  F1 mean) only when the ``bert-score`` package and its model are installed locally; otherwise a message
  says why it is missing. Nothing is downloaded, and a missing score is never reported as 0.
"""
from __future__ import annotations

import os

N_REFERENCES = 3
EMPTY = "<empty>"  # stands in for an empty caption: it matches no reference word, so it scores 0


def three_references(captions: list[str]) -> list[str]:
    """The official rule: exactly 3 references per motion."""
    refs = [c.strip() for c in captions if c and c.strip()]
    if not refs:
        raise ValueError("a motion needs at least one reference caption")
    if len(refs) >= N_REFERENCES:
        return refs[:N_REFERENCES]
    if len(refs) == 2:
        return refs + refs[:1]
    return refs * N_REFERENCES


def reference_string(tokens: list[str]) -> str:
    """A caption's tokens (``word/POS``) → the reference string: the words joined by spaces."""
    return " ".join(t.rsplit("/", 1)[0] for t in tokens)


def _inputs(candidates: list[str], references: list[list[str]]) -> tuple[dict, dict, int]:
    if len(candidates) != len(references):
        raise ValueError(f"{len(candidates)} candidates but {len(references)} reference lists")
    if not candidates:
        raise ValueError("no captions to score")
    gts, res, empty = {}, {}, 0
    for i, (cand, refs) in enumerate(zip(candidates, references)):
        cand = " ".join(str(cand).split())
        if not cand:
            cand, empty = EMPTY, empty + 1
        gts[i] = three_references(refs)
        res[i] = [cand]
    return gts, res, empty


def nlg_scores(candidates: list[str], references: list[list[str]]) -> dict[str, float]:
    """Corpus BLEU-1…4, ROUGE-L, CIDEr as nlg-eval's ``compute_metrics`` with METEOR omitted; also
    ``empty_candidates``, the number of empty captions (scored as matching nothing)."""
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.rouge.rouge import Rouge

    gts, res, empty = _inputs(candidates, references)
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    rouge, _ = Rouge().compute_score(gts, res)
    cider, _ = Cider().compute_score(gts, res)
    out = {f"Bleu_{n}": float(b) for n, b in enumerate(bleu, 1)}
    out.update(ROUGE_L=float(rouge), CIDEr=float(cider), empty_candidates=empty)
    return out


def bert_score(candidates: list[str], references: list[list[str]]) -> tuple[float | None, str]:
    """(F1 mean, "") as the official call computes it, or (None, why it could not be computed)."""
    try:
        import bert_score as bs
    except ImportError:
        return None, ("BERTScore not computed: the bert-score package is not installed (pin bert-score==0.3.13 "
                      "and put its roberta-large model in the local Hugging Face cache; nothing is downloaded)")
    gts, res, _ = _inputs(candidates, references)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a missing model is an error here, never a download
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    try:
        _, _, f1 = bs.score([res[i][0] for i in res], [gts[i] for i in gts], lang="en",
                            rescale_with_baseline=True, idf=True, verbose=False)
    except Exception as exc:  # noqa: BLE001 -- typically the model is not in the local cache
        return None, f"BERTScore not computed: its model is not available locally ({type(exc).__name__}: {exc})"[:300]
    return float(f1.mean()), ""
