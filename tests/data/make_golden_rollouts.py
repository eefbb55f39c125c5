"""Write ``golden_rollouts.json``: SHA-256 digests of rollouts the kernel must reproduce bit for bit.

    python tests/data/make_golden_rollouts.py

Generated once from commit a04f19b (before the kernel was split into named stages) and kept: the
test ``test_kernel_matches_golden_rollouts`` replays the same cases and compares the digest of
every array (its exact bytes), and, to show where a mismatch starts, sub-env 0's arrays. Rerun it only when a change of the physics is intended, and say so in the commit. Rerun at issue 16 for
the continuous flapping phase: the flipper-mode cases changed (random phase actions), the wrench-mode ones did not.
Rerun at issue 29 for the B^+ without LAPACK (``flippers.pseudo_inverse``): the wrench-mode cases' 16
arrays changed in their last bits (sub-env 0's within 8e-13 relative), the flipper-mode ones did not.
The old digests held ``np.linalg.pinv``'s B^+ with OpenBLAS's SkylakeX kernel and failed with Haswell's.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import ubvms_gym  # noqa: F401  (registers the env)

OUT = Path(__file__).with_name("golden_rollouts.json")
STEPS = 120
N_ENVS = 48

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
            {
                "channel": "kinematic",
                "type": "step",
                "axis": "x",
                "magnitude": [0.1, 0.4],
                "start": [0.5, 2.0],
                "duration": 2.0,
            },
            {
                "channel": "kinematic",
                "type": "sinusoid",
                "axis": "y",
                "amplitude": 0.2,
                "frequency": [0.05, 0.3],
                "phase": [0, 3],
            },
            {
                "channel": "kinematic",
                "type": "gauss_markov",
                "axis": "xy",
                "direction": [-3, 3],
                "mean": 0.1,
                "sigma": 0.05,
                "tau": 5.0,
            },
            {"channel": "kinematic", "type": "constant", "axis": "psi", "magnitude": 0.02},
            {
                "channel": "matched",
                "type": "impulse",
                "axis": "uv",
                "direction": 1.0,
                "magnitude": 5.0,
                "start": 1.0,
                "duration": 0.3,
            },
            {"channel": "matched", "type": "white_noise", "axis": "r", "sigma": 0.5},
            {"channel": "observation", "type": "white_noise", "axis": "x", "sigma": 0.01},
            {"channel": "observation", "type": "gauss_markov", "axis": "psi", "mean": 0.0, "sigma": 0.02, "tau": 1.0},
        ],
    },
    "scenario_saturation_short": {"scenario": "test_saturation", "max_episode_steps": 50},
    "threaded_300": {"num_envs": 300, "threads": True, "action_mode": "wrench", "plant_perturbation": 0.2},
}


def rollout(kwargs: dict) -> dict[str, np.ndarray]:
    """``N_ENVS`` sub-envs, seeds 100.., uniform random actions in [-1.2, 1.2] (clipping exercised)."""
    kwargs = {"num_envs": N_ENVS, **kwargs}
    venv = gym.make_vec("UBVMS-Station-v0", vectorization_mode="vector_entry_point", **kwargs)
    rng = np.random.default_rng(7)
    obs, info = venv.reset(seed=100)
    rec: dict[str, list] = {
        k: []
        for k in (
            "obs",
            "rew",
            "term",
            "trunc",
            "pose_error",
            "disturbance",
            "wrench",
            "flipper_forces",
            "time",
            "diverged",
        )
    }
    rec["obs"].append(obs)
    for _ in range(STEPS):
        act = rng.uniform(-1.2, 1.2, venv.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(act)
        rec["obs"].append(obs)
        rec["rew"].append(rew)
        rec["term"].append(term)
        rec["trunc"].append(trunc)
        for k in ("pose_error", "disturbance", "wrench", "flipper_forces", "time", "diverged"):
            rec[k].append(info[k])
    venv.close()
    return {k: np.stack(v) for k, v in rec.items()}


def digest(arr: np.ndarray) -> str:
    """SHA-256 of the array's dtype, shape and C-order bytes."""
    a = np.ascontiguousarray(arr)
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def main() -> None:
    data = {}
    for name, kw in CASES.items():
        for key, arr in rollout(kw).items():
            data[f"{name}/{key}"] = {"sha256": digest(arr), "env0": arr[:, 0].astype(np.float64).tolist()}
    OUT.write_text(json.dumps(data, indent=0) + "\n")
    print(f"wrote {OUT} ({len(data)} arrays)")


if __name__ == "__main__":
    main()
