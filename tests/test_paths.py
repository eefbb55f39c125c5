"""The reference trajectories (``ubvms_gym.sim.paths``) against independent computations: central
finite differences of the compiled functions, hand values, closed forms, SciPy's periodic spline and
a plain-NumPy restatement; and the ``reference`` keyword's validation messages."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

from ubvms_gym.sim import paths
from ubvms_gym.sim.paths import (
    BLOCK,
    F_ANGLE,
    F_SIZE,
    F_SPEED,
    F_X,
    F_Y,
    H_COUNT,
    H_PERIOD,
    H_TURNS,
    H_VMAX,
    H_VMIN,
    N_FIELDS,
    N_HEADER,
    N_UNIFORMS,
    compile_reference,
    draw_row,
    reference_at,
    reference_series,
    reference_terms,
    validate_reference,
)

SPECS: dict[str, dict[str, Any]] = {
    "line": {"type": "line", "start": [[-1.0, 1.0], 0.5], "course": [-math.pi, math.pi], "speed": [0.1, 0.4]},
    "circle": {"type": "circle", "centre": [0.3, [-1.0, 1.0]], "radius": [1.0, 3.0], "speed": [0.1, 0.3],
               "phase": [-math.pi, math.pi]},
    "lemniscate": {"type": "lemniscate", "centre": [[-0.5, 0.5], -0.2], "size": [1.0, 2.5], "speed": [0.1, 0.3],
                   "phase": [-math.pi, math.pi]},
    "waypoints": {"type": "waypoints", "count": 5, "box": [[-2.0, 2.0], [-1.5, 1.0]], "speed": [0.15, 0.35],
                  "phase": 0.4},
}  # fmt: skip
HEADINGS = {"path": {}, "fixed": {"heading": "fixed", "psi": [-1.0, 2.0]}}


def _draw(spec: dict[str, Any], seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(codes, row as a (1, N_REF_SLOTS) table, the uniforms)`` of one episode."""
    u = np.random.default_rng(seed).random(N_UNIFORMS)
    codes, _, _ = compile_reference(spec)
    return codes, draw_row(spec, u)[None, :], u


def _series(codes: np.ndarray, ref: np.ndarray, times: np.ndarray) -> np.ndarray:
    return reference_series(codes[0], codes[1], ref, 0, np.asarray(times, dtype=np.float64))


def _knots(ref: np.ndarray) -> np.ndarray:
    """The waypoint curve's knot times over one lap, t_0 = 0 .. t_K = P (s)."""
    k = int(ref[0, H_COUNT])
    starts = [ref[0, N_HEADER + j * BLOCK + paths.B_T0] for j in range(k)]
    return np.array([*starts, ref[0, H_PERIOD]])


def _sample_times(codes: np.ndarray, ref: np.ndarray, rng: np.random.Generator, margin: float) -> np.ndarray:
    """Times over two laps (50 s of a line), at least ``margin`` s from every waypoint knot."""
    period = ref[0, H_PERIOD]
    span = 50.0 if math.isinf(period) else 2.0 * period
    t = rng.uniform(margin, span, 400)
    if codes[0] == paths.WAYPOINTS:
        knots = np.concatenate([_knots(ref), _knots(ref)[1:] + period])
        t = t[np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > margin]
    return t


