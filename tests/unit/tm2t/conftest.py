"""Fixtures: a checkpoints root with tiny trained-layout folders (random weights) and word vectors."""
import numpy as np
import pytest
import torch

from tests.torch_threads import one_torch_thread  # noqa: F401 -- autouse: one torch thread
from worker.motion.text import write_glove_dir
from worker.tm2t import checkpoints
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.vq import VQConfig, VQTokenizer

WORDS = ["sos", "eos", "unk", "a", "man", "person", "walk", "forward", "turn", "left", "jump", "the", "and"]


def tiny_vq_config():
    return VQConfig(hidden=32, dim_code=16, n_codes=24, n_resblk=1)


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory):
    """root/t2m/{VQ_tiny, M2T_tiny, T2M_tiny}, root/glove: the layout the registry serves."""
    root = tmp_path_factory.mktemp("checkpoints")
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    write_glove_dir(root / "glove", WORDS, rng.normal(size=(len(WORDS), 300)))
    mean, std = rng.normal(size=263) * 0.1, rng.uniform(0.5, 1.5, size=263)
    vq = VQTokenizer(tiny_vq_config())
    checkpoints.save(root / "t2m" / "VQ_tiny", vq, mean=mean, std=std)
    m2t = MotionToText(MotionToTextConfig(n_codes=24, n_words=len(WORDS), d_model=32, d_inner=64, n_head=4,
                                          n_enc_layers=1, n_dec_layers=1))
    with torch.no_grad():
        m2t.decoder.trg_word_emb.weight[1].mul_(4)  # captions of varied lengths
    checkpoints.save(root / "t2m" / "M2T_tiny", m2t, opt={"tokenizer_name": "VQ_tiny"})
    t2m = TextToMotion(TextToMotionConfig(n_codes=24, dim_txt_hid=16, dim_mot_hid=32, official_quirks=False))
    with torch.no_grad():
        t2m.motion_decoder_step.input_emb.weight[25].mul_(0.2)  # eos rarely the argmax: motions of 1–49 tokens
    checkpoints.save(root / "t2m" / "T2M_tiny", t2m, opt={"tokenizer_name": "VQ_tiny"})
    return root


@pytest.fixture
def registry_root(tiny_root, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tiny_root))
    monkeypatch.delenv("MOTIONEVAL_GLOVE", raising=False)
    return tiny_root
