"""Checks of command-line values that the project's commands share: integer ranges and repeated
values, each refused with a message naming the flag, before any work."""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any

from ubvms_gym.io import short

#: The range of a NumPy / SB3 seed (``np.random.seed`` takes [0, 2**32 - 1]).
SEED_RANGE = (0, 2**32 - 1)


def check_int(flag: str, value: Any, low: int, high: int) -> int:
    """``value`` if it is an integer in [``low``, ``high``]; else ValueError naming ``flag`` and the range."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{flag} must be an integer in [{low}, {high}], got {short(value)}")
    return value


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type``: the text as an integer in [``low``, ``high``], else argparse's error
    (``argument --flag: must be an integer in [low, high], got 'text'``, exit 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:  # also a number too long for int() (more than 4300 digits)
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high}], got {short(text)}")
        return value

    parse.__name__ = f"integer in [{low}, {high}]"
    return parse


def repeated(values: Iterable[Any]) -> list[Any]:
    """The values that occur more than once in ``values``, in first-seen order."""
    counts = Counter(values)
    return [v for v, n in counts.items() if n > 1]


def check_unique(flag: str, values: Iterable[Any], why: str = "") -> None:
    """ValueError naming ``flag`` and the repeated values if any value occurs twice; ``why`` says what
    a repeat would do."""
    twice = repeated(values)
    if twice:
        raise ValueError(f"{flag} names {short(twice)} more than once" + (f": {why}" if why else ""))
