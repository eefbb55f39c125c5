"""Native vector env of ``UBVMS-Station-v0``: n vehicles stepped by one compiled kernel call.

``gym.make_vec("UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point")``. Autoreset
mode (``autoreset_mode=``, Gymnasium's ``AutoresetMode``; ``metadata["autoreset_mode"]``) NEXT_STEP by
default: the step after an episode ends resets that sub-env (reward 0, not done). SAME_STEP: the step
that ends an episode resets the sub-env and returns the new episode's first observation, the ended
one's last in ``info["final_obs"]`` and its info in ``info["final_info"]``, as Gymnasium's
``SyncVectorEnv`` does. Sub-env i seeded with ``seed + i`` (or ``seed[i]``) gives the same
trajectory as ``gym.make`` reset with that seed, in either mode. Each info key ``K`` comes with
Gymnasium's mask ``info["_K"]``: bools (num_envs,), True for the sub-envs that set it.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, cast

import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from pydantic import Field

from ubvms_gym.envs.station import build_config, checked_options, observation_bounds, require_reset
from ubvms_gym.io import short
from ubvms_gym.sim import DEFAULT_MAX_EPISODE_STEPS, Simulation, seed_stream
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.simulation import exact_array, non_finite_error
from ubvms_gym.sim.task import MAX_EPISODE_STEPS
from ubvms_gym.tasks import get_task
from ubvms_gym.validation import Integer, Model, StrictBool, numeric_array, validated

#: Most sub-envs of one vector env: about 250 MB of arrays; far more would exhaust the machine.
MAX_NUM_ENVS = 1_000_000


class VectorArgs(Model):
    """The vector env's own keywords (the task's are ``TaskSpec``'s)."""

    num_envs: Annotated[Integer, Field(ge=1, le=MAX_NUM_ENVS, description=f"an integer in [1, {MAX_NUM_ENVS}]")]
    max_episode_steps: Annotated[
        Integer, Field(ge=1, le=MAX_EPISODE_STEPS, description=f"an integer in [1, {MAX_EPISODE_STEPS:.0e}]")
    ]
    threads: Annotated[StrictBool | None, Field(description="True, False or None (adaptive)")] = None


#: The autoreset modes the native vector env offers (DISABLED is not: the kernel steps every sub-env).
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def checked_autoreset_mode(mode: Any) -> AutoresetMode:
    """``mode`` as an ``AutoresetMode`` (the enum or its value, ``"NextStep"``, ``"SameStep"``), one of
    ``AUTORESET_MODES``; ValueError naming it and the valid ones otherwise."""
    valid = [m.value for m in AUTORESET_MODES]
    try:
        found = AutoresetMode(mode)
    except ValueError:
        found = None
    if found not in AUTORESET_MODES:
        why = " (DISABLED: the kernel steps every sub-env each step)" if found is AutoresetMode.DISABLED else ""
        raise ValueError(f"autoreset_mode must be one of {valid}{why}, got {short(mode)}")
    return found


#: A seed as gymnasium takes it: a non-negative integer, or None for fresh entropy.
_Seed = Annotated[Integer, Field(ge=0, description="an integer >= 0 or None")] | None


def checked_actions(actions: Any, shape: tuple[int, int]) -> np.ndarray:
    """``actions`` as an ndarray of real numbers (``numeric_array``) of exactly ``shape`` (num_envs,
    action_dim); ValueError naming the dtype or the shape otherwise."""
    a = numeric_array(actions, "actions")
    if a.shape != shape:
        raise ValueError(f"actions must have shape {shape} (num_envs, action_dim), got {a.shape}")
    return a


def refuse_non_finite(actions: np.ndarray) -> None:
    """``Simulation.step``'s refusal of non-finite rows of ``actions`` (n, A), for a wrapper that must
    refuse before anything steps (its sub-env indices are its own)."""
    bad = np.flatnonzero(~np.isfinite(actions).all(axis=1))
    if bad.size:
        raise non_finite_error(actions, bad)


