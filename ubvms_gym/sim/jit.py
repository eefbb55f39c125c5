"""``inner_njit``: numba's ``njit(cache=True)`` for the functions that compiled code calls.

numba compiles two wrappers for every function so that Python and C can call it: for the kernel's
dozens of inner functions they were 3.0 s of a 19.7 s cold start of the intervention env (measured
by skipping them). ``inner_njit`` compiles without them. A call from Python still works: it goes to
a twin compiled with the wrappers on its first use. The twin is cached under a name of its own,
since numba's cache index keys a function by its name and bytecode, not by these options: a
wrapper-less entry taken for the twin would crash the interpreter on the call.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

from numba import njit
from numba.core.registry import CPUDispatcher

#: The suffix of a twin's qualified name (and so of its cache files).
TWIN_SUFFIX = "__python_call"
_WRAPPERS_OFF = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


class InnerDispatcher(CPUDispatcher):
    """A dispatcher compiled without the Python and C wrappers; a call from Python goes to its
    twin (``twin``), compiled with them on first use."""

    _twin: CPUDispatcher | None = None

    def twin(self) -> CPUDispatcher:
        """The Python-callable copy of this function (compiled, and cached, on first use)."""
        if self._twin is None:
            f = self.py_func
            copy = types.FunctionType(f.__code__, f.__globals__, f.__name__, f.__defaults__, f.__closure__)
            copy.__qualname__, copy.__module__, copy.__doc__ = f.__qualname__ + TWIN_SUFFIX, f.__module__, f.__doc__
            options = {k: v for k, v in self.targetoptions.items() if k not in _WRAPPERS_OFF and k != "nopython"}
            self._twin = njit(cache=True, **options)(copy)
        return self._twin  # type: ignore[no-any-return,return-value]  # njit(...)(f) is a CPUDispatcher

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.twin()(*args, **kwargs)


def inner_njit(fn: Callable | None = None, **options: Any) -> Any:
    """``@inner_njit`` or ``@inner_njit(**njit_options)``: ``njit(cache=True, **options)`` without
    the wrappers, for a function that compiled code calls (see the module's docstring)."""

    def wrap(f: Callable) -> CPUDispatcher:
        disp = InnerDispatcher(f, locals={}, targetoptions={"nopython": True, **_WRAPPERS_OFF, **options})
        disp.enable_caching()
        return disp

    return wrap(fn) if fn is not None else wrap
