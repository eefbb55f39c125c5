"""The sixth red-team round's findings on the tools (numbered as in its report), each pinned by a
test that fails on 5e972cd, the code it probed.

Serious: ``tools/gait_report.py --out a/gaits.v2`` writing ``gaits.md`` and ``gaits.png`` (1).
Moderate: its empty ``--out`` crashing after the scoring (2) and a missing ``--models`` ignored (3),
``headroom.py --render-only`` / ``--privileged-only`` ignoring the flags they do not use (4),
``tools/heading_eval.py --rule nan`` crashing inside a baseline (5). Minor: ``heading_eval.py`` on a
folder without the model (5), ``tools/waypoint_shapes.py`` without episodes or with a negative
seed (6), the MPCs' ``r`` bound as documented (7), a non-bool ``deterministic`` (8),
``tools/update_readme.py`` on missing sources (9).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

from ubvms_bench import headroom  # noqa: E402


def _tool(name: str) -> ModuleType:
    module = importlib.import_module(f"ubvms_bench.tools.{name}")
    return module


# ------------------------------------------------------------------------------------------------
# 1, 2 and 3: tools/gait_report.py writes exactly OUT.md and OUT.png, and checks --out and --models first


@pytest.fixture
def gait(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """The tool with its scoring replaced by an empty report (the figure by a stand-in file)."""
    tool = _tool("gait_report")
    monkeypatch.setattr(tool, "collect", lambda models, seeds: ({}, {}))
    monkeypatch.setattr(tool, "ripple_cost", lambda: {})
    monkeypatch.setattr(tool, "figure", lambda shown, path: path.write_bytes(b"png"))
    return tool


@pytest.mark.parametrize("stem", ["flipper_gaits.v2", "gaits", "run.2024-01-01"])
def test_1_gait_report_writes_out_md_and_out_png_and_no_other_file(
    tmp_path: Path, gait: ModuleType, capsys: pytest.CaptureFixture[str], stem: str
) -> None:
    # 5e972cd: --out flipper_gaits.v2 wrote (and overwrote) flipper_gaits.md and flipper_gaits.png.
    bystanders = {"flipper_gaits.md": "mine", "flipper_gaits.png": "mine too", "run.md": "keep"}
    for name, text in bystanders.items():
        (tmp_path / name).write_text(text)
    assert gait.main(["--out", str(tmp_path / stem)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*bystanders, f"{stem}.md", f"{stem}.png"])
    assert {n: (tmp_path / n).read_text() for n in bystanders} == bystanders
    assert (tmp_path / f"{stem}.md").read_text().startswith("# Flipper gaits")


@pytest.mark.parametrize("out", ["", ".", ".."])
def test_2_gait_report_refuses_an_out_naming_no_file_before_any_scoring(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], out: str
) -> None:
    tool = _tool("gait_report")
    monkeypatch.setattr(tool, "collect", never)  # 5e972cd: scored, then "PosixPath('.') has an empty name"
    err = exit_2(tool.main, ["--out", out], capsys)
    assert f"error: --out {out!r}: names no file stem (it writes OUT.md and OUT.png); give a path" in err, err
    err = exit_2(tool.main, [f"--out={out}"], capsys)
    assert "error: --out " in err, err


@pytest.mark.parametrize("case", ["missing", "file"])
def test_3_gait_report_refuses_models_that_are_no_folder_before_any_scoring(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    tool = _tool("gait_report")
    monkeypatch.setattr(tool, "collect", never)  # 5e972cd: exit 0, dobc_mpc alone
    models = tmp_path / "models"
    if case == "file":
        models.write_text("")
    want = "is a file, not a folder" if case == "file" else "no such folder"
    err = exit_2(tool.main, ["--models", str(models), "--out", str(tmp_path / "g")], capsys)
    assert f"error: --models {models}: {want}" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == (["models"] if case == "file" else [])


# ------------------------------------------------------------------------------------------------
# 4: headroom.py's --render-only and --privileged-only refuse the flags they ignore


@pytest.fixture
def recorded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An --out holding the shipped head-room record, with the oracle and every writer replaced by ``never``."""
    for name in ("episode_headroom", "privileged_rows", "write"):
        monkeypatch.setattr(headroom, name, never)
    out = tmp_path / "hr"
    out.mkdir()
    (out / "headroom.json").write_text((ROOT / "docs" / "headroom" / "headroom.json").read_text())
    return out


