"""Disturbances as composable specs: plain dicts (or YAML), validated strictly, compiled to arrays.

A spec is a dict with ``channel``, ``type``, ``axis`` and the type's fields. Any numeric field may
be a ``[low, high]`` pair, drawn uniformly per episode from the env's seeded RNG; every value must be
finite and within +-``MAX_ABS_VALUE`` (1e6; a step's ``duration`` may be inf).

Channels (where the disturbance enters):
    ``kinematic``   the mismatched disturbance d of ``eta' = J(psi) nu + d`` (SPEC 2), earth frame;
                    axis ``x``/``y`` (m/s), ``psi`` (rad/s), or ``xy`` (m/s along ``direction``).
    ``matched``     body wrench added to tau; axis ``u``/``v`` (N), ``r`` (N m), or ``uv`` (N along
                    ``direction``, body frame).
    ``observation`` sensor error added to an observed quantity; axis ``x``, ``y`` (m), ``psi``
                    (rad), ``u``, ``v`` (m/s), ``r`` (rad/s).

Types (value as a function of time t in s):
    ``constant``     ``magnitude``.
    ``step``         ``magnitude`` for ``start <= t < start + duration`` (duration default inf).
    ``sinusoid``     ``amplitude sin(2 pi frequency t + phase)``; frequency in Hz, phase in rad.
    ``gauss_markov`` first-order Gauss-Markov process with stationary ``mean`` and std ``sigma``
                     and correlation time ``tau`` (s); exact discretisation, held over a control step.
    ``impulse``      rectangular pulse of integral ``magnitude`` (value x s) over ``duration`` (s,
                     default 0.1) from ``start``.
    ``white_noise``  zero-mean Gaussian of std ``sigma``, drawn once per control step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numba import njit

from ubvms_gym.sim.physics import sincos

CHANNELS: dict[str, int] = {"kinematic": 0, "matched": 1, "observation": 2}
AXES: dict[str, dict[str, int]] = {
    "kinematic": {"x": 0, "y": 1, "psi": 2, "xy": 3},
    "matched": {"u": 0, "v": 1, "r": 2, "uv": 3},
    "observation": {"x": 0, "y": 1, "psi": 2, "u": 3, "v": 4, "r": 5},
}
#: Axes whose value is spread over two components by a ``direction`` field.
DIRECTED_AXES = ("xy", "uv")
TYPES: dict[str, int] = {
    "constant": 0,
    "step": 1,
    "sinusoid": 2,
    "gauss_markov": 3,
    "impulse": 4,
    "white_noise": 5,
}
CONSTANT, STEP, SINUSOID, GAUSS_MARKOV, IMPULSE, WHITE_NOISE = range(6)
KINEMATIC, MATCHED, OBSERVATION = range(3)

#: Per type: field names in kernel slot order (slots 0-2), with defaults (None = required).
FIELDS: dict[str, dict[str, float | None]] = {
    "constant": {"magnitude": None},
    "step": {"magnitude": None, "start": 0.0, "duration": math.inf},
    "sinusoid": {"amplitude": None, "frequency": None, "phase": 0.0},
    "gauss_markov": {"mean": 0.0, "sigma": None, "tau": None},
    "impulse": {"magnitude": None, "start": 0.0, "duration": 0.1},
    "white_noise": {"sigma": None},
}
#: Sanity bound on every numeric field (a step's ``duration`` may be larger, up to inf): far beyond
#: any physical current, wrench or sensor error, it keeps observations within float32.
MAX_ABS_VALUE = 1e6
#: Shortest impulse, s (its value is ``magnitude / duration``).
MIN_IMPULSE_DURATION = 1e-6
#: Kernel slots: 0-2 the type's fields, 3 direction (rad), 4 cos(direction), 5 sin(direction).
N_SLOTS = 6
DIRECTION_SLOT = 3

#: The default task: a current of random direction and speed up to about 0.3 m/s.
DEFAULT_DISTURBANCES: tuple[dict[str, Any], ...] = (
    {
        "channel": "kinematic",
        "type": "gauss_markov",
        "axis": "xy",
        "direction": [-math.pi, math.pi],
        "mean": [0.0, 0.25],
        "sigma": 0.03,
        "tau": 20.0,
    },
)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where} must be a number or a [low, high] pair, got {value!r}")
    v = float(value)
    if math.isnan(v):
        raise ValueError(f"{where} must not be NaN")
    return v


def _range(value: Any, where: str) -> tuple[float, float]:
    """A number or a ``[low, high]`` pair as ``(low, high)``."""
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) != 2:
            raise ValueError(f"{where} as a range must be [low, high], got {value!r}")
        lo, hi = _number(value[0], where + "[0]"), _number(value[1], where + "[1]")
        if lo > hi:
            raise ValueError(f"{where} range [low, high] needs low <= high, got {value!r}")
        return lo, hi
    v = _number(value, where)
    return v, v


def _choice(spec: Mapping[str, Any], key: str, valid: Sequence[str], where: str) -> str:
    if key not in spec:
        raise ValueError(f"{where} is missing required key {key!r}; valid values: {list(valid)}")
    value = spec[key]
    if value not in valid:
        raise ValueError(f"{where} has unknown {key} {value!r}; valid: {list(valid)}")
    return value


def validate_spec(spec: Mapping[str, Any], where: str = "disturbance") -> dict[str, Any]:
    """Check one spec; return it with defaults filled. Raises ValueError naming the bad key or value."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where} must be a dict with channel, type, axis, got {spec!r}")
    channel = _choice(spec, "channel", list(CHANNELS), where)
    dtype = _choice(spec, "type", list(TYPES), where)
    axis = _choice(spec, "axis", list(AXES[channel]), f"{where} (channel {channel!r})")
    fields = FIELDS[dtype]
    allowed = {"channel", "type", "axis", *fields}
    if axis in DIRECTED_AXES:
        allowed.add("direction")
    unknown = sorted(set(spec) - allowed, key=str)
    if unknown:
        raise ValueError(
            f"{where} (type {dtype!r}, axis {axis!r}) has unknown key(s) {unknown}; valid keys: {sorted(allowed)}"
        )
    out: dict[str, Any] = {"channel": channel, "type": dtype, "axis": axis}
    for name, default in fields.items():
        if name not in spec:
            if default is None:
                raise ValueError(f"{where} (type {dtype!r}) is missing required field {name!r}")
            out[name] = default
            continue
        lo, hi = _range(spec[name], f"{where}.{name}")
        if name in ("sigma", "frequency") and lo < 0.0:
            raise ValueError(f"{where}.{name} must be >= 0, got {spec[name]!r}")
        if name in ("tau", "duration") and lo <= 0.0:
            raise ValueError(f"{where}.{name} must be > 0 (s), got {spec[name]!r}")
        if not (math.isfinite(lo) and math.isfinite(hi)) and not (name == "duration" and dtype == "step"):
            raise ValueError(f"{where}.{name} must be finite, got {spec[name]!r}")
        if max(abs(lo), abs(hi)) > MAX_ABS_VALUE and not (name == "duration" and dtype == "step"):
            raise ValueError(f"{where}.{name} must be within +-{MAX_ABS_VALUE:g}, got {spec[name]!r}")
        if name == "duration" and dtype == "impulse" and lo < MIN_IMPULSE_DURATION:
            raise ValueError(f"{where}.duration must be >= {MIN_IMPULSE_DURATION:g} s, got {spec[name]!r}")
        out[name] = spec[name]
    if axis in DIRECTED_AXES:
        if "direction" not in spec:
            raise ValueError(f"{where} with axis {axis!r} is missing required field 'direction' (rad)")
        lo, hi = _range(spec["direction"], f"{where}.direction")
        if not (math.isfinite(lo) and math.isfinite(hi)) or max(abs(lo), abs(hi)) > MAX_ABS_VALUE:
            raise ValueError(
                f"{where}.direction must be finite and within +-{MAX_ABS_VALUE:g} rad, got {spec['direction']!r}"
            )
        out["direction"] = spec["direction"]
    return out


