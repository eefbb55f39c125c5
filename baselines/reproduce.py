"""Reproduce the paper's figures 3-8 and claims C1-C4 (SPEC section 7) through the env.

``python -m baselines.reproduce --out docs/reproduction`` runs every baseline once on the paper's
scenarios ``paper_s1`` (constant current 0.5 m/s from 4.5 s to 8.5 s) and ``paper_s2`` (sinusoidal
current, amplitude 0.5 m/s, 0.5 rad/s), each 12 s, and writes:

- ``fig3_s1_dobc_vs_antsmc.png`` ... ``fig8_s2_observer.png``: the paper's six figures;
- ``claims.json``: per claim the numbers behind it, the thresholds and ``"pass"``; per scenario
  and controller the metrics (recovery time, deviation, IAE, peak input, observer error);
- ``claims.md``: the same as markdown tables (generated from ``claims.json``).

The set is built in a staging folder beside ``--out`` and swapped in with one rename
(``ubvms_gym.io.result_set``): ``--out`` always holds one complete run. ``--out`` must be a
writable folder holding only these files (``OUTPUTS``); it is checked before any episode runs.

Action mode ``wrench`` (default): the paper's control input is the force tau itself and gives no
actuator data; in wrench mode the env realises tau through the same allocation, 10 N per-flipper
saturation and (exact, ``fal``) thrust inversion as flipper mode, which gives identical
trajectories (``--action-mode flipper`` checks it) without the flipper parameterisation in the way.
The controllers read only observations; this script alone reads ``info`` (true error and
disturbance) to score them.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.eval import metrics as M
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.io import atomic_save, atomic_write, check_result_folder, result_set, strict_json
from ubvms_gym.sim import scenarios

#: Every registered controller is run; the paper's three (and their comparisons) are judged.
CONTROLLERS: tuple[str, ...] = tuple(baselines.available("station"))
LABELS: dict[str, str] = {name: e.label for name, e in baselines.REGISTRY.items()}
#: SPEC 7: "returned to the target" means |e| below this, m (the one tolerance, ``metrics.TOLERANCE``).
TOL_POSITION = M.TOLERANCE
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
#: Controller attributes recorded per step: the observer's estimate and the commanded wrench.
RECORD = ("d_hat", "tau_command")

#: The file names the reproduction writes into ``--out`` (glob patterns); nothing else may be there.
OUTPUTS: tuple[str, ...] = ("claims.json", "claims.md", "fig[0-9]_*.png")

SMC_CONTROLLERS = tuple(n for n, e in baselines.REGISTRY.items() if e.gains is baselines.SMCGains)


def run_episode(scenario: str, controller: str, action_mode: str, seed: int = 0, **gains: Any) -> Trajectory:
    """Run ``controller`` on ``scenario`` for the scenario's duration through the one rollout.

    The trajectory's ``policy_data`` holds ``tau_command`` (T, 3), the commanded body wrench
    before saturation (N, N, N m), and, for the observer controllers, ``d_hat`` (T, 3).
    """
    return run(
        lambda venv: baselines.make(controller, venv, **gains),
        scenario,
        [seed],
        env_kwargs={"action_mode": action_mode},
        entrant=controller,
        record=RECORD,
    )[0]


# ----------------------------------------------------------------------------------------------
# Metrics: every number is a ``ubvms_gym.eval.metrics`` function of the trajectory.


def _r(v: float | None, nd: int = 4) -> float | None:
    """Rounded for the report to ``nd`` decimals, from its ``quantise``d value (6 significant digits,
    ``ubvms_gym.eval.rounding``); None for "never" (inf) or undefined (NaN)."""
    return None if v is None or not math.isfinite(v) else round(quantise(v), nd)


def window_of(scenario: str) -> tuple[float, float, float]:
    """(onset, end, duration) of the scenario's disturbance, s (sinusoid: the whole run)."""
    sc = scenarios.load(scenario)
    spec = sc["disturbances"][0]
    if spec["type"] == "step":
        return float(spec["start"]), float(spec["start"] + spec["duration"]), float(sc["duration"])
    return 0.0, float(sc["duration"]), float(sc["duration"])


