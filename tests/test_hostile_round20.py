"""Breaks found at 5007841, each test failing there: a partial board publishing the learning
report and the model cards, the head-room table over fewer episodes than its record, a refused
action kept in the memory's history, learned policies' ``deterministic`` and the TQC drop count's
default, and ``headroom.partial_flags``' cwd and seed order."""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import agents
from agents import cards, training
from agents.memory import MemoryOptions, MemoryVecEnv
from agents.residual import ResidualStationEnv, ResidualVecEnv
from tests.cli_checks import exit_2
from ubvms_bench import headroom
from ubvms_bench.tools import learning_report
from ubvms_gym.envs.sb3 import SuiteVecEnv
from ubvms_gym.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
GAPS = (
    "suite 'custom', not the station task's 'test', scenarios ['test_s1_3dof', 'test_saturation'], not the "
    "'test' suite's, seeds [0, 1], not 0..9, entrants missing ['antsmc', 'dobc_antsmc'"
)


def _board(folder: Path, scen: list[str] | None = None, seeds: list[int] | None = None, entrants: Any = None) -> Path:
    """The committed default-track board cut to ``scen`` (its suite then ``custom``), ``seeds`` and
    ``entrants`` (none skipped), as a run of those would be."""
    data = json.loads((ROOT / "results" / "results.json").read_text())
    if scen is not None:
        data.update(scenarios=scen, suite="custom")
        data["relative_score"]["reference"] = {
            s: n for s, n in data["relative_score"]["reference"].items() if s in scen
        }
    if seeds is not None:
        data["seeds"] = seeds
    if entrants is not None:
        data["skipped"] = {}
    data["episodes"] = [r for r in data["episodes"] if r["scenario"] in data["scenarios"] and r["seed"] in data["seeds"]
                        and (entrants is None or r["entrant"] in entrants)]  # fmt: skip
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps(data))
    return folder


def _partial(folder: Path) -> Path:
    """The repro's board: two scenarios, seeds 0-1, three entrants."""
    return _board(folder, ["test_s1_3dof", "test_saturation"], [0, 1], {"dobc_mpc_sst", "mpc", "ppo__s0"})


def test_a_partial_board_does_not_replace_the_committed_learning_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5007841: docs/learning rewritten from 2 scenarios x 2 seeds, exit 0.
    shipped = {p.name: p.read_bytes() for p in (ROOT / "docs" / "learning").iterdir()}
    board = _partial(tmp_path / "lb2")
    err = exit_2(learning_report.main, ["--results", str(board)], capsys)
    assert f"{board / 'results.json'}: {GAPS}" in err
    assert "a report of a partial run would replace the committed one in its default folder" in err
    assert "give another --out for it" in err
    assert {p.name: p.read_bytes() for p in (ROOT / "docs" / "learning").iterdir()} == shipped
    # The full runs' report states each board's suite and seeds.
    assert learning_report.main(["--out", str(tmp_path / "o")]) == 0
    text = (tmp_path / "o" / "summary.md").read_text()
    assert text.count("The run: suite `test` (6 scenarios), seeds 0, 1, 2, 3, 4, 5, 6, 7, 8, 9.") == 2


