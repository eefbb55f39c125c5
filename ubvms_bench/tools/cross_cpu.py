"""The Makefile's leaderboard commands as on other CPUs, against the committed result files.

    ubvms-cross-cpu [--cpu avx2_fma avx_no_fma] [--boards default flipper track intervention] [--keep DIR]

The committed result files must be the same on any CPU (docs/leaderboard.md, "Rounding: the same
files on any CPU"). This CPU stands in for another through the variables its libraries read at
start-up (``CPUS``: numba's target, OpenBLAS's kernel, NumPy's SIMD loops, glibc's math routines),
in a fresh interpreter with an empty numba cache per CPU. Each board's command (``BOARDS``, the
Makefile's ``leaderboard`` recipe) runs so into a scratch folder; its ``results.csv`` is compared
with the committed one value by value and its other files byte for byte (not the PNGs, which the
installed matplotlib draws). Prints what moved per board and entrant; exits 1 if anything did, 2 if
a command failed. About 1-3 minutes per board and CPU on a 2-core machine, plus numba's compile
per CPU; nothing tracked is written.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ubvms_bench import ROOT

#: Other x86-64 CPUs, emulated on this one: the environment of a subprocess that runs as it would
#: there, every layer that picks code by CPU. numba's code generator
#: (``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``), glibc's libm (``GLIBC_TUNABLES``: its FMA routines
#: of sin, cos, exp, log, atan2 give other last bits than its SSE2 ones), NumPy's SIMD loops
#: (``NPY_DISABLE_CPU_FEATURES``) and OpenBLAS's kernels (``OPENBLAS_CORETYPE``). A feature
#: the host lacks cannot be emulated, only one it has switched off.
CPUS: dict[str, dict[str, str]] = {
    # The golden file's build: the same numba code on every x86-64 CPU.
    "generic": {"NUMBA_CPU_NAME": "generic", "NUMBA_CPU_FEATURES": "", "NUMBA_DISABLE_INTEL_SVML": "1"},
    # AVX2 and FMA, no AVX-512 (Haswell and later, Zen 1-3).
    "avx2_fma": {"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": "", "OPENBLAS_CORETYPE": "Haswell",
                 "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"},
    # AVX without FMA (Sandy Bridge, 2011): glibc's SSE2 math routines, NumPy's baseline loops.
    "avx_no_fma": {"NUMBA_CPU_NAME": "sandybridge", "NUMBA_CPU_FEATURES": "", "OPENBLAS_CORETYPE": "Sandybridge",
                   "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
                   "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-FMA4,-AVX512F"},
}  # fmt: skip
#: The variables ``CPUS`` may set, cleared from an emulation's environment before it sets its own.
CPU_VARS = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES",
            "NUMBA_DISABLE_INTEL_SVML", "UBVMS_GYM_PORTABLE")  # fmt: skip
#: board -> (``leaderboard.py``'s arguments in the Makefile's ``leaderboard`` recipe, its committed folder).
BOARDS: dict[str, tuple[tuple[str, ...], str]] = {
    "default": (("--suite", "test", "--seeds", "10"), "results"),
    "flipper": (
        ("--action-mode", "flipper", "--thrust-model", "flapping", "--suite", "test", "--seeds", "10"),
        "results_flipper_flapping",
    ),
    "track": (("--task", "track", "--seeds", "10"), "results_track"),
    "intervention": (("--task", "intervention", "--seeds", "10"), "results_intervention"),
}
#: The columns that name an episode in ``results.csv``.
KEY = ("entrant", "scenario", "seed")


def cpu_environment(cpu: str | dict[str, str], cache_dir: str) -> dict[str, str]:
    """This process's environment as on CPU ``cpu`` (a ``CPUS`` name or its variables), numba's
    cache in ``cache_dir`` (numba reads both at import)."""
    env = {k: v for k, v in os.environ.items() if k not in CPU_VARS}
    return {**env, **(CPUS[cpu] if isinstance(cpu, str) else cpu), "NUMBA_CACHE_DIR": cache_dir}


@dataclass
class Moved:
    """What differs between two ``results.csv``: per entrant ``[values, episodes, worst relative change]``
    (a NaN against a number counts as a relative change of inf), and the episodes only one file has."""

    entrants: dict[str, list[float]] = field(default_factory=dict)
    only_committed: list[tuple[str, ...]] = field(default_factory=list)
    only_new: list[tuple[str, ...]] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.entrants or self.only_committed or self.only_new)


def _rows(path: Path) -> tuple[list[str], dict[tuple[str, ...], dict[str, str]]]:
    """``results.csv``'s value columns and its rows by episode (the values as written: shortest reprs)."""
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        columns = [c for c in reader.fieldnames or () if c not in KEY]
        return columns, {tuple(row[k] for k in KEY): row for row in reader}


def _relative(a: str | None, b: str | None) -> float:
    """``|a - b| / |a|`` of two written values (inf if one is missing, not a number, not finite, or ``a`` is 0)."""
    try:
        x, y = float(a), float(b)  # type: ignore[arg-type]  # None: a short row, inf below
    except (TypeError, ValueError):
        return float("inf")
    if x == 0.0 or not (abs(x) < float("inf") and abs(y) < float("inf")):
        return float("inf")
    return abs(x - y) / abs(x)


