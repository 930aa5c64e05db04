"""Loading T2M-GPT checkpoints: the release's files (strict, weights only, actionable errors), our folders,
CLIP from a local file, the family-aware registry and the routes through the inference API."""
import dataclasses
import importlib.util

import numpy as np
import pytest
import torch

from worker import model_batches
from worker.t2mgpt import checkpoints, pipeline, text
from worker.t2mgpt.gpt import GPTConfig
from worker.t2mgpt.text import ClipTextConfig, ClipTextEncoder
from worker.t2mgpt.vqvae import VQVAEConfig
from worker.tm2t import api, registry
from worker.tm2t.checkpoints import CheckpointError

from .conftest import TINY_GPT, TINY_VQ, tiny_gpt, tiny_vq

HAS_CLIP_TOKENIZER = importlib.util.find_spec("clip") is not None
RELEASE_GPT = TINY_GPT.__class__(**{**dataclasses.asdict(TINY_GPT), "dim_text": 16})


def write_release(root, *, meta=True):
    """root/t2mgpt/pretrained/{VQVAE/net_last.pth, VQTransformer_corruption05/net_best_fid.pth} (tiny weights:
    the tests shrink the paper presets to match)."""
    rel = root / "t2mgpt" / "pretrained"
    (rel / "VQVAE").mkdir(parents=True)
    (rel / "VQTransformer_corruption05").mkdir(parents=True)
    torch.save({"net": tiny_vq().state_dict()}, rel / "VQVAE" / "net_last.pth")
    torch.save({"trans": tiny_gpt(cfg=RELEASE_GPT).state_dict()}, rel / "VQTransformer_corruption05" /
               "net_best_fid.pth")
    if meta:
        (rel / "VQVAE" / "meta").mkdir()
        np.save(rel / "VQVAE" / "meta" / "mean.npy", np.zeros(263, np.float32))
        np.save(rel / "VQVAE" / "meta" / "std.npy", np.ones(263, np.float32))
    return rel


def tiny_clip_file(path, dim_out=16):
    torch.manual_seed(0)
    model = ClipTextEncoder(ClipTextConfig(width=64, layers=1, heads=1, dim_out=dim_out))
    with torch.no_grad():
        model.positional_embedding.normal_(0, 0.01)
        model.text_projection.normal_(0, 0.1)
    state = {**model.state_dict(), "visual.conv1.weight": torch.zeros(64, 3, 32, 32), "logit_scale": torch.ones(())}
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, path)
    return model


@pytest.fixture
def tiny_presets(monkeypatch):
    monkeypatch.setattr(VQVAEConfig, "paper", classmethod(lambda cls, dataset="t2m": TINY_VQ))
    monkeypatch.setattr(GPTConfig, "paper", classmethod(lambda cls, dataset="t2m": RELEASE_GPT))


