"""Reference trajectories for tracking (SPEC 9): the ``reference`` keyword, its per-episode draw and
the compiled evaluation of eta_d(t) with its first and second time derivatives.

Earth frame; x, y in m, psi in rad, t in s (time since the episode's start). A spec is a dict with
``type``, the type's fields and a heading mode; any numeric field may be a ``[low, high]`` pair,
drawn uniformly per episode (the same ``Value`` type as the disturbance specs).

Types (theta = w t + phase):
    ``line``        ``start + speed t [cos course, sin course]``.
    ``circle``      ``centre + radius [cos theta, sin theta]``, ``w = speed / radius`` (counter-clockwise).
    ``lemniscate``  Gerono's: ``centre + size [sin theta, sin theta cos theta]`` (x spans +-size, y
                    +-size/2); ``w = 2 pi speed / (size LEMNISCATE_PERIMETER)``, so ``speed`` is the
                    mean speed along the curve (it varies between sqrt(7)/4 and sqrt(2) times
                    ``size w``).
    ``waypoints``   a closed curve through ``count`` (3-8) random waypoints in ``box``
                    ``[[x_low, x_high], [y_low, y_high]]``, visited counter-clockwise: a periodic cubic
                    spline in time, with knot times proportional to the chord lengths and scaled so
                    that the speed never exceeds ``speed`` (a bound, m/s). Waypoint k is drawn in the
                    k-th of ``count`` equal angular sectors (rotated by ``phase``, rad) of the ellipse
                    inscribed in the box: its angle uniform in the sector's middle half, its radius
                    uniform in [1/2, 1] of the ellipse's.

    Why a periodic cubic spline and not minimum-jerk segments: minimum-jerk segments come to rest at
    each waypoint, where ``psi_d = atan2(y_d', x_d')`` is undefined and the path heading would spin;
    the spline passes the waypoints moving, is C2 everywhere (the feedforward acceleration has no
    jumps), closes on itself C2, and its time scaling is exact: scaling all knot times by ``s``
    scales every speed by ``1 / s``. Why sectors and not points uniform in the box: uniform points
    make acute corners, which the spline rounds at a crawl on a tiny radius (count 5 in a 4 m x
    2.5 m box at 0.3 m/s, ordered by angle: in 5 % of episodes the curve slows below 3.6 % of the
    bound and turns on a radius under 1.4 mm, with |psi_d''| up to 40 rad/s^2); one waypoint per
    sector keeps the polygon star-shaped (there: 37 %, 16 cm, 0.4 rad/s^2; ``ubvms-waypoint-shapes``
    and docs/tracking.md).

Heading modes:
    ``path``   ``psi_d = atan2(y_d', x_d')``, in (-pi, pi] at t = 0 and continuous from there (it
               grows by 2 pi per lap of a circle);
               ``psi_d' = (x' y'' - y' x'') / (x'^2 + y'^2)`` and ``psi_d''`` its derivative, both
               analytic. The waypoint curve's ``psi_d''`` jumps at the knots (its x''' is piecewise
               constant); everything else is smooth.
    ``fixed``  ``psi_d = psi`` (a field, default 0), its derivatives zero.

Kernel layout. ``compile_reference`` turns a validated spec into ``codes`` (kind, heading, count)
and the draw bounds ``lo``/``hi`` of ``N_FIELDS`` field slots: ``F_PSI`` psi, ``F_X``/``F_Y`` the
start, the centre or the waypoint box's x and y, ``F_SIZE`` radius or size, ``F_SPEED`` speed,
``F_ANGLE`` course or phase (for the waypoints the sectors' rotation). ``draw_reference`` fills one
env's row of ``N_REF_SLOTS`` float64 from ``N_UNIFORMS`` uniforms in [0, 1) (the kernel's stream feeds
them; every kind consumes all of them, so a stream advances by the same count whatever the type):

    header  ``H_PSI`` fixed heading (rad, as drawn, not wrapped; 0 in the path mode), ``H_COUNT``
            waypoints (0 for the other kinds), ``H_PERIOD`` lap time P (s; inf for a line),
            ``H_TURNS`` the path heading's gain per lap in turns (circle 1, lemniscate and line 0,
            waypoints 1 unless the curve loops), ``H_SPEED`` drawn speed (m/s),
            ``H_VMAX``/``H_VMIN`` largest and smallest speed along the curve (m/s; for the waypoints
            sampled at SEGMENT_SAMPLES per segment, and the true largest is <= ``H_SPEED``).
    blocks  from ``N_HEADER``, ``BLOCK`` slots each: one block for line, circle and lemniscate,
            one per segment for the waypoints (``K_MAX`` blocks reserved). A block is the ten
            scalars ``p0..p9`` of ``reference_terms``:
              line        x0, y0, v cos(course), v sin(course), course wrapped, 0 ...
              circle      cx, cy, radius, w, phase, path heading at t = 0, 0 ...
              lemniscate  cx, cy, size, w, phase, 0 or 2 pi (heading branch shift), 0 ...
              waypoints   x = p0 + p1 tau + p2 tau^2 + p3 tau^3 and y likewise from p4..p7, with
                          tau = t - p8, p8 the segment's start time (s, within the lap), p9 the
                          lower end of the segment's path-heading branch (rad).

``reference_terms`` is the all-scalar evaluation (the kernel's per-env loops take no arrays);
``reference_at`` reads a row, finds the waypoint segment and the lap, and calls it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import AfterValidator, Field, model_validator
from typing_extensions import Self

from ubvms_gym.sim.disturbances import MAX_ABS_VALUE, Value, _range
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.physics import TWO_PI, sincos, wrap_angle
from ubvms_gym.validation import Integer, Model, Number, Ordered, validated

KINDS: dict[str, int] = {"line": 0, "circle": 1, "lemniscate": 2, "waypoints": 3}
LINE, CIRCLE, LEMNISCATE, WAYPOINTS = range(4)
HEADINGS: dict[str, int] = {"path": 0, "fixed": 1}
PATH, FIXED = range(2)

#: Field slots (draw bounds ``lo``/``hi``).
F_PSI, F_X, F_Y, F_SIZE, F_SPEED, F_ANGLE = range(6)
N_FIELDS = 6
#: Waypoints per curve.
K_MIN, K_MAX = 3, 8
#: Uniforms per draw: one per field, then x and y of each of K_MAX waypoints.
N_UNIFORMS = N_FIELDS + 2 * K_MAX
#: Row header slots.
H_PSI, H_COUNT, H_PERIOD, H_TURNS, H_SPEED, H_VMAX, H_VMIN = range(7)
N_HEADER = 7
#: Block: p0..p9 of ``reference_terms``; B_T0 and B_BRANCH are the waypoint segment's p8 and p9.
BLOCK = 10
B_T0, B_BRANCH = 8, 9
N_REF_SLOTS = N_HEADER + K_MAX * BLOCK
#: Samples per waypoint segment for its speed bound and heading branch.
SEGMENT_SAMPLES = 64
#: Waypoint draw: waypoint k lies in the k-th of ``count`` equal angular sectors of the ellipse
#: inscribed in the box (rotated by ``phase``), within the middle ``WAYPOINT_JITTER`` of its sector's
#: angle and between ``WAYPOINT_RING`` and 1 of the ellipse's radius (see the module docstring).
WAYPOINT_RING, WAYPOINT_JITTER = 0.5, 0.5


def _lemniscate_perimeter(n: int = 256) -> float:
    """Arc length of Gerono's lemniscate of size 1: the integral over one period of
    ``|(cos theta, cos 2 theta)|``, by the trapezoid rule (exact to rounding for a smooth periodic
    integrand at this ``n``)."""
    theta = np.arange(n) * (TWO_PI / n)
    return float(np.sum(np.hypot(np.cos(theta), np.cos(2.0 * theta))) * (TWO_PI / n))


#: Arc length of the lemniscate ``[sin theta, sin theta cos theta]`` (size 1, m), about 6.097.
LEMNISCATE_PERIMETER = _lemniscate_perimeter()


# ----------------------------------------------------------------------------------------------
# The keyword's model.


#: Smallest radius or lemniscate size (m), speed (m/s) and waypoint box side (m). Far below anything a
#: 0.5 m vehicle can follow, they keep the reference's rates finite for every valid field: a
#: lemniscate's psi'' grows as speed^3 / size^2, a circle's heading rate divides by speed^2.
MIN_SIZE, MIN_SPEED, MIN_BOX = 0.01, 1e-3, 0.1


def _positive(unit: str, minimum: float) -> AfterValidator:
    """A ``Value`` (number or ``[low, high]``) whose low end is > 0 and at least ``minimum``."""

    def check(value: float | tuple[float, float]) -> float | tuple[float, float]:
        low = value[0] if isinstance(value, tuple) else value
        shown = list(value) if isinstance(value, tuple) else value
        if not low > 0.0:
            raise ValueError(f"must be > 0{unit}, got {shown!r}")
        if low < minimum:
            raise ValueError(f"must be >= {minimum:g}{unit}, got {shown!r}")
        return value

    return AfterValidator(check)


def _interval(value: tuple[float, float]) -> tuple[float, float]:
    if not value[0] < value[1]:
        raise ValueError(f"needs low < high, got {list(value)!r}")
    if value[1] - value[0] < MIN_BOX:
        raise ValueError(f"needs high - low >= {MIN_BOX:g} (m), got {list(value)!r}")
    if max(abs(value[0]), abs(value[1])) > MAX_ABS_VALUE:
        raise ValueError(f"must be within +-{MAX_ABS_VALUE:g}, got {list(value)!r}")
    return value


Metres = Annotated[Value, _positive(" (m)", MIN_SIZE)]
Speed = Annotated[Value, _positive(" (m/s)", MIN_SPEED)]
#: ``[x, y]`` (m, earth frame), each a number or ``[low, high]`` drawn per episode.
Point = Annotated[
    tuple[Value, Value],
    Ordered,
    Field(description="[x, y] (m), each a number or [low, high]", json_schema_extra={"labels": ["x", "y"]}),
]
_Interval = Annotated[
    tuple[Number, Number], Ordered, AfterValidator(_interval), Field(description="a [low, high] pair of numbers (m)")
]
#: ``[[x_low, x_high], [y_low, y_high]]`` (m, earth frame): where the waypoints are drawn.
Box = Annotated[
    tuple[_Interval, _Interval],
    Ordered,
    Field(description="[[x_low, x_high], [y_low, y_high]] (m)", json_schema_extra={"labels": ["x", "y"]}),
]


class _Reference(Model):
    """What every reference has: ``speed`` (m/s) and the heading mode (``psi`` only when ``fixed``)."""

    heading: Literal["path", "fixed"] = "path"
    psi: Value = 0.0  # rad, the fixed heading
    speed: Speed  # m/s; the mean speed for a lemniscate, the bound for waypoints
    unknown_keys: ClassVar[str] = "has unknown key(s) {keys}; valid keys: {valid}"

    @model_validator(mode="after")
    def _psi_only_when_fixed(self) -> Self:
        if self.heading == "path" and "psi" in self.model_fields_set:
            valid = sorted(set(type(self).model_fields) - {"psi"})
            raise ValueError(f"(heading 'path') has unknown key(s) ['psi']; valid keys: {valid}")
        return self

    def as_dict(self) -> dict[str, Any]:
        """The spec as a plain dict (YAML types: lists, not tuples), defaults filled."""
        out = self.model_dump(exclude={"psi"} if self.heading == "path" else set())
        return {k: _plain(v) for k, v in out.items()}


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, (list, tuple)) else value


class LineSpec(_Reference):
    type: Literal["line"]
    start: Point = (0.0, 0.0)
    course: Value = 0.0  # rad, direction of travel from the x axis


class CircleSpec(_Reference):
    type: Literal["circle"]
    centre: Point = (0.0, 0.0)
    radius: Metres
    phase: Value = 0.0  # rad, angle of the start point about the centre


class LemniscateSpec(_Reference):
    type: Literal["lemniscate"]
    centre: Point = (0.0, 0.0)
    size: Metres  # half the width along x
    phase: Value = 0.0  # rad


class WaypointsSpec(_Reference):
    type: Literal["waypoints"]
    count: Annotated[Integer, Field(ge=K_MIN, le=K_MAX, description=f"an integer in [{K_MIN}, {K_MAX}]")] = 5
    box: Box
    phase: Value = 0.0  # rad, rotation of the waypoints' sectors about the box centre


#: One reference, told apart by its ``type``.
ReferenceSpec = Annotated[LineSpec | CircleSpec | LemniscateSpec | WaypointsSpec, Field(discriminator="type")]


def parse_reference(
    spec: Mapping[str, Any], where: str = "reference"
) -> LineSpec | CircleSpec | LemniscateSpec | WaypointsSpec:
    """The spec as a validated, frozen model. Raises ValueError naming the bad key or value."""
    return validated(dict[str, ReferenceSpec], {where: spec})[where]


def validate_reference(spec: Mapping[str, Any], where: str = "reference") -> dict[str, Any]:
    """Check one spec; return it as a plain dict with defaults filled."""
    return parse_reference(spec, where).as_dict()


def compile_reference(spec: Mapping[str, Any] | _Reference) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A spec (dict or model) to kernel arrays.

    Returns ``(codes, lo, hi)``: ``codes`` int64 (3,) = kind, heading mode, waypoint count (0 for
    the other kinds); ``lo``/``hi`` float64 (N_FIELDS,) bounds of each field slot's uniform draw.
    """
    model: Any = spec if isinstance(spec, _Reference) else parse_reference(spec)  # one of the four kinds
    lo, hi = np.zeros(N_FIELDS), np.zeros(N_FIELDS)
    point = {"line": "start", "waypoints": "box"}.get(model.type, "centre")
    named = {
        F_PSI: model.psi if model.heading == "fixed" else 0.0,
        F_X: getattr(model, point)[0],
        F_Y: getattr(model, point)[1],
        F_SIZE: getattr(model, "radius", getattr(model, "size", 0.0)),
        F_SPEED: model.speed,
        F_ANGLE: getattr(model, "course", getattr(model, "phase", 0.0)),
    }
    for slot, value in named.items():
        lo[slot], hi[slot] = _range(value)
    count = model.count if isinstance(model, WaypointsSpec) else 0
    codes = np.array([KINDS[model.type], HEADINGS[model.heading], count], dtype=np.int64)
    return codes, lo, hi


