"""Pictures of MotionEval-Synth clips: film strips of stick figures with their captions
(``python -m worker.motion.synth.report`` renders the one in docs/synth.md)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from ..skeleton import HUMANML3D

CHAIN_COLOURS = ["#c0392b", "#2471a3", "#1e8449", "#7d3c98", "#d68910"]  # right leg, left leg, spine, arms


def project(points, azim_deg: float = 60.0, elev_deg: float = 10.0) -> np.ndarray:
    """Orthographic view (..., 2) of points (..., 3) from a camera in front of a +Z-facing body, turned
    ``azim_deg`` towards its left and looking down by ``elev_deg``."""
    a, e = np.deg2rad(azim_deg), np.deg2rad(elev_deg)
    p = np.asarray(points, dtype=np.float64)
    right = np.array([np.cos(a), 0.0, -np.sin(a)])
    towards = np.array([np.sin(a), 0.0, np.cos(a)])
    u = p @ right
    w = p[..., 1] * np.cos(e) - (p @ towards) * np.sin(e)
    return np.stack([u, w], axis=-1)


def render_clips(clips, path, frames_per_clip: int = 8, spacing: float = 0.8, dpi: int = 100) -> Path:
    """Save one film strip per clip: ``frames_per_clip`` evenly spaced frames left to right, each moved so
    that its root stands on the strip's next slot (turns stay visible, travel does not), under the clip's
    three captions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    width = (frames_per_clip - 1) * spacing + 1.0
    fig, axes = plt.subplots(len(clips), 1, figsize=(10.0, 3.05 * len(clips)), squeeze=False)
    for ax, clip in zip(axes[:, 0], clips):
        j = np.asarray(clip.joints, dtype=np.float64)
        frames = np.linspace(0, len(j) - 1, frames_per_clip).round().astype(int)
        for k, f in enumerate(frames):
            p = j[f] - j[f, 0] * np.array([1.0, 0.0, 1.0])
            q = project(p)
            q[:, 0] += k * spacing
            ax.add_patch(matplotlib.patches.Ellipse((k * spacing, 0.0), 0.5, 0.07, color="0.88", zorder=0))
            for chain, colour in zip(HUMANML3D.kinematic_chain, CHAIN_COLOURS):
                ax.plot(q[chain, 0], q[chain, 1], color=colour, lw=2.0, solid_capstyle="round")
            ax.text(k * spacing, -0.16, f"{f / 20:.1f} s", fontsize=8, ha="center", color="0.4")
        ax.set_xlim(-0.5, width - 0.5)
        ax.set_ylim(-0.25, 1.85)
        ax.set_aspect("equal")
        ax.set_axis_off()
        kinds = " + ".join(p["kind"] for p in clip.primitives)
        lines = [line for c in clip.captions for line in textwrap.wrap(f"“{c}”", 105, subsequent_indent="  ")]
        ax.set_title(f"{clip.name}: {kinds}, {len(j) / 20:.1f} s\n" + "\n".join(lines), fontsize=9, loc="left")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
