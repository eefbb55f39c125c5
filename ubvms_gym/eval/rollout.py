"""One runner for every ``predict``-style entrant: entrant x scenario x seeds through the vector env.

A trajectory is a dict of arrays for one episode of T steps:
    ``t`` (T+1,) s; ``pose`` (T+1, 3) true eta; ``target`` (3,); ``pose_error`` (T+1, 3) true
    earth-frame error (m, m, rad); ``disturbance`` (T+1, 3) true kinematic d; ``obs`` (T+1, 15);
    ``wrench`` (T, 3) step-mean body wrench (N, N, N m); ``flipper_forces`` (T, 4) N; ``action``
    (T, action_dim); ``reward`` (T,); ``d_hat`` (T, 3) if the entrant exposes an estimate;
    scalars ``dt``, ``terminated``, ``diverged``, ``onset``/``offset`` (s, of the first step or
    impulse disturbance, None without one), ``entrant``, ``scenario``, ``seed``.
Sub-env i is seeded with ``seeds[i]``, so a batch gives exactly the single-env episodes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from ubvms_gym.envs.vector import UBVMSStationVectorEnv


class Policy(Protocol):
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def run(
    make_policy: Callable[[UBVMSStationVectorEnv], Policy],
    scenario: str,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    entrant: str = "",
) -> list[dict[str, Any]]:
    """Roll out ``make_policy(venv)`` on ``scenario`` for each seed in one batch; one trajectory per seed.

    Deterministic for fixed seeds: the env streams are seeded per sub-env and the policy is asked
    for deterministic actions.
    """
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    venv = UBVMSStationVectorEnv(num_envs=n, scenario=scenario, threads=False, **(env_kwargs or {}))
    policy = make_policy(venv)
    obs, info = venv.reset(seed=seeds)
    sim = venv.sim
    horizon = venv.max_episode_steps
    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "pose", "pose_error", "disturbance", "t")}
    steps: dict[str, list[np.ndarray]] = {k: [] for k in ("wrench", "flipper_forces", "action", "reward", "d_hat")}

    def snapshot(obs: np.ndarray, info: dict[str, Any]) -> None:
        rec["obs"].append(obs)
        rec["pose"].append(sim.state[:, :3].copy())
        rec["pose_error"].append(info["pose_error"])
        rec["disturbance"].append(info["disturbance"])
        rec["t"].append(info["time"])

    snapshot(obs, info)
    target = sim.target.copy()
    events = [sim.disturbance_events(i) for i in range(n)]
    length = np.full(n, horizon)
    terminated = np.zeros(n, dtype=bool)
    diverged = np.zeros(n, dtype=bool)
    active = np.ones(n, dtype=bool)
    episode_start = np.ones(n, dtype=bool)
    state = None
    for k in range(horizon):
        action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start = np.zeros(n, dtype=bool)
        d_hat = getattr(policy, "d_hat", None)
        obs, rew, term, trunc, info = venv.step(action)
        snapshot(obs, info)
        steps["wrench"].append(info["wrench"])
        steps["flipper_forces"].append(info["flipper_forces"])
        steps["action"].append(np.asarray(action, dtype=np.float64).reshape(n, -1).copy())
        steps["reward"].append(rew)
        if d_hat is not None:
            steps["d_hat"].append(np.array(d_hat, dtype=np.float64).reshape(n, 3))
        done = (term | trunc) & active
        length[done] = k + 1
        terminated[done] = term[done]
        diverged[done] = info["diverged"][done]
        active &= ~done
        if not active.any():
            break
    arrays = {key: np.stack(v, axis=1) for key, v in rec.items()}
    step_arrays = {key: np.stack(v, axis=1) for key, v in steps.items() if v}
    out = []
    for i in range(n):
        T = int(length[i])
        traj: dict[str, Any] = {key: a[i, : T + 1] for key, a in arrays.items()}
        traj.update({key: a[i, :T] for key, a in step_arrays.items()})
        traj.update(
            target=target[i],
            dt=venv.config.control_period,
            terminated=bool(terminated[i]),
            diverged=bool(diverged[i]),
            onset=events[i][0],
            offset=events[i][1],
            entrant=entrant,
            scenario=scenario,
            seed=seeds[i],
        )
        out.append(traj)
    return out


__all__ = ["Policy", "run"]
