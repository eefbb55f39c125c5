"""``UBVMS_GYM_PORTABLE=1``: compile the kernel for a fixed CPU level, not for this CPU.

numba compiles for the host CPU by default, so its code follows the CPU's vector width (docs/env.md,
"Numerical contract"). In this mode it compiles for the x86-64-v3 level (AVX2 and FMA: Intel since
2013, AMD since 2015) or, on a CPU without them, for a generic x86-64 CPU (SSE2), with Intel's SVML
vector math off; both give the bits of the generic build stored in ``tests/data/golden_rollouts.npz``
(tested). The generic build alone is about 3.7x slower than an AVX-512 host's on 4096 envs, x86-64-v3
about 1.4x. numba reads its CPU settings when it makes its code generator (at the first compile or
cache load), so ``ubvms_gym/__init__.py`` calls ``apply()`` before it imports anything that uses
numba. numba keys each cached build by CPU name and features, so this build and the host's share a
cache without clashing.
"""

from __future__ import annotations

import os
import platform
import sys

#: The environment variable that turns the mode on (value ``1``).
PORTABLE_VAR = "UBVMS_GYM_PORTABLE"


def target() -> str:
    """numba's CPU name in this mode: ``"x86-64-v3"`` on an x86-64 CPU with AVX2 and FMA, else ``"generic"``."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return "generic"
    import llvmlite.binding as ll

    try:
        have = ll.get_host_cpu_features()
    except RuntimeError:  # LLVM cannot tell on this platform
        return "generic"
    return "x86-64-v3" if have.get("avx2", False) and have.get("fma", False) else "generic"


def apply() -> bool:
    """Point numba at ``target()`` if ``UBVMS_GYM_PORTABLE=1``; return whether the mode is on.

    Raises RuntimeError, changing nothing, if numba has already made its code generator for
    another CPU (it would keep compiling for that one).
    """
    if os.environ.get(PORTABLE_VAR, "") != "1":
        return False
    name = target()
    numba_loaded = "numba" in sys.modules  # imported before ubvms_gym: its config has the old values
    if numba_loaded:
        from numba.core import config, registry

        made = "_toplevel_target_context" in registry.cpu_target.__dict__
        # numba's config sets its attributes from the environment at import (no stubs know them).
        if made and (config.CPU_NAME != name or config.CPU_FEATURES != ""):  # type: ignore[attr-defined]
            raise RuntimeError(
                f"{PORTABLE_VAR}=1 came too late: numba already compiles for this CPU; "
                f"import ubvms_gym before anything compiles with numba, or set NUMBA_CPU_NAME={name}"
            )
    os.environ.update({"NUMBA_CPU_NAME": name, "NUMBA_CPU_FEATURES": "", "NUMBA_DISABLE_INTEL_SVML": "1"})
    if numba_loaded:
        config.reload_config()
    return True
