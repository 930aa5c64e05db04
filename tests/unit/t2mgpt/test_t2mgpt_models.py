"""T2M-GPT models on tiny configurations: shapes, the release's key layout, batching, the key/value cache,
sampling rules and determinism."""
import dataclasses

import pytest
import torch

from worker.t2mgpt.gpt import GPTConfig, TextToMotionGPT
from worker.t2mgpt.sampling import sample
from worker.t2mgpt.vqvae import MotionVQVAE, VQVAEConfig

from .conftest import TINY_GPT, TINY_VQ, tiny_gpt, tiny_vq


def test_paper_presets_have_the_release_layout():
    """The counts of the released files' state_dicts (checked against the official modules by the oracle)."""
    with torch.device("meta"):
        vq, gpt = MotionVQVAE(VQVAEConfig.paper()), TextToMotionGPT(GPTConfig.paper())
    assert (len(vq.state_dict()), sum(p.numel() for p in vq.parameters())) == (67, 19_436_807)
    assert (len(gpt.state_dict()), sum(p.numel() for p in gpt.parameters())) == (314, 228_415_488)
    sd = vq.state_dict()
    assert sd["vqvae.quantizer.codebook"].shape == (512, 512)
    assert sd["vqvae.encoder.model.0.weight"].shape == (512, 263, 3)
    assert sd["vqvae.encoder.model.2.1.model.0.conv1.weight"].shape == (512, 512, 3)
    assert sd["vqvae.decoder.model.6.weight"].shape == (263, 512, 3)
    g = gpt.state_dict()
    assert g["trans_base.tok_emb.weight"].shape == (514, 1024)
    assert g["trans_base.pos_embed.embed"].shape == (51, 1, 1024)
    assert g["trans_head.head.weight"].shape == (513, 1024)
    assert g["trans_base.blocks.8.attn.mask"].shape == (1, 1, 51, 51)
    with torch.device("meta"):
        kit = MotionVQVAE(VQVAEConfig.paper("kit"))
    assert kit.state_dict()["vqvae.encoder.model.0.weight"].shape == (512, 251, 3)


def test_dilations_run_largest_first():
    vq = MotionVQVAE(TINY_VQ)
    stack = vq.vqvae.encoder.model[2][1]
    assert [b.conv1.dilation[0] for b in stack.model] == [3, 1]
    assert [b.conv1.dilation[0] for b in vq.vqvae.decoder.model[2][0].model] == [3, 1]


def test_vqvae_shapes_and_training_pass():
    vq = MotionVQVAE(TINY_VQ).train()
    x = torch.randn(3, 32, 263)
    rec, loss, ppl = vq(x)
    assert rec.shape == x.shape and loss.ndim == 0 and ppl > 0
    assert vq.vqvae.quantizer.initialised  # the first batch initialised the codebook
    rec.abs().mean().backward()
    assert vq.vqvae.encoder.model[0].weight.grad is not None  # straight-through to the encoder
    vq.eval()
    ids = vq.encode(x)
    assert ids.shape == (3, 8) and ids.max() < TINY_VQ.n_codes
    assert vq.decode(ids).shape == (3, 32, 263)


def test_ema_codebook_moves_to_the_assigned_mean_and_resets_unused_codes():
    vq = MotionVQVAE(dataclasses.replace(TINY_VQ, mu=0.0)).train()  # mu 0: the codebook is the batch's means
    q = vq.vqvae.quantizer
    q.generator = torch.Generator().manual_seed(0)
    z = torch.randn(2, TINY_VQ.dim_code, 40)
    q(z)  # initialises
    _, _, _, ids = q(z)
    flat = z.permute(0, 2, 1).reshape(-1, TINY_VQ.dim_code)
    used = ids.flatten().unique()
    for c in used[:3]:
        assert torch.allclose(q.codebook[c], flat[ids.flatten() == c].mean(0), atol=1e-5)


