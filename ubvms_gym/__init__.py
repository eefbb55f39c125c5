"""ubvms-gym: the seed's underwater biomimetic vehicle-manipulator system as a Gymnasium env.

``import ubvms_gym`` registers ``UBVMS-Station-v0`` (single env, plus a native vector env through
``vector_entry_point``). Importing loads the compiled kernel from numba's cache (compiling it on
the very first run after install).
"""

from gymnasium.envs.registration import register, registry

from ubvms_gym import _compat
from ubvms_gym.sim.task import DEFAULT_MAX_EPISODE_STEPS

_compat.install()

__version__ = "0.1.0"

ENV_ID = "UBVMS-Station-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="ubvms_gym.envs.station:UBVMSStationEnv",
        vector_entry_point="ubvms_gym.envs.vector:UBVMSStationVectorEnv",
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "__version__"]