def draw_row(spec: Mapping[str, Any] | _Reference, uniforms: np.ndarray) -> np.ndarray:
    """One episode's slot row (N_REF_SLOTS,) from ``N_UNIFORMS`` uniforms in [0, 1): the kernel's
    draw, called from Python (for tests, plots and the env side)."""
    codes, lo, hi = compile_reference(spec)
    u = np.ascontiguousarray(uniforms, dtype=np.float64)
    if u.shape != (N_UNIFORMS,):
        raise ValueError(f"uniforms must have shape ({N_UNIFORMS},), got {u.shape}")
    if not np.all((u >= 0.0) & (u < 1.0)):
        raise ValueError(f"uniforms must lie in [0, 1), got values in [{float(u.min())!r}, {float(u.max())!r}]")
    ref = np.zeros((1, N_REF_SLOTS))
    draw_reference(codes[0], codes[2], lo, hi, u, ref, 0)
    return ref[0]


# ----------------------------------------------------------------------------------------------
# Compiled evaluation (the kernel calls these per env; scalars only in ``reference_terms``).


@njit(cache=True, inline="always")
def _cos_sin(theta):
    """``(cos, sin)`` of theta (rad): libm-free ``sincos`` where it is exact, libm beyond."""
    if abs(theta) < 1e5:
        s, c = sincos(theta)
        return c, s
    return math.cos(theta), math.sin(theta)