def _inputs(tr: Trajectory) -> dict[str, Any]:
    """Surge-force statistics: commanded before saturation and realised (step means), N."""
    tau, cmd = tr.wrench[:, 0], tr.policy_data["tau_command"][:, 0]
    return {
        "peak_tau_command": _r(float(np.max(np.abs(cmd))), 2),
        "peak_tau_applied": _r(float(np.max(np.abs(tau))), 2),
        "mean_abs_tau_applied": _r(float(np.mean(np.abs(tau))), 2),
        "mean_abs_tau_rate": _r(float(np.mean(np.abs(np.diff(tau)))), 2),
    }


def _metrics_s1(tr: Trajectory, onset: float, end: float) -> dict[str, Any]:
    rec = M.recovery_time(tr, TOL_POSITION)
    out = {
        "settle_time_initial": _r(M.settling_time(tr, TOL_POSITION, 0.0, onset), 3),
        "max_dev_disturbance": _r(M.max_deviation(tr, onset, end)),
        "time_of_max_dev": _r(M.time_of_peak(tr, onset, end), 3),
        "recovery_time": _r(onset + rec, 3),
        "recovery_after_onset": _r(rec, 3),
        "recovery_after_peak": _r(M.recovery_after_peak(tr, TOL_POSITION), 3),
        "offset_at_end": _r(float(M.position_error(tr)[M.window(tr, onset, end)][-1])),
        "iae_disturbance": _r(M.iae(tr, onset, end)),
    }
    if tr.d_hat is not None:
        conv = M.observer_settling_time(tr, TOL_OBSERVER, onset, end)
        out.update(
            observer_convergence_after_onset=_r(conv - onset, 3),
            observer_max_error_after_convergence=_r(M.observer_max_error(tr, conv, end)),
            observer_rms_error_after_convergence=_r(M.observer_rms_error(tr, conv, end)),
        )
    return out


def _metrics_s2(tr: Trajectory) -> dict[str, Any]:
    out = {
        "settle_time_initial": _r(M.settling_time(tr, TOL_POSITION, 0.0), 3),
        "max_dev_steady": _r(M.max_deviation(tr, S2_STEADY_FROM)),
        "iae_steady": _r(M.iae(tr, S2_STEADY_FROM)),
    }
    if tr.d_hat is not None:
        out.update(
            observer_max_error=_r(M.observer_max_error(tr, S2_OBSERVER_FROM)),
            observer_rms_error=_r(M.observer_rms_error(tr, S2_OBSERVER_FROM)),
        )
    return out


def metrics(scenario: str, tr: Trajectory) -> dict[str, Any]:
    """The numbers behind the claims for one run (see ``claims.json["definitions"]``)."""
    onset, end, _ = window_of(scenario)
    out: dict[str, Any] = {"iae": _r(M.iae(tr)), **_inputs(tr)}
    out.update(_metrics_s1(tr, onset, end) if scenario == "paper_s1" else _metrics_s2(tr))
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
    "e": "true planar position error |target - p| (m) at the control steps k >= 1 (the reset's 1 m is the task's), "
    "from info['pose_error']; every number is a function of ubvms_gym.eval.metrics",
    "iae": "integral of |e| dt over the whole 12 s run, right-endpoint sum over the steps (metrics.iae), m s",
    "iae_disturbance": "S1: the IAE restricted to the samples 4.5 s <= t < 8.5 s, m s",
    "iae_steady": f"S2: the IAE restricted to the samples from {S2_STEADY_FROM} s on, m s",
    "settle_time_initial": f"time from which |e| < {TOL_POSITION} m holds (S1: until the onset; S2: to the end), s "
    "(metrics.settling_time)",
    "max_dev_disturbance": "S1: max |e| while the current acts (4.5 s <= t < 8.5 s), m",
    "recovery_time": f"S1: the time (s since the reset) from which |e| < {TOL_POSITION} m holds until 8.5 s: "
    "the onset plus recovery_after_onset",
    "recovery_after_onset": "S1: metrics.recovery_time, seconds from the onset (4.5 s) until |e| stays in the band, s",
    "recovery_after_peak": "S1: metrics.recovery_after_peak, seconds from the peak deviation until |e| stays in the band, s",
    "offset_at_end": "S1: |e| at the last control step before the current stops, m",
    "max_dev_steady": f"S2: max |e| from {S2_STEADY_FROM} s on, m",
    "peak_tau_command": "max |commanded surge force| before saturation (the paper's 'calculated control input'), N",
    "peak_tau_applied": "max |realised step-mean surge force| (the flippers saturate at 28.3 N), N",
    "mean_abs_tau_rate": "mean |change of the realised surge force| per 0.05 s step (chattering), N",
    "observer_convergence_after_onset": f"S1: time after 4.5 s from which |d_hat - d| < {TOL_OBSERVER} m/s holds until 8.5 s, s "
    "(d_hat from the observation at the start of each step)",
    "observer_rms_error": f"S2: RMS of d_hat - d over the steps from {S2_OBSERVER_FROM} s on, m/s",
}


