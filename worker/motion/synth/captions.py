"""The caption grammar of MotionEval-Synth.

A caption is a subject, one verb phrase per primitive (in the order they are animated) and connectives
between them. Every verb phrase is drawn from templates of its primitive that agree with the parameters
actually animated: step counts and repetitions (as words), turn direction and angle, which hand, leg or
knee, the pace of a gait, the height of a jump or a kick. Templates write their verbs as ``<lemma>`` so the
same phrase can be rendered finite ("turns to the left"), in the base form after "they" ("they turn to
the left") or as a gerund ("before turning to the left"); ``{pos}`` is the subject's possessive.

Each caption also gets a template key -- the connective and the verb-phrase templates, without the
subject, the numbers and the sides -- from which the corpus counts its distinct caption templates.

Longer than the project's ~400 lines on purpose: the grammar's templates are data, one block per primitive,
kept next to the rules that choose among them.
"""
from __future__ import annotations

import re

import numpy as np

NUMBERS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
           "twelve"]
TIMES = {1: "once", 2: "twice"}

SUBJECTS = [  # (subject, pronoun)
    ("a person", "they"), ("someone", "they"), ("a man", "he"), ("a woman", "she"), ("the person", "they"),
    ("the figure", "they"), ("a figure", "they"), ("the character", "they"), ("a human", "they"),
    ("the man", "he"), ("a guy", "he"), ("this person", "they"), ("the woman", "she"), ("a character", "they"),
]
POSSESSIVE = {"they": "their", "he": "his", "she": "her"}

# lemma -> (third person singular, gerund); the base form is the lemma
VERBS = {
    "walk": ("walks", "walking"), "stroll": ("strolls", "strolling"), "amble": ("ambles", "ambling"),
    "stride": ("strides", "striding"), "march": ("marches", "marching"), "pace": ("paces", "pacing"),
    "take": ("takes", "taking"), "step": ("steps", "stepping"), "move": ("moves", "moving"),
    "back": ("backs", "backing"), "retreat": ("retreats", "retreating"), "jog": ("jogs", "jogging"),
    "trot": ("trots", "trotting"), "run": ("runs", "running"), "sprint": ("sprints", "sprinting"),
    "dash": ("dashes", "dashing"), "race": ("races", "racing"), "sneak": ("sneaks", "sneaking"),
    "creep": ("creeps", "creeping"), "crouch": ("crouches", "crouching"), "shuffle": ("shuffles", "shuffling"),
    "sidestep": ("sidesteps", "sidestepping"), "turn": ("turns", "turning"), "rotate": ("rotates", "rotating"),
    "pivot": ("pivots", "pivoting"), "make": ("makes", "making"), "spin": ("spins", "spinning"),
    "twirl": ("twirls", "twirling"), "jump": ("jumps", "jumping"), "hop": ("hops", "hopping"),
    "leap": ("leaps", "leaping"), "do": ("does", "doing"), "squat": ("squats", "squatting"),
    "bend": ("bends", "bending"), "stand": ("stands", "standing"), "get": ("gets", "getting"),
    "kneel": ("kneels", "kneeling"), "drop": ("drops", "dropping"), "go": ("goes", "going"),
    "rise": ("rises", "rising"), "wave": ("waves", "waving"), "raise": ("raises", "raising"),
    "lift": ("lifts", "lifting"), "give": ("gives", "giving"), "put": ("puts", "putting"),
    "reach": ("reaches", "reaching"), "hold": ("holds", "holding"), "stretch": ("stretches", "stretching"),
    "spread": ("spreads", "spreading"), "lower": ("lowers", "lowering"), "bring": ("brings", "bringing"),
    "clap": ("claps", "clapping"), "applaud": ("applauds", "applauding"), "bow": ("bows", "bowing"),
    "lean": ("leans", "leaning"), "straighten": ("straightens", "straightening"), "kick": ("kicks", "kicking"),
    "wait": ("waits", "waiting"), "pause": ("pauses", "pausing"), "stay": ("stays", "staying"),
    "remain": ("remains", "remaining"), "come": ("comes", "coming"), "return": ("returns", "returning"),
    "perform": ("performs", "performing"), "swing": ("swings", "swinging"),
}
_VERB = re.compile(r"<(\w+)>")


