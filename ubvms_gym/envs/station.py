"""``UBVMS-Station-v0``: hold a four-flipper underwater vehicle on a target pose against currents."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.wrappers import TimeLimit

from ubvms_gym.sim import Simulation, TaskConfig, seed_stream
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.disturbances import MAX_ABS_VALUE
from ubvms_gym.tasks import PHASE_BLOCK
from ubvms_gym.tasks.station import LAYOUT as STATION_LAYOUT
from ubvms_gym.validation import numeric_array

#: The station observation's column names (``ubvms_gym.tasks.station.LAYOUT``).
OBS_NAMES: tuple[str, ...] = STATION_LAYOUT.names


#: float32's largest finite value: the bound of a column that no termination or validation bounds
#: (the kernel keeps every observation finite, so within it).
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: pi as float32 rounds it (up: 3.1415927 > pi): the bound of a wrapped angle's column, (-pi, pi] rad.
PI32 = float(np.float32(np.pi))


def observation_bounds(config: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-column (low, high) float32 of the observation of ``config`` (its ``layout``), each one a
    bound every valid configuration keeps:

    * a wrapped angle, +-pi rad (as float32): ``psi`` (the measured heading, wrapped after any
      observation disturbance), ``e_psi``, and on the track task ``psi_d`` and each ``look<k>_psi``;
    * the station's and the intervention's target ``x_d``, ``y_d``, ``psi_d``: +-1e6 (m, m, rad),
      ``MAX_ABS_VALUE``, the validated bound of ``target_pose``;
    * with ``observe_phase``, the flippers' phase sines and cosines: +-1;
    * every other column +-``FLOAT32_MAX``: positions and velocities take unbounded Gaussian sensor
      noise and a terminating step may overshoot the 5 m and 20 m/s bounds by any amount; the
      previous wrench and the track's reference and look-ahead positions have no bound either.
    """
    names = config.layout.names
    high = np.full(len(names), FLOAT32_MAX, dtype=np.float32)
    track = config.definition.stages == "track"
    phase = set(PHASE_BLOCK[1]) if config.observe_phase else set()
    for k, name in enumerate(names):
        wrapped_look = track and name.startswith("look") and name.endswith("_psi")
        if name in phase:
            high[k] = 1.0
        elif name in ("psi", "e_psi") or wrapped_look or (track and name == "psi_d"):
            high[k] = PI32
        elif not track and name in ("x_d", "y_d", "psi_d"):
            high[k] = MAX_ABS_VALUE
    return -high, high


def build_config(task_name: str, task: dict[str, Any], own: tuple[str, ...] = ("render_mode",)) -> TaskConfig:
    """The env's ``TaskConfig`` from its keywords; the task comes from the env id, not a keyword.
    An unknown keyword raises ValueError naming it, a close match and the valid ones (``own``: the
    env class's own keywords, listed first)."""
    if "task" in task:
        raise ValueError(f"task is set by the env id (this env's is {task_name!r}), not by a keyword")
    TaskConfig.check_keywords(task_name, task, own)
    return TaskConfig.build(task=task_name, **task)


def time_limit_of(env: gym.Env) -> int | None:
    """The episode length in steps that ``env``'s TimeLimit(s) impose, or None if none does.

    Gymnasium >= 1.0 leaves ``max_episode_steps`` out of ``env.unwrapped.spec``
    (Farama-Foundation/Gymnasium#871): ``gym.make`` wraps the TimeLimit around the env after
    building it and tells the env nothing. So this takes the smallest of the spec's value (when a
    spec carries one) and those of the TimeLimit wrappers around ``env`` whose ``reset`` is on the
    call stack, however many wrappers lie between; call it from ``env.reset``.
    """
    limits = []
    if env.spec is not None and env.spec.max_episode_steps is not None:
        limits.append(int(env.spec.max_episode_steps))
    frame = inspect.currentframe()
    frame = None if frame is None else frame.f_back
    while frame is not None:  # every frame to the stack's bottom: no depth cap (40 wrappers hid it at 32)
        # Only a reset's frame can be a TimeLimit's reset; reading f_locals of the others would cost.
        caller = frame.f_locals.get("self") if frame.f_code.co_name == "reset" else None
        if isinstance(caller, TimeLimit) and caller.unwrapped is env:
            limits.append(int(caller._max_episode_steps))  # no public accessor for the wrapper's own limit
        frame = frame.f_back
    return min(limits) if limits else None


def require_reset(sim: Simulation) -> None:
    """Raise gymnasium's ResetNeeded unless every env of ``sim`` has started an episode (the kernel
    would step envs without a plant: a ``ZeroDivisionError``)."""
    if not sim.started:
        raise ResetNeeded("call reset() before step()")


