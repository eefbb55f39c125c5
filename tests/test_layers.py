"""The package's architecture, pinned: layers, no import circles, the old module paths, a light core."""

from __future__ import annotations

import ast
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ubvms_gym"


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(package: Path = PKG) -> dict[str, Path]:
    return {_module_name(p): p for p in package.rglob("*.py")}


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Package modules that ``path`` imports anywhere in its body (deferred imports included)."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        else:
            continue
        out |= {n for n in names if n in modules and n != me}
    return out


@pytest.mark.parametrize("package", ["ubvms_gym", "baselines", "agents", "ubvms_bench"])
def test_no_import_circle_inside_the_package(package: str) -> None:
    modules = _modules(ROOT / package)
    graph = {m: _imports(p, modules) for m, p in modules.items()}
    # Package __init__ files re-export their children; an edge child -> its own parent package
    # would be the circle that matters, parent -> child alone is not one.
    cycles = []
    for a, deps in graph.items():
        for b in deps:
            if a in graph.get(b, set()):
                cycles.append(tuple(sorted((a, b))))
    assert not sorted(set(cycles)), f"modules importing each other: {sorted(set(cycles))}"

    # And no longer circle either: depth-first search for a back edge.
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in graph[m]:
            if state.get(d) == 1:
                raise AssertionError(f"import circle: {' -> '.join(stack[stack.index(d) :] + [d])}")
            if d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (annotations only, never run)."""
    out: list[ast.AST] = []
    todo = [tree]
    while todo:
        node = todo.pop()
        out.append(node)
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
                todo.extend(child.orelse)
                continue
            todo.append(child)
    return out


@pytest.mark.parametrize("room, forbidden", [
    ("ubvms_gym", ("baselines", "agents", "ubvms_bench", "stable_baselines3", "torch")),
    ("ubvms_gym.sim", ("ubvms_gym.envs", "ubvms_gym.eval", "ubvms_gym.viz", "gymnasium", "matplotlib")),
    ("ubvms_gym.eval", ("ubvms_gym.viz.plotting", "ubvms_gym.viz.render", "matplotlib", "PIL")),
    ("ubvms_gym.viz", ("ubvms_gym.eval.rollout", "ubvms_gym.eval.video")),
    ("ubvms_gym.tasks", ("ubvms_gym.envs", "ubvms_gym.eval", "ubvms_gym.viz", "ubvms_gym.sim.kernel", "numba")),
])  # fmt: skip
def test_rooms_import_only_their_layers(room: str, forbidden: tuple[str, ...]) -> None:
    """``sim`` is pure physics (no env, no pictures), ``eval`` draws nothing (its video recorder
    hands frames to ``viz.video``), ``viz`` runs no episodes, the task table holds models and
    names only (no env, no kernel), the package uses no learner.

    ``ubvms_gym.envs.sb3`` is the one module that imports SB3: the adapter for it, imported only by
    those who train.
    """
    allowed = {"ubvms_gym.envs.sb3": {"stable_baselines3"}}
    bad = []
    for path in (PKG / room.partition(".")[2] if "." in room else PKG).rglob("*.py"):
        me = _module_name(path)
        for node in _runtime_nodes(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            for n in names:
                if any(n == f or n.startswith(f + ".") for f in forbidden) and not any(
                    n == a or n.startswith(a + ".") for a in allowed.get(me, ())
                ):
                    bad.append(f"{me} imports {n}")
    assert not bad, bad


@pytest.mark.parametrize("package, above", [("baselines", ("agents", "ubvms_bench")), ("agents", ("ubvms_bench",))])
def test_the_packages_import_only_the_layers_below(package: str, above: tuple[str, ...]) -> None:
    """``baselines`` imports neither ``agents`` nor the experiments, ``agents`` not the experiments
    (deferred imports included)."""
    bad = []
    for path in (ROOT / package).rglob("*.py"):
        for node in _runtime_nodes(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            bad += [f"{_module_name(path)} imports {n}" for n in names if n.partition(".")[0] in above]
    assert not bad, bad


def test_old_flat_module_paths_still_import_with_a_warning() -> None:
    import ubvms_gym  # noqa: F401
    from ubvms_gym._compat import MOVED

    for old, new in MOVED.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
            mod = __import__(old, fromlist=["_"])
        assert mod is sys.modules[new], old
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from ubvms_gym.render import record_trajectory  # the README's import of the first layout

    assert callable(record_trajectory)


def test_names_that_moved_between_modules_still_import_with_a_warning() -> None:
    from ubvms_gym._compat import MOVED_NAMES

    for (old, name), new in MOVED_NAMES.items():
        module = __import__(old, fromlist=["_"])
        with pytest.warns(DeprecationWarning, match=rf"{old}\.{name} moved to {new}"):
            value = getattr(module, name)
        assert value is getattr(__import__(new, fromlist=["_"]), name)
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        _ = __import__("ubvms_gym.viz.render", fromlist=["_"]).nothing


def test_import_of_the_env_loads_no_learning_library() -> None:
    """``import ubvms_gym`` and ``gym.make`` pull in neither torch nor SB3 (the core install has neither).

    (scipy is not in the list: numba imports it whenever it is installed.)
    """
    code = (
        "import sys, gymnasium as gym, ubvms_gym\n"
        "env = gym.make('UBVMS-Station-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3', 'tensorboard', 'rich', 'tqdm') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


MAX_FUNCTION_LINES = 80


def test_functions_fit_on_a_screen() -> None:
    """No function in the package runs past 80 lines unless it says why in a ``# long:`` comment."""
    long = []
    for path in PKG.rglob("*.py"):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                body = lines[node.lineno - 1 : node.end_lineno]
                if len(body) > MAX_FUNCTION_LINES and not any("# long:" in line for line in body):
                    long.append(f"{_module_name(path)}.{node.name}: {len(body)} lines")
    assert not long, long
