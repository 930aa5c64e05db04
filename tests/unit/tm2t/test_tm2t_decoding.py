"""Decoding: hand-built models with known answers, the official translator ported literally as a reference,
cached vs uncached logits, batched vs one-at-a-time, seeded sampling."""
import math

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from worker.tm2t import decoding
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.text2motion_transformer import TextToMotionTransformer, TextToMotionTransformerConfig

SOS, EOS, A, B, C, PAD = 0, 1, 2, 3, 4, 5


class _Rows:
    """State of a hand-built model: nothing but the number of rows (select keeps the bookkeeping honest)."""

    def __init__(self, n):
        self.n = n

    def select(self, rows, memory_rows=None, group=None):
        return _Rows(len(rows))


class Bigram(nn.Module):
    """The next-token distribution depends only on the token just fed: probs[prev]."""

    def __init__(self, probs):
        super().__init__()
        self.logp = nn.Parameter(torch.tensor(probs, dtype=torch.float32).clamp_min(1e-12).log(),
                                 requires_grad=False)

    def step(self, tokens, state):
        assert len(tokens) == state.n
        return self.logp[tokens]


def _table(rows):
    """rows: {prev: {token: prob}}; the rest of each row's mass is spread over the unlisted tokens."""
    out = []
    for prev in range(6):
        spec = rows.get(prev, {})
        rest = [t for t in range(6) if t not in spec]
        left = max(1.0 - sum(spec.values()), 0.0)
        out.append([spec.get(t, left / len(rest) if rest else 0.0) for t in range(6)])
    return out


# From sos, 'a' is likeliest but leads nowhere sure; 'b' is usually followed by eos.
HAND = _table({
    SOS: {A: 0.5, B: 0.4, C: 0.1, EOS: 0.0, SOS: 0.0, PAD: 0.0},
    A: {A: 0.3, B: 0.0, C: 0.4, EOS: 0.0, SOS: 0.0, PAD: 0.0},  # rest (0.3) to b
    B: {EOS: 0.9, SOS: 0.0, PAD: 0.0},
    C: {EOS: 0.6, A: 0.4},
    EOS: {EOS: 0.97},
})


def test_hand_built_greedy_and_beam_tokens():
    m = Bigram(HAND)
    greedy = decoding.sample(m, _Rows(1), 1, sos=SOS, eos=EOS, pad=PAD, max_tokens=29, greedy=True)
    assert greedy == [[A, C]]  # sos → a (0.5) → c (0.4) → eos (0.6)
    beam = decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, beam_size=2, max_len=30)
    # after 3 steps the beams are [b eos eos] (0.36·0.97) and [a c eos] (0.12): both ended;
    # log(0.349)/3^0.7 = -0.49 beats log(0.12)/4^0.7 = -0.80
    assert beam == [[B]]
    assert decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, beam_size=1, max_len=30) == greedy


def test_beam_at_max_len_picks_best_length_normalised_beam_not_beam_zero():
    # sos → a 0.55 / b 0.45; b → eos 0.7; a → a 0.8. At max_len 8 beam 0 is [b eos eos …] (summed log-prob
    # -1.156, length 3 → -1.156/3^0.7 = -0.536) and beam 1 is [a a a a a a a] (-1.937, length 8 → -0.452):
    # the official translator answers beam 1 after the loop, cut by its caller to ids[1:-1] (six a's).
    m = Bigram(_table({SOS: {A: 0.55, B: 0.45, C: 0.0, EOS: 0.0, SOS: 0.0, PAD: 0.0},
                       A: {A: 0.8, EOS: 0.0, SOS: 0.0},
                       B: {EOS: 0.7, B: 0.3, A: 0.0, C: 0.0, SOS: 0.0, PAD: 0.0},
                       EOS: {EOS: 1.0}}))
    out = decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, beam_size=2, max_len=8)
    assert out == [[A] * 6]
    ref = official_translate(lambda seq: F.softmax(m.logp[seq], -1), 2, 8, SOS, EOS, PAD)
    assert out == [ref[1:-1]]


def test_beam_without_any_eos_gives_max_len_minus_two_words():
    m = Bigram(_table({SOS: {A: 0.6, B: 0.4, EOS: 0.0}, A: {A: 0.7, B: 0.3, EOS: 0.0},
                       B: {B: 0.9, A: 0.1, EOS: 0.0}}))
    out = decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, beam_size=2, max_len=6)
    assert out == [[B, B, B, B]]  # 0.4·0.9⁴ > 0.6·0.7⁴; the caller's [1:-1] drops the sixth position
    with pytest.raises(ValueError, match="max_len"):
        decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, max_len=1)


