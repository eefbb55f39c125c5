"""Every tool is an installed command with ``--help``; the root's scripts are doors that import no other."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS: dict[str, str] = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
#: The root's scripts: each a door to one command of the package.
DOORS = {
    "leaderboard.py": "ubvms_bench.leaderboard",
    "train.py": "ubvms_bench.train",
    "headroom.py": "ubvms_bench.headroom",
}


def test_the_commands_cover_every_tool_module() -> None:
    """Each module with a ``main`` under ``ubvms_bench`` (and the packages' command modules) has a command."""
    targets = {value.partition(":")[0] for value in SCRIPTS.values()}
    bench = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "ubvms_bench").rglob("*.py")
        if "def main(" in p.read_text()
    }
    assert bench <= targets, sorted(bench - targets)
    assert all(name.startswith("ubvms-") for name in SCRIPTS)
    assert {"ubvms-leaderboard", "ubvms-train", "ubvms-sweep", "ubvms-headroom", "ubvms-reproduce"} <= set(SCRIPTS)


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_each_command_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    module, _, func = SCRIPTS[name].partition(":")
    main = getattr(importlib.import_module(module), func)
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out.lower()


def test_no_root_script_imports_another() -> None:
    """The root's ``.py`` files import the package only (``ubvms_bench``), never each other."""
    roots = {p.stem for p in ROOT.glob("*.py")}
    assert set(DOORS) == {p.name for p in ROOT.glob("*.py")}
    for path in ROOT.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not {n.partition(".")[0] for n in names} & roots, path.name
        assert "ubvms_bench" in names, path.name


def test_a_door_is_its_command_and_its_module_the_packages() -> None:
    out = subprocess.run(
        [sys.executable, "leaderboard.py", "--help"], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("usage: leaderboard.py")
    # ``import leaderboard`` from the root (its first home) is the package's module, with a warning.
    code = (
        "import warnings\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    import leaderboard\n"
        "import ubvms_bench.leaderboard as m\n"
        "print(leaderboard is m, [str(x.message) for x in w if x.category is DeprecationWarning])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert (
        out.stdout.strip() == 'True ["import ubvms_bench.leaderboard: the root leaderboard.py is the command\'s door"]'
    )


def test_the_training_names_train_re_exported_still_resolve_with_a_warning() -> None:
    from agents import training
    from ubvms_bench import train

    for name in sorted(train._TRAINING_NAMES):
        with pytest.warns(DeprecationWarning, match=rf"train\.{name} moved to agents\.training\.{name}"):
            assert getattr(train, name) is getattr(training, name)
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        _ = train.nothing
