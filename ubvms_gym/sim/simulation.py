"""The batched simulation both envs are shells around: the kernel's arrays for n vehicles.

``Simulation`` owns the arrays of ``ubvms_gym.sim.kernel`` (as attributes, and as its ``EnvState``,
``EnvParams`` and ``StepOutput``) and calls its step; the single env uses n = 1, the vector env any n.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.disturbances import IMPULSE, N_SLOTS, STEP, activation_probabilities, compile_specs
from ubvms_gym.sim.flippers import pseudo_inverse
from ubvms_gym.sim.manipulation import N_DRAW, ManipulatorSpec, compile_manipulator, row_size
from ubvms_gym.sim.params import THRUST_MODELS, PlantParams
from ubvms_gym.sim.paths import N_FIELDS, N_REF_SLOTS, compile_reference
from ubvms_gym.sim.task import ACTION_MODES, POSITION_BOUND, VELOCITY_BOUND, TaskConfig

_NO_ARM = ManipulatorSpec()


def exact_array(a: Any, dtype: type = np.float64) -> bool:
    """``a`` is an aligned, writeable, C-contiguous 2-d ndarray of ``dtype`` (native byte order): an
    actions array of one compiled signature per dtype. float64: the actions the serial build's entry
    point is taken for (``Simulation._call``); float32: a batch the vector env hands over uncopied."""
    if type(a) is not np.ndarray:
        return False
    f = a.flags
    return a.ndim == 2 and a.dtype == dtype and f.c_contiguous and f.writeable and f.aligned


def seed_stream(generator: np.random.Generator) -> np.uint64:
    """The kernel's per-env stream seed, drawn from a gymnasium ``np_random`` generator."""
    return generator.integers(0, np.iinfo(np.uint64).max, dtype=np.uint64, endpoint=True)


def _config_array(config: TaskConfig, max_steps: int | None, horizon: int) -> np.ndarray:
    """The kernel's configuration vector (``kernel.C_*`` entries) of ``config``."""
    cfg = np.zeros(K.N_CFG)
    cfg[K.C_DT] = config.control_period
    cfg[K.C_NSUB] = config.substeps
    cfg[K.C_MODE] = ACTION_MODES.index(config.action_mode)
    cfg[K.C_MODEL] = THRUST_MODELS.index(config.thrust_model)
    w = config.reward_weights
    cfg[K.C_W_POS : K.C_W_RATE + 1] = (w["pos"], w["psi"], w["effort"], w["rate"])
    cfg[K.C_POS_BOUND] = POSITION_BOUND
    cfg[K.C_MAX_STEPS] = math.inf if max_steps is None else max_steps
    cfg[K.C_HORIZON] = horizon
    cfg[K.C_PERTURB] = config.plant_perturbation
    cfg[K.C_VEL_BOUND] = VELOCITY_BOUND
    cfg[K.C_OBS_PHASE] = 1.0 if config.observe_phase else 0.0
    return cfg


def non_finite_error(actions: np.ndarray, bad: np.ndarray) -> ValueError:
    """The refusal of the rows ``bad`` (sub-env indices) of ``actions`` (n, A) holding NaN or inf,
    naming them and the first one's values."""
    return ValueError(f"non-finite action for env(s) {bad.tolist()}: {actions[bad[0]].tolist()}")


