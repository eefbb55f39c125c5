"""The one rollout: a policy on a ``UBVMS-Station-v0`` env (or the track or intervention task's), recorded as ``Trajectory``s.

``rollout(env, policy, seeds)`` steps either the native vector env (sub-env i reset with
``seeds[i]``, every seed in one batch) or a single env with any wrappers (one episode per seed, in
turn; ``on_step`` runs after the reset and after every step, e.g. to ``render()`` a video frame).
Sub-env i seeded with ``seeds[i]`` gives exactly the single-env episode of that seed when the
policy's action for a row depends on that row alone, computed the same way at any batch size (the
baselines: float64 NumPy per row; learned agents loaded by ``agents.load_policy``: NumPy per row,
``agents.forward``). It does not hold bit for bit for a batched torch network (an SB3 model's own
``predict``): torch picks its matmul kernels by batch size, so actions differ at float32 rounding
(about 1e-7) between batch sizes and episodes drift apart from there (returns by up to about 1e-3).
Run such a policy one seed per batch where rows must not depend on the batch. ``run``
builds the vector env for a scenario and rolls out; ``record_trajectory`` records one single-env episode.

A policy is SB3's ``PolicyPredictor`` (``predict(observation, state, episode_start,
deterministic) -> (action, state)``, asked for deterministic actions), a plain callable
``obs -> action``, or None (zero actions). Actions are cast to the action space's float32.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol, Union

import gymnasium as gym
import numpy as np

from ubvms_gym.envs.registration import task_env_id
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim.manipulation import H_HELD

if TYPE_CHECKING:
    from stable_baselines3.common.type_aliases import PolicyPredictor

#: ``on_step(k, obs, info)``: after the reset (k = 0) and after step k - 1 (k = 1..T); ``obs``
#: (n, 15) and the info arrays (n, ...) batched, n = 1 for a single env.
StepCallback = Callable[[int, np.ndarray, dict[str, Any]], None]
#: Policy attributes recorded per step by default (when the policy has them).
RECORD: tuple[str, ...] = ("d_hat",)
#: Info keys recorded per step into the ``Trajectory``'s step fields of the same names, (T, ...).
STEP_INFO = ("wrench", "flipper_forces", "flipper_power", "flipper_params")
#: The intervention task's info keys recorded into the ``Trajectory``: per step, per sample.
ARM_STEP_INFO, ARM_SAMPLE_INFO = ("arm_wrench",), ("system_com",)


class Policy(Protocol):
    """SB3's ``PolicyPredictor`` protocol, usable at runtime without SB3 installed."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


#: What ``rollout`` accepts as a policy: a ``predict`` policy (SB3's, this project's controllers and
#: agents, whose recurrent state is an array rather than SB3's tuple), a function, or None (zeros).
PolicyLike = Union[Policy, "PolicyPredictor", Callable[[np.ndarray], np.ndarray], None]


