"""Reproduce the seed's figures 3-8 and claims C1-C4 (SPEC section 7) through the env.

``python -m baselines.reproduce --out docs/reproduction`` runs every baseline once on the seed's
scenarios ``paper_s1`` (constant current 0.5 m/s from 4.5 s to 8.5 s) and ``paper_s2`` (sinusoidal
current, amplitude 0.5 m/s, 0.5 rad/s), each 12 s, and writes:

- ``fig3_s1_dobc_vs_antsmc.png`` ... ``fig8_s2_observer.png``: the seed's six figures;
- ``claims.json``: per claim the numbers behind it, the thresholds and ``"pass"``; per scenario
  and controller the metrics (recovery time, deviation, IAE, peak input, observer error);
- ``claims.md``: the same as markdown tables (generated from ``claims.json``).

Action mode ``wrench`` (default): the seed's control input is the force tau itself and gives no
actuator data; in wrench mode the env realises tau through the same allocation, 10 N per-flipper
saturation and (exact, ``fal``) thrust inversion as flipper mode, which gives identical
trajectories (``--action-mode flipper`` checks it) without the flipper parameterisation in the way.
The controllers read only observations; this script alone reads ``info`` (true error and
disturbance) to score them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.sim import scenarios

#: Every registered controller is run; the seed's three (and their comparisons) are judged.
CONTROLLERS: tuple[str, ...] = tuple(baselines.available())
LABELS: dict[str, str] = {name: e.label for name, e in baselines.REGISTRY.items()}
#: SPEC 7: "returned to the target" means |e| below this, m.
TOL_POSITION = 0.05
#: C1: the DOBC-ANTSMC must be back within TOL_POSITION by this time (SPEC 7: 8.2-8.5 s), s.
C1_DEADLINE = 8.2
#: C3: observer counts as converged once |d_hat - d| stays below this (5 % of 0.5 m/s), m/s.
TOL_OBSERVER = 0.025
#: C3: bound on the convergence time after the onset of the constant current, s.
C3_MAX_CONVERGENCE = 1.0
#: C3: bound on the RMS tracking error of the sinusoid after 3 s (10 % of its amplitude), m/s.
C3_MAX_RMS_SINUSOID = 0.05
#: S2: deviation statistics start here, after the initial 1 m approach, s.
S2_STEADY_FROM = 4.0
#: S2: observer statistics start here, after its initial transient, s.
S2_OBSERVER_FROM = 3.0


@dataclass
class Run:
    """One episode's record; rows are control steps from the reset (t = 0) on."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)  # true earth x, m
    err: list[float] = field(default_factory=list)  # true planar position error |target - p|, m
    d: list[float] = field(default_factory=list)  # true kinematic d on x, m/s
    d_hat: list[float] = field(default_factory=list)  # observer estimate on x, m/s (nan without)
    tau: list[float] = field(default_factory=list)  # realised step-mean surge wrench, N
    tau_cmd: list[float] = field(default_factory=list)  # commanded surge wrench before saturation, N

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


SMC_CONTROLLERS = tuple(n for n, e in baselines.REGISTRY.items() if e.gains is baselines.SMCGains)


def run_episode(scenario: str, controller: str, action_mode: str, seed: int = 0, **gains: Any) -> dict[str, np.ndarray]:
    """Run ``controller`` on ``scenario`` for the scenario's duration; returns the record arrays."""
    env = gym.make("UBVMS-Station-v0", scenario=scenario, action_mode=action_mode)
    ctrl = baselines.make(controller, env, **gains)
    has_observer = bool(getattr(ctrl, "observer", False))
    obs, info = env.reset(seed=seed)
    rec = Run()
    target_x = float(obs[6])
    tau, cmd = math.nan, math.nan  # row k: the step that ended at t_k (none at the reset)
    done = False
    while True:
        # predict first, so d_hat of row k is the estimate from the observation at t_k.
        action, _ = ctrl.predict(obs)
        e = info["pose_error"]
        rec.t.append(info["time"])
        rec.x.append(target_x - float(e[0]))
        rec.err.append(math.hypot(float(e[0]), float(e[1])))
        rec.d.append(float(info["disturbance"][0]))
        rec.d_hat.append(float(ctrl.d_hat[0, 0]) if has_observer else math.nan)  # type: ignore[attr-defined]
        rec.tau.append(tau)
        rec.tau_cmd.append(cmd)
        if done:
            break
        cmd = float(ctrl.tau_command[0, 0])
        obs, _, term, trunc, info = env.step(action)
        tau = float(info["wrench"][0])
        done = term or trunc
    env.close()
    return rec.arrays()


