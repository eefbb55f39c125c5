"""Atomic writes of one file (a temporary file, then ``os.replace``) and of a whole result set;
bounded reads of the YAML and JSON files the project reads; the guard of names that become paths.

A reader (or a crash) never sees a half-written result file. ``result_set`` builds a folder of
results in a staging folder beside it and swaps it in with one rename, so the visible folder is
always one complete run's set: never a mix of two runs, never a stale file of an earlier run.
"""

from __future__ import annotations

import ctypes
import errno
import fnmatch
import json
import math
import os
import re
import reprlib
import shutil
import signal
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from yaml.composer import Composer, ComposerError
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.nodes import CollectionNode, MappingNode, Node
from yaml.resolver import Resolver

try:  # libyaml parses; the composition (where the bounds are checked) is PyYAML's Python code
    from yaml.cyaml import CParser as _Parser

    _PARSERS: tuple[type, ...] = (_Parser,)
except ImportError:  # PyYAML without libyaml
    from yaml.parser import Parser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    _PARSERS = (Reader, Scanner, Parser)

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


#: The errors of a write that found no room, with what each means: a full disk, a file beyond the
#: process's file size limit (``ulimit -f``; Python ignores SIGXFSZ, so the write fails with EFBIG
#: instead of killing the process), a used-up quota.
NO_ROOM = {
    errno.ENOSPC: "the disk is full",
    errno.EFBIG: "beyond the file size limit, ulimit -f",
    errno.EDQUOT: "over the disk quota",
}


class WriteFailed(OSError):
    """A file the project writes could not be written: ``str()`` is ``PATH: write failed: reason``.

    Raised by ``atomic_save`` (and so ``atomic_write``) and ``writing``; the file (or result set) that
    was there before is left as it was. The commands exit 2 with this one line
    (``ubvms_gym.cli.exits_on_write_failure``)."""

    def __init__(self, path: str | Path, reason: str, code: int | None = None) -> None:
        super().__init__(code, reason, str(path))
        self.path, self.reason = Path(path), reason

    def __str__(self) -> str:
        return f"{self.path}: write failed: {self.reason}"


def write_reason(exc: OSError) -> str:
    """An OSError's text, and what it means if it is one of ``NO_ROOM``."""
    text = exc.strerror or str(exc)
    return f"{text} ({NO_ROOM[exc.errno]})" if exc.errno in NO_ROOM else text


def _torch_writer(exc: BaseException) -> bool:
    """Whether ``exc`` is torch's RuntimeError of a failed ``torch.save`` (its zip writer's short write:
    ``unexpected pos`` under a file size limit, ``file write failed`` on a full disk)."""
    return isinstance(exc, RuntimeError) and any(k in str(exc) for k in ("PytorchStreamWriter", "inline_container"))


def write_failure(path: str | Path, exc: BaseException, probe: str | Path | None = None) -> WriteFailed | None:
    """``exc``, raised while writing ``path``, as a ``WriteFailed`` naming ``path``; None if it is no
    failed write (neither an OSError nor torch's writer error).

    torch's error carries no errno: one more byte appended to ``probe`` (the partly written file,
    about to be removed) finds it (EFBIG, ENOSPC); if that byte is written, torch's own text is the reason.
    """
    if isinstance(exc, WriteFailed):
        return exc
    if isinstance(exc, OSError):
        return WriteFailed(path, write_reason(exc), exc.errno)
    if not _torch_writer(exc):
        return None
    if probe is not None:
        try:
            with open(probe, "ab") as f:
                f.write(b"\0")
                f.flush()
                os.fsync(f.fileno())
        except OSError as again:
            return WriteFailed(path, write_reason(again), again.errno)
    return WriteFailed(path, f"torch could not write it ({cut(str(exc).splitlines()[0], 200)})")


