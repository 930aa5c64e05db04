"""Joints → stored MotionClip (an opaque `<uid>.npy` in media storage), for generated and uploaded motions."""
import hashlib
import io
import uuid

import numpy as np
from django.core.files.base import ContentFile

from backend.studies.models import MotionClip
from worker.motion.io import validate_joints


def npy_bytes(joints: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(joints, np.float32), allow_pickle=False)
    return buf.getvalue()


def store_clip(joints, source: str) -> MotionClip:
    joints, skeleton = validate_joints(joints, name=source)
    data = npy_bytes(joints)
    clip = MotionClip(skeleton=skeleton.name, fps=skeleton.fps, n_frames=len(joints), n_joints=joints.shape[1],
                      source=source[:300], sha256=hashlib.sha256(data).hexdigest())
    clip.joints.save(f"demo/{uuid.uuid4().hex}.npy", ContentFile(data), save=False)
    clip.save()
    return clip
