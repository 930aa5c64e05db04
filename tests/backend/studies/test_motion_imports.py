"""Motion imports (.npy joints or features, .zip of them): validation through the motion core, stored
clips, and precise errors that store nothing."""
import hashlib
import io
import pickle
import zipfile

import numpy as np
import pytest

from backend.studies.models import Candidate, Item, MotionClip, System

from .helpers import confirm, problems, snapshot, upload
from .motion_files import fk_joints, npy_bytes, zip_bytes

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture
def cap(make_study):
    return make_study(slug="cap", kind="caption_ranking", candidates_per_item=2)


@pytest.fixture
def mot(make_study):
    return make_study(slug="mot", kind="motion_ranking", candidates_per_item=3)


def stored_joints(clip: MotionClip) -> np.ndarray:
    with clip.joints.open("rb") as fh:
        return np.load(io.BytesIO(fh.read()), allow_pickle=False)


def test_single_npy_creates_an_item_with_its_motion(rc, cap):
    joints = fk_joints(40)
    r = upload(rc, "cap", "000021.npy", npy_bytes(joints))
    assert r.status_code == 200, problems(r)
    plan = r.context["plan"]
    assert list(plan.items) == ["000021"] and snapshot() == (0, 0, 0, 0)
    assert "40 frames × 22 joints, 2.0 s at 20 fps (joints)" in r.content.decode()
    confirm(rc, "cap", r)
    item = Item.objects.get()
    clip = item.motion
    assert (item.external_id, clip.n_frames, clip.n_joints, clip.fps, clip.skeleton) == ("000021", 40, 22, 20.0, "humanml3d")
    assert clip.source == "000021.npy"
    data = clip.joints.open("rb").read()
    assert clip.sha256 == hashlib.sha256(data).hexdigest()
    np.testing.assert_array_equal(stored_joints(clip), joints)
    assert "000021" not in clip.joints.name  # stored names are opaque


def test_zip_of_motions_and_captions_in_one_go(rc, cap):
    feats_src = fk_joints(41, seed=2)
    from worker.motion.features import joints_to_features

    feats = joints_to_features(feats_src)
    data = zip_bytes({
        "batch/000021.npy": npy_bytes(fk_joints(40)),
        "batch/000022.npy": npy_bytes(feats.astype(np.float32)),
        "batch/captions.csv": b"item_id,system,caption\n000021,ground_truth,walks\n000021,tm2t,strolls\n"
                              b"000022,ground_truth,runs\n000022,tm2t,jogs\n",
        "__MACOSX/._000021.npy": b"junk",
        ".DS_Store": b"junk",
    })
    r = upload(rc, "cap", "batch.zip", data)
    assert r.status_code == 200, problems(r)
    plan = r.context["plan"]
    assert plan.counts() == {"items": 2, "candidates": 4, "systems": 2, "clips": 2, "item_motions": 0}
    preview = sorted((c.item_id, c.system, c.text) for c in plan.candidates)
    assert snapshot() == (0, 0, 0, 0)
    confirm(rc, "cap", r)
    assert sorted(Candidate.objects.values_list("item__external_id", "system__name", "text")) == preview
    item = Item.objects.get(external_id="000022")
    assert item.motion.n_frames == 40 and item.motion.features.name  # features kept beside the joints
    assert item.motion.source == "batch.zip: batch/000022.npy"


def test_motion_ranking_candidates_and_ground_truth(rc, mot):
    data = zip_bytes({
        "items.csv": b"item_id,text\nd1,a person walks forward\n",
        "d1.npy": npy_bytes(fk_joints(30, seed=1)),
        "d1__tm2t.npy": npy_bytes(fk_joints(32, seed=2)),
        "d1__t2m.npy": npy_bytes(fk_joints(34, seed=3)),
    })
    r = upload(rc, "mot", "m.zip", data)
    assert r.status_code == 200, problems(r)
    confirm(rc, "mot", r)
    item = Item.objects.get()
    assert item.text == "a person walks forward" and item.motion is None
    got = sorted((c.system.name, c.system.kind, c.motion.n_frames) for c in item.candidates.all())
    assert got == [("ground_truth", "ground_truth", 30), ("t2m", "imported", 34), ("tm2t", "imported", 32)]


def test_kit_joints_are_accepted_with_kit_fps(rc, cap):
    r = upload(rc, "cap", "k1.npy", npy_bytes(fk_joints(25, n_joints=21)))
    assert r.status_code == 200, problems(r)
    confirm(rc, "cap", r)
    clip = MotionClip.objects.get()
    assert (clip.n_joints, clip.fps, clip.skeleton) == (21, 12.5, "kit")


