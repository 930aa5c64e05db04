"""python -m worker.render CLIP.npy --out PREFIX [--skeleton humanml3d|kit] [--formats mp4,gif,png] [--size 480]

Renders a clip (a (T, J, 3) .npy in metres, or a .mclip) to PREFIX.mp4/.gif/.png with a progress bar.
"""
import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from worker.motion import clip_format
from worker.motion.skeleton import get_skeleton
from worker.render.preview import FORMATS, render_clip


def load_joints(path: Path):
    """(joints, skeleton name or None, fps or None) from a .npy or a .mclip."""
    if path.suffix == ".mclip":
        clip = clip_format.decode(path.read_bytes())
        return clip["joints"], clip["skeleton"], clip["fps"]
    return np.load(path, allow_pickle=False), None, None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worker.render", description=__doc__.split("\n\n")[1])
    ap.add_argument("clip", type=Path)
    ap.add_argument("--out", required=True, help="output prefix; extensions are added")
    ap.add_argument("--skeleton", help="humanml3d or kit (default: from the clip / its joint count)")
    ap.add_argument("--formats", default=",".join(FORMATS))
    ap.add_argument("--size", type=int, default=480)
    ap.add_argument("--fps", type=float)
    args = ap.parse_args(argv)
    try:
        joints, skel, fps = load_joints(args.clip)
        skeleton = get_skeleton(args.skeleton or skel or joints.shape[1])
        formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
        with tqdm(total=len(joints), unit="frame", desc="rendering") as bar:
            def progress(done, total):
                bar.total = total
                bar.update(done - bar.n)

            paths = render_clip(joints, skeleton, args.out, formats=formats, size=args.size, progress=progress,
                                fps=args.fps or fps)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
