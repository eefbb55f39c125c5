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

# Each residual id's vector entry point is Gymnasium's SyncVectorEnv of it (``agents.residual._sync_vector``):
# the residual composes its expert per env in Python, so there is no native batched residual env.
for _id, _entry, _vector in (
    (RESIDUAL_ENV_ID, "ResidualStationEnv", "station_residual_vector"),
    (TRACK_RESIDUAL_ENV_ID, "ResidualTrackEnv", "track_residual_vector"),
    (INTERVENTION_RESIDUAL_ENV_ID, "ResidualInterventionEnv", "intervention_residual_vector"),
):
    if _id not in registry:
        register(
            id=_id,
            entry_point=f"agents.residual:{_entry}",
            vector_entry_point=f"agents.residual:{_vector}",
            max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
        )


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
