"""The UBVMS equations, each written once as a compiled scalar function (SPEC sections 1-4).

These functions are the single source of truth for the physics: the batched step kernel
(``ubvms_gym.sim.kernel``, which both envs step) and the controllers' nominal model call them, and
the plain NumPy statement of the same equations (``ubvms_gym.sim.numpy_step``) is checked against the
kernel. They take and return floats so that numba inlines them into the batched loops. Each term has
a scalar-parameter core (``body_accel_terms``, ``body_to_earth_cs`` = J(psi), ``earth_to_body_cs`` =
J(psi)^T, ``thrust_fal_terms``, ``flapping_gain`` / ``thrust_flapping_gain``) that the kernel's
vectorised loops call with the step's constants hoisted; the other forms are thin shells around
them. ``sincos`` is a branch-free sine and cosine (no libm call) that vectorises.

Frames and units: earth pose ``eta = [x, y, psi]`` (m, m, rad), body velocity ``nu = [u, v, r]``
(m/s, m/s, rad/s), body wrench ``tau = [tau_u, tau_v, tau_r]`` (N, N, N m).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numba import njit

from ubvms_gym.sim.jit import inner_njit

TWO_PI = 2.0 * math.pi


@inner_njit
def body_accel_terms(u, v, r, tau_u, tau_v, tau_r, m1, m2, inv_m1, inv_m2, inv_m6, d1, d2, d6, dq1, dq2, dq6):
    """``nu' = M^-1 (tau - C(nu) nu - D(nu) nu)`` (paper eq. 4, SPEC section 2) from scalar parameters.

    The kernel's form: ``inv_m*`` are ``1 / m1``, ``1 / m2``, ``1 / m6`` (computed once per step, so
    the RK4 stages multiply instead of divide). ``C(nu) nu = [-m2 v r, m1 u r, (m2 - m1) u v]``;
    damping is linear plus optional quadratic. Returns ``(u', v', r')`` in m/s^2, m/s^2, rad/s^2.
    """
    du = (m2 * v * r - (d1 + dq1 * abs(u)) * u + tau_u) * inv_m1
    dv = (-m1 * u * r - (d2 + dq2 * abs(v)) * v + tau_v) * inv_m2
    dr = ((m1 - m2) * u * v - (d6 + dq6 * abs(r)) * r + tau_r) * inv_m6
    return du, dv, dr


@inner_njit
def body_accel(u, v, r, tau_u, tau_v, tau_r, plant, i):
    """``nu' = M^-1 (tau - C(nu) nu - D(nu) nu)`` (paper eq. 4, SPEC section 2); see ``body_accel_terms``.

    ``plant[i]`` is a ``PlantParams.as_array()`` row: m1, m2, m6, d1, d2, d6, dq1, dq2, dq6 (the
    row index is passed, not a row view, which would cost refcounting in a hot loop).
    Returns ``(u', v', r')`` in m/s^2, m/s^2, rad/s^2.
    """
    m1 = plant[i, 0]
    m2 = plant[i, 1]
    return body_accel_terms(
        u, v, r, tau_u, tau_v, tau_r, m1, m2, 1.0 / m1, 1.0 / m2, 1.0 / plant[i, 2],
        plant[i, 3], plant[i, 4], plant[i, 5], plant[i, 6], plant[i, 7], plant[i, 8],
    )  # fmt: skip


# J(psi), the planar rotation of the kinematics eta' = J(psi) nu + d (paper eq. 3 and the last rows of
# eq. 4, SPEC sections 1 and 2), and its transpose. The only place they are written: the kernel (eta', the observation's
# body-frame target error), the reference and the controllers (tau = M J(psi)^T tau_M) call these.


@inner_njit
def body_to_earth_cs(cos_psi, sin_psi, a, b, c):
    """``J(psi) [a, b, c]`` given ``cos(psi)``, ``sin(psi)``: a body-frame vector in the earth frame.

    ``J(psi) = [[cos psi, -sin psi, 0], [sin psi, cos psi, 0], [0, 0, 1]]`` (paper eq. 3, SPEC
    section 1); e.g. the body velocity ``nu`` (m/s, m/s, rad/s) to ``eta'`` without ``d``.
    """
    return cos_psi * a - sin_psi * b, sin_psi * a + cos_psi * b, c


@inner_njit
def body_to_earth(psi, a, b, c):
    """``J(psi) [a, b, c]`` at heading ``psi`` (rad); see ``body_to_earth_cs``."""
    return body_to_earth_cs(math.cos(psi), math.sin(psi), a, b, c)


@inner_njit
def earth_to_body_cs(cos_psi, sin_psi, a, b, c):
    """``J(psi)^T [a, b, c]`` given ``cos(psi)``, ``sin(psi)``: an earth-frame vector in the body frame.

    ``J(psi)^T = [[cos psi, sin psi, 0], [-sin psi, cos psi, 0], [0, 0, 1]]`` (the inverse of
    ``J``); e.g. the earth-frame pose error to the body frame, or ``tau = M J(psi)^T tau_M`` (SPEC
    section 6).
    """
    return cos_psi * a + sin_psi * b, -sin_psi * a + cos_psi * b, c


@inner_njit
def earth_to_body(psi, a, b, c):
    """``J(psi)^T [a, b, c]`` at heading ``psi`` (rad); see ``earth_to_body_cs``."""
    return earth_to_body_cs(math.cos(psi), math.sin(psi), a, b, c)


#: Old names of ``body_to_earth_cs`` / ``body_to_earth`` (the J(psi) nu of the velocities).
_RENAMED = {"earth_velocity_cs": "body_to_earth_cs", "earth_velocity": "body_to_earth"}


def __getattr__(name: str) -> Any:
    if name in _RENAMED:
        new = _RENAMED[name]
        warnings.warn(
            f"ubvms_gym.sim.physics.{name} is renamed {new}; the old name will be removed",
            DeprecationWarning,
            stacklevel=2,
        )
        return globals()[new]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# sincos: Cody-Waite reduction by pi/2 (fdlibm's two-part constant: n * _PIO2_1 is exact for
# |n| < 2^20) and fdlibm's minimax kernels on [-pi/4, pi/4]. Branch-free, so the kernel's lane
# loops vectorise; about 1 ulp for |x| < 1e5 (the kernel's angles stay within a few pi).
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_1T = 6.07710050650619224932e-11
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@inner_njit
def sincos(x):
    """``(sin(x), cos(x))`` without libm calls, to about 1 ulp for |x| < 1e5 (x in rad)."""
    fn = np.floor(x * _TWO_OVER_PI + 0.5)  # np.floor stays a float (math.floor returns an int)
    y = (x - fn * _PIO2_1) - fn * _PIO2_1T
    z = y * y
    sp = y + y * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    cp = (1.0 - 0.5 * z) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    q = fn - 4.0 * np.floor(0.25 * fn)  # quadrant 0-3, in floats so that NaN and inf stay NaN
    odd = q == 1.0 or q == 3.0
    s = cp if odd else sp
    c = sp if odd else cp
    s = -s if q >= 2.0 else s
    c = -c if (q == 1.0 or q == 2.0) else c
    return s, c


@inner_njit
def wrap_angle(a):
    """Wrap an angle to (-pi, pi], rad."""
    return a - TWO_PI * np.ceil((a - math.pi) / TWO_PI)  # np.ceil: no round trip through an int


@njit(cache=True, inline="always")
def phase_step(prev, commanded, freq, freq_max, dt):
    """The phase offset a flipper reaches over a step of ``dt`` s, and its frequency there (SPEC 4).

    The flapping angle ``A sin(Phi + phi) + theta`` keeps its phase ``Phi + phi`` continuous: the
    step starts at the offset the last one reached, ``prev`` (rad), and moves toward ``commanded``
    (rad) the shorter way round, by ``d`` within ``[-2 pi f dt, 2 pi (freq_max - f) dt]``, so the
    step's effective frequency ``f_eff = f + d / (2 pi dt)`` stays in ``[0, freq_max]`` Hz: a fin
    neither runs backward nor faster than it can. Returns (offset reached in [-pi, pi], f_eff).
    """
    d = wrap_angle(commanded - prev)
    d = min(max(d, -TWO_PI * freq * dt), TWO_PI * (freq_max - freq) * dt)
    if d == 0.0:  # held (every shipped controller's offset) or blocked: the step keeps prev, bit for bit
        return prev, freq
    return wrap_angle(prev + d), freq + d / (TWO_PI * dt)


@inner_njit(error_model="numpy")  # numpy: no zero-division branch (alpha is validated > 0)
def fal_inv(y, alpha, delta):
    """Inverse of Han's ``fal(e; alpha, delta)`` in ``e``, so that ``fal(fal_inv(y)) == y``.

    ``fal(e) = |e|^alpha sign(e)`` beyond ``delta``, ``e / delta^(1 - alpha)`` inside (SPEC section 4).
    """
    ay = abs(y)
    half = alpha == 0.5
    if ay > (math.sqrt(delta) if half else delta**alpha):
        p = ay * ay if half else ay ** (1.0 / alpha)
        return p if y > 0.0 else -p
    return y * (math.sqrt(delta) if half else delta ** (1.0 - alpha))


@inner_njit
def thrust_fal_terms(sigma, k_f, alpha, delta, f_max, slope):
    """``clip(k_f fal(sigma; alpha, delta), -f_max, f_max)``, N, with ``slope = delta^(alpha - 1)``.

    ``fal`` inlined with the precomputed linear-zone slope: no pow per call (and none at all for
    the paper's ``alpha = 0.5``).
    """
    ae = abs(sigma)
    if ae > delta:
        p = math.sqrt(ae) if alpha == 0.5 else ae**alpha
        g = p if sigma > 0.0 else -p
    else:
        g = sigma * slope
    f = k_f * g
    return min(max(f, -f_max), f_max)


@inner_njit
def flapping_gain(amp, freq, bias, fp):
    """The per-step factor ``g`` of the flapping thrust ``F = clip(g cos^2(Phi + phi), -2 f_max, 2 f_max)``, N.

    ``g = 2 f_max (f A / (freq_max amp_max))^2 sin(theta) / sin(bias_max)`` (SPEC section 4, beyond
    the paper), i.e. ``F = k_T sigma'^2 sin(theta)`` with ``k_T = FlipperParams.thrust_coefficient``:
    thrust follows the squared flapping rate ``sigma' = 2 pi f A cos(Phi + phi)`` (the quasi-steady
    foil law, docs/env.md "The flapping model"), so its cycle mean ``k_T (2 pi f A)^2 sin(theta) / 2``
    grows with ``(A f)^2`` and its ripple is at ``2 f``; the bias steers it. ``A = amp_max``,
    ``f = freq_max``, ``theta = bias_max`` give a cycle mean of ``f_max``. ``fp`` is
    ``FlipperParams.as_array()``.
    """
    rate = (freq * amp) / (fp[5] * fp[4])
    return 2.0 * fp[3] * rate * rate * math.sin(bias) * fp[8]


@inner_njit
def thrust_flapping_gain(gain, cos_phase, lim):
    """Flapping thrust from its per-step factor (``flapping_gain``), clipped at ``lim = 2 f_max``, N."""
    f = gain * (cos_phase * cos_phase)
    return min(max(f, -lim), lim)


_INV_PI = 1.0 / math.pi
#: ``int |cos x|^3 dx`` over one half period, so the cycle mean of ``|cos|^3`` is ``4 / (3 pi)``.
ABS_COS3_HALF_PERIOD = 4.0 / 3.0
_THIRD = 1.0 / 3.0  # a product, not a division, in the lane loop

# The power's functions are inlined in numba IR (``inline="always"``): LLVM does not inline them
# (too large with their sines), and a call per env keeps the kernel's lane loop from vectorising
# (82 ns per env-step instead of 20 with their own sines, 6 with the kernel's).


@njit(cache=True, inline="always")
def abs_cos3_integral_terms(x0, x1, sin_x0, sin_x1):
    """``int_{x0}^{x1} |cos x|^3 dx`` (x in rad, ``x1 >= x0``) in closed form, given ``sin(x0)``, ``sin(x1)``.

    On the half period ``|x - n pi| <= pi / 2`` the integrand is ``(-1)^n cos^3 x``, whose
    antiderivative is ``F(y) = y - y^3 / 3`` of ``y = sin(x - n pi) = (-1)^n sin x``; each whole
    half period between adds ``4 / 3``. Branch-free (float floors), so a lane loop vectorises.
    """
    n0 = np.floor(x0 * _INV_PI + 0.5)
    n1 = np.floor(x1 * _INV_PI + 0.5)
    y0 = sin_x0 * (1.0 - 2.0 * (n0 - 2.0 * np.floor(0.5 * n0)))  # (-1)^n0 sin(x0)
    y1 = sin_x1 * (1.0 - 2.0 * (n1 - 2.0 * np.floor(0.5 * n1)))
    return ABS_COS3_HALF_PERIOD * (n1 - n0) + (y1 - y1 * y1 * y1 * _THIRD) - (y0 - y0 * y0 * y0 * _THIRD)


@njit(cache=True, inline="always")
def abs_cos3_integral(x0, x1):
    """``int_{x0}^{x1} |cos x|^3 dx`` (x in rad, ``x1 >= x0``); see ``abs_cos3_integral_terms``."""
    s0, _ = sincos(x0)
    s1, _ = sincos(x1)
    return abs_cos3_integral_terms(x0, x1, s0, s1)


@njit(cache=True, inline="always")
def flapping_power_terms(amp, freq, x0, dt, k_p, sin_x0, sin_x1):
    """``flapping_power_mean`` given ``sin(x0)`` and ``sin(x0 + 2 pi f dt)`` (the kernel's form: its
    integration has both phases' sines already), W."""
    x1 = x0 + TWO_PI * freq * dt
    integral = abs_cos3_integral_terms(x0, x1, sin_x0, sin_x1)
    # The step's constant first, so that a loop over envs divides once (LLVM hoists it).
    return (k_p * (TWO_PI * TWO_PI) / dt) * (amp * amp * amp) * (freq * freq) * integral


@njit(cache=True, inline="always")
def flapping_power_mean(amp, freq, x0, dt, k_p):
    """Mean mechanical power of one flapping flipper over a control step, W (SPEC section 4).

    The instantaneous power is ``P = k_P |sigma'|^3 >= 0`` with ``sigma' = 2 pi f A cos(x)`` (rad/s),
    ``x = Phi + phi`` running from ``x0`` (rad) to ``x0 + 2 pi f dt`` over the step of ``dt`` s with
    ``A`` (rad) and ``f`` (Hz) held: the quasi-steady foil's hydrodynamic torque ``r_cp k_T sigma'^2``
    times its flapping rate, never negative (the water is not made to drive the motor back).
    ``k_p = FlipperParams.power_coefficient``, N m s^3 / rad^3. Exact over the step's phase advance
    (``abs_cos3_integral``), whole cycles or not: ``k_P (2 pi)^2 f^2 A^3 int |cos x|^3 dx / dt``; 0
    for ``A = 0`` or ``f = 0``.
    """
    s0, _ = sincos(x0)
    s1, _ = sincos(x0 + TWO_PI * freq * dt)
    return flapping_power_terms(amp, freq, x0, dt, k_p, s0, s1)
