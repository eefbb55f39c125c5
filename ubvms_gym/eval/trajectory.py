"""One recorded episode: the ``Trajectory`` every rollout returns and every metric and plot reads.

An episode of T control steps has T + 1 samples (the reset and the end of each step) and T steps.
Sample k is taken at ``t[k] = k dt``; step k runs from ``t[k]`` to ``t[k + 1]``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(eq=False)
class Trajectory:
    """One episode of a ``UBVMS-Station-v0``, ``-Track-v0`` or ``-Intervention-v0`` env, true quantities from the env's ``info``.

    Samples, (T + 1, ...), row k at time ``t[k]`` (row 0 is the reset):
        t: (T+1,) s since the reset.
        pose: (T+1, 3) true pose eta = (x, y, psi), earth frame (m, m, rad; psi unwrapped).
        pose_error: (T+1, 3) true error target - eta, earth frame (m, m, rad; psi wrapped).
        disturbance: (T+1, 3) true kinematic disturbance d, earth frame (m/s, m/s, rad/s).
        obs: (T+1, obs_dim) observations as the policy saw them (15 columns on the station task; 24
            on the intervention task, whose columns 15-20 are the joints q1-q3 (rad) and their rates).
        system_com: (T+1, 2) intervention task: ``info["system_com"]``, the centre of mass of vehicle,
            arm and held payload, earth frame (m); None on the other tasks.

    Steps, (T, ...), row k for the step from ``t[k]`` to ``t[k + 1]``:
        wrench: (T, 3) step-mean body wrench (N, N, N m).
        flipper_forces: (T, 4) step-mean flipper thrusts (N), order FR, FL, RL, RR.
        action: (T, action_dim) the actions sent to the env.
        reward: (T,) the env's rewards.
        flipper_power: (T, 4) step-mean flapping power of each flipper (W), order FR, FL, RL, RR;
            None in a trajectory recorded before it existed.
        flipper_params: (T, 16) the gait applied over step k, ``info["flipper_params"]``: (A rad,
            f Hz, phi rad, theta rad) of flipper i at ``4 i + (0, 1, 2, 3)``, order FR, FL, RL, RR
            (in wrench mode those the thrust inversion chose). None in a trajectory recorded or
            saved before the field existed.
        arm_wrench: (T, 3) intervention task: ``info["arm_wrench"]``, the arm's step-mean wrench on the
            vehicle relative to the nominal model, ``w = M0 (nu' - nu0')``, body frame (N, N, N m);
            None on the other tasks.
        policy_data: name -> (T, ...) attributes of the policy read after each ``predict`` (e.g.
            ``d_hat`` (T, 3), the observer's earth-frame estimate of d from the observation at
            ``t[k]``; ``tau_command`` (T, 3) the commanded body wrench before saturation, N).

    Scalars:
        target: (3,) the target pose at the reset, earth frame (m, m, rad); on the track task the
            reference's pose at t = 0, and the moving target at sample k is ``pose[k] + pose_error[k]``.
        dt: control period (s).
        terminated: the episode ended by termination (diverged or left the position bound).
        diverged: the state became non-finite or exceeded the velocity bound.
        onset, offset: start and end (s) of the first step or impulse disturbance as drawn this
            episode; None without one.
        grasp: intervention task: the time (s) the payload is grasped this episode (the step
            boundary at or after its reach's end); None without a payload or on the other tasks.
        entrant, scenario, seed: what ran, where (scenario name, ``"default"`` without one) and
            the reset seed.

    Read fields as attributes. ``traj["t"]`` (the dict of the first layout) still works with a
    DeprecationWarning; ``traj["d_hat"]`` looks in ``policy_data``.
    """

    t: np.ndarray
    pose: np.ndarray
    target: np.ndarray
    pose_error: np.ndarray
    disturbance: np.ndarray
    obs: np.ndarray
    wrench: np.ndarray
    flipper_forces: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    dt: float
    terminated: bool = False
    diverged: bool = False
    onset: float | None = None
    offset: float | None = None
    entrant: str = ""
    scenario: str = ""
    seed: int | None = None
    policy_data: dict[str, np.ndarray] = field(default_factory=dict)
    flipper_power: np.ndarray | None = None
    flipper_params: np.ndarray | None = None
    arm_wrench: np.ndarray | None = None
    system_com: np.ndarray | None = None
    grasp: float | None = None

    @property
    def steps(self) -> int:
        """Number of control steps T."""
        return len(self.reward)

    @property
    def d_hat(self) -> np.ndarray | None:
        """``policy_data["d_hat"]`` (T, 3), m/s, m/s, rad/s, earth frame; None if the policy has no estimate."""
        return self.policy_data.get("d_hat")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Trajectory:
        """A trajectory from the dict of the first layout (keys as the fields; extra keys go to ``policy_data``)."""
        fields = dataclasses.fields(cls)
        names = {f.name for f in fields}
        required = [
            f.name for f in fields if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        missing = [n for n in required if n not in data]
        if missing:
            raise ValueError(f"trajectory dict is missing key(s) {missing}")
        kwargs = {k: v for k, v in data.items() if k in names and k != "policy_data"}
        extra = {k: np.asarray(v) for k, v in data.items() if k not in names}
        return cls(**kwargs, policy_data={**dict(data.get("policy_data", {})), **extra})

    # --- the old dict interface, deprecated -------------------------------------------------

    def _fields(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "policy_data"}
        return {**out, **self.policy_data}

    @staticmethod
    def _warn() -> None:
        warnings.warn(
            "a Trajectory is no longer a dict: read traj.t, traj.pose_error, traj.d_hat, ... as attributes",
            DeprecationWarning,
            stacklevel=3,
        )

    def __getitem__(self, key: str) -> Any:
        self._warn()
        fields = self._fields()
        if key not in fields:
            raise KeyError(key)
        return fields[key]

    def __setitem__(self, key: str, value: Any) -> None:
        self._warn()
        if key in {f.name for f in dataclasses.fields(self)} and key != "policy_data":
            setattr(self, key, value)
        else:
            self.policy_data[key] = np.asarray(value)

    def __contains__(self, key: object) -> bool:
        self._warn()
        return key in self._fields()

    def get(self, key: str, default: Any = None) -> Any:
        """``traj[key]`` or ``default`` (deprecated dict interface)."""
        self._warn()
        return self._fields().get(key, default)

    def keys(self) -> list[str]:
        """The old dict's keys (deprecated dict interface)."""
        self._warn()
        return list(self._fields())

    def __iter__(self) -> Iterator[str]:
        self._warn()
        return iter(self._fields())


def as_trajectory(traj: Trajectory | Mapping[str, Any]) -> Trajectory:
    """``traj`` itself, or a ``Trajectory`` made from an old-style dict (with a DeprecationWarning)."""
    if isinstance(traj, Trajectory):
        return traj
    if isinstance(traj, Mapping):
        warnings.warn(
            "pass a ubvms_gym.eval.Trajectory; trajectory dicts are deprecated", DeprecationWarning, stacklevel=3
        )
        return Trajectory.from_dict(traj)
    raise TypeError(f"expected a Trajectory, got {type(traj).__name__}")


__all__ = ["Trajectory", "as_trajectory"]
