"""ubvms_bench/tools/track_figure.py (the tracking figures): what it writes against the metrics computed
directly, on single-env episodes recorded here (the script runs every seed in one vector batch)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import baselines
import ubvms_gym  # noqa: F401  (registers the envs)
from ubvms_bench.tools import track_figure as tool
from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import record_trajectory

SEEDS, STEPS, START = [0, 3], 160, 4.0  # 8 s episodes, the steady window from 4 s


def _direct(name: str, feedforward: bool, seed: int) -> dict[str, float]:
    """The table's metrics of one single-env episode, from ``ubvms_gym.eval.metrics`` (m)."""
    current = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3,
                "direction": [-np.pi, np.pi]}]  # fmt: skip
    env = gym.make("UBVMS-Track-v0", reference={"type": "circle", "radius": 2.0, "speed": 0.2},
                   disturbances=current, max_episode_steps=STEPS)  # fmt: skip
    tr = record_trajectory(env, baselines.make(name, env, feedforward=feedforward), seed=seed)
    assert tr.steps == STEPS and np.hypot(*tr.disturbance[0, :2]) == pytest.approx(0.3)
    return {
        "rms_pos": metrics.rms_position(tr),
        "rms_steady": metrics.rms_position(tr, start=START),
        "max_track": metrics.max_tracking_error(tr, start=START),
        "rms_along": metrics.rms_along_track(tr, start=START),
        "rms_cross": metrics.rms_cross_track(tr, start=START),
        "terminated": float(tr.terminated),
    }


def test_track_figure_writes_the_figures_and_the_metrics_of_the_episodes(tmp_path: Path) -> None:
    out = tmp_path / "tracking"
    results = tool.make_figures(out, SEEDS, STEPS, START)
    assert sorted(p.name for p in out.iterdir()) == sorted(tool.OUTPUTS)
    for name in ("current.png", "feedforward.png"):
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] > 1000 and im.size[1] > 500
    with Image.open(out / "frame.png") as im:
        assert im.format == "PNG" and im.size == (640, 480)
    saved = json.loads((out / "errors.json").read_text())
    assert saved["seeds"] == SEEDS and saved["steps"] == STEPS and saved["start"] == START
    assert saved["results"] == results
    rows = {line.split(" | ")[0].lstrip("| "): line for line in (out / "errors.md").read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| entrant")}  # fmt: skip
    assert list(rows) == list(tool.ENTRANTS) == list(results)
    for label, (name, feedforward, _) in tool.ENTRANTS.items():
        direct = [_direct(name, feedforward, seed) for seed in SEEDS]
        for key, values in results[label].items():  # rtol 1e-5: quantised to 6 digits (ubvms_gym.eval.rounding)
            np.testing.assert_allclose(
                values, [d[key] for d in direct], rtol=1e-5, atol=1e-12, err_msg=f"{label} {key}"
            )
        # The markdown cells: mean (worst seed) in mm, in the order of COLUMNS, then the early ends.
        cells = re.findall(r"(\d+\.\d+) \((\d+\.\d+)\)", rows[label])
        assert len(cells) == len(tool.COLUMNS)
        for (mean, worst), key in zip(cells, tool.COLUMNS):
            vals = 1e3 * np.array([d[key] for d in direct])
            # half a printed unit (0.005 mm) plus half the 6-digit quantum of a value below 1 m (0.0005 mm)
            assert float(mean) == pytest.approx(vals.mean(), abs=0.0056)
            assert float(worst) == pytest.approx(vals.max(), abs=0.0056)
        assert rows[label].endswith(f"| {int(sum(d['terminated'] for d in direct))} of {len(SEEDS)} |")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--seeds", "1", "-2"], r"argument --seeds: must be >= 0, got \[1, -2\]"),
        (["--seeds", "1", "1"], r"argument --seeds: repeated seed in \[1, 1\]"),
        (["--steps", "100", "--start", "5"], r"argument --start: must be in \[0, 5\) s"),
    ],
)
def test_track_figure_refuses_bad_arguments_before_running(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        tool.main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


def test_track_figure_refuses_a_folder_with_files_it_does_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit) as exc:
        tool.main(["--out", str(tmp_path), "--steps", "20", "--start", "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --out:" in err and "['notes.txt']" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