def number(n: int) -> str:
    return NUMBERS[n]


def times_word(n: int) -> str:
    return TIMES.get(n, f"{NUMBERS[n]} times")


def render(template: str, form: str, pos: str) -> str:
    """Verb markers in ``form`` ('3sg', 'base' or 'ing'), possessive filled in, spaces tidied."""
    def verb(m):
        lemma = m.group(1)
        third, ing = VERBS[lemma]
        return {"3sg": third, "base": lemma, "ing": ing}[form]

    return " ".join(_VERB.sub(verb, template).replace("{pos}", pos).split())


# --- verb phrases, one function per primitive ------------------------------------------------------------------------------
def zipf_index(rng, n: int) -> int:
    """An index in 0..n-1 with probability ∝ 1/(i+1): the first way of saying something is the most common,
    as in HumanML3D, where most captions start "a person" and "walks" outnumbers "strolls"."""
    w = 1.0 / np.arange(1, n + 1)
    return int(rng.choice(n, p=w / w.sum()))


def _pick(rng, options):
    """``options``: list of (key, template), most common first; a template may be None (not applicable)."""
    options = [o for o in options if o[1] is not None]
    return options[zipf_index(rng, len(options))]


def _maybe(rng, p: float, text: str) -> str:
    return text if rng.random() < p else ""


def _side_phrase(rng, side: str) -> str:
    return str(rng.choice([side, f"to the {side}", f"to {{pos}} {side}"]))


FORWARD = ["forward", "forwards", "ahead", "straight ahead", "straight forward"]
BACKWARD = ["backward", "backwards", "back"]


def _steps_phrase(rng, n: int) -> str:
    return str(rng.choice([f"{number(n)} steps", f"for {number(n)} steps", f"{number(n)} paces"]))


def _gait_vp(p: dict, rng, kind: str):
    n, back, pace = p["steps"], p["direction"] == "backward", p["pace"]
    d = str(rng.choice(BACKWARD if back else FORWARD))
    steps = _maybe(rng, 0.7, _steps_phrase(rng, n))
    slow = str(rng.choice(["slowly", "at a slow pace", "leisurely" if kind == "walk" else "slowly", "gently"]))
    fast = str(rng.choice(["quickly", "fast", "at a fast pace", "briskly" if kind == "walk" else "quickly", "hurriedly"]))
    adv = {"slow": _maybe(rng, 0.7, slow), "fast": _maybe(rng, 0.7, fast), "normal": ""}[pace]
    if kind == "walk" and not back:
        return _pick(rng, [
            ("walk.a", f"<walk> {adv} {d} {steps}"),
            ("walk.b", f"<take> {number(n)} steps {d} {adv}"),
            ("walk.c", f"<stroll> {d} {steps}" if pace != "fast" else None),
            ("walk.d", f"<amble> {d} {steps}" if pace == "slow" else None),
            ("walk.e", f"<stride> {d} {steps}" if pace == "fast" else None),
            ("walk.f", f"<march> {d} {steps}" if pace == "fast" else None),
            ("walk.g", f"<walk> {number(n)} steps {d}"),
            ("walk.h", f"<move> {d} {adv} {steps}"),
            ("walk.i", f"<walk> {d} {adv}, taking {number(n)} steps"),
        ])
    if kind == "walk":
        return _pick(rng, [
            ("walkb.a", f"<walk> {d} {adv} {steps}"),
            ("walkb.b", f"<take> {number(n)} steps {d}"),
            ("walkb.c", f"<back> up {steps}"),
            ("walkb.d", f"<step> {d} {steps}"),
            ("walkb.e", f"<retreat> {number(n)} steps {d}"),
            ("walkb.f", f"<move> {d} {adv} {steps}"),
            ("walkb.g", f"<walk> in reverse {steps}"),
        ])
    if kind == "jog":
        return _pick(rng, [
            (f"jog.a{back:d}", f"<jog> {adv} {d} {steps}"),
            (f"jog.b{back:d}", f"<jog> {d} {adv} {steps}"),
            (f"jog.c{back:d}", f"<trot> {d} {steps}" if not back else None),
            (f"jog.d{back:d}", f"<jog> lightly {d} {steps}" if pace != "fast" else None),
            (f"jog.e{back:d}", f"<do> a light jog {d}" if pace != "fast" else None),
            (f"jog.f{back:d}", f"<move> {d} at a jog {steps}"),
            (f"jog.g{back:d}", f"<jog> {number(n)} steps {d}"),
        ])
    if kind == "run":
        return _pick(rng, [
            (f"run.a{back:d}", f"<run> {adv} {d} {steps}"),
            (f"run.b{back:d}", f"<run> {d} {adv} {steps}"),
            (f"run.c{back:d}", f"<sprint> {d} {steps}" if pace == "fast" and not back else None),
            (f"run.d{back:d}", f"<dash> {d} {steps}" if not back else None),
            (f"run.e{back:d}", f"<race> {d}" if pace != "slow" and not back else None),
            (f"run.f{back:d}", f"<run> {number(n)} steps {d}"),
            (f"run.g{back:d}", f"<move> {d} at a run {steps}"),
        ])
    # crouch walk
    return _pick(rng, [
        ("crouch.a", f"<walk> {d} in a crouch {steps}"),
        ("crouch.b", f"<sneak> {d} {steps}"),
        ("crouch.c", f"<creep> {d} {steps}"),
        ("crouch.d", f"<crouch> and <walk> {d} {steps}"),
        ("crouch.e", f"<walk> {d} while crouching {steps}"),
        ("crouch.f", f"<move> {d} crouched low {steps}"),
        ("crouch.g", f"<walk> {d} bent over {steps}"),
        ("crouch.h", f"<sneak> {d} in a crouched position"),
    ])


