"""Clear numba's cached code of a folder when any source it is compiled from has changed.

numba keys a cached function by the content of its own file only: a cached function that calls a
function of another file keeps running the old compiled callee after that file changes (measured:
``a.f`` calling ``b.g``, with ``b.g`` edited from ``x + 1`` to ``x + 100``, still gave ``f(1) == 2``).
The kernel (``sim/kernel/``) inlines the physics of the files beside it in ``sim/``. ``refresh`` keeps a digest
of the sources beside the folder's numba cache and clears that cache when the digest changes, so
an edit anywhere recompiles everything that may depend on it (once, on the next first step).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

#: The digest file kept in a numba cache folder.
STAMP = "ubvms_gym_sources.sha256"


def sources_digest(folders: Sequence[Path]) -> str:
    """SHA-256 over the names and bytes of every ``*.py`` file in ``folders`` (not recursive)."""
    h = hashlib.sha256()
    for folder in folders:
        for path in sorted(Path(folder).glob("*.py")):
            h.update(f"{path.parent.name}/{path.name}\0".encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def cache_folder(folder: Path) -> Path | None:
    """The folder numba caches the functions of ``folder``'s modules in: its own choice of locator
    (``NUMBA_CACHE_DIR``, else ``__pycache__`` if writable, else a user-wide folder); None if none."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]  # numba < 0.60

    def probe() -> None:  # a stand-in function: the locators read only its file's path
        return None

    source = next(iter(sorted(Path(folder).glob("*.py"))), None)
    if source is None:
        return None
    for locator in impl._locator_classes:
        found = locator.from_function(probe, str(source))
        if found is not None:
            return Path(found.get_cache_path())
    return None


def refresh(folder: Path, sources: Sequence[Path]) -> bool:
    """Clear the numba cache of ``folder``'s modules if ``sources`` changed since it was filled;
    return whether it was cleared. numba's internals are private: if they move, nothing is done."""
    try:
        cache = cache_folder(folder)
    except (ImportError, AttributeError, TypeError, OSError):
        return False
    if cache is None:
        return False
    digest = sources_digest(sources)
    stamp = cache / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        stale = list(cache.glob("*.nb[ic]"))
        for path in stale:
            path.unlink(missing_ok=True)
        cache.mkdir(parents=True, exist_ok=True)
        tmp = cache / f".{STAMP}.{os.getpid()}"
        tmp.write_text(digest)
        tmp.replace(stamp)
    except OSError:  # a read-only cache: numba will not write to it either
        return False
    return bool(stale)