IGNORED = [
    (["--seeds", "7"], "--seeds"),
    (["--scenarios", "nope"], "--scenarios"),
    (["--starts", "pid"], "--starts"),
    (["--block", "1", "--maxiter", "1"], "--block, --maxiter"),
    (["--see", "7", "--maxiter=3"], "--seeds, --maxiter"),  # abbreviated, and with '='
    (["--seeds", "0", "1", "2", "3", "4"], "--seeds"),  # the default's value, given: still ignored
]


@pytest.mark.parametrize(
    ("extra", "flags"), [*IGNORED, (["--results", "/nonexistent", "--seeds", "7"], "--results, --seeds")]
)
def test_4_render_only_refuses_the_flags_it_ignores_naming_them_before_any_work(
    recorded: Path, capsys: pytest.CaptureFixture[str], extra: list[str], flags: str
) -> None:
    # 5e972cd: every one accepted, exit 0, the set rewritten from the record alone.
    err = exit_2(headroom.main, ["--out", str(recorded), "--render-only", *extra], capsys)
    assert err.strip() == (
        f"headroom.py: error: --render-only ignores {flags}: it uses only --out's recorded run (the episodes and "
        "the oracle's settings are the record's); drop them"
    )


@pytest.mark.parametrize(("extra", "flags"), IGNORED)
def test_4_privileged_only_refuses_the_flags_it_ignores_naming_them_before_any_work(
    recorded: Path, capsys: pytest.CaptureFixture[str], extra: list[str], flags: str
) -> None:
    argv = ["--results", str(ROOT / "results"), "--out", str(recorded), "--privileged-only", *extra]
    err = exit_2(headroom.main, argv, capsys)
    assert err.strip() == (
        f"headroom.py: error: --privileged-only ignores {flags}: it uses only --out's recorded run and --results "
        "(the episodes and the oracle's settings are the record's); drop them"
    )


