"""The first step in a fresh process, per task: with an empty numba cache (the one-off compile of a
fresh install) and with a warm one.

    python benchmarks/cold_start.py [--repeats 3] [--json docs/cold_start.json] [--against TREE]

Each probe is a fresh interpreter that imports gymnasium and ubvms_gym, makes the env, resets and
steps it once, and prints its wall-clock seconds from the start of the imports and its CPU seconds.
*Cold*: ``NUMBA_CACHE_DIR`` is a new empty folder; *warm*: the same folder again, after the cold
probe filled it. Rows: the single env of each task (``gym.make``), and the station's vector env
(64 envs, ``threads=True``: the float32 serial build, then 20 steps, within which the adaptive build
compiles its threaded one). Medians of ``--repeats`` probes; CPU seconds are the steadier number on
a busy machine (a shared core stretches the wall time, not the work). ``--against TREE`` runs the same
probes with another checkout's package in alternation, and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

from ubvms_bench.cold_start_report import Row, markdown  # the report side (rows, targets, markdown)

ROOT = Path(__file__).resolve().parents[1]

_PROBE = """
import resource, sys, time
t0 = time.perf_counter()
import gymnasium as gym
import ubvms_gym
env_id, vector = sys.argv[1], sys.argv[2] == "1"
if vector:
    env = gym.make_vec(env_id, num_envs=64, vectorization_mode="vector_entry_point", threads=True)
else:
    env = gym.make(env_id)
env.reset(seed=0)
env.action_space.seed(0)
for _ in range(20 if vector else 1):
    env.step(env.action_space.sample())
ru = resource.getrusage(resource.RUSAGE_SELF)
print(time.perf_counter() - t0, ru.ru_utime + ru.ru_stime)
"""

#: (row key, label, env id, vector)
PROBES = (
    ("station", "UBVMS-Station-v0, gym.make + reset + step", "UBVMS-Station-v0", False),
    ("track", "UBVMS-Track-v0, gym.make + reset + step", "UBVMS-Track-v0", False),
    ("intervention", "UBVMS-Intervention-v0, gym.make + reset + step", "UBVMS-Intervention-v0", False),
    ("station_vector", "UBVMS-Station-v0 vector env (64 envs, threads) + 20 steps", "UBVMS-Station-v0", True),
)


def probe(tree: Path, env_id: str, vector: bool, cache: str) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh interpreter importing ``tree``'s package with the numba cache ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(tree), "UBVMS_GYM_QUIET": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, env_id, "1" if vector else "0"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=tree,
    )
    wall, cpu = (float(x) for x in out.stdout.split()[-2:])
    return wall, cpu


def measure(trees: list[Path], repeats: int) -> dict[Path, list[Row]]:
    """Every probe of every tree, cold then warm, ``repeats`` times, the trees in alternation."""
    samples: dict[tuple[Path, str], dict[str, list[float]]] = {}
    for r in range(repeats):
        for key, _, env_id, vector in PROBES:
            for tree in trees if r % 2 == 0 else trees[::-1]:
                with tempfile.TemporaryDirectory() as cache:
                    s = samples.setdefault(
                        (tree, key), {"cold_wall": [], "cold_cpu": [], "warm_wall": [], "warm_cpu": []}
                    )
                    for kind in ("cold", "warm"):
                        wall, cpu = probe(tree, env_id, vector, cache)
                        s[f"{kind}_wall"].append(wall)
                        s[f"{kind}_cpu"].append(cpu)
                print(
                    f"  repeat {r + 1}/{repeats} {key} ({tree.name}): cold {s['cold_wall'][-1]:.1f} s, warm {s['warm_wall'][-1]:.2f} s",
                    flush=True,
                )
    out: dict[Path, list[Row]] = {}
    for tree in trees:
        out[tree] = []
        for key, label, _, _ in PROBES:
            s = samples[(tree, key)]
            med = {k: statistics.median(v) for k, v in s.items()}
            out[tree].append(Row(key, label, med["cold_wall"], med["cold_cpu"], med["warm_wall"], med["warm_cpu"], s))
    return out


def machine() -> str:
    """CPU model, cores, Python and numba versions, load average (``throughput.machine_info``)."""
    from throughput import machine_info

    m = machine_info()
    load = ", ".join(f"{x:.2f}" for x in m["load_average"] or ())
    return f"{m['cpu_model']}, {m['cpu_count']} cores, Python {m['python']}, numba {m['numba']}; load average at the end {load}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="fresh processes per probe and cache state")
    parser.add_argument("--json", type=Path, help="write the rows, samples and Markdown here")
    parser.add_argument("--against", type=Path, help="another checkout to compare with, in alternation")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    trees = [ROOT] + ([args.against.resolve()] if args.against else [])
    results = measure(trees, args.repeats)
    info = machine()  # once: the markdown's machine line is the one stored beside it
    text = markdown(results[ROOT], args.repeats, info)
    print(text)
    if args.against:
        print(f"\nthis {ROOT} over other {args.against} (medians):")
        for mine, other in zip(results[ROOT], results[trees[1]]):
            print(f"{mine.key:15s} cold wall {mine.cold_wall / other.cold_wall:.3f}  cold CPU {mine.cold_cpu / other.cold_cpu:.3f}  "
                  f"warm wall {mine.warm_wall / other.warm_wall:.3f}")  # fmt: skip
    if args.json:
        from ubvms_gym.io import atomic_write

        data = {
            "machine": info,
            "repeats": args.repeats,
            "rows": [asdict(r) for r in results[ROOT]],
            "markdown": text,
        }
        atomic_write(args.json, json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
