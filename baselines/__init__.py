"""Classical baselines for ``UBVMS-Station-v0``: the seed's DOBC-ANTSMC and its comparisons.

``baselines.make(name, env, **gains)`` returns a controller with Stable-Baselines3's
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``,
so it runs through the same evaluation code as a trained policy::

    env = gym.make("UBVMS-Station-v0", scenario="seed_s1")
    ctrl = baselines.make("dobc_antsmc", env)
    obs, _ = env.reset(seed=0)
    action, _ = ctrl.predict(obs)

Controllers (``available()``):

| name | what | seed |
|---|---|---|
| ``dobc_antsmc`` | finite-time observer (eq. 7) + arctangent NTSMC (eq. 10-11) | the proposed method |
| ``antsmc`` | the same law without observer (``d_hat = d_hat' = 0``) | figures 3, 6 |
| ``dobc_ntsmc`` | observer + conventional NTSMC (Feng, Yu, Man 2002) | figures 4, 7 |
| ``pid`` | earth-frame PID with anti-windup (dynamic-positioning standard) | not in the seed |
| ``zero`` | all-zero wrench | not in the seed |

``env`` is a ``gym.make`` env, the native vector env, ``SB3VecEnv`` (or a wrapper of it), a
``TaskConfig`` or None (default task); only its action mode, thrust model, control period and
flipper geometry are read.
"""

from __future__ import annotations

from typing import Any

from baselines.controllers import (
    LAW_ANTSMC,
    LAW_NTSMC,
    Controller,
    NoGains,
    PIDController,
    PIDGains,
    SlidingModeController,
    SMCGains,
    ZeroController,
    resolve_config,
)

#: name -> (gains class, one-line description).
_REGISTRY: dict[str, tuple[type, str]] = {
    "dobc_antsmc": (SMCGains, "finite-time disturbance observer + arctangent NTSMC (the seed's DOBC)"),
    "antsmc": (SMCGains, "arctangent NTSMC without observer (d_hat = 0)"),
    "dobc_ntsmc": (SMCGains, "finite-time disturbance observer + conventional NTSMC"),
    "pid": (PIDGains, "earth-frame PID with back-calculation anti-windup"),
    "zero": (NoGains, "all-zero wrench"),
}


def available() -> list[str]:
    """Names accepted by ``make``."""
    return list(_REGISTRY)


def describe() -> dict[str, str]:
    """Controller name -> one-line description."""
    return {k: v[1] for k, v in _REGISTRY.items()}


def make(name: str, env: Any = None, **gains: Any) -> Controller:
    """Build controller ``name`` for ``env``; ``gains`` override the defaults (see ``SMCGains``,
    ``PIDGains``). Unknown names or gains raise ValueError listing the valid ones."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid: {available()}")
    config = resolve_config(env)
    g = _REGISTRY[name][0].from_kwargs(name, **gains)
    if name == "dobc_antsmc":
        ctrl: Controller = SlidingModeController(config, g, LAW_ANTSMC, observer=True)
    elif name == "antsmc":
        ctrl = SlidingModeController(config, g, LAW_ANTSMC, observer=False)
    elif name == "dobc_ntsmc":
        ctrl = SlidingModeController(config, g, LAW_NTSMC, observer=True)
    elif name == "pid":
        ctrl = PIDController(config, g)
    else:
        ctrl = ZeroController(config, g)
    ctrl.name = name
    return ctrl


__all__ = [
    "Controller",
    "PIDController",
    "PIDGains",
    "SMCGains",
    "SlidingModeController",
    "ZeroController",
    "available",
    "describe",
    "make",
    "resolve_config",
]
