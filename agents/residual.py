"""Residual learning on a baseline: ``action = compose(expert(obs), scale * residual(obs'))``.

Composition (``residual_compose``):

- ``"clip"`` (every card written before ``residual_compose`` existed; the only one in flipper mode):
  ``clip(expert + scale * clip(residual, -1, 1), -1, 1)`` per axis. In wrench mode a sum beyond 1 on
  an axis is clipped there, which bends a saturated oblique command toward the box corner.
- ``"allocate"`` (wrench mode; what new wrench-mode runs use unless told otherwise): the body wrench
  ``tau = (expert + scale * clip(residual, -1, 1)) * cap`` (N, N, N m) is saturated by the
  controllers' rule (``baselines.controllers.WrenchSaturation``, the env's allocation
  ``ubvms_gym.sim.flippers.allocate``): ``F = B^+ tau`` scaled as a whole to ``f_max``, then
  ``B F``. The action sent, ``B F / cap``, is realisable and points where ``tau`` points, so the
  env's per-axis clip never acts. A sum already realisable (flipper peak within ``f_max`` up to
  ``baselines.controllers.FEASIBLE_RTOL``, the float32 rounding of an expert's realisable action)
  is sent unchanged, so a zero residual gives the expert's action exactly.
- Flipper mode keeps ``"clip"``: its 16 actions are each flipper's amplitude, frequency, phase and
  bias, each with its own independent range, so there is no wrench direction to preserve and the
  per-value clip is the exact limit.

Not offered: a residual scaled to the capacity the expert leaves free (the expert's forces kept,
the residual's shortened until the sum is realisable). Near saturation the expert leaves no free
capacity along the flippers it drives to ``f_max``, so such a residual could not redirect a
saturated command (turn the heading into the current, trade surge for sway), which is where the
residual is needed most; ``"allocate"`` lets it, and keeps the sum's direction.

Observation of the residual policy (``ObsLayout``), float32, one row per env, in this order:

====================  ===========  ============================================================
entries               shape        content
====================  ===========  ============================================================
``obs``               15           the env's observation (its own frames and units; O entries:
                                   15 for the station task, ``TaskConfig.obs_dim`` for the track)
``expert action``     A            the expert's action this step (env action units: wrench mode,
                                   body wrench / capacity; flipper mode, the 16 normalised values)
``d_hat``             3            observer's disturbance estimate, earth frame, m/s, m/s, rad/s
                                   (zeros for an expert without observer)
``d_hat_dot``         3            only with ``observer_rate``: its rate, earth frame, m/s^2,
                                   m/s^2, rad/s^2 (zeros without observer)
``history``           k (O + A)    only with ``history = k``: for ``j = 1..k``, most recent first,
                                   the observation ``obs_{t-j}`` (O) and the composed action sent
                                   to the env at step ``t-j`` (A), which produced ``obs_{t-j+1}``
====================  ===========  ============================================================

Where the residual acts (``residual_on``):

- ``"action"`` (default; every card before the key): the table above, the composition above.
- ``"amplitude_bias"`` (flipper mode): the policy's action is 8-dim, per flipper i the residuals of
  its amplitude and bias (action columns ``4 i`` and ``4 i + 3``), composed by ``"clip"`` as above;
  frequency and phase are the expert's. So an expert that times its phases (``dobc_mpc_ripple``)
  keeps them, and the residual can still shape each flipper's thrust over its stroke, within the
  clip: where the expert's value sits at a bound (``dobc_mpc``'s inversion flaps with its bias at
  +-bias_max, and near capacity at full amplitude) only a move inward acts.
- ``"heading"``: the policy's action is 1-dim, ``a`` in [-1, 1], and turns the expert's target
  heading by ``delta = residual_scale * clip(a, -1, 1)`` rad (so ``residual_scale`` is in rad here,
  in action units in ``"action"`` mode). The expert sees the observation with obs 8 (target psi)
  and obs 11 (heading error, wrapped to (-pi, pi]) shifted by ``delta`` (``turn_heading``; the
  body-frame position error obs 9-10 depends on the vehicle's heading only), and its action goes
  to the env unchanged: nothing is composed, so ``residual_compose`` is refused. A policy that
  outputs zero reproduces the expert's episode exactly, and a constant ``a`` the expert's episode
  towards a target turned by ``delta``.

  Ordering: the expert's action depends on the policy's, so the expert is called in the step,
  after the policy acts. The policy's observation keeps the layout above with two changes of
  meaning: ``expert action`` is the action sent at the previous step (zeros at an episode start),
  and ``d_hat`` (``d_hat_dot``) are the estimates after the expert's last call (zeros at an
  episode start, where the observer restarts at zero). ``history`` is as above.

``A`` is 3 in wrench mode and 16 in flipper mode; the default (``observer_rate`` false, ``history``
0) is the layout of every card written before these options existed, ``15 + A + 3``. Histories restart at
``episode_start``: slots older than the episode hold its first observation and a zero action.

``ResidualStationEnv`` is the single env behind ``UBVMS-StationResidual-v0`` (for ``gym.make`` and
RL Zoo); ``ResidualVecEnv`` does the same on a whole SB3 VecEnv with one batched expert call per
step. Both start from the expert's behaviour when the residual outputs zero.

Training-time shaping (off by default): ``iae_weight = w`` subtracts ``w |e| dt`` per step, with
``|e|`` the observed position error (obs 9-10, m). The station env's cost is quadratic in the
error, so on its own it barely rewards the last millimetres that the IAE metric counts; this
term lets a residual keep the expert's precision while it smooths its actions. Leaderboard scores
always use the station env's own reward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, SupportsFloat, cast, get_args

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pydantic import Field
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import baselines
from agents.card_fields import CardLike, amplitude_bias_error, as_card, heading_compose_error
from baselines.controllers import WrenchSaturation, checked_deterministic, checked_flags, checked_observation
from ubvms_gym.envs.intervention import UBVMSInterventionEnv
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.envs.track import UBVMSTrackEnv
from ubvms_gym.envs.vector import checked_actions, refuse_non_finite
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.physics import wrap_angle
from ubvms_gym.tasks.station import OBS_DIM
from ubvms_gym.validation import Integer, Model, Number, StrictBool, numeric_array, validated

DEFAULT_EXPERT = "dobc_antsmc"
DEFAULT_SCALE = 0.3
Composition = Literal["clip", "allocate"]
COMPOSITIONS: tuple[str, ...] = get_args(Composition)
#: What the residual policy acts on (module docstring).
ResidualTarget = Literal["action", "heading", "amplitude_bias"]
RESIDUAL_TARGETS: tuple[str, ...] = get_args(ResidualTarget)
#: ``"amplitude_bias"``: the flipper-action columns the residual moves (each flipper's amplitude and
#: bias, ``4 i`` and ``4 i + 3``); frequency and phase stay the expert's.
AMPLITUDE_BIAS_COLUMNS = np.array([4 * i + k for i in range(4) for k in (0, 3)])


def policy_action_dim(residual_on: str, action_dim: int) -> int:
    """The residual policy's action size: the env's ``A`` ("action"), 1 ("heading": the offset) or 8
    ("amplitude_bias": per flipper, amplitude then bias)."""
    return {"heading": 1, "amplitude_bias": len(AMPLITUDE_BIAS_COLUMNS)}.get(residual_on, action_dim)


#: Longest history a residual may see (steps).
MAX_HISTORY = 32


class ResidualOptions(Model):
    """The residual env's own keywords (beyond the station env's)."""

    expert: str = DEFAULT_EXPERT
    residual_scale: Annotated[Number, Field(gt=0.0, le=2.0, description="a number in (0, 2]")] = DEFAULT_SCALE
    iae_weight: Annotated[Number, Field(ge=0.0, le=1e3, description="a number in [0, 1000]")] = 0.0
    #: None: ``"allocate"`` in wrench mode, ``"clip"`` in flipper mode (``resolve_compose``).
    residual_compose: Composition | None = None
    observer_rate: StrictBool = False
    history: Annotated[Integer, Field(ge=0, le=MAX_HISTORY, description=f"an integer in [0, {MAX_HISTORY}]")] = 0
    residual_on: ResidualTarget = "action"


def _check_weight(weight: Any) -> float:
    return validated(ResidualOptions, {"iae_weight": weight}).iae_weight


def iae_penalty(obs: np.ndarray, weight: float, dt: float) -> np.ndarray:
    """``weight |e| dt`` per row from the observed body-frame position error (obs 9-10), shape (n,)."""
    return weight * dt * np.hypot(obs[..., 9], obs[..., 10])


def _check_scale(scale: Any) -> float:
    return validated(ResidualOptions, {"residual_scale": scale}).residual_scale


def resolve_compose(compose: str | None, action_mode: str) -> str:
    """The composition to use: ``compose`` checked against the action mode; None picks the mode's default."""
    compose = validated(ResidualOptions, {"residual_compose": compose}).residual_compose
    if compose is None:
        return "allocate" if action_mode == "wrench" else "clip"
    if compose == "allocate" and action_mode != "wrench":
        raise ValueError(
            f"residual_compose 'allocate' needs action_mode 'wrench', got {action_mode!r}: flipper actions "
            "are per-parameter ranges with no wrench to saturate; use 'clip'"
        )
    return compose


