"""The look shared by the browser player and the pyrender previews, so a preview looks like the player.

`frontend/src/generated/skeletons.json` is written from this module and worker/motion/skeleton.py by
`python -m worker.render.export_frontend`; a unit test fails when the two drift apart.
"""
from itertools import pairwise

from worker.motion.skeleton import HUMANML3D, KIT

STYLE = {
    "background": "#f3f4f6",
    "ground": "#e4e7ec",
    "grid": "#bcc2cc",
    "left": "#2563eb",     # blue
    "right": "#e4572e",    # red-orange
    "centre": "#4b5563",   # slate
    "trace": "#f59e0b",
    "bone_radius": 0.022,  # metres
    "joint_radius": 0.032,
    "fov_deg": 40.0,
    "azimuth_deg": 35.0,   # default view: from the figure's front-left, slightly above
    "elevation_deg": 18.0,
    "shadow_opacity": 0.35,
}


def joint_side(name: str) -> str:
    name = name.lower()
    return "left" if name.startswith("left") else "right" if name.startswith("right") else "centre"


def bones(skeleton) -> list[tuple[int, int, str]]:
    """(parent, child, side) for every bone of the kinematic chains; a bone takes its child's side."""
    out = []
    for chain in skeleton.kinematic_chain:
        for a, b in pairwise(chain):
            out.append((a, b, joint_side(skeleton.joint_names[b])))
    return out


def skeleton_table(skeleton) -> dict:
    return {
        "n_joints": skeleton.n_joints,
        "fps": skeleton.fps,
        "joint_names": list(skeleton.joint_names),
        "kinematic_chain": [list(c) for c in skeleton.kinematic_chain],
        "joint_sides": [joint_side(n) for n in skeleton.joint_names],
        "bones": [list(b) for b in bones(skeleton)],
    }


def frontend_data() -> dict:
    return {"style": STYLE, "skeletons": {sk.name: skeleton_table(sk) for sk in (HUMANML3D, KIT)}}