class _Batch:
    """A vector env, or a single env seen as a batch of one: batched obs, actions and info."""

    def __init__(self, env: gym.Env | gym.vector.VectorEnv) -> None:
        self.env = env
        self.vector = isinstance(env, gym.vector.VectorEnv)
        base: Any = env.unwrapped  # one of this package's envs: its Simulation and TaskConfig
        self.sim = base.sim
        self.config = base.config
        space: Any = env.single_action_space if isinstance(env, gym.vector.VectorEnv) else env.action_space
        self.adim = int(space.shape[0])
        self.n = int(env.num_envs) if isinstance(env, gym.vector.VectorEnv) else 1
        self.arm = self.sim.stages == "intervention"  # the kernel moves an arm: its info keys exist
        self.step_keys = (*STEP_INFO, *ARM_STEP_INFO) if self.arm else STEP_INFO
        if self.vector:
            self.horizon = int(base.max_episode_steps)
        else:
            spec_limit = env.spec.max_episode_steps if env.spec is not None else None
            self.horizon = int(spec_limit or self.config.horizon_steps(None))

    def _info(self, info: dict[str, Any]) -> dict[str, np.ndarray]:
        keys = ("pose_error", "disturbance", "time", "diverged", *self.step_keys)
        if self.arm:
            keys = (*keys, *ARM_SAMPLE_INFO)
        if self.vector:
            return {k: np.asarray(info[k]) for k in keys}
        return {k: np.asarray(info[k])[None] for k in keys}

    def reset(self, seeds: list[int | None]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        obs, info = self.env.reset(seed=seeds if self.vector else seeds[0])  # type: ignore[arg-type]  # a list for the vector envs
        return np.asarray(obs).reshape(self.n, -1), self._info(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        obs, rew, term, trunc, info = self.env.step(action if self.vector else action[0])
        n = self.n
        return (np.asarray(obs).reshape(n, -1), np.asarray(rew, dtype=np.float64).reshape(n),
                np.asarray(term, dtype=bool).reshape(n), np.asarray(trunc, dtype=bool).reshape(n), self._info(info))  # fmt: skip

    def act(self, policy: PolicyLike, obs: np.ndarray, state: Any, start: np.ndarray) -> tuple[np.ndarray, Any]:
        """The policy's action for the batch, (n, action_dim) float32, and its new state."""
        x = obs if self.vector else obs[0]
        if policy is None:
            action = np.zeros((self.n, self.adim))
        elif hasattr(policy, "predict"):
            action, state = policy.predict(x, state=state, episode_start=start, deterministic=True)
        else:
            action = policy(x)
        action = np.asarray(action, dtype=np.float32)
        if action.size != self.n * self.adim:
            want = (self.n, self.adim) if self.vector else (self.adim,)
            raise ValueError(f"the policy returned an action of shape {action.shape}; the env takes {want}")
        return action.reshape(self.n, self.adim), state


def _policy_name(policy: Any) -> str:
    if policy is None:
        return "zero"
    return str(getattr(policy, "name", "") or type(policy).__name__)


def _read(policy: Any, names: Sequence[str], n: int) -> dict[str, np.ndarray]:
    """The named attributes the policy has now, each as float64 (n, ...)."""
    out = {}
    for name in names:
        value = getattr(policy, name, None)
        if value is not None:
            out[name] = np.array(value, dtype=np.float64).reshape(n, -1)
    return out


def _episodes(
    b: _Batch,
    policy: PolicyLike,
    seeds: list[int | None],
    limit: int,
    record: Sequence[str],
    on_step: StepCallback | None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, np.ndarray], dict[str, Any]]:
    """Step the batch to its end; returns (samples (n, T+1, ...), steps (n, T, ...), policy data, ends)."""
    n, sim = b.n, b.sim
    obs, info = b.reset(seeds)
    sample_info = ("pose_error", "disturbance", *(ARM_SAMPLE_INFO if b.arm else ()))
    samples: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "pose", "t", *sample_info)}
    steps: dict[str, list[np.ndarray]] = {k: [] for k in (*b.step_keys, "action", "reward")}
    data: dict[str, list[np.ndarray]] = {}

    def sample(obs: np.ndarray, info: dict[str, np.ndarray]) -> None:
        for key, value in (("obs", obs), ("pose", sim.state[:, :3]), ("t", info["time"])):
            samples[key].append(np.array(value, dtype=np.float64))
        for key in sample_info:
            samples[key].append(np.array(info[key], dtype=np.float64))

    sample(obs, info)
    if on_step is not None:
        on_step(0, obs, info)
    ends = {
        "target": sim.target.copy(),
        "events": [sim.disturbance_events(i) for i in range(n)],
        "length": np.full(n, limit),
        "terminated": np.zeros(n, dtype=bool),
        "diverged": np.zeros(n, dtype=bool),
        "grasp": [None] * n,
    }
    active, start, state = np.ones(n, dtype=bool), np.ones(n, dtype=bool), None
    for k in range(limit):
        action, state = b.act(policy, obs, state, start)
        start = np.zeros(n, dtype=bool)
        for name, value in _read(policy, record, n).items():
            data.setdefault(name, []).append(value)
        obs, rew, term, trunc, info = b.step(action)
        sample(obs, info)
        if on_step is not None:
            on_step(k + 1, obs, info)
        for key in b.step_keys:
            steps[key].append(np.array(info[key], dtype=np.float64))
        if b.arm:  # the kernel grasps at the start of the step that first sees the pick-up time
            for i in np.flatnonzero(active & (sim.arm[:, H_HELD] != 0.0)):
                if ends["grasp"][i] is None:
                    ends["grasp"][i] = float(samples["t"][k][i])
        steps["action"].append(action.astype(np.float64))
        steps["reward"].append(rew.astype(np.float64))
        done = (term | trunc) & active
        ends["length"][done] = k + 1
        ends["terminated"][done] = term[done]
        ends["diverged"][done] = info["diverged"][done]
        active &= ~done
        if not active.any():
            break
    partial = [name for name, v in data.items() if len(v) != len(steps["reward"])]
    if partial:
        raise ValueError(f"policy attribute(s) {partial} were None at some steps only; record them at every step")
    stack = {key: np.stack(v, axis=1) for key, v in samples.items()}
    return (
        stack,
        {key: np.stack(v, axis=1) for key, v in steps.items()},
        {k: np.stack(v, 1) for k, v in data.items()},
        ends,
    )


