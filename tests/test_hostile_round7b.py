"""The seventh red-team round's remaining breaks (numbered as in its report), each pinned by a test
that fails on 2cc7b23, the code it probed (bar those that show the accepted inputs still pass).

Moderate: ``agents.cards ship`` raised a raw IsADirectoryError at a folder named ``NAME.json``
after ``NAME.pt`` and ``.zip`` were replaced (1); it replaced a shipped name silently and left the
old model's ``NAME.md`` (2); ``train.py --resume`` took a ``config.yaml`` whose resolved
``timesteps`` (and ``n_envs``, ``eval_freq``, ``checkpoint_freq``) contradict its own arguments (3).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

import agents  # noqa: E402
from agents import cards, training  # noqa: E402
from ubvms_bench import train  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
#: A tiny SAC entry on the station task, in wrench mode.
TINY = {"n_timesteps": 600, "n_envs": 1, "normalize": True, "env_kwargs": {"action_mode": "wrench"},
        "learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16, 16]}}  # fmt: skip


def _run_of(tmp_path: Path, name: str = "ppo__s1", seed: int = 0) -> Path:
    """A run folder holding the shipped ``name``'s files as ``model.*``, its card saying ``seed``
    (most tests ship it as ``ppo__s0``; ship refuses a name whose seed its card contradicts)."""
    run = tmp_path / "run"
    run.mkdir()
    for suffix in (".pt", ".zip"):
        shutil.copyfile(PRETRAINED / f"{name}{suffix}", run / f"model{suffix}")
    card = {**json.loads((PRETRAINED / f"{name}.json").read_text()), "seed": seed}
    (run / "model.json").write_text(json.dumps(card))
    return run


def _shipped(dest: Path, suffixes: tuple[str, ...] = (".pt", ".zip", ".json", ".md")) -> None:
    """``dest`` holding ``ppo__s0``'s files of ``suffixes`` (its model card ``.md`` included by default)."""
    dest.mkdir(exist_ok=True)
    for suffix in suffixes:
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", dest / f"ppo__s0{suffix}")


def _tree(dest: Path) -> dict[str, bytes | None]:
    """Every entry of ``dest`` (hidden ones too): a file's bytes, None for a folder."""
    return {p.name: None if p.is_dir() else p.read_bytes() for p in dest.iterdir()}


