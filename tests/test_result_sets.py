"""A result set is one commit: the leaderboard, the reproduction and the figure script
swap a complete set in with one rename, videos are written atomically, and a bad ``--out`` fails
before any scoring with exit 2."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_checks import exit_2

import ubvms_gym.io as uio

ROOT = Path(__file__).resolve().parents[1]


def _snapshot(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _reject(name: str) -> None:
    raise ValueError(f"not strict JSON: {name}")


# Runs in a subprocess: an earlier set A in OUT, a reference run of set B in REF, then once per kill
# point a forked child runs MAIN(B into OUT) and SIGKILLs itself after that file (ubvms_gym.io's test
# hook); the parent records what OUT shows, then puts set A back. Scoring is cached (done once).
_DRIVER = textwrap.dedent(
    """
    import json, os, shutil, sys, hashlib
    from pathlib import Path
    sys.path.insert(0, {root!r})
    import matplotlib
    matplotlib.use("Agg")
    import ubvms_gym.io as uio
    {setup}
    out, ref, saved = Path({out!r}), Path({ref!r}), Path({out!r} + "-A")
    def snap(folder):
        return {{p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}}
    main(argv_a + ["--out", str(out)])
    shutil.copytree(out, saved)
    main(argv_b + ["--out", str(ref)])
    report = {{"A": snap(out), "B": snap(ref), "kills": {{}}}}
    for point in sorted(p.name for p in ref.iterdir()) + [uio.SWAP]:
        pid = os.fork()
        if pid == 0:
            os.environ[uio.KILL_AFTER_ENV] = point
            try:
                main(argv_b + ["--out", str(out)])
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        leftovers = sorted(p.name for p in out.parent.iterdir() if p.name.startswith("." + out.name + ".new-"))
        report["kills"][point] = {{"signal": os.WTERMSIG(status) if os.WIFSIGNALED(status) else None,
                                   "visible": snap(out), "leftovers": leftovers}}
        shutil.rmtree(out)
        shutil.copytree(saved, out)
    main(argv_b + ["--out", str(out)])
    report["after"] = snap(out)
    report["beside"] = sorted(p.name for p in out.parent.iterdir())
    print(json.dumps(report))
    """
)


def _kill_at_every_boundary(tmp_path: Path, setup: str) -> dict[str, Any]:
    script = _DRIVER.format(root=str(ROOT), setup=setup, out=str(tmp_path / "out"), ref=str(tmp_path / "ref"))
    res = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def _assert_one_complete_set_at_every_kill(report: dict[str, Any], stale: str) -> None:
    a, b = report["A"], report["B"]
    assert stale in a and stale not in b and a != b
    points = list(report["kills"])
    assert points == [*sorted(b), uio.SWAP]
    for point, seen in report["kills"].items():
        assert seen["signal"] == signal.SIGKILL, f"the run was not killed after {point}"
        # before the swap the old set A is visible whole, after it the new set B whole: never a mix
        assert seen["visible"] == (b if point == uio.SWAP else a), point
        if point != uio.SWAP:
            assert len(seen["leftovers"]) == 1, point  # the killed run's staging folder, beside out
    assert report["after"] == b  # a complete run: exactly set B, the stale file of A gone
    assert report["beside"] == ["out", "out-A", "ref"]  # the killed runs' staging folders removed


@pytest.mark.slow
def test_leaderboard_killed_at_every_file_boundary_shows_one_complete_set_and_no_stale_file(tmp_path: Path) -> None:
    setup = textwrap.dedent(
        """
        from ubvms_bench import leaderboard
        _score, _cache = leaderboard.score, {}
        def score(entrants, scen, seeds, progress=True):
            key = (tuple(e.name for e in entrants), tuple(scen), tuple(seeds))
            if key not in _cache:
                _cache[key] = _score(entrants, scen, seeds, progress)
            return _cache[key]
        leaderboard.score = score
        main = leaderboard.main
        argv_a = ["--scenarios", "paper_s2", "--seeds", "1", "--entrants", "zero", "pid", "--no-progress"]
        argv_b = ["--scenarios", "paper_s1", "--seeds", "2", "--entrants", "zero", "pid", "--no-progress"]
        """
    )
    report = _kill_at_every_boundary(tmp_path, setup)
    assert {"LEADERBOARD.md", "results.csv", "results.json", "bar_return.png"} <= set(report["B"])
    _assert_one_complete_set_at_every_kill(report, stale="trajectories_paper_s2.png")
    json.loads((tmp_path / "out" / "results.json").read_text(), parse_constant=_reject)


@pytest.mark.slow
def test_reproduction_killed_at_every_file_boundary_shows_one_complete_set_and_no_stale_file(tmp_path: Path) -> None:
    setup = textwrap.dedent(
        """
        from baselines import reproduce
        _run, _cache = reproduce.run_episode, {}
        def run_episode(scenario, controller, action_mode, seed=0, **gains):
            key = (scenario, controller, action_mode, seed, tuple(sorted(gains.items())))
            if key not in _cache:
                _cache[key] = _run(scenario, controller, action_mode, seed, **gains)
            return _cache[key]
        reproduce.run_episode = run_episode
        def main(argv):
            reproduce.main(argv)
            if "boundary_layer=0.05" in argv:  # set A also holds a figure an older version wrote
                Path(argv[-1], "fig9_old.png").write_bytes(b"old figure")
        argv_a = ["--quiet", "--gain", "boundary_layer=0.05"]
        argv_b = ["--quiet"]
        """
    )
    report = _kill_at_every_boundary(tmp_path, setup)
    assert {"claims.json", "claims.md", "fig3_s1_dobc_vs_antsmc.png", "fig8_s2_observer.png"} <= set(report["B"])
    _assert_one_complete_set_at_every_kill(report, stale="fig9_old.png")
    json.loads((tmp_path / "out" / "claims.json").read_text(), parse_constant=_reject)


def _full_disk_at(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Writing a file whose name holds ``name`` writes half of it, then fails with ENOSPC."""
    import errno

    real_bytes = Path.write_bytes

    def write_bytes(self: Path, data: bytes) -> int:
        if name in self.name:
            real_bytes(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real_bytes(self, data)

    def write_text(self: Path, data: str, *args: Any, **kwargs: Any) -> int:
        return write_bytes(self, data.encode())

    monkeypatch.setattr(Path, "write_bytes", write_bytes)
    monkeypatch.setattr(Path, "write_text", write_text)


@pytest.mark.slow
def test_a_full_disk_mid_set_leaves_the_previous_set_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from baselines import reproduce
    from ubvms_bench import leaderboard

    monkeypatch.setattr(
        leaderboard, "baseline_entrants", lambda task=None: [leaderboard.Entrant("zero_a", _ZeroPolicy)]
    )
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: [])
    episodes: dict[tuple, Any] = {}
    real_run = reproduce.run_episode

    def cached(scenario: str, controller: str, action_mode: str, seed: int = 0, **gains: Any) -> Any:
        key = (scenario, controller, action_mode, seed)
        return (
            episodes[key]
            if key in episodes
            else episodes.setdefault(key, real_run(scenario, controller, action_mode, seed))
        )

    monkeypatch.setattr(reproduce, "run_episode", cached)
    lb, rp = tmp_path / "lb", tmp_path / "rp"
    assert leaderboard.main(["--scenarios", "paper_s2", "--seeds", "1", "--out", str(lb), "--no-progress"]) == 0
    assert reproduce.main(["--out", str(rp), "--quiet", "--gain", "boundary_layer=0.05"]) == 0
    before = {lb: _snapshot(lb), rp: _snapshot(rp)}
    with monkeypatch.context() as m:
        # Each exits 2 naming the file under --out (not the staging folder) and saying the write failed.
        _full_disk_at(m, "results.json")
        err = exit_2(leaderboard.main, ["--scenarios", "paper_s1", "--seeds", "2", "--out", str(lb), "--no-progress"], capsys)  # fmt: skip
        assert err == (
            f"leaderboard.py: error: {lb / 'results.json'}: write failed: No space left on device (the disk is full); "
            f"{lb} keeps its previous set\n"
        )
        _full_disk_at(m, "claims.json")
        err = exit_2(reproduce.main, ["--out", str(rp), "--quiet"], capsys)
        assert f"error: {rp / 'claims.json'}: write failed: No space left on device (the disk is full)" in err
    assert {lb: _snapshot(lb), rp: _snapshot(rp)} == before  # md and csv of the failed run not visible
    json.loads((rp / "claims.json").read_text(), parse_constant=_reject)  # whole, not truncated
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lb", "rp"]  # no staging folder left