def _side_step_vp(p, rng):
    side, n = p["direction"], p["steps"]
    count = _maybe(rng, 0.7, times_word(n))
    return _pick(rng, [
        ("side.a", f"<sidestep> to the {side} {count}"),
        ("side.b", f"<step> sideways to the {side} {count}"),
        ("side.c", f"<shuffle> to the {side} {count}"),
        ("side.d", f"<move> to {{pos}} {side} with side steps"),
        ("side.e", f"<take> {number(n)} side steps to the {side}"),
        ("side.f", f"<step> to the {side} {count}"),
        ("side.g", f"<shuffle> sideways to {{pos}} {side}"),
        ("side.h", f"<sidestep> {side} {count}"),
    ])


def _turn_vp(p, rng):
    side, a = p["direction"], p["angle"]
    sp = _side_phrase(rng, side)
    rot = "counterclockwise" if side == "left" else "clockwise"
    if a == 45:
        opts = [("turn45.a", f"<turn> slightly {sp}"), ("turn45.b", f"<turn> a little to the {side}"),
                ("turn45.c", f"<turn> forty five degrees to the {side}"), ("turn45.d", f"<make> a slight {side} turn"),
                ("turn45.e", f"<turn> {side} by about forty five degrees"),
                ("turn45.f", f"<rotate> slightly {sp}")]
    elif a == 90:
        opts = [("turn90.a", f"<turn> {sp}"), ("turn90.b", f"<turn> ninety degrees to the {side}"),
                ("turn90.c", f"<make> a {side} turn"), ("turn90.d", f"<make> a quarter turn to the {side}"),
                ("turn90.e", f"<turn> {side} ninety degrees"), ("turn90.f", f"<rotate> ninety degrees to {{pos}} {side}"),
                ("turn90.g", f"<pivot> {sp}"), ("turn90.h", f"<turn> {rot}"), ("turn90.i", f"<turn> {sp}")]
    elif a == 135:
        opts = [("turn135.a", f"<turn> sharply {sp}"),
                ("turn135.b", f"<turn> about one hundred and thirty five degrees to the {side}"),
                ("turn135.c", f"<turn> most of the way around to the {side}"),
                ("turn135.d", f"<make> a sharp {side} turn"), ("turn135.e", f"<turn> far to {{pos}} {side}")]
    else:
        opts = [("turn180.a", "<turn> around"), ("turn180.b", f"<turn> around to {{pos}} {side}"),
                ("turn180.c", "<turn> back"), ("turn180.d", f"<make> a half turn to the {side}"),
                ("turn180.e", "<turn> one hundred and eighty degrees"),
                ("turn180.f", "<turn> to face the opposite direction"), ("turn180.g", "<do> an about face"),
                ("turn180.h", f"<turn> around over {{pos}} {side} shoulder"),
                ("turn180.i", f"<turn> around {rot}")]
    return _pick(rng, opts)


