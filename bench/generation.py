"""TM2T and T2M-GPT generation speed on this machine, paper-sized models with random weights.

    .venv/bin/python bench/generation.py            # 300 samples / captions (a few minutes on 2 cores)
    .venv/bin/python bench/generation.py --quick    # 40

Prints, from one run:
- text→motion (seq2seq + VQ decoder + features → joints), N samples: batched vs one at a time (the official
  scripts generate one text at a time), and an official-style one-at-a-time loop that re-projects the
  attention keys/values of the text at every step as the official decoder does and decodes each motion with
  the released decoder layers (nn.Upsample, then Conv1d);
- motion→text beam search (beam 2, max 30), N captions: batched vs one at a time with the key/value cache, and
  the official translator (``Translator.translate_sentence``: one clip at a time, the whole prefix re-decoded
  and every position projected to the vocabulary at each step), whose captions must equal the batched ones;
- the FLOPs of each run (counted by torch.utils.flop_counter on the batched run) next to the fp32 matrix-
  multiply rate measured here, i.e. how far each run is from this machine's limit.
- T2M-GPT text→motion (GPT sampling + VQ-VAE decoder + features → joints), N samples: batched with the
  key/value cache vs one at a time, and vs the release's own loop (one text at a time, the whole prefix run
  again for each new code), both measured on a subset and scaled to N (``--family t2mgpt`` runs this part
  alone; ``--t2mgpt-subset``);
Text→motion's batched run is timed after a warm-up on two texts: what our code builds once per set of weights
(the tokenizer decoder's tables and transformed filters, ~0.4 s) is built there, as a worker builds it on its first
request. With random weights eos is almost never the most likely token, so every motion runs to 49 tokens and every
caption to 30 positions: the longest case. Inputs are random word vectors and random token sequences
(lengths as in HumanML3D: captions of 5–22 tokens, clips of 10–49 tokens).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from worker.motion.features import features_to_joints
from worker.t2mgpt import sampling as t2mgpt_sampling
from worker.t2mgpt.gpt import GPTConfig, TextToMotionGPT
from worker.t2mgpt.vqvae import MotionVQVAE, VQVAEConfig
from worker.tm2t import decoding
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.vq import VQConfig, VQTokenizer


def matmul_rate(n: int = 2048, reps: int = 10) -> float:
    """Best-of-3 fp32 GFLOP/s of an n×n matrix product."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(reps):
            a @ b
        best = max(best, 2 * n ** 3 * reps / (time.perf_counter() - t) / 1e9)
    return best


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def flops(fn) -> float:
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


# --- text → motion ----------------------------------------------------------------------------------------

def t2m_batched(t2m, vq, mean, std, embs, lens, seed=0):
    ids = decoding.motion_tokens(t2m, embs, lens, top_k=100, seed=seed)
    feats = decoding.tokens_to_features(vq, ids, mean, std)
    return [features_to_joints(f) for f in feats]


def t2m_one_at_a_time(t2m, vq, mean, std, embs, lens, seed=0):
    out = []
    for i in range(len(lens)):
        out += t2m_batched(t2m, vq, mean, std, embs[i:i + 1, : lens[i]], lens[i:i + 1], seed + i)
    return out


@torch.no_grad()
def t2m_official_style(t2m, vq, mean, std, embs, lens, seed=0):
    """One text at a time, the official decoder step: W_k and W_v of the text are recomputed at every step."""
    dec, n = t2m.motion_decoder_step, t2m.cfg.n_codes
    out = []
    for i in range(len(lens)):
        gen = torch.Generator().manual_seed(seed + i)
        enc_seq, enc_last = t2m.text_encoder(embs[i:i + 1, : lens[i]], lens[i:i + 1])
        hidden = list(dec.z2init(enc_last).split(dec.hidden_size, -1))
        token, ids = torch.tensor([n]), []
        for _ in range(49):
            att = dec.att_layer.attend(hidden[-1], dec.att_layer.W_k(enc_seq), dec.att_layer.W_v(enc_seq), None)
            h = dec.att_linear(torch.cat([att, dec.input_emb(token)], -1))
            for j, cell in enumerate(dec.gru):
                h = hidden[j] = cell(h, hidden[j])
            logits = decoding.top_k_filter(dec.trg_word_prj(h), 100)
            if logits.argmax(-1).item() == n + 1:
                break
            probs = torch.softmax(logits, -1)
            probs[:, n:] = 0
            token = torch.multinomial(probs, 1, generator=gen)[:, 0]
            ids.append(token.item())
        out.append(features_to_joints(official_vq_decode(vq, ids, mean, std)))
    return out


