"""Surface realisation of model captions: TM2T's vocabulary is lemmatised ("a person walk straight forward for
four step"), so a machine caption stands out beside human ones. :func:`realise` inflects the model's words with
``lemminflect`` and a few agreement rules ("a person walks straight forward for four steps"); the words and their
order never change, only their forms. A pure function (no spaCy model: the part of speech of a word comes from
the caller's lexicon when given, e.g. the tags the training corpus gave each vocabulary word, else from the
project's word lists and lemminflect's own lexicon, and above all from its place in the caption).

Rules, applied left to right over clauses:

* a subject (``a person``, ``the man``, ``someone``, ``he``, ``they``...) opens a clause; the first verb after it,
  or after a coordinating ``and`` / ``then`` / ``after that`` / ``afterwards``, is finite: third-person singular
  subject -> VBZ ("walks"), plural subject -> the base form;
* ``is`` / ``are`` / ``was`` + verb -> VBG ("is doing"); ``be`` after a modal + verb -> VBN ("can be seen"), and
  a verb after a passive of perception -> VBG ("can be seen doing");
* ``before`` / ``while`` / ``without`` / ``after`` (not "after that") + verb -> VBG ("before bowing");
* ``with`` + (possessive) + body noun + verb -> VBN ("with their arms stretched out");
* a number above one (or ``both``, ``several``, ``few``...) + (adjective) + noun -> plural ("four steps",
  "ninety degrees", "both arms"); ``with`` + a bare body noun -> plural ("with arms extended");
* ``clap`` + possessive + ``hand`` -> "hands".
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ["realise", "realise_words"]

SINGULAR_SUBJECTS = frozenset({"person", "man", "woman", "figure", "someone", "somebody", "he", "she", "it", "human",
                               "individual", "character", "guy", "boy", "girl", "child", "dancer", "subject",
                               "actor", "athlete", "player", "lady", "gentleman", "body"})
PLURAL_SUBJECTS = frozenset({"they", "people", "we", "you", "i", "persons", "men", "women"})
PRONOUN_SUBJECTS = frozenset({"he", "she", "it", "they", "someone", "somebody", "we", "you", "i"})
DETERMINERS = frozenset({"a", "an", "the", "this", "that", "one"})
POSSESSIVES = frozenset({"their", "his", "her", "its", "the", "one", "a", "both", "each"})
NUMBERS = {"two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10,
           "eleven": 11, "twelve": 12, "fifteen": 15, "twenty": 20, "thirty": 30, "forty": 40, "fifty": 50,
           "sixty": 60, "seventy": 70, "eighty": 80, "ninety": 90, "hundred": 100, "several": 2, "few": 2,
           "many": 2, "both": 2, "multiple": 2, "some": 2}
BE_PROGRESSIVE = frozenset({"is", "are", "was", "were", "am", "keeps", "keep", "starts", "start", "stops"})
MODALS = frozenset({"can", "could", "will", "would", "may", "might", "should", "must", "to"})
GERUND_PREPOSITIONS = frozenset({"before", "while", "without", "after", "by", "from", "of", "when"})
COORDINATORS = frozenset({"and", "then", "afterwards", "afterward", "finally", "also", "later", "next"})
PERCEPTION = frozenset({"see", "seen", "shown", "show", "observe", "observed", "watch", "watched"})
# never verbs in a caption, whatever lemminflect's lexicon allows ("downs", "forwarded")
NON_VERBS = frozenset({
    "a", "an", "the", "and", "then", "after", "that", "this", "afterwards", "afterward", "before", "while", "with",
    "up", "down", "forward", "forwards", "back", "backward", "backwards", "left", "right", "ahead", "straight",
    "around", "out", "over", "in", "on", "off", "to", "for", "at", "of", "by", "from", "into", "onto", "towards",
    "toward", "sideways", "side", "again", "still", "twice", "once", "slowly", "quickly", "fast", "slow", "away",
    "their", "his", "her", "its", "both", "each", "one", "two", "three", "four", "five", "six", "seven", "eight",
    "nine", "ten", "ninety", "full", "quarter", "half", "very", "also", "finally", "next", "as", "if", "like",
    "clockwise", "counterclockwise", "anticlockwise", "above", "below", "behind", "front", "across", "through",
    "hand", "arm", "leg", "foot", "feet", "knee", "head", "shoulder", "body", "degree", "time", "circle",
    "moment", "pace", "crouch", "he", "she", "they", "it", "someone", "person", "man", "woman", "figure",
    "can", "could", "will", "would", "may", "might", "should", "must", "is", "are", "was", "were", "am",
})
BODY_NOUNS = frozenset({"arm", "hand", "leg", "foot", "knee", "shoulder", "elbow", "finger", "toe", "hip", "eye",
                        "thigh", "wrist", "ankle", "fist", "palm", "heel"})
PLURALISABLE = frozenset({"step", "time", "degree", "pace", "arm", "hand", "leg", "foot", "knee", "squat", "jump",
                          "lap", "turn", "circle", "kick", "second", "meter", "metre", "stride", "hop", "punch",
                          "stair", "clap", "bow", "wave", "lunge", "shoulder", "finger", "spin", "rotation",
                          "stomp", "sidestep", "ball", "chair"} | BODY_NOUNS)


def _is_verb(word: str, pos: Mapping[str, Iterable[str]] | None) -> bool:
    if pos is not None and word in pos:
        tags = pos[word]
        tags = {tags} if isinstance(tags, str) else set(tags)
        return "VERB" in tags or "Act_VIP" in tags
    if word in NON_VERBS or not word.isalpha():
        return False
    from worker.motion.text import ACT_LIST

    if word in ACT_LIST:
        return True
    from lemminflect import getAllInflections

    return bool(getAllInflections(word, upos="VERB"))


def _inflect(word: str, tag: str) -> str:
    from lemminflect import getInflection

    if tag == "VBZ" and word == "be":
        return "is"
    forms = getInflection(word, tag=tag)
    return forms[0] if forms else word


def _plural(word: str) -> str:
    from lemminflect import getInflection

    if word == "foot":
        return "feet"
    forms = getInflection(word, tag="NNS")
    return forms[0] if forms else word


def realise_words(words: list[str], pos: Mapping[str, Iterable[str]] | None = None) -> list[str]:
    """The model's words (lemmas) -> the same words inflected (a list of the same length)."""
    words = [str(w) for w in words]
    low = [w.lower() for w in words]
    out = list(words)
    n = len(words)
    singular = True           # the current clause's subject
    expect = True             # the next verb is a clause's finite verb
    pending_subject = False   # a determiner was read at a clause start: the next noun is the subject
    i = 0
    while i < n:
        w = low[i]
        prev = low[i - 1] if i else ""
        prev2 = low[i - 2] if i > 1 else ""
        # subjects
        if w in PRONOUN_SUBJECTS and (i == 0 or expect or prev in COORDINATORS or prev == "that"):
            singular = w not in PLURAL_SUBJECTS
            expect, pending_subject = True, False
            i += 1
            continue
        if w in DETERMINERS and (i == 0 or expect) and i + 1 < n and (low[i + 1] in SINGULAR_SUBJECTS
                                                                     or low[i + 1] in PLURAL_SUBJECTS):
            pending_subject = True
            i += 1
            continue
        if pending_subject and (w in SINGULAR_SUBJECTS or w in PLURAL_SUBJECTS):
            singular = w not in PLURAL_SUBJECTS
            pending_subject, expect = False, True
            i += 1
            continue
        # plurals after numbers and quantifiers
        if w in PLURALISABLE:
            q = prev if prev in NUMBERS else (prev2 if prev2 in NUMBERS and not _is_verb(prev, None)
                                              and prev not in ("and", "or") else "")
            bare_body_after_with = w in BODY_NOUNS and prev == "with"
            clap_hands = w == "hand" and prev in ("their", "his", "her") and prev2 in ("clap", "claps")
            verb_here = q and expect and _is_verb(w, pos) and i + 1 < n and low[i + 1] in DETERMINERS
            if (q or bare_body_after_with or clap_hands) and not verb_here:
                out[i] = _plural(words[i])
                i += 1
                continue
        # verbs
        if _is_verb(w, pos):
            if prev in BE_PROGRESSIVE or prev in PERCEPTION and prev2 == "be" or prev in ("seen", "shown"):
                out[i] = _inflect(words[i], "VBG")
                expect = False
            elif prev == "be" and prev2 in MODALS and w in PERCEPTION:
                out[i] = _inflect(words[i], "VBN")
                expect = False
            elif prev in MODALS or prev == "be":
                expect = False  # "can jump", "to turn"
            elif prev in GERUND_PREPOSITIONS and not (prev == "after" and i + 1 < n and low[i + 1] == "that"):
                out[i] = _inflect(words[i], "VBG")
            elif expect:
                out[i] = _inflect(words[i], "VBZ") if singular else words[i]
                expect = False
            elif _after_with_noun(low, i):
                out[i] = _inflect(words[i], "VBN")
            i += 1
            continue
        if w in COORDINATORS or (w == "that" and prev == "after") or (w == "after" and low[i + 1:i + 2] == ["that"]):
            expect = True
        elif w in MODALS or w in BE_PROGRESSIVE:
            expect = False
        i += 1
    return out


def _after_with_noun(low: list[str], i: int) -> bool:
    """``with [their|both] arm(s) <verb>``: a participle."""
    j = i - 1
    if j >= 0 and low[j] in BODY_NOUNS:
        j -= 1
        if j >= 0 and low[j] in POSSESSIVES | {"left", "right"}:
            j -= 1
            if j >= 0 and low[j] in POSSESSIVES:
                j -= 1
        return j >= 0 and low[j] == "with"
    return False


def realise(caption: str | list[str], pos: Mapping[str, Iterable[str]] | None = None) -> str:
    """A model caption (a string of words or the word list) -> its realised text. Empty in, empty out."""
    words = caption.split() if isinstance(caption, str) else list(caption)
    if not words:
        return ""
    return " ".join(realise_words(words, pos))
