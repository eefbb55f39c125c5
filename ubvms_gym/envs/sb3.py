"""Stable-Baselines3 ``VecEnv`` over the native vector env, so SB3 trains on the kernel directly.

SB3 resets a finished sub-env in the same step and passes the last observation in
``info["terminal_observation"]``; this adapter does that on the shared ``Simulation``. Wrap it in
``VecMonitor`` for episode statistics.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import NoAsyncCallError

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
except ModuleNotFoundError as exc:  # the core install is the env alone; SB3 is in the agents extra
    raise ModuleNotFoundError(
        f"ubvms_gym.envs.sb3 needs stable-baselines3 ({exc}); install it with: pip install 'ubvms-gym[agents]'",
        name=exc.name,
    ) from exc

from ubvms_gym.envs.station import require_reset
from ubvms_gym.envs.vector import MAX_NUM_ENVS, _Seed, checked_actions, refuse_non_finite, vector_env_class
from ubvms_gym.io import short
from ubvms_gym.sim import scenarios as scenario_files
from ubvms_gym.sim.task import TaskConfig, UnknownKeywordError
from ubvms_gym.validation import refuse_unordered, validated


def checked_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as an int, or None: an integer >= 0 (NumPy's too) or None; another (1.5, -1, ``"7"``,
    a list, True) raises ValueError naming ``name`` and the value."""
    validated(dict[str, _Seed], {name: seed})
    return None if seed is None else int(seed)


#: ``SB3VecEnv``'s own keywords, then the native vector env's that it passes on (listed first in an
#: unknown keyword's message, before the task's).
SB3_KEYWORDS = ("num_envs", "max_episode_steps", "task", "render_mode", "threads")
#: ``SuiteVecEnv``'s own keywords, then those it passes on to each ``SB3VecEnv``.
SUITE_KEYWORDS = ("scenarios", "envs_per_scenario", "max_episode_steps", "fixed_seed", "task", "render_mode", "threads")


def check_adapter_keywords(adapter: str, task: str, given: dict[str, Any], own: tuple[str, ...]) -> None:
    """``UnknownKeywordError`` (a ValueError) for the first keyword of ``given`` that is neither one
    of ``own`` nor an env keyword of ``task``: ``gym.make``'s message (the keyword, a close match,
    the valid ones, ``own`` first; ``TaskConfig.check_keywords``), prefixed with ``adapter``."""
    try:
        TaskConfig.check_keywords(task, {k: v for k, v in given.items() if k not in own}, own)
    except UnknownKeywordError as exc:
        raise UnknownKeywordError(f"{adapter}: {exc}") from None