@dataclass(frozen=True)
class ObsLayout:
    """Sizes of the residual policy's observation (module docstring): ``size`` entries in all."""

    action_dim: int
    observer_rate: bool = False
    history: int = 0
    obs_dim: int = OBS_DIM  # the env's observation size (the track task's is larger)

    @property
    def step_dim(self) -> int:
        """Entries per history slot: an observation and an action."""
        return self.obs_dim + self.action_dim

    @property
    def size(self) -> int:
        return self.obs_dim + self.action_dim + 3 + 3 * self.observer_rate + self.history * self.step_dim


def augmented_space(
    action_dim: int, observer_rate: bool = False, history: int = 0, obs_dim: int = OBS_DIM
) -> spaces.Box:
    """Observation space of a residual policy: ``ObsLayout(...).size`` entries, float32."""
    size = ObsLayout(action_dim, observer_rate, history, obs_dim).size
    return spaces.Box(-np.inf, np.inf, (size,), dtype=np.float32)


def _estimate(expert: Any, name: str, n: int) -> np.ndarray:
    """The expert's ``d_hat`` or ``d_hat_dot`` (n, 3); zeros without an observer."""
    value = getattr(expert, name, None)
    return np.zeros((n, 3)) if value is None or np.shape(value) != (n, 3) else value


