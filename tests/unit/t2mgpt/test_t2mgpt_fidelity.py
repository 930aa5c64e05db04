"""Fidelity against the official T2M-GPT code (Mael-zys/T2M-GPT, models/*.py).

``fixtures/oracle_tiny.npz`` holds what the official code computed on seeded weights of its own layout (a
tiny configuration, so the file stays small): the state_dicts (``net/…``, ``trans/…``), four motions of
different lengths with their codes (``HumanVQVAE.encode``, one clip at a time) and decoded features
(``forward_decoder``), text features with GPT logits for a code prefix, and the greedy codes of
``Text2Motion_Transformer.sample(feature, if_categorial=False)`` (lengths 0 to 9, i.e. the end token and the
block limit both exercised). It was written by a script kept outside the repository that runs the official
modules beside ours; nothing of the official code is in the repository.

With ``MOTIONEVAL_T2MGPT_ORACLE`` set to a checkout of the official repository, the last test also runs its
modules live against ours (paper-sized VQ-VAE, a mid-sized transformer).
"""
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from worker.t2mgpt.gpt import GPTConfig, TextToMotionGPT
from worker.t2mgpt.sampling import sample
from worker.t2mgpt.vqvae import MotionVQVAE, VQVAEConfig

FIXTURE = Path(__file__).parent / "fixtures" / "oracle_tiny.npz"
TOL = 1e-5


@pytest.fixture(scope="module")
def oracle():
    data = np.load(FIXTURE)
    dim_pose, n_codes, dim_code, width, n_down, depth, growth = (int(x) for x in data["vq_config"])
    vq_cfg = VQVAEConfig(dim_pose=dim_pose, n_codes=n_codes, dim_code=dim_code, width=width, n_down=n_down,
                         depth=depth, dilation_growth=growth)
    n_codes, dim_text, d_model, n_head, n_layers, block, ff = (int(x) for x in data["gpt_config"])
    gpt_cfg = GPTConfig(n_codes=n_codes, dim_text=dim_text, d_model=d_model, n_head=n_head, n_layers=n_layers,
                        block_size=block, ff_rate=ff)
    vq, gpt = MotionVQVAE(vq_cfg).eval(), TextToMotionGPT(gpt_cfg).eval()
    vq.load_state_dict({k[4:]: torch.from_numpy(data[k]) for k in data.files if k.startswith("net/")}, strict=True)
    gpt.load_state_dict({k[6:]: torch.from_numpy(data[k]) for k in data.files if k.startswith("trans/")}, strict=True)

    def listed(prefix):
        return [data[f"{prefix}/{i}"] for i in range(sum(k.startswith(prefix + "/") for k in data.files))]

    return SimpleNamespace(vq=vq, gpt=gpt, motions=listed("motion"), codes=listed("codes"), decoded=listed("decoded"),
                           greedy=[g.tolist() for g in listed("greedy")], texts=torch.from_numpy(data["texts"]),
                           prefix=torch.from_numpy(data["prefix"]), logits=torch.from_numpy(data["logits"]))


def test_encoder_codes_equal_the_official_ones_batched(oracle):
    lengths = [len(m) for m in oracle.motions]
    x = torch.zeros(len(lengths), max(lengths), oracle.motions[0].shape[1])
    for i, m in enumerate(oracle.motions):
        x[i, : len(m)] = torch.from_numpy(m)
    codes = oracle.vq.encode(x, torch.tensor(lengths))
    for i, want in enumerate(oracle.codes):
        assert codes[i, : len(want)].tolist() == want.tolist()
        assert oracle.vq.encode(x[i:i + 1, : lengths[i]])[0].tolist() == want.tolist()  # alone