@njit(cache=True, inline="always")
def _path_terms(kind, p0, p1, p2, p3, p4, p5, p6, p7, p8, t, c, s):
    """Position and its first three derivatives ``(x, y, x', y', x'', y'', x''', y''')`` (m, s);
    ``c``, ``s`` the cosine and sine of the circle's and the lemniscate's ``theta = p3 t + p4``."""
    if kind == LINE:
        return p0 + p2 * t, p1 + p3 * t, p2, p3, 0.0, 0.0, 0.0, 0.0
    if kind == CIRCLE:
        rw = p2 * p3
        rw2 = rw * p3
        return p0 + p2 * c, p1 + p2 * s, -rw * s, rw * c, -rw2 * c, -rw2 * s, rw2 * p3 * s, -rw2 * p3 * c
    if kind == LEMNISCATE:
        s2, c2 = 2.0 * s * c, c * c - s * s  # sin and cos of 2 theta
        aw = p2 * p3
        aw2 = aw * p3
        aw3 = aw2 * p3
        return p0 + p2 * s, p1 + 0.5 * p2 * s2, aw * c, aw * c2, -aw2 * s, -2.0 * aw2 * s2, -aw3 * c, -4.0 * aw3 * c2
    tau = t - p8  # waypoints: one cubic segment, x from p0..p3, y from p4..p7
    return (
        p0 + tau * (p1 + tau * (p2 + tau * p3)),
        p4 + tau * (p5 + tau * (p6 + tau * p7)),
        p1 + tau * (2.0 * p2 + 3.0 * tau * p3),
        p5 + tau * (2.0 * p6 + 3.0 * tau * p7),
        2.0 * p2 + 6.0 * tau * p3,
        2.0 * p6 + 6.0 * tau * p7,
        6.0 * p3,
        6.0 * p7,
    )


