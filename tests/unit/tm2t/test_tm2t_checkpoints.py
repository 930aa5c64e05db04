"""Checkpoint folders: the official layout loads strictly, ours round-trips, every bad key is named;
the registry finds folders by name."""
import numpy as np
import pytest
import torch

from worker.motion.dataset import checkpoint_std
from worker.tm2t import checkpoints, registry
from worker.tm2t.checkpoints import CheckpointError
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.text2motion_transformer import TextToMotionTransformer, TextToMotionTransformerConfig
from worker.tm2t.vq import VQConfig, VQTokenizer

from .conftest import tiny_vq_config

OFFICIAL_OPT = """------------ Options -------------
batch_size: 64
checkpoints_dir: ./checkpoints
dataset_name: {dataset}
gpu_id: 0
is_continue: False
is_train: True
lr: 0.0002
name: {name}
-------------- End ----------------
"""


def write_official(folder, kind, model, *, dataset="t2m", meta=True):
    """A folder as the official trainers leave it: their opt.txt, finest.tar with optimiser states and
    counters (and the VQ discriminator), meta/ with the feat-bias std."""
    (folder / "model").mkdir(parents=True)
    (folder / "opt.txt").write_text(OFFICIAL_OPT.format(dataset=dataset, name=folder.name))
    if kind == "tokenizer":
        data = {k: getattr(model, k).state_dict() for k in ("vq_encoder", "quantizer", "vq_decoder")}
        data["discriminator"] = {"main.0.weight": torch.zeros(512, 263, 4)}
        key = "vq_encoder"
    else:
        key = {"motion2text": "m2t_transformer", "text2motion": "t2m_model"}[kind]
        data = {key: model.state_dict()}
    opt = torch.optim.Adam([next(iter(getattr(model, key, model).parameters()))], lr=2e-4)
    data |= {f"opt_{key}": opt.state_dict(), "ep": 300, "total_it": 12345}
    torch.save(data, folder / "model" / "finest.tar")
    if meta:
        (folder / "meta").mkdir()
        dim = 263 if dataset == "t2m" else 251
        np.save(folder / "meta" / "mean.npy", np.linspace(-1, 1, dim).astype(np.float32))
        np.save(folder / "meta" / "std.npy", checkpoint_std(np.linspace(0.5, 1.5, dim)))


