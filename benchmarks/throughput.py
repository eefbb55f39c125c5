"""Throughput of ``UBVMS-Station-v0`` against gymnasium's own envs, measured in one run.

    python benchmarks/throughput.py [--json PATH] [--quick] [--against TREE]

Rows (medians of several repeats, each reference measured in the same process, interleaved):

* how many cores the process gets right now (the speed-up of pure compute on all threads);
* single env through ``gym.make`` (default wrappers) vs ``Pendulum-v1``, steps/s;
* the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) at 1, 64,
  1024 and 4096 envs vs gymnasium's native ``CartPole-v1`` vector env at the same sizes, env-steps/s;
* the tracking vector env (``UBVMS-Track-v0``, default reference and look-ahead) at 4096 envs vs the
  station's at 4096 envs, env-steps/s;
* ``rgb_array`` frames/s of the station and the track env (a step and a frame each; the timing the
  renderer's tests used to assert, moved here);
* the intervention vector env (``UBVMS-Intervention-v0``, default reaches, payload half the time) at
  4096 envs vs the station's at 4096 envs, env-steps/s;
* the step kernel alone at 4096 envs in its serial, adaptive (the vector env's) and ``prange`` builds
  (diagnostic);
* (the first step in a fresh process, cold and warm cache, per task: ``benchmarks/cold_start.py``);
* hooks for rows owned elsewhere (``measure_dobc_decisions``, ``measure_leaderboard_run_time``),
  skipped with a note until filled in.

``--against TREE`` instead measures the single env and the 4096-env vector env (serial and threaded
builds) with this checkout's package and another's (``git worktree add --detach /tmp/base <commit>``)
in two alternating worker processes, and prints the ratios: a regression check on a shared machine.
``--other-env VAR=VALUE`` sets a variable in the other worker only: ``--against .
--other-env UBVMS_GYM_PORTABLE=1`` prices the bit-exact mode (docs/env.md, "Numerical contract").

Then the targets, each ``MET`` or ``short by X (ratio R)``. ``--json`` writes every number
(with the per-repeat samples) and the machine: CPU model, cores, load average, library versions.
Actions are drawn before timing, so the rows time the envs, not the action sampling. A busy
machine (load average above the core count) lowers every number; the table prints the load.

To add a row: write ``measure_x(opts) -> list[Row]`` and append it to ``MEASUREMENTS``; to add a
target, append to ``TARGETS`` (``ubvms_bench/throughput_report.py``, with ``Row`` and the markdown).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import ubvms_gym
from ubvms_bench.throughput_report import TARGETS, Row, Target, _fmt, render_markdown
from ubvms_gym.io import atomic_write

ENV_ID = "UBVMS-Station-v0"
VECTOR_SIZES = (1, 64, 1024, 4096)


@dataclass
class Options:
    """What a measurement may read: ``quick`` shortens every run."""

    quick: bool = False

    @property
    def repeats(self) -> int:
        return 3 if self.quick else 7

    @property
    def seconds(self) -> float:
        """Rough wall time of one timed repeat."""
        return 0.15 if self.quick else 0.4


# ----------------------------------------------------------------------------------------------
# Timing helpers.


def _rate(step: Callable[[], int], seconds: float) -> float:
    """Items per second of ``step`` (returns how many items it did), run for about ``seconds``."""
    done = 0
    t0 = time.perf_counter()
    while True:
        done += step()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return done / elapsed


def _interleaved(a: Callable[[], float], b: Callable[[], float], repeats: int) -> tuple[list[float], list[float]]:
    """Alternate two measurements so that drifts in machine load hit both alike."""
    xs, ys = [], []
    for _ in range(repeats):
        xs.append(a())
        ys.append(b())
    return xs, ys


def _single_env_stepper(env_id: str, n_actions: int = 1024, **kwargs: Any) -> Callable[[float], float]:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_actions)]
    k = 0

    def chunk() -> int:
        nonlocal k
        for _ in range(256):
            _, _, term, trunc, _ = env.step(actions[k % n_actions])
            k += 1
            if term or trunc:
                env.reset()
        return 256

    for _ in range(2):
        chunk()  # warm up (first call compiles / loads the kernel)
    return lambda seconds: _rate(chunk, seconds)


def _vector_env_stepper(env_id: str, n: int, **kwargs: Any) -> Callable[[float], float]:
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    n_actions = 8
    actions = [env.action_space.sample() for _ in range(n_actions)]
    k = 0
    steps_per_chunk = max(1, 4096 // n)

    def chunk() -> int:
        nonlocal k
        for _ in range(steps_per_chunk):
            env.step(actions[k % n_actions])
            k += 1
        return steps_per_chunk * n

    for _ in range(2):
        chunk()
    return lambda seconds: _rate(chunk, seconds)


# ----------------------------------------------------------------------------------------------
# Measurements.


def measure_single_env(opts: Options) -> list[Row]:
    ubvms = _single_env_stepper(ENV_ID)
    pendulum = _single_env_stepper("Pendulum-v1")
    xs, ys = _interleaved(lambda: ubvms(opts.seconds), lambda: pendulum(opts.seconds), opts.repeats)
    return [
        Row(
            key="single_env",
            label=f"single env, gym.make('{ENV_ID}')",
            value=statistics.median(xs),
            unit="steps/s",
            reference="Pendulum-v1",
            reference_value=statistics.median(ys),
            samples=xs,
            reference_samples=ys,
        )
    ]


def _vector_row(opts: Options, key: str, label: str, env_id: str, reference_id: str, n: int, **kwargs: Any) -> Row:
    """``env_id``'s vector env at ``n`` envs (its keywords ``kwargs``) against ``reference_id``'s,
    interleaved, env-steps/s."""
    mine = _vector_env_stepper(env_id, n, **kwargs)
    other = _vector_env_stepper(reference_id, n)
    xs, ys = _interleaved(lambda: mine(opts.seconds), lambda: other(opts.seconds), opts.repeats)
    return Row(
        key=key,
        label=label,
        value=statistics.median(xs),
        unit="env-steps/s",
        reference=f"{reference_id} vector, {n} envs",
        reference_value=statistics.median(ys),
        samples=xs,
        reference_samples=ys,
    )


def measure_vector_env(opts: Options) -> list[Row]:
    return [
        _vector_row(opts, f"vector_env_{n}", f"vector env, {n} envs", ENV_ID, "CartPole-v1", n) for n in VECTOR_SIZES
    ]


def measure_render(opts: Options) -> list[Row]:
    """``rgb_array`` frames/s (a step and a frame each) of the station and the track env."""
    rows = []
    for env_id, key in ((ENV_ID, "render_station"), ("UBVMS-Track-v0", "render_track")):
        env = gym.make(env_id, render_mode="rgb_array")
        env.reset(seed=0)
        env.render()
        action = env.action_space.sample()
        k = [0]

        def chunk(env: Any = env, action: Any = action, k: list[int] = k) -> int:
            _, _, term, trunc, _ = env.step(action)
            env.render()
            if term or trunc:
                env.reset()
            return 1

        xs = [_rate(chunk, opts.seconds) for _ in range(opts.repeats)]
        rows.append(Row(key=key, label=f"rgb_array step + frame, {env_id}", value=statistics.median(xs),
                        unit="frames/s", samples=xs))  # fmt: skip
        env.close()
    return rows


def measure_track_vector_env(opts: Options) -> list[Row]:
    """``UBVMS-Track-v0``'s vector env at 4096 envs (the default 2 m circle and look-ahead), against the
    station's measured alongside it (the reference's cost per env-step is the difference)."""
    label = "track vector env (UBVMS-Track-v0), 4096 envs"
    return [_vector_row(opts, "track_vector_env_4096", label, "UBVMS-Track-v0", ENV_ID, 4096)]


def measure_intervention_vector_env(opts: Options) -> list[Row]:
    """``UBVMS-Intervention-v0``'s vector env at 4096 envs (the default ``manipulator``: 4 reaches
    of 1-3 s with 0.5-3 s pauses; a 2 kg payload with probability 0.5), against the station's
    measured alongside it (the arm's cost per env-step is the difference)."""
    man = {"payload_probability": 0.5, "payload_mass": 2.0}
    label = "intervention vector env (UBVMS-Intervention-v0), 4096 envs"
    return [
        _vector_row(opts, "intervention_vector_env_4096", label, "UBVMS-Intervention-v0", ENV_ID, 4096, manipulator=man)
    ]


def measure_kernel_builds(opts: Options) -> list[Row]:
    """The step kernel alone (``Simulation.step``, default task, 4096 envs) in its three builds.

    Not a target: it shows how much of the vector env's time is the kernel, and whether threads pay
    off on this machine right now (the ``prange`` build's OpenMP threads spin, which costs a lot
    when the cores are busy with other work; the adaptive build, the vector env's, then runs the
    serial one).
    """
    from ubvms_gym.sim import Simulation, TaskConfig
    from ubvms_gym.sim import kernel as K

    n = 4096
    config = TaskConfig.build()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1.0, 1.0, (n, config.action_dim)) for _ in range(4)]
    steppers = {}
    builds = [("serial", "step_batch_serial"), ("adaptive", "step_batch_parallel"), ("prange", "step_batch_prange")]
    for name, attr in builds:
        kernel = getattr(K, attr, None)
        if kernel is None:  # an older kernel module
            continue
        sim = Simulation(config, n, max_steps=400, horizon=400, parallel=False)
        sim._kernel = kernel  # the build under test
        sim.rng[:] = np.arange(n, dtype=np.uint64)
        sim.reset()
        k = [0]

        def chunk(sim: Simulation = sim, k: list[int] = k) -> int:
            sim.step(actions[k[0] % 4], sim.term | sim.trunc)
            k[0] += 1
            return n

        chunk()
        steppers[name] = chunk
    samples: dict[str, list[float]] = {name: [] for name in steppers}
    for _ in range(opts.repeats):
        for name, chunk in steppers.items():
            samples[name].append(_rate(chunk, opts.seconds / 2))
    serial = statistics.median(samples["serial"])
    rows = []
    for name, xs in samples.items():
        rows.append(
            Row(
                key=f"kernel_{name}",
                label=f"kernel only, {name} build, {n} envs",
                value=statistics.median(xs),
                unit="env-steps/s",
                reference="serial build" if name != "serial" else "",
                reference_value=serial if name != "serial" else None,
                samples=xs,
            )
        )
    return rows


