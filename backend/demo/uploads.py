"""A visitor's uploaded motion (.npy/.npz joints or features, or BVH) → joints, or a message saying what is
wrong. Parsed by the pure-NumPy motion core: nothing is unpickled, values are checked (finite, metres)."""
import numpy as np

from worker.motion.bvh import BVHError, bvh_to_joints
from worker.motion.features import features_to_joints
from worker.motion.io import MotionFormatError, load_array, validate_features, validate_joints

HUMANML3D_JOINTS = 22


class UploadError(ValueError):
    pass


def _bvh_joints(data: bytes, name: str) -> np.ndarray:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise UploadError(f"{name}: is not a text file, so not a BVH") from None
    if not text.lstrip().startswith("HIERARCHY"):
        raise UploadError(f"{name}: is not a BVH file (a BVH starts with HIERARCHY)")
    try:
        joints = bvh_to_joints(text)
    except (BVHError, ValueError) as exc:
        raise UploadError(f"{name}: {exc}") from None
    if joints.shape[1] != HUMANML3D_JOINTS:
        raise UploadError(f"{name}: its skeleton has {joints.shape[1]} joints; the demo describes HumanML3D "
                          "skeletons (22 joints named as in the BVH files it exports)")
    # our BVH exports are in metres; a BVH in centimetres is caught by validate_joints' height check
    return joints


def motion_from_upload(upload, max_bytes: int) -> np.ndarray:
    """Joints (T, 22, 3) float32 metres from an uploaded file; raises UploadError naming the problem."""
    name = upload.name or "upload"
    if upload.size > max_bytes:
        raise UploadError(f"{name}: is {upload.size:,} bytes; the demo takes files up to {max_bytes:,} bytes")
    data = upload.read()
    try:
        if name.lower().endswith(".bvh") or data.lstrip()[:9] == b"HIERARCHY":
            joints = _bvh_joints(data, name)
        else:
            arr = load_array(data, max_bytes=max_bytes, name=name)
            if arr.ndim == 2 and arr.shape[1] not in (66, 63):
                features, skeleton = validate_features(arr, name=name)
                arr = features_to_joints(features, skeleton)
            joints = arr
        joints, skeleton = validate_joints(joints, name=name)
    except MotionFormatError as exc:
        raise UploadError(str(exc)) from None
    if skeleton.n_joints != HUMANML3D_JOINTS:
        raise UploadError(f"{name}: is a {skeleton.name} motion ({skeleton.n_joints} joints); the demo models "
                          "describe HumanML3D motions (22 joints)")
    return joints
