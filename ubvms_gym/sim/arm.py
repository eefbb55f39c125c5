"""The 4-DOF arm (SPEC 8): kinematics, coupled planar dynamics with prescribed joints,
minimum-jerk joint profiles and the system's centre of mass, as compiled scalar functions.

Frames and units: body frame x forward, y to port, z up (m); ``nu = [u, v, r]`` (m/s, m/s, rad/s);
wrenches ``[X, Y, N]`` (N, N, N m); joint angles rad, rates rad/s, accelerations rad/s^2. Joints:
q1 yaw about the body z axis at the mount, q2 shoulder pitch (elevation of link 1), q3 elbow pitch
(link 2's elevation is q2 + q3; link 3, the wrist and gripper, continues link 2), q4 wrist roll
about link 3's axis, which moves nothing horizontally and so enters no function here. Points
``k``: 0-2 the links' centres, 3 the tip (the payload's centre).

The model (docs/manipulator.md has the derivation). Each link is a slender cylinder in strip
theory: dry mass ``m``, added mass ``m_a`` across its axis ``e`` and none along it, so its kinetic
energy is ``1/2 m |V|^2 + 1/2 m_a |V - (e.V) e|^2 + 1/2 (m + m_a) L^2/12 |w x e|^2`` with ``V`` the
3-D velocity of its centre relative to the water and ``w`` its angular velocity. The vehicle moves
in the plane only (its heave, roll and pitch are held by restoring forces this model does not
state), so only the terms in ``nu`` matter: with ``V = (u - r y + x', v + r x + y', z')`` they are the
horizontal inertia ``A = m I + m_a (I - cos^2(theta) a a^T)`` (``a = (cos q1, sin q1)``), the
coupling ``c = -m_a cos(theta) sin(theta) a`` of the vertical rate ``z'`` into the horizontal
momentum, and the yaw inertia ``I = (m + m_a) L^2/12 cos^2(theta)`` at ``r + q1'``. The payload is a
point of inertia ``m_p + m_pa`` at the tip (its own 2/5 m R^2 is below 0.1 % of m6). Kirchhoff's
equations of the system's momentum ``pi = dT/dnu`` (Fossen 2021, ch. 6-7),
``pi' + [-r pi_v, r pi_u, u pi_v - v pi_u] = tau - D(nu) nu + tau_drag``, with
``pi = M0 nu + dpi`` and the nominal ``M0 = diag(m1, m2, m6)``, which includes the stowed arm, give

    (M0 + dM(q)) nu' = f0(nu, tau) + df,   df = tau_drag - (dpi' at nu' = 0) - ad*(nu) dpi,

where ``f0`` is the vehicle alone (``physics.body_accel_terms``), ``dM(q) = M_arm(q) - M_arm(stow)``
the arm's inertia about the body origin relative to stow, and ``dpi = dM nu + g(q, q')`` the arm's
momentum relative to stow. The arm's wrench on the vehicle relative to the nominal model is
``w = M0 (nu' - nu0') = df - dM nu'`` (what a disturbance observer on the nominal model sees). Drag
is ``-1/2 rho Cd d L |v_n| v_n`` at each link's centre (``v_n`` the part of ``V`` across the axis) and
``-1/2 rho Cd A |V| V`` on the payload, relative to the stowed arm's at the same ``nu`` (which the
nominal damping already includes). The current: in this plant ``eta' = J(psi) nu + d``, so ``nu``
is the velocity through the water and the links see ``V`` from ``nu`` and the joints alone.

The kernel's rules (``ubvms_gym.sim.kernel``, "How it is fast"): every function the kernel calls per
env takes and returns scalars only and calls no libm (``physics.sincos``); the 3x3 solve is a
closed-form adjugate. ``arm_accel`` and ``system_com`` read an ``ArmParams.as_array`` row
(``ARM_FIELDS`` order, indices ``A_*``); ``arm_scalars`` gives the 19 scalars ``arm_accel_terms`` takes.
At stow with the joints still ``dM`` and ``df`` are exactly 0 and ``nu'`` is ``body_accel_terms``'s
bit for bit. The dynamics come in a joint part (``arm_joint_terms``) and a nu part
(``arm_nu_terms``, ``arm_delta``), one copy that ``arm_terms`` / ``arm_accel_terms`` compose and the
kernel evaluates at its stage times. Cost, measured: ``benchmarks/arm_terms.py`` (docs/manipulator.md, "Speed").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.params import ARM_FIELDS, NOMINAL_ARM, NOMINAL_PLANT, ArmParams, PlantParams
from ubvms_gym.sim.physics import body_accel_terms, body_to_earth_cs, sincos

#: Indices into an ``ArmParams.as_array`` row.
(A_MX, A_MY, A_MZ, A_L1, A_L2, A_L3, A_M1, A_M2, A_M3, A_MA1, A_MA2, A_MA3, A_KD1, A_KD2, A_KD3, A_MP, A_KDP,
 A_S1, A_S2, A_S3, A_S4, A_PMASS, A_VMASS) = range(len(ARM_FIELDS))  # fmt: skip
N_ARM = len(ARM_FIELDS)
#: The row's slots that ``arm_terms`` and ``arm_accel_terms`` take, in their argument order.
TERMS_SLOTS = np.array([A_MX, A_MY, A_L1, A_L2, A_L3, A_M1, A_M2, A_M3, A_MA1, A_MA2, A_MA3, A_KD1, A_KD2, A_KD3,
                        A_MP, A_KDP, A_S1, A_S2, A_S3])  # fmt: skip
#: Points of ``arm_point_terms``: the links' centres and the tip.
LINK1, LINK2, LINK3, TIP = range(4)
_TWELFTH = 1.0 / 12.0


# ----------------------------------------------------------------------------------------------
# Kinematics.


@njit(cache=True, inline="always")
def _point(xm, ym, cq1, sq1, qd1, qdd1, a, b, ct1, st1, w1, al1, ct2, st2, w2, al2):
    """A point at reach ``a cos(theta1) + b cos(theta2)`` in the arm's vertical plane (m): its body
    ``x, y`` and their first and second rates, and its height above the mount ``z`` with ``z'``,
    ``z''``. ``w``/``al`` are the pitches' rates and accelerations."""
    rho = a * ct1 + b * ct2
    rho_d = -a * st1 * w1 - b * st2 * w2
    rho_dd = -a * (ct1 * w1 * w1 + st1 * al1) - b * (ct2 * w2 * w2 + st2 * al2)
    z = a * st1 + b * st2
    z_d = a * ct1 * w1 + b * ct2 * w2
    z_dd = a * (ct1 * al1 - st1 * w1 * w1) + b * (ct2 * al2 - st2 * w2 * w2)
    x = xm + rho * cq1
    y = ym + rho * sq1
    x_d = rho_d * cq1 - rho * sq1 * qd1
    y_d = rho_d * sq1 + rho * cq1 * qd1
    x_dd = rho_dd * cq1 - 2.0 * rho_d * sq1 * qd1 - rho * (cq1 * qd1 * qd1 + sq1 * qdd1)
    y_dd = rho_dd * sq1 + 2.0 * rho_d * cq1 * qd1 - rho * (sq1 * qd1 * qd1 - cq1 * qdd1)
    return x, y, x_d, y_d, x_dd, y_dd, z, z_d, z_dd


