"""The study side of the protocols (docs/platform.md, "Protocols"): how many candidates a task shows and the
study's criteria (named questions). What a rater answers is backend/raters/answers.py's."""
import re

from backend.studies.models import Study

DEFAULT_KEY = "overall"  # the one implicit criterion of a study without named criteria
PAIRWISE_SHOWN = 2
BEST_OF_N_MIN, BEST_OF_N_MAX = 2, 4
MAX_CRITERIA = 6
MAX_QUESTION_CHARS = 300
_KEY = re.compile(r"[a-z0-9]+(?:[-_][a-z0-9]+)*")


def shown_per_task(study: Study, available: int) -> int:
    """How many candidates a task of an item with `available` (unmerged) candidates shows."""
    if study.protocol == Study.Protocol.PAIRWISE:
        return min(PAIRWISE_SHOWN, available)
    if study.protocol == Study.Protocol.BEST_OF_N:
        return min(study.shown_per_task or BEST_OF_N_MAX, available)
    return available


def clean_criteria(value) -> list[dict]:
    """Validate a study's criteria: [] or two or more {"key", "question"} with distinct slug keys. Raises
    ValueError with a sentence per problem (TypeError when it is not a list at all)."""
    if value in (None, ""):
        return []
    if not isinstance(value, list):
        raise TypeError("Criteria must be a list of {key, question}.")
    problems, out, seen = [], [], set()
    for n, c in enumerate(value, 1):
        if not isinstance(c, dict) or set(c) != {"key", "question"}:
            problems.append(f"Criterion {n} must have exactly a key and a question.")
            continue
        key, question = str(c["key"]).strip(), " ".join(str(c["question"]).split())
        if not _KEY.fullmatch(key) or len(key) > 40:
            problems.append(f"Criterion {n}: the key '{key[:40]}' must be lower-case letters, digits, - or _ "
                            "(at most 40 characters), e.g. matches-text.")
        elif key in seen:
            problems.append(f"Criterion {n}: the key '{key}' is used twice.")
        if not question:
            problems.append(f"Criterion {n} has no question.")
        elif len(question) > MAX_QUESTION_CHARS:
            problems.append(f"Criterion {n}: the question is longer than {MAX_QUESTION_CHARS} characters.")
        seen.add(key)
        out.append({"key": key, "question": question})
    if len(out) == 1 and not problems:
        problems.append("One question is the study's own: leave the criteria empty, or name two or more.")
    if len(value) > MAX_CRITERIA:
        problems.append(f"At most {MAX_CRITERIA} criteria per study.")
    if problems:
        raise ValueError(" ".join(problems))
    return out
