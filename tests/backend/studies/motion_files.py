"""Small motion files built in the tests: joints by forward kinematics, .npy bytes, zips."""
import io
import zipfile

import numpy as np


def fk_joints(n_frames=40, n_joints=22, seed=0) -> np.ndarray:
    """A plausible clip by forward kinematics of the skeleton's target offsets: the root walks forward
    and every bone swings about the x axis (rotations keep bone lengths). Float32 metres, (T, J, 3)."""
    from worker.motion.skeleton import get_skeleton

    sk = get_skeleton(n_joints)
    t = np.arange(n_frames) / sk.fps
    out = np.zeros((n_frames, n_joints, 3))
    out[:, 0] = np.stack([np.zeros_like(t), 0.95 + 0.02 * np.sin(4 * t), (1.0 + 0.1 * seed) * t], axis=1)
    for j in range(1, n_joints):  # parents come before their children in both skeletons
        ang = 0.2 * np.sin(2 * np.pi * t + j + seed)
        x, y, z = sk.target_offsets[j]
        bone = np.stack([np.full_like(t, x), np.cos(ang) * y - np.sin(ang) * z, np.sin(ang) * y + np.cos(ang) * z], axis=1)
        out[:, j] = out[:, sk.parents[j]] + bone
    return out.astype(np.float32)


def npy_bytes(arr, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def zip_bytes(files: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return buf.getvalue()