@inner_njit
def _reach(k, l1, l2, l3):
    """``(a, b)`` of point ``k``: its reach along link 1 and along links 2-3, m."""
    if k == LINK1:
        return 0.5 * l1, 0.0
    if k == LINK2:
        return l1, 0.5 * l2
    if k == LINK3:
        return l1, l2 + 0.5 * l3
    return l1, l2 + l3


@inner_njit
def arm_point_terms(k, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3):
    """Point ``k`` (``LINK1``-``LINK3`` the links' centres, ``TIP`` the payload) of the arm.

    Given the joints (rad, rad/s, rad/s^2; q4 has no horizontal effect), the mount ``xm, ym`` (m,
    body frame) and the link lengths (m), returns ``(x, y, x', y', x'', y'', z, z', z'')``: the
    horizontal body-frame position (m) with its first and second time derivatives relative to the
    body (m/s, m/s^2), and the height above the mount (m) with its rates.
    """
    sq1, cq1 = sincos(q1)
    st1, ct1 = sincos(q2)
    st2, ct2 = sincos(q2 + q3)
    a, b = _reach(k, l1, l2, l3)
    return _point(xm, ym, cq1, sq1, qd1, qdd1, a, b, ct1, st1, qd2, qdd2, ct2, st2, qd2 + qd3, qdd2 + qdd3)


# ----------------------------------------------------------------------------------------------
# Dynamics, in two parts with one copy of the equations. The joint part (``arm_joint_terms``)
# depends on the joints alone: each body's momentum about the body origin and its rate at nu' = 0
# are affine in nu, so it returns their coefficients and the drag's geometry. The nu part
# (``arm_nu_terms``) evaluates them at nu, adds the drag and the ad* bracket. The kernel evaluates
# the joint part once per distinct RK4 stage time and the nu part at every stage.

#: ``arm_joint_terms``'s outputs: M_arm (6), g (3), K (9, by rows), k (3), then per link its centre
#: x, y, its rates x', y', z' and its axis e (8 each), then the tip's x, y, x', y', z' (5).
J_M, J_G, J_K, J_K0, J_LINK, J_TIP = 0, 6, 9, 18, 21, 45
N_JOINT = 50
#: The stowed arm's drag geometry (``stow_geometry``): per link x, y and its axis e (5 each).
N_STOW = 15


