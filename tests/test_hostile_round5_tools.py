"""The fifth red-team round's findings on the tools and adapters (numbered as in its report), each
pinned by a test that fails on 2fb7ebc, the code it probed.

Serious: headroom.py scoring the oracle against a results set of other physics (1). Moderate: a
results set of another task crashing after work began (2), ``make_figures.py --video`` inside
``--out`` (4), ``SuiteVecEnv`` taking a set (5) and an unchecked ``fixed_seed`` (6). Minor: a
self-contradicting ``headroom.json`` rendered (3), NumPy seeds refused by the single env (7), a
repeated ``--gain`` (8).
"""

from __future__ import annotations

import importlib
import json
import re
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

import ubvms_gym  # noqa: E402, F401  (registers the env ids)
from baselines import reproduce  # noqa: E402
from ubvms_bench import headroom  # noqa: E402

SCEN = "train_s1_3dof"
RESULTS = {
    "scenarios": [SCEN],
    "relative_score": {"reference": {SCEN: "pid"}},
    "episodes": [{"entrant": "pid", "scenario": SCEN, "seed": 2, "return": -10.0}],
}


@pytest.fixture
def no_oracle(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("episode_headroom", "privileged_rows", "write"):
        monkeypatch.setattr(headroom, name, never)


# ------------------------------------------------------------------------------------------------
# 1 and 2: headroom.py takes only a results set of the station task on the oracle's interface


def _headroom_argv(results: Path, out: Path) -> list[str]:
    return ["--results", str(results), "--seeds", "0", "--maxiter", "1", "--out", str(out), "--no-progress"]


def test_1_a_results_set_of_another_thrust_model_exits_2_naming_it_before_the_oracle(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str]
) -> None:
    # 2fb7ebc: exit 0, the oracle under fal against reference costs scored under flapping (0.628 vs 0.570).
    results = ROOT / "results_flipper_flapping"
    err = exit_2(headroom.main, _headroom_argv(results, tmp_path / "hr"), capsys)
    assert err.strip() == (
        f"headroom.py: error: {results / 'results.json'}: track {{'action_mode': 'flipper', 'thrust_model': "
        "'flapping'}: --results was scored with action_mode='flipper', thrust_model='flapping'; the oracle and "
        "the privileged controller replay the baselines with action_mode='flipper', thrust_model='fal', so its "
        "costs are of other physics: give a run of the default track (leaderboard.py without --action-mode and "
        "--thrust-model)"
    )
    assert not (tmp_path / "hr").exists()


@pytest.mark.parametrize(
    "track", [{"action_mode": "wrench", "thrust_model": "fal"}, {"action_mode": "flipper", "thrust_model": "fal", "x": "y"}]
)  # fmt: skip
def test_1_a_track_of_another_action_mode_is_refused_and_the_oracles_own_is_taken(
    tmp_path: Path, track: dict[str, str]
) -> None:
    (tmp_path / "results.json").write_text(json.dumps({**RESULTS, "track": track}))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path / 'results.json'))}: track .*--results was"):
        headroom.read_results(tmp_path)
    (tmp_path / "results.json").write_text(
        json.dumps({**RESULTS, "track": {"action_mode": "flipper", "thrust_model": "fal"}})
    )
    assert headroom.read_results(tmp_path)["episodes"] == RESULTS["episodes"]  # the default track's physics
    assert headroom.read_results(ROOT / "results")["relative_score"]  # no track: the default one


@pytest.mark.parametrize("results", ["results_track", "results_intervention"])
def test_2_a_results_set_of_another_task_exits_2_naming_it_before_the_oracle(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], results: str
) -> None:
    # 2fb7ebc: a traceback after work began, "scenario 'track_test_circle_current' is a track scenario".
    task = results.removeprefix("results_")
    out = tmp_path / "hr"
    out.mkdir()
    (out / "headroom.json").write_text((ROOT / "docs" / "headroom" / "headroom.json").read_text())
    for extra in ([], ["--privileged-only"]):  # a new run, and the privileged rows of a recorded one
        err = exit_2(headroom.main, [*_headroom_argv(ROOT / results, out), *extra], capsys)
        assert err.strip() == (
            f"headroom.py: error: {ROOT / results / 'results.json'}: task {task!r}: --results is a leaderboard run "
            f"of the {task} task; the oracle and the privileged controller run the station task (UBVMS-Station-v0): "
            "give a station run"
        )


