"""Red team round 15's findings, each failing on dee3c7a.

``ubvms-make-figures`` called ``baselines.make(name, env=env)`` (a gain named env since ``env`` is
positional-only) and failed at its default; ``ubvms-track-figure`` and ``ubvms-reach-figure --steps``
and ``ubvms-waypoint-shapes --episodes`` had no upper bound; ``ubvms-update-readme`` published
docs/tracking/errors.md unchecked; a card's normaliser of ``clip: 1e300`` made its policy output NaN;
counts of the tuning scripts and tools were raw ValueErrors; ``cards ship`` took a baseline's name.
Minors: train.py's ``--eval-freq`` message, ``--resume`` of a config.yaml whose ``args.algo`` was
edited, and the sweep's ``--storage`` in a folder that does not exist.
"""

from __future__ import annotations

import importlib
import json
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from cli_checks import exit_2, never

import baselines
import ubvms_gym
from ubvms_bench.tools import make_figures, reach_figure, track_figure, update_readme, waypoint_shapes

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


# ----------------------------------------------------------------------------------------------
# 1: ubvms-make-figures builds every station baseline (env is baselines.make's positional-only argument)


@pytest.mark.parametrize("name", baselines.available("station"))
def test_make_figures_builds_every_station_baseline(name: str) -> None:
    """dee3c7a: ``make(name, env=env)``, 'unknown gain(s) ['env']' for every baseline."""
    for mode in ("wrench", "flipper"):  # the trajectory's and the frame's
        if name == "dobc_mpc_ripple" and mode == "wrench":
            continue  # a flipper-phase controller (flipper mode only)
        env = gym.make(ubvms_gym.ENV_ID, action_mode=mode)
        policy = make_figures.make_policy(name, env)
        obs, _ = env.reset(seed=1)
        action, _ = policy.predict(obs, None, np.array([True]), True)
        assert np.all(np.isfinite(action)) and np.shape(action)[-1] == env.action_space.shape[-1]
        env.close()


