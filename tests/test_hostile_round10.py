"""The tenth red-team round's breaks: a task's info key that shadowed a shared one (rollout read pose
errors as times), stage sets without the keywords they read, info arrays nobody writes, layouts of
the right width and the wrong names, the README tool's traceback and its check of one file while it
published another, an installed command's paths, and a video to NAME whose NAME.mp4 is a folder."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import pytest
from cli_checks import exit_2, probe_task

from ubvms_bench.tools import update_readme
from ubvms_gym.eval.video import record_episode
from ubvms_gym.sim.spec import InterventionSpec, TaskSpec, TrackSpec
from ubvms_gym.tasks import ObsLayout, intervention, station, track
from ubvms_gym.tasks.base import SHARED_INFO_KEYS

ROOT = Path(__file__).resolve().parents[1]
BASE = probe_task()


@pytest.mark.parametrize("key", SHARED_INFO_KEYS)
def test_an_own_info_key_may_not_shadow_a_shared_one(key: str) -> None:
    """``info=(("time", "info_err"),)`` gave ``Trajectory.t`` the pose errors, silently."""
    with pytest.raises(ValueError, match=rf"info {key!r} is a key every task reports; give it another name"):
        replace(BASE, info=((key, "info_err"),))


def test_the_shared_info_keys_are_the_envs() -> None:
    info = gym.make("UBVMS-Station-v0").reset(seed=0)[1]
    assert tuple(info) == SHARED_INFO_KEYS
    arm = gym.make("UBVMS-Intervention-v0").reset(seed=0)[1]
    assert tuple(arm) == (*SHARED_INFO_KEYS, *(k for k, _ in intervention.TASK.info))


def test_an_info_array_its_stage_set_never_writes_is_refused() -> None:
    """A station task reading ``info_arm`` got zeros every step."""
    with pytest.raises(ValueError, match=r"info 'arm' reads 'info_arm', not one the stage set 'station' writes"):
        replace(BASE, info=(("arm", "info_arm"),))
    assert replace(BASE, stages="intervention", spec=InterventionSpec, keywords=("manipulator",),
                   layout=intervention.layout, info=(("arm", "info_arm"),)).info  # fmt: skip


@pytest.mark.parametrize(
    ("stages", "spec", "keywords", "needed"),
    [
        ("intervention", TaskSpec, (), "['manipulator']"),  # was AttributeError 'NoneType'... at make
        ("track", TaskSpec, (), "['reference', 'lookahead']"),  # was 'reference must be a dict, got None'
        ("station", TrackSpec, ("reference", "lookahead"), "[]"),  # a reference the station stages ignore
    ],
)
def test_a_stage_set_gets_exactly_the_keywords_it_reads(
    stages: str, spec: type, keywords: tuple[str, ...], needed: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(f"the stage set {stages!r} needs the own keywords {needed}")):
        replace(BASE, stages=stages, spec=spec, keywords=keywords)


def test_a_layout_of_the_right_width_and_other_names_is_refused() -> None:
    from ubvms_gym.sim import TaskConfig
    from ubvms_gym.tasks import TASKS, register_task

    blocks = list(station.LAYOUT.blocks)
    blocks[0], blocks[1] = blocks[1], blocks[0]  # velocity before pose: 15 columns, wrongly named
    register_task(replace(BASE, layout=lambda config: ObsLayout(tuple(blocks))))
    try:
        with pytest.raises(ValueError, match=r"task 'probe': its layout names column 0 'u'; its stage set writes 'x'"):
            TaskConfig.build(task="probe")
    finally:
        TASKS.pop("probe")
    assert track.layout_for((5,)).names[-3:] == ("look5_x", "look5_y", "look5_psi")


def _board_copy(tmp_path: Path) -> Path:
    out = tmp_path / "res"
    shutil.copytree(ROOT / "results", out)
    return out


def test_update_readme_exits_2_on_a_board_without_a_column(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """It was a traceback (``main`` re-raised the section's ValueError)."""
    res = _board_copy(tmp_path)
    board = res / "LEADERBOARD.md"
    board.write_text(board.read_text().replace("| return", "| retorn"))
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    # Round 12: the board is first checked line for line against its results.json, which names it.
    assert f"README.md: section 'leaderboard': {board}: line " in err and "publish the board its run wrote" in err


def test_update_readme_publishes_only_the_board_of_the_checked_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A full results.json beside an edited LEADERBOARD.md passed the check and was published."""
    res = _board_copy(tmp_path)
    board = res / "LEADERBOARD.md"
    first = json.loads((res / "results.json").read_text())["ranking"][0]
    text = board.read_text()
    edited, n = re.subn(rf"^\| 1 \| `{first}` \| -[0-9.]+ ±", f"| 1 | `{first}` | -1.00 ±", text, count=1, flags=re.M)
    assert n == 1
    board.write_text(edited)
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    # the first differing cell, so a long row's change is not elided from the message
    assert f"{board}: line " in err and "has '-1.00 ±" in err and "publish the board its run wrote" in err


def test_an_installed_package_takes_its_paths_from_where_it_runs(tmp_path: Path) -> None:
    """Installed, ROOT was the install folder: results would have gone into site-packages."""
    site, here = tmp_path / "site", tmp_path / "here"
    shutil.copytree(ROOT / "ubvms_bench", site / "ubvms_bench")
    here.mkdir()
    env = {"PYTHONPATH": f"{site}:{ROOT}", "PATH": "/usr/bin:/bin"}
    code = "import ubvms_bench; print(ubvms_bench.ROOT)"
    out = subprocess.run([sys.executable, "-c", code], cwd=here, env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(here)
    run = [sys.executable, "-m", "ubvms_bench.tools.update_readme"]
    out = subprocess.run(run, cwd=here, env=env, capture_output=True, text=True)
    assert out.returncode == 2 and f"no README.md in {here}: this tool updates a checkout" in out.stderr
    assert "Traceback" not in out.stderr


def test_a_video_whose_mp4_name_is_a_folder_is_refused_before_the_episode(tmp_path: Path) -> None:
    (tmp_path / "ep.mp4").mkdir()
    ran = []
    with pytest.raises(ValueError, match=rf"^{tmp_path / 'ep.mp4'}: is a folder"):
        record_episode(lambda: ran.append(1), None, tmp_path / "ep")
    assert ran == []


def test_the_model_mismatch_scenario_separates_the_classical_entrants() -> None:
    """On the committed default leaderboard run: a random 25% mismatch had moved every entrant's
    cost within 0.5% of ``test_gm_current``'s; the structured one (heavier, less damped) moves them
    apart: each classical entrant's cost ratio over the plain current differs, and the ranking changes."""
    import numpy as np

    import baselines

    data = json.loads((ROOT / "results" / "results.json").read_text())
    classical = set(baselines.available("station", "fal")) - {"zero"}  # the default track's

    def costs(scenario: str) -> dict[str, float]:
        rows = [r for r in data["episodes"] if r["scenario"] == scenario and r["entrant"] in classical]
        return {e: -float(np.mean([r["return"] for r in rows if r["entrant"] == e])) for e in classical}

    plain, mismatch = costs("test_gm_current"), costs("test_model_mismatch")
    ratios = {e: mismatch[e] / plain[e] for e in classical}
    assert max(ratios.values()) / min(ratios.values()) > 1.5  # mpc +41%, dobc_antsmc -16% in the run
    assert sorted(classical, key=plain.__getitem__) != sorted(classical, key=mismatch.__getitem__)
