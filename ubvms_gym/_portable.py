"""``UBVMS_GYM_PORTABLE=1``: compile the kernel for a generic x86-64 CPU, bit-identical across machines.

numba compiles for the host CPU by default, so the last bits of a rollout follow its vector width
and FMA (docs/env.md, "Numerical contract"). A generic build (``NUMBA_CPU_NAME=generic``, no CPU
features: SSE2, no FMA) is the same machine code on every x86-64 CPU. numba reads its CPU settings
when it makes its code generator (at the first compile or cache load), so ``ubvms_gym/__init__.py``
calls ``apply()`` before it imports anything that uses numba. numba keys each cached build by its
CPU name and features, so the generic build and the host build share a cache without clashing.
"""

from __future__ import annotations

import os
import sys

#: The environment variable that turns the mode on (value ``1``).
PORTABLE_VAR = "UBVMS_GYM_PORTABLE"


def apply() -> bool:
    """Point numba at a generic CPU if ``UBVMS_GYM_PORTABLE=1``; return whether the mode is on.

    Raises RuntimeError, changing nothing, if numba has already made its code generator for
    another CPU (it would keep compiling for that one).
    """
    if os.environ.get(PORTABLE_VAR, "") != "1":
        return False
    numba_loaded = "numba" in sys.modules  # imported before ubvms_gym: its config has the old values
    if numba_loaded:
        from numba.core import config, registry

        made = "_toplevel_target_context" in registry.cpu_target.__dict__
        if made and (config.CPU_NAME != "generic" or config.CPU_FEATURES != ""):
            raise RuntimeError(
                f"{PORTABLE_VAR}=1 came too late: numba already compiles for this CPU; "
                "import ubvms_gym before anything compiles with numba, or set NUMBA_CPU_NAME=generic"
            )
    os.environ["NUMBA_CPU_NAME"] = "generic"
    os.environ["NUMBA_CPU_FEATURES"] = ""
    if numba_loaded:
        config.reload_config()
    return True
