"""``python -m worker.train.evaluate --data <data set> --evaluator <name|folder> [--t2m NAME ...] [--m2t NAME ...]``

Scores text→motion and motion→text systems (registry names or checkpoint folders; TM2T models and retrieval
baselines alike) on one split with the paper's protocol, prints a table per direction and writes JSON.

Text→motion, per replication (default 20, as the official evaluation): every sample of the split draws a
caption and a crop as the official evaluation loader does (pass B; a second, independent pass A is the FID
reference); each system generates one motion per pass-B caption, embedded by the evaluator:
R-precision top-1/2/3 (batches of 32) and MM-Dist against the captions, FID against pass A, Diversity (300
pairs), and MultiModality (``--mm-texts`` random captions × 30 generations, 10 pairs). Rows added to the
systems: **ground truth** (pass B motions: the ceiling) and **shuffled text** (the same motions paired with
the captions of other samples: chance-level R-precision; FID and Diversity do not look at the text, so they
equal the ground truth's, so it is an R-precision baseline only) and, with ``--random-tokens TOKENIZER``,
**random tokens** (motions decoded from uniformly random codebook ids with the ground-truth lengths: the FID
baseline). Each number is mean ± 95% interval over the replications.

Motion→text (one pass, as the official evaluation): each sample's whole motion is captioned (beam search 2,
α 0.7, ≤ 30 positions); BLEU-1…4, ROUGE-L, CIDEr against its 3 lemmatised reference captions, BERTScore when
installed locally, and R-precision / MM-Dist of the generated captions (re-tokenised) against the motions
(motion rows, text columns). The ground-truth row uses each sample's first caption (its R-precision ceiling).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from worker.motion.dataset import MotionTextDataset, checkpoint_std, load_stats, normalise
from worker.motion.text import WordVectorizer, tokenize_batch
from worker.tm2t import checkpoints, registry
from worker.tm2t.evaluator import embed_motions, embed_token_lists

from . import caption_metrics, metrics, systems
from .loop import TrainError, cli, pick_device

T2M_KEYS = ("top1", "top2", "top3", "fid", "mm_dist", "diversity", "multimodality")
M2T_KEYS = ("Bleu_1", "Bleu_2", "Bleu_3", "Bleu_4", "ROUGE_L", "CIDEr", "BERTScore", "top1", "top2", "top3",
            "mm_dist")


# --- the evaluator and the data -------------------------------------------------------------------------------

def load_evaluator(name: str, data: Path, device):
    """(checkpoint, mean, std, word vectors, note). An official folder has no meta/: the data set's Mean and
    Std with root and contacts / 5 (the official Comp_v6 statistics) are used instead, and said so."""
    entry, root = systems.entry_for(name)
    ev = checkpoints.load(entry.path, kind="evaluator", device=device)
    note = ""
    mean, std = ev.mean, ev.std
    if mean is None:
        mean, std = load_stats(data)
        std = checkpoint_std(std)
        note = f"{ev.path} has no meta/: motions normalised with {data}/Mean.npy and Std.npy (root, contacts / 5)"
    glove = ev.path / "glove"
    if not (glove / "our_vab_data.npy").is_file():
        try:
            glove = registry.glove_dir_for(entry, root)
        except checkpoints.CheckpointError:
            glove = data / "glove"
    return ev, mean, std, WordVectorizer(glove), note


@torch.inference_mode()
def embed_item_texts(model, items, batch_size: int = 256) -> np.ndarray:
    device = next(model.parameters()).device
    out = []
    model.eval()
    for i in range(0, len(items), batch_size):
        chunk = items[i:i + batch_size]
        out.append(model.encode_text(torch.from_numpy(np.stack([it.word_embs for it in chunk])).float().to(device),
                                     torch.from_numpy(np.stack([it.pos_ohot for it in chunk])).float().to(device),
                                     torch.tensor([it.sent_len for it in chunk])).float().cpu())
    return torch.cat(out).numpy()


def caption_tokens(item) -> list[str]:
    """The caption tokens an evaluation item carries (its sos … eos tokens without the specials)."""
    return list(item.token_list[1:item.sent_len - 1])


# --- text → motion --------------------------------------------------------------------------------------------

def t2m_scores(text_emb, motion_emb, reference_emb, rng, mm_emb=None) -> dict:
    r, mm_dist = metrics.r_precision(text_emb, motion_emb, rng=rng)
    div, _ = metrics.diversity(motion_emb, rng=rng)
    out = {"top1": r[0], "top2": r[1], "top3": r[2], "mm_dist": mm_dist,
           "fid": metrics.fid(motion_emb, reference_emb), "diversity": div}
    if mm_emb is not None and len(mm_emb):
        out["multimodality"] = metrics.multimodality(mm_emb, rng=rng)
    return out


def embed_features(ev_model, feats, mean, std) -> np.ndarray:
    return embed_motions(ev_model, [normalise(f, mean, std).astype(np.float32) for f in feats])


def text_to_motion(ds, ev, mean, std, t2m_systems, args, progress, baseline=None) -> tuple[dict, dict]:
    names = ["ground truth", "shuffled text", *([baseline.name] if baseline else []), *[s.name for s in t2m_systems]]
    runs: dict[str, list[dict]] = {n: [] for n in names}
    empty = {s.name: 0 for s in t2m_systems}
    model = ev.model
    for r in progress(range(args.replications)):
        rng = np.random.default_rng([args.seed, r])
        ref = [ds.eval_item(i, rng) for i in range(len(ds))]
        items = [ds.eval_item(i, rng) for i in range(len(ds))]
        ref_emb = embed_motions(model, [it.motion[:it.m_length] for it in ref])
        gt_emb = embed_motions(model, [it.motion[:it.m_length] for it in items])
        text_emb = embed_item_texts(model, items)
        runs["ground truth"].append(t2m_scores(text_emb, gt_emb, ref_emb, rng))
        order = rng.permutation(len(items))
        shuffled = np.empty_like(text_emb)
        shuffled[order] = text_emb[np.roll(order, -1)]  # every motion gets another sample's caption
        runs["shuffled text"].append(t2m_scores(shuffled, gt_emb, ref_emb, rng))
        if baseline is not None:  # own generator: the other rows draw the same with or without it
            base_rng = np.random.default_rng([args.seed, r, 1])
            feats = baseline.motions([it.m_length for it in items], base_rng)
            runs[baseline.name].append(t2m_scores(text_emb, embed_features(model, feats, mean, std), ref_emb,
                                                  base_rng))
        tokens = [caption_tokens(it) for it in items]
        mm_idx = rng.choice(len(items), min(args.mm_texts, len(items)), replace=False) if args.mm_texts else []
        for sys_ in t2m_systems:
            feats = sys_.motions(tokens, 1, seed=int(rng.integers(2 ** 31)))
            keep = [i for i, f in enumerate(feats) if f is not None and len(f) >= model.cfg.unit_length]
            empty[sys_.name] += len(feats) - len(keep)
            emb = embed_features(model, [feats[i] for i in keep], mean, std)
            mm = None
            if len(mm_idx):
                mm_feats = sys_.motions([tokens[i] for i in mm_idx], args.mm_samples, seed=int(rng.integers(2 ** 31)))
                groups = [mm_feats[k * args.mm_samples:(k + 1) * args.mm_samples] for k in range(len(mm_idx))]
                groups = [g for g in groups if all(f is not None and len(f) >= model.cfg.unit_length for f in g)]
                if groups:
                    flat = embed_features(model, [f for g in groups for f in g], mean, std)
                    mm = flat.reshape(len(groups), args.mm_samples, -1)
            runs[sys_.name].append(t2m_scores(text_emb[keep], emb, ref_emb, rng, mm))
    table = {n: {k: metrics.mean_ci([run[k] for run in rs]) for k in T2M_KEYS if k in rs[0]}
             for n, rs in runs.items()}
    return table, {"empty_generations": empty}


# --- motion → text --------------------------------------------------------------------------------------------

def motion_to_text(ds, ev, mean, std, vec, m2t_systems, progress) -> tuple[dict, dict]:
    samples = list(ds)
    model = ev.model
    motion_emb = embed_motions(model, [normalise(s.motion[:196], mean, std).astype(np.float32) for s in samples])
    refs = [[caption_metrics.reference_string(c.tokens) for c in s.captions] for s in samples]
    rng = np.random.default_rng(0)

    def retrieval_scores(token_lists):
        text_emb = embed_token_lists(model, token_lists, vec)
        r, mm_dist = metrics.r_precision(motion_emb, text_emb, rng=np.random.default_rng(rng.integers(2 ** 31)))
        return {"top1": (r[0], 0.0), "top2": (r[1], 0.0), "top3": (r[2], 0.0), "mm_dist": (mm_dist, 0.0)}

    table = {"ground truth": retrieval_scores([s.captions[0].tokens for s in samples])}
    notes: dict = {"empty_captions": {}, "bertscore": ""}
    for sys_ in progress(m2t_systems):
        words = sys_.captions([s.motion for s in samples])
        cands = [" ".join(w) for w in words]
        scores = caption_metrics.nlg_scores(cands, refs)
        notes["empty_captions"][sys_.name] = scores.pop("empty_candidates")
        row = {k: (v, 0.0) for k, v in scores.items()}
        bert, why = caption_metrics.bert_score(cands, refs)
        if bert is not None:
            row["BERTScore"] = (bert, 0.0)
        notes["bertscore"] = why
        row.update(retrieval_scores(tokenize_batch(cands, lowercase=True)))
        table[sys_.name] = row
        notes.setdefault("examples", {})[sys_.name] = [{"name": s.name, "caption": c, "references": r[:3]}
                                                       for s, c, r in list(zip(samples, cands, refs))[:5]]
    return table, notes


# --- output ---------------------------------------------------------------------------------------------------

def format_table(title: str, table: dict, keys, ci: bool) -> str:
    present = [k for k in keys if any(k in row for row in table.values())]
    width = max(len(n) for n in table) + 2
    cells = {n: [(f"{row[k][0]:.3f}" + (f" ± {row[k][1]:.3f}" if ci else "")) if k in row else "—" for k in present]
             for n, row in table.items()}
    col = [max(len(k), *(len(c[i]) for c in cells.values())) + 2 for i, k in enumerate(present)]
    lines = [title, "system".ljust(width) + "".join(k.rjust(w) for k, w in zip(present, col))]
    lines += [n.ljust(width) + "".join(c.rjust(w) for c, w in zip(cs, col)) for n, cs in cells.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worker.train.evaluate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="data-set folder in the official HumanML3D layout")
    ap.add_argument("--evaluator", required=True, help="evaluator checkpoint: registry name or folder")
    ap.add_argument("--t2m", nargs="*", default=[], metavar="NAME", help="text→motion systems (names or folders)")
    ap.add_argument("--random-tokens", metavar="TOKENIZER",
                    help="add the FID baseline row: motions this tokenizer decodes from random codebook ids")
    ap.add_argument("--m2t", nargs="*", default=[], metavar="NAME", help="motion→text systems (names or folders)")
    ap.add_argument("--split", default="test", help="split to score (default test)")
    ap.add_argument("--replications", type=int, default=20, help="text→motion replications (official 20)")
    ap.add_argument("--mm-texts", type=int, default=100, help="captions for MultiModality (0: skip; default 100)")
    ap.add_argument("--mm-samples", type=int, default=30, help="generations per caption for MultiModality (30)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=1, help="CPU threads for torch (default 1)")
    ap.add_argument("--json", default=None, help="write the results as JSON here ('-' for standard output)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.replications < 1:
        ap.error("--replications must be at least 1")
    if args.mm_texts and args.mm_samples < metrics.MM_PAIRS:
        ap.error(f"--mm-samples must be at least {metrics.MM_PAIRS} (MultiModality uses {metrics.MM_PAIRS} pairs)")
    torch.set_num_threads(max(1, args.threads))
    device = pick_device(args.device)
    data = Path(args.data)
    ev, mean, std, vec, note = load_evaluator(args.evaluator, data, device)
    ds = MotionTextDataset(data, args.split, mean=mean, std=std, vectorizer=vec)
    if len(ds) < metrics.R_PRECISION_BATCH:
        raise TrainError(f"{data / (args.split + '.txt')}: {len(ds)} usable samples; R-precision needs at least "
                         f"{metrics.R_PRECISION_BATCH}")
    if ev.model.cfg.dim_pose != ds.dim:
        raise TrainError(f"{ev.path}: the evaluator takes {ev.model.cfg.dim_pose}-dim features, {data} has {ds.dim}")
    t2m_systems = [systems.text_to_motion(n, device) for n in args.t2m]
    m2t_systems = [systems.motion_to_text(n, device) for n in args.m2t]
    baseline = systems.RandomTokens(args.random_tokens, device) if args.random_tokens else None
    from tqdm import tqdm

    def progress(it, **kw):
        return tqdm(it, disable=args.no_progress, leave=False, dynamic_ncols=True, **kw)

    t2m_table, t2m_notes = text_to_motion(ds, ev, mean, std, t2m_systems, args,
                                          lambda it: progress(it, desc="replications", unit="rep"), baseline)
    result = {"settings": {"data": str(data), "split": args.split, "samples": len(ds), "evaluator": str(ev.path),
                           "replications": args.replications, "random_tokens": args.random_tokens, "mm_texts": args.mm_texts,
                           "mm_samples": args.mm_samples, "seed": args.seed, "note": note},
              "text_to_motion": {n: {k: {"mean": v[0], "ci95": v[1]} for k, v in row.items()}
                                 for n, row in t2m_table.items()}, **t2m_notes}
    print(format_table(f"text→motion on {data.name}/{args.split} ({len(ds)} samples, {args.replications} "
                       f"replications, mean ± 95% CI)", t2m_table, T2M_KEYS, ci=True))
    if m2t_systems:
        m2t_table, m2t_notes = motion_to_text(ds, ev, mean, std, vec, m2t_systems,
                                              lambda it: progress(it, desc="captioning", unit="system"))
        result["motion_to_text"] = {n: {k: v[0] for k, v in row.items()} for n, row in m2t_table.items()}
        result["motion_to_text_notes"] = m2t_notes
        print()
        print(format_table(f"motion→text on {data.name}/{args.split} (one pass)", m2t_table, M2T_KEYS, ci=False))
        if m2t_notes["bertscore"]:
            print(m2t_notes["bertscore"])
    if note:
        print(f"note: {note}")
    if any(t2m_notes["empty_generations"].values()):
        print("empty generations (left out): " + ", ".join(f"{k} {v}" for k, v in
                                                           t2m_notes["empty_generations"].items() if v))
    if args.json == "-":
        print(json.dumps(result, indent=2, default=float))
    elif args.json:
        Path(args.json).write_text(json.dumps(result, indent=2, default=float) + "\n", encoding="utf-8")
        print(f"results written to {args.json}")
    return 0


main = cli(main)

if __name__ == "__main__":
    sys.exit(main())
