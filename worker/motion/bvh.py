"""BVH export and import of joints clips, so animators can take a motion into their tools.

Export goes through the official IK rotations (:func:`worker.motion.features.inverse_kinematics`): each
bone's global rotation is the one the official FK applies to that bone's rest offset (raw direction x the
clip's mean bone length). In BVH a joint's rotation moves all its children, while a branching joint of
HumanML3D / KIT-ML (the pelvis, the upper spine) has children whose bones rotate independently; every
such child therefore hangs from a zero-length helper joint named ``<parent>_to_<child>`` that carries the
child bone's rotation. The pelvis carries the body's facing (yaw) for display. Channels are
``Xposition Yposition Zposition`` on the root and ``Zrotation Xrotation Yrotation`` (degrees) everywhere;
units are those of the joints (metres), optionally scaled.

:func:`bvh_to_joints` reads any BVH (any channel order, End Sites) and returns the joints of a known
skeleton in its order when the file names them all (as the export does), else every joint in file order.
"""
from __future__ import annotations

import itertools
import re

import numpy as np

from .features import _joints_array, _normalize, inverse_kinematics
from .quaternion import qbetween, qinv, qmul, quat_to_matrix
from .skeleton import HUMANML3D, KIT, Skeleton, get_skeleton

__all__ = ["BVHData", "BVHError", "bvh_to_joints", "joints_to_bvh", "parse_bvh"]


class BVHError(ValueError):
    pass


def _euler_zxy_from_matrix(m: np.ndarray) -> np.ndarray:
    """(…,3,3) -> (…,3) angles (z, x, y) in radians with R = Rz(z) Rx(x) Ry(y)."""
    r01, r11, r21 = m[..., 0, 1], m[..., 1, 1], m[..., 2, 1]
    r20, r22 = m[..., 2, 0], m[..., 2, 2]
    cx = np.hypot(r01, r11)
    x = np.arctan2(r21, cx)
    z = np.arctan2(-r01, r11)
    y = np.arctan2(-r20, r22)
    gimbal = cx < 1e-9
    if np.any(gimbal):
        y = np.where(gimbal, 0.0, y)
        z = np.where(gimbal, np.arctan2(m[..., 1, 0], m[..., 0, 0]), z)
    return np.stack([z, x, y], axis=-1)