@pytest.mark.parametrize(
    "scen,seeds,want",
    [
        (None, [0, 1], "no episode of 'dobc_mpc_sst' (the best classical entrant on test_gm_current) at seed 2, "
                       "an episode of"),
        (["test_gm_current", "test_model_mismatch", "test_s1_3dof", "test_s2_3dof", "test_saturation"], None,
         "no scenario 'test_waves_noise' (seed 0 is an episode of"),
    ],
)  # fmt: skip
def test_the_head_room_table_refuses_a_board_without_every_episode_of_its_record(
    tmp_path: Path, scen: list[str] | None, seeds: list[int] | None, want: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5007841: a board of seeds 0-1 gave 1.625 / 1.078 on test_s1_3dof (the record's seeds 0-4: 1.475 / 1.032)
    # under "the head-room record's seeds 0, 1, 2, 3, 4"; a scenario the board lacked was dropped.
    board = _board(tmp_path / "b", scen, seeds)
    err = exit_2(learning_report.main, ["--results", str(board), "--out", str(tmp_path / "o")], capsys)
    assert f"{board / 'results.json'}: {want} {ROOT / 'docs' / 'headroom' / 'headroom.json'}" in err
    assert "the head-room table needs every episode of the record" in err
    assert not (tmp_path / "o").exists()


def test_model_cards_are_written_all_or_none_and_never_from_a_partial_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5007841: `cards write --results <partial>` rewrote agents/pretrained/*.md; a card of a track no
    # folder held was refused after the pages before it were rewritten.
    shipped = {p.name: p.read_bytes() for p in PRETRAINED.glob("*.md")}
    board = _partial(tmp_path / "lb2")
    others = [str(ROOT / f) for f in ("results_flipper_flapping", "results_track", "results_intervention")]
    err = exit_2(cards.main, ["write", "--results", str(board), *others], capsys)
    assert f"{board / 'results.json'}: {GAPS}" in err
    named = re.search(r"a partial run would rewrite the shipped card (\S+)\.md; write the cards from the full run", err)
    assert named and (PRETRAINED / f"{named[1]}.md").is_file()  # the first default-track card, by name
    assert {p.name: p.read_bytes() for p in PRETRAINED.glob("*.md")} == shipped
    dest = tmp_path / "dest"  # ppo__s0 (default track) sorts before ppo_flipper__s0 (the flipper track)
    dest.mkdir()
    for name in ("ppo__s0", "ppo_flipper__s0"):
        shutil.copyfile(PRETRAINED / f"{name}.json", dest / f"{name}.json")
    with pytest.raises(ValueError, match=r"^ppo_flipper__s0\.json: its agent is scored on the track"):
        cards.write_cards([ROOT / "results"], dest=dest)
    assert sorted(p.name for p in dest.iterdir()) == ["ppo__s0.json", "ppo_flipper__s0.json"]


def _memory_env() -> Any:
    venv = SuiteVecEnv(scenarios.suite("train"), 1, fixed_seed=3)
    return MemoryVecEnv(venv, venv.config, MemoryOptions(history=2, integral=True))


def _residual_env(on: str) -> Callable[[], Any]:
    def make() -> Any:
        venv = SuiteVecEnv(scenarios.suite("train"), 1, fixed_seed=3)
        return ResidualVecEnv(venv, venv.config, history=2, residual_on=on)

    return make


@pytest.mark.parametrize(
    "make", [_memory_env, _residual_env("action"), _residual_env("heading")], ids=["memory", "residual", "heading"]
)
def test_a_refused_action_leaves_the_history_of_a_vector_env_unchanged(make: Callable[[], Any]) -> None:
    # 5007841: the NaN action entered the history before the env refused it; every later observation
    # was NaN. A wrong width was a raw broadcast error.
    env, twin = make(), make()
    env.reset(), twin.reset()
    zeros = np.zeros((env.num_envs, env.action_space.shape[0]))
    env.step(zeros), twin.step(zeros)
    with pytest.raises(ValueError, match=r"^non-finite action for env\(s\) \[0"):
        env.step(np.full_like(zeros, np.nan))
    width = env.action_space.shape[0]
    with pytest.raises(ValueError, match=rf"^actions must have shape \(6, {width}\) \(num_envs, action_dim\), got \(6, {width + 1}\)$"):  # fmt: skip
        env.step(np.zeros((6, width + 1)))
    obs, twin_obs = env.step(zeros)[0], twin.step(zeros)[0]
    assert np.isfinite(obs).all()
    np.testing.assert_array_equal(obs, twin_obs)


@pytest.mark.parametrize("on", ["action", "heading"])
def test_a_refused_action_leaves_the_history_of_a_residual_env_unchanged(on: str) -> None:
    # 5007841: as the vector env's, in the single residual env.
    env, twin = (ResidualStationEnv(scenario="train_s1_3dof", history=2, residual_on=on) for _ in range(2))
    env.reset(seed=0), twin.reset(seed=0)
    width = env.action_space.shape[0]
    env.step(np.zeros(width)), twin.step(np.zeros(width))
    with pytest.raises(ValueError, match=r"^non-finite action for env\(s\) \[0\]: \[nan"):
        env.step(np.full(width, np.nan))
    with pytest.raises(ValueError, match=rf"^action must have shape \({width},\), got \({width + 1},\)$"):
        env.step(np.zeros(width + 1))
    obs, twin_obs = env.step(np.zeros(width))[0], twin.step(np.zeros(width))[0]
    assert np.isfinite(obs).all()
    np.testing.assert_array_equal(obs, twin_obs)


@pytest.mark.parametrize(
    "name,kind",
    [("ppo__s0", "LearnedPolicy"), ("ppo_memory__s0", "MemoryPolicy"), ("ppo_residual__s0", "ResidualPolicy")],
)
@pytest.mark.parametrize("value", ["yes", "False", 1])
def test_a_learned_policy_takes_only_a_bool_deterministic(name: str, kind: str, value: Any) -> None:
    # 5007841: "yes", "False" and 1 were taken (as truthy) where a baseline refuses them.
    policy = agents.load_policy(PRETRAINED / f"{name}.pt")
    assert type(policy).__name__ == kind
    obs = np.zeros(15, dtype=np.float32)  # a station observation
    with pytest.raises(ValueError, match=rf"^{kind}: deterministic must be True or False, got {value!r}$"):
        policy.predict(obs, deterministic=value)
    assert np.isfinite(policy.predict(obs, deterministic=np.True_)[0]).all()


def test_headroom_partial_flags_compare_with_the_repositorys_results_and_seeds_as_a_set(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 5007841: from another folder `--results results` (that folder's) counted as the full run, and
    # `--seeds 4 3 2 1 0` did not.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    args = headroom.parser().parse_args(["--results", "results", "--seeds", "4", "3", "2", "1", "0"])
    assert headroom.partial_flags(args) == ["--results results"]
    args = headroom.parser().parse_args(["--results", str(ROOT / "results"), "--seeds", "4", "3", "2", "1", "0"])
    assert headroom.partial_flags(args) == []


def test_the_default_tqc_drop_count_is_named_the_default(tmp_path: Path) -> None:
    # 5007841: "... (1), got 2" left the 2 unexplained: the entry gave no drop count.
    entry = {
        "n_timesteps": 100,
        "n_envs": 1,
        "env_kwargs": {"action_mode": "wrench"},
        "policy_kwargs": {"n_quantiles": 1},
    }
    with pytest.raises(ValueError, match=r"must be below policy_kwargs\.n_quantiles \(1\), got 2, the default: each"):
        training.sb3_kwargs("tqc", entry, tmp_path / "h.yml")


def test_a_suite_vector_env_refuses_a_non_finite_row_before_any_scenario_steps() -> None:
    # 5007841: a NaN in row 5 of a two-scenario suite (three sub-envs each) stepped rows 0-2, then
    # the second scenario refused it as "env(s) [2]", its index within that scenario.
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    venv = SuiteVecEnv(["train_s1_3dof", "train_waves_noise"], 3, action_mode="wrench")
    venv.seed(0)
    venv.reset()
    before = [part.sim.obs.copy() for part in venv.parts]
    actions = np.full((6, 3), 0.5, dtype=np.float32)  # a push: every row moves when stepped
    actions[5, 1] = np.nan
    with pytest.raises(ValueError, match=r"^non-finite action for env\(s\) \[5\]: \[0\.5, nan, 0\.5\]$"):
        venv.step(actions)
    assert all(np.array_equal(part.sim.obs, b) for part, b in zip(venv.parts, before))
    actions[5, 1] = 0.5
    obs, *_ = venv.step(actions)
    assert np.isfinite(obs).all() and not np.array_equal(obs[:3], before[0])
