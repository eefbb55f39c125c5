"""Residual learning on a baseline: ``action = clip(expert(obs) + scale * residual(obs'))``.

The residual policy sees the env observation extended by the expert's action and, for observer
controllers, the observer's disturbance estimate:

    obs' = [obs (15), expert action (action_dim), d_hat (3, earth frame; zeros without observer)]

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

from typing import Annotated, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pydantic import Field
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import baselines
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.sim.kernel import OBS_DIM
from ubvms_gym.validation import Model, Number, validated

DEFAULT_EXPERT = "dobc_antsmc"
DEFAULT_SCALE = 0.3


class ResidualOptions(Model):
    """The residual env's own keywords (beyond the station env's)."""

    expert: str = DEFAULT_EXPERT
    residual_scale: Annotated[Number, Field(gt=0.0, le=2.0, description="a number in (0, 2]")] = DEFAULT_SCALE
    iae_weight: Annotated[Number, Field(ge=0.0, le=1e3, description="a number in [0, 1000]")] = 0.0


def _check_weight(weight: Any) -> float:
    return validated(ResidualOptions, {"iae_weight": weight}).iae_weight


def iae_penalty(obs: np.ndarray, weight: float, dt: float) -> np.ndarray:
    """``weight |e| dt`` per row from the observed body-frame position error (obs 9-10), shape (n,)."""
    return weight * dt * np.hypot(obs[..., 9], obs[..., 10])


def _check_scale(scale: Any) -> float:
    return validated(ResidualOptions, {"residual_scale": scale}).residual_scale


def augmented_space(action_dim: int) -> spaces.Box:
    """Observation space of a residual policy: 15 + action_dim + 3, float32."""
    return spaces.Box(-np.inf, np.inf, (OBS_DIM + action_dim + 3,), dtype=np.float32)


def augment(obs: np.ndarray, expert_action: np.ndarray, expert: Any) -> np.ndarray:
    """``[obs, expert_action, d_hat]`` per row, float32, shape (n, 15 + action_dim + 3)."""
    n = obs.shape[0]
    d_hat = getattr(expert, "d_hat", None)
    d_hat = np.zeros((n, 3)) if d_hat is None or np.shape(d_hat) != (n, 3) else d_hat
    return np.concatenate([obs, expert_action.reshape(n, -1), d_hat], axis=1).astype(np.float32)


def compose(expert_action: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(expert + scale * clip(residual, -1, 1), -1, 1)``, float32."""
    return np.clip(expert_action + scale * np.clip(residual, -1.0, 1.0), -1.0, 1.0).astype(np.float32)


class ResidualStationEnv(gym.Wrapper):
    """``UBVMS-Station-v0`` whose action is a residual on ``expert`` (any ``baselines`` name).

    Same keywords as the station env plus ``expert`` and ``residual_scale`` (the residual's
    largest contribution, in action units).
    """

    def __init__(
        self,
        expert: str = DEFAULT_EXPERT,
        residual_scale: float = DEFAULT_SCALE,
        iae_weight: float = 0.0,
        render_mode: str | None = None,
        **task: Any,
    ) -> None:
        base = UBVMSStationEnv(render_mode=render_mode, **task)
        super().__init__(base)
        self.expert_name = expert
        self.expert = baselines.make(expert, base)
        self.scale = _check_scale(residual_scale)
        self.iae_weight = _check_weight(iae_weight)
        self._dt = base.config.control_period
        self.observation_space = augmented_space(base.config.action_dim)
        self.action_space = base.action_space
        self._expert_action = np.zeros((1, base.config.action_dim), dtype=np.float32)

    def _observe(self, obs: np.ndarray, start: bool) -> np.ndarray:
        act, _ = self.expert.predict(obs[None, :], episode_start=np.array([start]))
        self._expert_action = np.asarray(act, dtype=np.float32).reshape(1, -1)
        return augment(obs[None, :], self._expert_action, self.expert)[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observe(obs, True), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = compose(self._expert_action[0], np.asarray(action, dtype=np.float64), self.scale)
        obs, rew, term, trunc, info = self.env.step(a)
        info["expert_action"] = self._expert_action[0].copy()
        if self.iae_weight:
            rew = float(rew - iae_penalty(obs, self.iae_weight, self._dt))
        return self._observe(obs, False), rew, term, trunc, info


class ResidualVecEnv(VecEnvWrapper):
    """A residual on ``expert`` over any SB3 VecEnv of the station env (batched expert).

    The terminal observation of a finished episode is extended with the expert action and
    estimate of its last step (the observer is not advanced past the episode's end).
    """

    def __init__(
        self,
        venv: VecEnv,
        config: Any,
        expert: str = DEFAULT_EXPERT,
        residual_scale: float = DEFAULT_SCALE,
        iae_weight: float = 0.0,
    ) -> None:
        self.expert = baselines.make(expert, config)
        self.expert_name = expert
        self.scale = _check_scale(residual_scale)
        self.iae_weight = _check_weight(iae_weight)
        self._dt = config.control_period
        super().__init__(venv, observation_space=augmented_space(config.action_dim), action_space=venv.action_space)
        self._expert_action = np.zeros((venv.num_envs, config.action_dim), dtype=np.float32)

    def _observe(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        act, _ = self.expert.predict(obs, episode_start=start)
        self._expert_action = np.asarray(act, dtype=np.float32).reshape(obs.shape[0], -1)
        return augment(obs, self._expert_action, self.expert)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        return self._observe(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(compose(self._expert_action, np.asarray(actions, dtype=np.float64), self.scale))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        obs, rew, done, infos = self.venv.step_wait()
        last_action = self._expert_action.copy()
        last_d_hat = getattr(self.expert, "d_hat", None)
        if self.iae_weight:
            end_obs = obs.copy()
            for i in np.flatnonzero(done):
                if infos[i].get("terminal_observation") is not None:
                    end_obs[i] = infos[i]["terminal_observation"]
            rew = (rew - iae_penalty(end_obs, self.iae_weight, self._dt)).astype(np.float32)
        for i in np.flatnonzero(done):
            term = infos[i].get("terminal_observation")
            if term is not None:
                d = np.zeros(3) if last_d_hat is None or np.shape(last_d_hat)[0] != self.num_envs else last_d_hat[i]
                infos[i]["terminal_observation"] = np.concatenate([term, last_action[i], d]).astype(np.float32)
        return self._observe(obs, done), rew, done, infos


class ResidualPolicy:
    """A trained residual model composed with its expert: ``predict`` over raw env observations."""

    def __init__(self, model: Any, expert: Any, scale: float) -> None:
        self.model = model
        self.expert = expert
        self.scale = scale

    @property
    def d_hat(self) -> np.ndarray | None:
        return getattr(self.expert, "d_hat", None)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs2 = obs.reshape(-1, OBS_DIM)
        act, _ = self.expert.predict(obs2, episode_start=episode_start)
        act = np.asarray(act, dtype=np.float32).reshape(obs2.shape[0], -1)
        residual, _ = self.model.predict(augment(obs2, act, self.expert), deterministic=deterministic)
        out = compose(act, residual, self.scale)
        return (out[0] if single else out), None