# ----------------------------------------------------------------------------------------------
# Figures

_COLOR = {name: e.colour for name, e in baselines.REGISTRY.items()}


def _moving_mean(y: np.ndarray, k: int) -> np.ndarray:
    """Centred k-sample mean, shortening at the ends."""
    w = np.ones(k)
    return np.convolve(y, w, mode="same") / np.convolve(np.ones_like(y), w, mode="same")


def _shade(ax: Any, scenario: str, label: bool) -> None:
    if scenario == "paper_s1":
        onset, end, _ = window_of(scenario)
        ax.axvspan(onset, end, color="0.9", zorder=0, label="current 0.5 m/s" if label else None)


def _save(fig: Any, path: Path) -> None:
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png"))


def figure_compare(
    path: Path, scenario: str, runs: dict[str, Trajectory], pair: tuple[str, str], title: str, cap: float
) -> None:
    """Position and control input of two controllers (paper figures 3, 4, 6, 7)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    _shade(ax1, scenario, True)
    _shade(ax2, scenario, False)
    ax1.axhline(runs[pair[0]].target[0], color="k", lw=0.8, ls=":", label="target")
    for name in pair:
        tr = runs[name]
        ax1.plot(tr.t, tr.pose[:, 0], color=_COLOR[name] if name == pair[0] else "tab:blue", lw=1.6, label=LABELS[name])
    ax1.set_ylabel("x (m)")
    ax1.legend(loc="lower right", fontsize=8)
    ax1.set_title(title, fontsize=10)
    for name in pair:
        tr = runs[name]
        col = _COLOR[name] if name == pair[0] else "tab:blue"
        tau = tr.wrench[:, 0]  # step k's mean, drawn at the step's end t_{k+1}
        ax2.plot(tr.t[1:], tau, color=col, lw=0.6, alpha=0.35)
        ax2.plot(tr.t[1:], _moving_mean(tau, 10), color=col, lw=1.6, label=f"{LABELS[name]} (0.5 s mean)")
    ax2.axhline(cap, color="k", lw=0.6, ls="--")
    ax2.axhline(-cap, color="k", lw=0.6, ls="--", label=f"capacity +-{cap:.1f} N")
    ax2.set_ylabel("surge force tau_u (N)")
    ax2.set_xlabel("t (s)")
    ax2.legend(loc="lower right", fontsize=7)
    _save(fig, path)


def figure_observer(path: Path, scenario: str, runs: dict[str, Trajectory], title: str) -> None:
    """Observer estimate against the true disturbance (paper figures 5, 8)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.8), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    tr, tn = runs["dobc_antsmc"], runs["dobc_ntsmc"]
    assert tr.d_hat is not None and tn.d_hat is not None  # observers: their estimate was recorded
    ax1.plot(tr.t, tr.disturbance[:, 0], color="k", lw=1.2, label="true d (info)")
    ax1.plot(tr.t[: tr.steps], tr.d_hat[:, 0], color="tab:red", lw=1.2, ls="--", label="d_hat, DOBC-ANTSMC")
    ax1.plot(tn.t[: tn.steps], tn.d_hat[:, 0], color="tab:blue", lw=0.9, ls=":", label="d_hat, DOBC-NTSMC")
    ax1.set_ylabel("d on x (m/s)")
    ax1.legend(fontsize=8)
    ax1.set_title(title, fontsize=10)
    ax2.plot(*M.observer_error(tr), color="tab:red", lw=1.0)
    ax2.axhline(TOL_OBSERVER, color="k", lw=0.6, ls="--")
    ax2.axhline(-TOL_OBSERVER, color="k", lw=0.6, ls="--")
    ax2.set_ylim(-0.12, 0.12)
    ax2.set_ylabel("d_hat - d (m/s)")
    ax2.set_xlabel("t (s)")
    _save(fig, path)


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
                "recovery_after_peak",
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