def same_weights(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.slow
def test_official_layout_paper_models_load_strictly(tmp_path):
    torch.manual_seed(0)
    cases = [("tokenizer", "VQVAEV3_CB1024_CMT_H1024_NRES3", VQTokenizer(VQConfig.paper())),
             ("motion2text", "M2T_EL4_DL4_NH8_PS", MotionToText(MotionToTextConfig.paper())),
             ("text2motion", "T2M_Seq2Seq_NML1_Ear_SME0_N", TextToMotion(TextToMotionConfig.paper()))]
    for kind, name, model in cases:
        folder = tmp_path / "checkpoints" / "t2m" / name
        write_official(folder, kind, model, meta=kind == "tokenizer")
        ck = checkpoints.load(folder)
        assert ck.kind == kind and ck.official and ck.dataset == "t2m"
        assert same_weights(ck.model, model)
        assert not ck.model.training
        if kind == "tokenizer":
            assert ck.std[0] == pytest.approx(0.5 / 5) and ck.mean.shape == (263,)
        if kind == "text2motion":
            assert ck.model.cfg.official_quirks
    # the registry offers them by name, kinds told by the official names
    entries = registry.discover(tmp_path / "checkpoints")
    assert {e.name: e.kind for e in entries.values()} == {f"t2m/{n}": k for k, n, _ in cases}
    assert registry.tokenizer_for(entries["t2m/M2T_EL4_DL4_NH8_PS"], tmp_path / "checkpoints").name == \
        "t2m/VQVAEV3_CB1024_CMT_H1024_NRES3"


@pytest.mark.slow
def test_official_kit_tokenizer_and_m2t(tmp_path):
    vq, m2t = VQTokenizer(VQConfig.paper("kit")), MotionToText(MotionToTextConfig.paper("kit"))
    write_official(tmp_path / "kit" / "VQVAEV3_CB1024_CMT_H1024_NRES3", "tokenizer", vq, dataset="kit")
    write_official(tmp_path / "kit" / "M2T_EL3_DL3_NH8_PS", "motion2text", m2t, dataset="kit", meta=False)
    assert checkpoints.load(tmp_path / "kit" / "VQVAEV3_CB1024_CMT_H1024_NRES3").model.cfg.dim_pose == 251
    assert len(checkpoints.load(tmp_path / "kit" / "M2T_EL3_DL3_NH8_PS").model.decoder.layer_stack) == 3


@pytest.mark.slow
def test_official_layout_renamed_key_is_named(tmp_path):
    m = MotionToText(MotionToTextConfig.paper())
    folder = tmp_path / "t2m" / "M2T_EL4_DL4_NH8_PS"
    write_official(folder, "motion2text", m, meta=False)
    data = torch.load(folder / "model" / "finest.tar", weights_only=True)
    sd = data["m2t_transformer"]
    sd["decoder.layer_stack.2.enc_attn.w_q.weight"] = sd.pop("decoder.layer_stack.2.enc_attn.w_qs.weight")
    torch.save(data, folder / "model" / "finest.tar")
    with pytest.raises(CheckpointError) as err:
        checkpoints.load(folder)
    msg = str(err.value)
    assert "missing keys 'decoder.layer_stack.2.enc_attn.w_qs.weight'" in msg
    assert "unexpected keys 'decoder.layer_stack.2.enc_attn.w_q.weight'" in msg
    assert "m2t_transformer" in msg and "finest.tar" in msg


@pytest.mark.parametrize("model", [
    VQTokenizer(tiny_vq_config()),
    MotionToText(MotionToTextConfig(n_codes=24, n_words=30, d_model=16, d_inner=32, n_head=2, n_enc_layers=1,
                                    n_dec_layers=1)),
    TextToMotion(TextToMotionConfig(n_codes=24, dim_txt_hid=8, dim_mot_hid=16, official_quirks=False)),
    TextToMotionTransformer(TextToMotionTransformerConfig(n_codes=24, d_model=16, d_inner=32, n_head=2, n_layers=1)),
], ids=lambda m: type(m).__name__)
def test_our_layout_round_trip(tmp_path, model):
    mean = std = None
    if isinstance(model, VQTokenizer):
        mean, std = np.arange(263, dtype=np.float32), np.full(263, 2.0, np.float32)
    folder = checkpoints.save(tmp_path / "ours", model, mean=mean, std=std, opt={"tokenizer_name": "VQ_x"}, ep=3)
    assert (folder / "opt.txt").read_text().startswith(checkpoints.OPT_HEADER)
    ck = checkpoints.load(folder)
    assert not ck.official and ck.model.cfg == model.cfg and same_weights(ck.model, model)
    assert ck.opt["tokenizer_name"] == "VQ_x"
    if mean is not None:
        assert np.array_equal(ck.mean, mean) and np.array_equal(ck.std, std)
    # and it is a plain official-style file: module keys, counters
    data = torch.load(folder / "model" / "finest.tar", weights_only=True)
    assert data["ep"] == 3 and set(data) - {"ep", "total_it"} == set(checkpoints.kind_of(model).modules)


def _saved_m2t(tmp_path):
    m = MotionToText(MotionToTextConfig(n_codes=24, n_words=30, d_model=16, d_inner=32, n_head=2, n_enc_layers=1,
                                        n_dec_layers=1))
    return checkpoints.save(tmp_path / "M2T_small", m)


def _edit(folder, fn):
    path = folder / "model" / "finest.tar"
    data = torch.load(path, weights_only=True)
    fn(data)
    torch.save(data, path)


def test_renamed_key_fails_naming_it(tmp_path):
    folder = _saved_m2t(tmp_path)
    _edit(folder, lambda d: d["m2t_transformer"].__setitem__(
        "trg_word_projection.weight", d["m2t_transformer"].pop("trg_word_prj.weight")))
    with pytest.raises(CheckpointError, match=r"missing keys 'trg_word_prj.weight'.*unexpected keys "
                                              r"'trg_word_projection.weight'"):
        checkpoints.load(folder)


def test_misshaped_key_fails_with_both_shapes(tmp_path):
    folder = _saved_m2t(tmp_path)
    _edit(folder, lambda d: d["m2t_transformer"].__setitem__("encoder.position_enc.positional_encoding",
                                                             torch.zeros(55, 16)))
    with pytest.raises(CheckpointError, match=r"'encoder.position_enc.positional_encoding' is \(55, 16\) in the "
                                              r"file but \(100, 16\) in the model"):
        checkpoints.load(folder)


def test_missing_module_entry_and_extra_key(tmp_path):
    folder = _saved_m2t(tmp_path)
    _edit(folder, lambda d: d["m2t_transformer"].__setitem__("encoder.extra", torch.zeros(1)))
    with pytest.raises(CheckpointError, match="unexpected keys 'encoder.extra'"):
        checkpoints.load(folder)
    _edit(folder, lambda d: d.__setitem__("model", d.pop("m2t_transformer")))
    with pytest.raises(CheckpointError, match="has no 'm2t_transformer' entry"):
        checkpoints.load(folder)


class Payload:
    def __reduce__(self):
        return (print, ("executed",))


class OpensAFile:
    def __reduce__(self):
        return (open, ("/etc/hostname",))


def pickletools_ops(data):
    import pickletools

    return [op.name for op, _, _ in pickletools.genops(data)]


def _refusal(folder):
    with pytest.raises(CheckpointError) as info:
        checkpoints.load(folder)
    return str(info.value)


@pytest.mark.parametrize("payload, asks_for", [(Payload(), "builtins.print"), (OpensAFile(), "io.open")])
def test_pickled_objects_are_refused_naming_the_global_not_run(tmp_path, capsys, payload, asks_for):
    folder = _saved_m2t(tmp_path)
    torch.save({"m2t_transformer": payload}, folder / "model" / "finest.tar")
    msg = _refusal(folder)
    assert f"asks for {asks_for}" in msg and str(folder / "model" / "finest.tar") in msg
    # torch's advice to retry with weights_only=False (which would run the payload) is never passed on
    assert "weights_only=False" not in msg and "likely succeed" not in msg and "\x1b" not in msg
    assert "executed" not in capsys.readouterr().out


def test_hand_written_pickle_asking_for_builtins_open(tmp_path):
    """A torch zip whose data.pkl asks for builtins.open by name (protocol-2 GLOBAL opcode)."""
    import zipfile

    folder = _saved_m2t(tmp_path)
    tar = folder / "model" / "finest.tar"
    with zipfile.ZipFile(tar) as z:
        names = z.namelist()
        prefix = names[0].split("/")[0]
        members = {n: z.read(n) for n in names}
    members[f"{prefix}/data.pkl"] = b"\x80\x02cbuiltins\nopen\nX\r\x00\x00\x00/etc/hostname\x85R."
    assert pickletools_ops(members[f"{prefix}/data.pkl"])[:2] == ["PROTO", "GLOBAL"]
    with zipfile.ZipFile(tar, "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
    msg = _refusal(folder)
    assert "asks for builtins.open" in msg and "weights_only=False" not in msg


def test_corrupt_and_truncated_files_are_named(tmp_path):
    folder = _saved_m2t(tmp_path)
    tar = folder / "model" / "finest.tar"
    good = tar.read_bytes()
    tar.write_bytes(b"\x80\x02garbage" * 10)
    msg = _refusal(folder)
    assert str(tar) in msg and "not a torch checkpoint or is corrupted" in msg and "weights_only" not in msg
    tar.write_bytes(good[: len(good) // 2])
    msg = _refusal(folder)
    assert str(tar) in msg and "weights_only" not in msg and "\x1b" not in msg


def test_colour_codes_and_retry_advice_are_stripped_from_any_message():
    exc = RuntimeError("Weights only load failed. \x1b[1mdo those steps only if you trust the source\x1b[0m\n"
                       "Re-running `torch.load` with `weights_only` set to `False` will likely succeed\n"
                       "\x1b[31msomething odd\x1b[0m")
    msg = checkpoints.load_error_message("x.tar", exc)
    assert "\x1b" not in msg and "likely succeed" not in msg and "something odd" in msg


def test_missing_files_and_bad_opt(tmp_path):
    with pytest.raises(CheckpointError, match="not a folder"):
        checkpoints.load(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="opt.txt"):
        checkpoints.load(tmp_path / "empty")
    folder = _saved_m2t(tmp_path)
    (folder / "opt.txt").write_text(checkpoints.OPT_HEADER + "\nthis line has no colon\n")
    with pytest.raises(CheckpointError, match="line 2: expected 'key: value'"):
        checkpoints.load(folder)
    (folder / "opt.txt").write_text("model_kind: motion2text\nn_codes: 24\n")
    with pytest.raises(CheckpointError, match="'n_words' is missing"):
        checkpoints.load(folder)


def test_tokenizer_needs_its_meta(tmp_path):
    folder = checkpoints.save(tmp_path / "VQ", VQTokenizer(tiny_vq_config()), mean=np.zeros(263), std=np.ones(263))
    (folder / "meta" / "std.npy").unlink()
    with pytest.raises(CheckpointError, match="std.npy"):
        checkpoints.load(folder)
    with pytest.raises(ValueError, match="mean and std"):
        checkpoints.save(tmp_path / "VQ2", VQTokenizer(tiny_vq_config()))


@pytest.mark.slow
def test_kind_checked_and_unknown_names_told_by_keys(tmp_path):
    folder = _saved_m2t(tmp_path)
    with pytest.raises(CheckpointError, match="is a motion2text checkpoint, not a tokenizer"):
        checkpoints.load(folder, kind="tokenizer")
    # an official-style folder with an unfamiliar name: the module keys tell the kind
    m = MotionToText(MotionToTextConfig.demo())
    odd = tmp_path / "t2m" / "my_m2t"
    (odd / "model").mkdir(parents=True)
    (odd / "opt.txt").write_text("name: my_m2t\ndataset_name: t2m\n")
    torch.save({"m2t_transformer": m.state_dict()}, odd / "model" / "finest.tar")
    with pytest.raises(CheckpointError, match="does not match the model"):  # official → paper preset
        checkpoints.load(odd)


def test_read_opt_types(tmp_path):
    p = tmp_path / "opt.txt"
    p.write_text(OFFICIAL_OPT.format(dataset="kit", name="X") + "\n")
    opt = checkpoints.read_opt(p)
    assert opt["batch_size"] == 64 and opt["lr"] == 0.0002 and opt["is_train"] is True
    assert opt["dataset_name"] == "kit" and opt["checkpoints_dir"] == "./checkpoints"


# --- registry ---------------------------------------------------------------------------------------------

def test_registry_discovers_by_name(registry_root):
    entries = registry.discover()
    assert {n: e.kind for n, e in entries.items() if not n.startswith("demo/")} == {
        "t2m/M2T_tiny": "motion2text", "t2m/T2M_tiny": "text2motion", "t2m/VQ_tiny": "tokenizer"}
    assert registry.find("t2m/M2T_tiny").path == registry_root / "t2m" / "M2T_tiny"
    assert registry.find("M2T_tiny").name == "t2m/M2T_tiny"  # last part, unique
    assert registry.tokenizer_for(entries["t2m/T2M_tiny"]).name == "t2m/VQ_tiny"
    assert registry.glove_dir_for(entries["t2m/T2M_tiny"]) == registry_root / "glove"


def test_registry_unknown_name_lists_what_exists(registry_root):
    with pytest.raises(CheckpointError) as err:
        registry.find("t2m/M2T_EL4_DL4_NH8_PS")
    msg = str(err.value)
    assert "no checkpoint called 't2m/M2T_EL4_DL4_NH8_PS'" in msg and "MOTIONEVAL_CHECKPOINTS" in msg
    for name in ("t2m/M2T_tiny (motion2text)", "t2m/T2M_tiny (text2motion)", "t2m/VQ_tiny (tokenizer)"):
        assert name in msg
    with pytest.raises(CheckpointError, match="is a text2motion, not a motion2text; motion2text checkpoints "
                                              "available: t2m/M2T_tiny"):
        registry.find("T2M_tiny", kind="motion2text")


def test_registry_ambiguous_and_empty(tmp_path, tiny_root, monkeypatch):
    import shutil
    shutil.copytree(tiny_root / "t2m", tmp_path / "t2m")
    shutil.copytree(tiny_root / "t2m", tmp_path / "kit")
    with pytest.raises(CheckpointError, match="ambiguous"):
        registry.find("M2T_tiny", root=tmp_path)
    assert registry.find("kit/M2T_tiny", root=tmp_path).path == tmp_path / "kit" / "M2T_tiny"
    assert registry.discover(tmp_path / "none") == {}
    with pytest.raises(CheckpointError, match="available: none"):
        registry.find("anything", root=tmp_path / "none")


def test_registry_default_root(monkeypatch):
    monkeypatch.delenv("MOTIONEVAL_CHECKPOINTS", raising=False)
    assert registry.checkpoints_root().parts[-2:] == ("var", "checkpoints")


def test_registry_tokenizer_and_glove_errors(tmp_path, tiny_root, monkeypatch):
    import shutil
    shutil.copytree(tiny_root / "t2m" / "M2T_tiny", tmp_path / "t2m" / "M2T_tiny")
    entry = registry.find("M2T_tiny", root=tmp_path)
    with pytest.raises(CheckpointError, match="its tokenizer 'VQ_tiny'.*tokenizers available: none"):
        registry.tokenizer_for(entry, tmp_path)
    with pytest.raises(CheckpointError, match="no word vectors.*MOTIONEVAL_GLOVE"):
        registry.glove_dir_for(entry, tmp_path)
    monkeypatch.setenv("MOTIONEVAL_GLOVE", str(tiny_root / "glove"))
    assert registry.glove_dir_for(entry, tmp_path) == tiny_root / "glove"