def compare_csv(committed: Path, new: Path) -> Moved:
    """The episodes and values that differ between two leaderboard ``results.csv`` files, as written."""
    columns, old = _rows(committed)
    new_columns, now = _rows(new)
    columns += [c for c in new_columns if c not in columns]  # a column only one file has differs in every row
    moved = Moved(only_committed=sorted(old.keys() - now.keys()), only_new=sorted(now.keys() - old.keys()))
    for key in sorted(old.keys() & now.keys()):
        diff = [c for c in columns if old[key].get(c) != now[key].get(c)]
        if diff:
            entry = moved.entrants.setdefault(key[0], [0, 0, 0.0])
            entry[0] += len(diff)
            entry[1] += 1
            entry[2] = max(entry[2], *(_relative(old[key].get(c), now[key].get(c)) for c in diff))
    return moved


def differing_files(committed: Path, new: Path) -> list[str]:
    """Names of the files besides ``results.csv`` and the PNGs whose bytes differ, or that one folder lacks."""
    names = {p.name for d in (committed, new) for p in d.iterdir() if p.is_file()}
    out = []
    for name in sorted(names - {"results.csv"}):
        if name.endswith(".png"):
            continue
        a, b = committed / name, new / name
        if not (a.is_file() and b.is_file() and a.read_bytes() == b.read_bytes()):
            out.append(name)
    return out


def run_board(board: str, cpu: str, cache: str, out: Path) -> tuple[float, str]:
    """``leaderboard.py`` for ``board`` as on ``cpu`` into ``out``: (seconds, stderr's tail if it failed, else "")."""
    args, _ = BOARDS[board]
    cmd = [sys.executable, "-m", "ubvms_bench.leaderboard", *args, "--out", str(out), "--no-progress"]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=cpu_environment(cpu, cache), capture_output=True, text=True)
    failed = proc.returncode != 0 or not (out / "results.csv").is_file()
    return time.monotonic() - start, ("\n".join(proc.stderr.strip().splitlines()[-5:]) or "no output") if failed else ""


def report(board: str, cpu: str, seconds: float, moved: Moved, files: list[str]) -> list[str]:
    """The lines printed for one board and CPU."""
    head = f"{cpu} {board} ({seconds:.0f} s): "
    if not moved and not files:
        return [head + "every value and file as committed"]
    lines = [head + f"moved ({BOARDS[board][1]}/)"]
    for name, (values, episodes, worst) in sorted(moved.entrants.items()):
        lines.append(f"  {name}: {values:.0f} values in {episodes:.0f} episodes, worst relative change {worst:.2g}")
    for label, keys in (("only committed", moved.only_committed), ("only in this run", moved.only_new)):
        if keys:
            lines.append(f"  episodes {label}: {len(keys)}, e.g. {','.join(keys[0])}")
    if files:
        lines.append(f"  other files that differ: {', '.join(files)}")
    return lines


def check(cpus: Sequence[str], boards: Sequence[str], keep: Path | None) -> int:
    """Run every board as on every CPU and print what moved; 0 if nothing did, 1 if something did, 2 if a run failed."""
    status = 0
    with tempfile.TemporaryDirectory(prefix="ubvms-cross-cpu-") as tmp:
        base = keep.resolve() if keep else Path(tmp)  # absolute: the runs' working folder is ROOT
        for cpu in cpus:
            cache = str(Path(tmp) / f"numba_{cpu}")  # empty: numba compiles for this CPU once
            for board in boards:
                out = base / cpu / board
                out.parent.mkdir(parents=True, exist_ok=True)
                print(f"{cpu} {board}: running ...", file=sys.stderr, flush=True)
                seconds, failure = run_board(board, cpu, cache, out)
                if failure:
                    print(f"{cpu} {board}: leaderboard.py failed ({seconds:.0f} s):\n{failure}", flush=True)
                    status = 2
                    continue
                committed = ROOT / BOARDS[board][1]
                moved = compare_csv(committed / "results.csv", out / "results.csv")
                files = differing_files(committed, out)
                print("\n".join(report(board, cpu, seconds, moved, files)), flush=True)
                status = max(status, int(bool(moved or files)))
    return status


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ubvms-cross-cpu", description=__doc__.split("\n\n")[0])
    p.add_argument("--cpu", nargs="+", choices=sorted(CPUS), default=["avx2_fma", "avx_no_fma"], help="CPUs to emulate")
    p.add_argument("--boards", nargs="+", choices=list(BOARDS), default=list(BOARDS), help="leaderboards to run")
    p.add_argument(
        "--keep",
        type=Path,
        default=None,
        help="write the runs to KEEP/CPU/BOARD and keep them (default: a temp folder)",
    )
    args = p.parse_args(argv)
    if args.keep is not None and args.keep.exists() and (not args.keep.is_dir() or any(args.keep.iterdir())):
        p.error(f"--keep {args.keep}: {'not empty' if args.keep.is_dir() else 'not a folder'}; give a new folder")
    missing = [BOARDS[b][1] for b in args.boards if not (ROOT / BOARDS[b][1] / "results.csv").is_file()]
    if missing:
        p.error(f"no committed results.csv in {', '.join(missing)} under {ROOT}: run this in a checkout")
    return check(args.cpu, args.boards, args.keep)


if __name__ == "__main__":
    raise SystemExit(main())
