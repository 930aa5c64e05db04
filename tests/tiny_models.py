"""Tiny checkpoints (random weights, official folder layout) for tests and benchmarks of the generation
service: ``<root>/tiny/{tokenizer,m2t,t2m}`` and ``<root>/glove``, served by the registry as ``tiny/m2t`` and
``tiny/t2m``. Built with the project's own save functions, so the workers load them like any checkpoint."""
from pathlib import Path

import numpy as np

WORDS = ["sos", "eos", "unk", "a", "man", "person", "walk", "forward", "turn", "left", "jump", "the", "and",
         "wave", "hand", "run", "circle", "sit", "down", "step", "back"]
M2T, T2M = "tiny/m2t", "tiny/t2m"


def build(root) -> Path:
    import torch

    from worker.motion.text import write_glove_dir
    from worker.tm2t import checkpoints
    from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
    from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
    from worker.tm2t.vq import VQConfig, VQTokenizer

    root = Path(root)
    if (root / "tiny" / "t2m" / "model" / "finest.tar").is_file():
        return root
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    write_glove_dir(root / "glove", WORDS, rng.normal(size=(len(WORDS), 300)))
    mean, std = rng.normal(size=263) * 0.1, rng.uniform(0.5, 1.5, size=263)
    checkpoints.save(root / "tiny" / "tokenizer", VQTokenizer(VQConfig(hidden=32, dim_code=16, n_codes=24, n_resblk=1)),
                     mean=mean, std=std)
    m2t = MotionToText(MotionToTextConfig(n_codes=24, n_words=len(WORDS), d_model=32, d_inner=64, n_head=4,
                                          n_enc_layers=1, n_dec_layers=1))
    with torch.no_grad():
        m2t.decoder.trg_word_emb.weight[1].mul_(0.1)  # eos seldom first: captions of a few words
    checkpoints.save(root / "tiny" / "m2t", m2t, opt={"tokenizer_name": "tokenizer"})
    t2m = TextToMotion(TextToMotionConfig(n_codes=24, dim_txt_hid=16, dim_mot_hid=32, official_quirks=False))
    with torch.no_grad():
        t2m.motion_decoder_step.input_emb.weight[25].mul_(0.2)  # eos rarely the argmax: motions of 1–49 tokens
    checkpoints.save(root / "tiny" / "t2m", t2m, opt={"tokenizer_name": "tokenizer"})
    return root


def clip_joints(seed: int, frames: int = 60) -> np.ndarray:
    """A plausible HumanML3D clip (T, 22, 3) in metres."""
    from worker.motion.synthetic import random_clip

    return random_clip(seed, frames=frames)


def build_sized(root, size: str) -> tuple[Path, str, str]:
    """Random-weight checkpoints of the project's ``demo`` or ``paper`` configurations under ``<root>/<size>``
    (for benchmarks: the model cost of the shipped demo models or the official ones, without training).
    Returns (root, m2t name, t2m name)."""
    import torch

    from worker.motion.text import write_glove_dir
    from worker.tm2t import checkpoints
    from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
    from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
    from worker.tm2t.vq import VQConfig, VQTokenizer

    root = Path(root)
    m2t_name, t2m_name = f"{size}/m2t", f"{size}/t2m"
    if (root / size / "t2m" / "model" / "finest.tar").is_file():
        return root, m2t_name, t2m_name
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    m2t_cfg = getattr(MotionToTextConfig, size)()
    vq_cfg = getattr(VQConfig, size)()
    words = WORDS + [f"w{i}" for i in range(m2t_cfg.n_words - len(WORDS))]
    write_glove_dir(root / "glove", words, rng.normal(size=(len(words), 300)))
    checkpoints.save(root / size / "tokenizer", VQTokenizer(vq_cfg), mean=np.zeros(263), std=np.ones(263))
    checkpoints.save(root / size / "m2t", MotionToText(m2t_cfg), opt={"tokenizer_name": "tokenizer"})
    checkpoints.save(root / size / "t2m", TextToMotion(getattr(TextToMotionConfig, size)()),
                     opt={"tokenizer_name": "tokenizer"})
    return root, m2t_name, t2m_name