def official_translate(probs_fn, beam_size, max_seq_len, sos, eos, pad, alpha=0.7):
    """Oracle: TM2T's ``Translator.translate_sentence`` step by step (batch 1, the whole prefix re-decoded,
    softmax probabilities, log of the top-k). The answer is chosen after the loop, whether it ended because
    every beam holds an eos or because max_seq_len was reached; it returns ids[:length] (sos … eos)."""
    gen_seq = torch.full((beam_size, max_seq_len), pad, dtype=torch.long)
    gen_seq[:, 0] = sos
    len_map = torch.arange(1, max_seq_len + 1, dtype=torch.long).unsqueeze(0)
    first_probs, first_idx = probs_fn(torch.tensor([[sos]]))[:, -1, :].topk(beam_size)
    scores = torch.log(first_probs).view(beam_size)
    gen_seq[:, 1] = first_idx[0]
    seq_lens = torch.full((beam_size,), max_seq_len)
    for step in range(2, max_seq_len):
        probs, idx = probs_fn(gen_seq[:, :step])[:, -1, :].topk(beam_size)
        cand = (torch.log(probs).view(beam_size, -1) + scores.view(beam_size, 1)).view(-1)
        scores, flat = cand.topk(beam_size)
        src, col = flat // beam_size, flat % beam_size
        gen_seq[:, :step] = gen_seq[src, :step]
        gen_seq[:, step] = idx[src, col]
        eos_locs = gen_seq == eos
        seq_lens, _ = len_map.masked_fill(~eos_locs, max_seq_len).min(1)
        if (eos_locs.sum(1) > 0).sum(0).item() == beam_size:
            break
    ans = scores.div(seq_lens.float() ** alpha).max(0)[1].item()
    return gen_seq[ans][: seq_lens[ans]].tolist()


def official_sample_greedy(logits_fn, sos, eos, max_steps=30):
    """Oracle: TM2T's ``TransformerV2.sample(..., sample=False)`` (the greedy m2t evaluation, max_steps 30):
    re-decode the prefix, stop when the argmax is eos, else append it; the caller keeps ids[1:]."""
    seq = torch.tensor([[sos]])
    for _ in range(max_steps):
        ix = F.softmax(logits_fn(seq)[:, -1, :], -1).topk(1, dim=-1)[1]
        if ix[0] == eos:
            break
        seq = torch.cat((seq, ix), dim=1)
    return seq[0].tolist()[1:]


@pytest.mark.parametrize("seed", range(12))
def test_beam_search_matches_official_translator_on_random_bigrams(seed):
    g = torch.Generator().manual_seed(seed)
    probs = torch.softmax(torch.randn(6, 6, generator=g) * 2, -1)
    probs[:, EOS] *= 0.1 + seed / 6  # vary how soon sequences end (low seeds often reach max_len)
    probs /= probs.sum(-1, keepdim=True)
    m = Bigram(probs.tolist())
    for k in (1, 2, 3):
        for max_len in (5, 12):
            ref = official_translate(lambda seq: F.softmax(m.logp[seq], -1), k, max_len, SOS, EOS, PAD)
            ours = decoding.beam_search(m, _Rows(1), 1, sos=SOS, eos=EOS, beam_size=k, max_len=max_len)
            assert ours == [ref[1:-1]]


def _tiny_m2t(eos_scale=6.0):
    """A random tiny motion2text whose eos row is scaled so that captions end at varied steps (1–9 words with
    the default; with 3, most run to max_len)."""
    torch.manual_seed(1)
    cfg = MotionToTextConfig(n_codes=16, n_words=24, d_model=32, d_inner=64, n_head=4, n_enc_layers=2,
                             n_dec_layers=2)
    m = MotionToText(cfg).eval()
    with torch.no_grad():
        m.decoder.trg_word_emb.weight[1].mul_(eos_scale)
    return m


TOKENS = [[1, 2, 3], [4, 5, 6, 7, 8, 9], [3], [10, 11], [12, 13, 14, 15, 0, 1, 2], [5, 5]]


def _full_prefix_logits(m, src):
    from worker.tm2t.motion2text import pad_mask, subsequent_mask

    def logits_fn(seq):
        memory = m.encoder(src, pad_mask(src, m.cfg.src_pad)).repeat(seq.shape[0], 1, 1)
        return m.trg_word_prj(m.decoder(seq, subsequent_mask(seq), memory, pad_mask(src, m.cfg.src_pad)))
    return logits_fn