def _spin_vp(p, rng):
    side = p["direction"]
    rot = "counterclockwise" if side == "left" else "clockwise"
    return _pick(rng, [
        ("spin.a", "<spin> around"), ("spin.b", "<spin> in a full circle"), ("spin.c", "<turn> a full circle"),
        ("spin.d", "<twirl> around"), ("spin.e", f"<spin> around to the {side}"),
        ("spin.f", f"<do> a full turn to the {side}"), ("spin.g", f"<spin> {rot}"),
        ("spin.h", "<rotate> three hundred and sixty degrees"), ("spin.i", "<turn> all the way around in a circle"),
        ("spin.j", f"<spin> once to {{pos}} {side}"),
    ])


def _jump_vp(p, rng):
    n, h = p["count"], p["height"]
    high, low = h > 0.22, h < 0.13
    if n == 1:
        return _pick(rng, [
            ("jump1.a", "<jump>"), ("jump1.b", "<jump> up"), ("jump1.c", "<jump> in place"), ("jump1.d", "<hop> up"),
            ("jump1.e", "<do> a jump"), ("jump1.f", "<leap> up"), ("jump1.g", "<jump> straight up"),
            ("jump1.h", "<jump> high" if high else None), ("jump1.i", "<leap> high into the air" if high else None),
            ("jump1.j", "<do> a small hop" if low else None), ("jump1.k", "<hop> lightly in place" if low else None),
            ("jump1.l", "<jump> once"),
        ])
    return _pick(rng, [
        ("jumpn.a", f"<jump> {times_word(n)}"), ("jumpn.b", f"<jump> up and down {times_word(n)}"),
        ("jumpn.c", f"<hop> {number(n)} times in place"), ("jumpn.d", f"<do> {number(n)} jumps"),
        ("jumpn.e", f"<jump> in place {times_word(n)}"), ("jumpn.f", "<jump> up and down"),
        ("jumpn.g", f"<hop> up and down {times_word(n)}"),
        ("jumpn.h", f"<do> {number(n)} high jumps" if high else None),
        ("jumpn.i", f"<do> {number(n)} small hops" if low else None),
    ])


def _jump_forward_vp(p, rng):
    far = p["distance"] > 0.8
    return _pick(rng, [
        ("jumpf.a", "<jump> forward"), ("jumpf.b", "<leap> forward"), ("jumpf.c", "<hop> forward"),
        ("jumpf.d", "<jump> ahead"), ("jumpf.e", "<jump> forward with both feet"), ("jumpf.f", "<do> a broad jump"),
        ("jumpf.g", "<jump> far forward" if far else None), ("jumpf.h", "<make> a big leap forward" if far else None),
        ("jumpf.i", "<do> a small jump forward" if p["distance"] < 0.6 else None),
        ("jumpf.j", "<jump> a short distance forward" if p["distance"] < 0.6 else None),
    ])


