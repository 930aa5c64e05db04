"""Natural order for item ids: synth_2 before synth_10 (people number items; text order misleads)."""
import re

_DIGITS = re.compile(r"(\d+)")


def natural_key(text: str) -> tuple:
    """Sort key splitting digit runs into numbers: natural_key("synth_10") > natural_key("synth_2")."""
    return tuple((0, int(part), "") if part.isdigit() else (1, 0, part.casefold())
                 for part in _DIGITS.split(str(text)) if part)