@pytest.fixture
def release_root(tmp_path, monkeypatch, tiny_presets):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tmp_path))
    monkeypatch.delenv("MOTIONEVAL_CLIP", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    api._load_t2mgpt.cache_clear()
    write_release(tmp_path)
    return tmp_path


def test_registry_finds_the_release_layout_by_family(release_root):
    entries = registry.discover(release_root)
    gpt = entries["t2mgpt/pretrained/VQTransformer_corruption05"]
    vq = entries["t2mgpt/pretrained/VQVAE"]
    assert (gpt.kind, gpt.family, gpt.official) == ("t2mgpt", "t2mgpt", True)
    assert (vq.kind, vq.family) == ("t2mgpt_vqvae", "t2mgpt")
    assert gpt.weights.name == "net_best_fid.pth" and vq.weights.name == "net_last.pth"
    assert registry.tokenizer_for(gpt, release_root).name == vq.name
    assert registry.find("VQTransformer_corruption05").name == gpt.name  # by its last part
    listed = {c["name"]: c for c in model_batches.inventory()["checkpoints"]}
    assert listed[gpt.name]["kind"] == "t2mgpt" and listed[gpt.name]["family"] == "t2mgpt"
    assert vq.name not in listed  # tokenizers are not offered as systems
    assert listed["demo/t2m"]["family"] == "tm2t"


def test_release_files_load_strictly(release_root):
    rel = release_root / "t2mgpt" / "pretrained"
    vq = checkpoints.load_vqvae(rel / "VQVAE")
    gpt = checkpoints.load_gpt(rel / "VQTransformer_corruption05")
    assert vq.official and gpt.official and gpt.text_encoder == "clip"
    assert torch.equal(vq.model.vqvae.quantizer.codebook, tiny_vq().vqvae.quantizer.codebook)


@pytest.mark.skipif(not HAS_CLIP_TOKENIZER, reason="clip-anytorch (the CLIP tokenizer) is not installed")
def test_release_generates_through_the_api_with_a_local_clip_file(release_root):
    tiny_clip_file(release_root / "clip" / "ViT-B-32.pt")
    name = "t2mgpt/pretrained/VQTransformer_corruption05"
    motions = api.generate(["a person walks forward", "jumps"], 2, checkpoint=name, seed=0)
    assert len(motions) == 2 and all(len(m) == 2 for m in motions)
    assert all(j.ndim == 3 and j.shape[1:] == (22, 3) and len(j) % 4 == 0 for m in motions for j in m)
    again = api.generate(["a person walks forward", "jumps"], 2, checkpoint=name, seed=0)
    assert all(np.array_equal(a, b) for ma, mb in zip(motions, again) for a, b in zip(ma, mb))
    out = model_batches.generate(checkpoint=name, texts=["a person walks", ""], top_k=None, max_tokens=None, seed=1)
    assert out["items"][0]["error"] is None and out["items"][0]["motions"]
    assert "empty" in out["items"][1]["error"]


def test_a_missing_clip_file_says_where_it_was_looked_for(release_root):
    with pytest.raises(CheckpointError, match="CLIP ViT-B/32.*MOTIONEVAL_CLIP.*nothing is downloaded"):
        api.generate(["a person walks"], checkpoint="t2mgpt/pretrained/VQTransformer_corruption05")


def test_clip_file_with_the_wrong_width_is_refused(tmp_path):
    tiny_clip_file(tmp_path / "c.pt", dim_out=24)
    with pytest.raises(CheckpointError, match="24 dims but the transformer takes 16"):
        text.load_clip(tmp_path / "c.pt", expected_dim=16)


@pytest.mark.skipif(not HAS_CLIP_TOKENIZER, reason="clip-anytorch (the CLIP tokenizer) is not installed")
def test_clip_text_encoder_loads_a_state_dict_and_tokenizes_like_clip(tmp_path):
    ref = tiny_clip_file(tmp_path / "c.pt")
    enc = text.load_clip(tmp_path / "c.pt", expected_dim=16)
    tokens = text.tokenize(enc.tokenizer, ["a person walks", "word " * 100])
    assert tokens[0, 0] == 49406 and 49407 in tokens[0].tolist() and tokens.shape == (2, 77)
    assert tokens[1, -1] == 49407  # a long text is cut and keeps its end token
    with torch.no_grad():
        want = ref.encode_tokens(tokens)
    assert torch.allclose(enc(["a person walks", "word " * 100]), want, atol=1e-6)
    assert want.shape == (2, 16)
    # the short text alone runs 5 positions, beside the long one all 77: the same feature (causal attention)
    assert torch.allclose(ref.encode_tokens(tokens[:1]), want[:1], atol=1e-5)


def test_loader_names_every_bad_key(release_root, tmp_path):
    bad = tmp_path / "bad" / "VQVAE"
    bad.mkdir(parents=True)
    state = tiny_vq().state_dict()
    state.pop("vqvae.quantizer.codebook")
    state["vqvae.extra"] = torch.zeros(1)
    state["vqvae.encoder.model.0.weight"] = torch.zeros(3, 3, 3)
    torch.save({"net": state}, bad / "net_last.pth")
    with pytest.raises(CheckpointError) as err:
        checkpoints.load_vqvae(bad)
    msg = str(err.value)
    assert "net_last.pth ['net'] does not match the model" in msg
    assert "missing keys 'vqvae.quantizer.codebook'" in msg and "unexpected keys 'vqvae.extra'" in msg
    assert "'vqvae.encoder.model.0.weight' is (3, 3, 3) in the file but (16, 263, 3) in the model" in msg
    torch.save({"trans": {}}, bad / "net_last.pth")
    with pytest.raises(CheckpointError, match="has no 'net' entry .*'trans'"):
        checkpoints.load_vqvae(bad)


def test_paper_shapes_are_checked_against_the_release_preset(tmp_path):
    """Without the shrunk presets a tiny file is refused by shape, naming the key."""
    write_release(tmp_path)
    with pytest.raises(CheckpointError, match=r"wrong shapes: .*\(16, 263, 3\) in the file but \(512, 263, 3\)"):
        checkpoints.load_vqvae(tmp_path / "t2mgpt" / "pretrained" / "VQVAE")


class Payload:
    def __reduce__(self):
        return (print, ("ran",))


def test_a_file_that_asks_for_code_is_refused_unrun(tmp_path, capsys):
    folder = tmp_path / "VQTransformer_x"
    folder.mkdir()
    torch.save({"trans": Payload()}, folder / "net_best_fid.pth")
    with pytest.raises(CheckpointError, match="asks for builtins.print.*nothing in it was run"):
        checkpoints.load_gpt(folder)
    assert "ran" not in capsys.readouterr().out


def test_missing_statistics_point_at_the_tm2t_meta(tmp_path, tiny_presets):
    rel = write_release(tmp_path, meta=False)
    with pytest.raises(CheckpointError, match="VQVAEV3_CB1024_CMT_H1024_NRES3/meta into .*VQVAE/meta"):
        checkpoints.load_vqvae(rel / "VQVAE")


def test_our_folders_round_trip_and_generate(tiny_root, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tiny_root))
    api._load_t2mgpt.cache_clear()
    entries = registry.discover()
    gpt = entries["t2mgpt/gpt_tiny"]
    assert (gpt.kind, gpt.family, gpt.official) == ("t2mgpt", "t2mgpt", False)
    assert registry.tokenizer_for(gpt).name == "t2mgpt/vq_tiny"
    ck = checkpoints.load_gpt(gpt.path)
    assert ck.text_encoder == "corpus" and ck.corpus_encoder is not None
    assert torch.equal(ck.model.trans_head.head.weight, tiny_gpt().trans_head.head.weight)
    motions = api.generate(["a man walks forward"], 3, checkpoint="t2mgpt/gpt_tiny", seed=0, max_tokens=5)
    assert len(motions[0]) == 3 and all(len(j) <= 20 for j in motions[0])
    with pytest.raises(api.InputError, match="none of its words"):
        api.generate(["zebra"], checkpoint="t2mgpt/gpt_tiny")
    with pytest.raises(api.InputError, match="max_tokens must be an integer from 1 to 11"):
        api.generate(["a man walks"], checkpoint="t2mgpt/gpt_tiny", max_tokens=49)
    with pytest.raises(CheckpointError, match="is a t2mgpt, not a motion2text"):
        api.pipeline("t2mgpt/gpt_tiny", "motion2text")