@pytest.mark.parametrize("heading", list(HEADINGS))
@pytest.mark.parametrize("kind", list(SPECS))
def test_derivatives_match_central_differences(kind: str, heading: str) -> None:
    # Five-point central differences (error ~h^4): the velocity from the position, the acceleration
    # from the compiled velocity and from the position's second differences. Fourth order because a
    # waypoint curve's path heading turns fast where the curve slows in a bend (psi''' ~ 1e4 rad/s^3).
    rng = np.random.default_rng(1)
    h, h2 = 1e-4, 1e-3
    pos, vel, acc = slice(0, 3), slice(3, 6), slice(6, 9)
    for seed in range(4):
        codes, ref, _ = _draw({**SPECS[kind], **HEADINGS[heading]}, seed)
        t = _sample_times(codes, ref, rng, margin=3 * h2)
        mid = _series(codes, ref, t)
        near = {m: _series(codes, ref, t + m * h) for m in (-2, -1, 1, 2)}
        first = (8 * (near[1] - near[-1]) - (near[2] - near[-2])) / (12 * h)
        np.testing.assert_allclose(first[:, pos], mid[:, vel], rtol=0, atol=2e-9)
        np.testing.assert_allclose(first[:, vel], mid[:, acc], rtol=0, atol=2e-9)
        wide = {m: _series(codes, ref, t + m * h2) for m in (-2, -1, 1, 2)}
        second = (16 * (wide[1] + wide[-1]) - (wide[2] + wide[-2]) - 30 * mid) / (12 * h2**2)
        np.testing.assert_allclose(second[:, pos], mid[:, acc], rtol=0, atol=2e-7)


def test_circle_radius_speed_and_heading_by_hand() -> None:
    spec = {"type": "circle", "centre": [0.5, -0.3], "radius": 2.0, "speed": 0.2, "phase": 0.4}
    codes, ref, _ = _draw(spec, 0)
    t = np.linspace(0.0, 200.0, 1001)
    out = _series(codes, ref, t)
    np.testing.assert_allclose(np.hypot(out[:, 0] - 0.5, out[:, 1] + 0.3), 2.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.hypot(out[:, 3], out[:, 4]), 0.2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.hypot(out[:, 6], out[:, 7]), 0.2**2 / 2.0, rtol=0, atol=1e-15)  # v^2 / R
    # psi = theta + pi / 2 with w = v / R (0.4 + pi / 2 is already in (-pi, pi])
    np.testing.assert_allclose(out[:, 2], 0.4 + 0.1 * t + math.pi / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[:, 5], 0.1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 8], 0.0, rtol=0, atol=1e-15)
    assert ref[0, H_PERIOD] == pytest.approx(2 * math.pi * 2.0 / 0.2, rel=1e-15)
    assert out[0, :2] == pytest.approx([0.5 + 2 * math.cos(0.4), -0.3 + 2 * math.sin(0.4)], abs=1e-15)


def test_lemniscate_against_its_closed_form() -> None:
    spec = {"type": "lemniscate", "centre": [0.2, -0.1], "size": 1.5, "speed": 0.25, "phase": 0.3}
    codes, ref, _ = _draw(spec, 0)
    perimeter = quad(lambda th: math.hypot(math.cos(th), math.cos(2 * th)), 0.0, 2 * math.pi, epsabs=1e-13)[0]
    assert paths.LEMNISCATE_PERIMETER == pytest.approx(perimeter, rel=1e-13)
    w = 2 * math.pi * 0.25 / (1.5 * perimeter)
    t = np.linspace(0.0, 100.0, 777)
    th = w * t + 0.3
    out = _series(codes, ref, t)
    np.testing.assert_allclose(out[:, 0], 0.2 + 1.5 * np.sin(th), rtol=0, atol=1e-13)
    np.testing.assert_allclose(out[:, 1], -0.1 + 1.5 * np.sin(th) * np.cos(th), rtol=0, atol=1e-13)
    # speed is the mean speed: the arc length of a lap over its period, integrated independently
    period = ref[0, H_PERIOD]
    assert period == pytest.approx(2 * math.pi / w, rel=1e-13)
    arc = quad(lambda s: math.hypot(*_series(codes, ref, [s])[0, 3:5]), 0.0, period, limit=200)[0]
    assert arc / period == pytest.approx(0.25, rel=1e-9)
    speed = np.hypot(out[:, 3], out[:, 4])
    assert ref[0, H_VMAX] == pytest.approx(math.sqrt(2) * 1.5 * w, rel=1e-14)
    assert ref[0, H_VMIN] == pytest.approx(math.sqrt(7) / 4 * 1.5 * w, rel=1e-14)
    assert ref[0, H_VMIN] - 1e-15 <= speed.min() and speed.max() <= ref[0, H_VMAX] + 1e-15
    assert ref[0, H_TURNS] == 0.0


