"""Metrics: pure functions of one ``Trajectory``, the one definition the leaderboard, the reproduction and the plots use.

Notation: ``t_k = k dt`` the sample times (s), ``e_k = |[e_x, e_y]|`` the true earth-frame position
error (m), ``e_psi`` the wrapped heading error (rad), ``tau_k`` the step's mean body wrench
(N, N, N m), ``F_k`` the flipper forces (N), ``P_k`` the flippers' step-mean flapping power (W).

Which samples count: ``e_k`` for k = 1..T, the states the policy produced; ``e_0`` is the task's
initial condition, the same for every entrant. A window ``[start, end)`` (s) restricts them to
``start <= t_k < end`` (both optional; 1 ns of slack absorbs the rounding of accumulated time), and
every windowed metric is the whole-episode metric restricted to those samples.

IAE quadrature: the right-endpoint rule ``sum_k e_k dt``, each step charged the error it ends in.
The env's reward is the same right-endpoint sum over k >= 1, so IAE and the return's position term
weigh the same samples, and the rule splits exactly over adjacent windows. (A trapezoid would add
``dt (e_0 - e_T) / 2``: half a step of the initial error, which the policy cannot change.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from ubvms_gym.eval.trajectory import Trajectory, as_trajectory

#: m: the position-error band that counts as "on target" (SPEC section 7).
TOLERANCE = 0.05
#: s: slack on window edges, far below dt and far above the rounding of summed time steps.
_EDGE = 1e-9


def position_error(traj: Trajectory) -> np.ndarray:
    """``e_k = |[e_x, e_y]|`` for k = 0..T, (T+1,) m."""
    err = as_trajectory(traj).pose_error
    return np.hypot(err[:, 0], err[:, 1])


def _in(t: np.ndarray, start: float | None, end: float | None) -> np.ndarray:
    lo = -math.inf if start is None else start - _EDGE
    hi = math.inf if end is None else end - _EDGE
    return (t >= lo) & (t < hi)


def window(traj: Trajectory, start: float | None = None, end: float | None = None) -> np.ndarray:
    """Boolean mask (T+1,) of the metric samples: k >= 1 and ``start <= t_k < end`` (s; None: open)."""
    t = as_trajectory(traj).t
    mask = _in(t, start, end)
    mask[0] = False
    return mask


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def _settle(t: np.ndarray, x: np.ndarray, tol: float) -> float:
    """Earliest ``t_k`` from which ``|x| < tol`` holds to the last sample (s); inf if the last is out; NaN if empty."""
    if not len(t):
        return math.nan
    bad = np.flatnonzero(np.abs(x) >= tol)
    if not len(bad):
        return float(t[0])
    return math.inf if bad[-1] + 1 >= len(t) else float(t[bad[-1] + 1])


def episode_return(traj: Trajectory) -> float:
    """``sum_k r_k``: the env's return (minus the time integral of its cost)."""
    return float(np.sum(as_trajectory(traj).reward))