def validate_specs(specs: Any, where: str = "disturbances") -> list[dict[str, Any]]:
    """Validate a list of specs (or ``None`` for the default random current)."""
    if specs is None:
        specs = DEFAULT_DISTURBANCES
    if isinstance(specs, Mapping) or not isinstance(specs, (list, tuple)):
        raise ValueError(f"{where} must be a list of dicts, got {type(specs).__name__}")
    return [validate_spec(s, f"{where}[{i}]") for i, s in enumerate(specs)]


def load_yaml(path: str | Path) -> list[dict[str, Any]]:
    """Load and validate a YAML list of disturbance specs; errors name the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    if data is None:  # an empty file would otherwise mean the default random current
        raise ValueError(f"{path}: empty file; expected a list of disturbance specs ([] for none)")
    try:
        return validate_specs(data, where="disturbances")
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def compile_specs(specs: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated specs to kernel arrays.

    Returns ``(codes, low, high)``: ``codes`` int64 (nd, 3) = channel, axis, type codes;
    ``low``/``high`` float64 (nd, N_SLOTS) bounds of each slot's per-episode uniform draw.
    """
    nd = len(specs)
    codes = np.zeros((max(nd, 1), 3), dtype=np.int64)[:nd]
    low = np.zeros((nd, N_SLOTS))
    high = np.zeros((nd, N_SLOTS))
    for k, spec in enumerate(specs):
        codes[k] = (CHANNELS[spec["channel"]], AXES[spec["channel"]][spec["axis"]], TYPES[spec["type"]])
        for slot, name in enumerate(FIELDS[spec["type"]]):
            low[k, slot], high[k, slot] = _range(spec[name], name)
        if "direction" in spec:
            low[k, DIRECTION_SLOT], high[k, DIRECTION_SLOT] = _range(spec["direction"], "direction")
    return np.ascontiguousarray(codes), low, high


