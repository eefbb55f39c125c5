"""Metrics: pure functions of one recorded trajectory (the runner's format, see ``ubvms_gym.eval.rollout``).

Notation: ``t_k`` the recorded times (s), ``dt`` the control period, ``e_k`` the true earth-frame
position error ``|[e_x, e_y]|`` (m), ``e_psi`` the wrapped heading error (rad), ``tau_k`` the step's
mean body wrench (N, N, N m), ``F_k`` the flipper forces (N). Sums over steps k = 1..T.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Trajectory = dict[str, Any]
TOLERANCE = 0.05  # m: the pose-error band that counts as "on target" (SPEC section 7)


def _pos_err(traj: Trajectory) -> np.ndarray:
    return np.hypot(traj["pose_error"][:, 0], traj["pose_error"][:, 1])


def episode_return(traj: Trajectory) -> float:
    """``sum_k r_k``: the env's return (minus the time integral of its cost)."""
    return float(np.sum(traj["reward"]))


def iae(traj: Trajectory) -> float:
    """Integral of absolute position error, ``sum_{k>=1} e_k dt`` (m s)."""
    return float(np.sum(_pos_err(traj)[1:]) * traj["dt"])


def rms_position(traj: Trajectory) -> float:
    """RMS position error, ``sqrt(mean_{k>=1} e_k^2)`` (m)."""
    return float(np.sqrt(np.mean(_pos_err(traj)[1:] ** 2)))


def rms_heading(traj: Trajectory) -> float:
    """RMS heading error, ``sqrt(mean_{k>=1} e_psi_k^2)`` (rad)."""
    return float(np.sqrt(np.mean(traj["pose_error"][1:, 2] ** 2)))


def max_deviation(traj: Trajectory) -> float:
    """Largest position error after the disturbance onset (or after 5 s without one), ``max e_k`` (m).

    Measured from the onset so the initial approach to the target does not count as deviation.
    """
    t0 = traj.get("onset")
    t0 = 5.0 if t0 is None or not math.isfinite(t0) else t0
    mask = traj["t"] >= t0
    return float(np.max(_pos_err(traj)[mask])) if mask.any() else math.nan


def recovery_time(traj: Trajectory, tol: float = TOLERANCE) -> float:
    """Seconds from the disturbance onset until ``e_k < 0.05 m`` holds to its end (s; inf if never: not in means).

    The window is ``[onset, offset)`` (offset = the episode end if the disturbance persists).
    0 if the error never leaves the band; ``inf`` if it is out of the band at the window's end;
    NaN for a trajectory without an onset.
    """
    onset = traj.get("onset")
    if onset is None or not math.isfinite(onset):
        return math.nan
    offset = traj.get("offset")
    offset = math.inf if offset is None else offset
    t = traj["t"]
    window = (t >= onset) & (t < offset)
    if not window.any():
        return math.nan
    outside = window & (_pos_err(traj) >= tol)
    if not outside.any():
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    if last + 1 >= len(t) or not window[last + 1]:
        return math.inf
    return float(t[last + 1] - onset)


def control_energy(traj: Trajectory) -> float:
    """Flipper effort, ``sum_k sum_i F_{k,i}^2 dt`` (N^2 s)."""
    return float(np.sum(traj["flipper_forces"] ** 2) * traj["dt"])


def chattering(traj: Trajectory) -> float:
    """Total variation of the wrench per second, ``sum_{k>=2} |tau_k - tau_{k-1}|_1 / (T dt)`` (N/s)."""
    tau = traj["wrench"]
    if len(tau) < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(tau, axis=0))) / (len(tau) * traj["dt"]))


def failed(traj: Trajectory) -> float:
    """1.0 if the episode terminated (diverged or left the 5 m bound), else 0.0; its mean is the failure rate."""
    return 1.0 if traj["terminated"] else 0.0


#: Metric name -> (function, better is "higher" or "lower", unit).
METRICS: dict[str, tuple[Any, str, str]] = {
    "return": (episode_return, "higher", ""),
    "iae": (iae, "lower", "m s"),
    "rms_pos": (rms_position, "lower", "m"),
    "rms_psi": (rms_heading, "lower", "rad"),
    "max_dev": (max_deviation, "lower", "m"),
    "recovery": (recovery_time, "lower", "s"),
    "energy": (control_energy, "lower", "N^2 s"),
    "chattering": (chattering, "lower", "N/s"),
    "failure": (failed, "lower", ""),
}


def evaluate(traj: Trajectory) -> dict[str, float]:
    """Every metric of ``METRICS`` for one trajectory."""
    return {name: fn(traj) for name, (fn, _, _) in METRICS.items()}