@njit(cache=True, inline="always")
def _lemniscate_branch(a):
    """The lemniscate's tangent angle ``a`` (rad, from atan2) on the branch (-3 pi / 2, pi / 2]: the tangent
    stays within [-5 pi / 4, pi / 4] (mod 2 pi it never points into (pi / 4, 3 pi / 4)), so no jump."""
    return a - TWO_PI if a > 0.5 * math.pi else a


@njit(cache=True, inline="always")
def reference_terms(kind, heading, psi_fixed, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, t):
    """The reference at time t (s): ``(x, y, psi, x', y', psi', x'', y'', psi'')``, earth frame (m, rad,
    per s and per s^2).

    ``kind``/``heading`` are codes (``KINDS``, ``HEADINGS``), ``psi_fixed`` the fixed heading (rad) and
    ``p0..p9`` one block of the row (module docstring; for the waypoints the segment holding t, with
    p8 and p9 shifted to its lap: ``reference_at`` does this). Scalars only, for the kernel's loops.
    """
    c, s = _cos_sin(p3 * t + p4) if kind == CIRCLE or kind == LEMNISCATE else (1.0, 0.0)
    return reference_terms_cs(kind, heading, psi_fixed, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, t, c, s)


@njit(cache=True, inline="always")
def reference_terms_cs(kind, heading, psi_fixed, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, t, c, s):
    """``reference_terms`` with the cosine and sine of ``theta = p3 t + p4`` given (``c``, ``s``; the
    circle and the lemniscate read them), so that a loop over envs can take them from ``sincos``
    without the libm branch of ``_cos_sin``, which stops LLVM vectorising the loop."""
    x, y, dx, dy, ddx, ddy, dddx, dddy = _path_terms(kind, p0, p1, p2, p3, p4, p5, p6, p7, p8, t, c, s)
    if heading == FIXED:
        return x, y, psi_fixed, dx, dy, 0.0, ddx, ddy, 0.0
    # A line's heading is its course and a circle's turns at w = p3: exact, and no division.
    if kind == LINE:
        return x, y, p4, dx, dy, 0.0, ddx, ddy, 0.0
    if kind == CIRCLE:
        return x, y, p3 * t + p5, dx, dy, p3, ddx, ddy, 0.0
    # psi = atan2(y', x'): psi' = N / D with N = x' y'' - y' x'', D = x'^2 + y'^2, and
    # psi'' = (N' D - N D') / D^2 with N' = x' y''' - y' x''' (the x'' y'' terms cancel), D' = 2 (x' x'' + y' y'').
    # One division, by D: three took most of the kernel's track stage.
    inv = 1.0 / (dx * dx + dy * dy)
    dpsi = (dx * ddy - dy * ddx) * inv
    ddpsi = ((dx * dddy - dy * dddx) - 2.0 * dpsi * (dx * ddx + dy * ddy)) * inv
    if kind == LEMNISCATE:
        psi = _lemniscate_branch(math.atan2(dy, dx)) + p5
    else:  # the branch [p9, p9 + 2 pi) holds this segment's heading (found by the draw)
        a = math.atan2(dy, dx) - p9
        psi = p9 + a - TWO_PI * np.floor(a / TWO_PI)
    return x, y, psi, dx, dy, dpsi, ddx, ddy, ddpsi