# ----------------------------------------------------------------------------------------------
# Metrics


def _iae(t: np.ndarray, e: np.ndarray, lo: float = -math.inf, hi: float = math.inf) -> float:
    """Integral of |e| dt over [lo, hi] (trapezoid on the control grid), m s."""
    m = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    tt, ee = t[m], np.abs(e[m])
    return float(np.sum(0.5 * (ee[1:] + ee[:-1]) * np.diff(tt)))


def _settle_time(t: np.ndarray, e: np.ndarray, tol: float, lo: float, hi: float) -> float | None:
    """Earliest time in [lo, hi) from which |e| < tol holds up to hi, s; None if never."""
    m = (t >= lo - 1e-9) & (t < hi - 1e-9)
    tt, ee = t[m], np.abs(e[m])
    if not len(tt) or ee[-1] >= tol:
        return None
    bad = np.flatnonzero(ee >= tol)
    return float(tt[0] if not len(bad) else tt[bad[-1] + 1])


def _r(v: float | None, nd: int = 4) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), nd)


def window_of(scenario: str) -> tuple[float, float, float]:
    """(onset, end, duration) of the scenario's disturbance, s (sinusoid: the whole run)."""
    sc = scenarios.load(scenario)
    spec = sc["disturbances"][0]
    if spec["type"] == "step":
        return float(spec["start"]), float(spec["start"] + spec["duration"]), float(sc["duration"])
    return 0.0, float(sc["duration"]), float(sc["duration"])


def metrics(scenario: str, r: dict[str, np.ndarray]) -> dict[str, Any]:
    """The numbers behind the claims for one run (see ``claims.json["definitions"]``)."""
    t, e = r["t"], r["err"]
    onset, end, dur = window_of(scenario)
    tau, cmd = r["tau"][1:], r["tau_cmd"][1:]  # row 0 is the reset
    out: dict[str, Any] = {
        "iae": _r(_iae(t, e)),
        "peak_tau_command": _r(float(np.nanmax(np.abs(cmd))), 2),
        "peak_tau_applied": _r(float(np.nanmax(np.abs(tau))), 2),
        "mean_abs_tau_applied": _r(float(np.nanmean(np.abs(tau))), 2),
        "mean_abs_tau_rate": _r(float(np.nanmean(np.abs(np.diff(tau)))), 2),
    }
    if scenario == "paper_s1":
        in_dist = (t >= onset) & (t < end)
        k_peak = int(np.argmax(np.where(in_dist, e, -1.0)))
        rec = _settle_time(t, e, TOL_POSITION, t[k_peak], end)
        out.update(
            settle_time_initial=_r(_settle_time(t, e, TOL_POSITION, 0.0, onset), 3),
            max_dev_disturbance=_r(float(e[in_dist].max())),
            time_of_max_dev=_r(float(t[k_peak]), 3),
            recovery_time=_r(rec, 3),
            recovery_after_onset=_r(None if rec is None else rec - onset, 3),
            offset_at_end=_r(float(e[in_dist][-1])),
            iae_disturbance=_r(_iae(t, e, onset, end)),
        )
        if np.isfinite(r["d_hat"]).any():
            err = r["d_hat"] - r["d"]
            conv = _settle_time(t, err, TOL_OBSERVER, onset, end)
            m = (t >= (conv if conv is not None else end)) & (t < end)
            out.update(
                observer_convergence_after_onset=_r(None if conv is None else conv - onset, 3),
                observer_max_error_after_convergence=_r(float(np.abs(err[m]).max()) if m.any() else None),
                observer_rms_error_after_convergence=_r(float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else None),
            )
    else:
        steady = t >= S2_STEADY_FROM
        out.update(
            settle_time_initial=_r(_settle_time(t, e, TOL_POSITION, 0.0, dur + 1.0), 3),
            max_dev_steady=_r(float(e[steady].max())),
            iae_steady=_r(_iae(t, e, S2_STEADY_FROM, dur)),
        )
        if np.isfinite(r["d_hat"]).any():
            err = (r["d_hat"] - r["d"])[t >= S2_OBSERVER_FROM]
            out.update(
                observer_max_error=_r(float(np.abs(err).max())),
                observer_rms_error=_r(float(np.sqrt(np.mean(err**2)))),
            )
    return out


