"""Write ``golden_rollouts.npz``: rollouts of the vector env that every build must reproduce within the
numerical contract (docs/env.md, "Numerical contract").

    python tests/data/make_golden_rollouts.py                # regenerate the file
    python tests/data/make_golden_rollouts.py --measure      # this host and emulated CPUs against a generic build

The stored values come from a build for a generic x86-64 CPU (``NUMBA_CPU_NAME=generic``: SSE2,
no FMA, SVML off), run in a subprocess with a fresh numba cache. ``UBVMS_GYM_PORTABLE=1`` compiles
for it on a CPU without AVX2 and FMA, and for x86-64-v3, which gives the same bits, on one with them.
The test ``test_kernel_matches_golden_rollouts`` replays the same cases on the host's build and
compares within ``RTOL``/``ATOL``; under ``UBVMS_GYM_PORTABLE=1`` bit for bit. Rerun it only when
a change of the physics is intended, and say so in the commit.

History: generated at commit a04f19b (before the kernel was split into named stages); rerun when
the continuous flapping phase changed the flipper-mode cases; then stored as the
arrays themselves (4 of each case's sub-envs), from the generic build. The digests kept until then
failed on other machines in the wrench-mode cases: ``B^+`` came from ``np.linalg.pinv``, whose
last bits follow the BLAS kernel OpenBLAS picks for the CPU (``flippers.pseudo_inverse`` now
computes it without BLAS).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).with_name("golden_rollouts.npz")
sys.path.insert(0, str(ROOT))  # run as a script: this checkout's ubvms_gym, not an installed one
STEPS = 120
N_ENVS = 48
#: Sub-envs stored per case: spread over the batch (its lane blocks, a threaded build's slices).
N_KEPT = 4
#: The cross-CPU tolerance of the contract (docs/env.md), elementwise: ``|a - b| <= ATOL + RTOL |b|``,
#: plus one float32 spacing of ``b`` for float32 arrays (the observation: a float64 value within
#: the tolerance may round to the neighbouring float32). Booleans: equal.
RTOL = 1e-9
ATOL = 1e-12
# The emulated CPUs (their environments) and how a fresh interpreter is put on one: ``ubvms-cross-cpu``'s.
from ubvms_bench.tools.cross_cpu import CPU_VARS as CPU_VARS  # noqa: E402
from ubvms_bench.tools.cross_cpu import CPUS as CPUS  # noqa: E402
from ubvms_bench.tools.cross_cpu import cpu_environment as cpu_environment  # noqa: E402

#: The info keys recorded each step, besides observation, reward and the flags.
INFO_KEYS = ("pose_error", "disturbance", "wrench", "flipper_forces", "time", "diverged")

#: case name -> env keywords. Every disturbance type and channel, both thrust models and modes.
CASES: dict[str, dict] = {
    "default_flipper": {},
    "wrench_fal": {"action_mode": "wrench"},
    "flapping_flipper": {"thrust_model": "flapping"},
    "flapping_wrench_perturbed": {"thrust_model": "flapping", "action_mode": "wrench", "plant_perturbation": 0.3},
    "all_types": {
        "action_mode": "wrench",
        "plant": {"dq1": 60.0, "dq2": 120.0, "dq6": 6.0},
        "disturbances": [
            {"channel": "kinematic", "type": "step", "axis": "x", "magnitude": [0.1, 0.4], "start": [0.5, 2.0],
             "duration": 2.0},
            {"channel": "kinematic", "type": "sinusoid", "axis": "y", "amplitude": 0.2, "frequency": [0.05, 0.3],
             "phase": [0, 3]},
            {"channel": "kinematic", "type": "gauss_markov", "axis": "xy", "direction": [-3, 3], "mean": 0.1,
             "sigma": 0.05, "tau": 5.0},
            {"channel": "kinematic", "type": "constant", "axis": "psi", "magnitude": 0.02},
            {"channel": "matched", "type": "impulse", "axis": "uv", "direction": 1.0, "magnitude": 5.0, "start": 1.0,
             "duration": 0.3},
            {"channel": "matched", "type": "white_noise", "axis": "r", "sigma": 0.5},
            {"channel": "observation", "type": "white_noise", "axis": "x", "sigma": 0.01},
            {"channel": "observation", "type": "gauss_markov", "axis": "psi", "mean": 0.0, "sigma": 0.02, "tau": 1.0},
        ],
    },
    "scenario_saturation_short": {"scenario": "test_saturation", "max_episode_steps": 50},
    "threaded_300": {"num_envs": 300, "threads": True, "action_mode": "wrench", "plant_perturbation": 0.2},
}  # fmt: skip


def kept(n: int) -> np.ndarray:
    """The ``N_KEPT`` sub-envs of a batch of ``n`` whose arrays are stored: first, last and between."""
    return np.unique(np.linspace(0, n - 1, N_KEPT).round().astype(np.int64))


def rollout(kwargs: dict, steps: int = STEPS) -> dict[str, np.ndarray]:
    """``N_ENVS`` sub-envs (unless ``kwargs`` says), seeds 100.., uniform random actions in
    [-1.2, 1.2] (clipping exercised): each array stacked over the steps, all sub-envs."""
    import gymnasium as gym

    import ubvms_gym  # noqa: F401  (registers the env)

    kwargs = {"num_envs": N_ENVS, **kwargs}
    venv = gym.make_vec("UBVMS-Station-v0", vectorization_mode="vector_entry_point", **kwargs)
    rng = np.random.default_rng(7)
    obs, info = venv.reset(seed=100)
    rec: dict[str, list] = {k: [] for k in ("obs", "rew", "term", "trunc", *INFO_KEYS)}
    rec["obs"].append(obs)
    for _ in range(steps):
        act = rng.uniform(-1.2, 1.2, venv.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(act)
        for key, value in (("obs", obs), ("rew", rew), ("term", term), ("trunc", trunc)):
            rec[key].append(value)
        for key in INFO_KEYS:
            rec[key].append(info[key])
    venv.close()
    return {k: np.stack(v) for k, v in rec.items()}


def rollouts(cases: list[str] | None = None, steps: int = STEPS) -> dict[str, np.ndarray]:
    """``{"case/key": array}`` of the named cases (all by default), the ``kept`` sub-envs only."""
    out = {}
    for case in CASES if cases is None else cases:
        for key, arr in rollout(CASES[case], steps).items():
            out[f"{case}/{key}"] = np.ascontiguousarray(arr[:, kept(arr.shape[1])])
    return out


def build() -> dict[str, str]:
    """The CPU this process's numba compiles for (``"host"`` when not pinned), its features, the
    other ``CPU_VARS`` set, and the ``ubvms_gym`` package that ran."""
    from numba.core import config

    import ubvms_gym

    return {
        "cpu_name": str(config.CPU_NAME or "host"),
        "cpu_features": str(config.CPU_FEATURES),
        "emulated": " ".join(
            f"{k}={os.environ[k]}" for k in CPU_VARS if not k.startswith("NUMBA_CPU_") and k in os.environ
        ),
        "package": str(Path(ubvms_gym.__file__).parent),
    }


def save(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, str]) -> None:
    """``arrays`` and the ``build()`` that made them (under ``_build/``) as a compressed ``.npz``."""
    np.savez_compressed(path, **arrays, **{f"_build/{k}": np.array(v) for k, v in meta.items()})


def load(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The arrays of a ``save``d file and the build that wrote them (no pickle: no code runs)."""
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files if not k.startswith("_build/")}
        meta = {k.removeprefix("_build/"): str(f[k]) for k in f.files if k.startswith("_build/")}
    return arrays, meta