# Inlined into the kernel's per-env loops: as a call, its array argument would cost a refcount pair per env.
@njit(cache=True, inline="always")
def reference_at(kind, heading, ref, i, t):
    """The 9-tuple of ``reference_terms`` for env ``i``'s row of ``ref`` (n, N_REF_SLOTS) at time t (s).

    For the waypoints it finds the lap ``n = floor(t / P)`` and the segment holding ``t - n P``, and
    shifts the segment's start time by ``n P`` and its heading branch by ``2 pi turns n``.
    """
    j = N_HEADER
    t0 = ref[i, j + B_T0]
    branch = ref[i, j + B_BRANCH]
    if kind == WAYPOINTS:
        period = ref[i, H_PERIOD]
        laps = np.floor(t / period)
        local = t - laps * period
        for k in range(1, int(ref[i, H_COUNT])):
            if ref[i, N_HEADER + k * BLOCK + B_T0] <= local:
                j = N_HEADER + k * BLOCK
        t0 = ref[i, j + B_T0] + laps * period
        branch = ref[i, j + B_BRANCH] + TWO_PI * ref[i, H_TURNS] * laps
    return reference_terms(
        kind, heading, ref[i, H_PSI],
        ref[i, j], ref[i, j + 1], ref[i, j + 2], ref[i, j + 3], ref[i, j + 4],
        ref[i, j + 5], ref[i, j + 6], ref[i, j + 7], t0, branch, t,
    )  # fmt: skip