def summary_lines(data: dict[str, Any], out: Path, seconds: float) -> list[str]:
    """The short report: one line of the claims' verdicts and one of where the files went."""
    claims = data["claims"]
    passed = sum(bool(c["pass"]) for c in claims.values())
    verdicts = ", ".join(f"{k} {'PASS' if c['pass'] else 'FAIL'}" for k, c in claims.items())
    return [
        f"claims: {passed}/{len(claims)} pass ({verdicts}); --verbose prints the metrics table and each claim",
        f"wrote {len(FIGURES)} figures, claims.json and claims.md to {out} in {seconds:.1f} s",
    ]


def reproduce(
    out: Path,
    action_mode: str = "wrench",
    verbose: bool = True,
    smc_gains: dict[str, Any] | None = None,
    progress: bool | None = None,
    detail: bool = False,
) -> dict[str, Any]:
    """Run everything, write figures, ``claims.json`` and ``claims.md`` into ``out``; return the data.

    ``smc_gains`` override the paper's gains of the three sliding-mode controllers (default none).
    ``verbose``: print the summary (``summary_lines``) on stdout, or with ``detail`` the metrics
    table and each claim; ``progress`` (default ``verbose``): the episode counter on stderr.
    """
    progress = verbose if progress is None else progress
    smc_gains = dict(smc_gains or {})
    check_result_folder(out, OUTPUTS)
    t0 = time.perf_counter()
    runs: dict[str, dict[str, Trajectory]] = {}
    jobs = [(s, c) for s in ("paper_s1", "paper_s2") for c in CONTROLLERS]
    for k, (sc, ctrl) in enumerate(jobs):
        if progress:
            print(f"\r[{k + 1}/{len(jobs)}] {sc} {ctrl:<12}", end="", file=sys.stderr, flush=True)
        runs.setdefault(sc, {})[ctrl] = run_episode(
            sc, ctrl, action_mode, **(smc_gains if ctrl in SMC_CONTROLLERS else {})
        )
    if progress:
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
    with result_set(out, OUTPUTS) as stage:
        write_set(stage, data, runs, cap)
    if verbose and detail:
        print_table(data)
        print(f"\nwrote {len(FIGURES)} figures, claims.json and claims.md to {out} in {time.perf_counter() - t0:.1f} s")
    elif verbose:
        print("\n".join(summary_lines(data, out, time.perf_counter() - t0)))
    return data


def write_set(out: Path, data: dict[str, Any], runs: dict[str, dict[str, Trajectory]], cap: float) -> None:
    """``claims.json`` (strict JSON), ``claims.md`` and the six figures, into ``out``."""
    atomic_write(out / "claims.json", strict_json(data, indent=2) + "\n")
    atomic_write(out / "claims.md", claims_markdown(data))
    for fname, sc, kind, pair, title in FIGURES:
        if kind == "compare":
            assert pair is not None
            figure_compare(out / fname, sc, runs[sc], pair, title, cap)
        else:
            figure_observer(out / fname, sc, runs[sc], title)


@exits_on_write_failure("python -m baselines.reproduce")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m baselines.reproduce", description="Reproduce the paper's figures 3-8 and claims C1-C4."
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
    ap.add_argument("--quiet", action="store_true", help="print nothing (no progress, no summary)")
    ap.add_argument("--no-progress", action="store_true", help="hide the episode counter on stderr")
    ap.add_argument(
        "--verbose", action="store_true", help="print the metrics table and each claim (default: a short summary)"
    )
    args = ap.parse_args(argv)
    given: dict[str, str] = {}
    for item in args.gain:
        name, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--gain needs NAME=VALUE, got {item!r}")
        if name in given:
            ap.error(f"--gain {name} given twice ({name}={given[name]} and {item}); give each gain once")
        given[name] = value
    try:  # the gains model parses the strings ("7" for a float gain, "5" for p) and checks them
        parsed = baselines.SMCGains.from_kwargs("dobc_antsmc", strict=False, **given)
    except ValueError as exc:
        ap.error(str(exc))
    smc_gains: dict[str, Any] = {name: getattr(parsed, name) for name in given}
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:
        ap.error(f"--out {exc}")
    import matplotlib

    matplotlib.use("Agg")
    data = reproduce(
        args.out,
        args.action_mode,
        verbose=not args.quiet,
        smc_gains=smc_gains,
        progress=not (args.quiet or args.no_progress),
        detail=args.verbose,
    )
    return 0 if all(c["pass"] for c in data["claims"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
