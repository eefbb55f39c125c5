"""The step of ``ubvms_gym.sim.kernel`` stated plainly in NumPy: the physics the kernel must equal.

(Named for what it is: "reference" is the track task's path, ``ubvms_gym.sim.paths``; the old
module path ``ubvms_gym.sim.reference`` still imports this one, with a DeprecationWarning.)

One function per term, vectorised over envs (leading axis n), written from the equations (paper eq.
numbers and SPEC sections in the docstrings) rather than from the kernel's tricks: direct
``np.sin``/``np.cos`` at every RK4 stage (the kernel advances the flapping phases by angle addition
and uses its own branch-free sine), the thrust models from their formulas, the disturbance types
evaluated at the stage times. The rotation J(psi) is the one definition in ``physics``
(``body_to_earth_cs``), evaluated here on arrays through its pure-Python form, and so is the flippers'
step-mean power (``flapping_power_mean``, a closed form of the prescribed flapping, checked against
quadrature in ``tests/test_flapping.py``). ``tests/
test_kernel_reference.py`` holds the kernel to this to 1e-12 in positions and velocities.

Slow and allocation-heavy on purpose; not used by the envs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ubvms_gym.sim.kernel import S_OFFSET, S_PHASE, S_PREV, S_STEPS, S_T
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, FlipperParams
from ubvms_gym.sim.physics import body_to_earth_cs, flapping_power_mean
from ubvms_gym.sim.task import POSITION_BOUND, TaskConfig

_AXIS = {"x": 0, "y": 1, "psi": 2, "u": 0, "v": 1, "r": 2}


def fal(e: np.ndarray, alpha: float, delta: float) -> np.ndarray:
    """Han's ``fal(e; alpha, delta)``: ``|e|^alpha sign(e)`` beyond delta, ``e / delta^(1 - alpha)`` inside (SPEC 4)."""
    return np.where(np.abs(e) > delta, np.sign(e) * np.abs(e) ** alpha, e / delta ** (1.0 - alpha))


def fal_inverse(y: np.ndarray, alpha: float, delta: float) -> np.ndarray:
    """The inverse of ``fal`` in ``e``."""
    return np.where(np.abs(y) > delta**alpha, np.sign(y) * np.abs(y) ** (1.0 / alpha), y * delta ** (1.0 - alpha))


def flipper_params(actions: np.ndarray, mode: str, model: str, fl: FlipperParams = NOMINAL_FLIPPERS) -> np.ndarray:
    """Actions (n, 16) or (n, 3), clipped to [-1, 1], to flipper parameters (n, 4, [A, f, phi, theta]).

    Flipper mode: ``A = amp_max (a + 1) / 2``, ``f = freq_max (a + 1) / 2``, ``phi = pi a``,
    ``theta = bias_max a``. Wrench mode: ``tau = a cap``, ``F = B^+ tau`` scaled as a whole to
    ``f_max``, then the thrust model inverted per flipper (``fal``: ``A = 0``, ``theta =
    fal^-1(F / K_F)``; ``flapping``: full frequency, phases ``pi i / 4``, ``theta = +-bias_max``,
    ``A = amp_max sqrt(|F| / f_max)``).
    """
    a = np.clip(actions, -1.0, 1.0)
    n = a.shape[0]
    out = np.zeros((n, 4, 4))
    if mode == "flipper":
        a = a.reshape(n, 4, 4)
        out[..., 0] = fl.amp_max * 0.5 * (a[..., 0] + 1.0)
        out[..., 1] = fl.freq_max * 0.5 * (a[..., 1] + 1.0)
        out[..., 2] = math.pi * a[..., 2]
        out[..., 3] = fl.bias_max * a[..., 3]
        return out
    tau = a * fl.wrench_capacity()
    forces = tau @ np.linalg.pinv(fl.allocation_matrix()).T  # F = B^+ tau, (n, 4)
    peak = np.abs(forces).max(axis=1, keepdims=True)
    forces = np.where(peak > fl.f_max, forces * fl.f_max / np.maximum(peak, 1e-300), forces)
    forces = np.clip(forces, -fl.f_max, fl.f_max)
    if model == "fal":
        out[..., 3] = np.clip(fal_inverse(forces / fl.k_f, fl.alpha, fl.delta), -fl.bias_max, fl.bias_max)
    else:
        out[..., 0] = fl.amp_max * np.sqrt(np.abs(forces) / fl.f_max)
        out[..., 1] = fl.freq_max
        out[..., 2] = 0.25 * math.pi * np.arange(4)
        out[..., 3] = np.where(forces >= 0.0, fl.bias_max, -fl.bias_max)
    return out