def test_4_the_modes_take_their_own_flags_and_no_progress(recorded: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    monkeypatch.setattr(headroom, "render_only", lambda out, record, verbose=False: calls.append("render") or 0)
    monkeypatch.setattr(
        headroom, "privileged_only", lambda out, refs, record, command, verbose=False: calls.append("priv") or 0
    )
    assert headroom.main(["--out", str(recorded), "--render-only", "--no-progress"]) == 0
    assert headroom.main(["--results", str(ROOT / "results"), "--out", str(recorded), "--privileged-only"]) == 0
    assert calls == ["render", "priv"]


def test_4_privileged_only_still_checks_its_results(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = exit_2(headroom.main, ["--results", "/nonexistent", "--out", str(recorded), "--privileged-only"], capsys)
    assert err.strip() == "headroom.py: error: /nonexistent/results.json: cannot read: No such file or directory"


def test_4_a_new_run_refuses_a_scenario_its_results_do_not_hold_naming_it(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--results", str(ROOT / "results"), "--scenarios", "nope", "--out", str(tmp_path / "new")]
    err = exit_2(headroom.main, argv, capsys)
    assert err.strip().startswith(
        f"headroom.py: error: --scenarios ['nope']: not scenarios of {ROOT / 'results' / 'results.json'}; "
        "valid: ['test_gm_current', "
    ), err


# ------------------------------------------------------------------------------------------------
# 5: tools/heading_eval.py checks --rule at the flag and names a run folder without its card


@pytest.mark.parametrize("rule", ["nan", "inf", "-1e7", "1e300"])
def test_5_heading_eval_refuses_a_rule_that_is_no_finite_gain_in_range(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], rule: str
) -> None:
    tool = _tool("heading_eval")
    monkeypatch.setattr(tool, "compare", never)  # 5e972cd: nan and inf crashed inside dobc_mpc with a traceback
    err = exit_2(tool.main, [f"--rule={rule}", "--seeds", "1"], capsys)
    assert f"error: --rule must be a finite gain in [-1e+06, 1e+06], got {float(rule)}" in err, err


def test_5_heading_eval_takes_the_gains_at_the_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    tool = _tool("heading_eval")
    monkeypatch.setattr(tool, "compare", lambda make, expert, seeds: ["ok"])
    for rule in ("1e6", "-1e6", "0", "1.0"):
        assert tool.main([f"--rule={rule}", "--seeds", "1"]) == 0


@pytest.mark.parametrize("case", ["no_card", "no_folder"])
def test_5_heading_eval_names_a_run_folder_without_the_models_card(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    tool = _tool("heading_eval")
    monkeypatch.setattr(tool, "compare", never)  # 5e972cd: a traceback ending in the ValueError
    run = ROOT / "agents" / "pretrained" if case == "no_card" else tmp_path / "none"
    err = exit_2(tool.main, [str(run)], capsys)
    assert (
        err.strip()
        .splitlines()[-1]
        .endswith(
            f"error: {run / 'model.json'}: cannot read: No such file or directory (RUN_DIR {run}, --model model.pt)"
        )
    )


# ------------------------------------------------------------------------------------------------
# 6: tools/waypoint_shapes.py bounds --episodes and --seed at the flag


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--episodes", "0"], "--episodes must be >= 1, got 0"),
        (["--episodes", "-3"], "--episodes must be >= 1, got -3"),
        (["--seed=-1"], "argument --seed: must be an integer in [0, 4294967295], got '-1'"),
    ],
)
def test_6_waypoint_shapes_refuses_no_episodes_and_a_negative_seed_before_the_header(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    tool = _tool("waypoint_shapes")
    monkeypatch.setattr(tool, "sectors", never)  # 5e972cd: an IndexError after the header, a NumPy traceback
    err = exit_2(tool.main, argv, capsys)
    assert f"error: {message}" in err, err
    assert capsys.readouterr().out == ""


# ------------------------------------------------------------------------------------------------
# 7: docs/reliability.md says which r each linear controller refuses


def test_7_the_docs_name_the_r_each_controller_refuses_and_mpc_builds_at_1e_18() -> None:
    import baselines

    text = (ROOT / "docs" / "reliability.md").read_text()
    # 5e972cd: "lqr, mpc and dobc_mpc ... (r=1e-18) raise ValueError", false for the MPCs.
    assert "`lqr` with `r=1e-18`" in text and "`mpc` and `dobc_mpc` with `r=1e-300`" in text
    assert "so `r=1e-18` builds and acts" in text
    for name in ("mpc", "dobc_mpc"):
        baselines.make(name, None, r=1e-18)  # as documented
        with pytest.raises(ValueError, match=rf"^{name}: r=1e-300 gives no finite Riccati solution"):
            baselines.make(name, None, r=1e-300)
    with pytest.raises(ValueError, match=r"^lqr: r=1e-18 gives no finite Riccati solution"):
        baselines.make("lqr", None, r=1e-18)


# ------------------------------------------------------------------------------------------------
# 8: a baseline's predict takes only a bool deterministic


@pytest.mark.parametrize("bad", ["no", 0, 1, None, [True], 1.0])
def test_8_predict_refuses_a_deterministic_that_is_no_bool_naming_it(bad: Any) -> None:
    import numpy as np

    import baselines

    ctrl = baselines.make("pid", None)
    obs = np.zeros(15, dtype=np.float32)
    with pytest.raises(ValueError, match=r"^pid: deterministic must be True or False, got "):
        ctrl.predict(obs, deterministic=bad)  # 5e972cd: accepted and ignored
    for good in (True, False, np.bool_(True), np.bool_(False)):
        assert np.isfinite(ctrl.predict(obs, deterministic=good)[0]).all()


# ------------------------------------------------------------------------------------------------
# 9: tools/update_readme.py refuses a missing source and says which files it left unchanged


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--results", "/nonexistent"], "--results /nonexistent: no such folder"),
        (["--track-results", "/nonexistent"], "--track-results /nonexistent: no such folder"),
        (["--tracking", str(ROOT / "README.md")], f"--tracking {ROOT / 'README.md'}: is a file, not a folder"),
        (["--throughput", "/nonexistent.json"], "--throughput /nonexistent.json: no such file"),
        (["--throughput", str(ROOT / "docs")], f"--throughput {ROOT / 'docs'}: is a folder, not a file"),
    ],
)
def test_9_update_readme_refuses_a_source_that_does_not_exist_before_writing(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    tool = _tool("update_readme")
    monkeypatch.setattr(tool, "atomic_write", never)  # 5e972cd: exit 0, "updated" for every file
    err = exit_2(tool.main, argv, capsys)
    assert f"error: {message}" in err, err


def test_9_update_readme_leaves_files_whose_sections_are_current_unwritten(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    tool = _tool("update_readme")
    monkeypatch.setattr(tool, "atomic_write", never)  # the shipped docs are current (tests/test_docs.py)
    tool.main([])
    assert capsys.readouterr().out.splitlines() == [
        f"unchanged {rel}"
        for rel in (
            "README.md",
            "docs/reproduction.md",
            "docs/performance.md",
            "docs/tracking.md",
            "docs/intervention.md",
            "docs/leaderboard.md",
        )
    ]
