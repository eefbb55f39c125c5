"""The sixth red-team round's agent findings (numbered as in its report), each pinned by a test that
fails on 5e972cd, the code it probed (bar those that keep the shipped files valid).

Serious: a track agent loaded onto an env of other look-ahead steps acted, its look-ahead columns
meaning other times than in training (1). Moderate: a look-ahead of another length loaded, then the
first ``predict`` died in a NumPy broadcast error (2); ``agents.convert`` wrote ``NAME.pt`` before
checking the weights against the card (3); the sweep's ``--n-envs`` (4) and ``--heartbeat-interval``
(5) were unbounded, failing only inside the study (or killing Optuna's heartbeat thread).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2

ROOT = Path(__file__).resolve().parents[1]

import agents  # noqa: E402
import ubvms_gym  # noqa: E402, F401 (registers the envs)
from agents import cards, convert  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"
TRACK = "ppo_residual_track__s0"
TRACK_ENV = "UBVMS-Track-v0"


def _copy(tmp_path: Path, name: str, change: Callable[[dict[str, Any]], None], suffixes: tuple[str, ...]) -> Path:
    """The shipped ``name``'s card, changed by ``change``, with its files of ``suffixes``, as ``tmp_path/m.*``."""
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    change(card)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(card))
    for suffix in suffixes:
        shutil.copy(PRETRAINED / f"{name}{suffix}", tmp_path / f"m{suffix}")
    return path


# ------------------------------------------------------------------------------------------------
# 1-2: the env's look-ahead times must be the card's


@pytest.mark.parametrize(
    ("kwargs", "key", "env_has"),
    [
        (
            {"lookahead": [1, 2, 3]},
            "lookahead",
            "lookahead=[1, 2, 3] at control_period=0.05 s (reference [0.05, 0.1, 0.15] s ahead, 30 observation columns)",
        ),  # fmt: skip
        (
            {"lookahead": [5, 10]},
            "lookahead",
            "lookahead=[5, 10] at control_period=0.05 s (reference [0.25, 0.5] s ahead, 27 observation columns)",
        ),  # fmt: skip
        (
            {"control_period": 0.1},
            "control_period",
            "lookahead=[5, 10, 20] at control_period=0.1 s (reference [0.5, 1.0, 2.0] s ahead, 30 observation columns)",
        ),  # fmt: skip
    ],
)
def test_1_2_a_track_agent_on_other_look_ahead_times_is_refused_at_load_naming_card_key_and_values(
    kwargs: dict[str, Any], key: str, env_has: str
) -> None:
    env = gym.make(TRACK_ENV, action_mode="wrench", **kwargs)
    with pytest.raises(ValueError) as exc:  # 5e972cd: accepted; [5, 10] then died in predict's broadcast
        agents.load_policy(PRETRAINED / f"{TRACK}.pt", env)
    card = PRETRAINED / f"{TRACK}.json"
    assert str(exc.value) == (
        f"{card}: env_kwargs.{key}: the agent was trained with lookahead=[5, 10, 20] at control_period=0.05 s "
        "(reference [0.25, 0.5, 1.0] s ahead, 30 observation columns) (absent: the env's default), the env has "
        f"{env_has}; its look-ahead columns would mean other times"
    )


def test_1_the_same_times_by_other_steps_and_the_default_env_load_and_act() -> None:
    for kwargs in ({}, {"lookahead": [5, 10, 20]}, {"lookahead": [10, 20, 40], "control_period": 0.025}):
        env = gym.make(TRACK_ENV, action_mode="wrench", **kwargs)
        policy = agents.load_policy(PRETRAINED / f"{TRACK}.pt", env)
        obs, _ = env.reset(seed=0)
        assert np.isfinite(policy.predict(obs)[0]).all()


def test_1_a_card_that_records_its_lookahead_is_compared_with_it(tmp_path: Path) -> None:
    card = _copy(tmp_path, TRACK, lambda c: c["env_kwargs"].update(lookahead=[5, 10, 20]), (".pt",))
    agents.load_policy(card.with_suffix(".pt"), gym.make(TRACK_ENV, action_mode="wrench"))
    with pytest.raises(ValueError, match=r"m\.json: env_kwargs\.lookahead: the agent was trained with "
                       r"lookahead=\[5, 10, 20\] at control_period=0\.05 s \(reference \[0\.25, 0\.5, 1\.0\] s "
                       r"ahead, 30 observation columns\), the env has lookahead=\[2, 4, 8\]"):  # fmt: skip
        agents.load_policy(card.with_suffix(".pt"), gym.make(TRACK_ENV, action_mode="wrench", lookahead=[2, 4, 8]))


