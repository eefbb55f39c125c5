"""The package's old flat module paths, kept working with a DeprecationWarning; removed in 0.3.

In its first layout the package was one flat folder (``ubvms_gym.env``, ``ubvms_gym.render``, ...).
Those import paths are public (the README quoted them), so a meta-path finder maps each to its new
module: ``import ubvms_gym.render`` returns ``ubvms_gym.viz.render`` itself (one module object,
so ``isinstance`` and monkeypatching see the same thing) and warns once per path.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

#: Old module path -> new module path.
MOVED: dict[str, str] = {
    "ubvms_gym.core": "ubvms_gym.sim",
    "ubvms_gym.params": "ubvms_gym.sim.params",
    "ubvms_gym.physics": "ubvms_gym.sim.physics",
    "ubvms_gym.flippers": "ubvms_gym.sim.flippers",
    "ubvms_gym.disturbances": "ubvms_gym.sim.disturbances",
    "ubvms_gym.kernel": "ubvms_gym.sim.kernel",
    "ubvms_gym.scenarios": "ubvms_gym.sim.scenarios",
    "ubvms_gym.env": "ubvms_gym.envs.station",
    "ubvms_gym.vector_env": "ubvms_gym.envs.vector",
    "ubvms_gym.sb3": "ubvms_gym.envs.sb3",
    "ubvms_gym.runner": "ubvms_gym.eval.rollout",
    "ubvms_gym.metrics": "ubvms_gym.eval.metrics",
    "ubvms_gym.render": "ubvms_gym.viz.render",
    "ubvms_gym.plotting": "ubvms_gym.viz.plotting",
    # The NumPy statement of the step, renamed so that "reference" means the track's path alone.
    "ubvms_gym.sim.reference": "ubvms_gym.sim.numpy_step",
}


#: Names that moved from one module to another: (old module, name) -> new module. The old module's
#: ``__getattr__`` calls ``moved_name``.
MOVED_NAMES: dict[tuple[str, str], str] = {
    ("ubvms_gym.viz.video", "record_episode"): "ubvms_gym.eval.video",
    ("ubvms_gym.viz.render", "record_episode"): "ubvms_gym.eval.video",
    ("ubvms_gym.viz.render", "record_trajectory"): "ubvms_gym.eval.rollout",
}


def moved_name(module: str, name: str) -> object:
    """``name`` from its new module (``MOVED_NAMES``) with a DeprecationWarning; AttributeError for
    a name that never was ``module``'s."""
    new = MOVED_NAMES.get((module, name))
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(
        f"{module}.{name} moved to {new}; import it from there (the old name is removed in 0.3)",
        DeprecationWarning,
        stacklevel=3,
    )
    return getattr(importlib.import_module(new), name)


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths of ``MOVED`` and loads them as the new modules."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there", DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module: ModuleType) -> None:
        # The module is the new one, already executed; only its old name is bound, by the caller.
        pass


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())
