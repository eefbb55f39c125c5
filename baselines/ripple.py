"""``dobc_mpc_ripple``: ``dobc_mpc``'s wrench, flapped so that the four flippers' 2f ripples cancel
in the body wrench (flipper mode under ``thrust_model="flapping"``).

Flipper i's thrust is ``F_i(t) = Fm_i (1 + cos 2 psi_i(t))``, ``psi_i = Phi_i + phi_i`` its flapping
phase (docs/env.md, "The flapping model"), so the body wrench's ripple is
``Re(sum_i B[:, i] Fm_i exp(2j psi_i))``. With every flipper at full frequency the phases keep their
differences, and the ripple's amplitude per axis k is ``|z_k|``, ``z = M w``,
``M[k, i] = B[k, i] Fm_i / cap_k`` (capacity-weighted), ``w_i = exp(2j psi_i)``. The plain inversion
(``flippers.invert_flipper``) fixes ``psi_i = pi i / 4 + Phi``, which cancels the ripple of equal
thrusts in their sum only. This controller keeps ``dobc_mpc``'s wrench and its allocation
``Fm = B^+ tau`` (the same mean thrusts, so the same mean wrench) and moves the phases toward a
minimiser of ``|M w|^2 = w^H M^T M w`` over unit ``w`` (``ripple_targets``: coordinate descent, each
``w_i`` set to the minimiser with the others held, from the current phases and from the plain
pattern).

The phase is continuous (``physics.phase_step``): at full frequency an offset can only fall behind,
by at most ``2 pi freq_max dt`` a step, and the step flaps at ``f_eff = freq_max + d / (2 pi dt)``.
Since ``w`` depends on ``2 psi``, a target phase is one of two half a turn apart, and a common shift of
every target leaves ``|M w|`` as it is: each step the controller picks the shift that minimises the
thrust-weighted retreat (``retreats``), retreats each flipper by at most ``max_retreat`` rad, and
raises its amplitude by ``freq_max / f_eff`` so that its step-mean thrust ``(A f_eff)^2`` is the
plain inversion's (a retreat the amplitude cannot make up is shortened to one it can). The first
step of an episode starts at the commanded offsets (the env's rule), so it takes its targets at
once.

The phase state. The controller integrates it from its own commands rather than reading
``observe_phase``: the flipper track's interface (every entrant's env keywords) and the existing
envs carry no phase, the env applies exactly the action it returns (no disturbance acts on the
actuators), and it advances its copy with the kernel's own functions (``action_to_flipper_params``
on the float32 action, ``phase_step``, the carrier's ``Phi += 2 pi f dt`` wrapped to [0, 2 pi)), so
the copy is the kernel's state to rounding (``tests/test_ripple_baseline.py`` compares it with
``observe_phase``'s columns). When someone else changes the action (a residual composed on top), the
phase copy is integrated from the action the env received instead, which ``applied`` is told
after each step (the residual env, vector env and policy do so), as a vehicle's controller reads
what its actuators were sent; the rest of its state (``dobc_mpc``'s, e.g. the last force) follows its
own commands. Under ``fal`` or in wrench mode it is ``dobc_mpc``.
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass

from baselines import portable_math as pm
from baselines.mpc import DOBCMPCGains, MPCController
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.flippers import action_to_flipper_params, flipper_params_to_action
from ubvms_gym.sim.physics import TWO_PI, phase_step
from ubvms_gym.validation import DATACLASS_CONFIG

#: Coordinate-descent sweeps of ``ripple_targets`` (each sets the four phases once).
SWEEPS = 12
#: A flipper whose mean thrust is below this (N) keeps its phase: its ripple is nil.
IDLE_THRUST = 1e-9


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles to [-pi, pi), rad (a phase offset the action holds)."""
    return np.mod(a + np.pi, TWO_PI) - np.pi


