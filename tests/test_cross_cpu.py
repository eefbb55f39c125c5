"""``ubvms-cross-cpu``: its boards are the Makefile's commands, and its comparison finds what moved."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from ubvms_bench import leaderboard
from ubvms_bench.tools import cross_cpu

ROOT = Path(__file__).resolve().parents[1]
HEADER = "entrant,scenario,seed,return,iae,relative_score\n"


def _write(folder: Path, rows: str, **files: str) -> Path:
    folder.mkdir(parents=True)
    (folder / "results.csv").write_text(HEADER + rows)
    for name, text in files.items():
        (folder / name.replace("_", ".")).write_text(text)
    return folder


def test_boards_are_the_makefiles_leaderboard_commands() -> None:
    recipe = re.search(r"^leaderboard:.*\n((?:\t.*\n)+)", (ROOT / "Makefile").read_text(), re.M)
    assert recipe is not None
    commands = [shlex.split(line.strip().lstrip("@"))[1:] for line in recipe.group(1).splitlines()]
    assert all(c[0] == "leaderboard.py" for c in commands)
    found = {}
    for c in commands:
        args = c[1:]
        out = args[args.index("--out") + 1] if "--out" in args else None
        plain = tuple(a for i, a in enumerate(args) if a != "--out" and (i == 0 or args[i - 1] != "--out"))
        found[plain] = out
    for args, folder in cross_cpu.BOARDS.values():
        assert args in found, f"{args} is not a Makefile leaderboard command"
        assert found[args] in (None, folder)
        opts = dict(zip(args[::2], args[1::2]))  # the boards' arguments are flag-value pairs
        track = leaderboard.Interface(
            opts.get("--action-mode"), opts.get("--thrust-model"), opts.get("--task", "station")
        )
        assert track.out.resolve() == (ROOT / folder).resolve(), f"{args} writes {track.out}, not {folder}"
        assert (ROOT / folder / "results.csv").is_file()
    assert len(found) == len(cross_cpu.BOARDS)


def test_compare_counts_values_episodes_and_the_worst_change(tmp_path: Path) -> None:
    old = _write(
        tmp_path / "old", "a,s1,0,-2.5,1.0,0.9\na,s1,1,-3.0,nan,0.8\nb,s1,0,-4.0,2.0,0.7\nb,s2,0,-1.0,1.0,1.0\n"
    )
    new = _write(
        tmp_path / "new", "a,s1,0,-2.5,1.0,0.9\na,s1,1,-3.3,1.5,0.8\nb,s1,0,-4.0,2.0,0.7\nc,s1,0,-1.0,1.0,1.0\n"
    )
    moved = cross_cpu.compare_csv(old / "results.csv", new / "results.csv")
    assert moved.entrants == {"a": [2, 1, float("inf")]}  # -3.0 -> -3.3 (0.1) and nan -> 1.5 (inf)
    assert moved.only_committed == [("b", "s2", "0")] and moved.only_new == [("c", "s1", "0")]
    same = cross_cpu.compare_csv(old / "results.csv", old / "results.csv")
    assert not same and same.entrants == {}


def test_compare_reports_a_finite_relative_change(tmp_path: Path) -> None:
    old = _write(tmp_path / "old", "a,s1,0,-2.5,1.0,0.9\n")
    new = _write(tmp_path / "new", "a,s1,0,-2.5,1.25,0.9\n")
    assert cross_cpu.compare_csv(old / "results.csv", new / "results.csv").entrants == {"a": [1, 1, 0.25]}


def test_other_files_by_bytes_but_not_the_pictures(tmp_path: Path) -> None:
    old = _write(tmp_path / "old", "", results_json="{}", LEADERBOARD_md="x", plot_png="a", only_md="y")
    new = _write(tmp_path / "new", "", results_json="{}", LEADERBOARD_md="z", plot_png="b")
    assert cross_cpu.differing_files(old, new) == ["LEADERBOARD.md", "only.md"]
    lines = cross_cpu.report("flipper", "avx_no_fma", 3.2, cross_cpu.Moved(), ["only.md"])
    assert lines == [
        "avx_no_fma flipper (3 s): moved (results_flipper_flapping/)",
        "  other files that differ: only.md",
    ]


def test_an_emulation_clears_the_hosts_cpu_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.cpu.hwcaps=-AVX2")
    monkeypatch.setenv("UBVMS_GYM_PORTABLE", "1")
    env = cross_cpu.cpu_environment("avx2_fma", "/tmp/cache")
    assert "GLIBC_TUNABLES" not in env and "UBVMS_GYM_PORTABLE" not in env
    assert env["OPENBLAS_CORETYPE"] == "Haswell" and env["NUMBA_CACHE_DIR"] == "/tmp/cache"
    assert env["PATH"] == os.environ["PATH"]


def test_a_board_run_against_the_committed_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The whole path with the host's own build (no emulation, its numba cache): one episode of the
    scenario's best classical entrant (the relative scores' reference) and of ``pid`` repeats every
    committed value, and every other committed episode is missing, so exit 1."""
    args = ("--entrants", "dobc_mpc_sst", "pid", "--scenarios", "test_gm_current", "--seeds", "1")
    monkeypatch.setitem(cross_cpu.BOARDS, "tiny", (args, "results"))
    monkeypatch.setattr(cross_cpu, "cpu_environment", lambda cpu, cache: dict(os.environ))
    assert cross_cpu.main(["--cpu", "generic", "--boards", "tiny", "--keep", str(tmp_path / "runs")]) == 1
    out = capsys.readouterr().out
    assert "generic tiny (" in out and "moved (results/)" in out
    assert "  episodes only committed: " in out and "only in this run" not in out
    assert "  pid:" not in out and "  dobc_mpc_sst:" not in out  # value for value the committed episodes
    assert (tmp_path / "runs" / "generic" / "tiny" / "results.csv").is_file()


def test_keep_must_be_a_new_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "x").write_text("")
    for keep, why in ((tmp_path, "not empty"), (tmp_path / "x", "not a folder")):
        with pytest.raises(SystemExit) as exc:
            cross_cpu.main(["--keep", str(keep)])
        assert exc.value.code == 2 and f"--keep {keep}: {why}; give a new folder" in capsys.readouterr().err


def test_a_failing_run_exits_2_with_its_error_and_a_relative_keep_is_the_callers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen = []

    def failing(cmd: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
        seen.append(Path(cmd[cmd.index("--out") + 1]))
        return subprocess.CompletedProcess(cmd, 1, "", "Traceback ...\nValueError: broken board")

    monkeypatch.setattr(cross_cpu.subprocess, "run", failing)
    monkeypatch.chdir(tmp_path)
    assert cross_cpu.main(["--cpu", "generic", "--boards", "track", "--keep", "runs"]) == 2
    assert "generic track: leaderboard.py failed" in capsys.readouterr().out
    assert seen == [tmp_path / "runs" / "generic" / "track"]  # absolute, in the caller's folder