def rollout(
    env: gym.Env | gym.vector.VectorEnv,
    policy: PolicyLike = None,
    seeds: Sequence[int | None] = (0,),
    *,
    max_steps: int | None = None,
    record: Sequence[str] = RECORD,
    on_step: StepCallback | None = None,
    entrant: str | None = None,
    scenario: str | None = None,
) -> list[Trajectory]:
    """Run ``policy`` on ``env`` once per seed and return one ``Trajectory`` per seed, in order.

    Args:
        env: the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``
            or ``UBVMSStationVectorEnv``; ``num_envs == len(seeds)``, one batch) or a single env
            with any wrappers (the episodes in turn).
        policy: a ``PolicyPredictor``, a callable ``obs -> action`` or None (zeros); it gets
            (n, 15) observations from a vector env, (15,) from a single env.
        seeds: reset seed per episode (None: unseeded, single env only).
        max_steps: step limit; None runs to termination or the env's time limit.
        record: policy attributes read after every ``predict`` into ``policy_data`` (those the
            policy has; each (n, ...) or, single env, (...,) or (1, ...)).
        on_step: ``on_step(k, obs, info)`` after the reset (k = 0) and after every step (batched
            arrays, see ``StepCallback``).
        entrant: name stored in the trajectories (default: the policy's ``name`` or class name).
        scenario: scenario name stored (default: the env's, ``"default"`` without one).
    """
    b = _Batch(env)
    seeds = list(seeds)
    if b.vector and len(seeds) != b.n:
        raise ValueError(f"seeds has {len(seeds)} entries for a vector env of {b.n} sub-envs")
    if not b.vector and len(seeds) > 1:
        return [t for s in seeds for t in rollout(env, policy, [s], max_steps=max_steps, record=record,
                                                  on_step=on_step, entrant=entrant, scenario=scenario)]  # fmt: skip
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps!r}")
    limit = int(max_steps) if max_steps is not None else b.horizon
    samples, steps, data, ends = _episodes(b, policy, seeds, limit, record, on_step)
    out = []
    for i in range(b.n):
        T = int(ends["length"][i])
        out.append(
            Trajectory(
                **{key: a[i, : T + 1] for key, a in samples.items()},
                **{key: a[i, :T] for key, a in steps.items()},
                target=ends["target"][i],
                dt=float(b.config.control_period),
                terminated=bool(ends["terminated"][i]),
                diverged=bool(ends["diverged"][i]),
                onset=ends["events"][i][0],
                offset=ends["events"][i][1],
                grasp=ends["grasp"][i],
                entrant=_policy_name(policy) if entrant is None else entrant,
                scenario=scenario if scenario is not None else (b.config.scenario or "default"),
                seed=None if (s := seeds[i]) is None else int(s),
                policy_data={key: a[i, :T] for key, a in data.items()},
            )
        )
    return out


def run(
    make_policy: Callable[[gym.vector.VectorEnv], PolicyLike],
    scenario: str | None,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    entrant: str = "",
    record: Sequence[str] = RECORD,
) -> list[Trajectory]:
    """Roll out ``make_policy(venv)`` on ``scenario`` (a station or a track scenario, in its task's
    env) for each seed in one batch; one trajectory per seed.

    Deterministic for fixed seeds: the env streams are seeded per sub-env and the policy is asked
    for deterministic actions. Batch-size independent only for row-independent policies (see the
    module docstring): a batched torch network's episodes change at float32 rounding with ``len(seeds)``.
    """
    seeds = [int(s) for s in seeds]
    venv = gym.make_vec(task_env_id(scenario), num_envs=len(seeds), vectorization_mode="vector_entry_point",
                        scenario=scenario, threads=False, **(env_kwargs or {}))  # fmt: skip
    try:
        return rollout(venv, make_policy(venv), seeds, record=record, entrant=entrant, scenario=scenario)
    finally:
        venv.close()


def record_trajectory(
    env: gym.Env,
    policy: PolicyLike = None,
    seed: int | None = 0,
    max_steps: int | None = None,
    entrant: str | None = None,
) -> Trajectory:
    """Run one episode of a single ``UBVMS-Station-v0`` env (any wrappers) and return its ``Trajectory``.

    ``policy`` as in ``rollout``; its ``d_hat`` (the observer's earth-frame estimate, (3,) or
    (1, 3)), if it has one, is recorded after each predict. ``entrant`` defaults to the policy's
    ``name`` or class name; the scenario is the env's (``"default"`` without one).
    """
    return rollout(env, policy, [seed], max_steps=max_steps, entrant=entrant)[0]


__all__ = ["RECORD", "Policy", "PolicyLike", "StepCallback", "record_trajectory", "rollout", "run"]