def measure_free_cores(opts: Options) -> list[Row]:
    """How many cores this process gets right now: the speed-up of a pure compute loop on all of
    numba's threads (GIL released) over one thread. Not a target; read the thread rows with it
    (about 1.9 on an idle 2-core machine, about 1 when another process keeps a core busy)."""
    import threading

    from numba import get_num_threads, njit

    @njit(nogil=True, cache=False)
    def spin(x: np.ndarray, reps: int) -> float:
        s = 0.0
        for r in range(reps):
            for i in range(x.shape[0]):
                s += np.sqrt(x[i] + r)
        return s

    x = np.random.default_rng(0).random(4096)
    k = max(2, get_num_threads())
    spin(x, 1)
    reps = 500 if opts.quick else 1500
    ratios = []
    for _ in range(3):
        t0 = time.perf_counter()
        spin(x, reps)
        one = time.perf_counter() - t0
        threads = [threading.Thread(target=spin, args=(x, reps)) for _ in range(k)]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        ratios.append(k * one / (time.perf_counter() - t0))
    return [
        Row(
            key="free_cores",
            label=f"machine: {k}-thread speed-up of pure compute",
            value=statistics.median(ratios),
            unit="x",
            samples=ratios,
        )
    ]


def _try_import(name: str) -> Any:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if root not in sys.path:
        sys.path.append(root)  # the repository's top-level modules (leaderboard.py)
    try:
        return importlib.import_module(name)
    except Exception:
        return None


