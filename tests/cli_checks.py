"""Helpers of the hostile-input tests: a CLI that must refuse, and work that must not start."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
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


def probe_task() -> Any:
    """A task of the station's stages, classes and keyword model under the name ``probe`` (not
    registered): a base the task-table tests vary one field of (``dataclasses.replace``)."""
    from ubvms_gym.sim.spec import TaskSpec
    from ubvms_gym.tasks import Task, station

    return Task(name="probe", title="Probe", entry_point="ubvms_gym.envs.station:UBVMSStationEnv",
                vector_entry_point="ubvms_gym.envs.vector:UBVMSStationVectorEnv", spec=TaskSpec,
                stages="station", layout=station.layout)  # fmt: skip


def write_run(res: Path, data: dict) -> None:
    """``data`` as ``res/results.json`` and the board the leaderboard's own ``markdown`` makes of it,
    as a forger who knows the tools would write both."""
    from ubvms_bench import leaderboard

    (res / "results.json").write_text(json.dumps(data))
    track = leaderboard.Interface()
    md = leaderboard.markdown(data["aggregate"], data["episodes"], data["suite"], data["seeds"], {},
                              data["relative_score"], track.metrics(), track, data.get("skipped"))  # fmt: skip
    (res / "LEADERBOARD.md").write_text(md)
