"""The leaderboard, the reproduction and the head-room print a short summary (the top of the
ranking, where the files went, the skipped entrants counted by reason in one line); ``--verbose``
prints the detail as before; the files written are the same either way."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ubvms_bench import headroom, leaderboard

ROOT = Path(__file__).resolve().parents[1]
WRENCH = "trained with action_mode='wrench', thrust_model='fal'"


def _learned(name: str, env_kwargs: dict, task: str = "station") -> leaderboard.Entrant:
    """A learned entrant that always sends zeros (its loader needs no file)."""

    def make(env: object) -> object:
        return None if env is None else (lambda obs: np.zeros((len(obs), 16)))

    return leaderboard.Entrant(name, make, env_kwargs, source=f"models/{name}.pt", task=task)


def _patch(monkeypatch: pytest.MonkeyPatch) -> None:
    """Four baselines and five agents: one that runs on the flipper track, two wrench-mode ones and
    two of the track task (skipped there, for two reasons)."""
    base = leaderboard.baseline_entrants
    monkeypatch.setattr(
        leaderboard, "baseline_entrants", lambda names=None, task=None: base(["pid", "lqr", "dobc_mpc", "zero"])
    )
    found = [
        _learned("f", {"thrust_model": "flapping"}),
        _learned("w1", {"action_mode": "wrench"}),
        _learned("w2", {"action_mode": "wrench"}),
        _learned("t1", {"thrust_model": "flapping"}, task="track"),
        _learned("t2", {"thrust_model": "flapping"}, task="track"),
    ]
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: found)


ARGV = ["--action-mode", "flipper", "--thrust-model", "flapping", "--scenarios", "paper_s1", "--seeds", "2"]


def test_a_run_prints_the_top_three_the_files_and_one_skipped_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _patch(monkeypatch)
    quiet, loud = tmp_path / "quiet", tmp_path / "loud"
    assert leaderboard.main([*ARGV, "--out", str(quiet), "--no-progress"]) == 0
    out, err = capsys.readouterr()
    lines = (out + err).splitlines()
    assert len(lines) == 7, out + err  # header, 3 ranked, "2 more", the files, the skipped
    data = json.loads((quiet / "results.json").read_text())
    top = data["ranking"][:3]
    assert len(data["ranking"]) == 5  # pid, lqr, dobc_mpc, zero, f
    assert lines[0] == (
        "leaderboard: station task, flipper_flapping track, suite custom: 5 configurations x 1 scenario x 2 seeds"
    )
    for k, name in enumerate(top):
        ret = data["aggregate"][name]["return"]
        assert lines[1 + k].startswith(f"  {k + 1}. {name} ")
        assert f"return {ret['mean']:.3g} ± {ret['std']:.2g}" in lines[1 + k]
        assert lines[1 + k].endswith(f"relative IQM {data['relative_score']['entrants'][name]['iqm']:.3f}")
    assert lines[4] == "  (2 more in LEADERBOARD.md)"
    pngs = len(list(quiet.glob("*.png")))
    assert pngs == 8  # 6 bar charts (flapping_energy added), relative_score, the trajectories
    assert lines[5] == f"wrote LEADERBOARD.md, results.csv, results.json and {pngs} PNG to {quiet}"
    assert lines[6] == (
        f"skipped 4 entrants not on the flipper_flapping track: 2 {WRENCH}, 2 trained on the track task "
        "(--verbose names them)"
    )
    assert "skipping" not in out + err
    # --verbose: each skipped entrant on stderr and the whole LEADERBOARD.md on stdout, as before.
    assert leaderboard.main([*ARGV, "--out", str(loud), "--no-progress", "--verbose"]) == 0
    out, err = capsys.readouterr()
    md = (loud / "LEADERBOARD.md").read_text()
    assert out == md + "\n"
    skips = [line for line in err.splitlines() if line.startswith("leaderboard: skipping ")]
    assert [s.split()[2] for s in skips] == ["w1", "w2", "t1", "t2"]
    # The same files either way.
    for name in ("LEADERBOARD.md", "results.csv", "results.json"):
        assert (quiet / name).read_bytes() == (loud / name).read_bytes(), name


def test_the_skipped_line_groups_the_reasons_most_frequent_first() -> None:
    skipped = {
        "a": "trained on the track task; this leaderboard runs the station task (--task)",
        "b": "trained with thrust_model='flapping'; the default track runs the baselines under 'fal': ...",
        "c": "trained with thrust_model='flapping'; the default track runs the baselines under 'fal': ...",
    }
    assert leaderboard.skipped_line(skipped) == (
        "skipped 3 entrants not on the default track: 2 trained with thrust_model='flapping', "
        "1 trained on the track task (--verbose names them)"
    )
    assert leaderboard.skipped_line({"a": skipped["a"]}).startswith("skipped 1 entrant not on")
    assert leaderboard.skipped_line({}) is None


def test_reproduce_summarises_the_claims_in_one_line() -> None:
    from baselines import reproduce

    data = {"claims": {"C1": {"pass": True}, "C2": {"pass": False}, "C3": {"pass": True}}}
    lines = reproduce.summary_lines(data, Path("docs/reproduction"), 12.34)
    assert lines == [
        "claims: 2/3 pass (C1 PASS, C2 FAIL, C3 PASS); --verbose prints the metrics table and each claim",
        f"wrote {len(reproduce.FIGURES)} figures, claims.json and claims.md to docs/reproduction in 12.3 s",
    ]


def test_reproduce_takes_verbose_and_no_progress(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from baselines import reproduce

    seen = {}

    def fake(out: Path, action_mode: str, **kwargs: object) -> dict:
        seen.update(kwargs)
        return {"claims": {"C1": {"pass": True}}}

    monkeypatch.setattr(reproduce, "reproduce", fake)
    assert reproduce.main(["--out", str(tmp_path / "r"), "--no-progress"]) == 0
    assert seen["verbose"] is True and seen["progress"] is False and seen["detail"] is False
    assert reproduce.main(["--out", str(tmp_path / "r"), "--verbose"]) == 0
    assert seen["progress"] is True and seen["detail"] is True


def test_headroom_prints_its_summary_and_one_warning_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "headroom"
    shutil.copytree(ROOT / "docs" / "headroom", out)
    before = {n: (out / n).read_bytes() for n in ("headroom.md", "headroom.json")}
    assert headroom.main(["--render-only", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    record = json.loads((out / "headroom.json").read_text())
    s = record["summary"]
    flagged = headroom.beaten(record["privileged"]["episodes"], record["episodes"])
    assert lines[0] == f"ceiling IQM {s['iqm']:.3f} [{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] -> {out}"
    best = sorted(s["scenarios"], key=lambda k: -s["scenarios"][k]["median"])[:3]
    assert [line.split(":")[0].strip() for line in lines[1:4]] == best
    assert lines[4].startswith("privileged causal IQM: hold ")
    warnings = [line for line in lines if line.startswith("warning:")]
    assert len(warnings) == (1 if flagged else 0)
    if flagged:
        assert warnings[0].startswith(f"warning: in {len(flagged)} episode(s) ({flagged[0][0]} seed {flagged[0][1]}")
    assert lines[-1] == f"wrote headroom.md, headroom.json, headroom.png to {out}"
    assert len(lines) == 6 + bool(flagged)
    assert {n: (out / n).read_bytes() for n in before} == before  # the same files
    assert headroom.main(["--render-only", "--out", str(out), "--verbose"]) == 0
    loud = capsys.readouterr().out.splitlines()
    assert sum(line.startswith("warning: in ") and " seed " in line for line in loud) == len(flagged)
    assert lines[0] in loud