# ----------------------------------------------------------------------------------------------
# --out checked before scoring; user files; duplicate entrants; strict JSON


class _ZeroPolicy:
    def __init__(self, venv: Any) -> None:
        self.shape = (venv.num_envs, venv.config.action_dim)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return np.zeros(self.shape, dtype=np.float32), state


def _never(*args: Any, **kwargs: Any) -> None:
    raise AssertionError("scoring started although --out is unusable")


def _exit_code(main: Any, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        main(argv)
    return int(info.value.code), capsys.readouterr().err


def test_out_that_is_a_file_or_holds_a_users_file_fails_before_scoring_with_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from baselines import reproduce
    from ubvms_bench import leaderboard

    monkeypatch.setattr(leaderboard, "score", _never)
    monkeypatch.setattr(reproduce, "run_episode", _never)
    a_file = tmp_path / "results.txt"
    a_file.write_text("mine")
    for main, extra in ((leaderboard.main, ["--entrants", "zero"]), (reproduce.main, ["--quiet"])):
        code, err = _exit_code(main, [*extra, "--out", str(a_file)], capsys)
        assert code == 2 and f"--out {a_file}: is a file, not a folder" in err
        code, err = _exit_code(main, [*extra, "--out", str(a_file / "sub")], capsys)
        assert code == 2 and f"--out {a_file / 'sub'}: not writable" in err
    assert a_file.read_text() == "mine"
    # a folder with a file neither writer makes is refused (a new set would replace it), and kept
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    for main, extra in ((leaderboard.main, ["--entrants", "zero"]), (reproduce.main, ["--quiet"])):
        code, err = _exit_code(main, [*extra, "--out", str(mine)], capsys)
        assert code == 2 and f"--out {mine}: holds ['notes.txt'], which this command does not write" in err
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    with pytest.raises(ValueError, match=r"holds \['notes.txt'\]"):
        reproduce.reproduce(mine, verbose=False)


def _read_only(folder: Path, on: bool) -> None:
    """Make ``folder`` read-only: immutable for root (who writes anywhere else), mode 0o555 otherwise."""
    if os.geteuid() != 0:
        os.chmod(folder, 0o555 if on else 0o755)
        return
    if shutil.which("chattr") is None:
        pytest.skip("root without chattr: no way to make a read-only folder")
    res = subprocess.run(["chattr", "+i" if on else "-i", str(folder)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"chattr failed: {res.stderr}")


@pytest.mark.slow
def test_read_only_out_fails_at_once_with_exit_2_for_the_leaderboard_and_the_reproduction(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    (ro / "results").mkdir(parents=True)
    made: list[Path] = []
    try:
        for folder in (ro / "results", ro):
            _read_only(folder, True)
            made.append(folder)
        for cmd in (
            [sys.executable, "leaderboard.py", "--entrants", "zero", "--no-progress"],
            [sys.executable, "-m", "baselines.reproduce", "--quiet"],
        ):
            for out in (ro / "results", ro / "new"):
                res = subprocess.run([*cmd, "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
                assert res.returncode == 2, res.stderr[-2000:]
                assert re.search(
                    rf"--out {re.escape(str(out))}: not writable \((Permission denied|Operation not permitted)\)",
                    res.stderr,
                )
                assert "Traceback" not in res.stderr
    finally:
        for folder in made:
            _read_only(folder, False)
    assert sorted(p.name for p in ro.rglob("*")) == ["results"]  # nothing written


def test_duplicate_entrant_names_raise_as_select_says(capsys: pytest.CaptureFixture[str]) -> None:
    from ubvms_bench import leaderboard

    with pytest.raises(ValueError, match=r"entrant\(s\) \['pid'\] named more than once"):
        leaderboard.select(leaderboard.baseline_entrants(), ["pid", "zero", "pid"])
    code, err = _exit_code(leaderboard.main, ["--entrants", "pid", "pid", "--out", "unused"], capsys)
    assert code == 2 and "['pid'] named more than once" in err
    assert [e.name for e in leaderboard.select(leaderboard.baseline_entrants(), ["pid", "zero"])] == ["pid", "zero"]


def test_results_json_is_strict_json_with_null_for_non_finite_values(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from ubvms_bench import leaderboard

    entrants = [leaderboard.Entrant("zero_a", _ZeroPolicy, {"action_mode": "wrench"})]
    monkeypatch.setattr(leaderboard, "baseline_entrants", lambda task=None: entrants)
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: [])
    out = tmp_path / "lb"
    assert leaderboard.main(["--scenarios", "paper_s1", "--seeds", "2", "--out", str(out), "--no-progress"]) == 0
    text = (out / "results.json").read_text()
    data = json.loads(text, parse_constant=_reject)
    # doing nothing never recovers: the recovery time is non-finite in every episode, written as null
    assert [row["recovery"] for row in data["episodes"]] == [None, None]
    assert data["aggregate"]["zero_a"]["recovery"] == {"mean": None, "std": 0.0, "n": 0, "n_total": 2}
    assert uio.strict_json({"a": [float("nan"), float("inf"), -float("inf"), 1.5]}) == '{"a": [null, null, null, 1.5]}'


# ----------------------------------------------------------------------------------------------
# Videos

_KILLED_VIDEO = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    import imageio_ffmpeg
    sys.path.insert(0, {root!r})
    from ubvms_gym.viz.render import save_video
    real = imageio_ffmpeg.write_frames
    def write_frames(*args, **kwargs):
        gen = real(*args, **kwargs)
        class Killing:
            sent = 0
            def send(self, value):
                gen.send(value)
                if value is not None:
                    self.sent += 1
                    if self.sent == 2:  # two frames in the file: killed like a --video run
                        os.kill(os.getpid(), signal.SIGKILL)
            def close(self):
                gen.close()
        return Killing()
    imageio_ffmpeg.write_frames = write_frames
    frames = [np.full((48, 64, 3), 40 * i, dtype=np.uint8) for i in range(6)]
    save_video(frames, {path!r}, fps=20)
    """
)


@pytest.mark.slow
def test_a_video_killed_mid_write_leaves_no_file_under_its_name_and_an_old_one_intact(tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    from ubvms_gym.viz.render import save_video

    for path, old in ((tmp_path / "video_pid.mp4", None), (tmp_path / "kept.mp4", True)):
        if old:
            save_video([np.zeros((48, 64, 3), np.uint8)] * 3, path, fps=20)
            before = path.read_bytes()
        script = _KILLED_VIDEO.format(root=str(ROOT), path=str(path))
        res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
        assert res.returncode == -signal.SIGKILL, res.stderr[-2000:]
        if old:
            assert path.read_bytes() == before
        else:
            assert not path.exists()
    # only the killed runs' temporary files remain, hidden, never under a final name
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["kept.mp4"]
    full = save_video([np.zeros((48, 64, 3), np.uint8)] * 4, tmp_path / "v", fps=20)
    assert full == tmp_path / "v.mp4" and full.stat().st_size > 0


# ----------------------------------------------------------------------------------------------
# The runner's batch-size independence


@pytest.mark.slow
def test_leaderboard_rows_of_a_learned_entrant_do_not_depend_on_the_number_of_seeds() -> None:
    pytest.importorskip("stable_baselines3")
    from ubvms_bench import leaderboard

    pretrained = ROOT / "agents" / "pretrained"
    entrants = [e for e in leaderboard.agent_entrants(pretrained) if e.name == "sac__s0"]
    entrants += leaderboard.baseline_entrants(["dobc_antsmc"])
    assert [e.name for e in entrants] == ["sac__s0", "dobc_antsmc"]
    three, _ = leaderboard.score(entrants, ["paper_s1"], [0, 1, 2], progress=False)
    ten, _ = leaderboard.score(entrants, ["paper_s1"], list(range(10)), progress=False)
    by_key = {(r["entrant"], r["seed"]): r for r in ten}
    for row in three:  # bit for bit, every metric (NaN where both are NaN)
        np.testing.assert_array_equal(list(row.values())[3:], list(by_key[row["entrant"], row["seed"]].values())[3:])


# ----------------------------------------------------------------------------------------------
# The figure script


def test_figure_script_writes_its_two_figures_as_one_set(tmp_path: Path) -> None:
    import importlib

    import matplotlib

    matplotlib.use("Agg")
    make_figures = importlib.import_module("ubvms_bench.tools.make_figures")
    out = tmp_path / "fig"
    out.mkdir()
    (out / "frame.png").write_bytes(b"old")
    make_figures.main(["--policy", "pd", "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["frame.png", "trajectory.png"]
    assert (out / "frame.png").read_bytes()[:4] == b"\x89PNG" and sorted(tmp_path.iterdir()) == [out]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit):
        make_figures.main(["--policy", "pd", "--out", str(out)])


# ----------------------------------------------------------------------------------------------
# The helper itself


def test_result_set_swaps_whole_sets_keeps_the_old_one_on_failure_and_cleans_killed_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    owned = ("a.txt", "b_*.txt")
    out = tmp_path / "out"
    with uio.result_set(out, owned) as stage:
        assert stage.parent == tmp_path and stage.name.startswith(f".out.new-{os.getpid()}-")
        (stage / "a.txt").write_text("1")
        (stage / "b_old.txt").write_text("1")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b_old.txt"]
    (out / ".a.txt.x1y2.txt").write_text("a killed atomic write of the old code")  # tolerated, then gone
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / f".out.new-{dead.stdout.strip()}-abc").mkdir()  # a killed run's staging folder
    (tmp_path / f".out.new-{os.getpid()}-live").mkdir()  # a running one's: kept
    with pytest.raises(OSError, match="disk full"), uio.result_set(out, owned) as stage:
        (stage / "a.txt").write_text("2")
        raise OSError("disk full")
    assert (out / "a.txt").read_text() == "1" and (out / "b_old.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".out.new-{os.getpid()}-live", "out"]
    monkeypatch.setattr(uio, "_exchange", lambda a, b: False)  # a filesystem without RENAME_EXCHANGE
    link = tmp_path / "link"
    link.symlink_to(out)
    with uio.result_set(link, owned) as stage:
        (stage / "a.txt").write_text("3")
    assert link.is_symlink() and sorted(p.name for p in out.iterdir()) == ["a.txt"]  # b_old.txt: stale, gone
    assert (out / "a.txt").read_text() == "3"
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".out.new-{os.getpid()}-live", "link", "out"]