def ripple_matrix(forces: np.ndarray, b: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """``M[n, k, i] = B[k, i] Fm[n, i] / cap_k``: the capacity-weighted ripple of each flipper's
    mean thrust ``forces`` (n, 4), N; shape (n, 3, 4)."""
    return b[None, :, :] * forces[:, None, :] / cap[None, :, None]


# The sums below run in a fixed order over their 3 or 4 terms, and the trigonometry is
# ``baselines.portable_math``'s: NumPy's einsum, complex exp, abs and angle pick SIMD loops (and
# summation orders) per CPU, and moved this controller's episodes between CPUs.


def _unit(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``exp(1j * angle)`` as its real and imaginary parts."""
    return pm.cos(angle), pm.sin(angle)


def _apply(m: np.ndarray, wr: np.ndarray, wi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``z = M w`` (n, 3) for ``M`` (n, 3, 4) real and ``w = wr + 1j wi`` (n, 4), as (re, im)."""
    zr = m[:, :, 0] * wr[:, None, 0]
    zi = m[:, :, 0] * wi[:, None, 0]
    for i in range(1, 4):
        zr = zr + m[:, :, i] * wr[:, None, i]
        zi = zi + m[:, :, i] * wi[:, None, i]
    return zr, zi


def ripple_amplitude(forces: np.ndarray, phases: np.ndarray, b: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """The ripple's amplitude ``|M w|`` (n,) over capacity (the root sum of squares of the three
    axes' ``|z_k|``) for mean thrusts ``forces`` (n, 4), N, and phases ``psi`` ``phases`` (n, 4), rad."""
    zr, zi = _apply(ripple_matrix(forces, b, cap), *_unit(2.0 * phases))
    sq = zr * zr + zi * zi
    return np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2])


def _gram(m: np.ndarray) -> np.ndarray:
    """``G = M^T M`` (n, 4, 4) for ``M`` (n, 3, 4)."""
    return (
        m[:, 0, :, None] * m[:, 0, None, :] + m[:, 1, :, None] * m[:, 1, None, :] + m[:, 2, :, None] * m[:, 2, None, :]
    )


def _descend(gram: np.ndarray, wr: np.ndarray, wi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coordinate descent of ``w^H G w`` over unit ``w = wr + 1j wi`` (n, 4), ``G`` (n, 4, 4) real symmetric."""
    wr, wi = wr.copy(), wi.copy()
    for _ in range(SWEEPS):
        for i in range(4):
            others = [j for j in range(4) if j != i]
            sr = gram[:, i, others[0]] * wr[:, others[0]]
            si = gram[:, i, others[0]] * wi[:, others[0]]
            for j in others[1:]:
                sr = sr + gram[:, i, j] * wr[:, j]
                si = si + gram[:, i, j] * wi[:, j]
            size = np.sqrt(sr * sr + si * si)
            move = size > 1e-15
            wr[move, i] = -sr[move] / size[move]
            wi[move, i] = -si[move] / size[move]
    return wr, wi


def _cost(gram: np.ndarray, wr: np.ndarray, wi: np.ndarray) -> np.ndarray:
    """``Re(w^H G w)`` (n,) for real symmetric ``G``: ``sum_ij G_ij (wr_i wr_j + wi_i wi_j)``."""
    total = np.zeros(gram.shape[0])
    for i in range(4):
        for j in range(4):
            total = total + gram[:, i, j] * (wr[:, i] * wr[:, j] + wi[:, i] * wi[:, j])
    return total


def ripple_targets(forces: np.ndarray, phases: np.ndarray, b: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """Phases (n, 4), rad, minimising ``|M w|`` for mean thrusts ``forces`` (n, 4), N: the better of a
    descent from the current ``phases`` (n, 4) and one from the plain pattern ``pi i / 4`` (the current
    one kept on a tie, so the targets do not jump). Each is defined modulo pi, and a common shift of all
    four leaves the ripple unchanged."""
    gram = _gram(ripple_matrix(forces, b, cap))
    now = _descend(gram, *_unit(2.0 * phases))
    plain = _descend(gram, *_unit(2.0 * (phases[:, :1] + 0.25 * np.pi * np.arange(4))))
    pick = (_cost(gram, *plain) < _cost(gram, *now) - 1e-12)[:, None]
    return 0.5 * pm.atan2(np.where(pick, plain[1], now[1]), np.where(pick, plain[0], now[0]))


def retreats(phases: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """How far (rad, in [0, pi)) each flipper's phase must fall behind to reach ``targets`` (n, 4) up
    to a half turn and a common shift: the shift that leaves one flipper where it is and minimises
    ``sum_i weights_i retreat_i`` (``weights`` (n, 4) >= 0; a flipper of weight 0 stays)."""
    best = np.full(phases.shape, 0.0)
    best_cost = np.full(phases.shape[0], np.inf)
    for k in range(4):
        shift = phases[:, k : k + 1] - targets[:, k : k + 1]
        back = np.mod(phases - targets - shift, np.pi)
        back = np.where(back > np.pi - 1e-12, 0.0, back)  # a rounding of pi itself is no move
        back = np.where(weights > 0.0, back, 0.0)
        c = (weights * back).sum(axis=1)
        better = c < best_cost
        best[better], best_cost[better] = back[better], c[better]
    return best


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class RippleGains(DOBCMPCGains):
    """``DOBCMPCGains`` (``dobc_mpc``'s defaults) plus ``max_retreat``: the most, rad, a flipper's
    phase falls behind in one step while it moves to its ripple-cancelling target (at most
    ``2 pi freq_max dt`` = 0.63 rad at the default period; the env's bound)."""

    max_retreat: Annotated[float, Field(gt=0.0, le=math.pi, description="a number of rad in (0, pi]")] = 0.2


class RippleMPCController(MPCController):
    """``dobc_mpc`` whose flipper gait cancels the 2f ripples in the body wrench (module docstring).

    State per row: ``dobc_mpc``'s, then the integrated carrier phases ``Phi`` (4, rad), the offsets
    reached ``phi`` (4, rad) and whether the row has stepped since its start (1).
    Attributes after a call: ``ripple`` (n,) the planned ripple amplitude ``|M w|`` over capacity at
    the phases commanded, ``ripple_plain`` (n,) the plain inversion's at the same thrusts.
    """

    def __init__(self, config: TaskConfig, gains: RippleGains) -> None:
        super().__init__(config, gains, observer=True)
        self._ph = self.state_dim  # first column of the phase state
        self.state_dim += 9
        self.active = config.action_mode == "flipper" and config.thrust_model == "flapping"
        self.ripple = np.zeros(0)
        self.ripple_plain = np.zeros(0)
        self._before: np.ndarray | None = None  # the phase state before the last action's step

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        assert self._state is not None  # predict made it for these rows
        self._state[start, self._ph :] = 0.0  # a new episode: Phi = 0, no step yet
        super()._compute(obs, start)

    def wrench_to_action(self, tau: np.ndarray) -> np.ndarray:
        """Realisable body wrenches (n, 3), N, to flipper actions (n, 16) float32 whose phases cancel
        the ripple, advancing the integrated phase state; ``dobc_mpc``'s action when inactive."""
        if not self.active or tau.shape[0] == 0 or self._state is None:
            self._before = None  # nothing stepped: ``applied`` has no step to redo
            return super().wrench_to_action(tau)
        st, c = self._state, self._ph
        fp, dt = self.fp, self.dt
        f_max, amp_max, freq_max, bias_max = fp[3], fp[4], fp[5], fp[6]
        # The plain path's allocation, operation for operation (flippers.allocate_terms): the same thrusts.
        bp = self.b_pinv
        forces = np.stack([bp[i, 0] * tau[:, 0] + bp[i, 1] * tau[:, 1] + bp[i, 2] * tau[:, 2] for i in range(4)], 1)
        peak = np.abs(forces).max(axis=1)
        over = peak > f_max
        forces[over] *= (f_max / peak[over])[:, None]
        carrier, offset, stepped = st[:, c : c + 4], st[:, c + 4 : c + 8], st[:, c + 8] > 0.0
        phases = np.where(stepped[:, None], carrier + offset, 0.0)
        targets = ripple_targets(forces, phases, self.b, self.cap)
        strength = np.abs(forces)
        idle = strength < IDLE_THRUST
        need = amp_max * np.sqrt(strength / f_max)  # the plain inversion's amplitude
        # The largest retreat the amplitude can make up: A f_eff = need freq_max with A <= amp_max.
        room = TWO_PI * dt * freq_max * (1.0 - need / amp_max)
        back = np.minimum(np.minimum(retreats(phases, targets, strength), self.gains.max_retreat), room)
        back[idle] = 0.0
        cmd_offset = _wrap(np.where(stepped[:, None], offset - back, targets))
        f_eff = np.where(stepped[:, None], freq_max - back / (TWO_PI * dt), freq_max)
        params = np.empty((tau.shape[0], 16))
        params[:, 0::4] = np.minimum(need * freq_max / f_eff, amp_max)
        params[:, 1::4] = freq_max
        params[:, 2::4] = cmd_offset
        params[:, 3::4] = np.where(forces >= 0.0, bias_max, -bias_max)
        action = np.empty_like(params)
        for k in range(params.shape[0]):
            flipper_params_to_action(params, k, fp, action)
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        self._before = st[:, c:].copy()
        self._advance(action)
        plain = np.broadcast_to(0.25 * np.pi * np.arange(4), forces.shape)
        self.ripple = ripple_amplitude(forces, st[:, c : c + 4] + st[:, c + 4 : c + 8], self.b, self.cap)
        self.ripple_plain = ripple_amplitude(forces, plain, self.b, self.cap)
        return action

    def applied(self, action: np.ndarray) -> None:
        """The env received ``action`` (n, 16) for the last ``predict``'s rows instead of the action
        returned (a residual on top): the phase state of that step is integrated from it instead
        (the other state columns are ``dobc_mpc``'s and stay). ValueError, before anything changes,
        if its shape is not the last call's or a value is not finite; nothing happens when
        inactive, before any ``predict`` or after an empty one."""
        if not self.active or self._state is None or self._before is None:
            return
        n = self._state.shape[0]
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (n, 16):
            raise ValueError(f"applied action must have shape ({n}, 16), the last predict's rows, got {a.shape}")
        if not np.isfinite(a).all():
            rows = np.flatnonzero(~np.isfinite(a).all(axis=1)).tolist()
            raise ValueError(f"applied action must be finite, got non-finite values in row(s) {rows[:10]}")
        self._state[:, self._ph :] = self._before
        self._advance(np.clip(a, -1.0, 1.0))  # the env clips out-of-range actions

    def _advance(self, action: np.ndarray) -> None:
        """The kernel's phase law on the action the env receives: carrier and offset reached per row."""
        st, c, n = self._state, self._ph, action.shape[0]
        assert st is not None
        applied = np.empty((n, 16))
        action_to_flipper_params(action.astype(np.float64), 0, n, np.zeros(n, dtype=np.bool_), self.fp, applied)
        freq_max, dt = self.fp[5], self.dt
        for k in range(n):
            for j in range(4):
                f, commanded = applied[k, 4 * j + 1], applied[k, 4 * j + 2]
                prev = st[k, c + 4 + j] if st[k, c + 8] > 0.0 else commanded
                st[k, c + 4 + j] = phase_step(prev, commanded, f, freq_max, dt)[0]
                ph = st[k, c + j] + TWO_PI * f * dt
                st[k, c + j] = ph - TWO_PI * math.floor(ph / TWO_PI)
            st[k, c + 8] = 1.0

    @property
    def phase(self) -> np.ndarray | None:
        """The integrated phase ``Phi_i + phi_i`` (n, 4), rad, after the last action (None before any)."""
        if self._state is None:
            return None
        c = self._ph
        return self._state[:, c : c + 4] + self._state[:, c + 4 : c + 8]


__all__ = ["RippleGains", "RippleMPCController", "retreats", "ripple_amplitude", "ripple_matrix", "ripple_targets"]