# ----------------------------------------------------------------------------------------------
# Compiled evaluation (called by the kernel at each RK4 stage time).


@njit(cache=True)
def disturbance_value(t, code_type, v0, v1, v2, state):
    """Value of one disturbance at time t (s) from its drawn slots v0-v2 and its process value.

    Scalars only: the kernel calls this per RK4 stage, where array views would cost refcounting.
    """
    if code_type == CONSTANT:
        return v0
    if code_type == STEP:
        return v0 if (t >= v1 and t < v1 + v2) else 0.0
    if code_type == SINUSOID:
        arg = 2.0 * math.pi * v1 * t + v2
        return v0 * (sincos(arg)[0] if abs(arg) < 1e5 else math.sin(arg))
    if code_type == IMPULSE:
        return v0 / v2 if (t >= v1 and t < v1 + v2) else 0.0
    return state  # gauss_markov and white_noise: held over the control step


@njit(cache=True)
def add_disturbance(ch, ax, val, cos_dir, sin_dir, kx, ky, kp, mu, mv, mr):
    """Add one plant disturbance's value ``val`` to the running sums ``(kx, ky, kp, mu, mv, mr)``.

    ``ch``/``ax`` are its channel and axis codes, ``cos_dir``/``sin_dir`` its direction (slots 4, 5)
    for the ``xy``/``uv`` axes. Observation disturbances leave the sums unchanged. Scalars only.
    """
    if ch == KINEMATIC:
        if ax == 0:
            kx += val
        elif ax == 1:
            ky += val
        elif ax == 2:
            kp += val
        else:
            kx += val * cos_dir
            ky += val * sin_dir
    elif ch == MATCHED:
        if ax == 0:
            mu += val
        elif ax == 1:
            mv += val
        elif ax == 2:
            mr += val
        else:
            mu += val * cos_dir
            mv += val * sin_dir
    return kx, ky, kp, mu, mv, mr