def nan_clip():
    j = fk_joints(10)
    j[3, 4, 1] = np.nan
    return npy_bytes(j)


def inf_features():
    f = np.zeros((10, 263), np.float32)
    f[2, 7] = np.inf
    return npy_bytes(f)


@pytest.mark.parametrize("name, data, expected", [
    ("a.npy", npy_bytes(np.zeros((10, 24, 3), np.float32)), "joints must have 22 (HumanML3D) or 21 (KIT-ML) joints; got 24"),
    ("a.npy", npy_bytes(np.zeros((10, 100), np.float32)), "features must have 263 (HumanML3D) or 251 (KIT-ML) dimensions; got 100"),
    ("a.npy", npy_bytes(np.zeros(10, np.float32)), "array of shape (10,): expected joints (T, 22, 3)"),
    ("a.npy", nan_clip(), "joints contain NaN values (first at frame 3)"),
    ("a.npy", inf_features(), "features contain NaN or infinite values (first at frame 2, dim 7)"),
    ("a.npy", npy_bytes(np.array([{"x": 1}], dtype=object), allow_pickle=True), "pickled object array"),
    ("a.npy", pickle.dumps({"joints": [1, 2, 3]}), "Python pickle; pickled payloads are refused"),
    ("a.npy", npy_bytes(fk_joints(10))[:-50], "is truncated"),
    ("a.npy", npy_bytes(fk_joints(10) * 100), "this looks like centimetres: divide by 100"),
    ("a.npy", b"item_id,text\n", "not a NumPy .npy/.npz file"),
    ("a b.npy", npy_bytes(fk_joints(10)), "item_id “a b” may only contain letters"),
    ("a__tm2t.npy", npy_bytes(fk_joints(10)), "belongs to a motion-ranking study"),
])
def test_bad_motion_files_store_nothing(rc, cap, name, data, expected):
    r = upload(rc, "cap", name, data)
    assert r.status_code == 400
    found = problems(r)
    assert any(expected in p for p in found), found
    assert found[0].startswith(f"{name}: ")
    assert snapshot() == (0, 0, 0, 0) and not MotionClip.objects.exists()


def test_second_motion_for_an_item_is_refused(rc, cap):
    r = upload(rc, "cap", "000021.npy", npy_bytes(fk_joints(10)))
    confirm(rc, "cap", r)
    r = upload(rc, "cap", "000021.npy", npy_bytes(fk_joints(12)))
    assert "item “000021” already has a motion" in problems(r)[0]
    data = zip_bytes({"x/000030.npy": npy_bytes(fk_joints(10)), "y/000030.npy": npy_bytes(fk_joints(10))})
    r = upload(rc, "cap", "dup.zip", data)
    assert problems(r) == ["dup.zip: y/000030.npy: same file name as x/000030.npy: every member needs a unique name"]
    assert MotionClip.objects.count() == 1


def test_zip_errors_store_nothing(rc, mot, settings):
    r = upload(rc, "mot", "bad.zip", b"PK\x03\x04 definitely not a zip")
    assert problems(r) == ["bad.zip: not a valid zip archive"]
    data = zip_bytes({"d1__tm2t.npy": npy_bytes(fk_joints(10)), "notes.txt": b"hi", "inner.zip": b"PK"})
    found = problems(upload(rc, "mot", "m.zip", data))
    assert "m.zip: notes.txt: unexpected file: a zip holds <item_id>.npy, <item_id>__<system>.npy and .csv/.json tables" in found
    assert any(p.startswith("m.zip: inner.zip: a nested zip is not supported") for p in found)
    assert any("unknown item “d1”" in p and "import its description" in p for p in found)
    assert snapshot() == (0, 0, 0, 0)


def test_zip_bomb_is_refused_before_unpacking(rc, mot, settings):
    settings.MAX_UPLOAD_BYTES = 200_000
    bomb = zip_bytes({f"d{i}__s.npy": b"\0" * 150_000 for i in range(8)})  # 1.2 MB unpacked, ~10 kB packed
    assert len(bomb) < 20_000
    r = upload(rc, "mot", "bomb.zip", bomb)
    found = problems(r)
    assert found == [("bomb.zip: unpacks to 1.1 MiB, more than the 0.8 MiB allowed (zip-bomb guard): split it into "
                     "smaller zips")]
    one = zip_bytes({"d1__s.npy": b"\0" * 300_000})
    found = problems(upload(rc, "mot", "one.zip", one))
    assert found == ["one.zip: d1__s.npy: unpacks to 0.3 MiB; a file may have at most 0.2 MiB"]
    assert snapshot() == (0, 0, 0, 0)


