"""Red team round 16's findings, each failing on a3e61fd: TQC's drop count, cards with the fin-phase
columns, the learning report's seeds and errors, ripple_study's suites and seeds, and
``baselines.available``'s thrust model."""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agents
import baselines
from agents import training
from agents.weights import build_policy, save_weights
from tests.cli_checks import exit_2
from ubvms_bench.tools import learning_report

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


@pytest.mark.parametrize(
    "pk,drop,shown",
    [({"n_quantiles": 25}, 25, "(25)"), ({}, 30, "(25, the default)"), ({"n_quantiles": 5}, 5, "(5)")],
)
def test_a_tqc_drop_count_that_leaves_no_quantile_is_refused(tmp_path: Path, pk: dict, drop: int, shown: str) -> None:
    # a3e61fd: 25 of 25 trained with a NaN critic loss that never moved; 30 kept 40 quantiles.
    entry = {"n_timesteps": 100, "n_envs": 1, "env_kwargs": {"action_mode": "wrench"},
             "top_quantiles_to_drop_per_net": drop, "policy_kwargs": pk}  # fmt: skip
    with pytest.raises(ValueError, match=rf"must be below policy_kwargs\.n_quantiles {re.escape(shown)}, got {drop}"):
        training.sb3_kwargs("tqc", entry, tmp_path / "h.yml")
    entry["top_quantiles_to_drop_per_net"] = (pk.get("n_quantiles") or 25) - 1  # one quantile kept: accepted
    training.sb3_kwargs("tqc", entry, tmp_path / "h.yml")


def _phase_card(tmp_path: Path) -> Path:
    card = {"algo": "ppo", "env_kwargs": {"action_mode": "wrench", "observe_phase": True},
            "policy_kwargs": {"net_arch": [8]}}  # fmt: skip
    save_weights(build_policy(card), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(card))
    return tmp_path / "m.pt"


def test_a_card_trained_with_the_fin_phase_loads_and_acts_on_its_23_columns(tmp_path: Path) -> None:
    # a3e61fd: "the station task means 15 observations, the weights take 23" for every such card.
    policy = agents.load_policy(_phase_card(tmp_path))
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", observe_phase=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (23,)
    act, _ = agents.load_policy(tmp_path / "m.pt", env).predict(obs)
    assert act.shape == (3,) and np.all(np.isfinite(act))
    assert policy.predict(obs)[0].shape == (3,)


def test_load_policy_refuses_an_env_whose_fin_phase_columns_differ_from_the_cards(tmp_path: Path) -> None:
    # a3e61fd: accepted, then predict failed on the observation's shape.
    with pytest.raises(ValueError, match=r"trained with observe_phase=True, the env has observe_phase=False"):
        agents.load_policy(_phase_card(tmp_path), gym.make("UBVMS-Station-v0", action_mode="wrench"))
    with pytest.raises(ValueError, match=r"trained with observe_phase=False, the env has observe_phase=True"):
        agents.load_policy(PRETRAINED / "ppo__s0.pt", gym.make("UBVMS-Station-v0", action_mode="wrench", observe_phase=True))  # fmt: skip


def _board(folder: Path, scored: list[str], scenarios: list[str], track: dict | None = None) -> None:
    episodes = [{"entrant": e, "scenario": s, "seed": 0, "return": -1.0, "relative_score": 1.0}
                for e in ["pid", *scored] for s in scenarios]  # fmt: skip
    rel = {"reference": {s: "pid" for s in scenarios}, "classical": ["pid"],
           "entrants": {"pid": {"iqm": 1.0, "ci": [1.0, 1.0], "p_improvement": 0.5, "training_seeds": 1},
                        "ppo": {"iqm": 0.5, "ci": [0.4, 0.6], "p_improvement": 0.1, "training_seeds": len(scored)}}}  # fmt: skip
    folder.mkdir()
    (folder / "results.json").write_text(
        json.dumps({"scenarios": scenarios, "episodes": episodes, "relative_score": rel, "track": track})
    )


def test_the_learning_report_counts_the_seeds_the_run_scored(tmp_path: Path) -> None:
    # a3e61fd: 3 seeds and all three cards' minutes for a run that scored ppo__s0 alone.
    _board(tmp_path / "a", ["ppo__s0"], ["test_gm_current"])  # one scenario, one seed
    _board(
        tmp_path / "b", ["ppo__s0"], ["test_gm_current"], learning_report.TRACKS["station, flipper track (flapping)"]
    )
    record = {"episodes": [{"scenario": "test_gm_current", "seed": 0, "oracle_cost": 0.5}],
              "privileged": {"episodes": [{"scenario": "test_gm_current", "seed": 0, "hold_cost": 0.8}]}}  # fmt: skip
    (tmp_path / "h.json").write_text(json.dumps(record))  # the board's one episode: the head-room table needs each
    args = ["--results", str(tmp_path / "a"), "--flipper-results", str(tmp_path / "b"), "--out", str(tmp_path / "o"),
            "--headroom", str(tmp_path / "h.json")]  # fmt: skip
    assert learning_report.main(args) == 0
    text = (tmp_path / "o" / "summary.md").read_text()
    card = json.loads((PRETRAINED / "ppo__s0.json").read_text())
    minutes = card["wall_time_s"] / 60
    assert f"| `ppo` | ppo | plain | 1 | {card['timesteps']:,} | {minutes:.1f}-{minutes:.1f} |" in text
    assert "| test_gm_current |" in text and "test_saturation" not in text


def test_the_learning_reports_bad_sources_are_named_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a3e61fd: a TypeError, a raw ValueError and a KeyError traceback; an empty --out folder left.
    _board(tmp_path / "a", ["ppo__s0"], ["test_gm_current"])
    _board(
        tmp_path / "b", ["ppo__s0"], ["test_gm_current"], learning_report.TRACKS["station, flipper track (flapping)"]
    )
    (tmp_path / "empty").mkdir()
    base = ["--results", str(tmp_path / "a"), "--flipper-results", str(tmp_path / "b"), "--out", str(tmp_path / "o")]
    err = exit_2(learning_report.main, [*base, "--models", str(tmp_path / "empty")], capsys)
    assert "no card for the scored entrant(s) ['ppo__s0']" in err
    err = exit_2(learning_report.main, [*base, "--headroom", str(tmp_path / "missing.json")], capsys)
    assert "missing.json" in err
    assert not (tmp_path / "o").exists()


def test_ripple_study_offers_station_suites_only_and_bounds_its_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    # a3e61fd: NameNotFound tracebacks for track_test and intervention_train; 1e8 seeds accepted.
    from baselines import ripple_study

    assert "invalid choice: 'track_test'" in exit_2(ripple_study.main, ["--suite", "track_test"], capsys)
    assert f"at most {ripple_study.MAX_SEEDS} seeds, got 100000000" in exit_2(
        ripple_study.main, ["--seeds", "0", "100000000"], capsys
    )


def test_available_refuses_an_unknown_thrust_model() -> None:
    # a3e61fd: returned [].
    with pytest.raises(ValueError, match=r"unknown thrust_model 'bogus'; valid: \['fal', 'flapping'\]"):
        baselines.available(None, "bogus")
    assert "dobc_mpc_ripple" in baselines.available("station", "flapping")
    assert "dobc_mpc_ripple" not in baselines.available("station", "fal")