@pytest.mark.parametrize("eos_scale", [6.0, 4.0, 3.0, 2.0])
def test_m2t_decoding_matches_official_functions_step_by_step(eos_scale):
    """Beam 2 / max_seq_len 30 (translate_sentence) and greedy / max_steps 30 (sample) on a checkpoint whose
    eos row is boosted, so decoding ends at varied steps, some clips at the length limit."""
    m = _tiny_m2t(eos_scale)
    ends = set()
    for t in TOKENS:
        logits_fn = _full_prefix_logits(m, decoding.motion_source([t], m.cfg.n_codes, "cpu"))
        with torch.no_grad():
            ref_beam = official_translate(lambda seq, f=logits_fn: F.softmax(f(seq), -1), 2, 30, 0, 1, m.cfg.trg_pad)
            ref_greedy = official_sample_greedy(logits_fn, 0, 1, max_steps=30)
        assert decoding.captions(m, [t]) == [ref_beam[1:-1]]
        assert decoding.captions(m, [t], method="greedy") == [ref_greedy]
        ends.update((len(ref_beam), len(ref_greedy)))
    assert len(ends) > 1  # decoding ends at different steps


def test_m2t_limits_are_28_beam_words_and_30_greedy_words():
    m = _tiny_m2t(0.0)  # eos never likely: every caption runs to the limit
    assert {len(c) for c in decoding.captions(m, TOKENS)} == {28}
    assert {len(c) for c in decoding.captions(m, TOKENS, method="greedy")} == {30}


def test_m2t_beam_one_equals_greedy():
    m = _tiny_m2t()
    greedy = decoding.captions(m, TOKENS, method="greedy")
    assert decoding.captions(m, TOKENS, method="beam", beam_size=1) == greedy
    assert len({len(g) for g in greedy}) > 3  # captions end at different steps


@pytest.mark.parametrize("eos_scale", [6.0, 3.0])
@pytest.mark.parametrize("method, kw", [("greedy", {}), ("beam", {"beam_size": 2}), ("beam", {"beam_size": 3})])
def test_m2t_batched_equals_one_at_a_time(method, kw, eos_scale):
    m = _tiny_m2t(eos_scale)
    batched = decoding.captions(m, TOKENS, method=method, **kw)
    alone = [decoding.captions(m, [t], method=method, **kw)[0] for t in TOKENS]
    assert batched == alone
    small_batches = decoding.captions(m, TOKENS, method=method, batch_size=2, **kw)
    assert small_batches == alone


def test_m2t_cached_equals_uncached_decoding():
    m = _tiny_m2t()
    for method in ("greedy", "beam"):
        assert (decoding.captions(m, TOKENS, method=method, cached=True)
                == decoding.captions(m, TOKENS, method=method, cached=False))


def _step_logits(model, state, tokens):
    return torch.stack([model.step(tokens[:, t], state) for t in range(tokens.shape[1])], 1)


@torch.no_grad()
def test_cached_and_uncached_logits_equal_within_1e5():
    m = _tiny_m2t()
    src = decoding.motion_source(TOKENS, m.cfg.n_codes, "cpu")
    words = torch.randint(3, 24, (len(TOKENS), 12))
    words[:, 0] = 0
    cached = _step_logits(m, m.start(src, cached=True), words)
    uncached = _step_logits(m, m.start(src, cached=False), words)
    full = m(src, words)  # teacher-forced forward, official masks
    assert (cached - uncached).abs().max() < 1e-5
    assert (cached - full).abs().max() < 1e-5

    torch.manual_seed(0)
    t2m = TextToMotionTransformer(TextToMotionTransformerConfig(n_codes=16, d_model=32, d_inner=64, n_head=4,
                                                                n_layers=2)).eval()
    embs, lens = torch.randn(3, 7, 300), torch.tensor([7, 3, 5])
    toks = torch.randint(0, 16, (3, 10))
    toks[:, 0] = 16
    cached = _step_logits(t2m, t2m.start(embs, lens, cached=True), toks)
    uncached = _step_logits(t2m, t2m.start(embs, lens, cached=False), toks)
    assert (cached - uncached).abs().max() < 1e-5
    assert (cached - t2m(embs, lens, toks)).abs().max() < 1e-5