def rollouts_in_subprocess(
    env: dict[str, str], cases: list[str] | None = None, steps: int = STEPS
) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """``rollouts(cases, steps)`` run by a fresh interpreter with environment ``env``, and the
    build it ran; raises RuntimeError if it fails or imports another checkout's ``ubvms_gym``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rollouts.npz"
        cmd = [sys.executable, str(Path(__file__)), "--to", str(out), "--steps", str(steps)]
        cmd += ["--cases", *cases] if cases else []
        res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
        if res.returncode != 0:
            raise RuntimeError(f"rollouts in a subprocess failed:\n{res.stderr[-3000:]}")
        arrays, meta = load(out)
    if meta["package"] != str(ROOT / "ubvms_gym"):
        raise RuntimeError(f"the subprocess ran {meta['package']}, not {ROOT / 'ubvms_gym'}")
    return arrays, meta


def allowed(ref: np.ndarray, rtol: float = RTOL, atol: float = ATOL) -> np.ndarray:
    """The largest ``|a - ref|`` the contract allows, elementwise (see ``RTOL``)."""
    b = np.abs(ref.astype(np.float64))
    bound = atol + rtol * b
    if ref.dtype == np.float32:
        bound += np.spacing(np.abs(ref)).astype(np.float64)
    return bound


def outside_tolerance(
    mine: dict[str, np.ndarray], ref: dict[str, np.ndarray], rtol: float = RTOL, atol: float = ATOL
) -> list[str]:
    """The arrays of ``ref`` that ``mine`` lacks, or whose values differ by more than ``allowed``
    (booleans and NaNs: at all), each with its first such element; empty if all agree."""
    bad = [f"{name}: missing" for name in sorted(set(ref) - set(mine))]
    for name in sorted(set(ref) & set(mine)):
        a, b = mine[name], ref[name]
        if a.shape != b.shape or a.dtype != b.dtype:
            bad.append(f"{name}: {a.dtype}{a.shape} != stored {b.dtype}{b.shape}")
            continue
        if b.dtype == np.bool_:
            far = a != b
        else:
            with np.errstate(invalid="ignore"):
                near = np.abs(a.astype(np.float64) - b) <= allowed(b, rtol, atol)
            far = ~(near | (np.isnan(a) & np.isnan(b)))
        if far.any():
            k = tuple(int(i) for i in np.unravel_index(np.argmax(far), far.shape))
            bad.append(f"{name}: {int(far.sum())} values, first at (step, sub-env, ...) {k}: {a[k]} != stored {b[k]}")
    return bad


def deviation(mine: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per case, over its float64 arrays: the largest ``|a - b|``, the smallest ``RTOL`` that
    passes at ``ATOL`` (``max (|a - b| - ATOL) / |b|``), and how many values differ at all
    (every array, float32 and booleans too)."""
    out: dict[str, dict[str, float]] = {}
    for name, b in ref.items():
        a = mine[name]
        d = out.setdefault(name.split("/")[0], {"max_abs": 0.0, "rtol_needed": 0.0, "n_diff": 0})
        d["n_diff"] += int((a != b).sum())
        if b.dtype == np.float64:
            gap = np.abs(a - b)
            over = gap > ATOL
            d["max_abs"] = max(d["max_abs"], float(gap.max(initial=0.0)))
            need = (gap[over] - ATOL) / np.abs(b[over])
            d["rtol_needed"] = max(d["rtol_needed"], float(need.max(initial=0.0)))
    return out


