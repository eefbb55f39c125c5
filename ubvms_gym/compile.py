"""Fill numba's cache ahead of time, so that no later run waits for a compile.

    python -m ubvms_gym.compile                      # every task and thrust model, serial and threaded
    python -m ubvms_gym.compile --tasks station --thrust-models fal --no-threaded

Each kernel build (a task and a thrust model; serial for the single env and small batches,
threaded for the vector env's large ones) compiles on its first call, for the CPU it runs on,
and goes to numba's cache (docs/performance.md, "Compile once"). This steps each chosen build
once, through the same entry points as the envs (the single env's float64 actions, the vector
env's float32), and prints each one's seconds: ~0.1 s for a build already cached.

A plain ``argparse`` CLI: the core package does not depend on tyro (an ``agents`` extra).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence

import numpy as np

from ubvms_gym import SIM_DIR, _cache_guard
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.params import THRUST_MODELS
from ubvms_gym.sim.simulation import Simulation
from ubvms_gym.sim.spec import TASKS
from ubvms_gym.sim.task import TaskConfig

#: Batch sizes stepped: one env (the single env), and enough for the threaded build's slices.
_SERIAL_N, _THREADED_N = 1, 2 * K.MIN_CHUNK


def compile_build(task: str, thrust_model: str, threaded: bool) -> float:
    """Compile (or load) one build's entry points; return the seconds it took.

    Serial: float64 and float32 actions (the single env's and the vector env's). Threaded: float32.
    """
    t0 = time.perf_counter()
    config = TaskConfig.build(task=task, thrust_model=thrust_model)  # the task's defaults
    sim = Simulation(config, _THREADED_N if threaded else _SERIAL_N, max_steps=None, horizon=1, parallel=False)
    kernel = K.compiled_build(sim.build, threaded)
    for dtype in (np.float32,) if threaded else (np.float64, np.float32):
        actions = np.zeros((sim.state.shape[0], config.action_dim), dtype=dtype)
        kernel(actions, sim._all, *sim._args)  # a reset of every env: the whole kernel runs
    return time.perf_counter() - t0


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: compile the chosen builds, one line each."""
    parser = argparse.ArgumentParser(prog="python -m ubvms_gym.compile", description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    parser.add_argument("--thrust-models", nargs="+", choices=THRUST_MODELS, default=list(THRUST_MODELS))
    parser.add_argument(
        "--threaded", action=argparse.BooleanOptionalAction, default=True, help="also the vector env's threaded builds"
    )
    args = parser.parse_args(argv)
    os.environ["UBVMS_GYM_QUIET"] = "1"  # this command prints its own lines
    total = 0.0
    for task in dict.fromkeys(args.tasks):
        for model in dict.fromkeys(args.thrust_models):
            for threaded in (False, True) if args.threaded else (False,):
                what = f"{task}, {model}, {'threaded' if threaded else 'serial'}"
                print(f"compiling {what} ...", end=" ", flush=True)
                seconds = compile_build(task, model, threaded)
                total += seconds
                print(f"{seconds:.1f} s", flush=True)
    print(f"done in {total:.0f} s; the cache: {cache_location()}")
    return 0


def cache_location() -> str:
    """The folder numba caches the kernel builds in (numba's own choice: ``NUMBA_CACHE_DIR`` if set,
    else ``ubvms_gym/sim/kernel/__pycache__``, else, for a read-only install, a user-wide folder)."""
    return str(_cache_guard.cache_folder(SIM_DIR / "kernel") or "numba's default")


if __name__ == "__main__":
    raise SystemExit(main())