def _axis_matrix(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == "X":
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "Y":
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _fmt(values) -> str:
    return " ".join(f"{v:.6f}" for v in values)


def joints_to_bvh(joints, skeleton: Skeleton | None = None, fps: float | None = None, *, scale: float = 1.0) -> str:
    """A BVH document for a joints clip (T, J, 3). ``skeleton`` defaults to the one with J joints, ``fps``
    to the skeleton's (20 for HumanML3D); positions and offsets are multiplied by ``scale``."""
    arr = np.asarray(joints)
    if skeleton is None:
        if arr.ndim != 3:
            raise ValueError(f"expected joints of shape (T, J, 3), got {arr.shape}")
        skeleton = get_skeleton(int(arr.shape[1]))
    sk = get_skeleton(skeleton)
    p = _joints_array(arr, sk, min_frames=1)
    fps = float(sk.fps if fps is None else fps)
    if not fps > 0:
        raise ValueError("fps must be positive")
    t, j = p.shape[:2]
    parents = sk.parents
    kids: dict[int, list[int]] = {i: [] for i in range(j)}
    for chain in sk.kinematic_chain:  # chain order: the first chain through a joint is its main child
        for a, b in itertools.pairwise(chain):
            if b not in kids[a]:
                kids[a].append(b)

    # Bone rotations through the official IK: accumulate the local rotations along each chain as FK does.
    q = inverse_kinematics(p, sk, smooth_forward=False)
    bone = np.zeros((t, j, 4))
    bone[:, 0] = (1.0, 0.0, 0.0, 0.0)
    for chain in sk.kinematic_chain:
        r = q[:, 0]
        for c in chain[1:]:
            r = qmul(r, q[:, c])
            bone[:, c] = r
    lengths = np.zeros(j)
    for c in range(1, j):
        lengths[c] = np.linalg.norm(p[:, c] - p[:, parents[c]], axis=-1).mean()
    offsets = sk.raw_offsets * lengths[:, None] * scale

    # Display rotation of the pelvis: the body's facing (yaw), from the hips and shoulders.
    r_hip, l_hip, sdr_r, sdr_l = sk.face_joints
    across = _normalize((p[:, r_hip] - p[:, l_hip]) + (p[:, sdr_r] - p[:, sdr_l]))
    forward = _normalize(np.cross([0.0, 1.0, 0.0], across))
    yaw = qbetween(np.broadcast_to([0.0, 0.0, 1.0], forward.shape), forward)

    names = sk.joint_names
    nodes: list[tuple[str, np.ndarray, int, np.ndarray, int | None]] = []  # name, offset, parent node, G, joint
    lines = ["HIERARCHY"]

    def add(name, offset, parent_node, glob, joint, depth, children_fn):
        idx = len(nodes)
        nodes.append((name, offset, parent_node, glob, joint))
        pad = "\t" * depth
        if parent_node < 0:
            lines.append(f"ROOT {name}")
        else:
            lines.append(f"{pad}JOINT {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {_fmt(offset)}")
        if parent_node < 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Xrotation Yrotation")
        children_fn(idx, depth + 1)
        lines.append(pad + "}")

    def end_site(depth, direction):
        pad = "\t" * depth
        lines.extend([f"{pad}End Site", pad + "{", f"{pad}\tOFFSET {_fmt(direction)}", pad + "}"])

    def emit_joint(jt, parent_node, depth, offset):
        ch = kids[jt]
        if not ch:
            glob = nodes[parent_node][3]
            tip = sk.raw_offsets[jt] * max(lengths[jt] * 0.5, 0.02) * scale
            add(names[jt], offset, parent_node, glob, jt, depth, lambda idx, d: end_site(d, tip))
            return
        glob = yaw if jt == 0 else bone[:, ch[0]]
        direct = [] if jt == 0 else ch[:1]
        helpers = ch if jt == 0 else ch[1:]

        def children(idx, d):
            for c in direct:
                emit_joint(c, idx, d, offsets[c])
            for c in helpers:
                def helper_children(hidx, hd, c=c):
                    emit_joint(c, hidx, hd, offsets[c])
                add(f"{names[jt]}_to_{names[c]}", np.zeros(3), idx, bone[:, c], None, d, helper_children)

        add(names[jt], offset, parent_node, glob, jt, depth, children)

    emit_joint(0, -1, 0, np.zeros(3))

    # Local rotations -> Euler ZXY degrees, per node.
    cols = []
    for name, _off, parent_node, glob, _jt in nodes:
        local = glob if parent_node < 0 else qmul(qinv(nodes[parent_node][3]), glob)
        cols.append(np.degrees(_euler_zxy_from_matrix(quat_to_matrix(local))))
    motion = np.concatenate([p[:, 0] * scale] + cols, axis=-1)
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [_fmt(row) for row in motion]
    return "\n".join(lines) + "\n"


class BVHData:
    """A parsed BVH: joint names (ROOT/JOINT nodes in file order), parents, offsets, channels, frames."""

    def __init__(self, names, parents, offsets, channels, frames, frame_time, end_sites):
        self.names, self.parents, self.offsets = names, parents, offsets
        self.channels, self.frames, self.frame_time, self.end_sites = channels, frames, frame_time, end_sites

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time if self.frame_time > 0 else 0.0

    def positions(self) -> np.ndarray:
        """World positions (T, N, 3) of every ROOT/JOINT node."""
        t, n = len(self.frames), len(self.names)
        pos = np.zeros((t, n, 3))
        glob = np.zeros((t, n, 3, 3))
        col = 0
        for i in range(n):
            chans = self.channels[i]
            vals = self.frames[:, col:col + len(chans)]
            col += len(chans)
            local_t = np.broadcast_to(self.offsets[i], (t, 3)).copy()
            rot = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
            has_pos = any(c.endswith("position") for c in chans)
            if has_pos:
                local_t = np.zeros((t, 3)) + self.offsets[i]
            for k, c in enumerate(chans):
                axis, kind = c[0].upper(), c[1:].lower()
                if kind == "position":
                    local_t[:, "XYZ".index(axis)] += vals[:, k]
                else:
                    rot = rot @ _axis_matrix(axis, np.radians(vals[:, k]))
            par = self.parents[i]
            if par < 0:
                pos[:, i] = local_t
                glob[:, i] = rot
            else:
                pos[:, i] = pos[:, par] + np.einsum("tij,tj->ti", glob[:, par], local_t)
                glob[:, i] = glob[:, par] @ rot
        return pos


_VALID_CHANNELS = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


def parse_bvh(text: str) -> BVHData:
    if not isinstance(text, str):
        raise BVHError("BVH text must be a str")
    tokens = re.findall(r"[^\s{}]+|[{}]", text.split("MOTION", 1)[0])
    if "MOTION" not in text:
        raise BVHError("not a BVH file: no MOTION section")
    if not tokens or tokens[0] != "HIERARCHY":
        raise BVHError("not a BVH file: it must start with HIERARCHY")
    names, parents, offsets, channels, end_sites = [], [], [], [], []
    stack: list[int | None] = []
    i = 1
    try:
        while i < len(tokens):
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                name = tokens[i + 1]
                parent = next((s for s in reversed(stack) if s is not None), -1) if stack else -1
                if tok == "ROOT" and stack:
                    raise BVHError("ROOT inside another joint")
                names.append(name)
                parents.append(parent if tok == "JOINT" else -1)
                offsets.append(np.zeros(3))
                channels.append([])
                if tokens[i + 2] != "{":
                    raise BVHError(f"expected '{{' after {tok} {name}")
                stack.append(len(names) - 1)
                i += 3
            elif tok == "End":
                if tokens[i + 1] != "Site" or tokens[i + 2] != "{":
                    raise BVHError("malformed End Site")
                stack.append(None)
                i += 3
            elif tok == "OFFSET":
                vals = np.array([float(x) for x in tokens[i + 1:i + 4]])
                if stack and stack[-1] is not None:
                    offsets[stack[-1]] = vals
                elif stack:
                    owner = next(s for s in reversed(stack) if s is not None)
                    end_sites.append((owner, vals))
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                chans = tokens[i + 2:i + 2 + n]
                bad = [c for c in chans if c not in _VALID_CHANNELS]
                if bad or len(chans) != n or not stack or stack[-1] is None:
                    raise BVHError(f"bad CHANNELS line ({' '.join(chans)})")
                channels[stack[-1]] = chans
                i += 2 + n
            elif tok == "}":
                if not stack:
                    raise BVHError("unbalanced '}'")
                stack.pop()
                i += 1
            else:
                raise BVHError(f"unexpected token {tok!r} in HIERARCHY")
    except (IndexError, ValueError, StopIteration) as exc:
        if isinstance(exc, BVHError):
            raise
        raise BVHError(f"truncated or malformed HIERARCHY ({exc})") from None
    if stack:
        raise BVHError("unbalanced braces in HIERARCHY")
    if not names:
        raise BVHError("no joints in HIERARCHY")
    motion = text.split("MOTION", 1)[1].strip().splitlines()
    try:
        n_frames = int(motion[0].split(":", 1)[1])
        frame_time = float(motion[1].split(":", 1)[1])
    except (IndexError, ValueError):
        raise BVHError("malformed MOTION header (expected 'Frames: N' and 'Frame Time: s')") from None
    n_ch = sum(len(c) for c in channels)
    rows = [r for r in motion[2:] if r.strip()]
    if len(rows) != n_frames:
        raise BVHError(f"MOTION says {n_frames} frames but has {len(rows)} rows")
    try:
        frames = np.array([[float(x) for x in r.split()] for r in rows], dtype=np.float64).reshape(n_frames, -1)
    except ValueError:
        raise BVHError(f"every MOTION row must have {n_ch} numbers") from None
    if frames.shape[1] != n_ch:
        raise BVHError(f"MOTION rows have {frames.shape[1]} values but the hierarchy has {n_ch} channels")
    if not np.all(np.isfinite(frames)):
        raise BVHError("MOTION holds NaN or infinite values")
    return BVHData(names, parents, np.array(offsets).reshape(-1, 3), channels, frames, frame_time, end_sites)


def bvh_to_joints(text: str, skeleton: Skeleton | str | None = None, *, scale: float = 1.0) -> np.ndarray:
    """Joint positions (T, J, 3) of a BVH document, divided by ``scale``. When every joint name of
    ``skeleton`` (default: HumanML3D, then KIT-ML) appears, those joints are returned in the skeleton's
    order; otherwise all ROOT/JOINT nodes in file order."""
    data = parse_bvh(text)
    pos = data.positions() / scale
    candidates = [get_skeleton(skeleton)] if skeleton is not None else [HUMANML3D, KIT]
    where = {n: k for k, n in enumerate(data.names)}
    for sk in candidates:
        if all(n in where for n in sk.joint_names):
            return pos[:, [where[n] for n in sk.joint_names]]
    if skeleton is not None:
        missing = [n for n in candidates[0].joint_names if n not in where]
        raise BVHError(f"the BVH lacks joints of {candidates[0].name}: {', '.join(missing[:5])}")
    return pos