def _decisions(opts: Options, key: str, label: str, name: str, n: int, restart: bool) -> tuple[Row, Any]:
    """Batched decisions/s of controller ``name`` on ``n`` observations of the vector env after a reset.

    ``restart``: every timed call starts the rows afresh (the same first decision each time).
    Returns the row and the controller (a skipped row and None without ``baselines``).
    """
    unit = "decisions/s"
    baselines = _try_import("baselines")
    if baselines is None:
        return Row.skipped(key, label, unit, "skipped: package `baselines` not importable"), None
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=0)
    ctrl = baselines.make(name, env)
    starts = np.ones(n, dtype=bool)
    ctrl.predict(obs, episode_start=starts)  # warm up (compiles; the MPC sets its solvers up)

    def chunk() -> int:
        ctrl.predict(obs, episode_start=starts if restart else None)
        return n

    samples = [_rate(chunk, opts.seconds) for _ in range(opts.repeats)]
    return Row(key=key, label=label, value=statistics.median(samples), unit=unit, samples=samples), ctrl


def measure_dobc_decisions(opts: Options) -> list[Row]:
    """Batched ``dobc_antsmc`` decisions/s on 4096 observations of the vector env (flipper mode)."""
    return [_decisions(opts, "dobc_decisions", "batched DOBC decisions, 4096 envs", "dobc_antsmc", 4096, False)[0]]


