"""Physical parameters of the UBVMS: one frozen dataclass each for the plant and the flippers.

Every value carries its basis (SPEC section 3 and 4). The paper gives only the 45 kg rigid mass; the
rest are documented assumptions. The kernel consumes the flat arrays produced by ``as_array``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass

from ubvms_gym.validation import DATACLASS_CONFIG, Number, Ordered, validated

#: Order of the plant vector consumed by the kernel (and of ``PlantParams.as_array``).
PLANT_FIELDS: tuple[str, ...] = ("m1", "m2", "m6", "d1", "d2", "d6", "dq1", "dq2", "dq6")
#: A mass or inertia (kg or kg m^2), > 0; a damping coefficient, >= 0.
Mass = Annotated[Number, Field(gt=0.0)]
Damping = Annotated[Number, Field(ge=0.0)]
Positive = Annotated[Number, Field(gt=0.0)]


class _Overrides:
    """``from_dict``: the nominal parameters with overrides applied, validated under the key ``where``."""

    where: ClassVar[str]

    @classmethod
    def from_dict(cls, overrides: dict[str, Any] | None) -> Any:
        """Nominal parameters with ``overrides`` applied; unknown keys or bad values raise ValueError naming the key."""
        return validated(dict[str, cls], {cls.where: dict(overrides or {})})[cls.where]  # type: ignore[valid-type]


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class PlantParams(_Overrides):
    """Rigid-body plus added-mass model ``M nu' + C(nu) nu + D(nu) nu = tau`` (paper eq. 1, 4).

    Attributes:
        m1: surge mass incl. added mass, kg. 45 kg rigid (paper, section 4) x ~1.3 added-mass ratio.
        m2: sway mass incl. added mass, kg. Ratio ~1.7 (BlueROV2 Heavy Yv_dot/m ~0.53).
        m6: yaw inertia incl. added inertia, kg m^2. Iz ~3.3 for a 0.8 m x 0.5 m box, x ~1.6.
        d1: linear surge damping, N s/m; time constant m1/d1 = 2.4 s.
        d2: linear sway damping, N s/m; time constant 2.5 s.
        d6: linear yaw damping, N m s; time constant 1.25 s (REMUS-100 uses 1 s).
        dq1: quadratic surge damping, N s^2/m^2; 0 by default (the paper's model is linear);
            60 is 1/2 rho Cd A with ~0.12 m^2 frontal area.
        dq2: quadratic sway damping, N s^2/m^2; 0 by default; 120 for ~0.2 m^2 side area.
        dq6: quadratic yaw damping, N m s^2; 0 by default; 6 as the matching estimate.
    """

    m1: Mass = 60.0
    m2: Mass = 75.0
    m6: Mass = 5.0
    d1: Damping = 25.0
    d2: Damping = 30.0
    d6: Damping = 4.0
    dq1: Damping = 0.0
    dq2: Damping = 0.0
    dq6: Damping = 0.0
    unknown_keys: ClassVar[str] = "unknown plant parameter(s) {keys}; valid: {valid}"
    key_label: ClassVar[str] = "plant parameter"
    where: ClassVar[str] = "plant"

    def as_array(self) -> np.ndarray:
        """Float64 vector in ``PLANT_FIELDS`` order, shape (9,)."""
        return np.array([getattr(self, k) for k in PLANT_FIELDS], dtype=np.float64)

    def replace(self, **changes: float) -> PlantParams:
        return dataclasses.replace(self, **changes)


THRUST_MODELS: tuple[str, ...] = ("fal", "flapping")
#: Their codes in the kernel (``cfg[C_MODEL]``, ``Build.model``).
FAL, FLAPPING = (THRUST_MODELS.index(m) for m in ("fal", "flapping"))
_Point = Annotated[tuple[Number, Number], Ordered]


def _default_positions() -> tuple[tuple[float, float], ...]:
    # Front-right, front-left, rear-left, rear-right in the body frame (x forward, y to port, so
    # that psi is counter-clockwise as in J(psi) of SPEC section 1).
    return ((0.3, -0.2), (0.3, 0.2), (-0.3, 0.2), (-0.3, -0.2))


def _default_angles() -> tuple[float, ...]:
    # X layout: thrust axes at +-45 deg to surge so surge, sway and yaw are all actuated (SPEC 4).
    q = math.pi / 4.0
    return (q, -q, q, -q)


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class FlipperParams:
    """Four flapping flippers (paper eq. 5) and their thrust models (SPEC section 4).

    The flipping angle of flipper i is ``sigma_i = A_i sin(Phi_i + phi_i) + theta_i`` with the
    phase ``Phi_i' = 2 pi f_i`` integrated so it stays continuous when ``f_i`` changes.

    Attributes:
        positions: flipper hinge positions (x, y) in the body frame, m; about (+-0.3, +-0.2).
        angles: thrust-axis angle of each flipper to the surge axis, rad (X layout, +-45 deg).
        k_f: gain of the ``fal`` thrust model, N (SPEC: 10 N).
        alpha: exponent of Han's ``fal`` (SPEC: 0.5).
        delta: linear zone of ``fal``, rad (SPEC: 0.1).
        f_max: per-flipper thrust saturation, N (SPEC: 10 N). For ``flapping`` it bounds the
            cycle-mean thrust; its instantaneous ripple peaks at twice the mean and is clipped at
            ``2 f_max``.
        amp_max: largest flapping amplitude A, rad (30 deg).
        freq_max: largest flapping frequency f, Hz.
        bias_max: largest bias theta, rad, in (0, pi/2).
        r_cp: centre of pressure of a flipper's hydrodynamic force, m from its hinge: the arm of the
            torque its flapping works against (the power model, SPEC section 4). An assumption: a
            rectangular foil of span 0.2 m (a quarter of the 0.8 m hull) whose blade elements load
            with the square of their speed ``r sigma'`` puts it at ``int r^3 dr / int r^2 dr = 3/4``
            of the span, 0.15 m.
    """

    positions: Annotated[tuple[_Point, _Point, _Point, _Point], Ordered] = field(
        default_factory=_default_positions  # type: ignore[assignment]
    )
    angles: Annotated[tuple[Number, Number, Number, Number], Ordered] = field(default_factory=_default_angles)  # type: ignore[assignment]
    k_f: Positive = 10.0
    alpha: Positive = 0.5
    delta: Positive = 0.1
    f_max: Positive = 10.0
    amp_max: Positive = math.radians(30.0)
    freq_max: Positive = 2.0
    # Below pi/2: sin(theta) must grow with |theta| over the whole range, or k_T and k_P turn negative
    # (and at pi they divide by zero).
    bias_max: Annotated[Number, Field(gt=0.0, lt=math.pi / 2)] = 1.0
    r_cp: Positive = 0.15
    unknown_keys: ClassVar[str] = "unknown flipper parameter(s) {keys}; valid: {valid}"
    key_label: ClassVar[str] = "flipper parameter"

    @classmethod
    def from_dict(cls, overrides: dict[str, Any] | None) -> FlipperParams:
        """Nominal flippers with ``overrides`` applied; unknown keys or bad values raise ValueError naming the key."""
        return validated(dict[str, cls], {"flippers": dict(overrides or {})})["flippers"]  # type: ignore[valid-type]

    @property
    def thrust_coefficient(self) -> float:
        """``k_T = 2 f_max / ((2 pi freq_max amp_max)^2 sin(bias_max))``, N s^2 / rad^2: the ``flapping``
        thrust is ``k_T sigma'^2 sin(theta)``, so full A, f and theta give a cycle mean of f_max."""
        rate_max = 2.0 * math.pi * self.freq_max * self.amp_max
        return 2.0 * self.f_max / (rate_max * rate_max * math.sin(self.bias_max))

    @property
    def power_coefficient(self) -> float:
        """``k_P = k_T r_cp``, N m s^3 / rad^3: the flapping power is ``k_P |sigma'|^3`` (W)."""
        return self.thrust_coefficient * self.r_cp

    def allocation_matrix(self) -> np.ndarray:
        """B, shape (3, 4): body wrench ``[tau_u, tau_v, tau_r] = B F`` (N, N, N m)."""
        b = np.zeros((3, 4))
        for i, ((px, py), a) in enumerate(zip(self.positions, self.angles)):
            b[0, i] = math.cos(a)
            b[1, i] = math.sin(a)
            b[2, i] = px * math.sin(a) - py * math.cos(a)
        return b

    def wrench_capacity(self) -> np.ndarray:
        """Largest wrench per axis alone, shape (3,): ``f_max * sum_i |B[j, i]|`` (N, N, N m)."""
        return self.f_max * np.abs(self.allocation_matrix()).sum(axis=1)

    def as_array(self) -> np.ndarray:
        """Kernel vector, float64 (11,): k_f, alpha, delta, f_max, amp_max, freq_max, bias_max, then the
        derived ``delta^(alpha - 1)`` (fal's linear slope) and ``1 / sin(bias_max)``, then r_cp and the
        derived power coefficient ``k_P`` (``power_coefficient``)."""
        return np.array(
            [self.k_f, self.alpha, self.delta, self.f_max, self.amp_max, self.freq_max, self.bias_max,
             self.delta ** (self.alpha - 1.0), 1.0 / math.sin(self.bias_max), self.r_cp, self.power_coefficient],
            dtype=np.float64,
        )  # fmt: skip


NOMINAL_PLANT = PlantParams()
NOMINAL_FLIPPERS = FlipperParams()


#: Order of the arm vector consumed by the kernel (``ArmParams.as_array``): the mount (m, body frame),
#: link lengths (m), dry and added masses (kg), the links' drag factors ``1/2 rho Cd d L`` (kg/m), the
#: payload's translational inertia (dry + added, kg) and drag factor ``1/2 rho Cd A`` (kg/m), both 0
#: when no payload is held, the stowed pose (rad), the payload's dry mass (kg) and the vehicle's (kg).
ARM_FIELDS: tuple[str, ...] = (
    "mount_x", "mount_y", "mount_z", "l1", "l2", "l3", "mass1", "mass2", "mass3", "added1", "added2", "added3",
    "drag1", "drag2", "drag3", "payload_inertia", "payload_drag", "stow1", "stow2", "stow3", "stow4",
    "payload_mass", "vehicle_mass",
)  # fmt: skip

#: Physical ceilings of the arm's parameters, for a lightweight arm on a 0.8 m, 45 kg vehicle: far
#: beyond any arm it could carry, they keep every derived value finite (``payload_diameter=1e160``
#: overflowed ``D^2`` at make) and a frame cheap to draw (a 1e6 m payload's ring took 90 s a frame).
#: m: each mount offset (+-), link length and diameter and the payload's diameter; 2.5 hull lengths.
MAX_ARM_SIZE = 2.0
#: kg: each dry or added mass (links, payload, the vehicle's dry mass); 22 times the vehicle's 45 kg.
MAX_ARM_MASS = 1000.0
#: Drag coefficients (links, payload); a flat plate broadside is about 2.
MAX_DRAG_COEFFICIENT = 10.0
#: kg/m^3, the water's density; sea water is about 1025, the densest brines about 1200.
MAX_DENSITY = 2000.0
#: rad, each stowed joint angle (+-): one turn either way reaches every pose.
MAX_JOINT_ANGLE = 2.0 * math.pi
_Offset = Annotated[Number, Field(ge=-MAX_ARM_SIZE, le=MAX_ARM_SIZE)]
_Size = Annotated[Number, Field(gt=0.0, le=MAX_ARM_SIZE)]
_ArmMass = Annotated[Number, Field(gt=0.0, le=MAX_ARM_MASS)]
_AddedMass = Annotated[Number, Field(ge=0.0, le=MAX_ARM_MASS)]
_Drag = Annotated[Number, Field(ge=0.0, le=MAX_DRAG_COEFFICIENT)]
_Angle = Annotated[Number, Field(ge=-MAX_JOINT_ANGLE, le=MAX_JOINT_ANGLE)]


def _default_stow() -> tuple[float, ...]:
    # SPEC 8: the shoulder pitched straight down, the elbow back to horizontal, under the front.
    return (0.0, -math.pi / 2.0, math.pi / 2.0, 0.0)


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class ArmParams(_Overrides):
    """The paper's lightweight 4-DOF nylon arm at the front (paper section 2.1; SPEC section 8).

    The paper gives only "a lightweight 4-DOF manipulator made of nylon plastic" at the front; every
    value here is a documented assumption (docs/manipulator.md). Joints: q1 yaw about the body z axis
    at the mount, q2 shoulder pitch, q3 elbow pitch, q4 wrist roll (no horizontal effect). Link 1
    runs from the shoulder at pitch q2 (elevation above the body x-y plane, z up); links 2 and 3 (the
    forearm and the wrist with the gripper) run on from the elbow at pitch q2 + q3. The links are
    slender cylinders; the payload is a sphere centred at the tip of link 3.

    Attributes:
        mount: the base joint (yaw and shoulder) in the body frame (x forward, y to port, z up), m.
            SPEC 8: (0.35, 0, -0.10), under the front of the 0.8 m hull.
        lengths: L1, L2, L3, m (SPEC 8: 0.20, 0.18, 0.10; a reach of 0.48 m, 60 % of the hull).
        masses: dry masses of the links, kg (SPEC 8: 0.6, 0.5, 0.4; a 5 cm nylon rod of 0.2 m is
            0.45 kg at 1150 kg/m^3, plus its servo).
        added_masses: each link's added mass across its axis, kg: ``rho pi (d/2)^2 L`` (the 2-D
            cylinder's, strip theory) = 0.39, 0.35, 0.20 at rho = 1000; none along the axis. Given,
            not recomputed when ``lengths`` or ``diameter`` change.
        diameter: the links' diameter d, m (SPEC 8: 0.05).
        drag_coefficient: cross-flow drag coefficient Cd of the links (SPEC 8: 1.1, a circular
            cylinder at Re ~ 1e4).
        rho: water density, kg/m^3 (1000: the value the plant's quadratic damping and SPEC 8 use).
        payload_mass: dry mass of the payload held in the gripper, kg; 0 = none (SPEC 8: 0-2 kg).
        payload_diameter: the payload sphere's diameter, m (SPEC 8: 0.10).
        payload_added_mass: the sphere's added mass ``1/2 rho pi D^3 / 6``, kg (0.26 at D = 0.10 m);
            it counts only while a payload is held.
        payload_drag_coefficient: the sphere's drag coefficient (0.47, subcritical Re).
        stow: the stowed pose (q1, q2, q3, q4), rad (SPEC 8: (0, -pi/2, pi/2, 0)); the nominal
            vehicle's m1, m2 and m6 already include the arm there, so the arm's effect is relative
            to this pose.
        vehicle_mass: the dry mass of the whole system with the arm stowed, kg (paper section 4:
            45 kg); it weighs the system's centre of mass, not the dynamics.

    Bounds (the ``MAX_*`` above; ValueError naming the key and the bound beyond them): sizes in
    (0, 2] m and mount offsets within +-2 m, masses within 1000 kg, drag coefficients within 10,
    ``rho`` within 2000 kg/m^3, stow angles within +-2 pi rad.
    """

    mount: Annotated[tuple[_Offset, _Offset, _Offset], Ordered] = (0.35, 0.0, -0.10)
    lengths: Annotated[tuple[_Size, _Size, _Size], Ordered] = (0.20, 0.18, 0.10)
    masses: Annotated[tuple[_ArmMass, _ArmMass, _ArmMass], Ordered] = (0.6, 0.5, 0.4)
    added_masses: Annotated[tuple[_AddedMass, _AddedMass, _AddedMass], Ordered] = (0.39, 0.35, 0.20)
    diameter: _Size = 0.05
    drag_coefficient: _Drag = 1.1
    rho: Annotated[Number, Field(gt=0.0, le=MAX_DENSITY)] = 1000.0
    payload_mass: _AddedMass = 0.0
    payload_diameter: _Size = 0.10
    payload_added_mass: _AddedMass = 0.5 * 1000.0 * math.pi * 0.10**3 / 6.0
    payload_drag_coefficient: _Drag = 0.47
    stow: Annotated[tuple[_Angle, _Angle, _Angle, _Angle], Ordered] = field(default_factory=_default_stow)  # type: ignore[assignment]
    vehicle_mass: _ArmMass = 45.0
    unknown_keys: ClassVar[str] = "unknown arm parameter(s) {keys}; valid: {valid}"
    key_label: ClassVar[str] = "arm parameter"
    where: ClassVar[str] = "arm"

    def link_drag_factors(self) -> tuple[float, float, float]:
        """``1/2 rho Cd d L_j`` per link, kg/m: the cross-flow drag is this times ``|v_n| v_n`` (N)."""
        k = 0.5 * self.rho * self.drag_coefficient * self.diameter
        return (k * self.lengths[0], k * self.lengths[1], k * self.lengths[2])

    def payload_drag_factor(self) -> float:
        """``1/2 rho Cd pi D^2 / 4`` of the payload sphere, kg/m; 0 when no payload is held."""
        if self.payload_mass == 0.0:
            return 0.0
        return 0.5 * self.rho * self.payload_drag_coefficient * math.pi * self.payload_diameter**2 / 4.0

    def as_array(self) -> np.ndarray:
        """Float64 vector in ``ARM_FIELDS`` order, shape (23,)."""
        held = self.payload_mass > 0.0
        return np.array(
            [*self.mount, *self.lengths, *self.masses, *self.added_masses, *self.link_drag_factors(),
             self.payload_mass + self.payload_added_mass if held else 0.0, self.payload_drag_factor(),
             *self.stow, self.payload_mass, self.vehicle_mass],
            dtype=np.float64,
        )  # fmt: skip

    def replace(self, **changes: Any) -> ArmParams:
        return dataclasses.replace(self, **changes)


NOMINAL_ARM = ArmParams()