@njit(cache=True, inline="always")
def _body(qd1, qdd1, x, y, x_d, y_d, x_dd, y_dd, z_d, z_dd, a11, a12, a22, b11, b12, b22,
          c1, c2, e1, e2, inertia, inertia_d):  # fmt: skip
    """One body's momentum about the body origin ``P = M nu + g`` and its rate at ``nu' = 0``,
    ``P' = K nu + k``, from its centre (body frame, rates relative to the body) and its inertia:
    ``A = [[a11, a12], [a12, a22]]`` (kg) with rate ``b``, ``c`` (kg) the vertical rate's coupling
    with rate ``e``, ``inertia`` (kg m^2) the yaw inertia at ``r + q1'`` with its rate. Returns
    ``M`` (6, upper triangle by rows), ``g`` (3), ``K`` (9, by rows), ``k`` (3).

    From ``V = (u - r y + x', v + r x + y')`` and ``V'|nu'=0 = (-r y' + x'', r x' + y'')``:
    ``P_xy = A V + c z'``, ``h = x P_y - y P_x + I (r + q1')``, and their rates."""
    m13 = a12 * x - a11 * y
    m23 = a22 * x - a12 * y
    m33 = a11 * y * y - 2.0 * a12 * x * y + a22 * x * x + inertia
    gx = a11 * x_d + a12 * y_d + c1 * z_d
    gy = a12 * x_d + a22 * y_d + c2 * z_d
    gh = x * gy - y * gx + inertia * qd1
    kxr = -b11 * y + b12 * x - a11 * y_d + a12 * x_d
    kyr = -b12 * y + b22 * x - a12 * y_d + a22 * x_d
    kx0 = b11 * x_d + b12 * y_d + a11 * x_dd + a12 * y_dd + e1 * z_d + c1 * z_dd
    ky0 = b12 * x_d + b22 * y_d + a12 * x_dd + a22 * y_dd + e2 * z_d + c2 * z_dd
    khu = x_d * a12 - y_d * a11 + x * b12 - y * b11
    khv = x_d * a22 - y_d * a12 + x * b22 - y * b12
    khr = x_d * m23 - y_d * m13 + x * kyr - y * kxr + inertia_d
    kh0 = x_d * gy - y_d * gx + x * ky0 - y * kx0 + inertia_d * qd1 + inertia * qdd1
    return (a11, a12, m13, a22, m23, m33, gx, gy, gh,
            b11, b12, kxr, b12, b22, kyr, khu, khv, khr, kx0, ky0, kh0)  # fmt: skip


@njit(cache=True, inline="always")
def _link(cq1, sq1, qd1, qdd1, ct, st, w, pt, mass, added, length):
    """A link's ``_body`` terms, from its centre ``pt`` (the 9-tuple of ``_point``) and its axis at
    pitch ``theta`` (``ct, st``, rate ``w``) and yaw q1 (``cq1, sq1``, rate ``qd1``)."""
    x, y, x_d, y_d, x_dd, y_dd, _, z_d, z_dd = pt
    k = added * ct * ct  # m_a cos^2(theta)
    k_d = -2.0 * added * ct * st * w
    cc, cs, ss = cq1 * cq1, cq1 * sq1, sq1 * sq1
    a11 = mass + added - k * cc
    a12 = -k * cs
    a22 = mass + added - k * ss
    b11 = -k_d * cc + 2.0 * k * cs * qd1
    b12 = -k_d * cs - k * (cc - ss) * qd1
    b22 = -k_d * ss - 2.0 * k * cs * qd1
    g = -added * ct * st  # c = g a, the vertical rate's coupling
    g_d = -added * (ct * ct - st * st) * w
    c1, c2 = g * cq1, g * sq1
    e1 = g_d * cq1 - g * sq1 * qd1
    e2 = g_d * sq1 + g * cq1 * qd1
    j = (mass + added) * length * length * _TWELFTH
    inertia = j * ct * ct
    inertia_d = -2.0 * j * ct * st * w
    return _body(qd1, qdd1, x, y, x_d, y_d, x_dd, y_dd, z_d, z_dd, a11, a12, a22, b11, b12, b22,
                 c1, c2, e1, e2, inertia, inertia_d)  # fmt: skip


@njit(cache=True, inline="always")
def _sum21(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5], a[6] + b[6],
            a[7] + b[7], a[8] + b[8], a[9] + b[9], a[10] + b[10], a[11] + b[11], a[12] + b[12],
            a[13] + b[13], a[14] + b[14], a[15] + b[15], a[16] + b[16], a[17] + b[17], a[18] + b[18],
            a[19] + b[19], a[20] + b[20])  # fmt: skip