@torch.no_grad()
def official_vq_decode(vq, ids, mean, std):
    """The official decode of one motion: codebook vectors through ``VQDecoderV3``'s layers as released
    (nn.Upsample, then Conv1d), de-normalised."""
    from worker.motion.dataset import denormalise

    z = vq.quantizer.get_codebook_entry(torch.tensor([ids])).permute(0, 2, 1)
    x = vq.vq_decoder.main(z).permute(0, 2, 1)[0].numpy()
    return denormalise(x, mean, std).astype(np.float32)


# --- T2M-GPT text → motion -------------------------------------------------------------------------------

def t2mgpt_batched(gpt, vq, mean, std, feats, seed=0):
    """Our way: every text in one batch, one position per step with the key/value cache, then one batched
    VQ-VAE decode (rows of different lengths decoded exactly as alone)."""
    from worker.t2mgpt.checkpoints import VQCheckpoint
    from worker.t2mgpt.pipeline import decode

    ids = t2mgpt_sampling.sample(gpt, feats, seed=seed)  # the release's sampling: whole distribution
    return [features_to_joints(f) for f in decode(VQCheckpoint(vq, mean, std, None, True), ids)]


def t2mgpt_one_at_a_time(gpt, vq, mean, std, feats, seed=0):
    out = []
    for i in range(len(feats)):
        out += t2mgpt_batched(gpt, vq, mean, std, feats[i:i + 1], seed + i)
    return out


@torch.no_grad()
def t2mgpt_official_style(gpt, vq, mean, std, feats, seed=0):
    """The release's loop (``Text2Motion_Transformer.sample(feature, True)`` then ``forward_decoder``): one
    text at a time, the whole prefix run again for every new code, a multinomial draw, stop on the end
    token."""
    from worker.motion.dataset import denormalise

    out = []
    for i in range(len(feats)):
        gen = torch.Generator().manual_seed(seed + i)
        xs = None
        for k in range(gpt.cfg.block_size):
            logits = gpt(xs, feats[i:i + 1])[:, -1]
            idx = torch.multinomial(torch.softmax(logits, -1), 1, generator=gen)
            if idx.item() == gpt.cfg.end:
                break
            xs = idx if xs is None else torch.cat([xs, idx], 1)
            if k == gpt.cfg.block_size - 1:
                xs = xs[:, :-1]
        if xs is None:
            xs = torch.ones(1, 1, dtype=torch.long)  # the release's evaluation decodes code 1 instead
        x = vq.decode(xs)[0].numpy()
        out.append(features_to_joints(denormalise(x, mean, std).astype(np.float32)))
    return out