class _KernelVecEnv(VecEnv):
    """What SB3's VecEnv asks of per-sub-env access, for adapters whose sub-envs share one kernel."""

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(
            f"{type(self).__name__}'s sub-envs share one simulation; cannot set {attr_name!r} per sub-env"
        )

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        raise AttributeError(f"{type(self).__name__} has no per-sub-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's ``seed``: sub-env i gets ``seed + i`` at the next reset. ``seed`` must be an integer
        >= 0 (NumPy's too) or None (fresh entropy); another (1.5, -1, ``"7"``, a list) raises ValueError
        naming it, here rather than at the reset."""
        return super().seed(checked_seed(seed))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    def _get_indices(self, indices: VecEnvIndices) -> list[int]:
        """``indices`` (None: every sub-env; an int; an iterable of ints) as a list, each an integer in
        [0, num_envs); ValueError naming them otherwise (SB3's own took any, 99 of 4 too)."""
        if indices is None:
            return list(range(self.num_envs))
        items = [indices] if isinstance(indices, (int, np.integer)) else indices
        bad = f"indices must be sub-env numbers, integers in [0, {self.num_envs - 1}], got {short(indices)}"
        if not isinstance(items, Iterable) or isinstance(items, (str, bytes, np.ndarray)) and np.ndim(items) == 0:
            raise ValueError(bad)
        items = list(items)
        if any(isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) for i in items):
            raise ValueError(bad)
        if not all(0 <= i < self.num_envs for i in items):
            raise ValueError(bad)
        return [int(i) for i in items]


class SB3VecEnv(_KernelVecEnv):
    """``SB3VecEnv(num_envs, **env_kwargs)``: n sub-envs of ``UBVMS-Station-v0`` for SB3, or of the
    ``task``'s env (``"track"``, ``"intervention"``; ``task=None``: the ``scenario``'s, else the station)."""

    def __init__(
        self, num_envs: int = 1, max_episode_steps: int | None = None, task: str | None = None, **env_kwargs: Any
    ) -> None:
        kwargs: dict[str, Any] = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
        if task is None:
            scenario = env_kwargs.get("scenario")
            task = scenario_files.load(scenario).get("task", "station") if scenario is not None else "station"
        check_adapter_keywords(type(self).__name__, task, env_kwargs, SB3_KEYWORDS)
        self.venv = vector_env_class(task)(num_envs=num_envs, **kwargs, **env_kwargs)
        self.sim = self.venv.sim
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = np.zeros((num_envs, self.venv.config.action_dim))
        self._pending = False  # step_async took actions that step_wait has not stepped yet

    @property
    def config(self) -> TaskConfig:
        """The task of every sub-env."""
        return self.venv.config

    def reset(self) -> np.ndarray:
        if any(s is not None for s in self._seeds):
            self.venv.seed_streams(list(self._seeds))
            self.venv._seeded = True
        obs, _ = self.venv.reset()
        self._pending = False  # actions taken before the reset were chosen for the old episodes
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.copy()  # writable, as step_wait's: the vector env's own are read-only

    def step_async(self, actions: np.ndarray) -> None:
        """Take ``actions``, real numbers of shape (num_envs, action_dim); another dtype or shape raises
        ValueError naming it."""
        require_reset(self.sim)
        self._actions[:] = checked_actions(actions, self._actions.shape)
        self._pending = True

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step the actions of the last ``step_async`` (once); without one since the last step or reset,
        gymnasium's ``NoAsyncCallError`` (it would step stale actions)."""
        sim = self.sim
        require_reset(sim)
        if not self._pending:
            raise NoAsyncCallError(
                f"{type(self).__name__}.step_wait() without step_async(actions) since the last step or reset: "
                "it would step stale actions; call step_async first (or step(actions), which calls both)",
                "step",
            )
        self._pending = False
        sim.step(self._actions)
        rew = sim.rew.astype(np.float32)
        dones = sim.term | sim.trunc
        obs = sim.obs.copy()
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(sim.trunc[i] and not sim.term[i])
                infos[i]["diverged"] = bool(sim.diverged[i])
            sim.reset(dones)
            obs[idx] = sim.obs[idx]
        return obs, rew, dones, infos

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each sub-env's frame, uint8 (480, 640, 3), with ``render_mode="rgb_array"`` (SB3's ``render``
        tiles them into one); without a render mode None each (SB3's ``render`` warns and returns None)."""
        if self.render_mode is None:
            return [None for _ in range(self.num_envs)]
        return [self.venv.frame(i) for i in range(self.num_envs)]

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]


def check_one_task(scenarios: list[str], task: str | None) -> None:
    """Raise ValueError unless every scenario is of one task (their observations would not stack:
    a station's has 15 columns, a track's 30), naming each scenario's task."""
    if task is not None:
        return  # every part is built for this task; a scenario of another is named by TaskConfig.build
    tasks = {name: scenario_files.load(name).get("task", "station") for name in scenarios}
    if len(set(tasks.values())) > 1:
        found = ", ".join(f"{name!r} ({t})" for name, t in tasks.items())
        raise ValueError(f"SuiteVecEnv needs scenarios of one task, got {found}")


class SuiteVecEnv(_KernelVecEnv):
    """Several scenarios side by side: ``envs_per_scenario`` sub-envs of each, as one SB3 VecEnv.

    Sub-envs are ordered scenario by scenario, in the order of ``scenarios`` (a list or tuple: a set
    or frozenset, whose order follows the hash seed, raises ValueError). Seeding with ``seed`` gives
    sub-env j the seed ``seed + j``; with ``fixed_seed`` (an integer >= 0 or None, checked here as
    ``seed`` is) every ``reset()`` reseeds that way, so repeated evaluations see the same episodes. ``config`` is the first scenario's (action mode, thrust model and control
    period are shared by all).
    """

    def __init__(
        self,
        scenarios: Sequence[str],
        envs_per_scenario: int = 1,
        max_episode_steps: int | None = None,
        fixed_seed: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(scenarios, str):
            raise ValueError(f"scenarios must be a list of scenario names, got the string {scenarios!r}")
        try:
            refuse_unordered(scenarios)
        except ValueError as exc:
            raise ValueError(f"scenarios {exc}") from None
        fixed_seed = checked_seed(fixed_seed, "fixed_seed")
        if not scenarios:
            raise ValueError("SuiteVecEnv needs at least one scenario")
        if "scenario" in env_kwargs:
            raise ValueError("pass scenarios=[...] to SuiteVecEnv, not scenario=")
        task = env_kwargs.get("task")
        check_adapter_keywords(
            type(self).__name__, task if isinstance(task, str) else "station", env_kwargs, SUITE_KEYWORDS
        )
        self.scenarios = list(scenarios)
        if isinstance(envs_per_scenario, bool) or not isinstance(envs_per_scenario, (int, np.integer)):
            raise ValueError(f"SuiteVecEnv: envs_per_scenario must be an integer >= 1, got {envs_per_scenario!r}")
        if envs_per_scenario < 1:
            raise ValueError(f"SuiteVecEnv: envs_per_scenario must be an integer >= 1, got {envs_per_scenario}")
        total = int(envs_per_scenario) * len(self.scenarios)
        if total > MAX_NUM_ENVS:  # each part is bounded, the whole must be too (4 x 1e6 took 3.3 GB)
            raise ValueError(
                f"SuiteVecEnv: envs_per_scenario {envs_per_scenario} x {len(self.scenarios)} scenarios is {total} "
                f"sub-envs, more than {MAX_NUM_ENVS}"
            )
        check_one_task(self.scenarios, env_kwargs.get("task"))
        self.parts = [
            SB3VecEnv(envs_per_scenario, max_episode_steps=max_episode_steps, scenario=s, **env_kwargs)
            for s in self.scenarios
        ]
        first = self.parts[0]
        self.config = first.venv.config
        self.fixed_seed = fixed_seed
        self._k = envs_per_scenario
        super().__init__(envs_per_scenario * len(self.parts), first.observation_space, first.action_space)

    def _split(self, arr: np.ndarray) -> list[np.ndarray]:
        return [arr[j * self._k : (j + 1) * self._k] for j in range(len(self.parts))]

    def reset(self) -> np.ndarray:
        if self.fixed_seed is not None:
            self._seeds = [self.fixed_seed + j for j in range(self.num_envs)]
        for j, part in enumerate(self.parts):
            seeds = self._seeds[j * self._k : (j + 1) * self._k]
            part._seeds = list(seeds)
        self._reset_seeds()
        return np.concatenate([part.reset() for part in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        """Take ``actions`` of shape (num_envs, action_dim), split scenario by scenario; a non-finite
        row anywhere raises ValueError naming its sub-env (of this env) before any scenario steps."""
        actions = checked_actions(actions, (self.num_envs, self.config.action_dim))
        refuse_non_finite(
            actions
        )  # else the scenarios before it would step and the kernel name its index in its own part
        for part, a in zip(self.parts, self._split(actions)):
            part.step_async(a)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        results = [part.step_wait() for part in self.parts]
        obs = np.concatenate([r[0] for r in results])
        rew = np.concatenate([r[1] for r in results])
        done = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rew, done, infos

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each sub-env's frame (``SB3VecEnv.get_images``), scenario by scenario."""
        return [image for part in self.parts for image in part.get_images()]

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.parts[i // self._k].venv, attr_name) for i in self._get_indices(indices)]
