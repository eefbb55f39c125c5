"""A non-causal oracle: the cheapest open-loop flipper-force sequence found for one seeded episode.

Every disturbance process of the env is exogenous: drawn from the sub-env's seeded stream the same
way whatever the actions (``tests/test_oracle.py`` checks that two different action sequences see
the same disturbance, and that replaying a controller's actions gives its return to the last bit). So an episode ``(scenario, seed)`` is a deterministic function of the
action sequence, and its cost (minus the return) can be minimised over the sequence itself, with
the whole future of the disturbance and the true plant known: information no causal controller
has. The cost found bounds from above the least cost any controller (causal or not) can reach on
that episode, and ``best classical cost / oracle cost`` bounds from below the largest relative
score there is to win (``headroom.py`` reports it per scenario).

Method. Under ``thrust_model="fal"`` a flipper's thrust is the paper's static map of its angle
``sigma = A sin(Phi + phi) + theta``; with the amplitude at zero it is a function of the bias
alone, every force in the box |F_i| <= F_max reachable (null-space forces included). So the
oracle's variables are the four bias actions in [-1, 1] (amplitude and frequency at zero), held for
``block`` control periods: ``K = ceil(T / block)`` knots, ``4 K`` variables. L-BFGS-B (scipy)
minimises the episode's cost from a controller's own actions (their block means); the gradient is
a forward difference through the vector env, ``4 K + 1`` copies of the episode in one batch, so
the oracle runs the env's one physics and nothing else. Non-convex: the optimum is local to the
start (``starts`` adds starts, and the best result is kept; never worse than the best start).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass
from scipy.optimize import minimize

import ubvms_gym  # noqa: F401  (registers the env ids)
from ubvms_gym.eval.rollout import run
from ubvms_gym.sim import DEFAULT_MAX_EPISODE_STEPS, TaskConfig
from ubvms_gym.validation import DATACLASS_CONFIG, Integer

ENV_ID = "UBVMS-Station-v0"
#: The env interface the oracle replays episodes with (its variables are ``fal`` flipper biases).
INTERFACE = {"action_mode": "flipper", "thrust_model": "fal"}
#: Action components of flipper i's bias in the 16-dim flipper action (amplitude, frequency, phase, bias).
BIAS = np.array([3, 7, 11, 15])
#: The other 12 components: -1 puts amplitude and frequency at zero, 0 the phase (unused under ``fal``).
REST = np.array([-1.0, -1.0, 0.0])


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class OracleSettings:
    """The optimisation's knobs.

    Attributes:
        block: control periods each knot is held, in [1, 20] (4: 0.2 s at the default 0.05 s).
        maxiter: L-BFGS-B iterations, in [1, 10000].
        eps: forward-difference step on a bias action (1 = F_max's bias), in (0, 0.1].
    """

    block: Integer = Field(default=4, ge=1, le=20)
    maxiter: Integer = Field(default=200, ge=1, le=10000)
    eps: float = Field(default=1e-5, gt=0.0, le=0.1)


@dataclasses.dataclass(frozen=True)
class OracleResult:
    """One episode's oracle.

    Attributes:
        cost: the cheapest cost found (minus the return), never above ``min(start_costs)``.
        actions: (T, 16) the flipper actions that reach it, replayable on the seeded episode.
        start_costs: cost of each start's own actions, in the order given.
        start_block_costs: cost of each start's block means (where its optimisation began).
        evaluations: gradient evaluations (each a batch of ``4 K + 1`` episodes).
        iterations: L-BFGS-B iterations of the best start's optimisation (0 if no start improved).
        converged: whether that optimisation met scipy's tolerance before ``maxiter``.
    """

    cost: float
    actions: np.ndarray
    start_costs: list[float]
    start_block_costs: list[float]
    evaluations: int
    iterations: int = 0
    converged: bool = False


class EpisodeReplay:
    """The seeded episode ``(scenario, seed)`` as a batch of ``n`` copies of a vector env.

    ``costs(actions)`` plays ``n`` action sequences (n, T, 16) from the same reset and returns
    each one's cost (n,), minus the return up to the episode's end (a terminated copy's reward
    already prices the steps it misses; nothing after its end counts).
    """

    def __init__(self, scenario: str | None, seed: int, n: int, env_kwargs: dict[str, Any] | None = None) -> None:
        kwargs = dict(env_kwargs or {})
        if any(kwargs.get(k, v) != v for k, v in INTERFACE.items()):
            raise ValueError("the oracle optimises flipper biases: it needs thrust_model='fal', action_mode='flipper'")
        self.env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                scenario=scenario, threads=True, **kwargs)  # fmt: skip
        self.seed, self.n = int(seed), n
        self.horizon = int(cast(Any, self.env.unwrapped).max_episode_steps)  # the native vector env's

    def costs(self, actions: np.ndarray) -> np.ndarray:
        if actions.shape != (self.n, self.horizon, 16):
            raise ValueError(f"actions must have shape {(self.n, self.horizon, 16)}, got {actions.shape}")
        self.env.reset(seed=[self.seed] * self.n)  # type: ignore[arg-type]  # the vector env takes a list
        ret, alive = np.zeros(self.n), np.ones(self.n, dtype=bool)
        for k in range(self.horizon):
            _, r, term, trunc, _ = self.env.step(actions[:, k])
            ret += np.where(alive, r, 0.0)
            alive &= ~(term | trunc)
        return -ret

    def close(self) -> None:
        self.env.close()


def knots_to_actions(biases: np.ndarray, block: int, horizon: int) -> np.ndarray:
    """(n, K, 4) bias actions held ``block`` periods each -> (n, horizon, 16) flipper actions."""
    n = biases.shape[0]
    held = np.repeat(biases, block, axis=1)[:, :horizon]
    out = np.empty((n, horizon, 16))
    out.reshape(n, horizon, 4, 4)[..., :3] = REST
    out[..., BIAS] = held
    return out


def block_means(actions: np.ndarray, block: int) -> np.ndarray:
    """(T, 16) flipper actions -> (K, 4) their bias actions' mean over each block."""
    bias = np.asarray(actions, dtype=float)[:, BIAS]
    k = math.ceil(len(bias) / block)
    return np.stack([bias[i * block : (i + 1) * block].mean(axis=0) for i in range(k)])


def controller_actions(
    name: str, scenario: str | None, seed: int, env_kwargs: dict[str, Any] | None = None
) -> np.ndarray:
    """(T, 16) the flipper actions of baseline ``name`` on the seeded episode, T the episode's horizon.

    An episode that ended early (terminated) is padded with zero-force actions: they never act
    on its own cost, and as an oracle start they are as good as any."""
    import baselines  # here, not at import: baselines imports nothing of the oracle

    tr = run(lambda v: baselines.make(name, v), scenario, [seed], env_kwargs=env_kwargs, entrant=name, record=())
    actions = np.asarray(tr[0].action, dtype=float)
    # The vector env's own rule for its episode length (ubvms_gym.envs.vector), without building one.
    horizon = TaskConfig.build(scenario=scenario, **(env_kwargs or {})).horizon_steps(DEFAULT_MAX_EPISODE_STEPS)
    pad = knots_to_actions(np.zeros((1, horizon - len(actions), 4)), 1, horizon - len(actions))[0]
    return np.concatenate([actions, pad])


def optimise(
    scenario: str | None,
    seed: int,
    starts: Sequence[np.ndarray],
    settings: OracleSettings | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> OracleResult:
    """The oracle of episode ``(scenario, seed)``: L-BFGS-B over block-held biases from each of
    ``starts`` ((T, 16) flipper action sequences, e.g. ``controller_actions``); the best result.
    """
    s = settings or OracleSettings()
    if not starts:
        raise ValueError("optimise needs at least one start (a (T, 16) action sequence)")
    probe = EpisodeReplay(scenario, seed, len(starts), env_kwargs)
    try:
        horizon = probe.horizon
        for i, a in enumerate(starts):
            if np.shape(a) != (horizon, 16):
                raise ValueError(f"start {i} has shape {np.shape(a)}; the episode needs ({horizon}, 16)")
        start_costs = probe.costs(np.stack([np.asarray(a, dtype=float) for a in starts]))
    finally:
        probe.close()
    k = math.ceil(horizon / s.block)
    replay = EpisodeReplay(scenario, seed, 4 * k + 1, env_kwargs)
    steps = np.arange(4 * k)
    count = [0]

    def cost_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        batch = np.repeat(x.reshape(1, k, 4), 4 * k + 1, axis=0)
        # Copy 1 + j moves variable j by +eps, kept inside the box (the bound's side steps back).
        step = np.where(x + s.eps <= 1.0, s.eps, -s.eps)
        batch[1 + steps, steps // 4, steps % 4] += step
        c = replay.costs(knots_to_actions(batch, s.block, horizon))
        count[0] += 1
        return float(c[0]), (c[1:] - c[0]) / step

    best_cost, best_actions, block_costs, best_res = float(np.min(start_costs)), None, [], None
    try:
        for a in starts:
            x0 = np.clip(block_means(a, s.block), -1.0, 1.0).ravel()
            block_costs.append(cost_and_gradient(x0)[0])
            res = minimize(cost_and_gradient, x0, jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * x0.size,
                           options={"maxiter": s.maxiter})  # fmt: skip
            if res.fun < best_cost:
                best_cost, best_res = float(res.fun), res
                best_actions = knots_to_actions(res.x.reshape(1, k, 4), s.block, horizon)[0]
    finally:
        replay.close()
    if best_actions is None:
        best_actions = np.asarray(starts[int(np.argmin(start_costs))], dtype=float)
    nit, ok = (int(best_res.nit), bool(best_res.success)) if best_res is not None else (0, False)
    return OracleResult(best_cost, best_actions, [float(c) for c in start_costs], block_costs, count[0], nit, ok)


__all__ = [
    "INTERFACE",
    "EpisodeReplay",
    "OracleResult",
    "OracleSettings",
    "block_means",
    "controller_actions",
    "knots_to_actions",
    "optimise",
]