def bench_t2mgpt(n: int, k: int, rng, rate: float) -> list:
    """T2M-GPT paper sizes (VQ-VAE 19.4M, GPT 228M parameters), random weights with the release's
    initialisation: the end token is about as likely as any code, so almost every motion runs to 50 codes
    (200 frames), the longest case. The text features are random 512-vectors standing in for CLIP's (its
    text tower is timed on its own line when the clip-anytorch tokenizer is installed)."""
    torch.manual_seed(1)
    vq = MotionVQVAE(VQVAEConfig.paper()).eval()
    with torch.no_grad():
        vq.vqvae.quantizer.codebook.normal_()
    gpt = TextToMotionGPT(GPTConfig.paper()).eval()
    mean, std = np.zeros(263, np.float32), np.ones(263, np.float32)
    feats = torch.from_numpy(rng.normal(size=(n, 512)).astype(np.float32))
    rows = []
    motions, t_batch = timed(lambda: t2mgpt_batched(gpt, vq, mean, std, feats))
    n_frames = sum(len(m) for m in motions)
    print(f"T2M-GPT text→motion: {n} samples, {n_frames} frames ({n_frames / n:.0f} per sample)")
    rows.append(("T2M-GPT batched, cached", t_batch, None, None, None))
    _, t_single = timed(lambda: t2mgpt_one_at_a_time(gpt, vq, mean, std, feats[:k]))
    rows.append((f"T2M-GPT one at a time, cached (measured on {k}, ×{n / k:g})", t_single * n / k, None, None, t_batch))
    _, t_off = timed(lambda: t2mgpt_official_style(gpt, vq, mean, std, feats[:k]))
    rows.append((f"T2M-GPT official loop, one at a time (measured on {k}, ×{n / k:g})", t_off * n / k, None, None,
                 t_batch))
    try:
        from worker.t2mgpt.text import ClipTextConfig, ClipTextEncoder, _tokenizer_module

        clip = ClipTextEncoder(ClipTextConfig()).eval()
        with torch.no_grad():
            clip.positional_embedding.normal_(0, 0.01)
            clip.text_projection.normal_(0, 0.05)
        clip.tokenizer = _tokenizer_module()
        prompts = [" ".join(["a person walks forward and turns"] * int(r)) for r in rng.integers(1, 4, size=n)]
        _, t_clip = timed(lambda: clip(prompts))
        rows.append((f"CLIP ViT-B/32 text tower, {n} prompts (random weights)", t_clip, None, None, None))
    except Exception as exc:  # noqa: BLE001 -- the tokenizer package is optional for the bench
        print(f"(CLIP text tower not timed: {exc})")
    return rows


# --- motion → text ----------------------------------------------------------------------------------------

def m2t_batched(m2t, tokens, cached=True):
    return decoding.captions(m2t, tokens, method="beam", beam_size=2, max_len=30, cached=cached)  # 512 a batch


def m2t_one_at_a_time(m2t, tokens, cached=True):
    return [decoding.captions(m2t, [t], method="beam", beam_size=2, max_len=30, cached=cached)[0] for t in tokens]


@torch.no_grad()
def m2t_official(m2t, tokens, beam: int = 2, max_len: int = 30, alpha: float = 0.7):
    """TM2T's ``Translator.translate_sentence`` as released, one clip at a time: the beams' whole prefix
    decoded again at every step, every position projected to the vocabulary and soft-maxed
    (``_model_decode``), the last position's top-k taken from the probabilities, the log taken of those; stop
    when every beam holds eos; the caller strips sos and eos."""
    from worker.tm2t.motion2text import TEXT_EOS, TEXT_SOS, pad_mask, subsequent_mask

    cfg, out = m2t.cfg, []
    for t in tokens:
        src = decoding.motion_source([t], cfg.n_codes, "cpu")
        src_mask = pad_mask(src, cfg.src_pad)
        enc = m2t.encoder(src, src_mask)

        def decode(seq, enc, src_mask=src_mask):
            return torch.softmax(m2t.trg_word_prj(m2t.decoder(seq, subsequent_mask(seq), enc, src_mask)), -1)

        p, i = decode(torch.tensor([[TEXT_SOS]]), enc)[:, -1].topk(beam)
        scores = torch.log(p).view(beam)
        gen = torch.full((beam, max_len), cfg.trg_pad, dtype=torch.long)
        gen[:, 0], gen[:, 1] = TEXT_SOS, i[0]
        enc = enc.repeat(beam, 1, 1)
        len_map = torch.arange(1, max_len + 1)[None]
        for step in range(2, max_len):
            p2, i2 = decode(gen[:, :step], enc)[:, -1].topk(beam)
            scores, idx = (torch.log(p2).view(beam, -1) + scores.view(beam, 1)).view(-1).topk(beam)
            rows, cols = idx // beam, idx % beam
            gen[:, :step] = gen[rows, :step]
            gen[:, step] = i2[rows, cols]
            eos = gen == TEXT_EOS
            seq_lens, _ = len_map.masked_fill(~eos, max_len).min(1)
            if (eos.sum(1) > 0).sum().item() == beam:
                break
        best = scores.div(seq_lens.float() ** alpha).argmax().item()
        out.append(gen[best][: seq_lens[best]].tolist()[1:-1])
    return out