def _lt(a: float | None, b: float | None) -> bool:
    """a < b where None means 'never' (infinitely late)."""
    if a is None:
        return False
    return b is None or a < b


def judge(m: dict[str, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """Claims C1-C4 of SPEC 7 from the metrics ``m[scenario][controller]``."""
    s1, s2 = m["paper_s1"], m["paper_s2"]
    a1, o1, n1 = s1["dobc_antsmc"], s1["antsmc"], s1["dobc_ntsmc"]
    a2, o2, n2 = s2["dobc_antsmc"], s2["antsmc"], s2["dobc_ntsmc"]
    onset, end, _ = window_of("paper_s1")
    c1 = {
        "claim": "S1: DOBC-ANTSMC returns to the target while the current still acts; ANTSMC alone keeps an offset until it ends.",
        "seed": "returns at about 7 s (figure 3)",
        "criterion": f"DOBC-ANTSMC |e| < {TOL_POSITION} m from some t <= {C1_DEADLINE} s to {end} s; ANTSMC |e| >= {TOL_POSITION} m at {end} s",
        "dobc_antsmc_recovery_time": a1["recovery_time"],
        "dobc_antsmc_max_dev": a1["max_dev_disturbance"],
        "antsmc_offset_at_end": o1["offset_at_end"],
        "antsmc_recovery_time": o1["recovery_time"],
        "pass": a1["recovery_time"] is not None
        and a1["recovery_time"] <= C1_DEADLINE
        and o1["offset_at_end"] >= TOL_POSITION,
    }
    c2_checks = {
        "initial_convergence_faster": _lt(a1["settle_time_initial"], n1["settle_time_initial"]),
        "recovery_faster": _lt(a1["recovery_time"], n1["recovery_time"]),
        "max_dev_smaller": a1["max_dev_disturbance"] < n1["max_dev_disturbance"],
        "input_larger": a1["peak_tau_command"] > n1["peak_tau_command"],
    }
    c2 = {
        "claim": "S1: DOBC-ANTSMC converges faster and deviates less than DOBC-NTSMC, with a somewhat larger input.",
        "seed": "figure 4",
        "criterion": "settling from the 1 m start, recovery after onset and max deviation smaller; peak commanded surge force larger",
        "settle_time_initial": {"dobc_antsmc": a1["settle_time_initial"], "dobc_ntsmc": n1["settle_time_initial"]},
        "recovery_time": {"dobc_antsmc": a1["recovery_time"], "dobc_ntsmc": n1["recovery_time"]},
        "max_dev_disturbance": {"dobc_antsmc": a1["max_dev_disturbance"], "dobc_ntsmc": n1["max_dev_disturbance"]},
        "peak_tau_command": {"dobc_antsmc": a1["peak_tau_command"], "dobc_ntsmc": n1["peak_tau_command"]},
        "peak_tau_applied": {"dobc_antsmc": a1["peak_tau_applied"], "dobc_ntsmc": n1["peak_tau_applied"]},
        "checks": c2_checks,
        "pass": all(c2_checks.values()),
    }
    conv = a1.get("observer_convergence_after_onset")
    c3_checks = {
        "constant_converges": conv is not None and conv <= C3_MAX_CONVERGENCE,
        "constant_error_small": (a1.get("observer_max_error_after_convergence") or math.inf) < TOL_OBSERVER,
        "sinusoid_followed": (a2.get("observer_rms_error") or math.inf) <= C3_MAX_RMS_SINUSOID,
    }
    c3 = {
        "claim": "The observer tracks the constant disturbance in finite time and follows the sinusoid.",
        "seed": "figures 5 and 8",
        "criterion": (
            f"S1: |d_hat - d| < {TOL_OBSERVER} m/s from at most {C3_MAX_CONVERGENCE} s after onset to the end of the current; "
            f"S2: RMS |d_hat - d| <= {C3_MAX_RMS_SINUSOID} m/s after {S2_OBSERVER_FROM} s"
        ),
        "s1_convergence_after_onset": conv,
        "s1_max_error_after_convergence": a1.get("observer_max_error_after_convergence"),
        "s1_rms_error_after_convergence": a1.get("observer_rms_error_after_convergence"),
        "s2_rms_error": a2.get("observer_rms_error"),
        "s2_max_error": a2.get("observer_max_error"),
        "checks": c3_checks,
        "pass": all(c3_checks.values()),
    }
    c4_checks = {
        "dobc_reduces_deviation_vs_antsmc": a2["max_dev_steady"] < o2["max_dev_steady"] and a2["iae"] < o2["iae"],
        "beats_dobc_ntsmc_iae": a2["iae"] < n2["iae"],
        "converges_faster_than_dobc_ntsmc": _lt(a2["settle_time_initial"], n2["settle_time_initial"]),
    }
    c4 = {
        "claim": "S2: DOBC reduces the deviation compared with ANTSMC alone, and beats DOBC-NTSMC.",
        "seed": "figures 6 and 7",
        "criterion": (
            f"max |e| after {S2_STEADY_FROM} s and IAE below ANTSMC's; IAE and settling time from the start below DOBC-NTSMC's"
        ),
        "max_dev_steady": {k: s2[k]["max_dev_steady"] for k in ("dobc_antsmc", "antsmc", "dobc_ntsmc")},
        "iae": {k: s2[k]["iae"] for k in ("dobc_antsmc", "antsmc", "dobc_ntsmc")},
        "settle_time_initial": {k: s2[k]["settle_time_initial"] for k in ("dobc_antsmc", "antsmc", "dobc_ntsmc")},
        "checks": c4_checks,
        "note": "after settling both DOBCs hold within a few mm (the sign(s) chattering); the difference is in the approach",
        "pass": all(c4_checks.values()),
    }
    return {"C1": c1, "C2": c2, "C3": c3, "C4": c4}


DEFINITIONS: dict[str, str] = {
    "e": "true planar position error |target - p| (m) at the control steps, from info['pose_error']",
    "iae": "integral of |e| dt over the whole 12 s run, m s",
    "settle_time_initial": f"time from which |e| < {TOL_POSITION} m holds (S1: until the onset; S2: to the end), s",
    "max_dev_disturbance": "S1: max |e| while the current acts (4.5-8.5 s), m",
    "recovery_time": f"S1: earliest time after the peak deviation from which |e| < {TOL_POSITION} m holds until 8.5 s, s",
    "offset_at_end": "S1: |e| at the last control step before the current stops, m",
    "max_dev_steady": f"S2: max |e| from {S2_STEADY_FROM} s on, m",
    "peak_tau_command": "max |commanded surge force| before saturation (the seed's 'calculated control input'), N",
    "peak_tau_applied": "max |realised step-mean surge force| (the flippers saturate at 28.3 N), N",
    "mean_abs_tau_rate": "mean |change of the realised surge force| per 0.05 s step (chattering), N",
    "observer_convergence_after_onset": f"S1: time after 4.5 s from which |d_hat - d| < {TOL_OBSERVER} m/s holds until 8.5 s, s",
    "observer_rms_error": f"S2: RMS of d_hat - d from {S2_OBSERVER_FROM} s on, m/s",
}


# ----------------------------------------------------------------------------------------------
# Figures

_COLOR = {name: e.colour for name, e in baselines.REGISTRY.items()}


def _moving_mean(y: np.ndarray, k: int) -> np.ndarray:
    """Centred k-sample mean ignoring NaNs (the reset row) and shortening at the ends."""
    ok = np.isfinite(y)
    w = np.ones(k)
    return np.convolve(np.where(ok, y, 0.0), w, mode="same") / np.maximum(
        np.convolve(ok.astype(float), w, mode="same"), 1.0
    )


def _shade(ax: Any, scenario: str, label: bool) -> None:
    if scenario == "paper_s1":
        onset, end, _ = window_of(scenario)
        ax.axvspan(onset, end, color="0.9", zorder=0, label="current 0.5 m/s" if label else None)


def figure_compare(
    path: Path, scenario: str, runs: dict[str, dict[str, np.ndarray]], pair: tuple[str, str], title: str, cap: float
) -> None:
    """Position and control input of two controllers (seed figures 3, 4, 6, 7)."""
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 5.6), sharex=True, constrained_layout=True)
    _shade(ax1, scenario, True)
    _shade(ax2, scenario, False)
    target = runs[pair[0]]["x"][0] + runs[pair[0]]["err"][0]
    ax1.axhline(target, color="k", lw=0.8, ls=":", label="target")
    for name in pair:
        r = runs[name]
        ax1.plot(r["t"], r["x"], color=_COLOR[name] if name == pair[0] else "tab:blue", lw=1.6, label=LABELS[name])
    ax1.set_ylabel("x (m)")
    ax1.legend(loc="lower right", fontsize=8)
    ax1.set_title(title, fontsize=10)
    for name in pair:
        r = runs[name]
        col = _COLOR[name] if name == pair[0] else "tab:blue"
        ax2.plot(r["t"], r["tau"], color=col, lw=0.6, alpha=0.35)
        ax2.plot(r["t"], _moving_mean(r["tau"], 10), color=col, lw=1.6, label=f"{LABELS[name]} (0.5 s mean)")
    ax2.axhline(cap, color="k", lw=0.6, ls="--")
    ax2.axhline(-cap, color="k", lw=0.6, ls="--", label=f"capacity +-{cap:.1f} N")
    ax2.set_ylabel("surge force tau_u (N)")
    ax2.set_xlabel("t (s)")
    ax2.legend(loc="lower right", fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_observer(path: Path, scenario: str, runs: dict[str, dict[str, np.ndarray]], title: str) -> None:
    """Observer estimate against the true disturbance (seed figures 5, 8)."""
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 4.8), sharex=True, height_ratios=(2, 1), constrained_layout=True)
    r = runs["dobc_antsmc"]
    ax1.plot(r["t"], r["d"], color="k", lw=1.2, label="true d (info)")
    ax1.plot(r["t"], r["d_hat"], color="tab:red", lw=1.2, ls="--", label="d_hat, DOBC-ANTSMC")
    rn = runs["dobc_ntsmc"]
    ax1.plot(rn["t"], rn["d_hat"], color="tab:blue", lw=0.9, ls=":", label="d_hat, DOBC-NTSMC")
    ax1.set_ylabel("d on x (m/s)")
    ax1.legend(fontsize=8)
    ax1.set_title(title, fontsize=10)
    ax2.plot(r["t"], r["d_hat"] - r["d"], color="tab:red", lw=1.0)
    ax2.axhline(TOL_OBSERVER, color="k", lw=0.6, ls="--")
    ax2.axhline(-TOL_OBSERVER, color="k", lw=0.6, ls="--")
    ax2.set_ylim(-0.12, 0.12)
    ax2.set_ylabel("d_hat - d (m/s)")
    ax2.set_xlabel("t (s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


FIGURES: tuple[tuple[str, str, str, tuple[str, str] | None, str], ...] = (
    (
        "fig3_s1_dobc_vs_antsmc.png",
        "paper_s1",
        "compare",
        ("dobc_antsmc", "antsmc"),
        "Fig. 3: S1, DOBC-ANTSMC vs ANTSMC without observer",
    ),
    (
        "fig4_s1_antsmc_vs_ntsmc.png",
        "paper_s1",
        "compare",
        ("dobc_antsmc", "dobc_ntsmc"),
        "Fig. 4: S1, DOBC-ANTSMC vs DOBC-NTSMC",
    ),
    ("fig5_s1_observer.png", "paper_s1", "observer", None, "Fig. 5: S1, observer estimate of the constant current"),
    (
        "fig6_s2_dobc_vs_antsmc.png",
        "paper_s2",
        "compare",
        ("dobc_antsmc", "antsmc"),
        "Fig. 6: S2, DOBC-ANTSMC vs ANTSMC without observer",
    ),
    (
        "fig7_s2_antsmc_vs_ntsmc.png",
        "paper_s2",
        "compare",
        ("dobc_antsmc", "dobc_ntsmc"),
        "Fig. 7: S2, DOBC-ANTSMC vs DOBC-NTSMC",
    ),
    ("fig8_s2_observer.png", "paper_s2", "observer", None, "Fig. 8: S2, observer estimate of the sinusoidal current"),
)


# ----------------------------------------------------------------------------------------------
# Reports


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def claims_markdown(data: dict[str, Any]) -> str:
    """Markdown tables of ``claims.json``: the claims, then the per-controller metrics."""
    lines = ["| claim | seed | reproduced | pass |", "|---|---|---|---|"]
    c = data["claims"]
    c1, c2, c3, c4 = c["C1"], c["C2"], c["C3"], c["C4"]
    a, o, n = "dobc_antsmc", "antsmc", "dobc_ntsmc"
    c2v = {
        k: (_fmt(c2[k][a]), _fmt(c2[k][n]))
        for k in ("settle_time_initial", "recovery_time", "max_dev_disturbance", "peak_tau_command")
    }
    c4v = {
        k: (_fmt(c4[k][a]), _fmt(c4[k][o]), _fmt(c4[k][n])) for k in ("max_dev_steady", "iae", "settle_time_initial")
    }
    rows = [
        (
            "C1",
            c1,
            f"DOBC-ANTSMC back within {TOL_POSITION} m at {_fmt(c1['dobc_antsmc_recovery_time'])} s (peak deviation "
            f"{_fmt(c1['dobc_antsmc_max_dev'])} m); ANTSMC offset {_fmt(c1['antsmc_offset_at_end'])} m when the current ends",
        ),
        (
            "C2",
            c2,
            "DOBC-ANTSMC vs DOBC-NTSMC: settling {} vs {} s, recovery {} vs {} s, max deviation {} vs {} m, "
            "peak commanded input {} vs {} N".format(*(v for pair in c2v.values() for v in pair)),
        ),
        (
            "C3",
            c3,
            f"S1: within {TOL_OBSERVER} m/s {_fmt(c3['s1_convergence_after_onset'])} s after onset, then max error "
            f"{_fmt(c3['s1_max_error_after_convergence'])} m/s; S2: RMS error {_fmt(c3['s2_rms_error'])} m/s "
            f"(max {_fmt(c3['s2_max_error'])})",
        ),
        (
            "C4",
            c4,
            "DOBC-ANTSMC vs ANTSMC vs DOBC-NTSMC: max deviation after {} s {} vs {} vs {} m; IAE {} vs {} vs {} m s; "
            "settling {} vs {} vs {} s".format(S2_STEADY_FROM, *(v for trio in c4v.values() for v in trio)),
        ),
    ]
    for name, cl, text in rows:
        lines.append(f"| {name}: {cl['claim']} | {cl['seed']} | {text} | {'**pass**' if cl['pass'] else '**FAIL**'} |")
    out = "\n".join(lines) + "\n"
    for sc, keys in (
        (
            "paper_s1",
            (
                "settle_time_initial",
                "max_dev_disturbance",
                "recovery_time",
                "offset_at_end",
                "iae",
                "peak_tau_command",
                "peak_tau_applied",
                "mean_abs_tau_rate",
                "observer_convergence_after_onset",
            ),
        ),
        (
            "paper_s2",
            (
                "settle_time_initial",
                "max_dev_steady",
                "iae",
                "iae_steady",
                "peak_tau_command",
                "peak_tau_applied",
                "mean_abs_tau_rate",
                "observer_rms_error",
            ),
        ),
    ):
        out += f"\n**{sc}** (times in s, deviations in m, IAE in m s, forces in N, observer errors in m/s)\n\n"
        out += "| controller | " + " | ".join(keys) + " |\n|---|" + "---|" * len(keys) + "\n"
        for ctrl, m in data["metrics"][sc].items():
            out += f"| {ctrl} | " + " | ".join("-" if k not in m else _fmt(m[k]) for k in keys) + " |\n"
    return out


def print_table(data: dict[str, Any]) -> None:
    for sc, rows in data["metrics"].items():
        keys = ["settle_time_initial", "max_dev_disturbance" if sc == "paper_s1" else "max_dev_steady", "iae"]
        keys += ["recovery_time"] if sc == "paper_s1" else []
        keys += ["peak_tau_command", "mean_abs_tau_rate"]
        print(f"\n{sc}")
        print(f"  {'controller':<12}" + "".join(f"{k:>22}" for k in keys))
        for ctrl, m in rows.items():
            print(f"  {ctrl:<12}" + "".join(f"{_fmt(m.get(k)):>22}" for k in keys))
    print()
    for k, c in data["claims"].items():
        print(f"{k}: {'PASS' if c['pass'] else 'FAIL'}  {c['claim']}")


def reproduce(
    out: Path, action_mode: str = "wrench", verbose: bool = True, smc_gains: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Run everything, write figures, ``claims.json`` and ``claims.md`` into ``out``; return the data.

    ``smc_gains`` override the seed's gains of the three sliding-mode controllers (default none).
    """
    smc_gains = dict(smc_gains or {})
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runs: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    jobs = [(s, c) for s in ("paper_s1", "paper_s2") for c in CONTROLLERS]
    for k, (sc, ctrl) in enumerate(jobs):
        if verbose:
            print(f"\r[{k + 1}/{len(jobs)}] {sc} {ctrl:<12}", end="", file=sys.stderr, flush=True)
        runs.setdefault(sc, {})[ctrl] = run_episode(
            sc, ctrl, action_mode, **(smc_gains if ctrl in SMC_CONTROLLERS else {})
        )
    if verbose:
        print(f"\r[{len(jobs)}/{len(jobs)}] episodes done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    m = {sc: {c: metrics(sc, r) for c, r in rs.items()} for sc, rs in runs.items()}
    env = gym.make("UBVMS-Station-v0", scenario="paper_s1", action_mode=action_mode)
    cfg = baselines.resolve_config(env)
    cap = float(cfg.flippers.wrench_capacity()[0])
    data = {
        "setting": {
            "env": "UBVMS-Station-v0",
            "scenarios": {s: scenarios.load(s)["description"] for s in ("paper_s1", "paper_s2")},
            "action_mode": action_mode,
            "thrust_model": cfg.thrust_model,
            "control_period_s": cfg.control_period,
            "surge_capacity_N": round(cap, 3),
            "smc_gains": dict(baselines.SMCGains(**smc_gains).__dict__),
            "pid_gains": dict(baselines.PIDGains().__dict__),
        },
        "definitions": DEFINITIONS,
        "claims": judge(m),
        "metrics": m,
    }
    (out / "claims.json").write_text(json.dumps(data, indent=2) + "\n")
    (out / "claims.md").write_text(claims_markdown(data))
    for fname, sc, kind, pair, title in FIGURES:
        if kind == "compare":
            assert pair is not None
            figure_compare(out / fname, sc, runs[sc], pair, title, cap)
        else:
            figure_observer(out / fname, sc, runs[sc], title)
    if verbose:
        print_table(data)
        print(f"\nwrote {len(FIGURES)} figures, claims.json and claims.md to {out} in {time.perf_counter() - t0:.1f} s")
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m baselines.reproduce", description="Reproduce the seed's figures 3-8 and claims C1-C4."
    )
    ap.add_argument("--out", type=Path, required=True, help="output directory (e.g. docs/reproduction)")
    ap.add_argument(
        "--action-mode", choices=("wrench", "flipper"), default="wrench", help="env action mode (default: wrench)"
    )
    ap.add_argument(
        "--gain",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a sliding-mode gain (SMCGains field), e.g. --gain boundary_layer=0.03",
    )
    ap.add_argument("--quiet", action="store_true", help="no progress or table")
    args = ap.parse_args(argv)
    given: dict[str, str] = {}
    for item in args.gain:
        name, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--gain needs NAME=VALUE, got {item!r}")
        given[name] = value
    try:  # the gains model parses the strings ("7" for a float gain, "5" for p) and checks them
        parsed = baselines.SMCGains.from_kwargs("dobc_antsmc", strict=False, **given)
    except ValueError as exc:
        ap.error(str(exc))
    smc_gains: dict[str, Any] = {name: getattr(parsed, name) for name in given}
    import matplotlib

    matplotlib.use("Agg")
    data = reproduce(args.out, args.action_mode, verbose=not args.quiet, smc_gains=smc_gains)
    return 0 if all(c["pass"] for c in data["claims"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
