"""The intervention task's arm schedule: the ``manipulator`` keyword, its per-episode draw
and the compiled evaluation of the prescribed joints q(t), q'(t), q''(t).

Joints q1 (yaw), q2 (shoulder pitch), q3 (elbow pitch), rad (``ubvms_gym.sim.arm``); the wrist roll
q4 moves nothing in the plane and stays at its stowed value. Times in s since the episode's start.

The schedule. The arm starts stowed and still. Reach k (k = 0 .. ``reaches`` - 1) waits its pause
``P_k``, then moves from the last reach's target (stow for k = 0) to its own target ``q_k`` along a
minimum-jerk profile of duration ``T_k`` (``arm.min_jerk``): it starts at
``s_k = s_{k-1} + T_{k-1} + P_k`` (``s_0 = P_0``). After the last reach the arm holds its target.
Targets are drawn uniformly in the joint box ``targets`` (``[q1, q2, q3]``, each a number or
``[low, high]``), durations in ``duration`` and pauses in ``pause``. With probability
``payload_probability`` per episode a payload of dry mass drawn in ``payload_mass`` (kg) is grasped
at the end of one reach (drawn uniformly among them): at the first control-step boundary at or after
that reach's end, while the arm is at rest in its pause. The grasp is impulsive and conserves the
system's momentum (docs/manipulator.md): the payload is at rest in the water when taken.

Kernel layout. ``compile_manipulator`` gives ``acodes`` int64 (2,) = reaches (-1: no arm), 1 if a
payload may be drawn; ``alo``/``ahi`` (``N_DRAW``,) the draw bounds of ``D_*`` slots; ``arow`` the
``ArmParams.as_array`` row (no payload). A row of ``row_size(reaches)`` float64 per env holds the
drawn episode: the header (``H_*``: held 0/1, the held payload's inertia ``m + m_a`` and drag factor,
its dry mass, the pick-up time (inf if none), the reach count), then per reach ``BLOCK`` slots
(start s, duration T, target q1, q2, q3). ``draw_schedule`` fills it from ``n_uniforms`` uniforms
(5 per reach, then 3 for the payload if it may be drawn), taken after every other draw of a reset.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar

import numpy as np
from numba import njit
from pydantic import AfterValidator, Field, model_validator
from typing_extensions import Self

from ubvms_gym.sim.arm import A_S1, A_S2, A_S3, min_jerk
from ubvms_gym.sim.disturbances import NonNegative, Seconds, Value, _range
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.params import MAX_ARM_MASS, MAX_JOINT_ANGLE, NOMINAL_ARM, ArmParams
from ubvms_gym.validation import Integer, Model, Number, Ordered, validated

MAX_REACHES = 32
#: Shortest reach and pause, s: below 0.1 s a reach's wrench grows past any flipper's (as 1/T^2).
MIN_SECONDS = 0.1
# Header slots of a schedule row, then BLOCK slots per reach.
H_HELD, H_MP, H_KDP, H_PMASS, H_PICK, H_COUNT = range(6)
N_HEADER = 6
B_START, B_DUR, B_Q = 0, 1, 2
BLOCK = 5
# Draw slots: the target box (3), duration, pause, payload mass; then constants of the payload.
D_Q, D_DUR, D_PAUSE, D_MASS, D_PROB, D_PADDED, D_PDRAG = 0, 3, 4, 5, 6, 7, 8
N_DRAW = 9
#: The default target box (rad): q1 +-1.2 (ahead to either side), q2 [-0.6, 0.4], q3 [0, 1.2].
DEFAULT_TARGETS: tuple[tuple[float, float], ...] = ((-1.2, 1.2), (-0.6, 0.4), (0.0, 1.2))


def _at_least(minimum: float) -> AfterValidator:
    def check(value: float | tuple[float, float]) -> float | tuple[float, float]:
        low = value[0] if isinstance(value, tuple) else value
        if low < minimum:
            raise ValueError(
                f"must be at least {minimum:g} s, got {list(value) if isinstance(value, tuple) else value!r}"
            )
        return value

    return AfterValidator(check)


def _ordered(value: float | tuple[float, float]) -> float | tuple[float, float]:
    if isinstance(value, tuple) and not value[0] <= value[1]:
        raise ValueError(f"needs low <= high, got {list(value)!r}")
    return value


def _within(bound: float, unit: str) -> AfterValidator:
    """A number or ``[low, high]`` within +-``bound`` (a physical ceiling, ``ubvms_gym.sim.params``)."""

    def check(value: float | tuple[float, float]) -> float | tuple[float, float]:
        ends = value if isinstance(value, tuple) else (value,)
        if max(abs(e) for e in ends) > bound:
            raise ValueError(
                f"must be within +-{bound:g}{unit}, got {list(value) if isinstance(value, tuple) else value!r}"
            )
        return value

    return AfterValidator(check)


Range = Annotated[Value, AfterValidator(_ordered), _within(MAX_JOINT_ANGLE, " rad")]
Duration = Annotated[Seconds, AfterValidator(_ordered), _at_least(MIN_SECONDS)]
Mass = Annotated[NonNegative, AfterValidator(_ordered), _within(MAX_ARM_MASS, " kg")]


class ManipulatorSpec(Model):
    """The ``manipulator`` keyword of ``UBVMS-Intervention-v0`` (module docstring for the schedule).

    Every number may be a ``[low, high]`` pair, drawn uniformly per episode.
    """

    reaches: Annotated[Integer, Field(ge=0, le=MAX_REACHES, description=f"an integer in [0, {MAX_REACHES}]")] = 4
    targets: Annotated[
        tuple[Range, Range, Range], Ordered, Field(description="[q1, q2, q3] (rad), each a number or [low, high]")
    ] = DEFAULT_TARGETS  # type: ignore[assignment]
    duration: Duration = (1.0, 3.0)
    pause: Duration = (0.5, 3.0)
    payload_probability: Annotated[Number, Field(ge=0.0, le=1.0, description="a probability in [0, 1]")] = 0.0
    payload_mass: Mass = (0.5, 2.0)
    arm: Annotated[ArmParams, Field(description="a dict of arm parameter overrides")] = NOMINAL_ARM
    unknown_keys: ClassVar[str] = "has unknown key(s) {keys}; valid keys: {valid}"

    @model_validator(mode="after")
    def _payload_is_drawn(self) -> Self:
        if self.arm.payload_mass != 0.0:
            raise ValueError(
                "arm.payload_mass must be 0: the task draws the payload (payload_probability, payload_mass)"
            )
        return self

    def as_dict(self) -> dict[str, Any]:
        """The spec as plain data (lists, not tuples), defaults filled; ``arm`` as its overrides."""
        out = self.model_dump(exclude={"arm"})
        out = {k: [list(v) if isinstance(v, tuple) else v for v in x] if k == "targets" else x for k, x in out.items()}
        return {k: list(v) if isinstance(v, tuple) and k != "targets" else v for k, v in out.items()}


def parse_manipulator(spec: Any, where: str = "manipulator") -> ManipulatorSpec:
    """The spec (a dict, a ``ManipulatorSpec`` or None for the defaults) validated. Raises ValueError
    naming the bad key or value."""
    if isinstance(spec, ManipulatorSpec):
        return spec
    return validated(dict[str, ManipulatorSpec], {where: {} if spec is None else spec})[where]


def row_size(reaches: int) -> int:
    """Slots of one env's schedule row."""
    return N_HEADER + BLOCK * max(reaches, 1)


