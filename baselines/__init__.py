"""Classical baselines for ``UBVMS-Station-v0``: the paper's DOBC-ANTSMC and its comparisons.

``baselines.make(name, env, **gains)`` returns a controller with Stable-Baselines3's
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``,
so it runs through the same evaluation code as a trained policy::

    env = gym.make("UBVMS-Station-v0", scenario="paper_s1")
    ctrl = baselines.make("dobc_antsmc", env)
    obs, _ = env.reset(seed=0)
    action, _ = ctrl.predict(obs)

Controllers (``available()``):

| name | what | paper |
|---|---|---|
| ``dobc_antsmc`` | finite-time observer (eq. 7) + arctangent NTSMC (eq. 10-11) | the proposed method |
| ``antsmc`` | the same law without observer (``d_hat = d_hat' = 0``) | figures 3, 6 |
| ``dobc_ntsmc`` | observer + conventional NTSMC (Feng, Yu, Man 2002) | figures 4, 7 |
| ``pid`` | earth-frame PID with anti-windup (dynamic-positioning standard) | not in the paper |
| ``zero`` | all-zero wrench | not in the paper |
| ``dobc_antsmc_bl`` | ``dobc_antsmc`` with ``sat(s / phi)``, ``phi`` tuned on the train suite | not in the paper |
| ``lqr`` | LQR with integral action on the nominal model linearised at the target | not in the paper |
| ``mpc`` | constrained linear MPC on the flipper forces (OSQP), integral action | not in the paper |
| ``dobc_mpc`` | the same MPC with the paper's observer's ``d_hat``, ``d_hat'`` over the horizon | not in the paper |
| ``dobc_mpc_ripple`` | ``dobc_mpc`` with flipper phases that cancel the 2f ripple in the body wrench (flapping) | not in the paper |
| ``dobc_mpc_sst`` | ``dobc_mpc`` regulating to the constrained steady state against ``d_hat`` (``baselines.steady_target``) | not in the paper |
| ``dobc_arm_ff`` | ``dobc_antsmc`` plus the nominal arm's computed reaction (intervention task only) | not in the paper |

``env`` is a ``gym.make`` env, the native vector env, ``SB3VecEnv`` (or a wrapper of it), a
``TaskConfig`` or None (default task); only its task, action mode, thrust model, control period and
flipper geometry are read. ``dobc_arm_ff`` runs on the intervention task only (``Entry.stages``,
``available(task)``); the others on every task.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from baselines.arm_ff import ArmFeedforwardController, ArmFFGains
from baselines.controllers import (
    LAW_ANTSMC,
    LAW_NTSMC,
    Controller,
    NoGains,
    PIDController,
    PIDGains,
    SlidingModeController,
    SMCGains,
    SmoothedSMCGains,
    ZeroController,
    resolve_config,
)
from baselines.lqr import LQRController, LQRGains
from baselines.mpc import DOBCMPCGains, MPCController, MPCGains, SteadyTargetMPCGains
from baselines.ripple import RippleGains, RippleMPCController
from ubvms_gym import SIM_SOURCES, _cache_guard
from ubvms_gym.sim.params import THRUST_MODELS
from ubvms_gym.tasks import STAGE_SETS, get_task

# The baselines' numba functions call the sim's: an edit there must recompile them too (numba's
# cache tracks only each function's own file). Before any of them compiles (they compile lazily).
_cache_guard.refresh(Path(__file__).resolve().parent, [Path(__file__).resolve().parent, *SIM_SOURCES])


@dataclass(frozen=True)
class Entry:
    """One controller of the registry: how to build it, its gains, and how tables and plots show it."""

    build: Callable[..., Controller]  # (config, gains) -> Controller
    gains: type[Any]  # a gains class: ``from_kwargs`` builds it from the keywords
    label: str
    colour: str
    description: str
    stages: tuple[str, ...] = STAGE_SETS  # the kernel stage sets (a task's ``Task.stages``) it runs on
    #: The thrust models under which it is a controller of its own; under another it acts as another
    #: entrant exactly, and a leaderboard track of that model skips it (its row would repeat that one's).
    thrust_models: tuple[str, ...] = THRUST_MODELS


#: The one table of controllers: ``available``, ``describe``, ``make`` and the reproduction's
#: labels and colours all derive from it.
REGISTRY: dict[str, Entry] = {
    "dobc_antsmc": Entry(
        partial(SlidingModeController, law=LAW_ANTSMC, observer=True),
        SMCGains,
        "DOBC-ANTSMC",
        "tab:red",
        "finite-time disturbance observer + arctangent NTSMC (the paper's DOBC)",
    ),
    "antsmc": Entry(
        partial(SlidingModeController, law=LAW_ANTSMC, observer=False),
        SMCGains,
        "ANTSMC (no observer)",
        "tab:blue",
        "arctangent NTSMC without observer (d_hat = 0)",
    ),
    "dobc_ntsmc": Entry(
        partial(SlidingModeController, law=LAW_NTSMC, observer=True),
        SMCGains,
        "DOBC-NTSMC",
        "tab:purple",
        "finite-time disturbance observer + conventional NTSMC",
    ),
    "pid": Entry(PIDController, PIDGains, "PID", "tab:green", "earth-frame PID with back-calculation anti-windup"),
    "zero": Entry(ZeroController, NoGains, "zero wrench", "tab:gray", "all-zero wrench"),
    "dobc_antsmc_bl": Entry(
        partial(SlidingModeController, law=LAW_ANTSMC, observer=True),
        SmoothedSMCGains,
        "DOBC-ANTSMC (boundary layer)",
        "darkorange",
        "the paper's DOBC with sign(s) smoothed to sat(s / phi), phi tuned on the train suite (tune_boundary_layer)",
    ),
    "lqr": Entry(LQRController, LQRGains, "LQR", "tab:olive", "LQR with integral action, nominal model at the target"),
    "mpc": Entry(
        partial(MPCController, observer=False),
        MPCGains,
        "MPC",
        "tab:cyan",
        "constrained linear MPC on the flipper forces (OSQP), integral action",
    ),
    "dobc_mpc": Entry(
        partial(MPCController, observer=True),
        DOBCMPCGains,
        "DOBC-MPC",
        "tab:brown",
        "constrained MPC with the paper's observer's estimate as a known disturbance",
    ),
    "dobc_mpc_ripple": Entry(
        RippleMPCController,
        RippleGains,
        "DOBC-MPC (ripple-cancelling gait)",
        "tab:orange",
        "dobc_mpc's wrench with flipper phases chosen so the 2f thrust ripples cancel in the body wrench (flapping)",
        thrust_models=("flapping",),  # under fal (no ripple) its actions are dobc_mpc's, bit for bit
    ),
    "dobc_mpc_sst": Entry(
        partial(MPCController, observer=True),
        SteadyTargetMPCGains,
        "DOBC-MPC (steady-state target)",
        "darkgoldenrod",
        "dobc_mpc regulating to the constrained steady state of the nominal plant against d_hat",
    ),
    "dobc_arm_ff": Entry(
        ArmFeedforwardController,
        ArmFFGains,
        "DOBC-ANTSMC + arm feedforward",
        "tab:pink",
        "the paper's DOBC plus the nominal arm's inverse dynamics from the observed joints (intervention task)",
        ("intervention",),
    ),
}


def available(task: str | None = None, thrust_model: str | None = None) -> list[str]:
    """Names accepted by ``make``; with ``task`` (a name in ``ubvms_gym.tasks.TASKS``), those that
    run on it (on its kernel stage set); ValueError naming the valid tasks for another name. With
    ``thrust_model``, only those that are controllers of their own under it (``Entry.thrust_models``)."""
    stages = None if task is None else get_task(task).stages
    if thrust_model is not None and thrust_model not in THRUST_MODELS:
        raise ValueError(f"unknown thrust_model {thrust_model!r}; valid: {list(THRUST_MODELS)}")
    return [
        k
        for k, v in REGISTRY.items()
        if (stages is None or stages in v.stages) and (thrust_model is None or thrust_model in v.thrust_models)
    ]


def describe() -> dict[str, str]:
    """Controller name -> one-line description."""
    return {k: v.description for k, v in REGISTRY.items()}


def make(name: str, env: Any = None, /, **gains: Any) -> Controller:
    """Build controller ``name`` for ``env``; ``gains`` override the defaults (see ``SMCGains``,
    ``PIDGains``). Unknown names or gains raise ValueError listing the valid ones."""
    if not isinstance(name, str) or name not in REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid: {available()}")
    entry = REGISTRY[name]
    ctrl = entry.build(resolve_config(env), entry.gains.from_kwargs(name, **gains))
    ctrl.name = name
    return ctrl


__all__ = [
    "REGISTRY",
    "ArmFFGains",
    "ArmFeedforwardController",
    "Controller",
    "DOBCMPCGains",
    "Entry",
    "LQRController",
    "LQRGains",
    "MPCController",
    "MPCGains",
    "PIDController",
    "PIDGains",
    "RippleGains",
    "RippleMPCController",
    "SMCGains",
    "SlidingModeController",
    "SmoothedSMCGains",
    "SteadyTargetMPCGains",
    "ZeroController",
    "available",
    "describe",
    "make",
    "resolve_config",
]
