"""ubvms-gym: the paper's underwater biomimetic vehicle-manipulator system as a Gymnasium env.

``import ubvms_gym`` registers ``UBVMS-Station-v0``, ``UBVMS-Track-v0`` (trajectory tracking),
``UBVMS-Intervention-v0`` (station keeping while the arm reaches) and
one id per shipped scenario, ``UBVMS-Station-<scenario>-v0`` or ``UBVMS-Track-<scenario>-v0``
(``SCENARIO_ENV_IDS``), each with a native vector env through
``vector_entry_point``. The first step of each task loads its compiled kernel from numba's cache, or
compiles it once for this CPU, saying so on stderr (``python -m ubvms_gym.compile`` does it ahead).
"""

from ubvms_gym import _portable

_portable.apply()  # UBVMS_GYM_PORTABLE=1: before anything compiles with numba (docs/env.md)

from pathlib import Path  # noqa: E402

from ubvms_gym import _cache_guard  # noqa: E402

#: The folder of every numba function of the package (the kernel and the physics it inlines).
SIM_DIR = Path(__file__).resolve().parent / "sim"
#: The folders of their sources: numba caches each folder's functions in a cache folder of its own.
SIM_SOURCES = (SIM_DIR, SIM_DIR / "kernel")
for _folder in SIM_SOURCES:
    _cache_guard.refresh(_folder, SIM_SOURCES)  # numba's cache misses edits of a callee's file

from ubvms_gym import _compat  # noqa: E402
from ubvms_gym.envs.registration import ENV_ID, INTERVENTION_ENV_ID, TRACK_ENV_ID, register_envs, scenario_env_id  # noqa: E402

_compat.install()

__version__ = "0.1.0"

#: Shipped scenario name -> its registered env id, e.g. ``"paper_s1" -> "UBVMS-Station-paper_s1-v0"``.
SCENARIO_ENV_IDS: dict[str, str] = register_envs()

__all__ = ["ENV_ID", "INTERVENTION_ENV_ID", "SCENARIO_ENV_IDS", "TRACK_ENV_ID", "__version__", "scenario_env_id"]