@contextmanager
def writing(path: str | Path, probe: str | Path | None = None) -> Iterator[None]:
    """Raise a write in the block that fails (``write_failure``: an OSError, torch's writer error) as
    ``WriteFailed`` naming ``path``; ``probe``: the file being written, for torch's error."""
    try:
        yield
    except (OSError, RuntimeError) as exc:
        failed = write_failure(path, exc, probe)
        if failed is None or failed is exc:
            raise
        raise failed from exc


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    return atomic_save(path, lambda tmp: Path(tmp).write_bytes(data.encode() if isinstance(data, str) else data))


def atomic_save(path: str | Path, save: Callable[[str], object]) -> Path:
    """Call ``save(tmp_path)`` and move the result onto ``path`` atomically (e.g. ``fig.savefig``).

    The temporary file is ``.NAME.XXXX.SUFFIX`` in the same folder: writers that choose the
    format by the suffix (matplotlib, imageio-ffmpeg) see the final suffix. A failed write (a full
    disk, a file size limit) raises ``WriteFailed`` naming ``path``, and ``path`` keeps what it held.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        with writing(path, tmp):  # a full disk: WriteFailed naming ``path``, which keeps what it held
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


def _not_regular(entry: Path) -> bool:
    """Whether an entry of a result folder is not what a writer of the set leaves under that name:
    a regular file (not a link), or for a write probe an empty folder."""
    try:
        mode = entry.lstat().st_mode
        if entry.name.startswith(".write-probe-"):
            return not stat.S_ISDIR(mode) or any(entry.iterdir())
    except OSError:  # gone meanwhile, or unreadable: not what a writer of the set left
        return True
    return not stat.S_ISREG(mode)


def _check_folder_name(out: Path) -> None:
    """ValueError if ``out`` names no folder of its own: ``''``, ``.``, ``..`` or the root (a set
    swapped in there would replace the current folder, a parent or the root)."""
    for path in (out, Path(os.path.realpath(out))) if out.is_symlink() else (out,):
        if path.name in ("", "..") or Path(os.path.abspath(path)).name == "":
            raise ValueError(
                f"{out}: names no folder of its own ('', '.', '..' or the root); give the result folder's own "
                "name, e.g. results"
            )


def check_result_folder(out: str | Path, owned: Sequence[str]) -> Path:
    """Check that a result set can replace ``out``, writing nothing there; returns ``out``.

    ``out`` must name a folder of its own (not ``''``, ``.``, ``..`` or the root), be a folder or
    not exist yet (its parent is created), be writable, and hold only regular files a writer of
    this set makes (``owned``: glob patterns of file names). A folder with any other entry, or with
    a folder, link or device under an output's name, is refused: a new set replaces the whole
    folder and would delete it. Raises ``ValueError`` naming the folder and the reason.
    """
    out = Path(out)
    _check_folder_name(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: is a file, not a folder")
    if out.is_dir():
        entries = list(out.iterdir())
        foreign = sorted(p.name for p in entries if not _owned(p.name, owned))
        if foreign:
            raise ValueError(
                f"{out}: holds {short(foreign)}, which this command does not write; a new result set replaces the "
                "whole folder, so choose an empty or new folder, or move them"
            )
        odd = sorted(p.name for p in entries if _not_regular(p))
        if odd:
            raise ValueError(
                f"{out}: holds {short(odd)} under the names of its outputs, but not as regular files (a folder, "
                "a link or a device); a new result set replaces the whole folder and would delete them: move them"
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
    except OSError as exc:
        failed = _in_set(exc, stage, out)
        if failed is exc:
            raise
        raise failed from exc
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _in_set(exc: OSError, stage: Path, out: Path) -> OSError:
    """A failed write of a result set (``WriteFailed``, or an OSError of ``NO_ROOM``) as a
    ``WriteFailed`` naming the file under ``out`` (not the staging folder) and saying ``out`` is
    kept; any other OSError as it is."""
    if not isinstance(exc, WriteFailed) and exc.errno not in NO_ROOM:
        return exc
    where = Path(exc.filename) if isinstance(exc, WriteFailed) else Path(exc.filename or stage)
    shown = out / where.relative_to(stage) if where.is_relative_to(stage) else where
    reason = exc.reason if isinstance(exc, WriteFailed) else write_reason(exc)
    return WriteFailed(shown, f"{reason}; {out} keeps its previous set", exc.errno)


# ----------------------------------------------------------------------------------------------
# Reading YAML and JSON, and the values shown in messages

#: Bounds of a file the project reads (configuration YAML; cards, checkpoint records and result
#: sets in JSON) and of its nesting (lists and mappings in one another); each error states its bound.
MAX_YAML_BYTES = 1_000_000
MAX_JSON_BYTES = 64_000_000
MAX_NESTING = 64
#: Longest value an error message shows; a longer one is cut, saying so.
MAX_SHOWN = 200

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 3, 60, 60, 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 8


def cut(text: str, limit: int) -> str:
    """``text`` if at most ``limit`` characters, else its first ``limit`` and a note saying so."""
    return text if len(text) <= limit else f"{text[:limit]}... (cut at {limit} characters)"


def a_or_an(word: str) -> str:
    """``word`` after its indefinite article, for messages: ``"a station"``, ``"an intervention"``."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def short(value: Any, limit: int = MAX_SHOWN) -> str:
    """``repr(value)`` for a message, at most ``limit`` characters: long strings and lists elided by
    ``reprlib`` (``[1, 2, ...]``), a still longer text ``cut``."""
    return cut(_REPR.repr(value), limit)


