"""MotionEval-Synth: the embedded, deterministic motion-language data set.

A kinematic character on HumanML3D's 22-joint uniform skeleton performs 1-3 parameterised primitives
(walk, jog, run forwards or backwards, crouch-walk, side-steps, turns, spins, jumps, squats, kneeling,
bows, waves, raised arms, claps, kicks, standing still) joined by blended transitions; every clip has three
captions from a grammar that describes the parameters actually animated. ``write_corpus`` writes it in the
official HumanML3D layout through the project's own feature pipeline. See docs/synth.md
for the figures.

    from worker.motion.synth import make_clip, make_corpus, write_corpus
    clip = make_clip(7)            # SynthClip(name, joints (T,22,3) float32, captions [3], primitives [...])
    write_corpus("var/synth", 3000, seed=0, jobs=2)
"""
from .clip import MAX_FRAMES, MIN_FRAMES, SynthClip, make_clip, make_primitive_clip
from .corpus import DEFAULT_CLIPS, clip_seed, make_corpus, write_corpus
from .primitives import PRIMITIVES

__all__ = ["DEFAULT_CLIPS", "MAX_FRAMES", "MIN_FRAMES", "PRIMITIVES", "SynthClip", "clip_seed", "make_clip",
           "make_corpus", "make_primitive_clip", "write_corpus"]