@njit(cache=True, inline="always")
def arm_joint_terms(q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
                    mk1, mk2, mk3, ma1, ma2, ma3, mp):  # fmt: skip
    """The joint part of the arm's dynamics: what depends on the joints (rad, rad/s, rad/s^2) alone.

    Mount (m), lengths (m), dry and added masses (kg), the payload's inertia ``mp`` (kg). Returns the
    ``N_JOINT`` floats of the ``J_*`` layout: summed over the links and the payload, the momentum
    about the body origin ``M_arm nu + g`` (``M_arm`` kg, kg m, kg m^2; ``g`` N s, N s, N m s) and its
    rate at ``nu' = 0``, ``K nu + k``; then the drag's geometry (m, m/s, unit axes)."""
    sq1, cq1 = sincos(q1)
    st1, ct1 = sincos(q2)
    st2, ct2 = sincos(q2 + q3)
    w2, al2 = qd2 + qd3, qdd2 + qdd3
    p1 = _point(xm, ym, cq1, sq1, qd1, qdd1, 0.5 * l1, 0.0, ct1, st1, qd2, qdd2, ct2, st2, w2, al2)
    p2 = _point(xm, ym, cq1, sq1, qd1, qdd1, l1, 0.5 * l2, ct1, st1, qd2, qdd2, ct2, st2, w2, al2)
    p3 = _point(xm, ym, cq1, sq1, qd1, qdd1, l1, l2 + 0.5 * l3, ct1, st1, qd2, qdd2, ct2, st2, w2, al2)
    pt = _point(xm, ym, cq1, sq1, qd1, qdd1, l1, l2 + l3, ct1, st1, qd2, qdd2, ct2, st2, w2, al2)
    s = _link(cq1, sq1, qd1, qdd1, ct1, st1, qd2, p1, mk1, ma1, l1)
    s = _sum21(s, _link(cq1, sq1, qd1, qdd1, ct2, st2, w2, p2, mk2, ma2, l2))
    s = _sum21(s, _link(cq1, sq1, qd1, qdd1, ct2, st2, w2, p3, mk3, ma3, l3))
    # The payload: a point of inertia mp at the tip (A = mp I, no coupling, no yaw inertia).
    s = _sum21(s, _body(qd1, qdd1, pt[0], pt[1], pt[2], pt[3], pt[4], pt[5], pt[7], pt[8],
                        mp, 0.0, mp, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # fmt: skip
    e1x, e1y = ct1 * cq1, ct1 * sq1
    e2x, e2y = ct2 * cq1, ct2 * sq1
    return s + (p1[0], p1[1], p1[2], p1[3], p1[7], e1x, e1y, st1, p2[0], p2[1], p2[2], p2[3], p2[7], e2x, e2y,
                st2, p3[0], p3[1], p3[2], p3[3], p3[7], e2x, e2y, st2, pt[0], pt[1], pt[2], pt[3], pt[7])  # fmt: skip


@inner_njit
def arm_joint_terms_noinline(q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
                             mk1, mk2, mk3, ma1, ma2, ma3, mp):  # fmt: skip
    """``arm_joint_terms`` as a called function, for paths that run once a step or less: each
    caller of the inlined one compiles its own copy of it (seconds of a cold start, measured)."""
    return arm_joint_terms(q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
                           mk1, mk2, mk3, ma1, ma2, ma3, mp)  # fmt: skip


@inner_njit
def stow_geometry(j):
    """The ``N_STOW`` drag geometry of the stowed, still arm (per link x, y, e) from its
    ``arm_joint_terms`` ``j``."""
    o = J_LINK
    return (j[o], j[o + 1], j[o + 5], j[o + 6], j[o + 7], j[o + 8], j[o + 9], j[o + 13], j[o + 14], j[o + 15],
            j[o + 16], j[o + 17], j[o + 21], j[o + 22], j[o + 23])  # fmt: skip


@inner_njit
def link_drag(u, v, r, x, y, x_d, y_d, z_d, ex, ey, ez, kd):
    """Cross-flow drag ``-kd |v_n| v_n`` (``kd`` kg/m) at a body point ``x, y`` (m) moving at
    ``x', y', z'`` (m/s) relative to the body, across the unit axis ``e``, as a body wrench (N, N,
    N m). With ``e = 0`` it is a sphere's ``-kd |V| V``."""
    vx = u - r * y + x_d
    vy = v + r * x + y_d
    s = ex * vx + ey * vy + ez * z_d
    nx, ny, nz = vx - s * ex, vy - s * ey, z_d - s * ez
    f = -kd * math.sqrt(nx * nx + ny * ny + nz * nz)
    fx, fy = f * nx, f * ny
    return fx, fy, x * fy - y * fx


@njit(cache=True, inline="always")
def arm_nu_terms(u, v, r, j, kd, s):
    """The nu part of the arm's dynamics at body velocity ``nu`` (m/s, m/s, rad/s).

    ``j`` the ``N_JOINT`` tuple of ``arm_joint_terms`` with ``dM = M_arm - M_arm(stow)`` in its
    first 6 slots, ``kd`` the drag factors (links 1-3 and the payload, kg/m), ``s`` the stowed
    geometry (``stow_geometry``). Returns ``dpi = dM nu + g`` (3), the rest of ``df``
    (``tau_drag - (K nu + k) - ad*(nu) dpi``, 3) and its drag part (3): N s, N, N (m)."""
    m11, m12, m13, m22, m23, m33, g1, g2, g3 = j[0], j[1], j[2], j[3], j[4], j[5], j[6], j[7], j[8]
    k11, k12, k13, k21, k22, k23, k31, k32, k33 = j[9], j[10], j[11], j[12], j[13], j[14], j[15], j[16], j[17]
    k1, k2, k3, kd1, kd2, kd3, kdp = j[18], j[19], j[20], kd[0], kd[1], kd[2], kd[3]
    o = J_LINK
    x1, y1, xd1, yd1, zd1, ex1, ey1, ez1 = j[o], j[o + 1], j[o + 2], j[o + 3], j[o + 4], j[o + 5], j[o + 6], j[o + 7]
    o += 8
    x2, y2, xd2, yd2, zd2, ex2, ey2, ez2 = j[o], j[o + 1], j[o + 2], j[o + 3], j[o + 4], j[o + 5], j[o + 6], j[o + 7]
    o += 8
    x3, y3, xd3, yd3, zd3, ex3, ey3, ez3 = j[o], j[o + 1], j[o + 2], j[o + 3], j[o + 4], j[o + 5], j[o + 6], j[o + 7]
    xt, yt, xdt, ydt, zdt = j[J_TIP], j[J_TIP + 1], j[J_TIP + 2], j[J_TIP + 3], j[J_TIP + 4]
    xs1, ys1, es1x, es1y, es1z, xs2, ys2, es2x, es2y, es2z = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9]
    xs3, ys3, es3x, es3y, es3z = s[10], s[11], s[12], s[13], s[14]
    pu = m11 * u + m12 * v + m13 * r + g1
    pv = m12 * u + m22 * v + m23 * r + g2
    ph = m13 * u + m23 * v + m33 * r + g3
    f1 = link_drag(u, v, r, x1, y1, xd1, yd1, zd1, ex1, ey1, ez1, kd1)
    f2 = link_drag(u, v, r, x2, y2, xd2, yd2, zd2, ex2, ey2, ez2, kd2)
    f3 = link_drag(u, v, r, x3, y3, xd3, yd3, zd3, ex3, ey3, ez3, kd3)
    fp = link_drag(u, v, r, xt, yt, xdt, ydt, zdt, 0.0, 0.0, 0.0, kdp)
    # The stowed arm at rest, without the payload: what the nominal damping already holds.
    s1 = link_drag(u, v, r, xs1, ys1, 0.0, 0.0, 0.0, es1x, es1y, es1z, kd1)
    s2 = link_drag(u, v, r, xs2, ys2, 0.0, 0.0, 0.0, es2x, es2y, es2z, kd2)
    s3 = link_drag(u, v, r, xs3, ys3, 0.0, 0.0, 0.0, es3x, es3y, es3z, kd3)
    dx = (f1[0] + f2[0] + f3[0] + fp[0]) - (s1[0] + s2[0] + s3[0])
    dy = (f1[1] + f2[1] + f3[1] + fp[1]) - (s1[1] + s2[1] + s3[1])
    dn = (f1[2] + f2[2] + f3[2] + fp[2]) - (s1[2] + s2[2] + s3[2])
    ru = dx - (k11 * u + k12 * v + k13 * r + k1) + r * pv
    rv = dy - (k21 * u + k22 * v + k23 * r + k2) - r * pu
    rn = dn - (k31 * u + k32 * v + k33 * r + k3) - (u * pv - v * pu)
    return pu, pv, ph, ru, rv, rn, dx, dy, dn


@inner_njit
def arm_terms(u, v, r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
              mk1, mk2, mk3, ma1, ma2, ma3, kd1, kd2, kd3, mp, kdp, q1s, q2s, q3s):  # fmt: skip
    """The arm's terms of the coupled equations relative to stow, at body velocity ``nu`` and joints q.

    Arm scalars as in ``ARM_FIELDS`` (mount m, lengths m, dry and added masses kg, drag factors kg/m,
    the payload's inertia ``mp`` kg and drag factor ``kdp`` kg/m, the stowed q1-q3 rad). Returns 15
    floats: ``dM`` (6, upper triangle by rows: 11, 12, 13, 22, 23, 33; kg, kg m, kg m^2), the arm's
    momentum ``dpi = (dp_u, dp_v, dh)`` relative to stow (N s, N s, N m s), the rest of ``df``
    (``tau_drag - dpi'|nu'=0 - ad*(nu) dpi``: N, N, N m) and the drag part of it alone (N, N, N m).
    """
    j = arm_joint_terms_noinline(q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
                                 mk1, mk2, mk3, ma1, ma2, ma3, mp)  # fmt: skip
    # The stowed arm at rest, without the payload: what the nominal M0 already holds.
    z = arm_joint_terms_noinline(q1s, q2s, q3s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, xm, ym, l1, l2, l3,
                                 mk1, mk2, mk3, ma1, ma2, ma3, 0.0)  # fmt: skip
    s = stow_geometry(z)
    dm = (j[0] - z[0], j[1] - z[1], j[2] - z[2], j[3] - z[3], j[4] - z[4], j[5] - z[5])
    t = arm_nu_terms(u, v, r, dm + j[6:], (kd1, kd2, kd3, kdp), s)
    return dm + t


# numpy: no zero-division branch (M0 + dM is positive definite), so that env loops vectorise.
@inner_njit(error_model="numpy")
def sym3_inverse(s11, s12, s13, s22, s23, s33):
    """The inverse of a symmetric 3x3 ``S`` (upper triangle by rows, in and out) by its adjugate."""
    c11 = s22 * s33 - s23 * s23
    c12 = s13 * s23 - s12 * s33
    c13 = s12 * s23 - s13 * s22
    c22 = s11 * s33 - s13 * s13
    c23 = s12 * s13 - s11 * s23
    c33 = s11 * s22 - s12 * s12
    inv = 1.0 / (s11 * c11 + s12 * c12 + s13 * c13)
    return c11 * inv, c12 * inv, c13 * inv, c22 * inv, c23 * inv, c33 * inv


@inner_njit
def sym3_mul(s11, s12, s13, s22, s23, s33, b1, b2, b3):
    """``S b`` for a symmetric 3x3 ``S`` (upper triangle by rows)."""
    return s11 * b1 + s12 * b2 + s13 * b3, s12 * b1 + s22 * b2 + s23 * b3, s13 * b1 + s23 * b2 + s33 * b3


@inner_njit
def solve_sym3(s11, s12, s13, s22, s23, s33, b1, b2, b3):
    """``x = S^-1 b`` for a symmetric 3x3 ``S`` (upper triangle by rows) by its adjugate, closed form."""
    i = sym3_inverse(s11, s12, s13, s22, s23, s33)
    return sym3_mul(i[0], i[1], i[2], i[3], i[4], i[5], b1, b2, b3)


@inner_njit
def arm_delta(du0, dv0, dr0, m11, m12, m13, m22, m23, m33, i11, i12, i13, i22, i23, i33, ru, rv, rn):
    """``delta = nu' - nu0' = (M0 + dM)^-1 (df - dM nu0')`` from the vehicle alone's ``nu0'``, ``dM``,
    the inverse ``i`` of ``M0 + dM`` and the rest of ``df``: zero, exactly, when ``dM`` and ``df``
    are (stowed and still)."""
    b1 = ru - (m11 * du0 + m12 * dv0 + m13 * dr0)
    b2 = rv - (m12 * du0 + m22 * dv0 + m23 * dr0)
    b3 = rn - (m13 * du0 + m23 * dv0 + m33 * dr0)
    return sym3_mul(i11, i12, i13, i22, i23, i33, b1, b2, b3)


@inner_njit
def arm_accel_terms(u, v, r, tau_u, tau_v, tau_r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3,
                    m1, m2, m6, d1, d2, d6, dq1, dq2, dq6, xm, ym, l1, l2, l3,
                    mk1, mk2, mk3, ma1, ma2, ma3, kd1, kd2, kd3, mp, kdp, q1s, q2s, q3s):  # fmt: skip
    """The vehicle's ``nu'`` with the arm moving, and the arm's wrench on it (module docstring).

    ``nu`` (m/s, m/s, rad/s) and ``tau`` (N, N, N m) in the body frame; joints q1-q3 with rates and
    accelerations (rad, rad/s, rad/s^2, prescribed); the plant's scalars (``PLANT_FIELDS``) and the
    arm's (``arm_terms``). Returns ``(u', v', r', w_u, w_v, w_r)``: m/s^2, m/s^2, rad/s^2 and the
    wrench ``w = M0 (nu' - nu0')`` (N, N, N m), where ``nu0'`` is the vehicle alone
    (``physics.body_accel_terms``), so that ``M0 nu' + C(nu) nu + D(nu) nu = tau + w``.
    """
    du0, dv0, dr0 = body_accel_terms(u, v, r, tau_u, tau_v, tau_r, m1, m2, 1.0 / m1, 1.0 / m2, 1.0 / m6,
                                     d1, d2, d6, dq1, dq2, dq6)  # fmt: skip
    t = arm_terms(u, v, r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, xm, ym, l1, l2, l3,
                  mk1, mk2, mk3, ma1, ma2, ma3, kd1, kd2, kd3, mp, kdp, q1s, q2s, q3s)  # fmt: skip
    i = sym3_inverse(m1 + t[0], t[1], t[2], m2 + t[3], t[4], m6 + t[5])
    x1, x2, x3 = arm_delta(du0, dv0, dr0, t[0], t[1], t[2], t[3], t[4], t[5], i[0], i[1], i[2], i[3], i[4], i[5],
                           t[9], t[10], t[11])  # fmt: skip
    return du0 + x1, dv0 + x2, dr0 + x3, m1 * x1, m2 * x2, m6 * x3


@inner_njit
def arm_accel(u, v, r, tau_u, tau_v, tau_r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, plant, i, arm, j):
    """``arm_accel_terms`` from ``plant[i]`` (a ``PlantParams.as_array`` row) and ``arm[j]`` (an
    ``ArmParams.as_array`` row): ``(u', v', r', w_u, w_v, w_r)``."""
    return arm_accel_terms(
        u, v, r, tau_u, tau_v, tau_r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3,
        plant[i, 0], plant[i, 1], plant[i, 2], plant[i, 3], plant[i, 4], plant[i, 5],
        plant[i, 6], plant[i, 7], plant[i, 8],
        arm[j, A_MX], arm[j, A_MY], arm[j, A_L1], arm[j, A_L2], arm[j, A_L3],
        arm[j, A_M1], arm[j, A_M2], arm[j, A_M3], arm[j, A_MA1], arm[j, A_MA2], arm[j, A_MA3],
        arm[j, A_KD1], arm[j, A_KD2], arm[j, A_KD3], arm[j, A_MP], arm[j, A_KDP],
        arm[j, A_S1], arm[j, A_S2], arm[j, A_S3],
    )  # fmt: skip


# ----------------------------------------------------------------------------------------------
# Joint profiles and the centre of mass.


# numpy: no zero-division branch (durations are validated > 0), so that env loops vectorise.
@inner_njit(error_model="numpy")
def min_jerk(q_a, q_b, duration, t):
    """Minimum-jerk reach from ``q_a`` to ``q_b`` (rad) over ``duration`` (s > 0), at ``t`` (s from
    its start): ``(q, q', q'')`` in rad, rad/s, rad/s^2, with ``s = 10 x^3 - 15 x^4 + 6 x^5`` of
    ``x = t / duration``; at rest at ``q_a`` before it and at ``q_b`` after it (Flash and Hogan 1985)."""
    x = t / duration
    x = 1.0 if x > 1.0 else (0.0 if x < 0.0 else x)  # selects: min/max keep an env loop scalar
    x2 = x * x
    dq = q_b - q_a
    s = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    s_d = 30.0 * x2 * (1.0 + x * (-2.0 + x))  # 30 x^2 (1 - x)^2
    s_dd = 60.0 * x * (1.0 + x * (-3.0 + 2.0 * x))  # 60 x (1 - x)(1 - 2 x)
    # q_a (1 - s) + q_b s, not q_a + dq s: the reach ends on q_b exactly, where the next one starts.
    return q_a * (1.0 - s) + q_b * s, dq * s_d / duration, dq * s_dd / (duration * duration)


@njit(cache=True, inline="always")
def _mass_moment(q1, q2, q3, xm, ym, l1, l2, l3, mk1, mk2, mk3, m_tip):
    """``sum_j m_j p_j`` over the links' centres and a mass ``m_tip`` at the tip (kg m, body frame)."""
    sq1, cq1 = sincos(q1)
    st1, ct1 = sincos(q2)
    st2, ct2 = sincos(q2 + q3)
    # The points' horizontal reach from the mount (``_point`` at rest), weighted by their masses.
    rho = (mk1 * 0.5 * l1 * ct1 + mk2 * (l1 * ct1 + 0.5 * l2 * ct2) + mk3 * (l1 * ct1 + (l2 + 0.5 * l3) * ct2)
           + m_tip * (l1 * ct1 + (l2 + l3) * ct2))  # fmt: skip
    m = mk1 + mk2 + mk3 + m_tip
    return m * xm + rho * cq1, m * ym + rho * sq1


@inner_njit
def system_com_terms(x, y, psi, q1, q2, q3, xm, ym, l1, l2, l3, mk1, mk2, mk3, m_payload, m_vehicle, q1s, q2s, q3s):
    """The system's centre of mass in the earth frame (m), from the pose ``x, y, psi`` (m, m, rad),
    the joints (rad) and the dry masses (kg): the links' moments relative to stow plus the payload's
    at the tip, over ``m_vehicle + m_payload`` (the vehicle's own centre, with the arm stowed, is
    the body origin, as its diagonal M0 states)."""
    mx, my = _mass_moment(q1, q2, q3, xm, ym, l1, l2, l3, mk1, mk2, mk3, m_payload)
    sx, sy = _mass_moment(q1s, q2s, q3s, xm, ym, l1, l2, l3, mk1, mk2, mk3, 0.0)
    # The payload's mount term m_p x_m stays: it is not in the stowed vehicle.
    inv = 1.0 / (m_vehicle + m_payload)
    sp, cp = sincos(psi)
    ex, ey, _ = body_to_earth_cs(cp, sp, (mx - sx) * inv, (my - sy) * inv, 0.0)
    return x + ex, y + ey


@inner_njit
def system_com(x, y, psi, q1, q2, q3, arm, j):
    """``system_com_terms`` from ``arm[j]`` (an ``ArmParams.as_array`` row): ``(X, Y)``, earth frame, m."""
    return system_com_terms(
        x, y, psi, q1, q2, q3, arm[j, A_MX], arm[j, A_MY], arm[j, A_L1], arm[j, A_L2], arm[j, A_L3],
        arm[j, A_M1], arm[j, A_M2], arm[j, A_M3], arm[j, A_PMASS], arm[j, A_VMASS],
        arm[j, A_S1], arm[j, A_S2], arm[j, A_S3],
    )  # fmt: skip


# ----------------------------------------------------------------------------------------------
# Python forms (plots, tests, the docs).


def _joints(name: str, value: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (4,):
        raise ValueError(f"{name} must hold the 4 joints (q1, q2, q3, q4), got shape {a.shape}")
    return a


def arm_points(
    q: Sequence[float] | np.ndarray,
    qd: Sequence[float] | np.ndarray,
    qdd: Sequence[float] | np.ndarray,
    arm: ArmParams = NOMINAL_ARM,
) -> np.ndarray:
    """Every point of the arm (``LINK1``-``LINK3``, ``TIP``), shape (4, 9): body-frame ``x, y`` (m),
    their rates and accelerations, and the height ``z`` above the body origin (m) with its rates."""
    qa, qda, qdda = _joints("q", q), _joints("qd", qd), _joints("qdd", qdd)
    out = np.array([arm_point_terms(k, *qa[:3], *qda[:3], *qdda[:3], arm.mount[0], arm.mount[1], *arm.lengths)
                    for k in range(4)])  # fmt: skip
    out[:, 6] += arm.mount[2]
    return out


def accel_with_arm(
    nu: Sequence[float] | np.ndarray,
    tau: Sequence[float] | np.ndarray,
    q: Sequence[float] | np.ndarray,
    qd: Sequence[float] | np.ndarray,
    qdd: Sequence[float] | np.ndarray,
    plant: PlantParams = NOMINAL_PLANT,
    arm: ArmParams = NOMINAL_ARM,
) -> tuple[np.ndarray, np.ndarray]:
    """``(nu', w)``, each shape (3,): the body acceleration (m/s^2, m/s^2, rad/s^2) with the arm at
    joints ``q`` (4, rad) moving at ``qd``, ``qdd``, and the arm's wrench on the vehicle relative to
    the nominal model (body frame; N, N, N m). ``nu``, ``tau`` in the body frame."""
    # Both are frozen dataclasses with as_array(): swapped, the arm's row would pass as a plant.
    if not isinstance(plant, PlantParams) or not isinstance(arm, ArmParams):
        raise TypeError(
            f"plant must be PlantParams and arm ArmParams, got {type(plant).__name__} and {type(arm).__name__}"
        )
    qa, qda, qdda = _joints("q", q), _joints("qd", qd), _joints("qdd", qdd)
    out = arm_accel(*np.asarray(nu, dtype=np.float64), *np.asarray(tau, dtype=np.float64), *qa[:3], *qda[:3],
                    *qdda[:3], plant.as_array()[None, :], 0, arm.as_array()[None, :], 0)  # fmt: skip
    return np.array(out[:3]), np.array(out[3:])


def arm_momentum(
    nu: Sequence[float] | np.ndarray,
    q: Sequence[float] | np.ndarray,
    qd: Sequence[float] | np.ndarray,
    arm: ArmParams = NOMINAL_ARM,
) -> np.ndarray:
    """The arm's momentum relative to stow, ``dpi = dT/dnu - M0 nu`` about the body origin, body
    frame, shape (3,): N s, N s, N m s."""
    qa, qda = _joints("q", q), _joints("qd", qd)
    t = arm_terms(*np.asarray(nu, dtype=np.float64), *qa[:3], *qda[:3], 0.0, 0.0, 0.0, *arm_scalars(arm))
    return np.array(t[6:9])


def arm_scalars(arm: ArmParams = NOMINAL_ARM) -> tuple[float, ...]:
    """The arm's scalars of ``arm_terms`` / ``arm_accel_terms`` (19, ``TERMS_SLOTS`` of its row)."""
    return tuple(float(x) for x in arm.as_array()[TERMS_SLOTS])


def min_jerk_series(q_a: float, q_b: float, duration: float, times: np.ndarray) -> np.ndarray:
    """``min_jerk`` at each of ``times`` (s), shape (len(times), 3): q, q', q''."""
    if not duration > 0.0:
        raise ValueError(f"duration must be > 0 (s), got {duration!r}")
    return np.array([min_jerk(float(q_a), float(q_b), float(duration), float(t)) for t in np.asarray(times)])


__all__ = [
    "ARM_FIELDS",
    "J_G",
    "J_K",
    "J_K0",
    "J_LINK",
    "J_M",
    "J_TIP",
    "LINK1",
    "LINK2",
    "LINK3",
    "N_ARM",
    "N_JOINT",
    "N_STOW",
    "TERMS_SLOTS",
    "TIP",
    "accel_with_arm",
    "arm_accel",
    "arm_accel_terms",
    "arm_momentum",
    "arm_point_terms",
    "arm_points",
    "arm_scalars",
    "arm_delta",
    "arm_joint_terms",
    "arm_joint_terms_noinline",
    "arm_nu_terms",
    "arm_terms",
    "link_drag",
    "min_jerk",
    "min_jerk_series",
    "solve_sym3",
    "stow_geometry",
    "sym3_inverse",
    "sym3_mul",
    "system_com",
    "system_com_terms",
]
