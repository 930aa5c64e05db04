"""Skeleton definitions for HumanML3D (22 joints) and KIT-ML (21 joints).

Conventions follow the official HumanML3D / TM2T code (``paramUtil.py``, ``motion_process.py``):
y is up, a skeleton whose raw offsets are used as the rest pose, kinematic chains that start at the
root (or, for the arms, at the upper spine), and the per-data-set constants of ``process_file``.

``target_offsets`` is the *uniform target skeleton* every clip is retargeted to before its features are
computed (raw offset direction x bone length), in metres:

* HumanML3D: the official target is frame 0 of clip ``000021``. Its bone lengths are the bone lengths of
  every clip in ``new_joints/`` (they are recovered from features computed on that skeleton), so the
  numbers below were read once off frame 0 of the public clip ``012314`` (float32 norms, as the official
  torch code computes them). The reference file is not read at run time.
* KIT-ML: the official target is frame 0 of KIT clip ``03950``, whose numbers are not available to this
  project. ``KIT.target_offsets`` are therefore *derived*: each KIT bone takes the length of the
  corresponding segment of the HumanML3D uniform skeleton (spine, neck, head, shoulder-from-neck, upper
  and lower arm, hip, thigh, shin; the KIT foot's two segments split the HumanML3D ankle-to-toe length in
  half). KIT features are therefore consistent with the official pipeline in every respect except the
  absolute bone lengths of the target. KIT-ML's own files are in millimetres; ``units_per_metre`` says
  so, and :mod:`worker.motion.features` computes KIT features in those units, like the official code.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

__all__ = ["HUMANML3D", "KIT", "SKELETONS", "Skeleton", "get_skeleton", "parents_from_chains"]


def parents_from_chains(n_joints: int, chains: list[list[int]]) -> list[int]:
    """Parent index of every joint (-1 for the root) from kinematic chains."""
    parents = [-1] * n_joints
    for chain in chains:
        for a, b in itertools.pairwise(chain):
            parents[b] = a
    return parents


@dataclass(frozen=True, eq=False)
class Skeleton:
    name: str
    joint_names: list[str]
    parents: list[int]
    raw_offsets: np.ndarray  # (J,3) unit directions of the rest pose
    kinematic_chain: list[list[int]]
    mirror: list[int]  # mirror[j] = the joint that j becomes when left and right are swapped
    fps: float
    fid_l: list[int]  # left foot joints used for contacts (ankle, toe)
    fid_r: list[int]
    face_joints: tuple[int, int, int, int]  # (r_hip, l_hip, r_shoulder, l_shoulder)
    l_idx1: int  # leg joints whose offsets give the leg length (knee, ankle)
    l_idx2: int
    feet_threshold: float  # squared per-frame displacement below which a foot is in contact (data units)
    target_offsets: np.ndarray  # (J,3) uniform target skeleton, metres
    units_per_metre: float = 1.0  # the data set's own unit: 1 (metres) for HumanML3D, 1000 (mm) for KIT
    feature_dim: int = field(init=False)

    def __post_init__(self):
        j = len(self.joint_names)
        object.__setattr__(self, "feature_dim", 4 + (j - 1) * 9 + j * 3 + 4)
        for arr_name in ("raw_offsets", "target_offsets"):
            arr = np.array(getattr(self, arr_name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, arr_name, arr)
        assert len(self.parents) == j and self.raw_offsets.shape == (j, 3) and len(self.mirror) == j

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def bone_lengths(self) -> np.ndarray:
        """(J,) target bone lengths in metres (0 for the root)."""
        return np.linalg.norm(self.target_offsets, axis=-1)

    @property
    def contact_joints(self) -> list[int]:
        """Joints of the 4 contact features, in feature order: left foot joints, then right."""
        return list(self.fid_l) + list(self.fid_r)

    def target_offsets_data_units(self) -> np.ndarray:
        """Target offsets in the data set's own units (mm for KIT)."""
        return self.target_offsets * self.units_per_metre

    def offsets_from_joints(self, frame: np.ndarray) -> np.ndarray:
        """Offsets (raw direction x bone length) read off one frame of joints (J,3), as the official
        ``Skeleton.get_offsets_joints``."""
        frame = np.asarray(frame, dtype=np.float64)
        out = self.raw_offsets.copy()
        for i in range(1, self.n_joints):
            out[i] = np.linalg.norm(frame[i] - frame[self.parents[i]]) * self.raw_offsets[i]
        return out

    def __repr__(self) -> str:
        return f"Skeleton({self.name!r}, {self.n_joints} joints, {self.feature_dim}-dim features)"

    def __eq__(self, other):
        return isinstance(other, Skeleton) and other.name == self.name

    def __hash__(self):
        return hash(self.name)


