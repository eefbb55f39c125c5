"""The experiments on top of the env, the baselines and the agents: the leaderboard, the head-room
study, training, and the figure and report tools (``ubvms_bench.tools``).

Each is an installed command (``[project.scripts]`` in pyproject.toml: ``ubvms-leaderboard``,
``ubvms-train``, ``ubvms-headroom``, ``ubvms-track-figure``, ...) and a module with a ``main(argv)``;
``leaderboard.py``, ``train.py`` and ``headroom.py`` at the repository's root are doors to the first
three. Nothing in ``ubvms_gym``, ``baselines`` or ``agents`` imports this package.
"""

from pathlib import Path


def _root() -> Path:
    """The repository's root when the package runs from a checkout (its pyproject.toml and agents/
    beside it); else, installed, the current folder: a command reads and writes where it is run."""
    here = Path(__file__).resolve().parents[1]
    if (here / "pyproject.toml").is_file() and (here / "agents").is_dir():
        return here
    try:
        return Path.cwd()
    except FileNotFoundError:  # run from a folder since deleted: relative paths, named when used
        return Path(".")


#: Where default inputs (``agents/pretrained``) and outputs (``results/``, ``docs/``) are: the
#: repository's root, as when these were scripts there (``_root``).
ROOT = _root()
