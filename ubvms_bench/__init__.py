"""The experiments on top of the env, the baselines and the agents: the leaderboard, the head-room
study, training, and the figure and report tools (``ubvms_bench.tools``).

Each is an installed command (``[project.scripts]`` in pyproject.toml: ``ubvms-leaderboard``,
``ubvms-train``, ``ubvms-headroom``, ``ubvms-track-figure``, ...) and a module with a ``main(argv)``;
``leaderboard.py``, ``train.py`` and ``headroom.py`` at the repository's root are doors to the first
three. Nothing in ``ubvms_gym``, ``baselines`` or ``agents`` imports this package.
"""

#: The repository's root: default inputs (``agents/pretrained``) and outputs (``results/``) are
#: under it, as they were when these were scripts there.
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
