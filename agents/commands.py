"""A run's command line as typed at the repository's root, and the path flags it rewrites.

Cards and run folders record the command (``command_line``); ``typed_command`` brings an older
card's command to the same form. Nothing here imports the rest of ``agents``, so the card and the
training modules can both use it.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

#: The repository's root (where ``train.py`` and the ``agents`` package are).
ROOT = Path(__file__).resolve().parents[1]


#: Flags of train.py and agents.sweep whose value is a path (relative to the caller's directory).
PATH_FLAGS = ("--hyperparams", "--out", "--resume", "--space")


def empty_path_flag(argv: list[str]) -> str | None:
    """The first of ``PATH_FLAGS`` given the empty path in ``argv`` (``--out ''`` or ``--out=``), else None:
    ``Path('')`` is the current folder, which the empty text does not say."""
    for i, a in enumerate(argv):
        flag, eq, value = a.partition("=")
        if flag in PATH_FLAGS and ((eq and not value) or (not eq and i + 1 < len(argv) and argv[i + 1] == "")):
            return flag
    return None


def _from_root(value: str) -> str:
    """A path as the caller gave it, as seen from the repository's root (absolute if outside it)."""
    path = (Path.cwd() / value).resolve()
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def _root_paths(args: list[str]) -> list[str]:
    """``args`` with the values of ``PATH_FLAGS`` (``--flag v`` or ``--flag=v``) seen from the root."""
    out = list(args)
    for i, a in enumerate(out):
        flag, eq, value = a.partition("=")
        if flag in PATH_FLAGS and eq:
            out[i] = f"{flag}={_from_root(value)}"
        elif a in PATH_FLAGS and i + 1 < len(out):
            out[i + 1] = _from_root(out[i + 1])
    return out


def command_line(argv: list[str] | None = None, paths: bool = True) -> str:
    """This process's command as typed from the repository's root: ``python train.py ...`` or
    ``python -m agents.sweep ...`` (a module's file path back to its ``-m`` name; the interpreter's
    own path dropped, it is machine-specific; path flags' values, ``PATH_FLAGS``, rewritten from
    the caller's directory to the root's, unless ``paths`` is False). ``argv`` defaults to ``sys.argv``."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve()
    try:
        rel = script.relative_to(ROOT)
    except ValueError:
        rel = Path(argv[0])
    if rel.parts and rel.parts[0] in ("agents", "baselines", "ubvms_gym"):
        head = ["python", "-m", ".".join(rel.with_suffix("").parts)]
    else:
        head = ["python", str(rel)]
    return shlex.join([*head, *(_root_paths(argv[1:]) if paths else argv[1:])])


def typed_command(command: str) -> str:
    """A card's recorded command as typed at the repository's root (``command_line``):
    a run recorded before that rule (``/path/to/python /path/to/repo/agents/sweep.py ...``) gets
    ``python -m agents.sweep ...``; a command already in that form comes back unchanged."""
    argv = shlex.split(command)
    if len(argv) >= 2 and Path(argv[0]).name.startswith("python") and argv[1].endswith(".py"):
        # Its paths stay as recorded: the directory they were relative to is not known here.
        return command_line(argv[1:], paths=False)
    return command