class UBVMSStationVectorEnv(VectorEnv):
    """Batched ``UBVMS-Station-v0`` (same keywords as the single env, plus ``num_envs``).

    ``max_episode_steps`` truncates every sub-env (a scenario's ``duration`` may shorten it);
    ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (module docstring);
    ``threads``: ``None`` uses the adaptive kernel from 256 envs up (it times the serial and the
    threaded build and runs the faster; both give bit-identical results), ``True`` always, ``False``
    the serial build. Info arrays have a leading
    ``num_envs`` axis and the single env's keys, each key ``K`` with its mask ``_K`` (True for every
    sub-env: each sets every key; a masked reset's, ``reset_mask``). The arrays ``step`` and ``reset`` return are the
    kernel's outputs, not copies, and read-only (a masked reset keeps the kernel's rows of the other
    sub-envs, whatever a caller did): copy one to change it.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 20}
    #: The task this env class builds (``TaskConfig.task``).
    TASK: ClassVar[str] = "station"

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        threads: bool | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **task: Any,
    ) -> None:
        args = validated(VectorArgs, {"num_envs": num_envs, "max_episode_steps": max_episode_steps, "threads": threads})
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.autoreset_mode = checked_autoreset_mode(autoreset_mode)
        own = ("num_envs", "max_episode_steps", "render_mode", "threads", "autoreset_mode")
        self.config = build_config(self.TASK, task, own)
        self.num_envs = args.num_envs
        self.render_mode = render_mode
        self.max_episode_steps = self.config.horizon_steps(args.max_episode_steps)
        parallel = self.num_envs >= 256 if args.threads is None else args.threads
        self.sim = Simulation(self.config, self.num_envs, self.max_episode_steps, self.max_episode_steps, parallel)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.config.action_dim,), dtype=np.float32)
        self.single_observation_space = spaces.Box(*observation_bounds(self.config), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metadata = {
            **self.metadata,
            "render_fps": round(1.0 / self.config.control_period),
            "autoreset_mode": self.autoreset_mode,
        }
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        #: Every info key's mask ``_K`` after a step or a full reset: all True, one read-only array.
        self._every = np.ones(self.num_envs, dtype=np.bool_)
        self._every.setflags(write=False)
        self._own_info = self.config.definition.info  # the task's own info keys, read every step
        self._all_masks: dict[str, np.ndarray] | None = None  # every key's mask all True, made once
        self._actions = np.zeros((self.num_envs, self.config.action_dim))
        self._renderer: Any = None

    def __setstate__(self, state: dict[str, Any]) -> None:
        # NumPy pickles (and deep-copies) an array without its read-only flag: the shared all-True
        # mask must stay read-only, or one write would change every key's mask from then on.
        self.__dict__.update(state)
        self._every.setflags(write=False)
        self._all_masks = None

    def seed_streams(self, seed: int | list[int | None] | None, mask: np.ndarray | None = None) -> None:
        """Give sub-env i the stream a single env reset with ``seed + i`` (or ``seed[i]``) gets: every
        sub-env, or only those of ``mask`` (a masked reset's: the others keep their streams, as
        Gymnasium's SyncVectorEnv seeds only the sub-envs it resets)."""
        if isinstance(seed, (list, tuple)):
            seeds = list(seed)
        elif seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            raise ValueError(f"seed must be an int, a list of ints (one per sub-env) or None, got {seed!r}")
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed list has {len(seeds)} entries for {self.num_envs} envs")
        # gymnasium's rule, named here: each seed an integer >= 0 (or None); NumPy integers become ints.
        if isinstance(seed, (list, tuple)):
            seeds = validated(dict[str, list[_Seed]], {"seed": seeds})["seed"]
        else:
            validated(dict[str, _Seed], {"seed": seed})
        for i, s in enumerate(seeds):
            if mask is None or mask[i]:
                generator, _ = seeding.np_random(s)
                self.sim.rng[i] = seed_stream(generator)
        if mask is None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        mask = self._reset_mask(options)
        if mask is not None and not getattr(self, "_reset_done", False):
            raise ValueError("the first reset must start every sub-env: call reset() without a reset_mask first")
        if seed is not None or not getattr(self, "_seeded", False):
            self.seed_streams(seed, mask)
            self._seeded = True
        self.sim.reset(mask, fresh=True)
        self._reset_done = True
        self._autoreset[:] = False if mask is None else self._autoreset & ~mask
        if mask is None:
            return self.sim.obs, self._info()
        reset = mask.copy()
        reset.setflags(write=False)
        return self.sim.obs, self._info(reset)

    def _reset_mask(self, options: Any) -> np.ndarray | None:
        """The ``reset_mask`` of reset ``options`` (None: every sub-env), checked: bools, (num_envs,)."""
        options = checked_options(options, ("reset_mask",))
        if "reset_mask" not in options:
            return None
        mask = np.asarray(options["reset_mask"])
        if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
            raise ValueError(
                f"reset_mask must be a bool array of shape ({self.num_envs},), got {mask.dtype} of shape {mask.shape}"
            )
        return mask

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        require_reset(self.sim)
        actions = checked_actions(actions, self._actions.shape)
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            return self._step_same_step(self._kernel_actions(actions))
        # fresh: the kernel writes this step's outputs into new arrays, handed out without a copy
        # (copies are serial Python work beside a threaded kernel: 0.9 MB a step at 4096 envs).
        self.sim.step(self._kernel_actions(actions), self._autoreset, fresh=True)
        sim = self.sim
        np.logical_or(sim.term, sim.trunc, out=self._autoreset)
        return sim.obs, sim.rew, sim.term, sim.trunc, self._info()

    def _step_same_step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """SAME_STEP: step every sub-env, then reset those whose episode ended (``Simulation.reset``
        with their mask, the draws a NEXT_STEP autoreset makes). Their rows of the observation and
        info are the new episode's; ``info["final_obs"]`` (object array, the ended episode's last
        observation, None for the others) and ``info["final_info"]`` (the step's info, zeros for the
        others) with masks ``_final_obs``, ``_final_info`` as Gymnasium's ``SyncVectorEnv`` gives."""
        sim = self.sim
        sim.step(actions, None, fresh=True)
        rew, term, trunc = sim.rew, sim.term, sim.trunc  # the reset below renews these arrays: kept
        done = term | trunc
        if not done.any():
            return sim.obs, rew, term, trunc, self._info()
        done.setflags(write=False)
        last_obs, last_info = sim.obs, self._info()
        sim.reset(done, fresh=True)
        info = self._info()
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = last_obs[i]
        final_info: dict[str, Any] = {}
        for key, value in last_info.items():
            if not key.startswith("_"):
                kept = np.zeros_like(value)
                kept[done] = value[done]
                final_info[key], final_info[f"_{key}"] = kept, done
        info.update(final_obs=final_obs, _final_obs=done, final_info=final_info, _final_info=done)
        return sim.obs, rew, term, trunc, info

    def _kernel_actions(self, actions: Any) -> np.ndarray:
        """``actions`` as the kernel takes them: a float32 array (the action space's dtype) as it is,
        if the kernel can read it in place (the kernel widens each value to float64, exactly as a
        copy would), else a float64 copy. The copy of a float32 batch cost about 4 ns per env."""
        if exact_array(actions, np.float32):
            return actions
        self._actions[:] = actions
        return self._actions

    def _info(self, mask: np.ndarray | None = None) -> dict[str, Any]:
        """The info dict: the step's output arrays, new each step (``Simulation.step(fresh=True)``),
        as they are; copies of the two read from the state. (Written by the kernel into outputs of
        their own, those two cost its serial build 50 ns per env, more than the copies.) Each key
        ``K`` has Gymnasium's mask ``_K``: ``mask`` (read-only bools, (num_envs,)), None for all True."""
        sim = self.sim
        info = {
            "pose_error": sim.info_err,
            "disturbance": sim.info_d,
            "wrench": sim.info_tau,
            "flipper_params": sim.cmd.copy(),
            "flipper_forces": sim.info_f,
            "flipper_power": sim.info_p,
            "time": sim.state[:, K.S_T].copy(),
            "diverged": sim.diverged,
        }
        for key, field in self._own_info:  # the task's own keys (``Task.info``)
            info[key] = getattr(sim, field)
        if mask is not None:
            info.update({f"_{key}": mask for key in list(info)})
            return info
        if self._all_masks is None:  # the keys are the same every step: their masks' dict made once
            self._all_masks = {f"_{key}": self._every for key in info}
        info.update(self._all_masks)
        return info

    def render(self) -> np.ndarray | None:  # type: ignore[override]  # one frame, not one per sub-env
        """The first sub-env's frame (``render_mode="rgb_array"``): one frame, not gymnasium's tuple of
        every sub-env's (4096 frames a step would be absurd)."""
        return None if self.render_mode is None else self.frame(0)

    def frame(self, i: int) -> np.ndarray:
        """Sub-env ``i``'s frame, uint8 (480, 640, 3), whatever the render mode."""
        if self._renderer is None:
            from ubvms_gym.viz.render import Renderer

            self._renderer = Renderer(self.sim, "rgb_array", self.metadata["render_fps"])
        return self._renderer.render(i)


class UBVMSTrackVectorEnv(UBVMSStationVectorEnv):
    """Batched ``UBVMS-Track-v0`` (the keywords of ``ubvms_gym.envs.track.UBVMSTrackEnv``, plus
    ``num_envs``, ``max_episode_steps``, ``threads``)."""

    TASK: ClassVar[str] = "track"


class UBVMSInterventionVectorEnv(UBVMSStationVectorEnv):
    """Batched ``UBVMS-Intervention-v0`` (the keywords of
    ``ubvms_gym.envs.intervention.UBVMSInterventionEnv``, plus ``num_envs``, ``max_episode_steps``,
    ``threads``); info adds ``arm_wrench`` (num_envs, 3) and ``system_com`` (num_envs, 2)."""

    TASK: ClassVar[str] = "intervention"


#: The vector env of each built-in task (``TaskConfig.task``); any registered task's: ``vector_env_class``.
VECTOR_ENVS: dict[str, type[UBVMSStationVectorEnv]] = {
    cls.TASK: cls for cls in (UBVMSStationVectorEnv, UBVMSTrackVectorEnv, UBVMSInterventionVectorEnv)
}


def vector_env_class(task: str) -> type[UBVMSStationVectorEnv]:
    """The native vector env class of a registered task (its ``Task.vector_entry_point``);
    ValueError naming the valid tasks for another name."""
    return cast(type[UBVMSStationVectorEnv], load_env_creator(get_task(task).vector_entry_point))