def _numpy_reference(kind: str, fields: dict[str, float], heading: str, t: np.ndarray) -> np.ndarray:
    """The analytic references restated in plain NumPy, (len(t), 9); path heading by np.unwrap."""
    x0, y0, size, v, ang = fields["x"], fields["y"], fields["size"], fields["speed"], fields["angle"]
    if kind == "line":
        z = np.zeros_like(t)
        p = [x0 + v * math.cos(ang) * t, y0 + v * math.sin(ang) * t]
        d1, d2, d3 = [z + v * math.cos(ang), z + v * math.sin(ang)], [z, z], [z, z]
    elif kind == "circle":
        w = v / size
        th = w * t + ang
        p = [x0 + size * np.cos(th), y0 + size * np.sin(th)]
        d1 = [-size * w * np.sin(th), size * w * np.cos(th)]
        d2 = [-size * w**2 * np.cos(th), -size * w**2 * np.sin(th)]
        d3 = [size * w**3 * np.sin(th), -size * w**3 * np.cos(th)]
    else:
        w = 2 * math.pi * v / (size * paths.LEMNISCATE_PERIMETER)
        th = w * t + ang
        p = [x0 + size * np.sin(th), y0 + 0.5 * size * np.sin(2 * th)]
        d1 = [size * w * np.cos(th), size * w * np.cos(2 * th)]
        d2 = [-size * w**2 * np.sin(th), -2 * size * w**2 * np.sin(2 * th)]
        d3 = [-size * w**3 * np.cos(th), -4 * size * w**3 * np.cos(2 * th)]
    if heading == "fixed":
        psi, dpsi, ddpsi = np.full_like(t, fields["psi"]), 0 * t, 0 * t
    else:
        psi = np.unwrap(np.arctan2(d1[1], d1[0]))
        num, den = d1[0] * d2[1] - d1[1] * d2[0], d1[0] ** 2 + d1[1] ** 2
        dpsi = num / den
        dnum, dden = d1[0] * d3[1] - d1[1] * d3[0], 2 * (d1[0] * d2[0] + d1[1] * d2[1])
        ddpsi = (dnum * den - num * dden) / den**2
    return np.stack([p[0], p[1], psi, d1[0], d1[1], dpsi, d2[0], d2[1], ddpsi], axis=1)


@pytest.mark.parametrize("heading", list(HEADINGS))
@pytest.mark.parametrize("kind", ["line", "circle", "lemniscate"])
def test_compiled_equals_a_numpy_restatement(kind: str, heading: str) -> None:
    spec = {**SPECS[kind], **HEADINGS[heading]}
    codes, lo, hi = compile_reference(spec)
    for seed in range(3):
        _, ref, u = _draw(spec, seed)
        drawn = {  # each field's uniform draw restated; fixed fields are taken as given
            name: lo[s] if lo[s] == hi[s] else lo[s] + (hi[s] - lo[s]) * u[s]
            for name, s in {"psi": 0, "x": F_X, "y": F_Y, "size": F_SIZE, "speed": F_SPEED, "angle": F_ANGLE}.items()
        }
        span = 120.0 if kind == "line" else 2 * ref[0, H_PERIOD]  # two laps: the heading's branch never jumps
        t = np.linspace(0.0, span, 20001)  # dense, so np.unwrap follows the heading from t = 0
        expected = _numpy_reference(kind, drawn, heading, t)
        got = _series(codes, ref, t)
        if heading == "path" and kind != "line":  # the same branch at t = 0 (the atan2 one, in (-pi, pi])
            assert -math.pi < got[0, 2] <= math.pi
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_fixed_fields_are_taken_as_given_and_ranges_drawn_within() -> None:
    spec = {"type": "circle", "centre": [[1.0, 2.0], -0.5], "radius": 2.0, "speed": [0.1, 0.3], "heading": "fixed",
            "psi": 0.7}  # fmt: skip
    u = np.zeros(N_UNIFORMS)
    row = draw_row(spec, u)
    assert row[paths.H_PSI] == 0.7 and row[paths.H_SPEED] == 0.1
    assert row[N_HEADER : N_HEADER + 4].tolist() == [1.0, -0.5, 2.0, 0.05]  # cx, cy, R, w = v / R
    u[F_X], u[F_SPEED] = 0.5, 0.75
    row = draw_row(spec, u)
    assert row[N_HEADER] == 1.5 and row[paths.H_SPEED] == 0.25
    with pytest.raises(ValueError, match=r"uniforms must have shape \(22,\), got \(3,\)"):
        draw_row(spec, np.zeros(3))
    with pytest.raises(ValueError, match=r"uniforms must lie in \[0, 1\), got values in \[0.0, 1.0\]"):
        draw_row(spec, np.r_[1.0, np.zeros(N_UNIFORMS - 1)])
    assert N_UNIFORMS == N_FIELDS + 2 * paths.K_MAX