def _squat_vp(p, rng):
    n, deep = p["count"], p["deep"]
    arms = _maybe(rng, 0.5, str(rng.choice(["with {pos} arms stretched out in front", "holding {pos} arms out in front",
                                            "with arms extended forward"]))) if p["arms"] == "forward" else ""
    if n == 1:
        return _pick(rng, [
            ("squat1.a", f"<squat> down {arms}"), ("squat1.b", f"<do> a squat {arms}"), ("squat1.c", "<squat>"),
            ("squat1.d", f"<squat> down and <stand> back up {arms}"), ("squat1.e", "<bend> {pos} knees and <squat>"),
            ("squat1.f", f"<squat> down low {arms}" if deep else None), ("squat1.g", "<do> a deep squat" if deep else None),
            ("squat1.h", "<do> a shallow squat" if p["depth"] < 0.5 else None), ("squat1.i", "<squat> once"),
        ])
    return _pick(rng, [
        ("squatn.a", f"<do> {number(n)} squats {arms}"), ("squatn.b", f"<squat> {times_word(n)}"),
        ("squatn.c", f"<squat> down and up {times_word(n)}"), ("squatn.d", f"<squat> {number(n)} times {arms}"),
        ("squatn.e", f"<do> {number(n)} deep squats" if deep else None), ("squatn.f", f"<bend> {{pos}} knees {times_word(n)}"),
    ])


def _kneel_vp(p, rng):
    k = p["knee"]
    up = ""
    if p["stand_up"]:
        up = str(rng.choice(["and <stand> back up", "and <get> back up", "and then <rise> again", "and <stand> up again"]))
    return _pick(rng, [
        ("kneel.a", f"<kneel> down on {{pos}} {k} knee {up}"), ("kneel.b", f"<get> down on one knee {up}"),
        ("kneel.c", f"<kneel> on the {k} knee {up}"), ("kneel.d", f"<drop> to {{pos}} {k} knee {up}"),
        ("kneel.e", f"<go> down on one knee {up}"), ("kneel.f", f"<kneel> down {up}"),
        ("kneel.g", f"<kneel> on one knee {up}"), ("kneel.h", f"<get> down on {{pos}} {k} knee {up}"),
    ])


def _wave_vp(p, rng):
    hand, high = p["hand"], p["high"]
    above = _maybe(rng, 0.6, "above {pos} head") if high else ""
    if hand == "both":
        return _pick(rng, [
            ("wave2.a", f"<wave> with both hands {above}"), ("wave2.b", f"<wave> both arms {above}"),
            ("wave2.c", f"<raise> both hands and <wave> {above}"), ("wave2.d", "<wave> both hands in the air"),
            ("wave2.e", f"<wave> with both arms {above}"), ("wave2.f", "<wave> hello with both hands"),
        ])
    return _pick(rng, [
        ("wave1.a", f"<wave> with {{pos}} {hand} hand {above}"), ("wave1.b", f"<wave> {{pos}} {hand} hand {above}"),
        ("wave1.c", f"<raise> {{pos}} {hand} hand and <wave> {above}"),
        ("wave1.d", f"<wave> hello with the {hand} hand"), ("wave1.e", f"<give> a wave with {{pos}} {hand} hand"),
        ("wave1.f", f"<wave> {{pos}} {hand} arm {above}"), ("wave1.g", f"<lift> the {hand} hand and <wave>"),
        ("wave1.h", f"<wave> {{pos}} {hand} arm high in the air" if high else None),
    ])


def _raise_arms_vp(p, rng):
    arms, mode = p["arms"], p["mode"]
    if arms == "both":
        low = str(rng.choice(["and <lower> them", "then <put> them down", "and <bring> them back down",
                              "and <lower> them again"])) if p["lower"] else ""
        opts = {
            "up": [("raise2up.a", "<raise> both arms above {pos} head"), ("raise2up.b", "<lift> {pos} arms up over {pos} head"),
                   ("raise2up.c", "<put> both hands up in the air"), ("raise2up.d", "<reach> up with both arms"),
                   ("raise2up.e", "<raise> {pos} arms up high"), ("raise2up.f", "<stretch> both arms up")],
            "side": [("raise2side.a", "<raise> both arms out to the sides"), ("raise2side.b", "<hold> {pos} arms out to the side"),
                     ("raise2side.c", "<stretch> {pos} arms out sideways"),
                     ("raise2side.d", "<lift> {pos} arms out to shoulder height"), ("raise2side.e", "<spread> {pos} arms wide")],
            "front": [("raise2front.a", "<raise> both arms in front"), ("raise2front.b", "<hold> {pos} arms straight out in front"),
                      ("raise2front.c", "<reach> forward with both arms"), ("raise2front.d", "<lift> {pos} arms forward"),
                      ("raise2front.e", "<stretch> {pos} arms out in front")],
        }[mode]
    else:
        low = str(rng.choice(["and <lower> it", "then <put> it down", "and <bring> it back down"])) if p["lower"] else ""
        s = arms
        opts = {
            "up": [("raise1up.a", f"<raise> {{pos}} {s} arm above {{pos}} head"), ("raise1up.b", f"<lift> the {s} arm up"),
                   ("raise1up.c", f"<raise> {{pos}} {s} hand up high"), ("raise1up.d", f"<reach> up with the {s} arm")],
            "side": [("raise1side.a", f"<raise> the {s} arm out to the side"), ("raise1side.b", f"<hold> {{pos}} {s} arm out sideways"),
                     ("raise1side.c", f"<lift> {{pos}} {s} arm to shoulder height")],
            "front": [("raise1front.a", f"<hold> the {s} arm out in front"), ("raise1front.b", f"<raise> {{pos}} {s} arm forward"),
                      ("raise1front.c", f"<reach> forward with the {s} arm")],
        }[mode]
    key, text = _pick(rng, opts)
    return key + ("+lower" if low else ""), f"{text} {low}"


