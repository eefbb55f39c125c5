"""Checks of command-line values that the project's commands share: integer ranges and repeated
values, each refused with a message naming the flag, before any work."""

from __future__ import annotations

import argparse
import functools
import sys
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from ubvms_gym.io import NO_ROOM, WriteFailed, short, write_reason

#: The range of a NumPy / SB3 seed (``np.random.seed`` takes [0, 2**32 - 1]).
SEED_RANGE = (0, 2**32 - 1)
#: Why a count of episodes run as one batch is bounded (``check_count``): the vector env's own bound.
ONE_BATCH = "the episodes run as one vector env, of at most MAX_NUM_ENVS sub-envs"


def check_int(flag: str, value: Any, low: int, high: int) -> int:
    """``value`` if it is an integer in [``low``, ``high``]; else ValueError naming ``flag`` and the range."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{flag} must be an integer in [{low}, {high}], got {short(value)}")
    return value


def check_count(flag: str, value: int, high: int, why: str) -> None:
    """ValueError naming ``flag`` unless the count ``value`` is in [1, ``high``]; ``why`` says what
    bounds it (a batch of that many sub-envs: ``MAX_NUM_ENVS``), where a larger count failed."""
    if value < 1:
        raise ValueError(f"{flag} must be >= 1 (a count in [1, {high}]), got {value}")
    if value > high:
        raise ValueError(f"{flag} must be <= {high} (a count in [1, {high}]: {why}), got {value}")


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


_Main = TypeVar("_Main", bound=Callable[..., Any])


def exits_on_write_failure(prog: str) -> Callable[[_Main], _Main]:
    """Decorate a command's ``main``: a write that fails (``ubvms_gym.io.WriteFailed``, or any OSError
    of ``NO_ROOM``: a full disk, a file size limit, a quota) exits 2 with one line,
    ``PROG: error: PATH: write failed: reason``, instead of a traceback. The writers keep what their
    files held before (atomic writes, result sets, checkpoints)."""

    def wrap(main: _Main) -> _Main:
        @functools.wraps(main)
        def run(*args: Any, **kwargs: Any) -> Any:
            try:
                return main(*args, **kwargs)
            except OSError as exc:
                if isinstance(exc, WriteFailed):
                    message = str(exc)
                elif exc.errno in NO_ROOM:
                    message = f"{exc.filename or 'a file'}: write failed: {write_reason(exc)}"
                else:
                    raise
                print(f"{prog}: error: {message}", file=sys.stderr)
                raise SystemExit(2) from None

        return run  # type: ignore[return-value]

    return wrap