def _waypoints(spec: dict[str, Any], u: np.ndarray) -> np.ndarray:
    """The drawn waypoints restated, (count, 2): waypoint k at angle phase + 2 pi (k + 1/2 + (u - 1/2) / 2)
    / count and radius 1/2 + u / 2 of the ellipse inscribed in the box."""
    (xl, xh), (yl, yh) = spec["box"]
    k = spec["count"]
    sector = np.arange(k) + 0.5 + 0.5 * (u[N_FIELDS : N_FIELDS + 2 * k : 2] - 0.5)
    angle = spec.get("phase", 0.0) + 2 * np.pi * sector / k
    radius = 0.5 + 0.5 * u[N_FIELDS + 1 : N_FIELDS + 2 * k : 2]
    return np.stack([(xl + xh) / 2 + (xh - xl) / 2 * radius * np.cos(angle),
                     (yl + yh) / 2 + (yh - yl) / 2 * radius * np.sin(angle)], axis=1)  # fmt: skip


@pytest.mark.parametrize("count", [3, 5, 8])
def test_waypoint_curve_through_its_waypoints_closed_and_c2(count: int) -> None:
    spec = {**SPECS["waypoints"], "count": count}
    for seed in range(5):
        codes, ref, u = _draw(spec, seed)
        pts, knots = _waypoints(spec, u), _knots(ref)
        at_knots = _series(codes, ref, knots)
        np.testing.assert_allclose(at_knots[:-1, :2], pts, rtol=0, atol=1e-13)
        np.testing.assert_allclose(at_knots[-1, :2], pts[0], rtol=0, atol=1e-12)  # closes at t = P
        # Each segment's polynomial at its two ends: position, velocity and acceleration agree with
        # the next segment's start (the last with the first's), so the curve is C2 and closed.
        ends, starts = [], []
        for k in range(count):
            block = ref[0, N_HEADER + k * BLOCK : N_HEADER + (k + 1) * BLOCK]
            ends.append(reference_terms(codes[0], 1, 0.0, *block, knots[k + 1]))
            starts.append(reference_terms(codes[0], 1, 0.0, *block, knots[k]))
        np.testing.assert_allclose(np.array(ends), np.roll(np.array(starts), -1, axis=0), rtol=0, atol=1e-11)
        # One-sided differences across each knot from the left and from the right agree to O(h).
        h = 1e-5
        for tk in knots[1:]:
            left = _series(codes, ref, [tk - 2 * h, tk - h, tk - 1e-9])
            right = _series(codes, ref, [tk + 1e-9, tk + h, tk + 2 * h])
            for lag, (lo, hi) in enumerate([(0, 3), (3, 6)]):
                back = (3 * left[2, lo:hi] - 4 * left[1, lo:hi] + left[0, lo:hi]) / (2 * h)
                fwd = (-3 * right[0, lo:hi] + 4 * right[1, lo:hi] - right[2, lo:hi]) / (2 * h)
                np.testing.assert_allclose(back[:2], fwd[:2], rtol=0, atol=1e-6, err_msg=f"derivative {lag + 1}")


