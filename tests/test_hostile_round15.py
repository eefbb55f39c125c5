"""Red team round 14 leftovers: claims and throughput published unchecked.

``ubvms-update-readme`` published docs/reproduction/claims.md without its claims.json, and
docs/throughput.json's and docs/cold_start.json's markdown and target statuses without their own
rows. Each forgery here is made as a forger who knows the tools would make it (the other fields
rebuilt to match), so that only the check it names can find it.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import statistics
from pathlib import Path
from typing import Any

import pytest
from cli_checks import exit_2, never

from baselines.reproduce import claims_markdown
from ubvms_bench import cold_start_report, throughput_report
from ubvms_bench.tools import update_readme

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


@pytest.fixture(autouse=True)
def _no_writes(monkeypatch: pytest.MonkeyPatch) -> None:
    """A refused source must be refused before anything is written."""
    monkeypatch.setattr(update_readme, "atomic_write", never)


def _argv(tmp_path: Path) -> list[str]:
    """The flags pointing update_readme at copies of the claims, throughput.json and cold_start.json
    in ``tmp_path``, and at an empty folder for the leaderboards (their sections left as they are)."""
    rep, perf, none = tmp_path / "reproduction", tmp_path / "perf", tmp_path / "none"
    if not rep.exists():
        rep.mkdir()
        for name in ("claims.json", "claims.md"):
            shutil.copy(DOCS / "reproduction" / name, rep / name)
        perf.mkdir()
        for name in ("throughput.json", "cold_start.json"):
            shutil.copy(DOCS / name, perf / name)
        none.mkdir()
    return ["--reproduction", str(rep), "--throughput", str(perf / "throughput.json"),
            "--results", str(none), "--track-results", str(none), "--intervention-results", str(none),
            "--tracking", str(none)]  # fmt: skip


def _read(path: Path) -> Any:
    return json.loads(path.read_text())


# ----------------------------------------------------------------------------------------------
# Claims


def _claims(tmp_path: Path) -> tuple[list[str], Path, dict]:
    argv = _argv(tmp_path)
    rep = tmp_path / "reproduction"
    return argv, rep, _read(rep / "claims.json")


def _write_claims(rep: Path, data: dict) -> None:
    """``data`` as claims.json and the claims.md ``claims_markdown`` makes of it."""
    (rep / "claims.json").write_text(json.dumps(data, indent=2) + "\n")
    (rep / "claims.md").write_text(claims_markdown(data))


def test_an_edited_claims_md_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, rep, _ = _claims(tmp_path)
    md = rep / "claims.md"
    lines = md.read_text().split("\n")
    lines[4] = lines[4].replace("**pass**", "**pass** (beats the paper)")
    md.write_text("\n".join(lines))
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{md}: line 5 is " in err and "but claims_markdown of claims.json gives" in err
    assert "re-run ubvms-reproduce --out" in err


def test_a_claims_md_without_its_claims_json_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, rep, _ = _claims(tmp_path)
    (rep / "claims.json").unlink()
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{rep / 'claims.json'}: no such file" in err and "re-run ubvms-reproduce" in err


def test_a_flipped_pass_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """C2's pass flipped in claims.json, claims.md made of it: the table agrees, judge does not."""
    argv, rep, data = _claims(tmp_path)
    was = data["claims"]["C2"]["pass"]
    data["claims"]["C2"]["pass"] = not was
    _write_claims(rep, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert f"claims.json: claim C2's pass is {not was}, but judge of its metrics gives {was}" in err
    assert "re-run ubvms-reproduce --out" in err


def test_a_claims_number_edited_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, rep, data = _claims(tmp_path)
    data["claims"]["C1"]["dobc_antsmc_recovery_time"] = 6.95  # "returns at about 7 s"
    _write_claims(rep, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert "claim C1's dobc_antsmc_recovery_time is 6.95, but judge of its metrics gives" in err


def test_a_metric_edited_under_its_claim_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """DOBC-ANTSMC's recovery moved past C1's deadline in the metrics, the claims left: judge fails C1."""
    argv, rep, data = _claims(tmp_path)
    assert data["claims"]["C1"]["pass"] is True
    data["metrics"]["paper_s1"]["dobc_antsmc"]["recovery_time"] = 9.0
    _write_claims(rep, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert "claim C1's pass is True, but judge of its metrics gives False" in err


# ----------------------------------------------------------------------------------------------
# Throughput


def _throughput(tmp_path: Path) -> tuple[list[str], Path, dict]:
    argv = _argv(tmp_path)
    path = tmp_path / "perf" / "throughput.json"
    return argv, path, _read(path)


def _rows(data: dict) -> list[throughput_report.Row]:
    return [throughput_report.Row(**{k: v for k, v in r.items() if k != "ratio"}) for r in data["rows"]]


def _write_throughput(path: Path, data: dict, statuses: bool = True) -> None:
    """``data`` with every ratio, (``statuses``) every target's status under its stored bound, and
    the markdown rebuilt from its rows, as the benchmark would write them."""
    rows = _rows(data)
    by_key = {r.key: r for r in rows}
    for raw, row in zip(data["rows"], rows):
        raw["ratio"] = row.ratio
    pairs = []
    for raw, target in zip(data["targets"], throughput_report.TARGETS):
        target = dataclasses.replace(target, bound=raw["bound"])
        if statuses:
            raw["status"] = target.check(by_key)
        pairs.append((target, raw["status"]))
    data["markdown"] = throughput_report.render_markdown(rows, pairs, data["machine"])
    path.write_text(json.dumps(data, indent=2) + "\n")


def _short_target(path: Path, data: dict) -> dict:
    """``data`` with the intervention row's samples halved (a consistent file whose target is short)."""
    raw = next(r for r in data["rows"] if r["key"] == "intervention_vector_env_4096")
    raw["samples"] = [x / 2 for x in raw["samples"]]
    raw["value"] = statistics.median(raw["samples"])
    _write_throughput(path, data)
    assert data["targets"][3]["status"].startswith("short by")
    return data


def test_a_forged_met_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, path, data = _throughput(tmp_path)
    data = _short_target(path, data)
    data["targets"][3]["status"] = "MET"
    _write_throughput(path, data, statuses=False)
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: target 'intervention vector env >= 3e6 env-steps/s at 4096 envs': status 'MET'" in err
    assert "but its row gives 'short by" in err and "re-run make benchmark" in err


def test_a_lowered_bound_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, path, data = _throughput(tmp_path)
    data = _short_target(path, data)
    data["targets"][3]["bound"] = 1e5  # and so MET
    _write_throughput(path, data)
    assert data["targets"][3]["status"] == "MET"
    err = exit_2(update_readme.main, argv, capsys)
    assert "target 'intervention vector env >= 3e6 env-steps/s at 4096 envs': bound 100000.0, but TARGETS has" in err


def test_a_value_that_is_not_its_samples_median_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, path, data = _throughput(tmp_path)
    raw = next(r for r in data["rows"] if r["key"] == "vector_env_4096")
    raw["value"] = max(raw["samples"]) * 1.5
    _write_throughput(path, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: row 'vector_env_4096': value " in err and "is not the median of its samples" in err
    raw["value"] = statistics.median(raw["samples"])
    raw["reference_value"] *= 0.5  # the reference's too
    _write_throughput(path, data)
    err = exit_2(update_readme.main, argv, capsys)
    assert "row 'vector_env_4096': reference_value " in err and "is not the median of its samples" in err


def test_an_edited_ratio_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The README's summary shows the stored ratio: it must be value / reference_value."""
    argv, path, data = _throughput(tmp_path)
    _write_throughput(path, data)
    data = _read(path)
    raw = next(r for r in data["rows"] if r["key"] == "single_env")
    raw["ratio"] = 1.5
    path.write_text(json.dumps(data, indent=2) + "\n")
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: row 'single_env': ratio 1.5 is not value / reference_value" in err


def test_an_edited_throughput_markdown_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, path, data = _throughput(tmp_path)
    lines = data["markdown"].split("\n")
    k = next(k for k, line in enumerate(lines) if line.startswith("| vector env, 4096 envs |"))
    lines[k] = lines[k].replace("| vector env, 4096 envs |", "| vector env, 4096 envs (best case) |")
    data["markdown"] = "\n".join(lines)
    path.write_text(json.dumps(data, indent=2) + "\n")
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: markdown line {k + 1} is '| vector env, 4096 envs (be" in err  # elided (short)
    assert "but its rows give" in err


# ----------------------------------------------------------------------------------------------
# Cold start


def _cold(tmp_path: Path) -> tuple[list[str], Path, dict]:
    argv = _argv(tmp_path)
    path = tmp_path / "perf" / "cold_start.json"
    return argv, path, _read(path)


def test_an_edited_cold_start_markdown_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, path, data = _cold(tmp_path)
    lines = data["markdown"].split("\n")
    k = next(k for k, line in enumerate(lines) if line.startswith("| station, empty cache <= 10 s |"))
    lines[k] = "| station, empty cache <= 10 s | 4.00 s | MET |"
    data["markdown"] = "\n".join(lines)
    path.write_text(json.dumps(data, indent=1) + "\n")
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: markdown line {k + 1} is '| station, empty cache <= 10 s | 4.00 s | MET |'" in err
    assert "re-run python benchmarks/cold_start.py" in err


def test_a_cold_start_row_that_is_not_its_samples_median_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The intervention's cold wall time lowered, its table rebuilt to match: the samples say otherwise."""
    argv, path, data = _cold(tmp_path)
    raw = next(r for r in data["rows"] if r["key"] == "intervention")
    raw["cold_wall"] = 4.0
    rows = [cold_start_report.Row(**r) for r in data["rows"]]
    data["markdown"] = cold_start_report.markdown(rows, data["repeats"], data["machine"])
    path.write_text(json.dumps(data, indent=1) + "\n")
    err = exit_2(update_readme.main, argv, capsys)
    assert f"{path}: row 'intervention': cold_wall 4.0 is not the median of its 3 samples" in err


# ----------------------------------------------------------------------------------------------
# The real files


def test_the_real_files_pass(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The shipped claims, throughput.json and cold_start.json are what their tools make; update_readme
    on copies of them runs through (writing nothing here)."""
    update_readme.check_claims(DOCS / "reproduction" / "claims.md")
    update_readme.check_throughput(DOCS / "throughput.json")
    update_readme.check_cold_start(DOCS / "cold_start.json")
    written: list[Path] = []
    monkeypatch.setattr(update_readme, "atomic_write", lambda path, text: written.append(Path(path)))
    update_readme.main(_argv(tmp_path))
    out = capsys.readouterr().out
    assert "README.md" in out and "docs/performance.md" in out and "docs/reproduction.md" in out


def test_the_report_modules_rebuild_the_shipped_markdown() -> None:
    """``benchmarks/throughput.py`` and ``cold_start.py`` moved their report side into the package:
    it rebuilds the stored markdown byte for byte."""
    data = _read(DOCS / "throughput.json")
    rows = _rows(data)
    by_key = {r.key: r for r in rows}
    pairs = [(t, t.check(by_key)) for t in throughput_report.TARGETS]
    assert throughput_report.render_markdown(rows, pairs, data["machine"]) == data["markdown"]
    cold = _read(DOCS / "cold_start.json")
    rows_c = [cold_start_report.Row(**r) for r in cold["rows"]]
    assert cold_start_report.markdown(rows_c, cold["repeats"], cold["machine"]) == cold["markdown"]