def _ship_cli(dest: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``python -m agents.cards ship`` writing into ``dest``, never into agents/pretrained."""
    monkeypatch.setattr(cards, "PRETRAINED", dest)
    monkeypatch.setattr(cards.ship, "__defaults__", (dest,))


# ------------------------------------------------------------------------------------------------
# 1: ship checks every destination first, and publishes all three files or none


def test_1_a_folder_where_the_card_goes_is_named_before_anything_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # 2cc7b23: IsADirectoryError (a traceback) once ppo__s0.pt and ppo__s0.zip were in place.
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    (dest / "ppo__s0.json").mkdir(parents=True)
    want = (
        f"{dest / 'ppo__s0.json'}: a folder, not a regular file: ship replaces only files it wrote; move it away first"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        cards.ship(run, "ppo__s0", best=False, dest=dest)
    assert _tree(dest) == {"ppo__s0.json": None}
    _ship_cli(dest, monkeypatch)
    assert exit_2(cards.main, ["ship", str(run), "ppo__s0"], capsys).strip().endswith(f"error: {want}")
    assert _tree(dest) == {"ppo__s0.json": None}


def test_1_a_folder_beside_a_shipped_name_is_named_and_the_shipped_files_stay(tmp_path: Path) -> None:
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    _shipped(dest, (".pt", ".zip"))
    (dest / "ppo__s0.json").mkdir()
    before = _tree(dest)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(dest / 'ppo__s0.json'))}: a folder, not a regular file"):
        cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True)
    assert _tree(dest) == before  # 2cc7b23: ppo__s1's .pt and .zip, under ppo__s0's name


def test_1_a_link_or_a_pipe_where_a_file_goes_is_named(tmp_path: Path) -> None:
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    dest.mkdir()
    (dest / "ppo__s0.pt").symlink_to(PRETRAINED / "ppo__s0.pt")
    with pytest.raises(ValueError, match=r"ppo__s0\.pt: a symbolic link, not a regular file"):
        cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True)
    (dest / "ppo__s0.pt").unlink()
    os.mkfifo(dest / "ppo__s0.md")
    with pytest.raises(ValueError, match=r"ppo__s0\.md: a named pipe \(FIFO\), not a regular file"):
        cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True)
    assert [p.name for p in dest.iterdir()] == ["ppo__s0.md"]


def test_1_a_failed_rename_puts_back_the_files_already_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 2cc7b23: the renames ran one after another; a failure at the card left the new .pt and .zip in place.
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    _shipped(dest)
    before = _tree(dest)
    rename = os.replace

    def fail_the_staged_card(src: str | Path, dst: str | Path) -> None:
        if str(src).endswith(".json") and Path(dst) == dest / "ppo__s0.json":
            raise OSError(5, "Input/output error")
        rename(src, dst)

    monkeypatch.setattr(os, "replace", fail_the_staged_card)
    want = f"{dest / 'ppo__s0.json'}: cannot write: Input/output error; {dest} was left as it was"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True)
    assert _tree(dest) == before  # the old model whole, its card too, and no temporary left


# ------------------------------------------------------------------------------------------------
# 2: a shipped name is replaced only when asked, and its stale model card goes with it


def test_2_a_name_already_shipped_is_refused_without_replace(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # 2cc7b23: ppo__s1's model silently became ppo__s0, beside ppo__s0's old NAME.md.
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    _shipped(dest)
    before = _tree(dest)
    want = (
        f"{dest / 'ppo__s0'}: already shipped (ppo__s0.pt, ppo__s0.zip, ppo__s0.json, ppo__s0.md); give --replace "
        "to replace it (its ppo__s0.md, which describes the old model, is removed)"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        cards.ship(run, "ppo__s0", best=False, dest=dest)
    assert _tree(dest) == before
    _ship_cli(dest, monkeypatch)
    assert exit_2(cards.main, ["ship", str(run), "ppo__s0"], capsys).strip().endswith(f"error: {want}")
    assert _tree(dest) == before
    (dest / "ppo__s0.pt").unlink()  # any one file of the name counts
    with pytest.raises(ValueError, match=r"already shipped \(ppo__s0\.zip, ppo__s0\.json, ppo__s0\.md\)"):
        cards.ship(run, "ppo__s0", best=False, dest=dest)


def test_2_replace_publishes_the_new_model_and_removes_the_stale_card(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    run, dest = _run_of(tmp_path), tmp_path / "pretrained"
    _shipped(dest)
    _ship_cli(dest, monkeypatch)
    capsys.readouterr()
    assert cards.main(["ship", str(run), "ppo__s0", "--replace"]) == 0
    out, err = capsys.readouterr()
    assert out == f"{dest / 'ppo__s0.pt'}\n"
    assert err == (
        f"removed {dest / 'ppo__s0.md'}: it described the replaced model; write it again with "
        "python -m agents.cards write\n"
    )
    assert sorted(_tree(dest)) == ["ppo__s0.json", "ppo__s0.pt", "ppo__s0.zip"]
    for suffix in (".pt", ".zip"):
        assert (dest / f"ppo__s0{suffix}").read_bytes() == (PRETRAINED / f"ppo__s1{suffix}").read_bytes()
    assert (
        json.loads((dest / "ppo__s0.json").read_text())["wall_time_s"]
        == json.loads((PRETRAINED / "ppo__s1.json").read_text())["wall_time_s"]
        != json.loads((PRETRAINED / "ppo__s0.json").read_text())["wall_time_s"]
    )
    assert agents.load_policy(dest / "ppo__s0.pt") is not None


def test_2_a_new_name_ships_without_replace_and_leaves_other_names_alone(tmp_path: Path) -> None:
    run, dest = _run_of(tmp_path, seed=1), tmp_path / "pretrained"
    _shipped(dest)
    before = _tree(dest)
    assert cards.ship(run, "ppo__s1", best=False, dest=dest) == dest / "ppo__s1.pt"
    assert _tree(dest) == {
        **before,
        **{f"ppo__s1{s}": (dest / f"ppo__s1{s}").read_bytes() for s in (".pt", ".zip", ".json")},
    }


# ------------------------------------------------------------------------------------------------
# 3: --resume re-derives the run's counts from its saved arguments and entry


def _saved_run(tmp_path: Path, edit: dict[str, Any], **args: Any) -> Path:
    """A run folder whose ``config.yaml`` is what ``resolve`` writes for ``args``, with ``edit`` applied."""
    hp = tmp_path / "sac.yml"
    hp.write_text(yaml.safe_dump({STATION: TINY}))
    cfg = training.resolve(training.Args(algo="sac", hyperparams=hp, **args))
    cfg.update(edit)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    return run


@pytest.mark.parametrize(
    "args,edit,message",
    [
        (
            {"timesteps": 3_000_000},
            {"timesteps": 128},
            "timesteps is 128 but the run's arguments resolve it to 3000000 (args.timesteps 3000000)",
        ),
        (
            {},
            {"timesteps": 128},
            "timesteps is 128 but the run's arguments resolve it to 600 (entry.n_timesteps 600, args.timesteps being null)",
        ),
        ({"n_envs": 2}, {"n_envs": 50}, "n_envs is 50 but the run's arguments resolve it to 2 (args.n_envs 2)"),
        (
            {},
            {"n_envs": 50},
            "n_envs is 50 but the run's arguments resolve it to 1 (entry.n_envs 1 x 1 for suite 'train', args.n_envs being null)",
        ),
        (
            {"eval_freq": 0},
            {"eval_freq": 1000},
            "eval_freq is 1000 but the run's arguments resolve it to 0 (args.eval_freq 0)",
        ),
        (
            {},
            {"eval_freq": 0},
            "eval_freq is 0 but the run's arguments resolve it to 50000 (train.py's default 50000, args.eval_freq being null)",
        ),
        (
            {},
            {"checkpoint_freq": 1},
            "checkpoint_freq is 1 but the run's arguments resolve it to 20000 (train.py's default 20000, args.checkpoint_freq being null)",
        ),
    ],
    ids=["timesteps-arg", "timesteps-entry", "n_envs-arg", "n_envs-entry", "eval-arg", "eval-default", "checkpoint"],
)
def test_3_resume_refuses_a_config_whose_counts_contradict_its_arguments(
    tmp_path: Path, args: dict[str, Any], edit: dict[str, Any], message: str
) -> None:
    # 2cc7b23: an edited timesteps: 128 ended a 3e6-step run at step 128, and its card said 128.
    run = _saved_run(tmp_path, edit, **args)
    key = next(iter(edit))
    tail = f"; a resumed run continues its own configuration: set {key} back to"
    want = f"{run / 'config.yaml'}: {message}{tail} "
    with pytest.raises(ValueError, match=f"^{re.escape(want)}"):
        training._resumed(training.Args(resume=run))


def test_3_train_py_resume_exits_2_naming_the_key_before_any_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _saved_run(tmp_path, {"timesteps": 128}, timesteps=3_000_000)
    monkeypatch.setattr(training, "make_vec_env", never)
    err = exit_2(train.main, ["--resume", str(run), "--no-progress"], capsys)
    assert err.startswith(f"train.py: error: {run / 'config.yaml'}: timesteps is 128 but the run's arguments")
    assert sorted(p.name for p in run.iterdir()) == [".lock", "config.yaml"]


def test_3_an_unedited_config_and_one_edited_consistently_resume(tmp_path: Path) -> None:
    run = _saved_run(tmp_path, {}, timesteps=3_000_000, n_envs=2, eval_freq=0, checkpoint_freq=500)
    _, cfg, args = training._resumed(training.Args(resume=run))
    assert (cfg["timesteps"], cfg["n_envs"], cfg["eval_freq"], cfg["checkpoint_freq"]) == (3_000_000, 2, 0, 500)
    cfg["args"]["timesteps"], cfg["timesteps"] = 128, 128  # the argument and its resolved value, together
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    assert training._resumed(training.Args(resume=run))[1]["timesteps"] == 128


# ------------------------------------------------------------------------------------------------
# 7: the messages' grammar


def test_7_a_scenario_of_the_intervention_task_takes_an() -> None:
    import gymnasium as gym

    import ubvms_gym  # noqa: F401  (registers the ids)

    # 2cc7b23: "is a intervention scenario".
    want = "scenario 'intervention_test_calm' is an intervention scenario, not a station one"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        gym.make("UBVMS-Station-v0", scenario="intervention_test_calm")
    with pytest.raises(ValueError, match=r"is a station scenario, not an intervention one$"):
        gym.make("UBVMS-Intervention-v0", scenario="test_s1_3dof")


def test_7_the_leaderboard_names_an_intervention_scenario_with_an(capsys: pytest.CaptureFixture[str]) -> None:
    from ubvms_bench import leaderboard

    err = exit_2(leaderboard.main, ["--scenarios", "intervention_test_calm", "--seeds", "1"], capsys)
    assert "scenario 'intervention_test_calm' is an intervention scenario; the leaderboard runs the station task" in err


def test_7_card_messages_say_obs_norm_once_and_agree_in_number(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    norm = {"mean": [0.0], "var": [0.0], "clip": 1.0, "eps": 0.0}
    path.write_text(json.dumps({"algo": "ppo", "obs_norm": norm}))
    # 2cc7b23: "obs_norm obs_norm var[0] + eps must be > 0".
    want = f"{path}: obs_norm var[0] + eps must be > 0 (it divides by their root), got 0.0 + 0.0"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        cards.read_card_file(path)
    path.write_text(json.dumps({"algo": "ppo", "residual_on": "action"}))  # 2cc7b23: "residual_on belong to"
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: residual_on belongs to a residual card, "):
        cards.read_card_file(path)
    path.write_text(json.dumps({"algo": "ppo", "residual_on": "action", "history": 2}))
    with pytest.raises(ValueError, match=r": history, residual_on belong to a residual card, which names its expert$"):
        cards.read_card_file(path)


# ------------------------------------------------------------------------------------------------
# 6: Ctrl-C in train.py says where the run was left, in one line


def _interrupt_at(monkeypatch: pytest.MonkeyPatch, step: int) -> None:
    """SAC's ``learn`` trains ``step`` steps, then Ctrl-C (SIGINT's KeyboardInterrupt) strikes."""
    from stable_baselines3 import SAC

    learn = SAC.learn

    def interrupted(self: SAC, total_timesteps: int, **kwargs: Any) -> None:
        learn(self, step, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(SAC, "learn", interrupted)


def test_6_ctrl_c_exits_130_naming_the_checkpoint_and_the_resume_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # 2cc7b23: a KeyboardInterrupt traceback, and no word of the run folder or its checkpoint.
    hp = tmp_path / "sac.yml"
    hp.write_text(yaml.safe_dump({STATION: TINY}))
    _interrupt_at(monkeypatch, 300)
    argv = ["--hyperparams", str(hp), "--out", str(tmp_path / "runs"), "--eval-freq", "0"]
    assert train.main([*argv, "--checkpoint-freq", "200", "--no-progress"]) == train.INTERRUPTED == 130
    (run,) = (tmp_path / "runs").iterdir()
    saved = json.loads((run / "checkpoints" / "progress.json").read_text())["num_timesteps"]
    assert saved == 204  # the first whole rollout (6 sub-envs) at or after --checkpoint-freq 200
    assert capsys.readouterr().err == (
        f"train.py: interrupted at step 300 of 600; {run} keeps its checkpoint of step 204 (a resume redoes the "
        f"steps after it); continue with: python train.py --resume {run}\n"
    )
    monkeypatch.undo()  # the command it names continues the run to its end
    assert train.main(["--resume", str(run), "--no-progress"]) == 0
    assert json.loads((run / "model.json").read_text())["timesteps"] == 600


def test_6_ctrl_c_before_the_first_checkpoint_says_a_resume_starts_over(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    hp = tmp_path / "sac.yml"
    hp.write_text(yaml.safe_dump({STATION: TINY}))
    _interrupt_at(monkeypatch, 54)  # 9 steps of the 6 sub-envs
    argv = ["--hyperparams", str(hp), "--out", str(tmp_path / "runs"), "--eval-freq", "0", "--no-progress"]
    assert train.main(argv) == 130
    (run,) = (tmp_path / "runs").iterdir()
    err = capsys.readouterr().err
    assert err == (
        f"train.py: interrupted at step 54 of 600; {run} has no checkpoint yet (a resume starts it over at "
        f"step 0); continue with: python train.py --resume {run}\n"
    )


def test_6_ctrl_c_before_the_run_folder_says_none_was_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def ctrl_c(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "make_vec_env", ctrl_c)
    assert train.main(["--out", str(tmp_path / "runs"), "--no-progress"]) == 130
    assert capsys.readouterr().err == "train.py: interrupted before training began; no run folder was made\n"
    assert not (tmp_path / "runs").exists()


# ------------------------------------------------------------------------------------------------
# 5: the SB3 adapter renders its frames and steps only actions it was given


def test_5_sb3_vec_env_renders_every_sub_env_tiled_as_sb3_does() -> None:
    from ubvms_gym.envs.sb3 import SB3VecEnv, SuiteVecEnv

    env = SB3VecEnv(2, render_mode="rgb_array")
    env.reset()
    env.step(np.full((2, env.config.action_dim), 0.5))
    frame = env.render()  # 2cc7b23: SB3's tile_images of [None, None], a ValueError (one sub-env: None)
    assert frame.shape == (960, 640, 3) and frame.dtype == np.uint8  # two rows of 480 x 640 frames
    assert np.array_equal(frame[:480], env.venv.render()) and np.array_equal(frame[480:], env.venv.frame(1))
    assert frame[:480].std() > 0
    suite = SuiteVecEnv(["test_s1_3dof", "test_s2_3dof"], 1, render_mode="rgb_array")
    suite.reset()
    assert suite.render().shape == (960, 640, 3)
    plain = SB3VecEnv(1)
    plain.reset()
    with pytest.warns(UserWarning, match="no `render_mode` was passed"):  # SB3's own word
        assert plain.render() is None


def test_5_step_wait_without_step_async_is_refused_and_steps_nothing() -> None:
    from gymnasium.error import NoAsyncCallError

    from ubvms_gym.envs.sb3 import SB3VecEnv
    from ubvms_gym.sim.kernel import S_T

    env = SB3VecEnv(2)
    env.reset()
    zeros = np.zeros((2, env.config.action_dim))
    message = (
        r"^SB3VecEnv\.step_wait\(\) without step_async\(actions\) since the last step or reset: it would step stale"
    )

    def refused() -> None:
        clock = env.sim.state[:, S_T].copy()
        with pytest.raises(NoAsyncCallError, match=message):
            env.step_wait()
        assert np.array_equal(env.sim.state[:, S_T], clock)  # nothing stepped

    refused()  # 2cc7b23: stepped the zero actions it starts with
    env.step_async(zeros)
    env.step_wait()
    refused()  # 2cc7b23: stepped the last actions again
    env.step_async(zeros)
    env.reset()  # the actions were chosen for the old episodes
    refused()
    obs, _, _, _ = env.step(zeros)  # step_async then step_wait: stepped once
    assert obs.shape == (2, env.observation_space.shape[0]) and (env.sim.state[:, S_T] > 0).all()


# ------------------------------------------------------------------------------------------------
# 4: a card's env keywords are ones its env takes, and its env id the one of its task and expert


def _card(tmp_path: Path, name: str, **changes: Any) -> Path:
    """The shipped card ``name`` with ``changes`` (a None value removes the key), as ``tmp_path/c.json``."""
    card = {**json.loads((PRETRAINED / f"{name}.json").read_text()), **changes}
    path = tmp_path / "c.json"
    path.write_text(json.dumps({k: v for k, v in card.items() if v is not None}))
    return path


@pytest.mark.parametrize(
    "name,changes,message",
    [
        ("ppo__s0", {"env_kwargs": {"action_mode": "wrench", "bogus": 1}}, r"env_kwargs: unknown key\(s\) \['bogus'\]; valid: \['action_mode', "),
        ("ppo__s0", {"env_kwargs": {"action_mode": "wrench", "substeps": 1e9}}, r"env_kwargs: substeps must be an integer in \[1, 10000\], got 1000000000\.0$"),
        ("ppo_residual__s0", {"env_kwargs": {"action_mode": "wrench", "residual_scale": 0.3}}, r"env_kwargs: unknown key\(s\) \['residual_scale'\]"),
        ("ppo__s0", {"residual_scale": 0.3}, r"residual_scale belongs to a residual card, which names its expert$"),
        ("ppo_residual_track__s0", {"task": None}, r"env_id 'UBVMS-TrackResidual-v0' contradicts the card's task 'station' \(it gives none\) and expert 'dobc_mpc', whose env is 'UBVMS-StationResidual-v0'$"),
        ("ppo__s0", {"env_id": "UBVMS-StationResidual-v0"}, r"env_id 'UBVMS-StationResidual-v0' contradicts the card's task 'station' \(it gives none\) and no expert, whose env is 'UBVMS-Station-v0'$"),
    ],
    ids=["bogus", "substeps-1e9", "residual-scale-keyword", "residual-scale-without-expert", "track-id-without-task", "residual-id-without-expert"],
)  # fmt: skip
def test_4_a_card_whose_env_keywords_or_env_id_its_env_does_not_take_is_named(
    tmp_path: Path, name: str, changes: dict[str, Any], message: str
) -> None:
    # 2cc7b23: each card loaded (substeps 1e9 would have made its env step forever).
    path = _card(tmp_path, name, **changes)
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: {message}"):
        cards.read_card_file(path)
    shutil.copyfile(PRETRAINED / f"{name}.pt", path.with_suffix(".pt"))
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: {message}"):  # load_policy reads it so
        agents.load_policy(path.with_suffix(".pt"))


def test_4_every_shipped_card_and_the_legacy_one_pass_the_env_check() -> None:
    for path in [*sorted(PRETRAINED.glob("*.json")), ROOT / "tests" / "data" / "legacy" / "ppo_residual.json"]:
        assert cards.read_card_file(path)["algo"] in ("ppo", "sac", "tqc", "recurrent_ppo")