def test_lying_zip_header_is_caught(rc, mot):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("d1__s.npy", npy_bytes(fk_joints(10)))
    raw = bytearray(buf.getvalue())
    # Shrink the declared uncompressed size in the central directory: the reader must not trust it.
    cd = raw.rfind(b"PK\x01\x02")
    raw[cd + 24: cd + 28] = (10).to_bytes(4, "little")
    found = problems(upload(rc, "mot", "lie.zip", bytes(raw)))
    assert found == ["lie.zip: d1__s.npy: cannot be unpacked: Bad CRC-32 for file 'd1__s.npy'"]
    assert snapshot() == (0, 0, 0, 0)


def test_invalid_features_that_decode_to_garbage(rc, cap):
    feats = np.full((10, 263), 50.0, np.float32)
    found = problems(upload(rc, "cap", "g.npy", npy_bytes(feats)))
    assert found and "the features do not decode to a usable motion" in found[0]


def test_motion_candidate_count_and_duplicates(rc, mot):
    upl = upload(rc, "mot", "i.csv", b"item_id,text\nd1,walk\n")
    confirm(rc, "mot", upl)
    files = {f"d1__s{i}.npy": npy_bytes(fk_joints(10, seed=i)) for i in range(4)}
    found = problems(upload(rc, "mot", "m.zip", zip_bytes(files)))
    assert any("item “d1” would have 4 candidates, but the study shows 3 per item" in p for p in found), found
    files = {"d1.npy": npy_bytes(fk_joints(10)), "d1__ground_truth.npy": npy_bytes(fk_joints(10))}
    found = problems(upload(rc, "mot", "m.zip", zip_bytes(files)))
    assert any("duplicate of m.zip: d1.npy" in p for p in found), found
    assert Candidate.objects.count() == 0 and MotionClip.objects.count() == 0


def test_attention_system_names_are_reserved(rc, mot):
    System.objects.create(name="distractor", kind="attention")
    confirm(rc, "mot", upload(rc, "mot", "i.csv", b"item_id,text\nd1,walk\n"))
    found = problems(upload(rc, "mot", "d1__distractor.npy", npy_bytes(fk_joints(10))))
    assert found == ["d1__distractor.npy: system name “distractor” is reserved for attention-check distractors"]


def test_oversized_motion_upload(rc, cap, settings):
    data = npy_bytes(fk_joints(200))
    settings.MAX_UPLOAD_BYTES = len(data) - 1
    r = upload(rc, "cap", "big.npy", data)
    assert r.status_code == 400 and "MAX_UPLOAD_BYTES" in r.context["form"].errors["file"][0]
    assert MotionClip.objects.count() == 0


def test_kit_features_become_kit_joints(rc, cap):
    from worker.motion.features import joints_to_features
    from worker.motion.skeleton import KIT

    feats = joints_to_features(fk_joints(30, n_joints=21), KIT)
    assert feats.shape[1] == 251
    r = upload(rc, "cap", "k2.npy", npy_bytes(feats.astype(np.float32)))
    assert r.status_code == 200, problems(r)
    assert "251-dim features → joints" in r.content.decode()
    confirm(rc, "cap", r)
    clip = MotionClip.objects.get()
    assert (clip.n_joints, clip.fps, clip.n_frames) == (21, 12.5, 29)
    # Features are canonical (floor, facing), so compare what survives: the motion's bone lengths.
    got, src = stored_joints(clip), fk_joints(30, n_joints=21)
    parents = KIT.parents[1:]
    bones = lambda j: np.linalg.norm(j[:, 1:] - j[:, parents], axis=-1)
    np.testing.assert_allclose(bones(got).mean(0), bones(src).mean(0), atol=0.02)


def test_import_now_for_scripts(cap):
    from backend.studies.imports.applying import ImportProblems, import_now

    counts = import_now(cap, "000021.npy", npy_bytes(fk_joints(10)))
    assert counts["items"] == 1 and Item.objects.count() == 1
    with pytest.raises(ImportProblems, match="already has a motion"):
        import_now(cap, "000021.npy", npy_bytes(fk_joints(10)))
    assert MotionClip.objects.count() == 1
