"""ubvms_bench/tools/reach_figure.py (the reach figure): what it writes against the numbers computed
here directly, on single-env episodes (the script runs every seed in one vector batch) and by hand
from the recorded arrays."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import baselines
import ubvms_gym
from ubvms_bench.tools import reach_figure as tool
from ubvms_gym.eval.rollout import record_trajectory

SEEDS, STEPS = [0, 4], 100  # 5 s: two reach cycles and the start of the third


def _direct(name: str, seed: int) -> dict[str, float | None]:
    """The table's numbers of one single-env episode, by hand from its arrays (table units)."""
    env = gym.make(ubvms_gym.INTERVENTION_ENV_ID, max_episode_steps=STEPS, **tool.TASK)
    tr = record_trajectory(env, baselines.make(name, env), seed=seed)
    env.close()
    assert tr.steps == STEPS and not np.any(tr.disturbance)
    e = np.hypot(tr.pose_error[:, 0], tr.pose_error[:, 1])
    observer = None
    if tr.d_hat is not None:
        observer = 1e3 * float(np.max(np.hypot(tr.d_hat[:, 0], tr.d_hat[:, 1])))  # the true d is 0
    return {
        "max_exy": 1e3 * float(e[1:].max()),  # the whole episode after the reset (the start is on the target)
        "rms_exy": 1e3 * float(np.sqrt(np.mean(e[1:] ** 2))),
        "max_epsi": math.degrees(float(np.abs(tr.pose_error[:, 2]).max())),
        "rms_epsi": math.degrees(float(np.sqrt(np.mean(tr.pose_error[1:, 2] ** 2)))),
        "rms_force": float(np.sqrt(np.mean(tr.wrench[:, 0] ** 2 + tr.wrench[:, 1] ** 2))),
        "peak_arm": float(np.max(np.hypot(tr.arm_wrench[:, 0], tr.arm_wrench[:, 1]))),
        "observer_xy": observer,
        "terminated": float(tr.terminated),
    }


def test_reach_figure_writes_the_figure_and_the_numbers_of_the_episodes(tmp_path: Path) -> None:
    out = tmp_path / "manipulator"
    results = tool.make_figure(out, SEEDS, STEPS)
    assert sorted(p.name for p in out.iterdir()) == sorted(tool.OUTPUTS)
    with Image.open(out / "reach.png") as im:
        assert im.format == "PNG" and im.size[0] > 1000 and im.size[1] > 800
    with Image.open(out / "frame.png") as im:
        assert im.format == "PNG" and im.size == (640, 480)
    saved = json.loads((out / "reach.json").read_text())
    assert saved["seeds"] == SEEDS and saved["steps"] == STEPS and saved["results"] == results
    assert list(tool.ENTRANTS) == ["antsmc", "dobc_antsmc", "dobc_arm_ff"] == list(results)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in (out / "reach.md").read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| entrant")}  # fmt: skip
    assert list(rows) == list(results)
    for label, (name, _, _) in tool.ENTRANTS.items():
        direct = [_direct(name, seed) for seed in SEEDS]
        for key, values in results[label].items():
            want = [d[key] for d in direct]
            if None in want:
                assert values == want, f"{label} {key}"
                continue
            # rtol 1e-5: the tool's values are quantised to 6 digits (ubvms_gym.eval.rounding)
            np.testing.assert_allclose(values, want, rtol=1e-5, atol=1e-12, err_msg=f"{label} {key}")
        cells = rows[label].split(" | ")[1:-1]
        assert len(cells) == len(tool.COLUMNS)
        for cell, key in zip(cells, tool.COLUMNS):
            if direct[0][key] is None:
                assert cell == "-"
                continue
            vals = np.array([d[key] for d in direct])
            mean, worst = (float(v) for v in re.fullmatch(r"(\S+) \((\S+)\)", cell).groups())
            assert mean == pytest.approx(vals.mean(), rel=5e-3) and worst == pytest.approx(vals.max(), rel=5e-3)
    # The arm acts and the payload is held in at least one episode; the observer-free entrant has no estimate.
    assert min(results["antsmc"]["peak_arm"]) > 0.5 and results["antsmc"]["observer_xy"] == [None, None]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--steps", "2.5"], "argument --steps: must be an integer, got '2.5'"),
        (["--seeds", "1", "-2"], "argument --seeds: must be >= 0, got -2"),
        (["--seeds", "1", "1"], r"argument --seeds: repeated seed in \[1, 1\]"),
        (["--steps", "20", "--out", "{mine}"], r"argument --out: .*\['notes.txt'\]"),
    ],
)
def test_reach_figure_refuses_bad_arguments_before_writing(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Exit 2 with argparse's message naming the flag, and nothing written (a folder holding a file the
    script does not write is refused, its file left alone)."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    argv = [a.replace("{mine}", str(mine)) for a in argv]
    with pytest.raises(SystemExit) as exc:
        tool.main(argv if "--out" in argv else [*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "out").exists() and sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