def test_evaluation_system_for_a_t2mgpt_folder(tiny_root):
    from worker.train import systems

    sys_ = systems.text_to_motion(str(tiny_root / "t2mgpt" / "gpt_tiny"))
    feats = sys_.motions([["a/DET", "man/NOUN", "walk/VERB"], ["jump/VERB"]], 2, seed=0)
    assert len(feats) == 4 and all(f is None or f.shape[1] == 263 for f in feats)
    assert feats == [] or feats[0] is None or np.array_equal(feats[0], sys_.motions(
        [["a/DET", "man/NOUN", "walk/VERB"], ["jump/VERB"]], 2, seed=0)[0])


def test_pipeline_encode_then_decode_round_trips_lengths(tiny_root):
    vq = checkpoints.load_vqvae(tiny_root / "t2mgpt" / "vq_tiny")
    feats = [np.random.default_rng(i).normal(size=(n, 263)).astype(np.float32) for i, n in enumerate([9, 40, 4])]
    codes = pipeline.encode(vq, feats)
    assert [len(c) for c in codes] == [2, 10, 1]
    out = pipeline.decode(vq, codes + [[]])
    assert [len(f) for f in out] == [8, 40, 4, 0]


@pytest.mark.skipif(not HAS_CLIP_TOKENIZER, reason="clip-anytorch is not installed")
def test_clip_text_tower_equals_the_reference_implementation(tmp_path):
    """OpenAI's CLIP model code as clip-anytorch ships it (``clip/model.py``, loaded on its own: the package's
    __init__ wants torchvision) on a tiny random CLIP: our text tower gives its ``encode_text``."""
    import importlib.util as iu

    spec = iu.find_spec("clip")
    path = next(iter(spec.submodule_search_locations)) + "/model.py"
    ref_spec = iu.spec_from_file_location("clip_reference_model", path)
    ref_mod = iu.module_from_spec(ref_spec)
    ref_spec.loader.exec_module(ref_mod)
    torch.manual_seed(0)
    ref = ref_mod.CLIP(embed_dim=16, image_resolution=32, vision_layers=1, vision_width=64, vision_patch_size=16,
                       context_length=77, vocab_size=49408, transformer_width=64, transformer_heads=1,
                       transformer_layers=2).eval()
    torch.save(ref.state_dict(), tmp_path / "tiny_clip.pt")
    ours = text.load_clip(tmp_path / "tiny_clip.pt", expected_dim=16)
    tokens = text.tokenize(ours.tokenizer, ["a person walks forward", "jumps", "word " * 90])
    with torch.no_grad():
        want = ref.encode_text(tokens)
    assert torch.allclose(ours(["a person walks forward", "jumps", "word " * 90]), want, atol=1e-5)
