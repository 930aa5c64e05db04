"""Tiny random-weight checkpoints under the demo models' registry names (demo/tokenizer, demo/t2m, demo/m2t),
so the demo's plumbing runs end to end before (or without) the trained demo models: the motions are noise,
the path is real. Used by the demo's integration and e2e tests and by bench/demo.py."""
from pathlib import Path

import numpy as np

WORDS = ["sos", "eos", "unk", "a", "person", "man", "woman", "walk", "forward", "backward", "jump", "twice", "then",
         "wave", "raise", "left", "right", "both", "hand", "turn", "the", "and", "kick", "squat", "clap", "bow",
         "around", "slowly", "run", "circle", "arm", "step", "sit", "down"]


def build_demo_root(root) -> Path:
    """root/demo/{tokenizer,t2m,m2t} and root/glove; returns root (set MOTIONEVAL_CHECKPOINTS to it)."""
    import torch

    from worker.motion.text import write_glove_dir
    from worker.tm2t import checkpoints
    from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
    from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
    from worker.tm2t.vq import VQConfig, VQTokenizer

    root = Path(root)
    if (root / "demo" / "m2t" / "model" / "finest.tar").exists():
        return root
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    write_glove_dir(root / "glove", WORDS, rng.normal(size=(len(WORDS), 300)))
    mean, std = rng.normal(size=263) * 0.05, rng.uniform(0.05, 0.2, size=263)
    n_codes = 32
    vq = VQTokenizer(VQConfig(hidden=32, dim_code=16, n_codes=n_codes, n_resblk=1))
    checkpoints.save(root / "demo" / "tokenizer", vq, mean=mean, std=std)
    m2t = MotionToText(MotionToTextConfig(n_codes=n_codes, n_words=len(WORDS), d_model=32, d_inner=64, n_head=4,
                                          n_enc_layers=1, n_dec_layers=1))
    checkpoints.save(root / "demo" / "m2t", m2t, opt={"tokenizer_name": "demo/tokenizer"})
    t2m = TextToMotion(TextToMotionConfig(n_codes=n_codes, dim_txt_hid=16, dim_mot_hid=32, official_quirks=False))
    with torch.no_grad():
        t2m.motion_decoder_step.input_emb.weight[n_codes + 1].mul_(0.2)  # eos rarely first: motions of 1-49 tokens
    checkpoints.save(root / "demo" / "t2m", t2m, opt={"tokenizer_name": "demo/tokenizer"})
    return root


def shipped_demo_models() -> bool:
    """Whether the repository ships trained demo models (worker/tm2t/demo_checkpoints/{t2m,m2t,tokenizer})."""
    from worker.tm2t.registry import DEMO_ROOT

    return all((DEMO_ROOT / n / "model" / "finest.tar").is_file() for n in ("t2m", "m2t", "tokenizer"))
