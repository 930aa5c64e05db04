"""Joints → stored MotionClip for the visitor demo's uploads and gallery: validated by the motion core, then
built by ``MotionClip.from_joints`` (an opaque ``<uid>.npy`` in media storage, the name the clip's own uid)."""
from backend.studies.models import MotionClip, npy_bytes
from worker.motion.io import validate_joints

__all__ = ["npy_bytes", "store_clip"]


def store_clip(joints, source: str) -> MotionClip:
    """Validate the joints (raises worker.motion.io.MotionFormatError) and save them as a clip."""
    joints, _ = validate_joints(joints, name=source)
    clip = MotionClip.from_joints(joints, source=source)
    clip.save()
    return clip