@inner_njit
def reference_series(kind, heading, ref, i, times):
    """``reference_at`` at each of ``times`` (s): float64 (len(times), 9) in the 9-tuple's order."""
    out = np.empty((times.shape[0], 9))
    for m in range(times.shape[0]):
        terms = reference_at(kind, heading, ref, i, times[m])
        for c in range(9):
            out[m, c] = terms[c]
    return out


# ----------------------------------------------------------------------------------------------
# The per-episode draw (called by the kernel's reset, once per episode: arrays are fine here).


@inner_njit
def _uniform(lo, hi, u, f, m):
    """Field f's draw from uniform ``u[m]``; a fixed value is taken as is (no ``lo + 0 u`` rounding)."""
    return lo[f] if lo[f] == hi[f] else lo[f] + (hi[f] - lo[f]) * u[m]


@inner_njit
def draw_reference(kind, count, lo, hi, u, ref, i):
    """Fill env i's row of ``ref`` (n, N_REF_SLOTS) from the field bounds ``lo``/``hi`` (N_FIELDS,)
    and ``N_UNIFORMS`` uniforms ``u`` in [0, 1); the layout is in the module docstring."""
    for s in range(N_REF_SLOTS):
        ref[i, s] = 0.0
    ref[i, H_PSI] = _uniform(lo, hi, u, F_PSI, F_PSI)
    v = _uniform(lo, hi, u, F_SPEED, F_SPEED)
    ref[i, H_SPEED] = v
    if kind == WAYPOINTS:
        _draw_waypoints(count, lo, hi, u, v, ref, i)
        return
    x0, y0 = _uniform(lo, hi, u, F_X, F_X), _uniform(lo, hi, u, F_Y, F_Y)
    size, angle = _uniform(lo, hi, u, F_SIZE, F_SIZE), _uniform(lo, hi, u, F_ANGLE, F_ANGLE)
    j = N_HEADER
    ref[i, j], ref[i, j + 1], ref[i, j + 4] = x0, y0, angle
    ref[i, H_VMAX] = v
    ref[i, H_VMIN] = v
    if kind == LINE:
        ref[i, H_PERIOD] = np.inf
        ref[i, j + 2], ref[i, j + 3] = v * math.cos(angle), v * math.sin(angle)
        ref[i, j + 4] = wrap_angle(angle)
        return
    w = v / size if kind == CIRCLE else TWO_PI * v / (size * LEMNISCATE_PERIMETER)
    ref[i, j + 2], ref[i, j + 3] = size, w
    ref[i, H_PERIOD] = TWO_PI / w
    # The path heading starts in (-pi, pi]: the circle's is theta + pi / 2, the lemniscate's branch
    # shifted by 2 pi when its start lies below -pi.
    if kind == CIRCLE:
        ref[i, j + 5] = wrap_angle(angle + 0.5 * math.pi)
        ref[i, H_TURNS] = 1.0
    else:
        start = _lemniscate_branch(math.atan2(math.cos(2.0 * angle), math.cos(angle)))
        ref[i, j + 5] = TWO_PI if start <= -math.pi else 0.0
        # |(cos th, cos 2 th)|^2 = 4 c^2 - 3 c + 1 with c = cos^2 th: largest 2 at c = 1, least 7/16 at c = 3/8
        ref[i, H_VMAX] = math.sqrt(2.0) * size * w
        ref[i, H_VMIN] = 0.25 * math.sqrt(7.0) * size * w