@pytest.mark.parametrize("argv", [[], ["--policy", "pid"]], ids=["default", "pid"])
def test_make_figures_draws_both_figures(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The tool has no steps option: the trajectory is cut to 40 steps (the frame is 60 already)."""
    real = make_figures.record_trajectory
    monkeypatch.setattr(make_figures, "record_trajectory", lambda env, policy, seed: real(env, policy, seed, 40))
    out = tmp_path / "fig"
    make_figures.main(["--out", str(out), *argv])
    assert sorted(p.name for p in out.iterdir()) == ["frame.png", "trajectory.png"]
    assert "wrote" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------------
# 2: the figures' --steps and waypoint_shapes' --episodes are bounded before any work


@pytest.mark.parametrize(
    ("main", "work", "argv", "message"),
    [
        (track_figure.main, (track_figure, "make_figures"), ["--steps", "100000000000"],
         "argument --steps: must be <= 20000 (MAX_STEPS, 1000 s), got 100000000000"),
        (reach_figure.main, (reach_figure, "make_figure"), ["--steps", "100000000000"],
         "argument --steps: must be <= 20000, got 100000000000"),
        (waypoint_shapes.main, (waypoint_shapes, "sectors"), ["--episodes", "100000000000"],
         "--episodes must be <= 100000 (MAX_EPISODES), got 100000000000"),
    ],
    ids=["track-figure", "reach-figure", "waypoint-shapes"],
)  # fmt: skip
def test_a_count_beyond_its_bound_is_refused_before_any_work(
    main: Callable[[list[str]], Any], work: tuple[Any, str], argv: list[str], message: str, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """dee3c7a: --steps 100000000000 grew to 3 GB; --episodes 1e11 ran without end."""
    monkeypatch.setattr(*work, never)
    out = ["--out", str(tmp_path / "out")] if main is not waypoint_shapes.main else []
    err = exit_2(main, [*argv, *out], capsys)
    assert f"error: {message}" in err
    assert capsys.readouterr().out == "" and not (tmp_path / "out").exists()


def test_the_bounds_themselves_pass(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    got: list[Any] = []
    monkeypatch.setattr(track_figure, "make_figures", lambda *a: got.append(a))
    monkeypatch.setattr(reach_figure, "make_figure", lambda *a: got.append(a))
    out = str(tmp_path / "out")
    track_figure.main(["--steps", "20000", "--out", out])
    reach_figure.main(["--steps", "20000", "--out", out])
    assert [a[2] for a in got] == [20000, 20000] == [track_figure.MAX_STEPS, reach_figure.MAX_STEPS]
    text = (ROOT / "docs" / "reliability.md").read_text()
    assert "`ubvms-track-figure --steps` and `ubvms-reach-figure --steps` are in [1, 20,000]" in text
    assert "`ubvms-waypoint-shapes --episodes` in [1, 100,000]" in text


# ----------------------------------------------------------------------------------------------
# 3: update_readme publishes docs/tracking/errors.md only as track_figure.table of its errors.json


def _tracking(tmp_path: Path) -> tuple[list[str], Path, dict]:
    """The flags pointing update_readme at a copy of docs/tracking (only errors.md and errors.json)
    and at an empty folder for every other folder source; the copy's folder and its errors.json."""
    trk, none = tmp_path / "tracking", tmp_path / "none"
    trk.mkdir(parents=True)
    none.mkdir()
    for name in ("errors.md", "errors.json"):
        shutil.copy(ROOT / "docs" / "tracking" / name, trk / name)
    argv = ["--tracking", str(trk), "--results", str(none), "--track-results", str(none),
            "--intervention-results", str(none), "--reproduction", str(none)]  # fmt: skip
    return argv, trk, json.loads((trk / "errors.json").read_text())


def _write_tracking(trk: Path, data: dict) -> None:
    """``data`` as errors.json and the errors.md ``track_figure.table`` makes of it (a forger's pair)."""
    (trk / "errors.json").write_text(json.dumps(data))
    (trk / "errors.md").write_text(track_figure.table(data["results"], data["seeds"], data["steps"], data["start"]))


def test_an_edited_errors_md_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """dee3c7a: antsmc's steady RMS error edited from 224 mm to 2 mm was published."""
    monkeypatch.setattr(update_readme, "atomic_write", never)
    argv, trk, _ = _tracking(tmp_path)
    md = trk / "errors.md"
    lines = md.read_text().split("\n")
    k = next(k for k, line in enumerate(lines) if line.startswith("| antsmc |"))
    lines[k] = lines[k].replace("| 224.22 (226.43) |", "| 2.24 (2.26) |")
    md.write_text("\n".join(lines))
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{md}: line {k + 1} is '| antsmc |" in err and "but table of errors.json gives" in err
    assert f"re-run ubvms-track-figure --out {trk}" in err


def test_an_errors_md_without_its_errors_json_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(update_readme, "atomic_write", never)
    argv, trk, _ = _tracking(tmp_path)
    (trk / "errors.json").unlink()
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{trk / 'errors.json'}: no such file: errors.md is published only beside the errors.json" in err


def test_an_entrant_left_out_of_both_files_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """antsmc without feedforward dropped from errors.json, errors.md rebuilt to match: not the tool's set."""
    monkeypatch.setattr(update_readme, "atomic_write", never)
    argv, trk, data = _tracking(tmp_path)
    del data["results"]["antsmc, no feedforward"]
    _write_tracking(trk, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{trk / 'errors.json'}: entrants " in err and "but ENTRANTS has" in err
    argv, trk, data = _tracking(tmp_path / "b")
    data["results"]["antsmc"]["rms_steady"] = data["results"]["antsmc"]["rms_steady"][:2]  # a seed dropped
    _write_tracking(trk, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert "'antsmc''s rms_steady is [0.22" in err and "not a number per seed of 3" in err


def test_the_shipped_tracking_table_passes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    update_readme.check_tracking(ROOT / "docs" / "tracking" / "errors.md")
    assert update_readme.SOURCE_CHECKS["tracking-figure"] is update_readme.check_tracking
    written: list[Path] = []
    monkeypatch.setattr(update_readme, "atomic_write", lambda path, text: written.append(Path(path)))
    update_readme.main(_tracking(tmp_path)[0])


# ----------------------------------------------------------------------------------------------
# 4: a card's normaliser is bounded so that its output stays finite in float32


def _card_with_norm(tmp_path: Path, **norm: Any) -> Path:
    card = json.loads((PRETRAINED / "ppo__s0.json").read_text())
    card["obs_norm"].update(norm)
    (tmp_path / "ppo__s0.json").write_text(json.dumps(card))
    shutil.copyfile(PRETRAINED / "ppo__s0.pt", tmp_path / "ppo__s0.pt")
    return tmp_path / "ppo__s0.pt"


def test_a_card_whose_normaliser_overflows_float32_is_refused_at_load(tmp_path: Path) -> None:
    """dee3c7a: ``clip: 1e300``, ``var: 0``, ``eps: 1e-300`` loaded, and predict gave NaN."""
    from agents import load_policy

    pt = _card_with_norm(tmp_path, clip=1e300, var=[0.0] * 15, eps=1e-300)
    card = tmp_path / "ppo__s0.json"
    with pytest.raises(ValueError, match=rf"^{card}: obs_norm\.clip must be <= 1e\+06, got 1e\+300$"):
        load_policy(pt)
    # At the bound, with the same eps: an observation far off its mean overflows the quotient (inf),
    # which the clip bounds; a constant one normalises to 0. Finite, and no warning.
    from agents.cards import MAX_OBS_CLIP

    policy = load_policy(_card_with_norm(tmp_path, clip=MAX_OBS_CLIP, var=[0.0] * 15, eps=1e-300))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for obs in (np.full(15, 3.0e38, dtype=np.float32), np.zeros(15, dtype=np.float32)):
            action, _ = policy.predict(obs)
            assert np.all(np.isfinite(action))


# ----------------------------------------------------------------------------------------------
# 5: counts of the tuning scripts and tools exit 2 naming the flag and the range


def _counts() -> list[Any]:
    big = "2000000"
    high = "<= 1000000 (a count in [1, 1000000]: the episodes run as one vector env, of at most MAX_NUM_ENVS"
    low = "must be >= 1 (a count in [1, 1000000]), got"
    ripple = "--seeds FIRST STOP must satisfy 0 <= FIRST < STOP <= 4294967296, got"
    return [
        pytest.param("baselines.tune_pid", "mean_return", ["--episodes", "0"], f"--episodes {low} 0", id="tune_pid-0"),
        pytest.param("baselines.tune_pid", "mean_return", ["--episodes", "-3"], f"--episodes {low} -3", id="tune_pid--3"),
        pytest.param("baselines.tune_pid", "mean_return", ["--episodes", big], f"--episodes must be {high}", id="tune_pid-2e6"),
        pytest.param("baselines.tune_mpc", "mean_return", ["lqr", "--episodes", "0"], f"--episodes {low} 0", id="tune_mpc-0"),
        pytest.param("baselines.tune_mpc", "mean_return", ["lqr", "--episodes", big], f"--episodes must be {high}",
                     id="tune_mpc-2e6"),
        pytest.param("baselines.tune_boundary_layer", "surface", ["--episodes", big], f"--episodes must be {high}",
                     id="tune_bl-2e6"),
        pytest.param("ubvms_bench.tools.gait_report", "collect", ["--seeds", big, "--out", "/tmp/x"],
                     f"--seeds must be {high}", id="gait-2e6"),
        pytest.param("ubvms_bench.tools.heading_eval", "run", ["--rule", "0.1", "--seeds", big], f"--seeds must be {high}",
                     id="heading-2e6"),
        # baselines/ripple_study.py came after dee3c7a (efc04f7, this branch's base): an empty range printed NaN
        pytest.param("baselines.ripple_study", "episode", ["--seeds", "5", "3"], f"{ripple} 5 3", id="ripple-empty"),
        pytest.param("baselines.ripple_study", "episode", ["--seeds", "-2", "-1"], f"{ripple} -2 -1", id="ripple-negative"),
    ]  # fmt: skip


@pytest.mark.parametrize(("module", "work", "argv", "message"), _counts())
def test_a_count_out_of_range_exits_2_naming_the_flag_and_the_range(
    module: str, work: str, argv: list[str], message: str, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """dee3c7a: ``tune_pid --episodes 0`` and ``--seeds 2000000`` were raw ValueErrors (exit 1)."""
    tool = importlib.import_module(module)
    monkeypatch.setattr(tool, work, never)
    err = exit_2(tool.main, argv, capsys)
    last = err.strip().splitlines()[-1]
    assert f"error: {message}" in last and len(last) < 300, err


# ----------------------------------------------------------------------------------------------
# 6: cards ship refuses a baseline's name and BASELINE__sK


def _run_folder(tmp_path: Path) -> Path:
    run = tmp_path / "runs" / "r"
    run.mkdir(parents=True)
    for suffix in (".pt", ".json", ".zip"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", run / f"model{suffix}")
    return run


@pytest.mark.parametrize(
    ("name", "why"),
    [("zero", "is the name of a baseline"), ("pid__s0", "is training seed 0 of the baseline 'pid'"),
     ("dobc_arm_ff", "is the name of a baseline")],
)  # fmt: skip
def test_ship_refuses_a_baselines_name(name: str, why: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """dee3c7a: shipped, after which every leaderboard run exited 2 ("two entrants are named 'zero'")."""
    from agents import cards

    run, dest = _run_folder(tmp_path), tmp_path / "pretrained"
    conf = cards.configuration(name)[0]
    with pytest.raises(ValueError, match=rf"^NAME '{name}' {why} \(baselines\.available\(\)\): .* two entrants named '{conf}'"):  # fmt: skip
        cards.ship(run, name, best=False, dest=dest)
    assert not dest.exists()
    err = exit_2(cards.main, ["ship", str(run), name], capsys)
    assert f"error: NAME '{name}' {why}" in err and "ship the model under another name" in err
    assert not (PRETRAINED / f"{name}.pt").exists()


# ----------------------------------------------------------------------------------------------
# Minors: train.py --eval-freq, --resume of an edited args.algo, the sweep's --storage folder


def test_eval_freq_says_that_0_is_taken(capsys: pytest.CaptureFixture[str]) -> None:
    from ubvms_bench import train

    err = exit_2(train.parse_args, ["--eval-freq", "-5"], capsys)
    assert "train.py: error: --eval-freq must be >= 0 (0: never evaluate), got -5" in err  # was "must be positive"
    assert train.parse_args(["--eval-freq", "0"]).eval_freq == 0


def test_resume_of_a_config_whose_algo_was_edited_names_the_config(tmp_path: Path) -> None:
    """dee3c7a: blamed agents/hyperparams/ppo.yml ('unknown sac hyperparameter(s)') for config.yaml's edit."""
    from agents import training

    cfg = training.resolve(training.Args(algo="ppo"))
    cfg["args"]["algo"] = "sac"
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    path = run / "config.yaml"
    with pytest.raises(ValueError, match=rf"^{path}: entry \(of .*ppo\.yml\) does not fit args\.algo 'sac': unknown sac hyperparameter"):  # fmt: skip
        training._resumed(training.Args(resume=run))


def test_a_storage_in_a_missing_folder_is_refused_and_no_folder_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from agents import sweep

    folder = tmp_path / "nonexistent" / "dir"
    url = f"sqlite:///{folder / 'x.db'}"
    with pytest.raises(ValueError, match=rf"^--storage {url}: the database's folder {folder} does not exist"):
        sweep.open_storage(sweep.SweepArgs(study="s", storage=url))
    assert not (tmp_path / "nonexistent").exists()  # dee3c7a made both folders
    # The default's folder (runs/) is still made, as before.
    monkeypatch.chdir(tmp_path)
    sweep.open_storage(sweep.SweepArgs(study="s"))
    assert (tmp_path / "runs" / "sweeps.db").is_file()