def test_decoder_output_equals_the_official_one(oracle):
    n = [len(c) for c in oracle.codes]
    ids = torch.zeros(len(n), max(n), dtype=torch.long)
    for i, c in enumerate(oracle.codes):
        ids[i, : len(c)] = torch.from_numpy(c)
    out = oracle.vq.decode(ids, torch.tensor(n))
    for i, want in enumerate(oracle.decoded):
        assert np.abs(out[i, : len(want)].numpy() - want).max() < TOL
        assert not out[i, len(want):].any()  # past a row's end: zero
        alone = oracle.vq.decode(torch.from_numpy(oracle.codes[i])[None])[0].numpy()
        assert np.abs(alone - want).max() < TOL


def test_gpt_logits_equal_the_official_ones_full_and_cached(oracle):
    with torch.no_grad():
        full = oracle.gpt(oracle.prefix, oracle.texts)
        state = oracle.gpt.start(oracle.texts)
        steps = [oracle.gpt.step(None, state)] + [oracle.gpt.step(oracle.prefix[:, t], state)
                                                  for t in range(oracle.prefix.shape[1])]
    assert (full - oracle.logits).abs().max() < TOL
    assert (torch.stack(steps, 1) - oracle.logits).abs().max() < TOL


def test_greedy_and_top_k_1_sampling_give_the_official_codes(oracle):
    assert min(len(g) for g in oracle.greedy) == 0  # the fixture covers an immediate end …
    assert max(len(g) for g in oracle.greedy) == oracle.gpt.cfg.max_tokens  # … and the block limit
    assert sample(oracle.gpt, oracle.texts, greedy=True) == oracle.greedy
    assert sample(oracle.gpt, oracle.texts, top_k=1, seed=7) == oracle.greedy
    assert sample(oracle.gpt, oracle.texts, top_k=1, seed=7, cached=False) == oracle.greedy


ORACLE = os.environ.get("MOTIONEVAL_T2MGPT_ORACLE")


@pytest.mark.slow
@pytest.mark.skipif(not ORACLE, reason="set MOTIONEVAL_T2MGPT_ORACLE to a checkout of Mael-zys/T2M-GPT to compare "
                                       "against its code live (the stored fixture is checked above either way)")
def test_live_against_the_official_code(monkeypatch):
    monkeypatch.syspath_prepend(ORACLE)
    monkeypatch.setattr(torch.Tensor, "cuda", lambda self, *a, **k: self)  # its codebook buffer asks for CUDA
    for name in [m for m in sys.modules if m == "models" or m.startswith("models.")]:
        monkeypatch.delitem(sys.modules, name)
    import models.t2m_trans as off_trans
    import models.vqvae as off_vqvae

    torch.manual_seed(0)
    vq_cfg = VQVAEConfig.paper()
    off = off_vqvae.HumanVQVAE(SimpleNamespace(quantizer="ema_reset", dataname="t2m", mu=0.99), 512, 512, 512, 2, 2,
                               512, 3, 3).eval()
    with torch.no_grad():
        off.vqvae.quantizer.codebook.normal_()
    ours = MotionVQVAE(vq_cfg).eval()
    ours.load_state_dict(off.state_dict(), strict=True)
    x = torch.randn(1, 64, 263)
    with torch.no_grad():
        codes = off.encode(x)
        assert ours.encode(x).tolist() == codes.tolist()
        assert (ours.decode(codes) - off.forward_decoder(codes)).abs().max() < TOL
    cfg = GPTConfig(d_model=256, n_head=8, n_layers=2)
    off_gpt = off_trans.Text2Motion_Transformer(512, 256, 512, 51, 2, 8, 0.1, 4).eval()
    gpt = TextToMotionGPT(cfg).eval()
    gpt.load_state_dict(off_gpt.state_dict(), strict=True)
    text = torch.randn(2, 512)
    ids = torch.randint(0, 512, (2, 20))
    with torch.no_grad():
        assert (gpt(ids, text) - off_gpt(ids, text)).abs().max() < TOL
        want = [off_gpt.sample(text[k:k + 1], False)[0].tolist() for k in range(2)]
    assert sample(gpt, text, top_k=1, seed=0) == want
