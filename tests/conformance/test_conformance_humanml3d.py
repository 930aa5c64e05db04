"""Conformance against real HumanML3D files in $MOTIONEVAL_REFERENCE/humanml3d (docs/motion-core.md).

Skipped with a reason where the folder is absent; MOTIONEVAL_REFERENCE overrides its location."""
import numpy as np
import pytest

from worker.motion.conformance import CLIP, humanml3d_dir
from worker.motion.features import (
    feature_slices,
    features_to_joints,
    joints_to_features,
    mirror_features,
    mirror_joints,
)
from worker.motion.skeleton import HUMANML3D

pytestmark = pytest.mark.conformance

REF = humanml3d_dir()
if not (REF / f"new_joints__{CLIP}.npy").is_file():
    pytest.skip(f"HumanML3D reference files not found in {REF} (set MOTIONEVAL_REFERENCE to the folder that "
                f"holds humanml3d/)", allow_module_level=True)


def _load(name):
    return np.load(REF / name, allow_pickle=False)


@pytest.fixture(scope="module")
def ref():
    return {
        "joints": _load(f"new_joints__{CLIP}.npy"),
        "vecs": _load(f"new_joint_vecs__{CLIP}.npy"),
        "official": _load(f"process_file__new_joints__{CLIP}.npy"),
        "mean": _load("Mean.npy"),
        "std": _load("Std.npy"),
    }


def test_features_to_joints_reproduces_new_joints(ref):
    out = features_to_joints(ref["vecs"])
    assert out.shape == ref["joints"].shape == (170, 22, 3)
    assert np.abs(out - ref["joints"]).max() < 1e-5


@pytest.mark.parametrize("block", list(feature_slices(HUMANML3D)))
def test_joints_to_features_matches_process_file(ref, block):
    mine = joints_to_features(ref["joints"])
    assert mine.shape == ref["official"].shape == (169, 263)
    sl = feature_slices(HUMANML3D)[block]
    err = np.abs(mine[:, sl] - ref["official"][:, sl]).max()
    assert err < 1e-4, f"{block}: max abs error {err:.3g}"


def test_contacts_match_original_features(ref):
    # contacts are exactly those of the original features (in the reference data they do not differ at all)
    mine = joints_to_features(ref["joints"])
    np.testing.assert_array_equal(mine[:, 259:], ref["vecs"][:-1, 259:])


def test_mirror_of_real_clip(ref):
    m = mirror_features(ref["vecs"])
    np.testing.assert_array_equal(mirror_features(m), ref["vecs"])
    np.testing.assert_allclose(features_to_joints(m), mirror_joints(ref["joints"]), atol=1e-5)


def test_std_blocks_and_checkpoint_std(ref):
    from worker.motion.dataset import checkpoint_std
    std = ref["std"]
    for sl in feature_slices(HUMANML3D).values():
        assert np.ptp(std[sl]) == 0  # Std.npy is averaged per block
    meta = checkpoint_std(std)
    np.testing.assert_allclose(meta[0], 0.00256511, rtol=1e-5)
    np.testing.assert_allclose(meta[259:], 0.0711865, rtol=1e-5)
    np.testing.assert_array_equal(meta[4:259], std[4:259])


def test_dataset_reader_on_real_files(ref, tmp_path):
    """The reader on the official layout built from the real clip, with official-format captions."""
    import shutil

    from worker.motion.dataset import MotionTextDataset
    root = tmp_path / "HumanML3D"
    (root / "new_joint_vecs").mkdir(parents=True)
    (root / "texts").mkdir()
    shutil.copy(REF / f"new_joint_vecs__{CLIP}.npy", root / "new_joint_vecs" / f"{CLIP}.npy")
    shutil.copy(REF / "Mean.npy", root / "Mean.npy")
    shutil.copy(REF / "Std.npy", root / "Std.npy")
    (root / "texts" / f"{CLIP}.txt").write_text(
        "a person walks forward.#a/DET person/NOUN walk/VERB forward/ADV#0.0#0.0\n"
        "the person turns around.#the/DET person/NOUN turn/VERB around/ADV#1.0#4.0\n")
    (root / "test.txt").write_text(f"{CLIP}\n")
    ds = MotionTextDataset(root, "test")
    assert [s.name for s in ds] == [f"A_{CLIP}", CLIP]
    assert ds[CLIP].length == 170 and ds[f"A_{CLIP}"].length == 60
    np.testing.assert_array_equal(ds[f"A_{CLIP}"].motion, ref["vecs"][20:80])
    item = ds.eval_item(CLIP, np.random.default_rng(0), coin="single", start=1)
    np.testing.assert_allclose(item.motion[:168], (ref["vecs"][1:169] - ref["mean"]) / ref["std"], rtol=1e-5)