def test_2_a_card_whose_lookahead_contradicts_its_weights_is_refused_naming_the_key(tmp_path: Path) -> None:
    card = _copy(tmp_path, TRACK, lambda c: c["env_kwargs"].update(lookahead=[5, 10]), (".pt",))
    with pytest.raises(ValueError) as exc:  # 5e972cd: the card's lookahead was ignored
        agents.load_policy(card.with_suffix(".pt"))
    assert str(exc.value) == (
        f"{card}: expert 'dobc_mpc' with env_kwargs.lookahead [5, 10] means 33 observations, the weights take 36"
    )


def test_1_a_card_with_a_bad_or_misplaced_lookahead_is_refused_naming_the_file(tmp_path: Path) -> None:
    card = _copy(tmp_path, TRACK, lambda c: c["env_kwargs"].update(lookahead=[0]), ())
    with pytest.raises(ValueError, match=r"m\.json: env_kwargs: .*lookahead"):
        cards.read_card_file(card)
    card = _copy(tmp_path, "ppo__s0", lambda c: c["env_kwargs"].update(lookahead=[5]), ())
    with pytest.raises(ValueError, match=r"m\.json: env_kwargs: lookahead is a keyword of UBVMS-Track-v0"):
        cards.read_card_file(card)


# ------------------------------------------------------------------------------------------------
# 3: agents.convert checks the weights against the card before writing anything


def test_3_convert_refuses_weights_the_card_contradicts_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    card = _copy(tmp_path, "ppo__s0", lambda c: c.update(env_kwargs={"action_mode": "flipper"}), (".zip",))
    before = card.read_text()
    err = exit_2(convert.main, [str(card.with_suffix(".zip"))], capsys)
    assert err.strip().endswith(f"error: {card}: env_kwargs.action_mode 'flipper' means 16 actions, the weights give 3")
    assert not card.with_suffix(".pt").exists()  # 5e972cd: m.pt was written beside the contradicting card
    assert card.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.zip"]  # no temporary left either


def test_3_convert_of_a_consistent_zip_still_writes_loadable_weights(tmp_path: Path) -> None:
    card = _copy(tmp_path, "ppo__s0", lambda c: None, (".zip",))
    assert convert.convert(card.with_suffix(".zip")) == card.with_suffix(".pt")
    agents.load_policy(card.with_suffix(".pt"))


# ------------------------------------------------------------------------------------------------
# 4-5: the sweep's --n-envs and heartbeat flags are bounded at the flag


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--n-envs", "100000000"], "--n-envs must be at most 10000 (sub-envs per train scenario), got 100000000"),
        (
            ["--heartbeat-interval", "100000000000000"],
            "--heartbeat-interval must be at most 86400 seconds, got 100000000000000",
        ),  # fmt: skip
        (["--grace-period", "172801"], "--grace-period must be at most 172800 seconds, got 172801"),
    ],
)
def test_4_5_out_of_range_sweep_flags_exit_2_before_any_study(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    monkeypatch.chdir(tmp_path)
    argv = ["--study", "s1", "--algo", "sac", *flags, "--trials", "1", "--timesteps", "64", "--eval-freq", "32",
            "--storage", "sqlite:///sw.db", "--out", "sw", "--no-progress"]  # fmt: skip
    err = exit_2(sweep.main, argv, capsys)  # 5e972cd: a study, a FAIL trial and sw/ (4); "done" (5)
    assert err.strip() == f"python -m agents.sweep: error: {message}"
    assert not Path("sw.db").exists()
    assert not Path("sw").exists()


def test_4_5_the_bounds_themselves_pass_the_flag_check() -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep, training

    args = sweep.parse_args(["--study", "s", "--algo", "sac", "--n-envs", str(training.MAX_ENVS_PER_SCENARIO),
                             "--heartbeat-interval", "86400", "--grace-period", "172800"])  # fmt: skip
    assert (args.n_envs, args.heartbeat_interval, args.grace_period) == (10_000, 86_400, 172_800)


# ------------------------------------------------------------------------------------------------
# The shipped files stay valid


def test_every_shipped_card_loads_with_its_weights_and_track_cards_on_their_env() -> None:
    found = sorted(PRETRAINED.glob("*.json"))
    assert found
    for path in found:
        card = cards.read_card_file(path)
        policy = agents.load_policy(path.with_suffix(".pt"))
        assert policy is not None
        if card.get("task") == "track":
            agents.load_policy(path.with_suffix(".pt"), gym.make(TRACK_ENV, **card["env_kwargs"]))
