"""ubvms_bench/tools/gait_report.py's gait statistics against hand values and the env's own phase state."""

from __future__ import annotations

import importlib
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.eval.rollout import record_trajectory
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.params import NOMINAL_FLIPPERS as FL

ROOT = Path(__file__).resolve().parent.parent


def _tool() -> Any:
    module = importlib.import_module("ubvms_bench.tools.gait_report")
    return module


def _env() -> gym.Env:
    return gym.make("UBVMS-Station-v0", thrust_model="flapping", disturbances=[], max_episode_steps=40)


@pytest.mark.parametrize(("phases", "ripple"), [((0.0, 0.0, 0.0, 0.0), 1.0), ((0.0, 0.25, 0.5, 0.75), 0.0)])
def test_a_constant_full_gait_has_the_hand_values(phases: tuple[float, ...], ripple: float) -> None:
    """Full A, f and bias on all four: fractions 1, nothing moved, the closed-form power
    4 k_P (2 pi f A)^3 4 / (3 pi) (W), ripples in phase (1) or, at phases pi i / 4, cancelled (0)."""
    action = np.array([v for p in phases for v in (1.0, 1.0, p, 1.0)])
    env = _env()
    tr = record_trajectory(env, lambda obs: action, seed=0)
    s = _tool().gait_stats([tr])
    assert (s["A"], s["f"], s["f_eff"], s["moved"], s["bias"]) == pytest.approx((1.0, 1.0, 1.0, 0.0, 1.0), abs=1e-12)
    assert s["ripple"] == pytest.approx(ripple, abs=1e-9)
    power = 4 * FL.power_coefficient * (2 * math.pi * FL.freq_max * FL.amp_max) ** 3 * 4 / (3 * math.pi)
    assert s["power"] == pytest.approx(power, rel=1e-5)  # each episode's value quantised: 6 digits
    env.close()


def test_the_reconstructed_phase_is_the_envs_own_under_random_gaits() -> None:
    """Under random actions, gait_arrays' phase at the episode's end (carrier from the commanded
    frequencies plus the offset reached) is the env's state, and f_eff is in [0, freq_max]."""
    rng = np.random.default_rng(5)
    env = _env()
    tr = record_trajectory(env, lambda obs: rng.uniform(-1, 1, 16), seed=0)
    g = _tool().gait_arrays(tr)
    state = env.unwrapped.sim.state[0]
    want = state[K.S_PHASE : K.S_PHASE + 4] + state[K.S_OFFSET : K.S_OFFSET + 4]
    np.testing.assert_allclose(np.angle(np.exp(1j * (g["psi"][-1] - want))), 0.0, atol=1e-9)
    assert g["f_eff"].min() >= -1e-9 and g["f_eff"].max() <= FL.freq_max + 1e-9
    assert 0.0 < _tool().gait_stats([tr])["moved"] <= 1.0
    env.close()


def test_the_ripple_cost_is_the_experts_flapping_over_fal_cost_on_the_same_episodes(tmp_path: Path) -> None:
    """Hand case: costs (minus returns) 1, 2 | 4, 8 under fal and 1.5, 2 | 4, 16 under flapping give
    ratios 1.5, 1.0 | 1.0, 2.0: medians 1.25 and 1.5, IQM (the middle two of four) 1.25."""
    rows = {"fal": [("a", 0, 1.0), ("a", 1, 2.0), ("b", 0, 4.0), ("b", 1, 8.0)],
            "flap": [("a", 0, 1.5), ("a", 1, 2.0), ("b", 0, 4.0), ("b", 1, 16.0)]}  # fmt: skip
    for name, items in rows.items():
        (tmp_path / name).mkdir()
        lines = ["entrant,scenario,seed,return", "pid,a,0,-99"]
        lines += [f"dobc_mpc,{s},{k},{-c}" for s, k, c in items]
        (tmp_path / name / "results.csv").write_text("\n".join(lines) + "\n")
    got = _tool().ripple_cost(tmp_path / "fal", tmp_path / "flap")
    assert got == pytest.approx({"a": 1.25, "b": 1.5, "IQM": 1.25})