@inner_njit
def _draw_waypoints(count, lo, hi, u, v, ref, i):
    """The waypoint curve: draw one waypoint per sector, time by chords, spline, bound the speed."""
    pts = np.empty((count, 2))
    cx, cy = 0.5 * (lo[F_X] + hi[F_X]), 0.5 * (lo[F_Y] + hi[F_Y])
    hx, hy = 0.5 * (hi[F_X] - lo[F_X]), 0.5 * (hi[F_Y] - lo[F_Y])
    rotation = _uniform(lo, hi, u, F_ANGLE, F_ANGLE)
    for k in range(count):
        frac = k + 0.5 + WAYPOINT_JITTER * (u[N_FIELDS + 2 * k] - 0.5)
        angle = rotation + TWO_PI * frac / count
        radius = WAYPOINT_RING + (1.0 - WAYPOINT_RING) * u[N_FIELDS + 2 * k + 1]
        pts[k, 0] = cx + hx * radius * math.cos(angle)
        pts[k, 1] = cy + hy * radius * math.sin(angle)
    h = np.empty(count)
    for k in range(count):
        n = (k + 1) % count
        h[k] = math.hypot(pts[n, 0] - pts[k, 0], pts[n, 1] - pts[k, 1]) / v  # > 0: sectors never meet
    coef = _periodic_spline(pts, h)
    # Scale the times so the certified speed bound equals v: with t -> s t, x' -> x' / s.
    s = _speed_bound(coef, h) / v
    t0 = 0.0
    for k in range(count):
        j = N_HEADER + k * BLOCK
        for c in range(2):
            for m in range(4):
                ref[i, j + 4 * c + m] = coef[k, c, m] / s**m
        ref[i, j + B_T0] = t0
        t0 += s * h[k]
    ref[i, H_COUNT] = count
    ref[i, H_PERIOD] = t0
    _heading_branches(ref, i, count)


@inner_njit
def _periodic_spline(pts, h):
    """Periodic cubic spline through ``pts`` (K, 2) with knot intervals ``h`` (K,) s (the last closes
    the curve): coefficients (K, 2, 4) of ``p0 + p1 tau + p2 tau^2 + p3 tau^3`` per segment.

    The knots' second derivatives M solve the cyclic tridiagonal system
    ``h[k-1] M[k-1] + 2 (h[k-1] + h[k]) M[k] + h[k] M[k+1] = 6 (d[k] - d[k-1])``, ``d[k]`` the
    chord slopes. SciPy's ``CubicSpline(bc_type="periodic")`` does this but cannot run inside njit
    (the tests check against it); numba's ``np.linalg.solve`` could, through LAPACK, but a K <= 8
    strictly diagonally dominant system needs no pivoting, so Gaussian elimination here is exact
    and stays in plain loops.
    """
    k_n = pts.shape[0]
    a = np.zeros((k_n, k_n))
    rhs = np.empty((k_n, 2))
    for k in range(k_n):
        p, n = (k - 1) % k_n, (k + 1) % k_n
        a[k, p] += h[p]
        a[k, k] += 2.0 * (h[p] + h[k])
        a[k, n] += h[k]
        for c in range(2):
            rhs[k, c] = 6.0 * ((pts[n, c] - pts[k, c]) / h[k] - (pts[k, c] - pts[p, c]) / h[p])
    for col in range(k_n):  # forward elimination, then back substitution
        for row in range(col + 1, k_n):
            f = a[row, col] / a[col, col]
            for m in range(col, k_n):
                a[row, m] -= f * a[col, m]
            for c in range(2):
                rhs[row, c] -= f * rhs[col, c]
    mm = np.empty((k_n, 2))
    for row in range(k_n - 1, -1, -1):
        for c in range(2):
            acc = rhs[row, c]
            for m in range(row + 1, k_n):
                acc -= a[row, m] * mm[m, c]
            mm[row, c] = acc / a[row, row]
    coef = np.empty((k_n, 2, 4))
    for k in range(k_n):
        n = (k + 1) % k_n
        for c in range(2):
            coef[k, c, 0] = pts[k, c]
            coef[k, c, 1] = (pts[n, c] - pts[k, c]) / h[k] - h[k] * (2.0 * mm[k, c] + mm[n, c]) / 6.0
            coef[k, c, 2] = 0.5 * mm[k, c]
            coef[k, c, 3] = (mm[n, c] - mm[k, c]) / (6.0 * h[k])
    return coef