def measure_mpc_decisions(opts: Options) -> list[Row]:
    """Batched ``dobc_mpc`` decisions/s on 256 observations of the vector env after a reset.

    The first decisions of an episode (pose errors up to 0.7 m and 0.5 rad) are where the flipper
    limits bind, so most rows go to OSQP: the MPC's worst case, not its average. The note gives the
    share of rows that needed OSQP (the others' unconstrained minimiser was feasible).
    """
    row, ctrl = _decisions(opts, "mpc_decisions", "batched DOBC-MPC decisions, 256 envs", "dobc_mpc", 256, True)
    if ctrl is not None:  # episode_start resets the per-row counts, so they are the last call's
        row.note = f"{ctrl.osqp_solves.mean():.0%} of rows solved by OSQP"
    return [row]


def measure_leaderboard_run_time(opts: Options) -> list[Row]:
    """Wall time of the default leaderboard run (``--suite test --seeds 10``, all entrants), in a subprocess."""
    key, label, unit = "leaderboard_run_time", "leaderboard default run (test suite, 10 seeds)", "s"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    script = os.path.join(root, "leaderboard.py")
    if not os.path.exists(script):
        return [Row.skipped(key, label, unit, "skipped: leaderboard.py not found")]
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, script, "--suite", "test", "--seeds", "10", "--out", out, "--no-progress"]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if res.returncode != 0:
        return [
            Row.skipped(
                key, label, unit, f"failed: {res.stderr.strip().splitlines()[-1] if res.stderr else res.returncode}"
            )
        ]
    return [Row(key=key, label=label, value=wall, unit=unit, samples=[wall], note="process start and imports included")]


#: The rows, in table order. Append new measurement functions here.
MEASUREMENTS: list[Callable[[Options], list[Row]]] = [
    measure_free_cores,
    measure_single_env,
    measure_vector_env,
    measure_track_vector_env,
    measure_render,
    measure_intervention_vector_env,
    measure_kernel_builds,
    measure_dobc_decisions,
    measure_mpc_decisions,
    measure_leaderboard_run_time,
]


# ----------------------------------------------------------------------------------------------
# Report (the rows, the targets and the markdown are ``ubvms_bench.throughput_report``'s).


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    info: dict[str, Any] = {
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "ubvms_gym": ubvms_gym.__version__,
    }
    return info