class Simulation:
    """The kernel's arrays for ``n`` vehicles and the calls that step and reset them.

    Args:
        config: the validated task.
        n: number of vehicles.
        max_steps: steps after which the kernel reports truncation (``None``: never; the single
            env leaves truncation to its TimeLimit wrapper but still ends a scenario's duration).
        horizon: episode length in steps used to price early termination (see the env docs).
        parallel: use the threaded kernel build (for large batches).
    """

    def __init__(self, config: TaskConfig, n: int, max_steps: int | None, horizon: int, parallel: bool) -> None:
        self.config = config
        self.n = n
        self.stages = config.definition.stages  # the kernel stage set (``tasks.STAGE_SETS``): the arrays
        fl = config.flippers
        self.fp = fl.as_array()
        self.b = np.ascontiguousarray(fl.allocation_matrix())
        self.b_pinv = pseudo_inverse(self.b)
        self.cap = fl.wrench_capacity()
        self.cfg = _config_array(config, max_steps, horizon)
        self.pose_lo = np.ascontiguousarray(config.pose_low)
        self.pose_hi = np.ascontiguousarray(config.pose_high)
        self.plant_base = config.plant.as_array()
        self.codes, self.dlo, self.dhi = compile_specs(list(config.disturbances))
        self.dprob = activation_probabilities(list(config.disturbances))
        nd = len(config.disturbances)
        self.state = np.zeros((n, K.N_STATE))
        self.target = np.zeros((n, 3))
        self.cmd = np.zeros((n, 16))
        self.plant = np.tile(self.plant_base, (n, 1))
        self.dval = np.zeros((n, nd, N_SLOTS))
        self.dstate = np.zeros((n, nd))
        self.rng = np.zeros(n, dtype=np.uint64)
        self.dactive = np.ones((n, nd), dtype=np.bool_)
        self._track_arrays(config, n)
        self._arm_arrays(config, n)
        self.obs = np.zeros((n, config.obs_dim), dtype=np.float32)
        self.rew = np.zeros(n)
        self.term = np.zeros(n, dtype=np.bool_)
        self.trunc = np.zeros(n, dtype=np.bool_)
        self.diverged = np.zeros(n, dtype=np.bool_)
        self.info_err = np.zeros((n, 3))
        self.info_d = np.zeros((n, 3))
        self.info_tau = np.zeros((n, 3))
        self.info_f = np.zeros((n, 4))
        self.info_p = np.zeros((n, 4))
        self.status = np.zeros(n, dtype=np.int64)
        self.info_arm = np.zeros((n, 3))
        self.info_com = np.zeros((n, 2))
        #: The kernel's structures, over the same arrays as the attributes above (which stay the
        #: way to read and write them in place).
        self.env_state = K.EnvState(**{f: getattr(self, f) for f in K.EnvState._fields})
        self.params = K.EnvParams(**{f: getattr(self, f) for f in K.EnvParams._fields})
        self.out = K.StepOutput(**{f: getattr(self, f) for f in K.StepOutput._fields})
        # Plain tuples for the call: numba types them in C, a NamedTuple costs 2 us per call.
        self._args = (tuple(self.env_state), tuple(self.params), tuple(self.out))
        self._no_action = np.zeros((n, config.action_dim))
        self._all = np.ones(n, dtype=np.bool_)
        self._none = np.zeros(n, dtype=np.bool_)
        #: The StepOutput fields every successful step writes for every env (``step(fresh=True)``):
        #: all of them but the arm's two, which only the intervention task writes.
        self._fresh_fields = tuple(
            f for f in K.StepOutput._fields if self.stages == "intervention" or f not in ("info_arm", "info_com")
        )
        #: Those of them a reset returns too (the observation and the info arrays), read-only once
        #: written (``_lock_outputs``); reward, flags and status are not: no reset hands them out.
        self._handed_fields = tuple(f for f in self._fresh_fields if f not in ("rew", "term", "trunc", "status"))
        #: Their (name, shape, dtype), for ``np.empty`` (0.13 us an array; ``np.empty_like`` 0.21 us).
        self._layout = tuple((f, getattr(self, f).shape, getattr(self, f).dtype) for f in self._fresh_fields)
        #: The kernel build for this task and thrust model (compiled on its first call).
        self.build = K.build_of(self._args[1])
        self._parallel = parallel
        self._kernel = self._default_kernel()
        self._entry: Any = None  # the serial build's compiled entry point for these arrays (``_call``)
        self._fast_actions: np.ndarray | None = None  # the actions array it was found for
        #: Whether every env has been reset once (before, the kernel would step envs without a plant).
        self.started = False
        #: Whether the outputs are a fresh call's, read-only (``step(fresh=True)``).
        self._locked = False

    def _track_arrays(self, config: TaskConfig, n: int) -> None:
        """The reference's kernel arrays: its codes, draw bounds, look-ahead times (s) and rows
        (the station task: kind -1 and a one-column row nobody reads)."""
        if self.stages == "track":
            self.rcodes, self.rlo, self.rhi = compile_reference(config.reference)
            self.look = np.array(config.lookahead, dtype=np.float64) * config.control_period
            self.ref = np.zeros((n, N_REF_SLOTS))
        else:
            self.rcodes = np.array([-1, 0, 0], dtype=np.int64)
            self.rlo, self.rhi = np.zeros(N_FIELDS), np.zeros(N_FIELDS)
            self.look = np.zeros(0)
            self.ref = np.zeros((n, 1))

    def _arm_arrays(self, config: TaskConfig, n: int) -> None:
        """The arm schedule's kernel arrays (intervention task): codes, draw bounds, the arm row and
        the per-env rows; the other tasks: reaches -1 and a one-column row nobody reads."""
        if self.stages == "intervention":
            self.acodes, self.alo, self.ahi, self.arow = compile_manipulator(config.manipulator)
            self.arm = np.zeros((n, row_size(config.manipulator.reaches)))
        else:
            self.acodes = np.array([-1, 0], dtype=np.int64)
            self.alo, self.ahi = np.zeros(N_DRAW), np.zeros(N_DRAW)
            self.arow = compile_manipulator(_NO_ARM)[3]
            self.arm = np.zeros((n, 1))

    def _default_kernel(self) -> Any:
        """The vector env's adaptive step (``parallel``), else the serial build's dispatcher."""
        self._serial = K.compiled_build(self.build)
        return K.step_batch_parallel if self._parallel else self._serial

    def __getstate__(self) -> dict[str, Any]:
        # The dispatcher and its compiled entry point are process-local: a copy finds its own.
        return {**self.__dict__, "_kernel": None, "_serial": None, "_entry": None, "_fast_actions": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernel = self._default_kernel()
        if self._locked:  # NumPy pickles an array without its read-only flag: the copy's locked too
            self._lock_outputs()

    def _call(self, actions: np.ndarray, reset_mask: np.ndarray) -> bool:
        """The kernel's step of these actions; False if one was not finite (``status`` says which)."""
        # A step of the serial build with the actions array it last checked (the env's own, reused
        # every step) and no reset goes straight to the compiled entry point: numba's dispatcher
        # types every array of the 40-odd in the tuples on each call, about a third of a single
        # env's step (measured: 9.1 us through the dispatcher, 5.4-7.7 us through the entry point).
        # Anything else goes through the dispatcher, which checks the types.
        if actions is self._fast_actions and reset_mask is self._none:
            return self._entry(actions, reset_mask, *self._args)
        ok = self._kernel(actions, reset_mask, *self._args)
        serial = self._serial
        if self._kernel is serial and reset_mask is self._none and exact_array(actions):
            types = tuple(numba.typeof(a) for a in (actions, reset_mask, *self._args))
            found = serial.overloads.get(types)
            if found is not None:
                self._entry, self._fast_actions = found.entry_point, actions
        return ok

    def reset(self, mask: np.ndarray | None = None, fresh: bool = False) -> None:
        """Start new episodes for the envs in ``mask`` (all when None), drawing from their streams.

        The other envs are left exactly as they were (the kernel would step them, with zero action).
        ``fresh`` as in ``step``: the outputs go to new arrays (the other envs' rows copied over).
        """
        keep = None if mask is None else ~mask
        old = self._renew_outputs() if fresh or self._locked else self.out
        if keep is None or not keep.any():
            self._call(self._no_action, self._all)
            self.started = True
        else:
            # Indexing by a mask copies; an output's kept rows go from its old array to its new one.
            saved = [(a, a[keep]) for a in self.env_state] + [(a, b[keep]) for a, b in zip(self.out, old)]
            self._call(self._no_action, mask)  # type: ignore[arg-type]  # not None: keep is
            for a, rows in saved:
                a[keep] = rows
        if fresh:
            self._lock_outputs()

    def step(self, actions: np.ndarray, reset_mask: np.ndarray | None = None, fresh: bool = False) -> None:
        """Advance every env by one control period; envs in ``reset_mask`` reset instead.

        ``actions`` float64 or float32 (n, action_dim). ``fresh``: the kernel writes this step's
        outputs (``StepOutput``: observation, reward, flags, info arrays) into new arrays, which become the
        attributes, so the previous step's stay valid for whoever holds them: the vector env hands
        them out without a copy; the observation and info arrays are read-only (``_lock_outputs``). Raises ValueError on a
        non-finite action (nothing is stepped; with ``fresh`` the outputs are the previous step's
        again), and RuntimeError before the first reset of every env (the envs raise gymnasium's
        ResetNeeded first: ``ubvms_gym.envs.station.require_reset``).
        """
        if not self.started:
            raise RuntimeError("call reset() before step(): no env of this simulation has started an episode")
        kept = self._renew_outputs() if fresh or self._locked else None
        if not self._call(actions, self._none if reset_mask is None else reset_mask):
            bad = np.flatnonzero(self.status)
            if kept is not None:
                self._use_outputs(kept)
                self._locked = not kept.obs.flags.writeable
            raise non_finite_error(actions, bad)
        if fresh:
            self._lock_outputs()

    #: How ``step(fresh=True)`` allocates its new arrays: None, ``np.empty`` of each one's shape and
    #: dtype; else a function of the old array (a test fills them with NaN instead, to show that
    #: the kernel writes every element).
    _allocate: Any = None

    def _renew_outputs(self) -> K.StepOutput:
        """Give the kernel new arrays for the outputs every step writes whole; returns the old ones."""
        old, alloc = self.out, self._allocate
        if alloc is None:
            new = {f: np.empty(shape, dtype) for f, shape, dtype in self._layout}
        else:
            new = {f: alloc(getattr(old, f)) for f in self._fresh_fields}
        self._use_outputs(old._replace(**new))
        self._locked = False
        return old

    def _use_outputs(self, out: K.StepOutput) -> None:
        """Make ``out`` the kernel's StepOutput and the attributes (``obs``, ``rew``, ...)."""
        self.out = out
        self.__dict__.update(out._asdict())
        self._args = (self._args[0], self._args[1], tuple(out))

    def _lock_outputs(self) -> None:
        """Make the fresh observation and info arrays read-only: whoever holds them (the vector env
        hands them out) cannot change them, so a later masked reset copies the kernel's rows, not a
        caller's (a caller's write into an observation came back after a masked reset). A later call
        renews them first. ``setflags`` costs about 0.1 us an array, half of ``flags.writeable``."""
        for f in self._handed_fields:
            getattr(self, f).setflags(write=False)
        self._locked = True

    def disturbance_events(self, i: int = 0) -> tuple[float | None, float | None]:
        """Onset and offset (s) of env i's first step or impulse disturbance that exists this episode
        (``p`` draw), or None."""
        for k in range(self.codes.shape[0]):
            if self.codes[k, 2] in (STEP, IMPULSE) and self.dactive[i, k]:
                start, dur = float(self.dval[i, k, 1]), float(self.dval[i, k, 2])
                return start, start + dur
        return None, None

    def true_plant(self, i: int = 0) -> PlantParams:
        """The (possibly perturbed) plant of env i this episode."""
        return PlantParams(**dict(zip(PlantParams.__dataclass_fields__, self.plant[i].tolist())))