def test_2_a_task_results_json_cannot_hold_is_named(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text(json.dumps({**RESULTS, "task": "swim"}))
    with pytest.raises(
        ValueError, match=rf"^{re.escape(str(tmp_path / 'results.json'))}: unknown task 'swim'; valid: \['station', "
    ):
        headroom.read_results(tmp_path)


# ------------------------------------------------------------------------------------------------
# 3: --render-only takes only a headroom.json whose rows agree with themselves and each other


def _shipped_record() -> dict[str, Any]:
    return json.loads((ROOT / "docs" / "headroom" / "headroom.json").read_text())


def _set_all(table: str, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(r: dict[str, Any]) -> None:
        rows = r["episodes"] if table == "episodes" else r["privileged"]["episodes"]
        for row in rows:
            row[key] = value

    return edit


def _set(table: str, k: int, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(r: dict[str, Any]) -> None:
        (r["episodes"] if table == "episodes" else r["privileged"]["episodes"])[k][key] = value

    return edit


def _drop_privileged_row(r: dict[str, Any]) -> None:
    del r["privileged"]["episodes"][3]


def _repeat_oracle_row(r: dict[str, Any]) -> None:
    r["episodes"].append(dict(r["episodes"][0]))


def _another_reference_cost(r: dict[str, Any]) -> None:
    row = r["privileged"]["episodes"][0]  # consistent in itself, not with its oracle row
    row.update(reference_cost=1.0, hold_score=1.0 / row["hold_cost"], rate_score=1.0 / row["rate_cost"])


TAMPERED: dict[str, tuple[Callable[[dict[str, Any]], None], str]] = {
    "ceiling_1e308": (_set_all("episodes", "ceiling", 1e308), "episodes[0].ceiling must be <= 1e+30, got 1e+308; episodes[1].ceiling"),
    "ceiling_0": (_set("episodes", 0, "ceiling", 0.0), "episodes[0].ceiling must be > 0, got 0.0"),
    "ceiling_negative": (_set("episodes", 2, "ceiling", -1.5), "episodes[2].ceiling must be > 0, got -1.5"),
    "reference_cost_0": (_set("episodes", 1, "reference_cost", 0), "episodes[1].reference_cost must be > 0, got 0"),
    "hold_score_0": (_set("privileged", 0, "hold_score", 0.0), "privileged.episodes[0].hold_score must be > 0, got 0.0"),
    "ceiling_not_the_ratio": (
        _set("episodes", 4, "ceiling", 9.0),
        "episodes[4].ceiling is 9.0, but reference_cost / oracle_cost is ",
    ),
    "score_not_the_ratio": (
        _set("privileged", 5, "rate_score", 9.0),
        "privileged.episodes[5].rate_score is 9.0, but reference_cost / rate_cost is ",
    ),
    "scenario_with_a_bar": (
        _set("episodes", 0, "scenario", "test_s1_3dof|x"),
        "episodes[0].scenario 'test_s1_3dof|x' is no shipped station scenario",
    ),
    "scenario_with_a_newline": (
        _set("episodes", 0, "scenario", "a\nb"),
        "episodes[0].scenario 'a\\nb' is no shipped station scenario",
    ),
    "scenario_unknown": (_set("privileged", 1, "scenario", "nope"), "privileged.episodes[1].scenario 'nope' is no"),
    "scenario_of_the_track_task": (
        _set("episodes", 0, "scenario", "track_test_circle_current"),
        "episodes[0].scenario 'track_test_circle_current' is no shipped station scenario",
    ),
    "reference_unknown": (_set("episodes", 0, "reference", "a|b"), "episodes[0].reference 'a|b' is no station baseline"),
    "oracle_row_twice": (_repeat_oracle_row, "episodes[30]: episode ('test_gm_current', 0) appears twice"),
    "privileged_seed_not_an_oracle_episode": (
        _set("privileged", 2, "seed", 77),
        "privileged.episodes[2] (episode ('test_gm_current', 77)) is no oracle row's episode",
    ),
    "privileged_reference_cost_not_the_oracles": (
        _another_reference_cost,
        "privileged.episodes[0] (episode ('test_gm_current', 0)) has another reference or reference_cost",
    ),
    "privileged_row_missing": (
        _drop_privileged_row,
        "privileged.episodes has no row for the oracle's episode(s) [('test_gm_current', 3)]",
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(TAMPERED))
def test_3_render_only_refuses_rows_that_contradict_themselves_naming_the_file_and_row(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    # 2fb7ebc: rendered, printing "ceiling IQM inf [nan, nan]" (or a table split by '|' and newlines).
    edit, message = TAMPERED[case]
    record = _shipped_record()
    edit(record)
    out = tmp_path / "hr"
    out.mkdir()
    (out / "headroom.json").write_text(json.dumps(record))
    err = exit_2(headroom.main, ["--out", str(out), "--render-only"], capsys)
    line = err.strip()
    assert "\n" not in line and line.startswith(f"headroom.py: error: {out / 'headroom.json'}: "), line
    assert message in line, line


def test_3_the_shipped_record_and_a_record_without_its_privileged_section_pass() -> None:
    record = _shipped_record()
    headroom._check_rows(record, Path("headroom.json"))
    del record["privileged"]
    headroom._check_rows(record, Path("headroom.json"))


# ------------------------------------------------------------------------------------------------
# 4: make_figures.py checks --video before any work


def _make_figures() -> ModuleType:
    module = importlib.import_module("ubvms_bench.tools.make_figures")
    return module


@pytest.mark.parametrize("case", ["inside_out", "inside_by_dots", "empty", "folder", "folder_mp4", "no_parent"])
def test_4_make_figures_refuses_a_video_it_cannot_write_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    mf = _make_figures()
    monkeypatch.setattr(mf, "draw_frame", never)  # 2fb7ebc: the video written, then a traceback at the swap; '' ignored
    out = tmp_path / "fig"
    (tmp_path / "dir").mkdir()
    (tmp_path / "clip.mp4").mkdir()
    video, message = {
        "inside_out": (str(out / "clip.mp4"), f"--video {str(out / 'clip.mp4')!r} is inside --out {out}: --out may"),
        "inside_by_dots": (str(tmp_path / "dir" / ".." / "fig" / "a" / "c.gif"), f"is inside --out {out}:"),
        "empty": ("", "--video '': names no file"),
        "folder": (str(tmp_path / "dir"), f"--video {str(tmp_path / 'dir')!r}: {tmp_path / 'dir'} is a folder"),
        "folder_mp4": (str(tmp_path / "clip"), f"{tmp_path / 'clip.mp4'} is a folder"),  # clip -> clip.mp4
        "no_parent": (
            str(tmp_path / "none" / "c.mp4"),
            f"its folder {tmp_path / 'none'} does not exist (or is not a folder)",
        ),
    }[case]
    err = exit_2(mf.main, ["--policy", "pd", "--out", str(out), "--video", video], capsys)
    assert "error: --video " in err and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "dir"]


def test_4_a_video_beside_out_passes_the_check(tmp_path: Path) -> None:
    mf = _make_figures()
    mf.check_video(None, tmp_path / "fig")
    mf.check_video(str(tmp_path / "clip.mp4"), tmp_path / "fig")
    mf.check_video(str(tmp_path / "fig.gif"), tmp_path / "fig")  # beside, not inside
    mf.check_video(str(tmp_path / "fig"), tmp_path / "figs")  # fig.mp4


# ------------------------------------------------------------------------------------------------
# 5 and 6: SuiteVecEnv takes its scenarios in order and checks fixed_seed at construction


@pytest.mark.parametrize("scenarios", [{SCEN, "train_s2_3dof"}, frozenset({SCEN}), iter({SCEN})])
def test_5_suite_vec_env_refuses_scenarios_in_hash_order_naming_the_argument(scenarios: Any) -> None:
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    # 2fb7ebc: taken, the sub-envs' scenarios in PYTHONHASHSEED's order.
    with pytest.raises(
        ValueError, match=r"^scenarios must be a list \(its entries in order\), got a (set|frozenset|set_iterator) "
    ):
        SuiteVecEnv(scenarios, 1, fixed_seed=0)  # fmt: skip


def test_5_suite_vec_env_keeps_the_order_of_a_list_or_tuple() -> None:
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    names = ["train_s2_3dof", SCEN]
    assert SuiteVecEnv(names, 1).scenarios == names
    assert SuiteVecEnv(tuple(reversed(names)), 1).scenarios == names[::-1]


@pytest.mark.parametrize("seed", ["7", [1, 2], True, 1.5, -1])
def test_6_suite_vec_env_refuses_a_fixed_seed_that_is_no_seed_at_construction(seed: Any) -> None:
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    # 2fb7ebc: taken; a raw TypeError at the reset ('7', [1, 2]), True as 1.
    with pytest.raises(ValueError, match=rf"^fixed_seed must be an integer >= 0 or None, got {re.escape(repr(seed))}$"):
        SuiteVecEnv([SCEN], 1, fixed_seed=seed)


def test_6_a_numpy_fixed_seed_is_the_int_it_holds() -> None:
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    a, b = SuiteVecEnv([SCEN], 2, fixed_seed=np.int64(3)), SuiteVecEnv([SCEN], 2, fixed_seed=3)
    assert a.fixed_seed == 3 and type(a.fixed_seed) is int
    assert a.reset().tobytes() == b.reset().tobytes()


# ------------------------------------------------------------------------------------------------
# 7: the single envs take NumPy integer seeds as the ints they hold


@pytest.mark.parametrize("env_id", ["UBVMS-Station-v0", "UBVMS-Track-v0", "UBVMS-Intervention-v0"])
def test_7_the_single_envs_take_a_numpy_integer_seed_as_the_equal_int(env_id: str) -> None:
    env = gym.make(env_id)
    want = env.reset(seed=3)[0].tobytes()
    for seed in (np.int64(3), np.uint8(3), np.int32(3)):  # 2fb7ebc: "Seed must be a python integer"
        assert env.reset(seed=seed)[0].tobytes() == want
    step = env.step(env.action_space.sample() * 0)[0].tobytes()
    env.reset(seed=np.int64(3))
    assert env.step(env.action_space.sample() * 0)[0].tobytes() == step
    for bad in (np.int64(-1), -1, 1.5, np.float64(3.0)):
        with pytest.raises(gym.error.Error, match=r"^Seed must be"):
            env.reset(seed=bad)


# ------------------------------------------------------------------------------------------------
# 8: python -m baselines.reproduce refuses a gain given twice


def test_8_a_gain_given_twice_exits_2_naming_it_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(reproduce, "reproduce", never)  # 2fb7ebc: the last one taken, silently
    argv = ["--out", str(tmp_path / "r"), "--gain", "boundary_layer=0.03", "--gain", "boundary_layer=0.05"]
    err = exit_2(reproduce.main, argv, capsys)
    assert err.strip().splitlines()[-1] == (
        "python -m baselines.reproduce: error: --gain boundary_layer given twice "
        "(boundary_layer=0.03 and boundary_layer=0.05); give each gain once"
    )
    assert not (tmp_path / "r").exists()
