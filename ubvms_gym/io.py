"""Atomic writes of one file (a temporary file, then ``os.replace``) and of a whole result set.

A reader (or a crash) never sees a half-written result file. ``result_set`` builds a folder of
results in a staging folder beside it and swaps it in with one rename, so the visible folder is
always one complete run's set: never a mix of two runs, never a stale file of an earlier run.
"""

from __future__ import annotations

import ctypes
import fnmatch
import json
import math
import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Test hook: a process with this variable set to a point's name (a file name, ``SWAP``, or a
#: checkpoint's ``"<part>:<n>"``) kills itself with SIGKILL right there (``kill_point``), to test
#: crash consistency.
KILL_AFTER_ENV = "UBVMS_GYM_TEST_KILL_AFTER"
SWAP = ":swap"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def kill_point(name: str) -> None:
    """SIGKILL this process if the test hook ``KILL_AFTER_ENV`` names this point."""
    if os.environ.get(KILL_AFTER_ENV) == name:
        os.kill(os.getpid(), signal.SIGKILL)


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    return atomic_save(path, lambda tmp: Path(tmp).write_bytes(data.encode() if isinstance(data, str) else data))


def atomic_save(path: str | Path, save: Callable[[str], object]) -> Path:
    """Call ``save(tmp_path)`` and move the result onto ``path`` atomically (e.g. ``fig.savefig``).

    The temporary file is ``.NAME.XXXX.SUFFIX`` in the same folder: writers that choose the
    format by the suffix (matplotlib, imageio-ffmpeg) see the final suffix.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        save(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes the file private; give it the usual mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    kill_point(path.name)
    return path


def strict_json(data: Any, **kwargs: Any) -> str:
    """``json.dumps`` of ``data`` as strict JSON: every non-finite float becomes ``null``."""

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    return json.dumps(clean(data), allow_nan=False, **kwargs)


# ----------------------------------------------------------------------------------------------
# Result sets


def _owned(name: str, owned: Sequence[str]) -> bool:
    """A file of the set, or a temporary file a killed write of one left (``.NAME.XXXX``, a probe)."""
    if name.startswith(".write-probe-"):
        return True
    return any(fnmatch.fnmatchcase(name, pattern) or fnmatch.fnmatchcase(name, f".{pattern}.*") for pattern in owned)


def _clean_leftovers(out: Path) -> None:
    """Remove staging folders beside ``out`` left by killed runs (their process is gone)."""
    for p in out.parent.glob(f".{out.name}.new-*"):
        pid = p.name[len(out.name) + 6 :].split("-")[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except PermissionError:
            pass  # another user's live process


def check_result_folder(out: str | Path, owned: Sequence[str]) -> Path:
    """Check that a result set can replace ``out``, writing nothing there; returns ``out``.

    ``out`` must be a folder or not exist yet (its parent is created), writable, and hold only
    files a writer of this set makes (``owned``: glob patterns of file names). A folder with any
    other entry is refused: a new set replaces the whole folder and would delete it. Raises
    ``ValueError`` naming the folder and the reason.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: is a file, not a folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if not _owned(p.name, owned))
        if foreign:
            raise ValueError(
                f"{out}: holds {foreign}, which this command does not write; a new result set replaces the "
                "whole folder, so choose an empty or new folder, or move them"
            )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        for folder in (out.parent, out) if out.is_dir() else (out.parent,):
            os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".write-probe-"))
    except (FileExistsError, NotADirectoryError):
        raise ValueError(f"{out}: not writable (a parent is a file, not a folder)") from None
    except OSError as exc:
        raise ValueError(f"{out}: not writable ({exc.strerror or exc})") from None
    return out


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic rename (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if not hasattr(libc, "renameat2"):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if libc.renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: the filesystem cannot exchange
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_tree(folder: Path) -> None:
    for p in folder.iterdir():
        if p.is_file():
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _swap_in(stage: Path, out: Path) -> None:
    """Make ``stage`` the folder ``out``; the old set ends up at ``stage`` (removed by the caller)."""
    if not out.exists():
        os.rename(stage, out)
    elif not _exchange(stage, out):  # two renames: a crash between them leaves no ``out``, both sets kept
        old = stage.with_name(stage.name + "-old")
        os.rename(out, old)
        os.rename(stage, out)
        os.rename(old, stage)


@contextmanager
def result_set(out: str | Path, owned: Sequence[str]) -> Iterator[Path]:
    """Yield a staging folder beside ``out``; on success it replaces ``out`` in one rename.

    Write every file of the set into the yielded folder. If the block raises (a full disk, a
    failed plot), the staging folder is removed and ``out`` keeps its previous set untouched.
    ``out`` is checked first (``check_result_folder``) and again just before the swap.
    """
    out = check_result_folder(out, owned)
    if out.is_symlink():  # swap the folder it points to; the link stays
        out = out.resolve()
    _clean_leftovers(out)
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.new-{os.getpid()}-"))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        _fsync_tree(stage)
        check_result_folder(out, owned)
        _swap_in(stage, out)
        kill_point(SWAP)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