def print_rows(rows, rate: float) -> None:
    print(f"\n{'run':<72} {'seconds':>8} {'× slower':>9} {'GFLOP/s':>8} {'× limit':>8}")
    for name, seconds, done, useful, base in rows:
        slower = f"{seconds / base:.1f}" if base else "1"
        gflops = f"{done / seconds / 1e9:8.0f}" if done else f"{'—':>8}"
        limit = f"{seconds / (useful / (rate * 1e9)):8.2f}" if useful else f"{'—':>8}"
        print(f"{name:<72} {seconds:8.2f} {slower:>9} {gflops} {limit}")
    print("(GFLOP/s: FLOPs the run computes per second; × limit: its time over the time the useful work, the\n"
          " batched run's FLOPs, takes at the matmul rate; — : not counted)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="40 samples/captions instead of 300")
    ap.add_argument("-n", type=int, default=None, help="samples and captions (default 300, --quick 40)")
    ap.add_argument("--family", choices=("all", "tm2t", "t2mgpt"), default="all",
                    help="which family's models to time (default both, TM2T first)")
    ap.add_argument("--t2mgpt-subset", type=int, default=None,
                    help="texts for T2M-GPT's one-at-a-time runs, scaled up to n (default n/30, at least 5)")
    ap.add_argument("--official-subset", type=int, default=None,
                    help="clips for the official-style (uncached, one at a time) caption run, scaled up to n "
                         "(default n/10, at least 10)")
    ap.add_argument("--single-subset", type=int, default=None,
                    help="samples / clips for the one-at-a-time runs with our code, scaled up to n (default n/10, "
                         "at least 10)")
    ap.add_argument("--threads", type=int, default=None,
                    help="torch threads for every run, baselines included (default torch's: one per core); on "
                         "a box busy with other work 1 thread is steadier, 2 threads can be several times slower")
    args = ap.parse_args()
    n = args.n or (40 if args.quick else 300)
    subset = args.official_subset or max(10, n // 10)
    single = min(args.single_subset or max(10, n // 10), n)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.set_grad_enabled(False)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    print(f"TM2T and T2M-GPT generation bench: n={n}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    rate = matmul_rate()
    print(f"fp32 matmul (2048², best of 3): {rate:.0f} GFLOP/s\n")

    rows = []

    def report(name, seconds, done, useful, base=None):
        """done: FLOPs this run computes; useful: FLOPs of the batched, cached run (the work itself)."""
        rows.append((name, seconds, done, useful, base))

    if args.family in ("all", "t2mgpt"):
        rows += bench_t2mgpt(n, args.t2mgpt_subset or max(5, n // 30), rng, rate)
    if args.family == "t2mgpt":  # TM2T's batched text→motion in the same run, for the comparison
        vq, t2m = VQTokenizer(VQConfig.paper()).eval(), TextToMotion(TextToMotionConfig.paper()).eval()
        mean, std = np.zeros(263, np.float32), np.ones(263, np.float32)
        lens = torch.from_numpy(rng.integers(5, 23, size=n))
        t2m_batched(t2m, vq, mean, std, torch.randn(2, 22, 300), lens[:2])  # warm-up, as above
        _, t_batch = timed(lambda: t2m_batched(t2m, vq, mean, std, torch.randn(n, 22, 300), lens))
        report("TM2T t2m batched (same run)", t_batch, None, None)
        print_rows(rows, rate)
        print(f"load average at the end: {os.getloadavg()[0]:.1f}")
        return
    vq = VQTokenizer(VQConfig.paper()).eval()
    t2m = TextToMotion(TextToMotionConfig.paper()).eval()
    m2t = MotionToText(MotionToTextConfig.paper()).eval()
    mean, std = np.zeros(263, np.float32), np.ones(263, np.float32)

    # text → motion
    lens = torch.from_numpy(rng.integers(5, 23, size=n))
    embs = torch.randn(n, 22, 300)
    # Warm-up on two texts: builds what our code makes once per set of weights (the tokenizer decoder's
    # tables and transformed filters, ~0.4 s; the step's token table), as a worker does on its first request.
    t2m_batched(t2m, vq, mean, std, embs[:2], lens[:2])
    motions, t_batch = timed(lambda: t2m_batched(t2m, vq, mean, std, embs, lens))
    n_frames = sum(len(m) for m in motions)
    f_t2m = flops(lambda: t2m_batched(t2m, vq, mean, std, embs, lens))
    _, t_single = timed(lambda: t2m_one_at_a_time(t2m, vq, mean, std, embs[:single], lens[:single]))
    t_single *= n / single
    k = max(10, n // 10)
    _, t_off = timed(lambda: t2m_official_style(t2m, vq, mean, std, embs[:k], lens[:k]))
    t_off *= n / k
    f_off = flops(lambda: t2m_official_style(t2m, vq, mean, std, embs[:k], lens[:k])) * n / k
    print(f"text→motion: {n} samples, {n_frames} frames ({n_frames / n:.0f} per sample), "
          f"{f_t2m / 1e12:.2f} TFLOP ({f_t2m / n / 1e9:.2f} GFLOP per sample)")
    report("t2m batched", t_batch, f_t2m, f_t2m)
    report(f"t2m one at a time (measured on {single}, ×{n / single:g})", t_single, f_t2m, f_t2m, t_batch)
    report(f"t2m official-style one at a time (measured on {k}, ×{n / k:g})", t_off, f_off, f_t2m, t_batch)

    # motion → text
    tokens = [rng.integers(0, 1024, size=int(m)).tolist() for m in rng.integers(10, 50, size=n)]
    caps, t_cached = timed(lambda: m2t_batched(m2t, tokens))
    f_cached = flops(lambda: m2t_batched(m2t, tokens))
    # the batched prefix re-decoding, on the official subset and scaled (at n = 300 it alone takes minutes)
    _, t_uncached = timed(lambda: m2t_batched(m2t, tokens[:subset], cached=False))
    t_uncached *= n / subset
    f_uncached = flops(lambda: m2t_batched(m2t, tokens[:subset], cached=False)) * n / subset
    _, t_cached_single = timed(lambda: m2t_one_at_a_time(m2t, tokens[:single]))
    t_cached_single *= n / single
    official_caps, t_official = timed(lambda: m2t_official(m2t, tokens[:subset]))
    t_official *= n / subset
    f_official = flops(lambda: m2t_official(m2t, tokens[:subset])) * n / subset
    if official_caps != caps[:subset]:
        raise SystemExit("the official translator and the batched beam search disagree: a bug, not a timing")
    words = sum(len(c) for c in caps)
    print(f"motion→text beam 2: {n} captions, {words / n:.0f} words each; "
          f"{f_cached / 1e12:.2f} TFLOP with the cache, {f_uncached / 1e12:.2f} TFLOP re-decoding the prefix")
    report("m2t batched, cached", t_cached, f_cached, f_cached)
    report(f"m2t batched, uncached (measured on {subset}, ×{n / subset:g})", t_uncached, f_uncached, f_cached,
           t_cached)
    report(f"m2t one at a time, cached (measured on {single}, ×{n / single:g})", t_cached_single, f_cached, f_cached,
           t_cached)
    report(f"m2t official translator, one at a time (measured on {subset}, ×{n / subset:g})", t_official,
           f_official, f_cached, t_cached)

    print_rows(rows, rate)
    t2m_limit = t_batch / (f_t2m / (rate * 1e9))
    print(f"\ntargets: t2m batched vs one at a time {t_single / t_batch:.1f}× (≥ 5), "
          f"cached vs uncached beam search {t_uncached / t_cached:.1f}× batched, "
          f"{t_official / t_cached_single:.1f}× one at a time (≥ 5), "
          f"t2m {n} samples at {t2m_limit:.1f}× the FLOP limit (≤ 3)")
    print(f"issue 23: against the official loop, motion→text {t_official / t_cached:.1f}× (≥ 30), text→motion "
          f"{t_off / t_batch:.1f}× (≥ 15); achieved {f_cached / t_cached / 1e9:.0f} / {f_t2m / t_batch / 1e9:.0f} "
          f"GFLOP/s against the {rate:.0f} GFLOP/s matmul rate ({torch.get_num_threads()} threads)")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