def checked_options(options: Any, valid: tuple[str, ...]) -> Mapping[str, Any]:
    """Reset ``options``: None (as ``{}``) or a mapping of ``valid`` keys, the single and the vector
    env's rule; anything else (``[]``, ``0``, ``''``, an unknown key) raises ValueError naming it."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(valid), key=str)
    if unknown and not valid:
        raise ValueError(f"reset options are not supported, got {unknown}")
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(valid)}")
    return options


class UBVMSStationEnv(gym.Env):
    """Station keeping of the paper's underwater biomimetic vehicle-manipulator system (UBVMS).

    ## Description
    A 3-DOF vehicle (surge, sway, yaw; paper eq. 1-4) driven by four flapping flippers (paper eq. 5)
    must hold a target pose while mismatched disturbances, water currents acting on the kinematics
    ``eta' = J(psi) nu + d`` rather than on the input channel, push it away. Matched wrenches and
    sensor errors are optional further channels (see ``ubvms_gym.sim.disturbances``).

    ## Action Space
    ``action_mode="flipper"`` (default): ``Box(-1, 1, (16,), float32)``, four values per flipper
    (front-right, front-left, rear-left, rear-right) at ``4 i + k``:

    | k | parameter | physical range |
    |---|-----------|----------------|
    | 0 | amplitude A | [0, 0.52] rad |
    | 1 | frequency f | [0, 2] Hz |
    | 2 | phase phi | [-pi, pi] rad |
    | 3 | bias theta | [-1, 1] rad |

    ``action_mode="wrench"``: ``Box(-1, 1, (3,), float32)``, the body wrench ``tau_u, tau_v,
    tau_r`` as fractions of the flippers' capacity per axis (28.3 N, 28.3 N, 14.1 N m), realised
    through allocation ``F = B^+ tau`` (scaled down as a whole beyond a flipper's 10 N) and the
    inverse thrust model. Out-of-range actions are clipped to [-1, 1]; a non-finite action, or one
    that is not ints or floats (strings, bytes, bools, complex, datetimes), raises ValueError.

    ## Observation Space
    ``Box(low, high, (15,), float32)``; pose and velocity include any ``observation`` disturbance.
    Bounds (``observation_bounds``): psi and e_psi +-pi, the target +-1e6 (its validated bound),
    every other column float32's largest finite value (sensor noise and a terminating step's
    overshoot bound them by nothing smaller; the kernel keeps every observation finite).

    | index | name | unit | frame |
    |-------|------|------|-------|
    | 0-2 | x, y, psi (wrapped to (-pi, pi]) | m, m, rad | earth |
    | 3-5 | u, v, r | m/s, m/s, rad/s | body |
    | 6-8 | target x_d, y_d, psi_d | m, m, rad | earth |
    | 9-10 | position error (target - pose) rotated into the body frame | m | body |
    | 11 | heading error psi_d - psi, wrapped | rad | |
    | 12-14 | previous step's mean wrench / capacity | 1 | body |

    ## Rewards
    ``r = -dt * c`` per step (dt = control period), so the return is minus the time integral of
    ``c = w_pos min(|e_xy|^2, 25) + w_psi e_psi^2 + w_effort |tau_n|^2 + w_rate |tau_n - tau_n_prev|^2``
    with ``tau_n`` the step's mean flipper wrench over capacity. Default weights
    ``{"pos": 1.0, "psi": 0.5, "effort": 0.01, "rate": 0.1}`` (``reward_weights=`` overrides).
    The rate term penalises chattering. Termination costs ``c_max dt`` for each step left in the
    episode, ``c_max`` being the largest possible ``c``, so ending early never pays. The episode's
    length is read at each reset: the TimeLimit around the env (``gym.make(...,
    max_episode_steps=N)``, under any number of wrappers; at most 1e12 steps, else reset raises
    ValueError), shortened by a ``duration``; 400 steps with neither. ``reset`` takes no ``options``
    (None or ``{}``) and a ``seed`` None or an integer >= 0 (NumPy's too, as the equal int); ``step``
    before the first reset raises gymnasium's ``ResetNeeded``.

    ## Starting State
    At rest (``nu = 0``), flapping phases 0, pose drawn from ``initial_pose`` (default x, y in
    [-0.7, 0.7] m, psi in [-0.5, 0.5] rad) and target from ``target_pose`` (default the origin).

    ## Episode End
    Terminated when the vehicle is more than 5 m from the target, or when the state diverges
    (non-finite or a speed beyond 20 m/s or rad/s; ``info["diverged"] = True``, the last finite
    state is kept). Truncated by the TimeLimit (``max_episode_steps``: 400 = 20 s for
    ``UBVMS-Station-v0``, the scenario's duration for ``UBVMS-Station-<scenario>-v0``), or at a
    ``duration`` (s; the env ends it itself, whatever the TimeLimit).

    ## Info
    ``pose_error`` (true earth-frame x, y, psi error, m, m, rad), ``disturbance`` (true kinematic d,
    earth, m/s, m/s, rad/s), ``wrench`` (step-mean flipper wrench, N, N, N m), ``flipper_forces``
    (step-mean thrust per flipper, N), ``flipper_power`` (step-mean flapping power per flipper, W;
    docs/env.md "The flapping model"), ``time`` (s), ``diverged``.
    ``flipper_params`` (16,): the flipper parameters applied over the step, laid out as the flipper
    action (A rad, f Hz, phi rad, theta rad at ``4 i + k``), in wrench mode those the thrust
    inversion chose, phi the offset reached (the phase is continuous: docs/env.md); zeros after a reset.

    ## Arguments
    ``action_mode``, ``thrust_model`` (``"fal"``, the paper's, or ``"flapping"``), ``disturbances``
    (list of specs; None = a Gauss-Markov current of random direction, mean speed up to 0.25 m/s,
    [] = none), ``scenario`` (a named preset whose keywords act as defaults; each shipped one is
    also registered as ``UBVMS-Station-<scenario>-v0``, see ``ubvms_gym.SCENARIO_ENV_IDS``),
    ``plant`` (true-plant overrides), ``plant_perturbation`` (masses and damping scaled by
    U[1-p, 1+p] per episode), ``initial_pose``, ``target_pose`` (``[x, y, psi]``, each a number or
    ``[low, high]``), ``duration`` (s), ``reward_weights``, ``control_period`` (s, default 0.05),
    ``substeps`` (RK4 substeps per control period, default 5), ``observe_phase`` (default False;
    True appends 8 columns, sin and cos of each flipper's flapping phase ``Phi_i + phi_i``, bounded
    +-1: docs/env.md "Observation"), ``render_mode``.

    ## Version History
    * v0: initial version; the scenario ids and the early-termination price by the TimeLimit's
      length came later without changing the default env's episodes.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}
    #: The task this env class builds (``TaskConfig.task``).
    TASK: ClassVar[str] = "station"

    def __init__(self, render_mode: str | None = None, **task: Any) -> None:
        self.config = build_config(self.TASK, task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_period)}
        adim = self.config.action_dim
        self.action_space = spaces.Box(-1.0, 1.0, (adim,), dtype=np.float32)
        self.observation_space = spaces.Box(*observation_bounds(self.config), dtype=np.float32)
        # The kernel ends a scenario's duration itself and leaves any other length to the
        # TimeLimit; it prices early termination by the episode's length, set again at each reset
        # from the TimeLimit actually around the env (unknown here: gym.make adds it afterwards).
        horizon = self.config.horizon_steps(None)
        max_steps = None if self.config.duration is None else horizon
        self.sim = Simulation(self.config, 1, max_steps=max_steps, horizon=horizon, parallel=False)
        self._view_info_rows()
        self._action = np.zeros((1, adim))
        self._stream_ready = False
        self._renderer: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        checked_options(options, ())
        horizon = self.config.horizon_steps(time_limit_of(self))  # checked before anything changes
        if isinstance(seed, np.integer):  # gymnasium takes Python ints only; the vector envs take NumPy's too
            seed = int(seed)
        super().reset(seed=seed)
        self.sim.cfg[K.C_HORIZON] = horizon
        if seed is not None or not self._stream_ready:
            self.sim.rng[0] = seed_stream(self.np_random)
            self._stream_ready = True
        self.sim.reset()
        if self._renderer is not None:
            self._renderer.reset()
        return self.sim.obs[0].copy(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        require_reset(self.sim)
        a = numeric_array(action, "action")
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        self._action[0] = a
        self.sim.step(self._action)
        sim = self.sim
        if self.render_mode == "human":
            self.render()
        return sim.obs[0].copy(), float(sim.rew[0]), bool(sim.term[0]), bool(sim.trunc[0]), self._info()

    def _view_info_rows(self) -> None:
        # Env 0's rows of the info arrays, viewed once: copying a kept view takes 110 ns, indexing
        # a new one and copying it 190 ns (per key and step, of a step of about 11 us).
        sim = self.sim
        self._info_rows = (sim.info_err[0], sim.info_d[0], sim.info_tau[0], sim.info_f[0], sim.info_p[0], sim.cmd[0])
        #: The task's own info keys (``Task.info``) and env 0's row of each one's array.
        self._task_info = tuple((key, getattr(sim, field)[0]) for key, field in self.config.definition.info)

    def __setstate__(self, state: dict[str, Any]) -> None:
        # NumPy pickles (and deep-copies) a view as an array of its own: view the new arrays' rows.
        self.__dict__.update(state)
        self._view_info_rows()

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        err, dist, tau, forces, power, gait = self._info_rows
        info = {
            "pose_error": err.copy(),
            "disturbance": dist.copy(),
            "wrench": tau.copy(),
            "flipper_params": gait.copy(),
            "flipper_forces": forces.copy(),
            "flipper_power": power.copy(),
            "time": float(sim.state[0, K.S_T]),
            "diverged": bool(sim.diverged[0]),
        }
        for key, row in self._task_info:
            info[key] = row.copy()
        return info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from ubvms_gym.viz.render import Renderer

            self._renderer = Renderer(self.sim, self.render_mode, self.metadata["render_fps"])
        return self._renderer.render(0)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