def _clap_vp(p, rng):
    n = p["count"]
    return _pick(rng, [
        ("clap.a", "<clap> {pos} hands"), ("clap.b", "<clap>"), ("clap.c", f"<clap> {times_word(n)}"),
        ("clap.d", f"<clap> {{pos}} hands {number(n)} times"), ("clap.e", "<applaud>"),
        ("clap.f", f"<clap> {number(n)} times in front of {{pos}} chest"), ("clap.g", f"<give> {number(n)} claps"),
        ("clap.h", "<clap> several times" if n >= 3 else None), ("clap.i", "<clap> {pos} hands together"),
    ])


def _bow_vp(p, rng):
    deep, slight = p["deep"], p["depth"] < 35
    return _pick(rng, [
        ("bow.a", "<bow>"), ("bow.b", "<bow> down"), ("bow.c", "<take> a bow"), ("bow.d", "<bend> forward at the waist"),
        ("bow.e", "<bow> forward"), ("bow.f", "<bend> over and <straighten> up"),
        ("bow.g", "<lean> forward and back up"), ("bow.h", "<bow> deeply" if deep else None),
        ("bow.i", "<bend> far forward" if deep else None), ("bow.j", "<bow> down low" if deep else None),
        ("bow.k", "<bow> slightly" if slight else None), ("bow.l", "<give> a slight bow" if slight else None),
        ("bow.m", "<lean> forward slightly" if slight else None),
    ])


def _kick_vp(p, rng):
    leg, n, high = p["leg"], p["count"], p["high"]
    if n == 2:
        return _pick(rng, [
            ("kick2.a", f"<kick> twice with {{pos}} {leg} leg"), ("kick2.b", f"<kick> {{pos}} {leg} leg forward two times"),
            ("kick2.c", f"<do> two {leg} kicks"), ("kick2.d", f"<kick> {{pos}} {leg} foot out twice"),
        ])
    return _pick(rng, [
        ("kick.a", f"<kick> with {{pos}} {leg} leg"), ("kick.b", f"<kick> {{pos}} {leg} foot forward"),
        ("kick.c", f"<do> a {leg} kick"), ("kick.d", f"<kick> forward with the {leg} foot"),
        ("kick.e", f"<kick> out with {{pos}} {leg} leg"), ("kick.f", f"<lift> {{pos}} {leg} leg and <kick>"),
        ("kick.g", f"<kick> high with {{pos}} {leg} leg" if high else None),
        ("kick.h", f"<do> a high kick with the {leg} leg" if high else None),
        ("kick.i", f"<swing> {{pos}} {leg} leg forward in a kick"),
    ])


def _stand_vp(p, rng):
    dur = p["duration"]
    extra = "for a moment" if dur < 1.6 else str(rng.choice(["for a couple of seconds", "for a while"]))
    return _pick(rng, [
        ("stand.a", "<stand> still"), ("stand.b", "<stand> in place"), ("stand.c", "<wait>"),
        ("stand.d", f"<stay> still {extra}"), ("stand.e", "<pause>"), ("stand.f", f"<stand> still {extra}"),
        ("stand.g", "<remain> standing"), ("stand.h", f"<wait> {extra}"), ("stand.i", f"<pause> {extra}"),
    ])


