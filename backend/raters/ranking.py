"""The comma-list ranking of the MTurk protocol, validated on the server.

A ranking is the display indices 0…N-1, most preferred first, separated by commas ("2, 1, 3, 4, 5, 0").
Anything that is not a permutation of exactly those indices is refused with messages that say what is
wrong, and the caller stores nothing.
"""
import re

# Generous for any N ≤ 10 with spaces ("9, 8, 7 …" is 28 characters), small enough to refuse pastes.
MAX_INPUT_CHARS = 200
_NUMBER = re.compile(r"[0-9]+", re.ASCII)


class RankingError(ValueError):
    """The problems with a submitted ranking, each a sentence for the rater."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("; ".join(problems))


def example(n: int) -> str:
    """The AMT example adapted to N: "2,1,3,4,5,0" for six candidates."""
    if n < 3:
        return ",".join(str(i) for i in reversed(range(n)))
    return ",".join(str(i) for i in [2, 1, *range(3, n), 0])


def _names(numbers: list[int]) -> str:
    words = [str(k) for k in numbers]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def parse_ranking(text: str | None, n: int) -> list[int]:
    """The display indices in the order given, or RankingError naming every problem found."""
    if n < 1:
        raise ValueError("a ranking needs at least one candidate")
    span = f"0–{n - 1}"
    text = (text or "").strip()
    if not text:
        raise RankingError([f"Please enter your ranking: the numbers {span}, separated by commas (e.g. {example(n)})."])
    if len(text) > MAX_INPUT_CHARS:
        raise RankingError([f"The answer is {len(text)} characters long; enter just the {n} numbers {span} separated by commas."])

    problems: list[str] = []
    numbers: list[int] = []
    for position, raw in enumerate(text.split(","), start=1):
        token = raw.strip()
        if not token:
            problems.append(f"Entry {position} is empty (two commas in a row, or a comma at the end?).")
        elif _NUMBER.fullmatch(token):
            numbers.append(int(token))
        elif all(_NUMBER.fullmatch(part) for part in token.split()):
            problems.append(f"'{token}' is not a number: separate the numbers with commas, not spaces.")
        else:
            shown = token if len(token) <= 20 else token[:20] + "…"
            problems.append(f"'{shown}' is not a number.")

    seen: dict[int, int] = {}
    for k in numbers:
        seen[k] = seen.get(k, 0) + 1
    for k in sorted(seen):
        if not 0 <= k < n:
            problems.append(f"{k} is not one of {span}.")
    for k, count in sorted(seen.items()):
        if 0 <= k < n and count > 1:
            problems.append(f"{k} is listed {'twice' if count == 2 else f'{count} times'}.")
    missing = [k for k in range(n) if k not in seen]
    if missing:
        problems.append(f"{_names(missing)} {'is' if len(missing) == 1 else 'are'} missing.")
    if problems:
        raise RankingError(problems)
    return numbers
