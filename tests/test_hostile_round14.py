"""The fourteenth red-team round's breaks: the README tool published a run whose best baselines were
listed as skipped, crashed on a missing board, an extra aggregate entry or a malformed source, and
said nothing of the files a failed write had already changed; the Makefile's stamp was shared by
checkouts; figures took misshapen trajectories."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2, write_run

import baselines
from ubvms_bench.tools import update_readme
from ubvms_gym.eval.rollout import record_trajectory
from ubvms_gym.viz.plotting import plot_trajectory

ROOT = Path(__file__).resolve().parents[1]


def _copy(tmp_path: Path) -> Path:
    res = tmp_path / "res"
    shutil.copytree(ROOT / "results", res)
    return res


def test_a_run_whose_baselines_are_listed_as_skipped_is_not_published(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``mpc``, ``dobc_mpc`` and ``dobc_antsmc`` moved to ``skipped``, statistics recomputed: published."""
    res = _copy(tmp_path)
    data = json.loads((res / "results.json").read_text())
    hidden = ("mpc", "dobc_mpc", "dobc_antsmc")
    data["episodes"] = [r for r in data["episodes"] if r["entrant"] not in hidden]
    data["skipped"] = {**data.get("skipped", {}), **{n: "trained on the intervention task" for n in hidden}}
    write_run(res, data)
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert "baselines ['dobc_antsmc', 'dobc_mpc', 'mpc'] are not scored: publish only the full run" in err


def test_a_missing_board_and_an_extra_aggregate_entry_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    res = _copy(tmp_path)
    (res / "LEADERBOARD.md").unlink()
    assert "LEADERBOARD.md: no such file" in exit_2(update_readme.main, ["--results", str(res)], capsys)
    res2 = _copy(tmp_path / "b")
    data = json.loads((res2 / "results.json").read_text())
    data["aggregate"]["ghost"] = data["aggregate"]["zero"]  # was a raw StopIteration
    (res2 / "results.json").write_text(json.dumps(data))
    assert "the aggregate of 'ghost' is not its episodes'" in exit_2(
        update_readme.main, ["--results", str(res2)], capsys
    )


def test_a_malformed_throughput_or_claims_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "throughput.json"
    bad.write_text(json.dumps({"rows": [{"key": "a"}], "targets": [{"row": "a", "name": "x", "status": "ok"}]}))
    err = exit_2(update_readme.main, ["--throughput", str(bad)], capsys)
    assert f"{bad} is not as its tool writes it" in err
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "claims.md").write_text("| claim | pass |\n|---|---|\n| a |\n")
    assert "is not as its tool writes it" in exit_2(update_readme.main, ["--reproduction", str(rep)], capsys)


def test_a_failed_write_names_the_files_already_updated(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    written: list[str] = []

    def write(path: Path, text: str) -> None:
        if written:
            raise OSError(28, "No space left on device", str(path))
        written.append(Path(path).name)

    monkeypatch.setattr(update_readme, "atomic_write", write)
    real = update_readme.sections
    monkeypatch.setattr(update_readme, "sections", lambda *a, **k: [
        (rel, name, src, (lambda b=body: b() + "\nchanged\n")) for rel, name, src, body in real(*a, **k)])  # fmt: skip
    err = exit_2(update_readme.main, [], capsys)
    assert "No space left on device" in err and "already updated: ['README.md'], from this run" in err


def test_two_checkouts_sharing_a_venv_install_each(tmp_path: Path) -> None:
    """The stamp in the venv was named by PYTHON alone: the second checkout was never installed."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "pyvenv.cfg").write_text("home = /usr/bin\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")}
    lines = []
    for name in ("a", "b"):
        checkout = tmp_path / name
        checkout.mkdir()
        for f in ("Makefile", "pyproject.toml"):
            shutil.copy(ROOT / f, checkout / f)
        out = subprocess.run(["make", "--no-print-directory", "-n", "install", f"PYTHON={venv}/bin/python"],
                             cwd=checkout, env=env, capture_output=True, text=True, check=True)  # fmt: skip
        lines.append(out.stdout.strip().splitlines()[-1])
    assert lines[0] != lines[1] and all(f'touch "{venv}/.ubvms-gym-installed-' in line for line in lines)


@pytest.mark.parametrize("field", ["pose", "wrench", "pose_error"])
def test_a_misshapen_trajectory_is_named(field: str) -> None:
    env = gym.make("UBVMS-Station-v0")
    tr = record_trajectory(env, baselines.make("pid", env), seed=0, max_steps=10)
    bad = dataclasses.replace(tr, **{field: np.asarray(getattr(tr, field))[:, :2]})
    with pytest.raises(ValueError, match=rf"^the trajectory: {field} must have shape"):
        plot_trajectory(bad)
    with pytest.raises(ValueError, match="must be real times"):
        plot_trajectory(dataclasses.replace(tr, t=tr.t.astype(complex)))