def test_waypoint_curve_is_scipys_periodic_spline() -> None:
    for seed in range(6):
        codes, ref, u = _draw(SPECS["waypoints"], seed)
        pts, knots = _waypoints(SPECS["waypoints"], u), _knots(ref)
        spline = CubicSpline(knots, np.vstack([pts, pts[:1]]), bc_type="periodic")
        t = np.random.default_rng(seed).uniform(0.0, 3 * knots[-1], 500)
        got = _series(codes, ref, t)
        local = np.mod(t, knots[-1])
        for order, cols in enumerate([[0, 1], [3, 4], [6, 7]]):
            np.testing.assert_allclose(got[:, cols], spline(local, order), rtol=0, atol=1e-11)
        # knot intervals proportional to the chords (chord-length timing, one scale for all)
        chords = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
        np.testing.assert_allclose(np.diff(knots) / chords, np.diff(knots)[0] / chords[0], rtol=1e-12)


def test_waypoint_speed_bound_and_path_heading_over_many_draws() -> None:
    # 300 episodes of every count: the speed never exceeds the bound, comes within 5 % of it (the
    # timing is not needlessly slow), never stops; the path heading is continuous (no step larger
    # than its rate allows), equals atan2(y', x') mod 2 pi and gains 2 pi per lap times its turns.
    for count in range(paths.K_MIN, paths.K_MAX + 1):
        spec = {**SPECS["waypoints"], "count": count}
        codes, _, _ = compile_reference(spec)
        rng = np.random.default_rng(count)
        for _ in range(300 // (paths.K_MAX - paths.K_MIN + 1)):
            row = draw_row(spec, rng.random(N_UNIFORMS))[None, :]
            period, bound = row[0, H_PERIOD], row[0, paths.H_SPEED]
            t = np.linspace(0.0, 2 * period, 20001)
            out = _series(codes, row, t)
            speed = np.hypot(out[:, 3], out[:, 4])
            assert speed.max() <= bound * (1 + 1e-12)
            assert speed.max() >= 0.95 * bound
            assert speed.min() > 0.0
            assert (row[0, H_VMIN], row[0, H_VMAX]) == pytest.approx((speed.min(), speed.max()), rel=0.01)
            step = np.abs(np.diff(out[:, 2]))
            assert np.all(step <= np.maximum(np.abs(out[:-1, 5]), np.abs(out[1:, 5])) * (t[1] - t[0]) * 1.5 + 1e-9)
            np.testing.assert_allclose(np.cos(out[:, 2]), out[:, 3] / speed, rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.sin(out[:, 2]), out[:, 4] / speed, rtol=0, atol=1e-12)
            lap = _series(codes, row, t[:100] + period)
            np.testing.assert_allclose(lap[:, 2] - out[:100, 2], 2 * math.pi * row[0, H_TURNS], rtol=0, atol=1e-9)
            np.testing.assert_allclose(lap[:, :2], out[:100, :2], rtol=0, atol=1e-11)


def test_reference_at_matches_reference_terms_on_the_segment() -> None:
    codes, ref, _ = _draw(SPECS["waypoints"], 3)
    knots, period = _knots(ref), ref[0, H_PERIOD]
    t = period + 0.5 * (knots[2] + knots[3])  # lap 1, segment 2
    block = ref[0, N_HEADER + 2 * BLOCK : N_HEADER + 3 * BLOCK].copy()
    block[8] += period
    block[9] += 2 * math.pi * ref[0, H_TURNS]
    assert reference_at(codes[0], codes[1], ref, 0, t) == reference_terms(codes[0], codes[1], 0.0, *block, t)


def test_compile_reference_layout() -> None:
    codes, lo, hi = compile_reference({**SPECS["waypoints"], "heading": "fixed", "psi": 0.3, "count": 7})
    assert codes.tolist() == [paths.WAYPOINTS, paths.FIXED, 7]
    assert lo.tolist() == [0.3, -2.0, -1.5, 0.0, 0.15, 0.4] and hi.tolist() == [0.3, 2.0, 1.0, 0.0, 0.35, 0.4]
    codes, lo, hi = compile_reference(SPECS["lemniscate"])
    assert codes.tolist() == [paths.LEMNISCATE, paths.PATH, 0]
    assert lo.tolist() == [0.0, -0.5, -0.2, 1.0, 0.1, -math.pi]
    assert hi.tolist() == [0.0, 0.5, -0.2, 2.5, 0.3, math.pi]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"type": "spiral", "speed": 1.0},
         "reference has unknown type 'spiral'; valid: ['line', 'circle', 'lemniscate', 'waypoints']"),
        ({"speed": 1.0}, "reference is missing required key 'type'"),
        ({"type": "circle", "speed": 0.2}, "reference (type 'circle') is missing required field 'radius'"),
        ({"type": "circle", "radius": -1.0, "speed": 0.2}, "reference.radius must be > 0 (m), got -1.0"),
        ({"type": "circle", "radius": [0.0, 2.0], "speed": 0.2}, "reference.radius must be > 0 (m), got [0.0, 2.0]"),
        ({"type": "line", "speed": 0.0}, "reference.speed must be > 0 (m/s), got 0.0"),
        ({"type": "line", "speed": 1e-4}, "reference.speed must be >= 0.001 (m/s), got 0.0001"),
        ({"type": "circle", "radius": [0.001, 1.0], "speed": 0.2}, "reference.radius must be >= 0.01 (m), got [0.001, 1.0]"),
        ({"type": "waypoints", "box": [[0.0, 0.05], [0.0, 1.0]], "speed": 0.2}, "reference.box[0] (x) needs high - low >= 0.1 (m), got [0.0, 0.05]"),
        ({"type": "line", "speed": "fast"}, "reference.speed must be a number or a [low, high] pair, got 'fast'"),
        ({"type": "line", "speed": 0.1, "course": True},
         "reference.course must be a number or a [low, high] pair, got True"),
        ({"type": "circle", "radius": 2.0, "speed": 0.2, "colour": 1},
         "reference has unknown key(s) ['colour']; valid keys: "
         "['centre', 'heading', 'phase', 'psi', 'radius', 'speed', 'type']"),
        ({"type": "circle", "radius": 2.0, "speed": 0.2, "psi": 0.1},
         "reference (heading 'path') has unknown key(s) ['psi']; valid keys: "
         "['centre', 'heading', 'phase', 'radius', 'speed', 'type']"),
        ({"type": "circle", "radius": 2.0, "speed": 0.2, "heading": "sideways"},
         "reference has unknown heading 'sideways'; valid: ['path', 'fixed']"),
        ({"type": "line", "speed": 0.1, "start": [0.0]},
         "reference.start must be [x, y] (m), each a number or [low, high], got [0.0]"),
        ({"type": "line", "speed": 0.1, "start": [0.0, [2.0, 1.0]]},
         "reference.start[1] (y) range needs low <= high, got [2.0, 1.0]"),
        ({"type": "lemniscate", "size": 1.0, "speed": 0.2, "phase": math.nan}, "reference.phase must not be NaN"),
        ({"type": "waypoints", "speed": 0.1}, "reference (type 'waypoints') is missing required field 'box'"),
        ({"type": "waypoints", "speed": 0.1, "box": [[0.0, 1.0], [1.0, 1.0]]},
         "reference.box[1] (y) needs low < high, got [1.0, 1.0]"),
        ({"type": "waypoints", "speed": 0.1, "box": [[0.0, 1e7], [0.0, 1.0]]},
         "reference.box[0] (x) must be within +-1e+06, got [0.0, 10000000.0]"),
        ({"type": "waypoints", "speed": 0.1, "box": [[0.0, 1.0], [0.0, [1.0, 2.0]]]},
         "reference.box[1] (y)[1] must be a number, got [1.0, 2.0]"),
        ({"type": "waypoints", "speed": 0.1, "box": [[0.0, 1.0], [0.0, 1.0]], "count": 9},
         "reference.count must be an integer in [3, 8], got 9"),
        ({"type": "waypoints", "speed": 0.1, "box": [[0.0, 1.0], [0.0, 1.0]], "count": 4.0},
         "reference.count must be an integer in [3, 8], got 4.0"),
        ("circle", "reference must be a dict, got 'circle'"),
    ],
)  # fmt: skip
def test_validation_names_the_key_and_value(spec: Any, message: str) -> None:
    with pytest.raises(ValueError) as err:
        validate_reference(spec)
    assert str(err.value) == message


