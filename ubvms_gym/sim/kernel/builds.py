"""The builds: per task and thrust model, serial (the single env's) and prange, compiled on first
use and announced while they compile; the vector env's choice between the two (``AdaptiveStepBatch``).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import get_num_threads, njit, prange
from numba.core import config as numba_config
from numba.core import event as numba_event
from numba.np.ufunc import parallel as numba_parallel

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.layout import (
    C_MODE,
    C_MODEL,
    C_NSUB,
    INTERVENTION,
    MAX_SLICES,
    MIN_CHUNK,
    STATION,
    TRACK,
    EnvParams,
    EnvState,
    StepOutput,
)
from ubvms_gym.sim.kernel.step import check_actions, step_rows
from ubvms_gym.sim.params import FAL, THRUST_MODELS
from ubvms_gym.tasks.base import STAGE_SETS

# ----------------------------------------------------------------------------------------------
# The builds: per task and thrust model, serial (the single env's) and prange; the vector env's
# choice between the two.


class Build(NamedTuple):
    """What a compiled build is specialised for: the stage set (``STATION``, ``TRACK``, ``INTERVENTION``),
    the thrust model (``params.FAL``, ``params.FLAPPING``) and ``sqrt_alpha`` (1: fal with alpha = 0.5, which takes a
    square root instead of a power). One build per combination, compiled on its first call, so a
    station env compiles neither the arm nor the reference paths."""

    stages: int
    model: int
    sqrt_alpha: int


def build_of(params: tuple) -> Build:
    """The build for the stage set and thrust model ``params`` (``EnvParams`` fields, as a tuple) describe."""
    ep = EnvParams._make(params)
    stages = INTERVENTION if ep.acodes[0] >= 0 else TRACK if ep.rcodes[0] >= 0 else STATION
    model = int(ep.cfg[C_MODEL])
    return Build(stages, model, int(model == FAL and ep.fp[1] == 0.5))


@inner_njit
def _check_build(ep, stages, model, sqrt_alpha):
    """Refuse params of another stage set or thrust model than the build's (``build_of`` picks right)."""
    fits = (ep.acodes[0] >= 0) == (stages == INTERVENTION) and (ep.rcodes[0] >= 0) == (stages == TRACK)
    fits = fits and int(ep.cfg[C_MODEL]) == model and (model == FAL and ep.fp[1] == 0.5) == (sqrt_alpha == 1)
    if not fits:
        raise ValueError("the kernel build does not match the task's params (use kernel.build_of)")


def _serial(stages: int, model: int, sqrt_alpha: int) -> Callable[..., bool]:
    """The serial build for one ``Build`` (numba caches it apart per build: the closure's values
    are part of its cache key)."""

    def step_batch_serial_build(actions, reset_mask, state, params, out):
        es, ep = EnvState(*state), EnvParams(*params)
        _check_build(ep, stages, model, sqrt_alpha)
        n = es.state.shape[0]
        return step_rows(0, n, True, actions, reset_mask, es, ep, StepOutput(*out), stages, model, sqrt_alpha)

    return njit(cache=True, nogil=True)(step_batch_serial_build)