def augment(
    obs: np.ndarray,
    expert_action: np.ndarray,
    expert: Any,
    observer_rate: bool = False,
    history: np.ndarray | None = None,
) -> np.ndarray:
    """``[obs, expert_action, d_hat, (d_hat_dot), (history)]`` per row, float32 (module docstring).

    ``history``: (n, k, obs_dim + action_dim), most recent first (``History.slots``), or None for k = 0.
    """
    n = obs.shape[0]
    parts = [obs, expert_action.reshape(n, -1), _estimate(expert, "d_hat", n)]
    if observer_rate:
        parts.append(_estimate(expert, "d_hat_dot", n))
    if history is not None and history.shape[1]:
        parts.append(history.reshape(n, -1))
    return np.concatenate(parts, axis=1).astype(np.float32)


class History:
    """The last k (observation, sent action) pairs per row, most recent first, float64 (n, k, O + A)."""

    def __init__(self, k: int, action_dim: int, obs_dim: int = OBS_DIM) -> None:
        self.k = k
        self.action_dim = action_dim
        self.obs_dim = obs_dim
        self.slots = np.zeros((0, k, obs_dim + action_dim))

    def restart(self, obs: np.ndarray, rows: np.ndarray) -> None:
        """Rows ``rows`` (bool (n,)) start an episode at ``obs``: every slot its first observation, zero action."""
        n = obs.shape[0]
        if self.slots.shape[0] != n:
            self.slots = np.zeros((n, self.k, self.obs_dim + self.action_dim))
            rows = np.ones(n, dtype=bool)
        self.slots[rows, :, : self.obs_dim] = obs[rows, None, :]
        self.slots[rows, :, self.obs_dim :] = 0.0

    def push(self, obs: np.ndarray, action: np.ndarray) -> None:
        """Record this step's observation (n, O) and the action (n, A) sent with it."""
        if self.k:
            self.slots[:, 1:] = self.slots[:, :-1]
            self.slots[:, 0, : self.obs_dim] = obs
            self.slots[:, 0, self.obs_dim :] = action


def tell_applied(expert: Any, sent: np.ndarray) -> None:
    """Tell ``expert`` the actions (n, A) the env received after its last ``predict``
    (``baselines.controllers.Controller.applied``): an expert that integrates its actuators' state
    from its own commands (``dobc_mpc_ripple``'s flipper phases) integrates it from these."""
    applied = getattr(expert, "applied", None)
    if applied is not None:
        applied(sent)