def continuous_phase(
    state: np.ndarray, params: np.ndarray, dt: float, fl: FlipperParams = NOMINAL_FLIPPERS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The step's phase offsets (SPEC 4: the flapping phase is continuous), each (n, 4).

    From the offset the last step reached (the commanded one on an episode's first step) toward the
    commanded ``params[..., 2]``, the shorter way round, by at most what keeps the step's frequency
    ``f + d / (2 pi dt)`` in ``[0, freq_max]``. Returns (start offsets, offsets reached in [-pi, pi],
    effective frequencies in Hz).
    """
    commanded, freq = params[..., 2], params[..., 1]
    start = np.where(state[:, S_STEPS, None] > 0.0, state[:, S_OFFSET : S_OFFSET + 4], commanded)
    d = wrap(commanded - start)
    d = np.clip(d, -2.0 * math.pi * freq * dt, 2.0 * math.pi * (fl.freq_max - freq) * dt)
    return start, np.where(d == 0.0, start, wrap(start + d)), freq + d / (2.0 * math.pi * dt)


def thrust(model: str, params: np.ndarray, angle: np.ndarray, fl: FlipperParams = NOMINAL_FLIPPERS) -> np.ndarray:
    """Thrust (n, 4), N, at the flapping angle ``angle = Phi + phi`` (n, 4).

    ``fal`` (paper eq. 5): ``F = clip(K_F fal(A sin(angle) + theta), -f_max, f_max)``. ``flapping``
    (SPEC 4): ``F = clip(2 f_max (rate / rate_max)^2 sin(theta) / sin(bias_max), -2 f_max, 2 f_max)``
    with the flapping rate ``2 pi f A cos(angle)``.
    """
    amp, freq, bias = params[..., 0], params[..., 1], params[..., 3]
    if model == "fal":
        sigma = amp * np.sin(angle) + bias
        return np.clip(fl.k_f * fal(sigma, fl.alpha, fl.delta), -fl.f_max, fl.f_max)
    rate = (2.0 * math.pi * freq * amp * np.cos(angle)) / (2.0 * math.pi * fl.freq_max * fl.amp_max)
    f = 2.0 * fl.f_max * rate**2 * np.sin(bias) / math.sin(fl.bias_max)
    return np.clip(f, -2.0 * fl.f_max, 2.0 * fl.f_max)


def disturbances(t: np.ndarray, specs: list[dict[str, Any]], dval: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic d (n, 3; earth) and matched wrench (n, 3; body) at times t (n,), deterministic types.

    ``dval`` (n, nd, 6) the drawn slots of each spec (``disturbances`` module docstring); the random
    types are covered by holding their drawn value as a constant.
    """
    n = t.shape[0]
    kin = np.zeros((n, 3))
    mat = np.zeros((n, 3))
    for k, spec in enumerate(specs):
        v0, v1, v2, direction = dval[:, k, 0], dval[:, k, 1], dval[:, k, 2], dval[:, k, 3]
        typ = spec["type"]
        if typ == "constant":
            val = v0
        elif typ == "step":
            val = np.where((t >= v1) & (t < v1 + v2), v0, 0.0)
        elif typ == "sinusoid":
            val = v0 * np.sin(2.0 * math.pi * v1 * t + v2)
        elif typ == "impulse":
            val = np.where((t >= v1) & (t < v1 + v2), v0 / v2, 0.0)
        else:
            raise ValueError(f"the reference covers deterministic disturbance types only, not {typ!r}")
        if spec["channel"] == "observation":
            continue
        target = kin if spec["channel"] == "kinematic" else mat
        if spec["axis"] in ("xy", "uv"):
            target[:, 0] += val * np.cos(direction)
            target[:, 1] += val * np.sin(direction)
        else:
            target[:, _AXIS[spec["axis"]]] += val
    return kin, mat


def body_accel(nu: np.ndarray, tau: np.ndarray, plant: np.ndarray) -> np.ndarray:
    """``nu' = M^-1 (tau - C(nu) nu - D(nu) nu)`` (paper eq. 4, SPEC 2), (n, 3) in m/s^2, rad/s^2.

    ``plant`` (n, 9) rows of ``PlantParams.as_array()``; ``C(nu) nu = [-m2 v r, m1 u r, (m2 - m1) u v]``,
    damping linear plus quadratic.
    """
    u, v, r = nu.T
    m1, m2, m6, d1, d2, d6, q1, q2, q6 = plant.T
    du = (m2 * v * r - (d1 + q1 * np.abs(u)) * u + tau[:, 0]) / m1
    dv = (-m1 * u * r - (d2 + q2 * np.abs(v)) * v + tau[:, 1]) / m2
    dr = ((m1 - m2) * u * v - (d6 + q6 * np.abs(r)) * r + tau[:, 2]) / m6
    return np.stack([du, dv, dr], axis=1)


def kinematics(eta: np.ndarray, nu: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``eta' = J(psi) nu + d`` (paper eq. 3, SPEC 2), (n, 3); ``d`` the kinematic disturbance, earth frame."""
    psi = eta[:, 2]
    ex, ey, er = body_to_earth_cs.py_func(np.cos(psi), np.sin(psi), nu[:, 0], nu[:, 1], nu[:, 2])
    return np.stack([ex, ey, er], axis=1) + d


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    w = np.remainder(a + math.pi, 2.0 * math.pi) - math.pi
    return np.where(w == -math.pi, math.pi, w)


def reward(s: np.ndarray, target: np.ndarray, tau_n: np.ndarray, prev_n: np.ndarray, config: TaskConfig) -> np.ndarray:
    """The env's reward (n,): ``-(w_pos min(|e|^2, bound^2) + w_psi e_psi^2 + w_effort |tau_n|^2 +
    w_rate |tau_n - tau_n,prev|^2) dt`` for an episode that goes on."""
    w = config.reward_weights
    err = target[:, :2] - s[:, :2]
    e_psi = np.remainder(target[:, 2] - s[:, 2] + math.pi, 2.0 * math.pi) - math.pi
    cost = (
        w["pos"] * np.minimum((err**2).sum(axis=1), POSITION_BOUND**2)
        + w["psi"] * e_psi**2
        + w["effort"] * (tau_n**2).sum(axis=1)
        + w["rate"] * ((tau_n - prev_n) ** 2).sum(axis=1)
    )
    return -cost * config.control_period


def step(
    before: dict[str, np.ndarray], actions: np.ndarray, config: TaskConfig, specs: list[dict[str, Any]] | None = None
) -> dict[str, np.ndarray]:
    """One control step of every env from copies of the kernel arrays taken before it.

    ``before``: ``state``, ``plant``, ``dval``, ``target`` (the ``EnvState`` fields). ``substeps``
    RK4 steps of ``h = dt / substeps`` with the flapping resolved (thrust and disturbances at the
    stage times); the step-mean thrust by Simpson's rule per substep. Returns the new pose and
    velocity ``eta_nu`` (n, 6), the carrier ``phases`` (n, 4) and phase ``offsets`` reached (n, 4),
    ``f_mean`` (n, 4), ``tau_mean`` (n, 3), ``reward`` (n,), the flipper ``params`` applied (n, 4, 4;
    the phase the offset reached) and the step-mean flapping power ``p_mean`` (n, 4), W.
    """
    fl = NOMINAL_FLIPPERS
    b = fl.allocation_matrix()
    specs = list(config.disturbances) if specs is None else specs
    dt, nsub = config.control_period, config.substeps
    h = dt / nsub
    params = flipper_params(actions, config.action_mode, config.thrust_model)
    state, plant = before["state"], before["plant"]
    start, reached, f_eff = continuous_phase(state, params, dt)
    applied = params.copy()
    applied[..., 2] = reached
    flapping = params.copy()  # the step's flapping: at the effective frequency, from the start offset
    flapping[..., 1] = f_eff
    angle0 = state[:, S_PHASE : S_PHASE + 4] + start
    omega = 2.0 * math.pi * f_eff

    def derivative(s: np.ndarray, since_start: float, t_abs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = thrust(config.thrust_model, flapping, angle0 + omega * since_start)
        kin, mat = disturbances(t_abs, specs, before["dval"])
        tau = f @ b.T + mat
        return np.concatenate([kinematics(s[:, :3], s[:, 3:], kin), body_accel(s[:, 3:], tau, plant)], axis=1), f

    s = state[:, :6].copy()
    t = state[:, S_T].copy()  # the substeps' clock, advanced by h as the kernel's is
    f_mean = np.zeros((state.shape[0], 4))
    for k in range(nsub):
        k1, f0 = derivative(s, k * h, t)
        k2, fm = derivative(s + 0.5 * h * k1, k * h + 0.5 * h, t + 0.5 * h)
        k3, _ = derivative(s + 0.5 * h * k2, k * h + 0.5 * h, t + 0.5 * h)
        k4, f1 = derivative(s + h * k3, k * h + h, t + h)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        f_mean += (f0 + 4.0 * fm + f1) / (6.0 * nsub)  # Simpson's rule over the substep
        t = t + h
    s[:, 2] = wrap(s[:, 2])
    tau_mean = f_mean @ b.T
    tau_n = tau_mean / fl.wrench_capacity()
    return {
        "eta_nu": s,
        "phases": np.remainder(state[:, S_PHASE : S_PHASE + 4] + 2.0 * math.pi * params[..., 1] * dt, 2.0 * math.pi),
        "offsets": reached,
        "f_mean": f_mean,
        "tau_mean": tau_mean,
        "reward": reward(s, before["target"], tau_n, state[:, S_PREV : S_PREV + 3], config),
        "params": applied,
        "p_mean": np.vectorize(flapping_power_mean)(params[..., 0], f_eff, angle0, dt, fl.power_coefficient),
    }