@torch.no_grad()
def test_beam_group_shares_memory_rows():
    """Beams of a clip attend one copy of its projected memory; reordering and dropping rows stay consistent
    with decoding each beam as its own row."""
    m = _tiny_m2t()
    src = decoding.motion_source(TOKENS[:3], m.cfg.n_codes, "cpu")
    grouped = m.start(src).select(torch.arange(3).repeat_interleave(2), torch.arange(3), 2)
    flat = m.start(src.repeat_interleave(2, 0))
    tokens = torch.randint(3, 24, (6,))
    a, b = m.step(tokens, grouped), m.step(tokens, flat)
    assert torch.allclose(a, b, atol=1e-5)
    rows = torch.tensor([1, 0, 3, 3])  # reorder clip 0's beams, drop clip 2, duplicate a beam of clip 1
    grouped, flat = grouped.select(rows, torch.tensor([0, 1])), flat.select(rows)
    tokens = torch.randint(3, 24, (4,))
    assert torch.allclose(m.step(tokens, grouped), m.step(tokens, flat), atol=1e-5)


# --- sampling ---------------------------------------------------------------------------------------------

def test_sampling_stop_rule_and_excluded_specials():
    # the argmax after two tokens is eos → length 2 whatever is sampled; sos and pad are likely but never drawn
    probs = _table({SOS: {SOS: 0.3, PAD: 0.3, A: 0.2, B: 0.2, EOS: 0.0, C: 0.0},
                    A: {SOS: 0.3, PAD: 0.3, B: 0.2, C: 0.2, EOS: 0.0, A: 0.0},
                    B: {SOS: 0.3, PAD: 0.3, A: 0.2, C: 0.2, EOS: 0.0, B: 0.0},
                    C: {EOS: 0.5, A: 0.25, B: 0.25}})
    m = Bigram(probs)
    for seed in range(20):
        (out,) = decoding.sample(m, _Rows(1), 1, sos=SOS, eos=EOS, pad=PAD, max_tokens=49, top_k=None, seed=seed)
        assert set(out) <= {A, B, C}
        assert (out.index(C) + 1 == len(out)) if C in out else len(out) == 49


def test_sampling_eos_argmax_on_first_step_gives_empty():
    m = Bigram(_table({SOS: {EOS: 0.6}}))
    assert decoding.sample(m, _Rows(3), 3, sos=SOS, eos=EOS, pad=PAD, max_tokens=49, seed=0) == [[], [], []]


def test_top_k_filter_official():
    logits = torch.tensor([[1.0, 3.0, 2.0, 3.0, 0.0]])
    assert decoding.top_k_filter(logits, 2).tolist() == [[-math.inf, 3.0, -math.inf, 3.0, -math.inf]]
    assert decoding.top_k_filter(logits, 3)[0, 2] == 2.0
    assert torch.equal(decoding.top_k_filter(logits, None), logits)


def test_inverse_cdf_with_no_mass_takes_argmax():
    probs = torch.tensor([[0.0, 0.0, 0.0], [0.2, 0.0, 0.8]])
    out = decoding._inverse_cdf(probs, torch.tensor([0.5, 0.1], dtype=torch.float64))
    assert out.tolist() == [0, 0]


def _tiny_t2m(seed=0):
    torch.manual_seed(seed)
    return TextToMotion(TextToMotionConfig(n_codes=32, dim_txt_hid=16, dim_mot_hid=32)).eval()


def test_t2m_sampling_reproducible_for_a_seed():
    m = _tiny_t2m()
    embs, lens = torch.randn(4, 22, 300), torch.tensor([22, 5, 9, 3])
    a = decoding.motion_tokens(m, embs, lens, 3, top_k=10, seed=7)
    b = decoding.motion_tokens(m, embs, lens, 3, top_k=10, seed=7)
    c = decoding.motion_tokens(m, embs, lens, 3, top_k=10, seed=8)
    assert a == b and a != c and len(a) == 12
    assert all(0 <= t < 32 for row in a for t in row) and all(len(row) <= 49 for row in a)


def test_t2m_greedy_batched_equals_one_at_a_time():
    m = _tiny_t2m(1)
    embs, lens = torch.randn(4, 22, 300), torch.tensor([22, 5, 9, 3])
    state = m.start(embs, lens)
    batched = decoding.sample(m, state, 4, sos=32, eos=33, pad=34, max_tokens=49, greedy=True)
    alone = [decoding.sample(m, m.start(embs[i:i + 1, : lens[i]], lens[i:i + 1]), 1, sos=32, eos=33, pad=34,
                             max_tokens=49, greedy=True)[0] for i in range(4)]
    assert batched == alone


