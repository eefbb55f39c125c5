"""The seventh red-team round's serious break: headroom.py took results.json's best classical cost on
trust, though it replays that controller itself (a duplicated row with return -1000 gave a ceiling IQM
of 322; a positive return, a ceiling of 0). Each test fails on the code before the fix."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from cli_checks import exit_2

ROOT = Path(__file__).resolve().parents[1]

from ubvms_bench import headroom  # noqa: E402

SCEN = "test_s1_3dof"


def _results(*episodes: dict) -> dict:
    return {"scenarios": [SCEN], "relative_score": {"reference": {SCEN: "pid"}}, "episodes": list(episodes)}


def _episode(ret: float, seed: int = 0) -> dict:
    return {"entrant": "pid", "scenario": SCEN, "seed": seed, "return": ret}


def test_a_repeated_episode_is_refused_naming_both_rows(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(-3.2), _episode(-1000.0))))
    want = f"{tmp_path / 'results.json'}: episodes[1] repeats episodes[0] ('pid' on {SCEN}, seed 0)"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        headroom.read_results(tmp_path)
    # Another seed is another episode.
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(-3.2), _episode(-3.1, seed=1))))
    assert len(headroom.read_results(tmp_path)["episodes"]) == 2


def test_a_positive_return_of_the_reference_is_refused(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(5.0))))
    with pytest.raises(ValueError, match=r"episodes\[0\]\.return must be <= 0 \(a return is minus a cost"):
        headroom.read_results(tmp_path)
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(0.0))))
    assert headroom.read_results(tmp_path)["episodes"][0]["return"] == 0.0


def test_a_cost_its_replay_contradicts_exits_2_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The oracle's first start is the reference's own actions: its replayed cost must be results.json's."""
    from baselines.oracle import OracleResult

    def optimise(scenario: str, seed: int, starts: list, settings: object) -> OracleResult:
        return OracleResult(3.27191, None, [3.27191] * len(starts), [], 0, 0, True)  # what pid costs here

    monkeypatch.setattr(headroom, "optimise", optimise)
    monkeypatch.setattr(headroom, "controller_actions", lambda *a: None)
    row = headroom.episode_headroom(SCEN, 0, "pid", 3.27191, ["pid"], headroom.OracleSettings())
    assert row["reference_cost"] == row["oracle_cost"] == 3.27191  # the same episode: accepted
    with pytest.raises(headroom.ReplayMismatch, match=r"costs 3\.27191 replayed here but 1000\.0 in results\.json"):
        headroom.episode_headroom(SCEN, 0, "pid", 1000.0, ["pid"], headroom.OracleSettings())
    # Through the command line: exit 2, one line naming the file, nothing written.
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "results.json").write_text(json.dumps(_results(_episode(-1000.0))))
    argv = ["--results", str(tmp_path / "res"), "--seeds", "0", "--scenarios", SCEN, "--maxiter", "1"]
    err = exit_2(headroom.main, [*argv, "--out", str(tmp_path / "hr"), "--no-progress"], capsys)
    assert err.strip().startswith(f"headroom.py: error: {tmp_path / 'res' / 'results.json'}: 'pid' on {SCEN}")
    assert not (tmp_path / "hr").exists()


# ------------------------------------------------------------------------------------------------
# Moderate breaks of the same round


def test_a_suite_of_more_sub_envs_than_the_vector_envs_bound_is_refused() -> None:
    from ubvms_gym.envs.sb3 import SuiteVecEnv
    from ubvms_gym.envs.vector import MAX_NUM_ENVS

    # Before: 4 x 1e6 sub-envs were built (3.3 GB in 6 s); each part alone was within the bound.
    with pytest.raises(ValueError, match=rf"^SuiteVecEnv: envs_per_scenario {MAX_NUM_ENVS} x 4 scenarios is "):
        SuiteVecEnv([SCEN] * 4, envs_per_scenario=MAX_NUM_ENVS)
    assert SuiteVecEnv([SCEN] * 2, envs_per_scenario=2).num_envs == 4


def test_convert_names_a_folder_where_its_weights_would_go(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    from agents import convert

    for suffix in (".zip", ".json"):
        shutil.copy(ROOT / "agents" / "pretrained" / f"ppo__s0{suffix}", tmp_path / f"m{suffix}")
    (tmp_path / "m.pt").mkdir()  # before: IsADirectoryError, a traceback
    err = exit_2(convert.main, [str(tmp_path / "m.zip")], capsys)
    assert f"{tmp_path / 'm.pt'}: is a folder (or another non-file)" in err
    assert (tmp_path / "m.pt").is_dir() and sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.pt", "m.zip"]


def test_arm_reach_bounds_its_samples(capsys: pytest.CaptureFixture[str]) -> None:
    from ubvms_bench.tools import arm_reach

    # Before: --samples 1e11 asked numpy for 745 GiB (a traceback).
    err = exit_2(arm_reach.main, ["--samples", "100000000000"], capsys)
    assert f"--samples must be in [3, {arm_reach.MAX_SAMPLES}], got 100000000000" in err
    assert "--samples must be in [3," in exit_2(arm_reach.main, ["--samples", "2"], capsys)
