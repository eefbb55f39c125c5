"""Memory for plain agents: the integral of the pose error and a history of observations and actions.

A memoryless policy sees the present observation only. ``memory`` (a key of a plain agent's
hyperparameter entry, written to its card, rebuilt by ``load_policy``) appends to the env's
observation, float32, in this order (``O`` the task's observation size, ``A`` its action size):

| entries | size | content |
|---|---|---|
| observation | O | the env's, in its frames and units (docs/env.md) |
| error integral | 3 | only with ``integral: true``: ``dt * sum`` over the episode's steps so far, this one included, of the observation's ``error`` block (body-frame ``e_u``, ``e_v`` in m and ``e_psi`` in rad), so m s, m s, rad s; each clipped to +-``INTEGRAL_CLIP`` (anti-windup) |
| history | k (O + A) | only with ``history: k`` (1 to 32): for j = 1..k, most recent first, the observation of step t-j and the action sent at step t-j (clipped to the action box) |

- The integral sums body-frame errors of successive steps, each in the body frame of its step: a
  PI controller's integral in the vehicle's own axes, as ``pid`` has, not an earth-frame one.
- Both restart at an episode's start (the envs' resets; ``load_policy``'s policy on ``episode_start``,
  its first call and a change of batch size): the integral at zero before the first step's error is
  added, every history slot the first observation with a zero action, as the residual's history
  (``agents.residual.History``, which this reuses).
- A terminal observation (``infos[i]["terminal_observation"]``) carries the memory up to the
  episode's last step.
- ``memory`` absent (every card before it) or ``{history: 0, integral: false}`` is the plain
  observation, unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, cast

import numpy as np
from gymnasium import spaces
from pydantic import Field
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from agents.residual import MAX_HISTORY, History
from ubvms_gym.validation import Integer, Model, StrictBool, validated

#: The largest magnitude of each integral entry (m s, m s, rad s): 5 m held for 20 s is 100.
INTEGRAL_CLIP = 100.0


class MemoryOptions(Model):
    """A plain agent's memory (``memory`` of a hyperparameter entry and of a card)."""

    history: Annotated[Integer, Field(ge=0, le=MAX_HISTORY, description=f"an integer in [0, {MAX_HISTORY}]")] = 0
    integral: StrictBool = False

    @property
    def active(self) -> bool:
        """Whether the observation differs from the env's."""
        return bool(self.history or self.integral)


def memory_options(data: Any, where: str) -> MemoryOptions:
    """``data`` (a mapping, or None for no memory) validated; errors start with ``where``."""
    return validated(MemoryOptions, data or {}, where)


def memory_of(card: Mapping[str, Any]) -> MemoryOptions:
    """A plain card's memory (its ``memory``, none where absent); ValueError naming a bad one."""
    return memory_options(card.get("memory"), "memory")


def memory_dim(opts: MemoryOptions, obs_dim: int, action_dim: int) -> int:
    """The policy's observation size with ``opts`` (module docstring)."""
    return obs_dim + 3 * opts.integral + opts.history * (obs_dim + action_dim)


