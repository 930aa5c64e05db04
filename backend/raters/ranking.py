"""A rater's ranking, validated on the server: the one grammar the widget (frontend/src/ranking.js) shares.

A ranking is the display indices 0…N-1, most preferred first. The AMT wording asks for commas
("2,1,3,4,5,0"); commas, semicolons, spaces (and their full-width forms, which East-Asian keyboards type)
all separate numbers, and a run of separators counts as one, so "5 4 3 2 1 0", "5;4;3;2;1;0" and
"2, 1,,3 4;5 0" are all accepted. Only ASCII digits make a number. Anything that is not a permutation of
exactly those indices is refused with sentences that say what is wrong, in a fixed order (bad tokens as they
come, then numbers out of range, repeated numbers and missing numbers, each ascending), and the caller
stores nothing. frontend/tests/fixtures/ranking_cases.json is the shared table of cases: both this parser
and the widget's must give exactly its orders and messages.
"""
import re

# Generous for any N ≤ 10 with spaces ("9, 8, 7 …" is 28 characters), small enough to refuse pastes.
MAX_INPUT_CHARS = 200
SEPARATORS = re.compile(r"[,;\uff0c\uff1b\u3001 \t\r\n\u00a0\u3000]+")
_NUMBER = re.compile(r"[0-9]+", re.ASCII)


class RankingError(ValueError):
    """The problems with a submitted ranking, each a sentence for the rater."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__(" ".join(problems))


def example(n: int) -> str:
    """The AMT example adapted to N: "2,1,3,4,5,0" for six candidates."""
    if n < 3:
        return ",".join(str(i) for i in reversed(range(n)))
    return ",".join(str(i) for i in [2, 1, *range(3, n), 0])


def tokens(text: str) -> list[str]:
    """The entries of a typed list: split at any run of separators, empty ends dropped."""
    return [t for t in SEPARATORS.split(text) if t]


def _names(numbers: list[int]) -> str:
    words = [str(k) for k in numbers]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def parse_ranking(text: str | None, n: int) -> list[int]:
    """The display indices in the order given, or RankingError naming every problem found."""
    if n < 1:
        raise ValueError("a ranking needs at least one candidate")
    span = f"0–{n - 1}"
    text = text or ""
    if len(text) > MAX_INPUT_CHARS:
        raise RankingError([f"The answer is {len(text)} characters long; enter just the {n} numbers {span}."])
    parts = tokens(text)
    if not parts:
        raise RankingError([f"Please enter your ranking: the numbers {span}, most preferred first (e.g. {example(n)})."])

    problems: list[str] = []
    numbers: list[int] = []
    for token in parts:
        if _NUMBER.fullmatch(token):
            numbers.append(int(token))
        else:
            shown = token if len(token) <= 20 else token[:20] + "…"
            problems.append(f"'{shown}' is not a number.")

    seen: dict[int, int] = {}
    for k in numbers:
        seen[k] = seen.get(k, 0) + 1
    problems += [f"{k} is not one of {span}." for k in sorted(seen) if k >= n]
    problems += [f"{k} is listed {'twice' if c == 2 else f'{c} times'}." for k, c in sorted(seen.items())
                 if k < n and c > 1]
    missing = [k for k in range(n) if k not in seen]
    if missing:
        problems.append(f"{_names(missing)} {'is' if len(missing) == 1 else 'are'} missing.")
    if problems:
        raise RankingError(problems)
    return numbers
