import numpy as np
import pytest

from worker.motion.dataset import (
    DatasetError,
    MotionTextDataset,
    checkpoint_std,
    crop_length,
    frame_slice,
    load_checkpoint_meta,
    load_stats,
    normalise,
    parse_text_line,
    read_text_file,
    read_token_file,
    text_tensors,
    token_segment_name,
    token_slice,
)

RNG = np.random.default_rng(0)


def _write_layout(root, lengths=(60, 120, 30, 199, 200), texts=None, dim=263):
    (root / "new_joint_vecs").mkdir(parents=True)
    (root / "texts").mkdir()
    ids = [f"{i:06d}" for i in range(len(lengths))]
    for cid, n in zip(ids, lengths):
        np.save(root / "new_joint_vecs" / f"{cid}.npy", RNG.normal(size=(n, dim)).astype(np.float32))
        lines = (texts or {}).get(cid, ["a man walks forward.#a/DET man/NOUN walk/VERB forward/ADV#0.0#0.0",
                                       "someone walks.#someone/PRON walk/VERB#0.0#0.0"])
        (root / "texts" / f"{cid}.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (root / "train.txt").write_text("\n".join(ids) + "\n")
    np.save(root / "Mean.npy", np.zeros(dim, np.float32))
    np.save(root / "Std.npy", np.ones(dim, np.float32) * 2)
    return ids


def test_parse_text_line():
    c = parse_text_line("a person jumps.#a/DET person/NOUN jump/VERB#nan#nan\n")
    assert c.caption == "a person jumps." and c.tokens == ["a/DET", "person/NOUN", "jump/VERB"]
    assert c.whole_clip and c.words == ["a", "person", "jump"]
    c = parse_text_line("he waves#he/PRON wave/VERB#1.5#4.25")
    assert (c.start, c.end) == (1.5, 4.25) and not c.whole_clip
    assert frame_slice(1.5, 4.25) == slice(30, 85) and token_slice(1.5, 4.25) == slice(7, 21)


@pytest.mark.parametrize("line, msg", [
    ("a man walks#a/DET man/NOUN", "truncated caption line"),
    ("a man walks", "truncated"),
    ("#a/DET#0#0", "empty caption"),
    ("walks#walk#0#0", "word/POS"),
    ("walks#walk/VERB#zero#0", "numbers of seconds"),
    ("walks#walk/VERB#-1#0", "non-negative"),
])
def test_bad_caption_lines(line, msg):
    with pytest.raises(DatasetError, match=rf"x\.txt, line 7: .*{msg}"):
        parse_text_line(line, path="x.txt", lineno=7)


def test_text_file_errors(tmp_path):
    p = tmp_path / "000001.txt"
    p.write_bytes(b"ok#ok/ADJ#0#0\nbad \xff line#bad/ADJ#0#0\n")
    with pytest.raises(DatasetError, match=r"000001\.txt, line 2: not UTF-8"):
        read_text_file(p)
    p.write_text("\n  \n")
    with pytest.raises(DatasetError, match=r"000001\.txt, line 1: caption file is empty"):
        read_text_file(p)
    p.write_text("fine#fine/ADJ#0#0\ncut off#cut/VERB off/ADP\n")
    with pytest.raises(DatasetError, match=r"000001\.txt, line 2: truncated"):
        read_text_file(p)


def test_dataset_filters_and_segments(tmp_path):
    texts = {"000001": ["whole#whole/ADJ#0.0#0.0", "segment one#segment/NOUN one/NUM#0.5#3.0",
                        "too short#short/ADJ#0.0#1.0", "segment two#segment/NOUN two/NUM#1.0#5.5"],
             "000002": ["short clip#short/ADJ clip/NOUN#0#0"],
             "000000": ["only a segment#segment/NOUN#0#2.5"]}
    _write_layout(tmp_path, texts=texts)
    ds = MotionTextDataset(tmp_path, "train")
    names = [s.name for s in ds]
    # 000000: segment kept, no whole-clip caption -> no whole sample; 000001: 2 segments + clip;
    # 000002 (30 frames) and 000004 (200 frames) dropped; 000003 (199) kept
    assert names == ["A_000000", "A_000001", "B_000001", "000001", "000003"]
    assert ds["A_000001"].length == 50 and ds["B_000001"].length == 90
    assert ds["A_000001"].captions[0].caption == "segment one"
    assert [c.caption for c in ds["000001"].captions] == ["whole"]
    assert ds.skipped == {"clip_length": 2, "segment_length": 1, "no_whole_clip_caption": 1}
    assert ds.skeleton.name == "humanml3d" and ds.min_motion_len == 40


def test_eval_item_crop_and_normalisation(tmp_path):
    _write_layout(tmp_path)
    ds = MotionTextDataset(tmp_path, "train")
    item = ds.eval_item("000003", np.random.default_rng(1), coin="double", start=3)
    assert item.m_length == (199 // 4 - 1) * 4 == 192
    assert item.motion.shape == (196, 263)
    np.testing.assert_allclose(item.motion[:192], ds["000003"].motion[3:195] / 2.0, rtol=1e-6)
    assert not item.motion[192:].any()
    assert item.sent_len == 6 and item.tokens.startswith("sos/OTHER_a/DET")
    for seed in range(20):
        it = ds.eval_item(0, np.random.default_rng(seed))
        assert it.m_length in (56, 60) and it.m_length % 4 == 0
    assert crop_length(199, "single") == 196


def test_text_tensors_rules():
    out = text_tensors(["a/DET", "man/NOUN"])
    assert out["sent_len"] == 4 and len(out["tokens"]) == 22
    assert out["tokens"][:4] == ["sos/OTHER", "a/DET", "man/NOUN", "eos/OTHER"]
    assert out["tokens"][4:] == ["unk/OTHER"] * 18
    long = [f"w{i}/NOUN" for i in range(25)]
    out = text_tensors(long)
    assert out["sent_len"] == 22 and out["tokens"][-1] == "eos/OTHER" and out["tokens"][20] == "w19/NOUN"
    out = text_tensors(long[:19])
    assert out["sent_len"] == 21 and out["tokens"][-1] == "unk/OTHER"
    out = text_tensors(long[:20])
    assert out["sent_len"] == 22


def test_dataset_errors(tmp_path):
    ids = _write_layout(tmp_path / "a")
    # missing split id
    with open(tmp_path / "a" / "train.txt", "a") as fh:
        fh.write("999999\n")
    with pytest.raises(DatasetError, match=r"train\.txt, line 6: split id '999999' has no new_joint_vecs"):
        MotionTextDataset(tmp_path / "a")
    # wrong-length feature rows
    ids = _write_layout(tmp_path / "b")
    np.save(tmp_path / "b" / "new_joint_vecs" / f"{ids[1]}.npy", np.zeros((60, 262), np.float32))
    with pytest.raises(DatasetError, match=r"000001\.npy: feature rows have 262 values, expected 263 "
                                           r"\(listed in train\.txt line 2\)"):
        MotionTextDataset(tmp_path / "b")
    # missing text file
    ids = _write_layout(tmp_path / "c")
    (tmp_path / "c" / "texts" / f"{ids[0]}.txt").unlink()
    with pytest.raises(DatasetError, match=r"train\.txt, line 1: .*texts/000000\.txt"):
        MotionTextDataset(tmp_path / "c")
    # empty text file, non-UTF-8, truncated line
    for bad, msg in [(b"", "caption file is empty"), (b"caf\xe9#x/NOUN#0#0\n", "line 1: not UTF-8"),
                     (b"ok#ok/ADJ#0#0\ntrunc#trunc/ADJ#0", "line 2: truncated")]:
        root = tmp_path / f"d{len(bad)}"
        ids = _write_layout(root)
        (root / "texts" / f"{ids[1]}.txt").write_bytes(bad)
        with pytest.raises(DatasetError, match=msg):
            MotionTextDataset(root)
    # empty split, NaN rows, truncated feature file
    root = tmp_path / "e"
    ids = _write_layout(root)
    (root / "train.txt").write_text("\n")
    with pytest.raises(DatasetError, match="lists no ids"):
        MotionTextDataset(root)
    (root / "train.txt").write_text("\n".join(ids))
    bad = np.zeros((60, 263), np.float32)
    bad[5, 3] = np.nan
    np.save(root / "new_joint_vecs" / f"{ids[0]}.npy", bad)
    with pytest.raises(DatasetError, match="row 5 holds NaN"):
        MotionTextDataset(root)
    p = root / "new_joint_vecs" / f"{ids[0]}.npy"
    np.save(p, np.zeros((60, 263), np.float32))
    p.write_bytes(p.read_bytes()[:-100])
    with pytest.raises(Exception, match=r"000000\.npy.*truncated"):
        MotionTextDataset(root)
    with pytest.raises(DatasetError, match="split file not found"):
        MotionTextDataset(root, "nosuchsplit")


def test_kit_layout_and_stats(tmp_path):
    _write_layout(tmp_path, lengths=(30, 20), dim=251)
    ds = MotionTextDataset(tmp_path)
    assert ds.skeleton.name == "kit" and ds.min_motion_len == 24 and len(ds) == 1
    mean, _std = load_stats(tmp_path)
    assert mean.shape == (251,)


def test_checkpoint_meta(tmp_path):
    std = np.arange(1, 264, dtype=np.float32)
    meta = checkpoint_std(std)
    np.testing.assert_allclose(meta[:4], std[:4] / 5)
    np.testing.assert_allclose(meta[259:], std[259:] / 5)
    np.testing.assert_array_equal(meta[4:259], std[4:259])
    (tmp_path / "meta").mkdir()
    np.save(tmp_path / "meta" / "mean.npy", np.zeros(263, np.float32))
    np.save(tmp_path / "meta" / "std.npy", meta)
    m, s = load_checkpoint_meta(tmp_path)
    np.testing.assert_array_equal(s, meta)
    x = np.ones((3, 263))
    np.testing.assert_allclose(normalise(x, m, s)[0, 0], 5.0)
    np.save(tmp_path / "meta" / "std.npy", np.ones(10))
    with pytest.raises(DatasetError, match="std.npy"):
        load_checkpoint_meta(tmp_path)


def test_non_strict_collects_problems(tmp_path):
    ids = _write_layout(tmp_path)
    (tmp_path / "texts" / f"{ids[0]}.txt").write_text("good#good/ADJ#0#0\nbad line\n")
    (tmp_path / "texts" / f"{ids[1]}.txt").write_bytes(b"\xff\xfe")
    ds = MotionTextDataset(tmp_path, strict=False)
    assert [s.name for s in ds] == ["000000", "000003"]
    assert len(ds.problems) == 2 and "000000.txt, line 2: truncated" in ds.problems[0]
    assert "not UTF-8" in ds.problems[1]


def test_joints_and_token_files(tmp_path):
    ids = _write_layout(tmp_path)
    ds = MotionTextDataset(tmp_path)
    (tmp_path / "new_joints").mkdir()
    np.save(tmp_path / "new_joints" / f"{ids[0]}.npy", np.zeros((60, 66), np.float32))
    assert ds.load_joints(ids[0]).shape == (60, 22, 3)
    np.save(tmp_path / "new_joints" / f"{ids[1]}.npy", np.zeros((60, 21, 3), np.float32))
    with pytest.raises(DatasetError, match=r"000001\.npy: joints must have shape \(T, 22, 3\)"):
        ds.load_joints(ids[1])
    with pytest.raises(DatasetError, match="no new_joints/000002.npy"):
        ds.load_joints(ids[2])
    p = tmp_path / "tok.txt"
    p.write_text("1 2 3\n4 5\n")
    assert read_token_file(p) == [[1, 2, 3], [4, 5]]
    p.write_text("1 2 3\n4 x\n")
    with pytest.raises(DatasetError, match=r"tok\.txt, line 2: motion tokens must be integers"):
        read_token_file(p)
    p.write_text("1 2 1024\n")
    with pytest.raises(DatasetError, match="outside the codebook"):
        read_token_file(p)
    assert token_segment_name("000001", 1.5, 3.0) == "000001_1.500000_3.000000"
