"""A privileged causal diagnostic: ``dobc_mpc`` told the true current instead of estimating it.

Not an entrant (it is not in ``baselines.REGISTRY`` and no leaderboard scores it): it reads the
env's true kinematic disturbance from ``info["disturbance"]``, which no controller may see. It
answers one question the head-room oracle cannot: how much of the gap between the best classical
entrant and the oracle is *estimation* (the observer's lag and noise), which a learned policy might
win, and how much is *foresight* (knowing the disturbance's future), which no causal controller
has. Same MPC, same gains as ``dobc_mpc``, the same nominal plant; only ``d_hat`` (and, with
``rate=True``, ``d_hat'``) in its plan are replaced at every control step by

    d(t_k)                       the true disturbance at the observation's time (earth frame)
    (d(t_k) - d(t_{k-1})) / dt   its backward difference (0 at the reset), if ``rate``

rotated into the body frame as the observer's estimate is. The plan extrapolates the rate for at
most ``rate_horizon`` s, as ``dobc_mpc`` does. The plant mismatch of a scenario stays unknown to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import ubvms_gym  # noqa: F401  (registers the env ids)
from baselines.controllers import resolve_config
from baselines.mpc import DOBCMPCGains, MPCController
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim.physics import earth_to_body_cs

ENV_ID = "UBVMS-Station-v0"


class PrivilegedMPC(MPCController):
    """``dobc_mpc`` whose plan uses the true disturbance fed by ``feed`` (module docstring).

    ``feed(k, obs, info)`` is a rollout ``on_step`` callback; it must run before every ``predict``.
    """

    def __init__(self, env: Any, rate: bool = True, **gains: Any) -> None:
        super().__init__(resolve_config(env), DOBCMPCGains(**gains), observer=True)
        self.rate = bool(rate)
        self.name = "privileged_mpc" if rate else "privileged_mpc_norate"
        self._d: np.ndarray | None = None
        self._d_dot: np.ndarray | None = None

    def feed(self, k: int, obs: np.ndarray, info: dict[str, np.ndarray]) -> None:
        """Store the true disturbance (n, 3), earth frame, of the observation just made, and its rate."""
        d = np.array(info["disturbance"], dtype=np.float64).reshape(-1, 3)
        if k == 0 or self._d is None or self._d.shape != d.shape:
            self._d_dot = np.zeros_like(d)
        else:
            self._d_dot = (d - self._d) / self.dt
        self._d = d

    def _disturbance(self, obs: np.ndarray, start: np.ndarray, dh: np.ndarray, dd: np.ndarray) -> None:
        if self._d is None or self._d.shape[0] != obs.shape[0] or self._d_dot is None:
            raise RuntimeError("PrivilegedMPC.feed must run (as the rollout's on_step) before every predict")
        c, s = np.cos(obs[:, 2]), np.sin(obs[:, 2])
        for out, w in ((dh, self._d), (dd, self._d_dot if self.rate else np.zeros_like(self._d))):
            # J(psi)^T w, the rotation the observer's estimate takes in _prepare (physics' own, row-wise).
            out[:, 0], out[:, 1], out[:, 2] = earth_to_body_cs(c, s, w[:, 0], w[:, 1], w[:, 2])


def run_privileged(
    scenario: str, seeds: Sequence[int], rate: bool = True, env_kwargs: dict[str, Any] | None = None
) -> list[Trajectory]:
    """The privileged controller's episodes on ``scenario``, one per seed, in one vector env."""
    seeds = [int(s) for s in seeds]
    venv = gym.make_vec(ENV_ID, num_envs=len(seeds), vectorization_mode="vector_entry_point",
                        scenario=scenario, threads=False, **(env_kwargs or {}))  # fmt: skip
    try:
        ctrl = PrivilegedMPC(venv, rate=rate)
        return rollout(venv, ctrl, seeds, record=(), on_step=ctrl.feed, entrant=ctrl.name, scenario=scenario)
    finally:
        venv.close()


__all__ = ["PrivilegedMPC", "run_privileged"]