@inner_njit
def n_uniforms(acodes):
    """Uniforms one reset draws for the schedule: 5 per reach, 3 more when a payload may be drawn."""
    return 5 * acodes[0] + (3 if acodes[1] != 0 else 0)


def compile_manipulator(spec: ManipulatorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(acodes, alo, ahi, arow)`` of the kernel (module docstring)."""
    arm = spec.arm
    drawn = spec.payload_probability > 0.0 and spec.reaches > 0  # no reach, no payload, no draw
    acodes = np.array([spec.reaches, 1 if drawn else 0], dtype=np.int64)
    lo, hi = np.zeros(N_DRAW), np.zeros(N_DRAW)
    for j, value in enumerate((*spec.targets, spec.duration, spec.pause, spec.payload_mass)):
        lo[j], hi[j] = _range(value)
    lo[D_PROB] = hi[D_PROB] = spec.payload_probability
    lo[D_PADDED] = hi[D_PADDED] = arm.payload_added_mass
    # The drag factor of the payload sphere once held (ArmParams gives 0 while payload_mass is 0).
    lo[D_PDRAG] = hi[D_PDRAG] = arm.replace(payload_mass=1.0).payload_drag_factor()
    return acodes, lo, hi, arm.as_array()


# Inlined: called with constant slots, a called function would compile once per slot.
@njit(cache=True, inline="always")
def _draw(lo, hi, j, u):
    """Slot ``j``'s value: ``lo[j]`` when fixed, else uniform in ``[lo[j], hi[j]]`` from ``u`` in [0, 1)."""
    return lo[j] if lo[j] == hi[j] else lo[j] + (hi[j] - lo[j]) * u


@inner_njit
def draw_schedule(acodes, lo, hi, u, row, i):
    """Fill ``row[i]`` (a schedule row) from the uniforms ``u`` (``n_uniforms``) in [0, 1)."""
    nr = acodes[0]
    t = 0.0
    for k in range(nr):
        o = N_HEADER + BLOCK * k
        for j in range(3):
            row[i, o + B_Q + j] = _draw(lo, hi, D_Q + j, u[5 * k + j])
        dur = _draw(lo, hi, D_DUR, u[5 * k + 3])
        t += _draw(lo, hi, D_PAUSE, u[5 * k + 4])
        row[i, o + B_START] = t
        row[i, o + B_DUR] = dur
        t += dur
    row[i, H_HELD] = 0.0
    row[i, H_MP] = 0.0
    row[i, H_KDP] = 0.0
    row[i, H_PMASS] = 0.0
    row[i, H_PICK] = math.inf
    row[i, H_COUNT] = nr
    if acodes[1] and nr > 0 and u[5 * nr] < lo[D_PROB]:
        k = min(int(u[5 * nr + 1] * nr), nr - 1)
        o = N_HEADER + BLOCK * k
        mass = _draw(lo, hi, D_MASS, u[5 * nr + 2])
        row[i, H_PMASS] = mass
        row[i, H_MP] = mass + lo[D_PADDED]
        row[i, H_KDP] = lo[D_PDRAG]
        row[i, H_PICK] = row[i, o + B_START] + row[i, o + B_DUR]


@inner_njit
def reach_lanes(row, i, arow, t):
    """The two reaches a control step starting at ``t`` can see: the one under way (or last done)
    and the next. Returns 16 scalars: ``q_a`` (3), ``q_b`` (3), start, duration, ``q_n`` (3), next
    start, next duration, and the current reach target (3, the next's during a pause before it).

    Before the first reach the "current" one is stow to stow starting at +inf (``min_jerk`` then
    gives stow exactly, at rest); after the last, the next starts at +inf."""
    nr = int(row[i, H_COUNT])
    k = -1
    for j in range(nr):
        if row[i, N_HEADER + BLOCK * j + B_START] <= t:
            k = j
    s1, s2, s3 = arow[A_S1], arow[A_S2], arow[A_S3]
    if k < 0:
        qa1, qa2, qa3, qb1, qb2, qb3, s, dur = s1, s2, s3, s1, s2, s3, math.inf, 1.0
    else:
        o = N_HEADER + BLOCK * k
        if k == 0:
            qa1, qa2, qa3 = s1, s2, s3
        else:
            p = o - BLOCK
            qa1, qa2, qa3 = row[i, p + B_Q], row[i, p + B_Q + 1], row[i, p + B_Q + 2]
        qb1, qb2, qb3 = row[i, o + B_Q], row[i, o + B_Q + 1], row[i, o + B_Q + 2]
        s, dur = row[i, o + B_START], row[i, o + B_DUR]
    if k + 1 < nr:
        o = N_HEADER + BLOCK * (k + 1)
        qn1, qn2, qn3 = row[i, o + B_Q], row[i, o + B_Q + 1], row[i, o + B_Q + 2]
        sn, dn = row[i, o + B_START], row[i, o + B_DUR]
    else:
        qn1, qn2, qn3, sn, dn = qb1, qb2, qb3, math.inf, 1.0
    # The target shown: the reach under way, else (in a pause, or before the first) the next one.
    if k >= 0 and t < s + dur or k + 1 >= nr:
        g1, g2, g3 = qb1, qb2, qb3
    else:
        g1, g2, g3 = qn1, qn2, qn3
    return qa1, qa2, qa3, qb1, qb2, qb3, s, dur, qn1, qn2, qn3, sn, dn, g1, g2, g3


@inner_njit
def joints_at(t, qa1, qa2, qa3, qb1, qb2, qb3, s, dur, qn1, qn2, qn3, sn, dn):
    """``(q1, q2, q3, q1', q2', q3', q1'', q2'', q3'')`` at ``t`` (s) from ``reach_lanes``'s 13
    scalars: the next reach once ``t >= sn``, else the current one (rad, rad/s, rad/s^2)."""
    # Selects, not branches: the kernel evaluates this in loops over envs that LLVM vectorises.
    nxt = t >= sn
    a1, a2, a3 = (qb1, qb2, qb3) if nxt else (qa1, qa2, qa3)
    b1, b2, b3 = (qn1, qn2, qn3) if nxt else (qb1, qb2, qb3)
    x = t - (sn if nxt else s)
    d = dn if nxt else dur
    a1, d1, e1 = min_jerk(a1, b1, d, x)
    a2, d2, e2 = min_jerk(a2, b2, d, x)
    a3, d3, e3 = min_jerk(a3, b3, d, x)
    return a1, a2, a3, d1, d2, d3, e1, e2, e3


@inner_njit
def schedule_at(row, i, arow, t):
    """Env i's joints at ``t`` (s) from its schedule row: ``joints_at``'s 9 values."""
    r = reach_lanes(row, i, arow, t)
    return joints_at(t, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12])


def joint_series(row: np.ndarray, arm: ArmParams, times: np.ndarray) -> np.ndarray:
    """The joints of one schedule row (``row_size`` slots) at ``times`` (s): shape (len(times), 9),
    q1-q3 (rad), their rates (rad/s) and accelerations (rad/s^2)."""
    rows, arow = np.asarray(row, dtype=np.float64)[None, :], arm.as_array()
    return np.array([schedule_at(rows, 0, arow, float(t)) for t in np.asarray(times, dtype=np.float64)])


__all__ = [
    "DEFAULT_TARGETS",
    "MAX_REACHES",
    "ManipulatorSpec",
    "compile_manipulator",
    "draw_schedule",
    "joint_series",
    "joints_at",
    "n_uniforms",
    "parse_manipulator",
    "reach_lanes",
    "row_size",
    "schedule_at",
]