def _prange(stages: int, model: int, sqrt_alpha: int) -> Callable[..., bool]:
    """The threaded build for one ``Build``: numba ``prange`` over slices of the batch (numba's
    threading layer, OpenMP by default), bit for bit the serial build's results."""

    def step_batch_prange_build(actions, reset_mask, state, params, out):
        es, ep, so = EnvState(*state), EnvParams(*params), StepOutput(*out)
        _check_build(ep, stages, model, sqrt_alpha)
        n = es.state.shape[0]
        if not check_actions(0, n, actions, reset_mask, so.status):
            return False
        # A few slices per thread, not one task per env: each task's call costs some atomic refcounts.
        nslice = max(1, min(n // MIN_CHUNK, MAX_SLICES))
        for k in prange(nslice):
            lo, hi = n * k // nslice, n * (k + 1) // nslice
            step_rows(lo, hi, False, actions, reset_mask, es, ep, so, stages, model, sqrt_alpha)
        return True

    return njit(cache=True, parallel=True)(step_batch_prange_build)


_BUILDS: dict[tuple[Build, bool], Callable[..., bool]] = {}
#: Each build's dispatcher -> its key, for the compile notice.
_KEYS: dict[int, tuple[Build, bool]] = {}


def compiled_build(build: Build, threaded: bool = False) -> Callable[..., bool]:
    """The numba dispatcher of one build (serial, or ``threaded``: prange), made on first use."""
    key = (Build(*build), threaded)
    if key not in _BUILDS:
        _BUILDS[key] = (_prange if threaded else _serial)(*key[0])
        _KEYS[id(_BUILDS[key])] = key
    return _BUILDS[key]


#: Seconds a build's first compile takes on the reference machine (2 cores, empty cache; the
#: single-env rows of ``benchmarks/cold_start.py``, docs/performance.md): the notice's estimate.
COMPILE_SECONDS = (8, 16, 16)


class _CompileNotice(numba_event.Listener):
    """Say on stderr, once per build and process, that numba compiles it now, and for how long.

    numba fires ``numba:compile`` only on a cache miss, so a build loaded from the cache says nothing.
    ``UBVMS_GYM_QUIET=1`` silences it.
    """

    def __init__(self) -> None:
        self.said: set[tuple[Build, bool]] = set()

    def on_start(self, event: numba_event.Event) -> None:
        key = _KEYS.get(id(event.data["dispatcher"]))
        if key is None or key in self.said or os.environ.get("UBVMS_GYM_QUIET", "") == "1":
            return
        self.said.add(key)
        build, threaded = key
        what = f"{STAGE_SETS[build.stages]}, {THRUST_MODELS[build.model]}{', threaded' if threaded else ''}"
        sys.stderr.write(
            f"ubvms_gym: compiling the simulation kernel for this CPU ({what}), once: ~{COMPILE_SECONDS[build.stages]} s\n"
        )
        sys.stderr.flush()

    def on_end(self, event: numba_event.Event) -> None:
        pass


numba_event.register("numba:compile", _CompileNotice())


class StepBuilds:
    """Step (or reset) every env in one compiled call, in the build its params call for
    (``build_of``): the serial builds, or the ``threaded`` (prange) ones.

    Called as ``step(actions, reset_mask, state, params, out)``: ``actions`` float64 or float32
    (n, action_dim) (each value read as float64), ``reset_mask`` bool (n,); ``state``, ``params``,
    ``out`` the fields of ``EnvState``, ``EnvParams``, ``StepOutput`` as plain tuples. A non-finite
    action flags its env in ``out.status`` and nothing is stepped: then it returns False, else True
    (the caller needs no pass over ``status``). The single env uses the serial one with n = 1.
    """

    def __init__(self, threaded: bool) -> None:
        self.threaded = threaded
        # The last params and their build: a vector env calls with the same params tuple every step,
        # and finding the build costs 1.2 us (a tenth of a one-env step). Held, so ``is`` is safe.
        self._last: tuple[tuple, Callable[..., bool]] | None = None

    def __call__(self, actions: np.ndarray, reset_mask: np.ndarray, state: tuple, params: tuple, out: tuple) -> bool:
        last = self._last
        if last is None or last[0] is not params:
            last = self._last = (params, compiled_build(build_of(params), self.threaded))
        return last[1](actions, reset_mask, state, params, out)


#: The serial builds (the single env's; the vector env's for small batches).
step_batch_serial = StepBuilds(threaded=False)
#: The threaded builds: bit for bit the serial results.
step_batch_prange = StepBuilds(threaded=True)


class _Tuner:
    """Which of two builds is faster for one kind of batch, kept up to date by occasional probes.

    A probe runs the other build for ``BURST`` consecutive calls and judges it by the last ones
    (OpenMP threads are quick only once awake) against the current build's recent calls; a probe
    call more than twice as slow ends the probe at once.
    """

    FIRST_PROBE = 8  # calls before the other build is tried (again, after a switch)
    MAX_INTERVAL = 1024  # calls between probes of a build that keeps losing
    BURST = 4  # calls per probe
    KEEP = 5  # recent timings per build

    def __init__(self) -> None:
        self.current = 0
        self.calls = 0
        self.interval = self.FIRST_PROBE
        self.probing = 0  # calls left in the running probe
        self.times: tuple[list[float], list[float]] = ([], [])

    def pick(self) -> int:
        if self.probing == 0:
            self.calls += 1
            if self.calls >= self.interval:
                self.calls = 0
                self.probing = self.BURST
        return 1 - self.current if self.probing else self.current

    def record(self, which: int, seconds: float) -> None:
        times = self.times[which]
        times.append(seconds)
        del times[: -self.KEEP]
        if which == self.current or self.probing == 0:
            return
        mine, other = self.times[self.current], self.times[which]
        self.probing -= 1
        if mine and seconds > 2.0 * statistics.median(mine):
            self.probing = 0  # hopeless (spinning threads on a busy machine): end the probe now
        if self.probing:
            return
        if not mine or statistics.median(other[-2:]) < 0.95 * statistics.median(mine):
            self.current = which
            self.interval = self.FIRST_PROBE
        else:
            self.interval = min(2 * self.interval, self.MAX_INTERVAL)


class AdaptiveStepBatch:
    """The vector env's step for large batches: ``step_batch_prange`` or ``step_batch_serial``,
    whichever has lately been faster for this kind of batch here (the same results, bit for bit).

    On an idle machine the threaded build is about 1.9x faster with 2 cores. When the cores are also
    busy with other work (a trainer in another process, say), OpenMP's threads, which spin while
    they wait, make it several times slower than serial, so then the serial build runs. The other
    build is timed now and then (a burst of 4 calls 8 calls after a switch, backing off to every
    1024 calls while it keeps losing), so the choice follows the machine at a cost of about 1%.
    A forked child never uses ``prange`` if its parent did (GNU OpenMP does not survive a fork).
    """

    def __init__(self, serial: Callable[..., bool], threaded: Callable[..., bool]) -> None:
        self._builds = (serial, threaded)
        self._tuners: dict[tuple, _Tuner] = {}
        self._pid = os.getpid()
        self._threaded_used = False
        self._threaded_ok = True

    def __call__(self, actions: np.ndarray, reset_mask: np.ndarray, state: tuple, params: tuple, out: tuple) -> bool:
        """The arguments and the result of ``step_batch_serial``."""
        n = EnvState._make(state).state.shape[0]
        if os.getpid() != self._pid:
            self._pid = os.getpid()
            self._threaded_ok = not self._threaded_used
        if not self._threaded_ok or n < 2 * MIN_CHUNK or _thread_count() < 2:
            return self._builds[0](actions, reset_mask, state, params, out)
        task = EnvParams._make(params)
        # Batches whose steps cost differently keep their own timings (a track batch and a station
        # batch of one size, say); the key holds what the cost depends on most.
        cfg = task.cfg
        key = (n, cfg[C_NSUB], cfg[C_MODEL], cfg[C_MODE], task.codes.shape[0], task.acodes[0] >= 0, task.rcodes[0],
               task.look.shape[0])  # fmt: skip
        tuner = self._tuners.setdefault(key, _Tuner())
        which = tuner.pick()
        if which == 1 and not self._threaded_used:
            self._threaded_used = True  # the first call loads the build and starts OpenMP: not timed
            return self._builds[1](actions, reset_mask, state, params, out)
        t0 = time.perf_counter()
        ok = self._builds[which](actions, reset_mask, state, params, out)
        tuner.record(which, time.perf_counter() - t0)
        return ok


def _thread_count() -> int:
    """``numba.get_num_threads()`` once numba's threading layer is up (so ``numba.set_num_threads``
    applies), else ``NUMBA_NUM_THREADS``: asking earlier would load the OpenMP runtime for nothing."""
    if getattr(numba_parallel, "_is_initialized", True):
        return get_num_threads()
    return numba_config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set from the environment at import


#: The vector env's step for large batches (``threads=True``).
step_batch_parallel = AdaptiveStepBatch(step_batch_serial, step_batch_prange)