VERB_PHRASES = {
    "walk": lambda p, rng: _gait_vp(p, rng, "walk"), "jog": lambda p, rng: _gait_vp(p, rng, "jog"),
    "run": lambda p, rng: _gait_vp(p, rng, "run"), "crouch_walk": lambda p, rng: _gait_vp(p, rng, "crouch"),
    "side_step": _side_step_vp, "turn": _turn_vp, "spin": _spin_vp, "jump": _jump_vp,
    "jump_forward": _jump_forward_vp, "squat": _squat_vp, "kneel": _kneel_vp, "wave": _wave_vp,
    "raise_arms": _raise_arms_vp, "clap": _clap_vp, "bow": _bow_vp, "kick": _kick_vp, "stand": _stand_vp,
}

# --- connectives --------------------------------------------------------------------------------------------------------------
# {S} subject, {P} pronoun; F = finite (agrees with the subject), Fp = finite after the pronoun, G = gerund
CONNECT = {
    1: ["{S} {F1}", "{S} is {G1}", "we see {S} {G1}", "{S} can be seen {G1}"],
    2: ["{S} {F1} then {F2}", "{S} {F1}, then {F2}", "{S} {F1} and then {F2}", "{S} {F1} and {F2}",
        "{S} {F1} before {G2}", "{S} {F1}. after that, {P} {F2p}", "first, {S} {F1}, then {P} {F2p}",
        "after {G1}, {S} {F2}", "{S} {F1}, and after that {F2}", "{S} {F1}. {P} then {F2p}",
        "{S} {F1} and afterwards {F2}", "{S} is {G1} and then {G2}"],
    3: ["{S} {F1}, {F2} and then {F3}", "{S} {F1}, then {F2}, and finally {F3}",
        "first {S} {F1}, then {P} {F2p}, and then {P} {F3p}", "{S} {F1} then {F2} before {G3}",
        "{S} {F1}. after that, {P} {F2p} and {F3p}", "after {G1}, {S} {F2} and then {F3}",
        "{S} {F1}, {F2}, then {F3}", "{S} {F1} and {F2}. finally {P} {F3p}"],
}
_SLOT = re.compile(r"\{(F|G)(\d)(p?)\}")


def caption(records: list[dict], rng: np.random.Generator) -> tuple[str, str]:
    """One caption (lower case, no punctuation besides commas and full stops) and its template key."""
    subject, pron = SUBJECTS[zipf_index(rng, len(SUBJECTS))]
    pos = POSSESSIVE[pron]
    vps = [VERB_PHRASES[r["kind"]](r, rng) for r in records]
    forms = CONNECT[len(records)]
    ci = int(rng.integers(len(forms)))
    pattern = forms[ci]
    pron_form = "base" if pron == "they" else "3sg"

    def slot(m):
        kind, i = m.group(1) + m.group(3), int(m.group(2)) - 1
        form = {"F": "3sg", "Fp": pron_form, "G": "ing"}[kind]
        return render(vps[i][1], form, pos)

    text = _SLOT.sub(slot, pattern)
    text = render(text.replace("{S}", subject).replace("{P}", pron), "3sg", pos)
    text = text.replace(" ,", ",").replace(" .", ".")
    key = f"c{len(records)}.{ci}|" + "|".join(k for k, _ in vps)
    return text, key


def describe(records: list[dict], rng: np.random.Generator, n: int = 3) -> tuple[list[str], list[str]]:
    """``n`` distinct captions (and their template keys) for a clip's primitives."""
    texts, keys = [], []
    for _ in range(50 * n):
        text, key = caption(records, rng)
        if text not in texts:
            texts.append(text)
            keys.append(key)
        if len(texts) == n:
            break
    while len(texts) < n:  # a grammar this small for a clip is not expected, but never return fewer
        texts.append(texts[-1])
        keys.append(keys[-1])
    return texts, keys