@inner_njit
def _speed_bound(coef, h):
    """An upper bound on the spline's speed (m/s): the largest sampled speed plus half a sample spacing
    times the largest |acceleration| (|x''| is linear along a segment, so largest at an end)."""
    bound = 0.0
    for k in range(h.shape[0]):
        step = h[k] / SEGMENT_SAMPLES
        acc = 0.0
        top = 0.0
        for m in range(SEGMENT_SAMPLES + 1):
            tau = m * step
            vx = coef[k, 0, 1] + tau * (2.0 * coef[k, 0, 2] + 3.0 * tau * coef[k, 0, 3])
            vy = coef[k, 1, 1] + tau * (2.0 * coef[k, 1, 2] + 3.0 * tau * coef[k, 1, 3])
            top = max(top, math.hypot(vx, vy))
            if m == 0 or m == SEGMENT_SAMPLES:
                ax = 2.0 * coef[k, 0, 2] + 6.0 * tau * coef[k, 0, 3]
                ay = 2.0 * coef[k, 1, 2] + 6.0 * tau * coef[k, 1, 3]
                acc = max(acc, math.hypot(ax, ay))
        bound = max(bound, top + 0.5 * step * acc)
    return bound


@inner_njit
def _heading_branches(ref, i, count):
    """Each segment's heading branch, the turns per lap and the sampled speed range of env i's curve.

    The tangent angle is unwrapped along samples of the whole lap; segment k's branch is its sampled
    range widened by half the remaining gap to 2 pi on each side (a cubic's velocity is a parabola,
    whose tangent never sweeps 2 pi within a segment), so ``reference_terms`` reads it without jumps.
    """
    prev = psi = start = 0.0
    vmax, vmin = 0.0, np.inf
    for k in range(count):
        j = N_HEADER + k * BLOCK
        period = ref[i, H_PERIOD]
        end = ref[i, j + BLOCK + B_T0] if k + 1 < count else period
        step = (end - ref[i, j + B_T0]) / SEGMENT_SAMPLES
        low, high = np.inf, -np.inf
        for m in range(SEGMENT_SAMPLES + 1):
            tau = m * step
            vx = ref[i, j + 1] + tau * (2.0 * ref[i, j + 2] + 3.0 * tau * ref[i, j + 3])
            vy = ref[i, j + 5] + tau * (2.0 * ref[i, j + 6] + 3.0 * tau * ref[i, j + 7])
            a = math.atan2(vy, vx)
            if k == 0 and m == 0:
                psi, start = a, a
            else:
                d = a - prev
                psi += d - TWO_PI * np.floor((d + math.pi) / TWO_PI)  # the step wrapped to [-pi, pi)
            prev = a
            low, high = min(low, psi), max(high, psi)
            speed = math.hypot(vx, vy)
            vmax, vmin = max(vmax, speed), min(vmin, speed)
        ref[i, j + B_BRANCH] = low - 0.5 * (TWO_PI - (high - low))
    ref[i, H_TURNS] = np.round((psi - start) / TWO_PI)
    ref[i, H_VMAX] = vmax
    ref[i, H_VMIN] = vmin
