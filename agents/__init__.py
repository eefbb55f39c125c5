"""RL agents on UBVMS-Station-v0, UBVMS-Track-v0 and UBVMS-Intervention-v0: Stable-Baselines3 PPO
and SAC, and residual policies on a baseline.

``import agents`` registers ``UBVMS-StationResidual-v0`` (the station env's keywords plus ``expert``
and ``residual_scale``), ``UBVMS-TrackResidual-v0`` and ``UBVMS-InterventionResidual-v0`` (the same
on the track and intervention envs), so RL Zoo can train them with ``--gym-packages agents``.
``agents.load_policy(path)`` returns a ``predict``-style policy over raw env observations.
"""

from typing import TYPE_CHECKING

from gymnasium.envs.registration import register, registry

import ubvms_gym  # noqa: F401  (registers UBVMS-Station-v0)
from ubvms_gym.sim import DEFAULT_MAX_EPISODE_STEPS

RESIDUAL_ENV_ID = "UBVMS-StationResidual-v0"
TRACK_RESIDUAL_ENV_ID = "UBVMS-TrackResidual-v0"
INTERVENTION_RESIDUAL_ENV_ID = "UBVMS-InterventionResidual-v0"

for _id, _entry in (
    (RESIDUAL_ENV_ID, "ResidualStationEnv"),
    (TRACK_RESIDUAL_ENV_ID, "ResidualTrackEnv"),
    (INTERVENTION_RESIDUAL_ENV_ID, "ResidualInterventionEnv"),
):
    if _id not in registry:
        register(id=_id, entry_point=f"agents.residual:{_entry}", max_episode_steps=DEFAULT_MAX_EPISODE_STEPS)


if TYPE_CHECKING:  # what ``__getattr__`` hands out, for the type checker
    from agents.policy import find_models, load_policy


def __getattr__(name: str) -> object:
    # Lazy: ``agents.policy`` imports torch and SB3, and ``agents.cards`` (the leaderboard's naming
    # rule, card files) must stay importable without them.
    if name in ("find_models", "load_policy"):
        from agents import policy

        return getattr(policy, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


__all__ = ["INTERVENTION_RESIDUAL_ENV_ID", "RESIDUAL_ENV_ID", "TRACK_RESIDUAL_ENV_ID", "find_models", "load_policy"]
