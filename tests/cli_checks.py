"""Helpers of the hostile-input tests: a CLI that must refuse, and work that must not start."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest


def never(*args: Any, **kwargs: Any) -> None:
    """A stand-in for the work a refused input must never reach."""
    raise AssertionError("work started although an input is bad")


def exit_2(main: Callable[[list[str]], Any], argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """``main(argv)``'s stderr, asserting it exits 2 without a traceback."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert "Traceback" not in err
    return err
