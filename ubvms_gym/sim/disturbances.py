"""Disturbances as composable specs: plain dicts (or YAML), validated strictly, compiled to arrays.

A spec is a dict with ``channel``, ``type``, ``axis`` and the type's fields. Any numeric field may
be a ``[low, high]`` pair, drawn uniformly per episode from the env's seeded RNG; every value must be
finite and within +-``MAX_ABS_VALUE`` (1e6; a step's ``duration`` may be inf). ``p`` (default 1) is
the probability that the disturbance exists in an episode, drawn per episode after its fields: an
absent one has its scale (``magnitude``, ``amplitude``, ``mean`` and ``sigma``) set to zero, so its
value is zero throughout, and ``Simulation.dactive`` says which exist. Specs with ``p = 1`` draw
nothing more, so their episodes are the same as before ``p`` existed.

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
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import AfterValidator, Discriminator, Field, Tag, model_validator
from typing_extensions import Self

from ubvms_gym.io import read_yaml
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.physics import sincos
from ubvms_gym.validation import AnyFloat, Model, Number, Ordered, is_scalar, validated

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


def _bounded(*, lo: float | None = None, above: bool = False, inf_ok: bool = False, unit: str = "") -> AfterValidator:
    """Check a number or ``[low, high]`` value: not NaN, ``low <= high``, finite and within
    +-``MAX_ABS_VALUE`` (``inf_ok``: infinite allowed), and ``>= lo`` (``above``: ``> lo``)."""

    def check(value: float | tuple[float, float]) -> float | tuple[float, float]:
        low, high = value if isinstance(value, tuple) else (value, value)
        shown = list(value) if isinstance(value, tuple) else value
        if math.isnan(low) or math.isnan(high):
            raise ValueError("must not be NaN")
        if low > high:
            raise ValueError(f"range needs low <= high, got {shown!r}")
        if lo is not None and (low <= lo if above else low < lo):
            raise ValueError(f"must be {'>' if above else '>='} {lo:g}{unit}, got {shown!r}")
        if not inf_ok and not (math.isfinite(low) and math.isfinite(high)):
            raise ValueError(f"must be finite, got {shown!r}")
        if not inf_ok and max(abs(low), abs(high)) > MAX_ABS_VALUE:
            raise ValueError(f"must be within +-{MAX_ABS_VALUE:g}, got {shown!r}")
        return value

    return AfterValidator(check)


def _is_pair(value: Any) -> str:
    return "number" if is_scalar(value) else "pair"


_DOC = "a number or a [low, high] pair"
#: A number or a ``[low, high]`` pair drawn uniformly per episode (bounds checked by ``_bounded``).
_Value = Annotated[
    Annotated[AnyFloat, Tag("number")] | Annotated[tuple[AnyFloat, AnyFloat], Tag("pair")],
    Discriminator(_is_pair),
    Field(description=_DOC),
]
#: Finite, within +-MAX_ABS_VALUE; the same ``>= 0``; ``> 0`` seconds.
Value = Annotated[_Value, _bounded()]
NonNegative = Annotated[_Value, _bounded(lo=0.0)]
Seconds = Annotated[_Value, _bounded(lo=0.0, above=True, unit=" (s)")]


class _Spec(Model):
    """Where a disturbance enters: ``channel``, ``axis`` and, on the ``xy``/``uv`` axes, ``direction``."""

    channel: Literal["kinematic", "matched", "observation"]
    axis: str
    direction: Value | None = None  # rad
    p: Annotated[Number, Field(ge=0.0, le=1.0, description="a probability in [0, 1]")] = 1.0
    unknown_keys: ClassVar[str] = "has unknown key(s) {keys}; valid keys: {valid}"

    @model_validator(mode="after")
    def _axis_fits_the_channel(self) -> Self:
        axes = list(AXES[self.channel])
        if self.axis not in axes:
            raise ValueError(f"has unknown axis {self.axis!r} for channel {self.channel!r}; valid: {axes}")
        if self.axis in DIRECTED_AXES and self.direction is None:
            raise ValueError(f"with axis {self.axis!r} is missing required field 'direction' (rad)")
        if self.axis not in DIRECTED_AXES and self.direction is not None:
            valid = sorted(set(type(self).model_fields) - {"direction"})
            raise ValueError(f"(axis {self.axis!r}) has unknown key(s) ['direction']; valid keys: {valid}")
        return self

    def __contains__(self, key: object) -> bool:
        return key in type(self).model_fields and getattr(self, str(key)) is not None

    def as_dict(self) -> dict[str, Any]:
        """The spec as a plain dict (YAML types: lists, not tuples), defaults filled."""
        out = self.model_dump(exclude_none=True)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


class ConstantSpec(_Spec):
    type: Literal["constant"]
    magnitude: Value


class StepSpec(_Spec):
    type: Literal["step"]
    magnitude: Value
    start: Value = 0.0
    duration: Annotated[_Value, _bounded(lo=0.0, above=True, inf_ok=True, unit=" (s)")] = math.inf


class SinusoidSpec(_Spec):
    type: Literal["sinusoid"]
    amplitude: Value
    frequency: NonNegative  # Hz
    phase: Value = 0.0  # rad


class GaussMarkovSpec(_Spec):
    type: Literal["gauss_markov"]
    mean: Value = 0.0
    sigma: NonNegative
    tau: Seconds  # s


class ImpulseSpec(_Spec):
    type: Literal["impulse"]
    magnitude: Value  # value x s
    start: Value = 0.0
    duration: Annotated[_Value, _bounded(lo=MIN_IMPULSE_DURATION, unit=" s")] = 0.1


class WhiteNoiseSpec(_Spec):
    type: Literal["white_noise"]
    sigma: NonNegative


_MODELS: tuple[type[_Spec], ...] = (ConstantSpec, StepSpec, SinusoidSpec, GaussMarkovSpec, ImpulseSpec, WhiteNoiseSpec)
#: Per type: field names in kernel slot order (slots 0-2), with defaults (None = required); read
#: from the models above, the one statement of each type's fields.
FIELDS: dict[str, dict[str, float | None]] = {
    m.model_fields["type"].annotation.__args__[0]: {  # type: ignore[union-attr]
        name: None if f.is_required() else f.default
        for name, f in m.model_fields.items()
        if name not in _Spec.model_fields and name != "type"
    }
    for m in _MODELS
}

#: One disturbance spec, told apart by its ``type``.
DisturbanceSpec = Annotated[
    ConstantSpec | StepSpec | SinusoidSpec | GaussMarkovSpec | ImpulseSpec | WhiteNoiseSpec,
    Field(discriminator="type"),
]
#: A list of specs (the ``disturbances`` keyword).
Specs = Annotated[tuple[DisturbanceSpec, ...], Ordered]


def validate_spec(spec: Mapping[str, Any], where: str = "disturbance") -> dict[str, Any]:
    """Check one spec; return it with defaults filled. Raises ValueError naming the bad key or value."""
    return validated(dict[str, DisturbanceSpec], {where: spec})[where].as_dict()


def validate_specs(specs: Any, where: str = "disturbances") -> list[dict[str, Any]]:
    """Validate a list of specs (or ``None`` for the default random current)."""
    return [s.as_dict() for s in parse_specs(specs, where)]


def parse_specs(
    specs: Any, where: str = "disturbances"
) -> tuple[ConstantSpec | StepSpec | SinusoidSpec | GaussMarkovSpec | ImpulseSpec | WhiteNoiseSpec, ...]:
    """The specs as validated, frozen models (``None``: the default random current)."""
    data = DEFAULT_DISTURBANCES if specs is None else specs
    return validated(dict[str, Specs], {where: data})[where]


def load_yaml(path: str | Path) -> list[dict[str, Any]]:
    """Load and validate a YAML list of disturbance specs; errors name the file."""
    path = Path(path)
    data = read_yaml(path)
    if data is None:  # an empty file would otherwise mean the default random current
        raise ValueError(f"{path}: empty file; expected a list of disturbance specs ([] for none)")
    try:
        return validate_specs(data, where="disturbances")
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def _range(value: Any) -> tuple[float, float]:
    """A validated number or ``[low, high]`` pair as ``(low, high)``."""
    return (float(value[0]), float(value[1])) if isinstance(value, (list, tuple)) else (float(value), float(value))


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
            low[k, slot], high[k, slot] = _range(spec[name])
        if "direction" in spec:
            low[k, DIRECTION_SLOT], high[k, DIRECTION_SLOT] = _range(spec["direction"])
    return np.ascontiguousarray(codes), low, high


def activation_probabilities(specs: list[Any]) -> np.ndarray:
    """Each validated spec's ``p`` (float64, (nd,)): the chance it exists in an episode."""
    return np.array([float(spec["p"]) if "p" in spec else 1.0 for spec in specs], dtype=np.float64)


# ----------------------------------------------------------------------------------------------
# Compiled evaluation (called by the kernel at each RK4 stage time).


@inner_njit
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


@inner_njit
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