def render(rows: list[Row], targets: list[tuple[Target, str]], info: dict[str, Any]) -> str:
    header = ("measurement", "value", "unit", "reference", "reference value", "ratio")
    lines = [header] + [
        (r.label, _fmt(r.value) if r.value is not None else r.note, r.unit, r.reference, _fmt(r.reference_value),
         "-" if r.ratio is None else f"{r.ratio:.2f}x")
        for r in rows
    ]  # fmt: skip
    widths = [max(len(str(line[c])) for line in lines) for c in range(len(header))]
    out = [
        f"{info['cpu_model']}, {info['usable_cores']} cores, numba {info['numba']} ({info['numba_threads']} threads), "
        f"python {info['python']}, load average {info['load_average']}",
        "",
    ]
    for k, line in enumerate(lines):
        out.append("  ".join(str(c).ljust(w) for c, w in zip(line, widths)).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    out += ["", "targets:"]
    out += [f"  {t.name}: {status}" for t, status in targets]
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# A/B against another checkout (``--against TREE``): the same rows in two worker processes, one
# importing each tree's ``ubvms_gym``, asked in alternation so that load drifts hit both alike.

_AB_WORKER = """
import sys, time
import gymnasium as gym
import ubvms_gym

def vector(n, threads, env_id="UBVMS-Station-v0"):
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", threads=threads)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(8)]
    k = [0]
    def chunk():
        env.step(actions[k[0] % 8])
        k[0] += 1
        return n
    return chunk

def single():
    env = gym.make("UBVMS-Station-v0")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1024)]
    k = [0]
    def chunk():
        for _ in range(256):
            _, _, term, trunc, _ = env.step(actions[k[0] % 1024])
            k[0] += 1
            if term or trunc:
                env.reset()
        return 256
    return chunk

rows = {
    "single": single(),
    "vector_4096_serial": vector(4096, False),
    "vector_4096_threaded": vector(4096, True),
    "track_4096_serial": vector(4096, False, "UBVMS-Track-v0"),
    "track_4096_threaded": vector(4096, True, "UBVMS-Track-v0"),
    "intervention_4096_serial": vector(4096, False, "UBVMS-Intervention-v0"),
    "intervention_4096_threaded": vector(4096, True, "UBVMS-Intervention-v0"),
}
for chunk in rows.values():
    for _ in range(3):
        chunk()
print("ready", flush=True)
for line in sys.stdin:
    name, seconds = line.split()
    chunk, done, t0 = rows[name], 0, time.perf_counter()
    while time.perf_counter() - t0 < float(seconds):
        done += chunk()
    print(done / (time.perf_counter() - t0), flush=True)
"""
# The serial rows are the steadier: the threaded ones run two workers whose OpenMP threads compete.
AB_ROWS = (
    "single",
    "vector_4096_serial",
    "vector_4096_threaded",
    "track_4096_serial",
    "track_4096_threaded",
    "intervention_4096_serial",
    "intervention_4096_threaded",
)


def compare_trees(mine: str, other: str, opts: Options, other_env: dict[str, str] | None = None) -> str:
    """Median steps/s of ``AB_ROWS`` with this tree's package and ``other``'s (its worker's
    environment updated by ``other_env``), and their ratio."""
    procs = {}
    for name, tree in (("this", mine), ("other", other)):
        env = {**os.environ, **((other_env or {}) if name == "other" else {}), "PYTHONPATH": os.path.abspath(tree)}
        procs[name] = subprocess.Popen(
            [sys.executable, "-c", _AB_WORKER],
            cwd=tree,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
    for p in procs.values():
        if p.stdout.readline().strip() != "ready":
            raise RuntimeError("an A/B worker failed to start")
    samples: dict[tuple[str, str], list[float]] = {}
    for r in range(opts.repeats):
        for row in AB_ROWS:
            for name in ("this", "other") if r % 2 == 0 else ("other", "this"):
                time.sleep(0.2)  # let the other worker's OpenMP threads stop spinning
                procs[name].stdin.write(f"{row} {opts.seconds}\n")
                procs[name].stdin.flush()
                samples.setdefault((row, name), []).append(float(procs[name].stdout.readline()))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    extra = " ".join(f"{k}={v}" for k, v in (other_env or {}).items())
    lines = [f"A/B, medians of {opts.repeats} alternating repeats: this {mine} vs other {other} {extra}".rstrip()]
    for row in AB_ROWS:
        a, b = statistics.median(samples[(row, "this")]), statistics.median(samples[(row, "other")])
        lines.append(f"{row:26s} this {_fmt(a):>12s}  other {_fmt(b):>12s}  ratio {a / b:.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="PATH", help="write every number and the machine info to PATH")
    parser.add_argument("--quick", action="store_true", help="fewer and shorter repeats")
    parser.add_argument(
        "--against",
        metavar="TREE",
        help="instead: A/B ratios of this tree's package to another checkout's (e.g. a `git worktree`)",
    )
    parser.add_argument(
        "--other-env",
        metavar="VAR=VALUE",
        action="append",
        default=[],
        help="with --against: set VAR in the other worker only (e.g. UBVMS_GYM_PORTABLE=1 against this tree)",
    )
    args = parser.parse_args(argv)
    opts = Options(quick=args.quick)
    if args.against:
        other_env = dict(item.split("=", 1) for item in args.other_env)
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        print(compare_trees(here, args.against, opts, other_env))
        return 0
    if args.other_env:
        parser.error("--other-env needs --against")
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    rows: list[Row] = []
    for measure in MEASUREMENTS:
        rows.extend(measure(opts))
    by_key = {r.key: r for r in rows}
    targets = [(t, t.check(by_key)) for t in TARGETS]
    info = machine_info()
    info["load_average_before"] = load_before
    print(render(rows, targets, info))
    if args.json:
        payload = {
            "machine": info,
            "options": asdict(opts),
            "rows": [{**asdict(r), "ratio": r.ratio} for r in rows],
            "targets": [{"name": t.name, "row": t.row, "bound": t.bound, "status": s} for t, s in targets],
            "markdown": render_markdown(rows, targets, info),
        }
        atomic_write(args.json, json.dumps(payload, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
