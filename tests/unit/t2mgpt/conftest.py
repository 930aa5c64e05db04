"""Tiny T2M-GPT models (random weights), a checkpoints root with the release layout and one of ours."""
import numpy as np
import pytest
import torch

from tests.torch_threads import one_torch_thread  # noqa: F401 -- autouse: one torch thread
from worker.motion.text import write_glove_dir
from worker.t2mgpt import checkpoints
from worker.t2mgpt.gpt import GPTConfig, TextToMotionGPT
from worker.t2mgpt.text import CorpusTextConfig, CorpusTextEncoder
from worker.t2mgpt.vqvae import MotionVQVAE, VQVAEConfig

WORDS = ["sos", "eos", "unk", "a", "man", "person", "walk", "forward", "turn", "left", "jump", "the", "and"]
TINY_VQ = VQVAEConfig(n_codes=16, dim_code=8, width=16, depth=2)
TINY_GPT = GPTConfig(n_codes=16, dim_text=8, d_model=16, n_head=2, n_layers=1, block_size=12, ff_rate=2)


def tiny_vq(seed: int = 0) -> MotionVQVAE:
    torch.manual_seed(seed)
    vq = MotionVQVAE(TINY_VQ).eval()
    with torch.no_grad():
        vq.vqvae.quantizer.codebook.normal_()
    return vq


def tiny_gpt(seed: int = 0, cfg: GPTConfig = TINY_GPT) -> TextToMotionGPT:
    """Weights spread so that logits differ clearly, the end token strong enough to end some motions."""
    torch.manual_seed(seed)
    gpt = TextToMotionGPT(cfg).eval()
    with torch.no_grad():
        for name, p in gpt.named_parameters():
            if p.requires_grad and p.dim() == 2:
                p.normal_(0, 1 / p.shape[1] ** 0.5)
        gpt.trans_base.tok_emb.weight.normal_()
        gpt.trans_head.head.weight[-1] *= 1.6
    return gpt


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory):
    """root/t2mgpt/{vq_tiny, gpt_tiny} (ours, corpus text encoder), root/glove."""
    root = tmp_path_factory.mktemp("t2mgpt_checkpoints")
    rng = np.random.default_rng(0)
    write_glove_dir(root / "glove", WORDS, rng.normal(size=(len(WORDS), 300)))
    mean, std = rng.normal(size=263) * 0.1, rng.uniform(0.5, 1.5, size=263)
    checkpoints.save_vqvae(root / "t2mgpt" / "vq_tiny", tiny_vq(), mean, std)
    torch.manual_seed(1)
    enc = CorpusTextEncoder(CorpusTextConfig(hidden=8, dim_text=TINY_GPT.dim_text))
    checkpoints.save_gpt(root / "t2mgpt" / "gpt_tiny", tiny_gpt(), corpus_encoder=enc,
                         opt={"tokenizer_name": "vq_tiny"})
    return root
