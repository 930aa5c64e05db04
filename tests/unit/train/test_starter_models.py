"""The shipped demo models: found by the registry as demo/…, defaults while no official model is installed,
loadable strictly, small, and usable through the API with no arguments."""
import numpy as np
import pytest

from worker.tm2t import api, checkpoints, registry


@pytest.fixture
def no_official(tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tmp_path / "empty"))
    monkeypatch.delenv("MOTIONEVAL_GLOVE", raising=False)
    return tmp_path / "empty"


def test_defaults_prefer_official_models(tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tmp_path))
    assert registry.default_name("motion2text") == registry.STARTER_MOTION2TEXT == "demo/m2t"
    assert registry.default_name("text2motion") == registry.STARTER_TEXT2MOTION == "demo/t2m"
    for name in (registry.OFFICIAL_MOTION2TEXT, registry.OFFICIAL_TEXT2MOTION):
        (tmp_path / name / "model").mkdir(parents=True)
        (tmp_path / name / "opt.txt").write_text("name: x\n")
        (tmp_path / name / "model" / "finest.tar").write_bytes(b"")
    assert registry.default_name("motion2text") == "t2m/M2T_EL4_DL4_NH8_PS" == registry.DEFAULT_MOTION2TEXT
    assert registry.default_name("text2motion") == "t2m/T2M_Seq2Seq_NML1_Ear_SME0_N" == registry.DEFAULT_TEXT2MOTION


def test_demo_root_is_always_discovered_and_shadowed_by_the_root(tmp_path, monkeypatch, tiny_demo):
    monkeypatch.setattr(registry, "STARTER_ROOT", tiny_demo)
    monkeypatch.setattr(registry, "T2MGPT_STARTER_ROOT", tmp_path / "no_t2mgpt_demo")  # the other family's demo
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tmp_path / "root"))
    entries = registry.discover()
    assert {n: e.kind for n, e in entries.items()} == {"demo/tokenizer": "tokenizer", "demo/m2t": "motion2text"}
    assert registry.tokenizer_for(entries["demo/m2t"]).name == "demo/tokenizer"
    assert registry.glove_dir_for(entries["demo/m2t"]) == tiny_demo / "glove"
    assert registry.discover(tmp_path / "root") == {}  # an explicit root lists that tree alone
    import shutil
    shutil.copytree(tiny_demo / "m2t", tmp_path / "root" / "demo" / "m2t")
    assert registry.discover()["demo/m2t"].path == tmp_path / "root" / "demo" / "m2t"


@pytest.fixture
def tiny_demo(tmp_path):
    import torch

    from worker.motion.text import write_glove_dir
    from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
    from worker.tm2t.vq import VQConfig, VQTokenizer

    root = tmp_path / "demo_checkpoints"
    torch.manual_seed(0)
    words = ["sos", "eos", "unk", "a", "person", "walk"]
    write_glove_dir(root / "glove", words, np.random.default_rng(0).normal(size=(len(words), 300)))
    checkpoints.save(root / "tokenizer", VQTokenizer(VQConfig(hidden=16, dim_code=8, n_codes=12, n_resblk=1)),
                     mean=np.zeros(263), std=np.ones(263))
    checkpoints.save(root / "m2t", MotionToText(MotionToTextConfig(n_codes=12, n_words=len(words), d_model=16,
                                                                   d_inner=32, n_head=2, n_enc_layers=1,
                                                                   n_dec_layers=1)),
                     opt={"tokenizer_name": "tokenizer"})
    return root


shipped = pytest.mark.skipif(not (registry.STARTER_ROOT / "m2t" / "model" / "finest.tar").is_file(),
                             reason="no demo models in worker/tm2t/demo_checkpoints")


@shipped
def test_shipped_models_load_strictly_and_are_small():
    total = sum(p.stat().st_size for p in registry.STARTER_ROOT.rglob("*") if p.is_file())
    assert total < 25 * 2 ** 20
    for name, kind in (("tokenizer", "tokenizer"), ("m2t", "motion2text"), ("t2m", "text2motion"),
                       ("evaluator", "evaluator")):
        ck = checkpoints.load(registry.STARTER_ROOT / name, kind=kind)
        assert not ck.official
    assert (registry.STARTER_ROOT / "README.md").is_file() and (registry.STARTER_ROOT / "glove").is_dir()


@shipped
@pytest.mark.slow
def test_api_works_with_no_arguments_on_a_fresh_clone(no_official):
    motions = api.generate(["a person walks forward and then jumps"], n_samples=2, seed=0)
    assert len(motions[0]) == 2 and all(m.ndim == 3 and m.shape[1:] == (22, 3) for m in motions[0])
    captions = api.describe(motions[0])
    assert len(captions) == 2 and all(captions)