def test_validated_spec_has_its_defaults() -> None:
    assert validate_reference({"type": "circle", "radius": 2, "speed": [0.1, 0.3]}) == {
        "type": "circle", "heading": "path", "speed": [0.1, 0.3], "centre": [0.0, 0.0], "radius": 2.0, "phase": 0.0,
    }  # fmt: skip
    fixed = validate_reference({"type": "waypoints", "box": [[0, 1], [0, 2]], "speed": 0.2, "heading": "fixed"})
    assert fixed["psi"] == 0.0 and fixed["count"] == 5 and fixed["box"] == [[0.0, 1.0], [0.0, 2.0]]
    assert fixed["phase"] == 0.0


@pytest.mark.parametrize("heading", sorted(HEADINGS))
@pytest.mark.parametrize("kind", sorted(SPECS))
def test_kernel_reference_lanes_equal_reference_at_bit_for_bit(kind: str, heading: str) -> None:
    """The kernel's lane loops (``kernel.reference_lanes``: vectorised for the line, the circle and
    the lemniscate) give ``reference_at``'s 9-tuple at each env's time and its look-ahead times, bit
    for bit, over a part-filled block too; with angles ``p3 t + p4`` past 1e5 rad (and a NaN time),
    where ``reference_at`` takes libm instead of ``sincos``, in some lanes."""
    from ubvms_gym.sim import kernel as K

    n, look = 45, np.array([0.25, 0.5, 1.0])
    spec = {**SPECS[kind], **HEADINGS[heading]}
    codes = compile_reference(spec)[0]
    ref = np.array([_draw(spec, seed)[1][0] for seed in range(n)])
    state = np.zeros((n, K.N_STATE))
    state[:, K.S_T] = np.random.default_rng(7).uniform(0.0, 60.0, n)
    state[3, K.S_T] = 1.0e8  # the circle's and lemniscate's angle past 1e5 rad at every time
    p3, p4 = ref[40, N_HEADER + 3], ref[40, N_HEADER + 4]
    if kind in ("circle", "lemniscate"):  # env 40: below 1e5 rad now, past it at the last look-ahead time
        state[40, K.S_T] = (1.0e5 - 0.5 * p3 * look[-1] - p4) / p3
        assert abs(p3 * state[40, K.S_T] + p4) < 1.0e5 <= abs(p3 * (state[40, K.S_T] + look[-1]) + p4)
    state[41, K.S_T] = math.nan
    rl = np.empty(9 * (len(look) + 1) * K.LANES)
    rg = np.empty(K.R_ROW * K.LANES)
    for b0 in range(0, n, K.LANES):
        b1 = min(b0 + K.LANES, n)
        K.reference_lanes(b0, b1, codes, ref, state, look, rg, rl)
        got = rl.reshape(len(look) + 1, 9, K.LANES)
        for i in range(b0, b1):
            for k, dt in enumerate([0.0, *look]):
                want = reference_at(codes[0], codes[1], ref, i, state[i, K.S_T] + dt)
                np.testing.assert_array_equal(got[k, :, i - b0], want, err_msg=f"env {i}, time {k}")