def _rollouts_with_blas_pinv() -> dict[str, np.ndarray]:
    """``rollouts()`` with ``B^+`` from ``np.linalg.pinv`` (the last bits of one input changed, as
    OpenBLAS's kernels change them): how far such a change carries over the horizon."""
    from ubvms_gym.sim import simulation

    ours = simulation.pseudo_inverse
    simulation.pseudo_inverse = lambda b: np.ascontiguousarray(np.linalg.pinv(b))
    try:
        return rollouts()
    finally:
        simulation.pseudo_inverse = ours


def _measure(cpus: list[str]) -> None:
    """Print this host's build, each of ``cpus`` (subprocesses, one fresh cache) and the host's
    build with a BLAS ``B^+`` against the generic build, per case."""
    with tempfile.TemporaryDirectory() as cache:
        generic, _ = rollouts_in_subprocess(cpu_environment("generic", cache))
        runs = {"host": (rollouts(), build())}
        for cpu in cpus:
            runs[cpu] = rollouts_in_subprocess(cpu_environment(cpu, cache))
    runs["host, B^+ by np.linalg.pinv"] = (_rollouts_with_blas_pinv(), build())
    print(f"against the generic build: {STEPS} steps, sub-envs {kept(N_ENVS).tolist()} (300: {kept(300).tolist()})")
    for cpu, (arrays, meta) in runs.items():
        print(f"\n{cpu}: {meta}")
        print(f"{'case':28s} {'max |a-b|':>10s} {'rtol needed':>12s} {'values differ':>14s}")
        for case, d in deviation(arrays, generic).items():
            print(f"{case:28s} {d['max_abs']:10.3g} {d['rtol_needed']:12.3g} {d['n_diff']:14d}")
        print("outside the tolerance:", outside_tolerance(arrays, generic) or "none")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--measure",
        nargs="*",
        choices=sorted(set(CPUS) - {"generic"}),
        metavar="CPU",
        help="print this host's build and these emulated CPUs (default: all) against a generic one",
    )
    parser.add_argument("--to", type=Path, help="write this process's rollouts there (any build), not the golden file")
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), help="with --to: only these cases")
    parser.add_argument("--steps", type=int, default=STEPS, help="with --to: control steps per case")
    args = parser.parse_args(argv)
    if args.measure is not None:
        _measure(args.measure or sorted(set(CPUS) - {"generic"}))
    elif args.to is not None:
        save(args.to, rollouts(args.cases, args.steps), build())
    else:
        with tempfile.TemporaryDirectory() as cache:
            arrays, meta = rollouts_in_subprocess(cpu_environment("generic", cache))
        save(OUT, arrays, {k: v for k, v in meta.items() if k != "package"})
        print(f"wrote {OUT} ({len(arrays)} arrays, {OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