def compose(
    expert_action: np.ndarray,
    residual: np.ndarray,
    scale: float,
    how: str | None = "clip",
    saturation: WrenchSaturation | None = None,
) -> np.ndarray:
    """The action sent to the env (module docstring): ``how="clip"`` float32, ``"allocate"`` float64.

    ``"clip"``: ``clip(expert + scale * clip(residual, -1, 1), -1, 1)``. ``"allocate"`` (wrench
    actions (n, 3), needs ``saturation``): the sum itself where realisable, else
    ``saturation(sum * cap) / cap``.
    """
    total = expert_action + scale * np.clip(residual, -1.0, 1.0)
    if how == "clip":
        return np.clip(total, -1.0, 1.0).astype(np.float32)
    if how != "allocate" or saturation is None:
        raise ValueError(f"compose: how must be 'clip' or 'allocate' with a saturation, got {how!r}")
    out = np.array(total, dtype=np.float64).reshape(-1, 3)
    tau = out * saturation.cap
    rows = saturation.infeasible(tau)
    if rows.size:  # clip: rounding only, B F is within the capacity per axis
        out[rows] = np.clip(saturation(tau[rows]) / saturation.cap, -1.0, 1.0)
    return out.reshape(np.shape(total))


def turn_heading(obs: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """``obs`` (n, 15) with its target heading turned by ``delta`` (n,) rad, in ``obs``'s dtype.

    Obs 8 (target psi) gets ``+ delta``, obs 11 (heading error) ``wrap(obs 11 + delta)`` in
    (-pi, pi], both in float64 before the cast; rows with ``delta == 0`` come back bit for bit.
    """
    out = np.array(obs, copy=True)
    rows = np.flatnonzero(delta)
    if rows.size:
        x = out[rows].astype(np.float64)
        out[rows, 8] = x[:, 8] + delta[rows]
        out[rows, 11] = wrap_angle(x[:, 11] + delta[rows])
    return out


class Memory:
    """Heading mode: per row, the action last sent (n, A) float32 and the expert's ``d_hat`` and
    ``d_hat_dot`` (n, 3) after its last call; zeros at an episode start."""

    def __init__(self, action_dim: int) -> None:
        self.sent = np.zeros((0, action_dim), dtype=np.float32)
        self.d_hat = np.zeros((0, 3))
        self.d_hat_dot = np.zeros((0, 3))

    def restart(self, rows: np.ndarray) -> None:
        """Zero the rows ``rows`` (bool (n,)); a new row count zeros all."""
        n = rows.shape[0]
        if self.sent.shape[0] != n:
            self.sent = np.zeros((n, self.sent.shape[1]), dtype=np.float32)
            self.d_hat, self.d_hat_dot = np.zeros((n, 3)), np.zeros((n, 3))
        for value in (self.sent, self.d_hat, self.d_hat_dot):
            value[rows] = 0.0

    def record(self, sent: np.ndarray, expert: Any) -> None:
        """Keep the action sent (n, A) and the expert's estimates after the call that made it."""
        n = sent.shape[0]
        self.sent = np.array(sent, dtype=np.float32)
        self.d_hat = np.array(_estimate(expert, "d_hat", n), dtype=np.float64)
        self.d_hat_dot = np.array(_estimate(expert, "d_hat_dot", n), dtype=np.float64)


class Composer:
    """A residual's composition and observation memory for n rows (shared by the envs and the policy)."""

    def __init__(
        self,
        config: Any,
        scale: float,
        compose: str | None,
        observer_rate: bool = False,
        history: int = 0,
        residual_on: str = "action",
    ) -> None:
        opts = validated(
            ResidualOptions, {"observer_rate": observer_rate, "history": history, "residual_on": residual_on}
        )
        self.scale = _check_scale(scale)
        self.on = opts.residual_on
        if self.on == "heading" and compose is not None:
            raise ValueError(heading_compose_error(compose))
        why = amplitude_bias_error(self.on, config.action_mode)
        if why:
            raise ValueError(why)
        self.how = None if self.on == "heading" else resolve_compose(compose, config.action_mode)
        self.saturation = WrenchSaturation(config) if self.how == "allocate" else None
        self.obs_dim = config.obs_dim
        self.layout = ObsLayout(config.action_dim, opts.observer_rate, opts.history, config.obs_dim)
        self.history = History(opts.history, config.action_dim, config.obs_dim)
        #: The policy's action size (``policy_action_dim``).
        self.policy_dim = policy_action_dim(self.on, config.action_dim)
        self.memory = Memory(config.action_dim)
        self.offset = np.zeros(0)

    def policy_space(self, env_space: spaces.Space) -> spaces.Space:
        """The policy's action space: ``env_space`` in "action" mode, else ``Box(-1, 1, (policy_dim,))``."""
        if self.on == "action":
            return env_space
        return spaces.Box(-1.0, 1.0, (self.policy_dim,), dtype=np.float32)

    def action(self, expert_action: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """The action sent to the env (``compose``); in "amplitude_bias" the residual's 8 values go to
        the amplitude and bias columns and the others compose a zero (the expert's values, clipped)."""
        if self.on == "amplitude_bias":
            full = np.zeros(np.shape(expert_action))
            full[:, AMPLITUDE_BIAS_COLUMNS] = residual
            residual = full
        return compose(expert_action, residual, self.scale, self.how, self.saturation)

    def observe(self, obs: np.ndarray, expert_action: np.ndarray, expert: Any, start: np.ndarray) -> np.ndarray:
        """The policy's observation of ``obs`` (n, 15); rows marked in ``start`` restart their history."""
        self.history.restart(obs, np.asarray(start, dtype=bool))
        return augment(obs, expert_action, expert, self.layout.observer_rate, self.history.slots)

    def observe_heading(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Heading mode: the policy's observation of ``obs`` (n, 15) before it acts, with the action
        sent last and the estimates after the expert's last call; rows in ``start`` hold zeros and
        restart their history."""
        start = np.asarray(start, dtype=bool)
        self.memory.restart(start)
        self.history.restart(obs, start)
        return augment(obs, self.memory.sent, self.memory, self.layout.observer_rate, self.history.slots)

    def heading_action(self, expert: Any, obs: np.ndarray, residual: np.ndarray, start: Any) -> np.ndarray:
        """Heading mode: the expert's action (n, A) float32 on ``obs`` (n, 15, as the env gave it) with
        the target heading turned by ``scale * clip(residual, -1, 1)`` rad (kept in ``offset``)."""
        n = obs.shape[0]
        self.offset = self.scale * np.clip(np.asarray(residual, dtype=np.float64).reshape(n, 1)[:, 0], -1.0, 1.0)
        act, _ = expert.predict(turn_heading(obs, self.offset), episode_start=start)
        act = np.asarray(act, dtype=np.float32).reshape(n, -1)
        self.memory.record(act, expert)
        return act


#: The residual env's own keywords (``ResidualStationEnv``'s, beyond its base env's).
RESIDUAL_KEYWORDS: tuple[str, ...] = (
    "expert", "residual_scale", "iae_weight", "residual_compose", "observer_rate", "history", "residual_on",
)  # fmt: skip


class ResidualStationEnv(gym.Wrapper):
    """``UBVMS-Station-v0`` whose action is a residual on ``expert`` (any ``baselines`` name).

    Same keywords as the station env plus ``ResidualOptions``: ``expert``, ``residual_scale`` (the
    residual's largest contribution: action units, or rad with ``residual_on="heading"``),
    ``iae_weight``, ``residual_compose``, ``observer_rate``, ``history`` and ``residual_on``
    (module docstring). In heading mode ``info["heading_offset"]`` is the step's offset (rad).
    """

    #: The env the residual wraps, and the residual's own id.
    BASE: type[UBVMSStationEnv] = UBVMSStationEnv
    ENV_ID: ClassVar[str] = "UBVMS-StationResidual-v0"

    def __init__(
        self,
        expert: str = DEFAULT_EXPERT,
        residual_scale: float = DEFAULT_SCALE,
        iae_weight: float = 0.0,
        render_mode: str | None = None,
        residual_compose: str | None = None,
        observer_rate: bool = False,
        history: int = 0,
        residual_on: str = "action",
        **task: Any,
    ) -> None:
        # An unknown keyword is named with this id and the residual's own keywords listed first.
        TaskConfig.check_keywords(self.BASE.TASK, task, ("render_mode", *RESIDUAL_KEYWORDS), env_id=self.ENV_ID)
        base = self.BASE(render_mode=render_mode, **task)
        super().__init__(base)
        self.expert_name = expert
        self.expert = baselines.make(expert, base)
        self.composer = Composer(base.config, residual_scale, residual_compose, observer_rate, history, residual_on)
        self.scale = self.composer.scale
        self.heading = self.composer.on == "heading"
        self.iae_weight = _check_weight(iae_weight)
        self._dt = base.config.control_period
        self.observation_space = augmented_space(base.config.action_dim, observer_rate, history, base.config.obs_dim)
        self.action_space = self.composer.policy_space(base.action_space)
        self._expert_action = np.zeros((1, base.config.action_dim), dtype=np.float32)
        self._obs = np.zeros((1, base.config.obs_dim))
        self._raw = np.zeros((1, base.config.obs_dim), dtype=np.float32)  # heading mode: the env's observation as given
        self._start = True

    def _observe(self, obs: np.ndarray, start: bool) -> np.ndarray:
        self._obs = np.asarray(obs, dtype=np.float64)[None, :]
        if self.heading:  # the expert acts in the step, after the policy
            self._raw, self._start = np.asarray(obs)[None, :], start
            return self.composer.observe_heading(self._obs, np.array([start]))[0]
        act, _ = self.expert.predict(obs[None, :], episode_start=np.array([start]))
        self._expert_action = np.asarray(act, dtype=np.float32).reshape(1, -1)
        return self.composer.observe(self._obs, self._expert_action, self.expert, np.array([start]))[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observe(obs, True), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One step of the residual ``action``; another dtype or shape, or a non-finite one, raises
        ValueError naming it, as the env does, before anything changes."""
        given = numeric_array(action, "action")
        if given.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {given.shape}")
        refuse_non_finite(given.reshape(1, -1))  # in the env's words
        residual = given.astype(np.float64).reshape(1, -1)
        if self.heading:
            a = self._expert_action = self.composer.heading_action(
                self.expert, self._raw, residual, np.array([self._start])
            )
        else:
            a = self.composer.action(self._expert_action, residual)
        obs, rew, term, trunc, info = self.env.step(a[0])
        self.composer.history.push(self._obs, a)  # once the env has taken it
        tell_applied(self.expert, a)
        info["expert_action"] = self._expert_action[0].copy()
        if self.heading:
            info["heading_offset"] = float(self.composer.offset[0])
        if self.iae_weight:
            rew = float(rew - iae_penalty(obs, self.iae_weight, self._dt))
        return self._observe(obs, False), rew, term, trunc, info


class ResidualTrackEnv(ResidualStationEnv):
    """``UBVMS-Track-v0`` whose action is a residual on ``expert`` (``UBVMS-TrackResidual-v0``); the
    keywords of ``ResidualStationEnv`` with the track env's."""

    BASE = UBVMSTrackEnv
    ENV_ID = "UBVMS-TrackResidual-v0"


class ResidualInterventionEnv(ResidualStationEnv):
    """``UBVMS-Intervention-v0`` whose action is a residual on ``expert``
    (``UBVMS-InterventionResidual-v0``); the keywords of ``ResidualStationEnv`` with the
    intervention env's."""

    BASE = UBVMSInterventionEnv
    ENV_ID = "UBVMS-InterventionResidual-v0"


#: The most residual envs one vector entry point makes: each is a Python env of about 26 kB and
#: 0.4 ms to build (1e7 asked for some 260 GB).
MAX_SYNC_ENVS = 10_000
#: The keywords of a residual id's vector entry point: its own, then the residual env's.
_SYNC_KEYWORDS = ("num_envs", "max_episode_steps", "render_mode", *RESIDUAL_KEYWORDS)


def _sync_vector(
    cls: type[ResidualStationEnv], num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any
) -> gym.vector.SyncVectorEnv:
    """``num_envs`` residual envs of ``cls`` (each in a TimeLimit of ``max_episode_steps``) in
    Gymnasium's SyncVectorEnv: the residual composes its expert per env in Python, so there is no
    native (compiled, batched) residual env; ``vectorization_mode="vector_entry_point"`` gives what
    ``"sync"`` gives. ValueError for a ``num_envs`` that is no integer >= 1."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= MAX_SYNC_ENVS:
        raise ValueError(f"num_envs must be an integer in [1, {MAX_SYNC_ENVS}], got {num_envs!r}")
    steps = max_episode_steps
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1):
        raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {steps!r}")
    max_episode_steps = None if steps is None else int(steps)  # TimeLimit takes Python ints only
    if "autoreset_mode" in kwargs:
        raise ValueError(
            f"autoreset_mode: {cls.ENV_ID}'s vector env is Gymnasium's SyncVectorEnv, in its default mode; "
            "for another, use vectorization_mode='sync' with vector_kwargs={'autoreset_mode': ...}"
        )
    env_keywords = {k: v for k, v in kwargs.items() if k not in _SYNC_KEYWORDS}  # the base env's, checked
    TaskConfig.check_keywords(cls.BASE.TASK, env_keywords, _SYNC_KEYWORDS, env_id=cls.ENV_ID)
    # A bad value is named by the first copy's construction, before any other is made.

    def make() -> gym.Env:
        env = cls(**kwargs)
        return env if max_episode_steps is None else gym.wrappers.TimeLimit(env, max_episode_steps)

    return gym.vector.SyncVectorEnv([make for _ in range(int(num_envs))])


def station_residual_vector(num_envs: int = 1, **kwargs: Any) -> gym.vector.SyncVectorEnv:
    """``UBVMS-StationResidual-v0``'s vector entry point (``_sync_vector``)."""
    return _sync_vector(ResidualStationEnv, num_envs, **kwargs)


def track_residual_vector(num_envs: int = 1, **kwargs: Any) -> gym.vector.SyncVectorEnv:
    """``UBVMS-TrackResidual-v0``'s vector entry point (``_sync_vector``)."""
    return _sync_vector(ResidualTrackEnv, num_envs, **kwargs)


def intervention_residual_vector(num_envs: int = 1, **kwargs: Any) -> gym.vector.SyncVectorEnv:
    """``UBVMS-InterventionResidual-v0``'s vector entry point (``_sync_vector``)."""
    return _sync_vector(ResidualInterventionEnv, num_envs, **kwargs)


class ResidualVecEnv(VecEnvWrapper):
    """A residual on ``expert`` over any SB3 VecEnv of the station, track or intervention env (batched expert).

    The terminal observation of a finished episode is extended with the expert action (in heading
    mode: the action sent) and estimates of its last step (the observer is not advanced past the
    episode's end) and with the history up to its last step.
    """

    def __init__(
        self,
        venv: VecEnv,
        config: Any,
        expert: str = DEFAULT_EXPERT,
        residual_scale: float = DEFAULT_SCALE,
        iae_weight: float = 0.0,
        residual_compose: str | None = None,
        observer_rate: bool = False,
        history: int = 0,
        residual_on: str = "action",
    ) -> None:
        self.expert = baselines.make(expert, config)
        self.expert_name = expert
        self.composer = Composer(config, residual_scale, residual_compose, observer_rate, history, residual_on)
        self.scale = self.composer.scale
        self.heading = self.composer.on == "heading"
        self.iae_weight = _check_weight(iae_weight)
        self._dt = config.control_period
        space = augmented_space(config.action_dim, observer_rate, history, config.obs_dim)
        super().__init__(venv, observation_space=space, action_space=self.composer.policy_space(venv.action_space))
        self._expert_action = np.zeros((venv.num_envs, config.action_dim), dtype=np.float32)
        self._obs = np.zeros((venv.num_envs, config.obs_dim))
        self._raw = np.zeros((venv.num_envs, config.obs_dim), dtype=np.float32)  # heading mode: as the env gave it
        self._start = np.ones(venv.num_envs, dtype=bool)
        self._sent: np.ndarray | None = None  # the actions of the step under way, until the env has taken them

    def _observe(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        self._obs = np.asarray(obs, dtype=np.float64)
        if self.heading:  # the expert acts in step_async, after the policy
            self._raw, self._start = np.asarray(obs), np.array(start, dtype=bool)
            return self.composer.observe_heading(self._obs, start)
        act, _ = self.expert.predict(obs, episode_start=start)
        self._expert_action = np.asarray(act, dtype=np.float32).reshape(obs.shape[0], -1)
        return self.composer.observe(self._obs, self._expert_action, self.expert, start)

    def reset(self) -> np.ndarray:
        obs = cast(np.ndarray, self.venv.reset())  # the station, track and intervention envs observe arrays
        self._sent = None  # chosen for the old episodes
        return self._observe(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        """Take the residuals (num_envs, the policy's action size); another dtype or shape, or a
        non-finite one, raises ValueError naming it, as the env does, before anything changes."""
        width = cast(spaces.Box, self.action_space).shape[0]
        residual = checked_actions(actions, (self.num_envs, width)).astype(np.float64)
        refuse_non_finite(residual)
        if self.heading:
            sent = self._expert_action = self.composer.heading_action(self.expert, self._raw, residual, self._start)
        else:
            sent = self.composer.action(self._expert_action, residual)
        self.venv.step_async(sent)
        self._sent = sent

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """The env's step; the sent actions enter the history only once the env has stepped them."""
        obs, rew, done, infos = self.venv.step_wait()
        if self._sent is not None:
            self.composer.history.push(self._obs, self._sent)
            tell_applied(self.expert, self._sent)
            self._sent = None
        obs = cast(np.ndarray, obs)  # an array (``reset``)
        if self.iae_weight:
            end_obs = obs.copy()
            for i in np.flatnonzero(done):
                if infos[i].get("terminal_observation") is not None:
                    end_obs[i] = infos[i]["terminal_observation"]
            rew = (rew - iae_penalty(end_obs, self.iae_weight, self._dt)).astype(np.float32)
        for i in np.flatnonzero(done):
            term = infos[i].get("terminal_observation")
            if term is not None:
                infos[i]["terminal_observation"] = self._terminal(np.asarray(term, dtype=np.float64), i)
        return self._observe(obs, done), rew, done, infos

    def _terminal(self, term: np.ndarray, i: int | np.integer) -> np.ndarray:
        """Row i's terminal observation (15,) extended by its last step's expert action, estimates, history."""
        row = slice(i, i + 1)
        slots = self.composer.history.slots
        hist = slots[row] if slots.shape[0] == self.num_envs else None
        source = self.composer.memory if self.heading else self.expert
        estimates = _Rows(source, row, self.num_envs)
        return augment(term[None, :], self._expert_action[row], estimates, self.composer.layout.observer_rate, hist)[0]


class _Rows:
    """The observer estimates of one row range of an expert (``augment`` of a terminal observation)."""

    def __init__(self, expert: Any, rows: slice, n: int) -> None:
        self.d_hat = _slice(getattr(expert, "d_hat", None), rows, n)
        self.d_hat_dot = _slice(getattr(expert, "d_hat_dot", None), rows, n)


def _slice(value: np.ndarray | None, rows: slice, n: int) -> np.ndarray | None:
    return None if value is None or np.shape(value)[0] != n else value[rows]


class ResidualPolicy:
    """A trained residual model composed with its expert: ``predict`` over raw env observations.

    ``config`` (the task's action interface) and the options of its card (``residual_compose``
    "clip" for a card without it, None with ``residual_on="heading"``; ``observer_rate``,
    ``history``, ``residual_on``) fix the composition and the observation. Rows restart their history where ``episode_start`` is true, on the first call
    and when the batch size changes (as the experts restart their state).
    """

    def __init__(
        self,
        model: Any,
        expert: Any,
        scale: float,
        config: Any = None,
        residual_compose: str | None = "clip",
        observer_rate: bool = False,
        history: int = 0,
        residual_on: str = "action",
    ) -> None:
        self.model = model
        self.expert = expert
        self.scale = scale
        self.composer = Composer(config or expert.config, scale, residual_compose, observer_rate, history, residual_on)

    @classmethod
    def from_card(cls, model: Any, expert: Any, card: CardLike, config: Any = None) -> ResidualPolicy:
        """``model`` composed with ``expert`` by its card's ``residual_scale`` and options (``Card.residual``),
        in ``config`` (else the card's ``TaskConfig``, ``Card.config``)."""
        card = as_card(card)
        return cls(model, expert, float(card["residual_scale"]), config or card.config, **card.residual)

    @property
    def d_hat(self) -> np.ndarray | None:
        return getattr(self.expert, "d_hat", None)

    @property
    def heading_offset(self) -> np.ndarray | None:
        """Heading mode: the offset (n,) rad the last ``predict`` turned the target by; None otherwise."""
        return self.composer.offset if self.composer.on == "heading" else None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        checked_deterministic(deterministic, type(self).__name__)
        checked, single = checked_observation(observation, self.composer.obs_dim)
        obs2 = checked.astype(np.float32)
        n = obs2.shape[0]
        flags = checked_flags(episode_start, n)
        start = np.zeros(n, dtype=bool) if flags is None else flags
        if self.composer.on == "heading":  # the policy acts first, then the expert on the turned target
            x = self.composer.observe_heading(obs2.astype(np.float64), start)
            offset, _ = self.model.predict(x, deterministic=deterministic)
            out = self.composer.heading_action(self.expert, obs2, offset, episode_start)
            self.composer.history.push(obs2, out)
            return (out[0] if single else out), None
        act, _ = self.expert.predict(obs2, episode_start=episode_start)
        act = np.asarray(act, dtype=np.float32).reshape(n, -1)
        x = self.composer.observe(obs2.astype(np.float64), act, self.expert, start)
        residual, _ = self.model.predict(x, deterministic=deterministic)
        out = self.composer.action(act, residual)
        self.composer.history.push(obs2, out)
        tell_applied(self.expert, out)  # the action returned is the one the env receives
        return (out[0] if single else out), None