def test_t2m_low_temperature_approaches_argmax_and_top_k_one_is_greedy():
    m = _tiny_t2m(2)
    embs, lens = torch.randn(3, 22, 300), torch.tensor([22, 5, 9])
    greedy = decoding.sample(m, m.start(embs, lens), 3, sos=32, eos=33, pad=34, max_tokens=49, greedy=True)
    # top-k 1 leaves one candidate: it is the argmax unless that is a special token
    top1 = decoding.motion_tokens(m, embs, lens, top_k=1, seed=0)
    cold = decoding.motion_tokens(m, embs, lens, top_k=None, temperature=1e-4, seed=0)
    assert top1 == greedy == cold
    with pytest.raises(ValueError, match="temperature"):
        decoding.motion_tokens(m, embs, lens, temperature=0)


# --- the step-decoding states' buffers and precomputed tables -------------------------------------------------

@torch.no_grad()
def test_cached_step_past_the_first_buffer_capacity_matches_teacher_forcing():
    """The self-attention buffers start at 32 positions and double: 45 steps cross the boundary."""
    m = _tiny_m2t()
    src = decoding.motion_source(TOKENS, m.cfg.n_codes, "cpu")
    words = torch.randint(3, 24, (len(TOKENS), 45))
    words[:, 0] = 0
    assert (_step_logits(m, m.start(src), words) - m(src, words)).abs().max() < 1e-5


@torch.no_grad()
def test_a_state_handed_on_by_select_cannot_be_stepped():
    m = _tiny_m2t()
    state = m.start(decoding.motion_source(TOKENS[:2], m.cfg.n_codes, "cpu"))
    m.step(torch.zeros(2, dtype=torch.long), state)
    kept = state.select(torch.tensor([1]))
    with pytest.raises(RuntimeError, match="handed on"):
        m.step(torch.zeros(2, dtype=torch.long), state)
    assert m.step(torch.zeros(1, dtype=torch.long), kept).shape == (1, m.cfg.trg_vocab)


@torch.no_grad()
def test_encoder_run_in_groups_gives_the_memory_of_one_batch():
    m = _tiny_m2t()
    src = decoding.motion_source(sorted(TOKENS, key=len, reverse=True), m.cfg.n_codes, "cpu")
    words = torch.randint(3, 24, (len(TOKENS), 6))
    words[:, 0] = 0
    grouped = _step_logits(m, m.start(src, encode_batch=2), words)
    assert (grouped - _step_logits(m, m.start(src, encode_batch=len(TOKENS)), words)).abs().max() < 1e-5


def _t2m_official_step(dec, tokens, hidden, keys, values, mask):
    """The decoder step as the official code writes it: W_q on the hidden state, the token embedding
    concatenated with the attention output before att_linear."""
    att = dec.att_layer.attend(hidden[-1], keys, values, mask)
    h = dec.att_linear(torch.cat([att, dec.input_emb(tokens)], -1))
    for j, cell in enumerate(dec.gru):
        h = hidden[j] = cell(h, hidden[j])
    return dec.trg_word_prj(h)


def test_t2m_step_with_folded_query_and_token_table_matches_the_official_step():
    m = _tiny_t2m(3)
    dec = m.motion_decoder_step
    embs, lens = torch.randn(4, 22, 300), torch.tensor([22, 5, 9, 3])
    tokens = torch.randint(0, 32, (4, 8))
    with torch.no_grad():
        enc_seq, _ = m.text_encoder(embs, lens)
        state = m.start(embs, lens)
        hidden = [h.clone() for h in state.hidden]
        keys, values = dec.att_layer.W_k(enc_seq), dec.att_layer.W_v(enc_seq)
        mask = state.mask
        for t in range(tokens.shape[1]):
            ours = m.step(tokens[:, t], state)
            ref = _t2m_official_step(dec, tokens[:, t], hidden, keys, values, mask)
            assert (ours - ref).abs().max() < 1e-5
        # new weights (a checkpoint loaded into the same model) replace the table made for the old ones
        fresh = _tiny_t2m(4)
        m.load_state_dict(fresh.state_dict())
        a = m.step(tokens[:, 0], m.start(embs, lens))
        b = fresh.step(tokens[:, 0], fresh.start(embs, lens))
    assert (a - b).abs().max() < 1e-5
    # with gradients on (training) the step is the plain computation and gives the same logits
    state = m.start(embs, lens)
    assert (m.step(tokens[:, 0], state).detach() - a).abs().max() < 1e-5
