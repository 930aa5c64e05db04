"""A small corpus written through the project's feature pipeline and read back through its data-set reader."""
import json

import numpy as np
import pytest

from worker.motion.dataset import MotionTextDataset, read_split, read_text_file
from worker.motion.features import feature_slices, features_to_joints
from worker.motion.synth.__main__ import main
from worker.motion.synth.corpus import block_averaged_std, write_corpus
from worker.motion.text import WordVectorizer

N = 12
pytestmark = pytest.mark.slow  # spaCy start-up and two corpus writes: ~15 s


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    stats = write_corpus(root / "a", N, seed=3, progress=False, jobs=1)
    return root, stats


@pytest.fixture(scope="module")
def corpus_cli(corpus):
    root, _ = corpus
    rc = main(["--out", str(root / "b"), "--clips", str(N), "--seed", "3", "--jobs", "2", "--no-progress"])
    assert rc == 0
    return root / "b"


def _ids(path):
    return [i for i, _ in read_split(path)]


def test_layout_and_splits(corpus):
    root, stats = corpus
    a = root / "a"
    names = [f"{i:06d}" for i in range(N)]
    assert _ids(a / "all.txt") == names
    train, val, test = (_ids(a / f"{s}.txt") for s in ("train", "val", "test"))
    assert sorted(train + val + test) == names and len(set(train) | set(val) | set(test)) == N
    assert (len(train), len(val), len(test)) == (10, 1, 1)
    assert sorted(_ids(a / "train_val.txt")) == sorted(train + val)
    assert stats["splits"] == {"train": 10, "val": 1, "test": 1}
    for n in names:
        assert (a / "new_joints" / f"{n}.npy").is_file() and (a / "new_joint_vecs" / f"{n}.npy").is_file()


def test_read_back_through_the_reader(corpus):
    root, _ = corpus
    a = root / "a"
    vec = WordVectorizer(a / "glove")
    for split in ("train", "val", "test"):
        ids = _ids(a / f"{split}.txt")
        ds = MotionTextDataset(a, split, vectorizer=vec)
        assert sorted(s.name for s in ds.samples) == sorted(ids)  # every clip passes the official length filter
        for s in ds.samples:
            assert s.motion.shape[1] == 263 and s.motion.dtype == np.float32 and 40 <= len(s.motion) < 200
            assert len(s.captions) == 3 and all(c.whole_clip and c.tokens for c in s.captions)
            joints = np.load(a / "new_joints" / f"{s.name}.npy")
            assert joints.shape == (len(s.motion), 22, 3)
            assert np.abs(features_to_joints(s.motion) - joints).max() < 1e-6
        item = ds.eval_item(0, np.random.default_rng(0))
        assert item.word_embs.shape == (22, 300) and item.motion.shape == (196, 263)


def test_texts_are_tagged_like_the_official_files(corpus):
    root, _ = corpus
    caps = read_text_file(root / "a" / "texts" / "000000.txt")
    assert len(caps) == 3
    for c in caps:
        assert all("/" in t for t in c.tokens)
        assert {t.rsplit("/", 1)[1] for t in c.tokens} <= {"DET", "NOUN", "VERB", "ADP", "NUM", "AUX", "PRON", "ADJ",
                                                            "ADV", "CCONJ", "SCONJ", "PART", "PROPN", "INTJ", "X"}


def test_mean_std_the_official_way(corpus):
    root, _ = corpus
    a = root / "a"
    feats = np.concatenate([np.load(a / "new_joint_vecs" / f"{i:06d}.npy") for i in range(N)]).astype(np.float64)
    mean, std = np.load(a / "Mean.npy"), np.load(a / "Std.npy")
    assert mean.shape == std.shape == (263,) and mean.dtype == std.dtype == np.float32
    assert np.allclose(mean, feats.mean(axis=0), atol=1e-6)
    assert np.allclose(std, block_averaged_std(feats.std(axis=0)), rtol=1e-5)
    for sl in feature_slices().values():
        assert np.ptp(std[sl]) == 0  # one value per block


def test_word_vectors_cover_the_corpus(corpus):
    root, stats = corpus
    a = root / "a"
    vec = WordVectorizer(a / "glove")
    assert vec.words[:3] == ["sos", "eos", "unk"] and vec.dim == 300
    for i in range(N):
        for c in read_text_file(a / "texts" / f"{i:06d}.txt"):
            assert all(w in vec for w in c.words)
    assert stats["word_vectors"]["words"] == len(vec.words)


def test_stats(corpus):
    root, stats = corpus
    on_disk = json.loads((root / "a" / "corpus_stats.json").read_text())
    assert on_disk == stats
    assert stats["clips"] == N and sum(stats["primitives_per_clip"].values()) == N
    p = stats["physical"]
    assert p["skate_cm_s"] < 8 and p["skate_ratio"] < 0.08 and p["contact_joint_frames"] > 0
    assert p["bone_length_std_max_m"] < 1e-5 and p["min_joint_height_m"] > -1e-3
    c = stats["captions"]
    assert c["total"] == 3 * N and c["distinct"] <= c["total"] and c["vocabulary_corpus"] > 30
    assert stats["timing"]["seconds"] > 0


def test_same_seed_same_bytes_whatever_the_jobs(corpus, corpus_cli, capsys):
    root, _ = corpus
    a, b = root / "a", corpus_cli
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    for rel in files_a:
        if rel.name == "corpus_stats.json":
            sa, sb = (json.loads((d / rel).read_text()) for d in (a, b))
            sa.pop("timing"), sb.pop("timing")
            assert sa == sb
        else:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_cli_reports(tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--clips", "2", "--jobs", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "wrote 2 clips" in out and "foot skate" in out and "time:" in out and "distinct" in out
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--clips", "0"])