# --- HumanML3D (SMPL joint order) -------------------------------------------------------------------
_T2M_NAMES = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
]
_T2M_RAW = np.array([
    [0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, -1, 0], [0, 1, 0], [0, -1, 0],
    [0, -1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1], [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1],
    [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0],
], dtype=np.float64)
_T2M_CHAIN = [[0, 2, 5, 8, 11], [0, 1, 4, 7, 10], [0, 3, 6, 9, 12, 15], [9, 14, 17, 19, 21], [9, 13, 16, 18, 20]]
# Bone lengths (metres) of HumanML3D's uniform target skeleton, read off frame 0 of new_joints/012314.npy.
_T2M_BONE_LENGTHS = np.array([
    0.0, 0.103073947, 0.109883353, 0.131568253, 0.393623173, 0.390188128, 0.143190265, 0.432433009,
    0.425643325, 0.0573647022, 0.14338176, 0.149418667, 0.219359994, 0.13748683, 0.143382832, 0.103039265,
    0.131613985, 0.122984312, 0.256839842, 0.263091862, 0.266011864, 0.269876301,
], dtype=np.float32).astype(np.float64)
_T2M_LEFT = [1, 4, 7, 10, 13, 16, 18, 20]
_T2M_RIGHT = [2, 5, 8, 11, 14, 17, 19, 21]


def _mirror_map(n: int, left: list[int], right: list[int]) -> list[int]:
    m = list(range(n))
    for a, b in zip(left, right):
        m[a], m[b] = b, a
    return m


HUMANML3D = Skeleton(
    name="humanml3d",
    joint_names=_T2M_NAMES,
    parents=parents_from_chains(22, _T2M_CHAIN),
    raw_offsets=_T2M_RAW,
    kinematic_chain=_T2M_CHAIN,
    mirror=_mirror_map(22, _T2M_LEFT, _T2M_RIGHT),
    fps=20.0,
    fid_l=[7, 10],
    fid_r=[8, 11],
    face_joints=(2, 1, 17, 16),
    l_idx1=5,
    l_idx2=8,
    feet_threshold=0.002,
    target_offsets=_T2M_RAW * _T2M_BONE_LENGTHS[:, None],
)

# --- KIT-ML (MMM reference model, 21 joints) -----------------------------------------------------------
_KIT_NAMES = [
    "root", "pelvis_top", "torso", "neck_base", "head", "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist", "right_hip", "right_knee", "right_ankle", "right_midfoot",
    "right_toe", "left_hip", "left_knee", "left_ankle", "left_midfoot", "left_toe",
]
_KIT_RAW = np.array([
    [0, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0], [0, -1, 0], [0, -1, 0], [-1, 0, 0],
    [0, -1, 0], [0, -1, 0], [1, 0, 0], [0, -1, 0], [0, -1, 0], [0, 0, 1], [0, 0, 1], [-1, 0, 0], [0, -1, 0],
    [0, -1, 0], [0, 0, 1], [0, 0, 1],
], dtype=np.float64)
_KIT_CHAIN = [[0, 11, 12, 13, 14, 15], [0, 16, 17, 18, 19, 20], [0, 1, 2, 3, 4], [3, 5, 6, 7], [3, 8, 9, 10]]
# Derived from the HumanML3D uniform skeleton (see the module docstring), metres.
_KIT_BONE_LENGTHS = np.array([
    0.0, 0.1316, 0.1962, 0.2194, 0.1030, 0.2029, 0.2631, 0.2699, 0.2271, 0.2568, 0.2660,
    0.1099, 0.3902, 0.4256, 0.0747, 0.0747, 0.1031, 0.3936, 0.4324, 0.0717, 0.0717,
], dtype=np.float64)

KIT = Skeleton(
    name="kit",
    joint_names=_KIT_NAMES,
    parents=parents_from_chains(21, _KIT_CHAIN),
    raw_offsets=_KIT_RAW,
    kinematic_chain=_KIT_CHAIN,
    mirror=_mirror_map(21, [5, 6, 7, 11, 12, 13, 14, 15], [8, 9, 10, 16, 17, 18, 19, 20]),
    fps=12.5,
    fid_l=[19, 20],
    fid_r=[14, 15],
    face_joints=(11, 16, 5, 8),
    l_idx1=17,
    l_idx2=18,
    feet_threshold=0.05,
    target_offsets=_KIT_RAW * _KIT_BONE_LENGTHS[:, None],
    units_per_metre=1000.0,
)

SKELETONS = {"humanml3d": HUMANML3D, "t2m": HUMANML3D, "kit": KIT, "kit-ml": KIT, "kit_ml": KIT}


def get_skeleton(name_or_njoints: str | int | Skeleton) -> Skeleton:
    """``get_skeleton('humanml3d')``, ``get_skeleton('kit')``, ``get_skeleton(22)``, ``get_skeleton(21)``;
    feature dimensions 263 / 251 are accepted too."""
    if isinstance(name_or_njoints, Skeleton):
        return name_or_njoints
    if isinstance(name_or_njoints, (int, np.integer)):
        n = int(name_or_njoints)
        for sk in (HUMANML3D, KIT):
            if n in (sk.n_joints, sk.feature_dim):
                return sk
        raise ValueError(f"no skeleton with {n} joints (HumanML3D has 22, KIT-ML 21)")
    key = str(name_or_njoints).strip().lower()
    if key in SKELETONS:
        return SKELETONS[key]
    raise ValueError(f"unknown skeleton {name_or_njoints!r}; known: humanml3d, kit")
