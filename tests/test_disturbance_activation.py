"""A disturbance spec's activation probability ``p``: which disturbances exist in an episode."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.simulation import Simulation

N = 4000
CURRENT = {"channel": "kinematic", "type": "constant", "axis": "xy", "direction": 0.3, "magnitude": 0.4}


def _sim(disturbances: list[dict[str, Any]], n: int = N, seed: int = 0) -> Simulation:
    config = TaskConfig.build(action_mode="wrench", disturbances=disturbances, plant_perturbation=0.1)
    sim = Simulation(config, n, max_steps=None, horizon=400, parallel=False)
    sim.rng[:] = np.random.default_rng(seed).integers(0, 2**63, n, dtype=np.uint64)
    sim.reset()
    return sim


def _run(sim: Simulation, steps: int = 20) -> np.ndarray:
    """The pose after ``steps`` steps of a fixed wrench, (n, 3)."""
    actions = np.tile([0.2, -0.1, 0.05], (sim.n, 1))
    for _ in range(steps):
        sim.step(actions)
    return sim.state[:, :3].copy()


def test_p_zero_is_the_same_episode_as_no_disturbance() -> None:
    # The draw happens after the pose and plant draws, so the episode is the same one without the
    # current: same start, same plant, and a value of exactly zero added to the kinematics.
    absent, none = _sim([{**CURRENT, "p": 0.0}], n=64), _sim([], n=64)
    np.testing.assert_array_equal(absent.plant, none.plant)
    assert not absent.dactive.any() and np.all(absent.dval[:, 0, 0] == 0.0)
    np.testing.assert_array_equal(_run(absent), _run(none))


def test_p_one_is_always_present_and_draws_nothing_more() -> None:
    always, default = _sim([{**CURRENT, "p": 1.0}], n=64), _sim([CURRENT], n=64)
    assert always.dactive.all()
    np.testing.assert_array_equal(always.rng, default.rng)
    np.testing.assert_array_equal(_run(always), _run(default))


def test_a_present_disturbance_acts_as_without_p() -> None:
    # p = 0.5 against the same episodes without it (same starts, plants and wrenches). The current
    # enters the kinematics only (eta' = J nu + d), so nu and psi are untouched and a present one
    # shifts the position by exactly d t; an absent one by nothing.
    sim = _sim([{**CURRENT, "p": 0.5}], n=256)
    plain = _sim([], n=256)
    moved = _run(sim) - _run(plain)
    on = sim.dactive[:, 0]
    assert 0 < on.sum() < sim.n
    np.testing.assert_array_equal(moved[~on], 0.0)
    t = 20 * sim.config.control_period
    drift = 0.4 * t * np.array([math.cos(0.3), math.sin(0.3)])
    np.testing.assert_allclose(moved[on, :2], np.tile(drift, (on.sum(), 1)), rtol=1e-9)
    np.testing.assert_array_equal(moved[on, 2], 0.0)


def test_the_activation_frequency_is_p_and_independent_per_spec() -> None:
    wave = {"channel": "matched", "type": "sinusoid", "axis": "r", "amplitude": 0.5, "frequency": 0.2, "p": 0.5}
    sim = _sim([{**CURRENT, "p": 0.3}, wave])
    a, b = sim.dactive[:, 0], sim.dactive[:, 1]
    for observed, p in ((a.mean(), 0.3), (b.mean(), 0.5), ((a & b).mean(), 0.15)):
        assert abs(observed - p) < 4 * math.sqrt(p * (1 - p) / N)  # 4 sigma of a binomial
    # an absent one has zero scale, a present one its drawn value
    np.testing.assert_array_equal(sim.dval[~a, 0, 0], 0.0)
    np.testing.assert_array_equal(sim.dval[a, 0, 0], 0.4)
    np.testing.assert_array_equal(sim.dval[b, 1, 0], 0.5)


def test_each_reset_draws_again() -> None:
    sim = _sim([{**CURRENT, "p": 0.5}], n=512)
    first = sim.dactive[:, 0].copy()
    sim.reset()
    second = sim.dactive[:, 0]
    assert 0.3 < (first != second).mean() < 0.7  # independent draws differ half the time


def test_an_absent_gauss_markov_current_stays_zero() -> None:
    gm = {"channel": "kinematic", "type": "gauss_markov", "axis": "x", "mean": 0.2, "sigma": 0.1, "tau": 5.0, "p": 0.5}
    sim = _sim([gm], n=256)
    off = ~sim.dactive[:, 0]
    assert off.any()
    for _ in range(30):
        sim.step(np.zeros((sim.n, 3)))
        np.testing.assert_array_equal(sim.dstate[off, 0], 0.0)
        np.testing.assert_array_equal(sim.info_d[off], 0.0)
    assert np.all(sim.dstate[~off, 0] != 0.0)


def test_an_absent_step_reports_no_event() -> None:
    step = {"channel": "matched", "type": "step", "axis": "u", "magnitude": 5.0, "start": 2.0, "duration": 1.0}
    sim = _sim([{**step, "p": 0.5}], n=64)
    events = [sim.disturbance_events(i) for i in range(sim.n)]
    for i, event in enumerate(events):
        assert event == ((2.0, 3.0) if sim.dactive[i, 0] else (None, None))


@pytest.mark.parametrize("bad", [-0.1, 1.5, math.nan, "half", [0.2, 0.4]])
def test_p_must_be_a_probability(bad: Any) -> None:
    with pytest.raises(ValueError, match=r"disturbances\[0\]\.p must be a probability in \[0, 1\]"):
        TaskConfig.build(disturbances=[{**CURRENT, "p": bad}])


def test_the_wide_training_distribution_covers_the_schema() -> None:
    from ubvms_gym.sim import disturbances as D
    from ubvms_gym.sim import scenarios

    assert scenarios.suite("train_wide") == ["train_wide"]
    assert not set(scenarios.suite("train_wide")) & set(scenarios.suite("test"))
    data = scenarios.load("train_wide")
    specs = D.validate_specs(data["disturbances"])
    pairs = {(s["channel"], s["type"]) for s in specs}
    assert pairs == {(c, t) for c in D.CHANNELS for t in D.TYPES}  # every type on every channel
    assert all(0.0 < s["p"] < 1.0 for s in specs)  # each one optional: random combinations
    assert data["plant_perturbation"] > 0.0
    currents = [s for s in specs if s["channel"] == "kinematic" and s["axis"] == "xy"]
    assert all(s["direction"] == [-math.pi, math.pi] for s in currents)  # every direction
    steady = max(s["magnitude"][1] for s in currents if s["type"] == "constant")
    assert steady >= 0.6  # up to the flippers' capacity along a body diagonal (~0.65 m/s)
    # every event starts inside the episode (400 steps of 0.05 s), so its metrics have a window
    horizon = 400 * TaskConfig.build(scenario="train_wide").control_period
    assert all(s["start"][1] < horizon - 5.0 for s in specs if s["type"] in ("step", "impulse"))
