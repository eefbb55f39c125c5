"""Native vector env of ``UBVMS-Station-v0``: n vehicles stepped by one compiled kernel call.

``gym.make_vec("UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point")``. Autoreset
mode NEXT_STEP: the step after an episode ends resets that sub-env (reward 0, not done). Sub-env i
seeded with ``seed + i`` (or ``seed[i]``) gives the same trajectory as ``gym.make`` reset with that
seed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ubvms_gym.sim import DEFAULT_MAX_EPISODE_STEPS, Simulation, TaskConfig, seed_stream
from ubvms_gym.sim import kernel as K


class UBVMSStationVectorEnv(VectorEnv):
    """Batched ``UBVMS-Station-v0`` (same keywords as the single env, plus ``num_envs``).

    ``max_episode_steps`` truncates every sub-env (a scenario's ``duration`` may shorten it);
    ``threads``: ``None`` uses the adaptive kernel from 256 envs up (it times the serial and the
    threaded build and runs the faster; both give bit-identical results), ``True`` always, ``False``
    the serial build. Info arrays have a leading
    ``num_envs`` axis and the single env's keys.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        threads: bool | None = None,
        **task: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.config = TaskConfig.build(**task)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.max_episode_steps = self.config.horizon_steps(max_episode_steps)
        parallel = self.num_envs >= 256 if threads is None else bool(threads)
        self.sim = Simulation(self.config, self.num_envs, self.max_episode_steps, self.max_episode_steps, parallel)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.config.action_dim,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (K.OBS_DIM,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_period)}
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._actions = np.zeros((self.num_envs, self.config.action_dim))
        self._renderer: Any = None

    def seed_streams(self, seed: int | list[int | None] | None) -> None:
        """Give sub-env i the stream a single env reset with ``seed + i`` (or ``seed[i]``) gets."""
        if isinstance(seed, (list, tuple)):
            seeds = list(seed)
        elif seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            raise ValueError(f"seed must be an int, a list of ints (one per sub-env) or None, got {seed!r}")
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed list has {len(seeds)} entries for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            generator, _ = seeding.np_random(s)
            self.sim.rng[i] = seed_stream(generator)
        self._np_random, self._np_random_seed = seeding.np_random(seeds[0])

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        mask = None
        if options:
            unknown = set(options) - {"reset_mask"}
            if unknown:
                raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['reset_mask']")
            mask = np.asarray(options["reset_mask"], dtype=np.bool_)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        if seed is not None or not getattr(self, "_seeded", False):
            self.seed_streams(seed)
            self._seeded = True
        self.sim.reset(mask)
        self._autoreset[:] = False if mask is None else self._autoreset & ~mask
        return self.sim.obs.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if np.shape(actions) != self._actions.shape:
            raise ValueError(
                f"actions must have shape {self._actions.shape} (num_envs, action_dim), got {np.shape(actions)}"
            )
        self._actions[:] = actions
        self.sim.step(self._actions, self._autoreset)
        sim = self.sim
        np.logical_or(sim.term, sim.trunc, out=self._autoreset)
        return sim.obs.copy(), sim.rew.copy(), sim.term.copy(), sim.trunc.copy(), self._info()

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        return {
            "pose_error": sim.info_err.copy(),
            "disturbance": sim.info_d.copy(),
            "wrench": sim.info_tau.copy(),
            "flipper_forces": sim.info_f.copy(),
            "time": sim.state[:, K.S_T].copy(),
            "diverged": sim.diverged.copy(),
        }

    def render(self) -> np.ndarray | None:
        """The first sub-env's frame (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from ubvms_gym.viz.render import Renderer

            self._renderer = Renderer(self.sim, "rgb_array", self.metadata["render_fps"])
        return self._renderer.render(0)