def iae(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """Integral of absolute position error, ``sum_{k>=1} e_k dt`` (m s), over the window's samples."""
    tr = as_trajectory(traj)
    return float(np.sum(position_error(tr)[window(tr, start, end)]) * tr.dt)


def rms_position(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """RMS position error, ``sqrt(mean_{k>=1} e_k^2)`` (m), over the window's samples."""
    return _rms(position_error(traj)[window(traj, start, end)])


def rms_heading(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """RMS heading error, ``sqrt(mean_{k>=1} e_psi_k^2)`` (rad), over the window's samples."""
    tr = as_trajectory(traj)
    return _rms(tr.pose_error[window(tr, start, end), 2])


def _onset(tr: Trajectory) -> float | None:
    return tr.onset if tr.onset is not None and math.isfinite(tr.onset) else None


def max_deviation(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """Largest position error after the disturbance onset (or after 5 s without one), ``max e_k`` (m).

    Measured from the onset so the initial approach to the target does not count as deviation;
    ``start`` / ``end`` (s) give another window (``start=0``: the whole episode).
    """
    tr = as_trajectory(traj)
    if start is None:
        start = _onset(tr) if _onset(tr) is not None else 5.0
    e = position_error(tr)[window(tr, start, end)]
    return float(np.max(e)) if len(e) else math.nan


def settling_time(
    traj: Trajectory, tol: float = TOLERANCE, start: float | None = None, end: float | None = None
) -> float:
    """Earliest sample time from which ``e_k < tol`` holds for every window sample after it (s since the reset).

    ``inf`` if the error is out of the band at the window's last sample; NaN for an empty window.
    """
    tr = as_trajectory(traj)
    mask = window(tr, start, end)
    return _settle(tr.t[mask], position_error(tr)[mask], tol)


def recovery_time(traj: Trajectory, tol: float = TOLERANCE) -> float:
    """Seconds from the disturbance onset until ``e_k < 0.05 m`` holds to its end (s; inf if never: not in means).

    The window is ``[onset, offset)`` (offset = the episode end if the disturbance persists).
    0 if the error never leaves the band; ``inf`` if it is out of the band at the window's end;
    NaN for a trajectory without an onset.
    """
    tr = as_trajectory(traj)
    onset = _onset(tr)
    if onset is None:
        return math.nan
    return settling_time(tr, tol, onset, tr.offset) - onset


def recovery_after_peak(traj: Trajectory, tol: float = TOLERANCE) -> float:
    """Seconds from the peak deviation in ``[onset, offset)`` until ``e_k < tol`` holds to the window's end (s).

    The paper's reading of its figure 3. Whenever the error leaves the band, ``onset +
    recovery_time`` and ``t_peak + recovery_after_peak`` are the same instant; 0 if it never
    leaves; inf if it is out of the band at the end; NaN without an onset.
    """
    tr = as_trajectory(traj)
    onset = _onset(tr)
    mask = window(tr, onset, tr.offset) if onset is not None else np.zeros(len(tr.t), dtype=bool)
    if not mask.any():
        return math.nan
    t_peak = float(tr.t[mask][np.argmax(position_error(tr)[mask])])
    return settling_time(tr, tol, t_peak, tr.offset) - t_peak


def time_of_peak(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """Sample time (s) of the largest ``e_k`` in the window (NaN for an empty one)."""
    tr = as_trajectory(traj)
    mask = window(tr, start, end)
    return float(tr.t[mask][np.argmax(position_error(tr)[mask])]) if mask.any() else math.nan


def observer_error(traj: Trajectory, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(t_k, d_hat_k - d_k)`` for k = 0..T-1 on one earth axis (0 x, 1 y: m/s; 2 psi: rad/s).

    ``d_hat_k`` is the estimate from the observation at ``t_k``. Raises ValueError without ``d_hat``.
    """
    tr = as_trajectory(traj)
    if tr.d_hat is None:
        raise ValueError(f"trajectory of {tr.entrant or 'this policy'!r} has no d_hat (the policy has no observer)")
    n = len(tr.d_hat)
    return tr.t[:n], tr.d_hat[:, axis] - tr.disturbance[:n, axis]


def observer_settling_time(
    traj: Trajectory, tol: float, start: float | None = None, end: float | None = None, axis: int = 0
) -> float:
    """Earliest ``t_k`` in ``[start, end)`` from which ``|d_hat - d| < tol`` holds to the window's end (s)."""
    t, err = observer_error(traj, axis)
    m = _in(t, start, end)
    return _settle(t[m], err[m], tol)


def observer_rms_error(traj: Trajectory, start: float | None = None, end: float | None = None, axis: int = 0) -> float:
    """RMS of ``d_hat_k - d_k`` over ``start <= t_k < end`` (m/s or rad/s)."""
    t, err = observer_error(traj, axis)
    return _rms(err[_in(t, start, end)])


def observer_max_error(traj: Trajectory, start: float | None = None, end: float | None = None, axis: int = 0) -> float:
    """Largest ``|d_hat_k - d_k|`` over ``start <= t_k < end`` (m/s or rad/s; NaN for an empty window)."""
    t, err = observer_error(traj, axis)
    e = np.abs(err[_in(t, start, end)])
    return float(e.max()) if len(e) else math.nan


def control_energy(traj: Trajectory) -> float:
    """Flipper effort, ``sum_k sum_i F_{k,i}^2 dt`` (N^2 s)."""
    tr = as_trajectory(traj)
    return float(np.sum(tr.flipper_forces**2) * tr.dt)


def flapping_energy(traj: Trajectory) -> float:
    """Mechanical energy of the flippers' flapping, ``sum_k sum_i P_{k,i} dt`` (J); NaN if not recorded.

    ``P_{k,i}`` the step-mean flapping power of flipper i (``Trajectory.flipper_power``, W), so the
    sum is the energy's exact integral; NaN for a trajectory recorded before the power existed.
    """
    tr = as_trajectory(traj)
    if tr.flipper_power is None:
        return math.nan
    return float(np.sum(tr.flipper_power) * tr.dt)


def mean_flapping_power(traj: Trajectory) -> float:
    """Mean mechanical power of the four flippers' flapping together, ``flapping_energy / (T dt)`` (W)."""
    tr = as_trajectory(traj)
    return flapping_energy(tr) / (tr.steps * tr.dt) if tr.steps else math.nan


def chattering(traj: Trajectory) -> float:
    """Total variation of the wrench per second, ``sum_{k>=2} |tau_k - tau_{k-1}|_1 / (T dt)`` (N/s)."""
    tr = as_trajectory(traj)
    tau = tr.wrench
    if len(tau) < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(tau, axis=0))) / (len(tau) * tr.dt))


def along_cross(error: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Along- and cross-track components (m) of position errors ``error`` (..., 2) (target - eta,
    earth frame, m): on the unit tangent ``velocity / |velocity|`` of the reference's velocity
    (..., 2) (earth, m/s) and on its left normal; the tangent is +x where the reference stands still."""
    vx, vy = np.asarray(velocity[..., 0], dtype=np.float64), np.asarray(velocity[..., 1], dtype=np.float64)
    speed = np.hypot(vx, vy)
    tx, ty = (
        np.divide(vx, speed, out=np.ones_like(vx), where=speed > 0),
        np.divide(vy, speed, out=np.zeros_like(vy), where=speed > 0),
    )
    ex, ey = error[..., 0], error[..., 1]
    return ex * tx + ey * ty, -ex * ty + ey * tx


def along_cross_track(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Along- and cross-track components (T+1,) of the position error: ``along_cross`` of ``target -
    eta`` with the reference's velocity from the track observation's columns 15-16; ValueError for a
    trajectory without the track observation."""
    tr = as_trajectory(traj)
    if tr.obs.shape[1] < 21:
        raise ValueError(
            f"along/cross-track errors need a UBVMS-Track-v0 trajectory (obs >= 21 columns), got {tr.obs.shape[1]}"
        )
    return along_cross(tr.pose_error[:, :2], tr.obs[:, 15:17])


def rms_along_track(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """RMS along-track error (m): the error's component along the reference's direction of travel
    (positive: the reference is ahead), over the window's samples; track task only."""
    tr = as_trajectory(traj)
    return _rms(along_cross_track(tr)[0][window(tr, start, end)])


def rms_cross_track(traj: Trajectory, start: float | None = None, end: float | None = None) -> float:
    """RMS cross-track error (m): the error's component across the reference's direction of travel
    (positive: the reference is to the left of travel), over the window's samples; track task only."""
    tr = as_trajectory(traj)
    return _rms(along_cross_track(tr)[1][window(tr, start, end)])


def max_tracking_error(traj: Trajectory, start: float | None = 5.0, end: float | None = None) -> float:
    """Largest position error to the moving reference, ``max e_k`` (m), from ``start`` (default 5 s,
    after the approach from the start offset) to ``end``."""
    tr = as_trajectory(traj)
    e = position_error(tr)[window(tr, start, end)]
    return float(np.max(e)) if len(e) else math.nan


def failed(traj: Trajectory) -> float:
    """1.0 if the episode terminated (diverged or left the 5 m bound), else 0.0; its mean is the failure rate."""
    return 1.0 if as_trajectory(traj).terminated else 0.0


#: Metric name -> (function, better is "higher" or "lower", unit): the leaderboard's columns.
METRICS: dict[str, tuple[Callable[[Trajectory], float], str, str]] = {
    "return": (episode_return, "higher", ""),
    "iae": (iae, "lower", "m s"),
    "rms_pos": (rms_position, "lower", "m"),
    "rms_psi": (rms_heading, "lower", "rad"),
    "max_dev": (max_deviation, "lower", "m"),
    "recovery": (recovery_time, "lower", "s"),
    "energy": (control_energy, "lower", "N^2 s"),
    "flapping_energy": (flapping_energy, "lower", "J"),
    "chattering": (chattering, "lower", "N/s"),
    "failure": (failed, "lower", ""),
}


#: Metrics a flapping track of the leaderboard adds to ``METRICS`` (the default track has no flapping).
FLAPPING_METRICS: dict[str, tuple[Callable[[Trajectory], float], str, str]] = {
    "flapping_power": (mean_flapping_power, "lower", "W"),
}


#: The track task's columns: ``METRICS`` without those of a disturbance onset (max_dev, recovery),
#: with the tracking errors instead.
TRACK_METRICS: dict[str, tuple[Callable[[Trajectory], float], str, str]] = {
    **{k: METRICS[k] for k in ("return", "iae", "rms_pos", "rms_psi")},
    "max_track": (max_tracking_error, "lower", "m"),
    "rms_along": (rms_along_track, "lower", "m"),
    "rms_cross": (rms_cross_track, "lower", "m"),
    **{k: METRICS[k] for k in ("energy", "flapping_energy", "chattering", "failure")},
}


#: s: the intervention task's hold metrics start here, after the approach from the drawn start
#: (as ``max_deviation`` without an onset and ``max_tracking_error``).
HOLD_START = 5.0


def hold_position(traj: Trajectory) -> float:
    """RMS position error from ``HOLD_START`` (5 s) to the end (m): the station kept while the arm
    works, without the approach from the drawn start that dominates ``rms_pos``."""
    return rms_position(traj, start=HOLD_START)


def hold_heading(traj: Trajectory) -> float:
    """RMS heading error from ``HOLD_START`` (5 s) to the end (rad), as ``hold_position``."""
    return rms_heading(traj, start=HOLD_START)


#: The intervention task's columns: ``METRICS`` without ``recovery`` (its scenarios have no
#: disturbance onset; ``max_dev`` is then from 5 s), with the hold errors from 5 s on after
#: ``rms_psi``: the whole-episode ones are dominated by the approach from a start up to 0.7 m away.
INTERVENTION_METRICS: dict[str, tuple[Callable[[Trajectory], float], str, str]] = {
    **{k: METRICS[k] for k in ("return", "iae", "rms_pos", "rms_psi")},
    "hold_pos": (hold_position, "lower", "m"),
    "hold_psi": (hold_heading, "lower", "rad"),
    **{k: METRICS[k] for k in ("max_dev", "energy", "flapping_energy", "chattering", "failure")},
}


def evaluate(
    traj: Trajectory, metrics: Mapping[str, tuple[Callable[[Trajectory], float], str, str]] = METRICS
) -> dict[str, float]:
    """Every metric of ``metrics`` (default ``METRICS``) for one trajectory."""
    tr = as_trajectory(traj)
    return {name: fn(tr) for name, (fn, _, _) in metrics.items()}


__all__ = [
    "FLAPPING_METRICS",
    "HOLD_START",
    "INTERVENTION_METRICS",
    "METRICS",
    "TOLERANCE",
    "TRACK_METRICS",
    "Trajectory",
    "along_cross",
    "along_cross_track",
    "chattering",
    "control_energy",
    "episode_return",
    "evaluate",
    "failed",
    "flapping_energy",
    "hold_heading",
    "hold_position",
    "iae",
    "max_deviation",
    "max_tracking_error",
    "mean_flapping_power",
    "observer_error",
    "observer_max_error",
    "observer_rms_error",
    "observer_settling_time",
    "position_error",
    "recovery_after_peak",
    "recovery_time",
    "rms_along_track",
    "rms_cross_track",
    "rms_heading",
    "rms_position",
    "settling_time",
    "time_of_peak",
    "window",
]
