"""Compare this project's feature pipeline with the official outputs in the reference folder.

``python -m worker.motion.conformance [REFERENCE_DIR]`` prints the maximum absolute error per feature
block. The folder is ``$MOTIONEVAL_REFERENCE``, else the test data location ``shared/reference`` beside the
clone; it holds ``humanml3d/`` (docs/motion-core.md, "Conformance"). Nothing here is used at run time by
the product.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from .features import feature_slices, features_to_joints, joints_to_features
from .skeleton import HUMANML3D

REPO_ROOT = Path(__file__).resolve().parents[2]
CLIP = "012314"


def reference_dir() -> Path:
    env = os.environ.get("MOTIONEVAL_REFERENCE")
    return Path(env) if env else (REPO_ROOT / ".." / "shared" / "reference").resolve()


def humanml3d_dir(base: Path | None = None) -> Path:
    return (base or reference_dir()) / "humanml3d"


def measure(base: Path | None = None) -> dict[str, float]:
    d = humanml3d_dir(base)
    joints = np.load(d / f"new_joints__{CLIP}.npy", allow_pickle=False)
    vecs = np.load(d / f"new_joint_vecs__{CLIP}.npy", allow_pickle=False)
    official = np.load(d / f"process_file__new_joints__{CLIP}.npy", allow_pickle=False)
    out = {"features_to_joints": float(np.abs(features_to_joints(vecs) - joints).max())}
    mine = joints_to_features(joints)
    for block, sl in feature_slices(HUMANML3D).items():
        out[f"joints_to_features.{block}"] = float(np.abs(mine[:, sl] - official[:, sl]).max())
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    base = Path(argv[0]) if argv else None
    d = humanml3d_dir(base)
    if not d.is_dir():
        print(f"reference folder {d} not found", file=sys.stderr)
        return 2
    for key, err in measure(base).items():
        print(f"{key:34s} max abs error {err:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