def _too_deep(data: Any, limit: int) -> bool:
    """Whether ``data`` nests lists and mappings more than ``limit`` deep (iterative: any depth)."""
    stack = [(data, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth >= limit:
                return True
            stack.extend((v, depth + 1) for v in (item.values() if isinstance(item, dict) else item))
    return False


#: The most nodes (scalars, lists, mappings) a YAML document may stand for once its aliases are
#: expanded: 400 bytes of nested aliases (a "billion laughs") stand for millions.
MAX_EXPANDED_NODES = 100_000


def _expanded(node: Node, depth: int, memo: dict[int, tuple[int, int]]) -> tuple[int, int]:
    """``(nodes, levels)`` that ``node``, at ``depth`` levels in, stands for with its aliases
    expanded (a shared node counted wherever it is used, measured once); ComposerError if that
    nests more than ``MAX_NESTING`` levels."""
    if not isinstance(node, CollectionNode):
        return 1, 0
    if id(node) not in memo:
        if depth >= MAX_NESTING:
            raise ComposerError(None, None, f"aliases nest it more than {MAX_NESTING} levels deep", node.start_mark)
        children = [n for pair in node.value for n in pair] if isinstance(node, MappingNode) else node.value
        parts = [_expanded(child, depth + 1, memo) for child in children]
        memo[id(node)] = (1 + sum(n for n, _ in parts), 1 + max((h for _, h in parts), default=0))
    if depth + memo[id(node)][1] > MAX_NESTING:
        raise ComposerError(None, None, f"aliases nest it more than {MAX_NESTING} levels deep", node.start_mark)
    return memo[id(node)]


class SafeYAMLLoader(Composer, *_PARSERS, SafeConstructor, Resolver):  # type: ignore[misc]
    """PyYAML's safe loader (libyaml's parser when present) that also refuses duplicate keys (YAML
    forbids them; PyYAML keeps the last), lists and mappings nested more than ``MAX_NESTING`` deep
    (PyYAML's composer recurses, libyaml's crashes the process), and aliases (``*a``) that expand
    the document to more than ``MAX_EXPANDED_NODES`` nodes or ``MAX_NESTING`` levels."""

    def __init__(self, stream: str | bytes) -> None:
        # The parser bases are chosen at import (libyaml's or PyYAML's): each is initialised as the
        # loaders PyYAML defines do it.
        _PARSERS[0].__init__(self, stream)  # type: ignore[misc]
        for base in _PARSERS[1:]:
            base.__init__(self)  # type: ignore[misc]
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self._depth = 0
        self._aliases = 0

    def compose_document(self) -> Any:
        node = super().compose_document()
        if self._aliases and node is not None:
            size = _expanded(node, 0, {})[0]
            if size > MAX_EXPANDED_NODES:
                raise ComposerError(
                    None, None, f"aliases expand it to {size} nodes, more than {MAX_EXPANDED_NODES}", node.start_mark
                )
        return node

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        self._aliases += isinstance(event, AliasEvent)
        if not isinstance(event, CollectionStartEvent):
            return super().compose_node(parent, index)
        if self._depth >= MAX_NESTING:
            raise ComposerError(
                None, None, f"nested too deeply to parse (more than {MAX_NESTING} levels)", event.start_mark
            )
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # ``<<: *base``: its keys are the base's, which the mapping's own override
                key = self.construct_object(key_node, deep=True)
                try:
                    again = key in first
                except TypeError:
                    continue  # an unhashable key: SafeConstructor names it
                if again:
                    raise ConstructorError(
                        None, None, f"duplicate key {short(key)} (first on line {first[key]})", key_node.start_mark
                    )
                first[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


#: What a path that is not a regular file is, for messages (``stat``'s file types).
_KINDS = (
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def open_regular(path: str | Path) -> BinaryIO:
    """``path`` opened for binary reading if it is a regular file (or a link to one); else ValueError
    ``PATH: cannot read: reason``. A named pipe, a device or a socket is refused without blocking (it
    is opened non-blocking, then ``fstat``ed: no race with a swap), a folder as ``Is a directory``."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise ValueError(f"{path}: cannot read: {os.strerror(errno.EISDIR)}")
        if not stat.S_ISREG(mode):
            kind = next((text for test, text in _KINDS if test(mode)), "a special file")
            raise ValueError(f"{path}: cannot read: {kind}, not a regular file")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _read_bytes(path: Path, limit: int, what: str) -> bytes:
    f = open_regular(path)
    try:
        with f:
            raw = f.read(limit + 1)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise ValueError(f"{path}: larger than {limit} bytes, the bound of {what}")
    return raw


#: The most bytes the members of a zip archive the project reads (a torch ``.pt``: policy weights, a
#: checkpoint's ``policy.pt``) may inflate to: the shipped weights are at most 0.5 MB, a checkpoint of
#: SAC with three 1024-wide layers about 100 MB. ``torch.save`` stores members uncompressed; a
#: member compressed by DEFLATE inflates up to about 1000 times (1.9 MB to 5.7 GB).
MAX_ARCHIVE_BYTES = 256 * 2**20


def check_archive(f: BinaryIO, where: str, limit: int | None = None, members: Sequence[str] = ()) -> None:
    """ValueError naming ``where`` if the zip archive in ``f`` says its members (those whose name ends
    in one of ``members``; all if empty) inflate to more than ``limit`` bytes (default
    ``MAX_ARCHIVE_BYTES``); read from its central directory, nothing inflated (a reader inflates a
    member to at most its recorded size). A file that is no zip archive passes (its reader names
    it); ``f`` is left at its start."""
    import zipfile

    limit = MAX_ARCHIVE_BYTES if limit is None else limit

    try:
        with zipfile.ZipFile(f) as z:
            infos = [i for i in z.infolist() if not members or i.filename.endswith(tuple(members))]
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        infos = []
    finally:
        f.seek(0)
    total = sum(i.file_size for i in infos)
    if total > limit:
        raise ValueError(
            f"{where}: its zip members inflate to {total} bytes, more than {limit} (the bound of a file this "
            "project reads); not a file it wrote"
        )


def _yaml_error(exc: yaml.YAMLError) -> str:
    """PyYAML's error as one line, at most about 500 characters (a tag or a key can be long)."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None)
    if mark is None or problem is None:
        return cut(str(exc), 500)
    context = getattr(exc, "context", None)
    return (
        f"{cut(f'{context}: {problem}' if context else problem, 500)} (line {mark.line + 1}, column {mark.column + 1})"
    )


def read_yaml(path: str | Path) -> Any:
    """The YAML document in ``path`` (UTF-8), parsed by ``SafeYAMLLoader``; ValueError naming the
    file, the line and the bound if it cannot be read, is larger than ``MAX_YAML_BYTES``, is not
    UTF-8 text or not valid YAML, has a duplicate key, or nests more than ``MAX_NESTING`` levels or
    stands for more than ``MAX_EXPANDED_NODES`` nodes once its aliases are expanded."""
    path = Path(path)
    raw = _read_bytes(path, MAX_YAML_BYTES, "a YAML file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text: byte {exc.object[exc.start]:#04x} at offset {exc.start}") from None
    try:
        return yaml.load(text, Loader=SafeYAMLLoader)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {_yaml_error(exc)}") from None
    except RecursionError:  # unreachable within MAX_NESTING; kept for a lowered recursion limit
        raise ValueError(f"{path}: not valid YAML: nested too deeply to parse") from None


class _PlainDumper(yaml.SafeDumper):
    """PyYAML's safe dumper without anchors: each value is written where it is used."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(data: Any) -> str:
    """``data`` as YAML, a value used twice written twice (PyYAML's safe dumper writes an anchor and
    an alias for a shared dict or list), so a reader of the file sees each value where it is used."""
    return yaml.dump(data, Dumper=_PlainDumper, sort_keys=False)


#: The most digits an integer in a JSON file the project reads may have.
MAX_JSON_INT_DIGITS = 100


class _JSONRefused(ValueError):
    """A JSON document ``read_json`` refuses: a repeated key, or an integer beyond ``MAX_JSON_INT_DIGITS``."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object as a dict; a key given twice is refused (``json`` would keep the last silently)."""
    seen: set[str] = set()
    for key, _ in pairs:
        if key in seen:
            raise _JSONRefused(f"the key {key[:200]!r} is given twice")
        seen.add(key)
    return dict(pairs)


def _bounded_int(text: str) -> int:
    """A JSON integer of at most ``MAX_JSON_INT_DIGITS`` digits."""
    if len(text.lstrip("-")) > MAX_JSON_INT_DIGITS:
        raise _JSONRefused(f"an integer of {len(text)} digits (at most {MAX_JSON_INT_DIGITS})")
    return int(text)


def read_json(path: str | Path, what: str = "a JSON file", limit: int = MAX_JSON_BYTES) -> Any:
    """The JSON document in ``path``; ValueError naming the file (and the bound) if it cannot be read,
    is larger than ``limit`` bytes, is not UTF-8 JSON, repeats a key in an object, holds an integer of
    more than ``MAX_JSON_INT_DIGITS`` digits, or nests more than ``MAX_NESTING`` levels.

    ``what`` names the document in the messages (``"a model card"``).
    """
    path = Path(path)
    raw = _read_bytes(path, limit, what)
    try:
        data = json.loads(raw.decode("utf-8"), object_pairs_hook=_unique_keys, parse_int=_bounded_int)
    except _JSONRefused as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: {what} must be UTF-8 JSON: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}): {exc.msg}") from None
    except RecursionError:
        data = None
    else:
        if not _too_deep(data, MAX_NESTING):
            return data
    raise ValueError(f"{path}: not valid JSON: nested too deeply (more than {MAX_NESTING} levels)")


# ----------------------------------------------------------------------------------------------
# Names that become paths

#: A name that becomes a file or folder name (a sweep study, a shipped agent): letters, digits,
#: ``_``, ``-`` and ``.``, starting with a letter or digit, at most 100 characters.
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


def safe_name(name: str, what: str) -> str:
    """``name`` if it is safe as one file or folder name (``SAFE_NAME``, no ``..``); else ValueError
    naming ``what`` (a flag or argument) and the name. Refuses separators, absolute paths, ``.``,
    ``..`` and hidden names, so the path stays in the folder the caller joins it to."""
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name) or ".." in name:
        raise ValueError(
            f"{what} {short(name)}: not a safe name; use 1 to 100 letters, digits, '_', '-' or '.', "
            "starting with a letter or digit, without '..' (it names a file or folder)"
        )
    return name