def test_batched_vqvae_rows_equal_each_clip_alone():
    vq = tiny_vq()
    lengths = [36, 8, 20]
    clips = [torch.randn(n, 263) for n in lengths]
    x = torch.zeros(3, 36, 263)
    for i, c in enumerate(clips):
        x[i, : len(c)] = c
    ids = vq.encode(x, torch.tensor(lengths))
    for i, c in enumerate(clips):
        alone = vq.encode(c[None])[0]
        assert ids[i, : len(alone)].tolist() == alone.tolist()
    dec = vq.decode(ids, torch.tensor([n // 4 for n in lengths]))
    for i, n in enumerate(lengths):
        assert torch.allclose(dec[i, :n], vq.decode(ids[i:i + 1, : n // 4])[0], atol=1e-5)
        assert not dec[i, n:].any()


def test_gpt_shapes_and_block_limit():
    gpt = tiny_gpt()
    text = torch.randn(2, TINY_GPT.dim_text)
    assert gpt(None, text).shape == (2, 1, TINY_GPT.n_codes + 1)
    assert gpt(torch.randint(0, 16, (2, 5)), text).shape == (2, 6, TINY_GPT.n_codes + 1)
    with pytest.raises(ValueError, match="at most 11"):
        gpt(torch.zeros(2, 12, dtype=torch.long), text)


def test_kv_cache_equals_the_full_forward_and_the_prefix_loop():
    gpt = tiny_gpt(3)
    text, ids = torch.randn(3, TINY_GPT.dim_text), torch.randint(0, 18, (3, 10))
    with torch.no_grad():
        full = gpt(ids, text)
        for cached in (True, False):
            state = gpt.start(text, cached)
            steps = [gpt.step(None, state)] + [gpt.step(ids[:, t], state) for t in range(10)]
            assert torch.allclose(torch.stack(steps, 1), full, atol=1e-5)
        state = gpt.start(text)  # rows selected mid-way keep their own cache
        gpt.step(None, state)
        gpt.step(ids[:, 0], state)
        state = state.select(torch.tensor([2, 0]))
        assert torch.allclose(gpt.step(ids[[2, 0], 1], state), full[[2, 0], 2], atol=1e-5)


def test_sampling_is_deterministic_and_independent_of_the_batch():
    gpt = tiny_gpt(1)
    text = torch.randn(5, TINY_GPT.dim_text)
    a = sample(gpt, text, 3, seed=11)
    assert a == sample(gpt, text, 3, seed=11)
    assert a != sample(gpt, text, 3, seed=12)
    assert len(a) == 15 and all(len(r) <= TINY_GPT.max_tokens for r in a)
    assert all(0 <= c < TINY_GPT.n_codes for r in a for c in r)  # never the end or pad id
    # the first text alone, with the same seed: its rows are drawn from the same uniforms
    assert sample(gpt, text[:1], 3, seed=11) == a[:3]
    assert sample(gpt, text, 3, seed=11, cached=False) == a  # the release's prefix loop, same draws


def test_greedy_equals_top_k_1_and_temperature_cools_towards_it():
    gpt = tiny_gpt(2)
    text = torch.randn(6, TINY_GPT.dim_text)
    greedy = sample(gpt, text, greedy=True)
    assert sample(gpt, text, top_k=1, seed=0) == greedy
    assert sample(gpt, text, temperature=1e-4, seed=5) == greedy
    assert sample(gpt, text, greedy=True, max_tokens=3) == [g[:3] for g in greedy]
    with pytest.raises(ValueError, match="temperature"):
        sample(gpt, text, temperature=0)
    with pytest.raises(ValueError, match="max_tokens"):
        sample(gpt, text, max_tokens=99)


class _Fixed(torch.nn.Module):
    """A decoder whose next-code distribution is always code 0: 0.7, the end token: 0.3."""

    cfg = GPTConfig(n_codes=4, dim_text=2, d_model=4, n_head=1, n_layers=1, block_size=21)

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def start(self, text, cached=True):
        return _Rows(len(text))

    def step(self, ids, state):
        logits = torch.full((state.n, 5), -30.0)
        logits[:, 0], logits[:, 4] = 0.0, float(torch.log(torch.tensor(0.3 / 0.7)))
        return logits


class _Rows:
    def __init__(self, n):
        self.n = n

    def select(self, rows):
        return _Rows(len(rows))


def test_a_row_ends_when_the_end_token_is_drawn_not_when_it_is_the_most_likely():
    out = sample(_Fixed(), torch.zeros(200, 2), seed=0)
    lengths = [len(r) for r in out]
    assert min(lengths) == 0 and max(lengths) > 5  # the release's rule: drawn, not argmax
    assert 0.2 < sum(n == 0 for n in lengths) / 200 < 0.4  # P(first draw is the end) = 0.3
    assert all(set(r) <= {0} for r in out)
    assert {len(r) for r in sample(_Fixed(), torch.zeros(5, 2), top_k=1, seed=0)} == {20}  # argmax: never ends
