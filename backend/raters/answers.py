"""What a task asks and what a rater answered, for each protocol (docs/platform.md, "Protocols").

The one parse and validation of a submitted answer, and the one reader of stored answers. A study asks one
or more criteria (named questions; none named = one implicit criterion "overall"), each answered with the
study's protocol about the same shown candidates. `Task.answer` is `{criterion_key: answer}`:

- ranking: display indices most to least preferred (backend/raters/ranking.py's grammar and messages);
- pairwise / best_of_n: `{"verdict": V, "pick": k}` with V "pick" (k the chosen display index), "same"
  (pairwise: about the same), "all_good" (best_of_n) or "all_bad" (both protocols; "both bad" in a pair);
  k is None unless V is "pick".

Form fields: a ranking criterion is typed into `ranking` (the only criterion) or `ranking-<key>`; a choice
criterion is the radio group `choice-<key>` whose values are the display index ("0".."3") or the verdict.
A bad submission raises AnswerError naming every problem; the caller stores nothing and shows the page
again with the rater's values (`entered`).
"""
from dataclasses import dataclass

from backend.raters.ranking import RankingError, parse_ranking
from backend.studies.models import Study
from backend.studies.protocols import BEST_OF_N_MAX, DEFAULT_KEY, PAIRWISE_SHOWN

LABELS = "ABCD"  # the screen names of the shown candidates of a choice protocol (keys A–D and 1–4)

# The verdicts each choice protocol offers besides a pick, with the words raters and researchers read.
VERDICTS = {
    Study.Protocol.PAIRWISE: {"same": "About the same", "all_bad": "Both bad"},
    Study.Protocol.BEST_OF_N: {"all_good": "All good", "all_bad": "All bad"},
}


class AnswerError(ValueError):
    """The problems with a submitted answer, each a sentence for the rater."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__(" ".join(problems))


@dataclass(frozen=True)
class Criterion:
    key: str
    question: str  # "" for the implicit criterion: the protocol's own wording asks it


def is_choice(study: Study) -> bool:
    return study.protocol in VERDICTS


def criteria(study: Study) -> list[Criterion]:
    """The study's criteria in order; [] stored means the one implicit criterion "overall"."""
    return [Criterion(c["key"], c["question"]) for c in study.criteria] or [Criterion(DEFAULT_KEY, "")]


def first_key(study: Study) -> str:
    """The criterion whose answer fills Task.ranking and decides attention checks and the quiz."""
    return criteria(study)[0].key


def field_name(study: Study, key: str) -> str:
    if is_choice(study):
        return f"choice-{key}"
    return "ranking" if not study.criteria else f"ranking-{key}"


def label(k: int) -> str:
    return LABELS[k] if 0 <= k < len(LABELS) else str(k)


def options(study: Study, n: int) -> str:
    """The choices in words: "A or B, “About the same” or “Both bad”"."""
    picks = [label(k) for k in range(n)]
    picks = picks[0] if len(picks) == 1 else ", ".join(picks[:-1]) + " or " + picks[-1]
    extra = " or ".join(f"“{w}”" for w in VERDICTS[study.protocol].values())
    return f"{picks}, {extra}"


def _named(c: Criterion, several: bool) -> str:
    return f"“{c.question}”: " if several else ""


def parse_choice(study: Study, value: str | None, n: int) -> dict:
    """One criterion's choice answer from its form value, or AnswerError."""
    value = (value or "").strip()
    if not value:
        raise AnswerError([f"Please choose {options(study, n)}."])
    if value in VERDICTS[study.protocol]:
        return {"verdict": value, "pick": None}
    if value.isascii() and value.isdigit() and int(value) < n:
        return {"verdict": "pick", "pick": int(value)}
    shown = value if len(value) <= 20 else value[:20] + "…"
    raise AnswerError([f"'{shown}' is not one of the answers; choose {options(study, n)}."])


def parse_answer(study: Study, data, n: int) -> dict:
    """{criterion_key: answer} from the submitted form `data` (a mapping) for a task showing n candidates,
    or AnswerError naming every problem (each prefixed by its question when there are several)."""
    crits = criteria(study)
    several = len(crits) > 1
    out, problems = {}, []
    for c in crits:
        raw = data.get(field_name(study, c.key))
        try:
            out[c.key] = parse_choice(study, raw, n) if is_choice(study) else parse_ranking(raw, n)
        except (AnswerError, RankingError) as exc:
            problems += [_named(c, several) + p for p in exc.problems]
    if problems:
        raise AnswerError(problems)
    return out


def entered(study: Study, data) -> dict:
    """The rater's values by field name, to show the page again after a refused submission."""
    return {field_name(study, c.key): (data.get(field_name(study, c.key)) or "")[:200] for c in criteria(study)}


def answer_for(task, criterion_key: str):
    """A stored task's answer to one criterion (see the module docstring), or None when it has none. Tasks
    stored before protocols existed have only Task.ranking: that is their "overall" answer."""
    if task.answer is not None:
        return task.answer.get(criterion_key)
    if criterion_key == DEFAULT_KEY:
        return task.ranking
    return None


def picked(answer) -> int | None:
    """The chosen display index of a choice answer (None for a verdict); for a ranking, its first."""
    if isinstance(answer, list):
        return answer[0] if answer else None
    if isinstance(answer, dict):
        return answer.get("pick")
    return None


def first_choice(study: Study, task) -> int | None:
    """The candidate id a task put first on the study's first criterion (a ranking's first, a choice's pick;
    None for a verdict or no answer): what the quiz compares with the ground truth."""
    k = picked(answer_for(task, first_key(study)))
    return task.shown_order[k] if k is not None else None


def describe(answer) -> str:
    """An answer in words, for review and progress pages: "picked B", "about the same", "ranked 2,0,1"."""
    if answer is None:
        return "no answer"
    if isinstance(answer, list):
        return "ranked " + ",".join(str(k) for k in answer)
    verdict = answer.get("verdict")
    if verdict == "pick":
        return f"picked {label(answer['pick'])}"
    return {"same": "about the same", "all_bad": "all bad", "all_good": "all good"}.get(verdict, "no answer")


def in_words(study: Study, task) -> list[tuple[str, str]]:
    """(question, answer in words) per criterion of a task; the question is "" for the implicit criterion.
    Pairwise "all_bad" reads "both bad"."""
    out = []
    for c in criteria(study):
        words = describe(answer_for(task, c.key))
        if words == "all bad" and study.protocol == Study.Protocol.PAIRWISE:
            words = "both bad"
        out.append((c.question, words))
    return out


def tally(study: Study, tasks) -> list[dict]:
    """Accepted answers of a choice study counted per question, in words (for the progress page): the picks
    by screen position, so a lean towards A shows, then the verdicts. [] for a ranking."""
    if not is_choice(study):
        return []
    crits = criteria(study)
    m = PAIRWISE_SHOWN if study.protocol == Study.Protocol.PAIRWISE else (study.shown_per_task or BEST_OF_N_MAX)
    counts = [dict.fromkeys([f"picked {label(k)}" for k in range(m)]
                            + [describe({"verdict": v}) for v in VERDICTS[study.protocol]], 0) for _ in crits]
    for task in tasks:
        for n, c in enumerate(crits):
            words = describe(answer_for(task, c.key))
            if words in counts[n]:
                counts[n][words] += 1
    both = {"all bad": "both bad"} if study.protocol == Study.Protocol.PAIRWISE else {}
    return [{"question": c.question, "counts": [{"answer": both.get(w, w), "n": k} for w, k in counts[n].items()]}
            for n, c in enumerate(crits)]