class MemoryState:
    """One batch of rows' memory: ``observe`` gives the policy's observation, ``push`` records the action sent."""

    def __init__(self, opts: MemoryOptions, config: Any) -> None:
        self.opts = opts
        self.obs_dim, self.action_dim = int(config.obs_dim), int(config.action_dim)
        self.error = config.layout.slice("error")
        self.dt = float(config.control_period)
        self.history = History(opts.history, self.action_dim, self.obs_dim)
        self.integral = np.zeros((0, 3))
        self._obs = np.zeros((0, self.obs_dim))

    @property
    def dim(self) -> int:
        """The policy's observation size."""
        return memory_dim(self.opts, self.obs_dim, self.action_dim)

    def observe(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The policy's observation (n, dim) float32 of the env's ``obs`` (n, O); rows in ``start``
        (bool (n,)) begin an episode here. A new batch size restarts every row."""
        obs = np.asarray(obs, dtype=np.float64)
        start = np.asarray(start, dtype=bool)
        if self.integral.shape[0] != obs.shape[0]:
            self.integral = np.zeros((obs.shape[0], 3))
            start = np.ones(obs.shape[0], dtype=bool)
        self.integral[start] = 0.0
        self.history.restart(obs, start)
        self.integral = self._integrated(self.integral, obs)
        self._obs = obs
        return self._augment(obs, self.integral, self.history.slots)

    def terminal(self, term: np.ndarray, i: int) -> np.ndarray:
        """Row i's terminal observation (O,) with its memory up to the episode's last step (before
        the reset's ``observe``), as ``observe`` would have given it."""
        row = slice(i, i + 1)
        integral = self._integrated(self.integral[row], term[None, :])
        return self._augment(term[None, :], integral, self.history.slots[row])[0]

    def _integrated(self, integral: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """``integral`` (k, 3) with one step of ``obs``' (k, O) error block added, clipped (anti-windup)."""
        return np.clip(integral + self.dt * obs[:, self.error], -INTEGRAL_CLIP, INTEGRAL_CLIP)

    def push(self, action: np.ndarray) -> None:
        """Record the action (n, A) sent with the last observed step (clipped to the box, as the env applies it)."""
        self.history.push(self._obs, np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0))

    def _augment(self, obs: np.ndarray, integral: np.ndarray, slots: np.ndarray) -> np.ndarray:
        parts = [obs] + [integral] * self.opts.integral
        if self.opts.history:
            parts.append(slots.reshape(obs.shape[0], -1))
        return np.concatenate(parts, axis=1).astype(np.float32)


class MemoryVecEnv(VecEnvWrapper):
    """A plain agent's memory over an SB3 VecEnv of a task (``config``: its ``TaskConfig``)."""

    def __init__(self, venv: VecEnv, config: Any, opts: MemoryOptions) -> None:
        self.state = MemoryState(opts, config)
        self._sent: np.ndarray | None = None  # the actions of the step under way, until the env has taken them
        space = spaces.Box(-np.inf, np.inf, (self.state.dim,), dtype=np.float32)
        super().__init__(venv, observation_space=space)

    def reset(self) -> np.ndarray:
        obs = cast(np.ndarray, self.venv.reset())
        self._sent = None  # chosen for the old episodes
        return self.state.observe(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)  # the env refuses a bad action by name first
        self._sent = np.array(actions, dtype=np.float64)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """The env's step; the actions enter the history only once the env has stepped them (a step
        it refuses, as for a non-finite action, changes nothing)."""
        obs, rew, done, infos = self.venv.step_wait()
        if self._sent is not None:
            self.state.push(self._sent)
            self._sent = None
        for i in np.flatnonzero(done):
            term = infos[i].get("terminal_observation")
            if term is not None:
                infos[i]["terminal_observation"] = self.state.terminal(np.asarray(term, dtype=np.float64), int(i))
        return self.state.observe(cast(np.ndarray, obs), done), rew, done, infos


class MemoryPolicy:
    """A plain trained model with memory over raw env observations (``load_policy``'s policy)."""

    def __init__(self, inner: Any, opts: MemoryOptions, config: Any) -> None:
        self.inner = inner
        self.state = MemoryState(opts, config)
        #: The env's observation size; ``predict`` refuses another.
        self.obs_dim = self.state.obs_dim

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        from baselines.controllers import checked_deterministic, checked_flags, checked_observation

        checked_deterministic(deterministic, type(self).__name__)
        obs, single = checked_observation(observation, self.obs_dim)
        start = checked_flags(episode_start, obs.shape[0])
        start = np.zeros(obs.shape[0], dtype=bool) if start is None else np.asarray(start, dtype=bool)
        act, _ = self.inner.predict(self.state.observe(obs, start), deterministic=deterministic)
        act = np.asarray(act, dtype=np.float32).reshape(obs.shape[0], -1)
        self.state.push(act)
        return (act[0] if single else act), None
