"""The kernel compiles per build, says so once, and ``python -m ubvms_gym.compile`` fills the cache.

Each test runs fresh interpreters on an empty ``NUMBA_CACHE_DIR``: what compiles, and what is said,
is only visible from an empty cache (this process has long loaded every build).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ubvms_gym.sim import kernel as K

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "ubvms_gym: compiling the simulation kernel for this CPU"

# Steps a station env, then lists which of the kernel's task-specific functions numba compiled.
_STATION_PROBE = """
import json
import gymnasium as gym
import ubvms_gym
from ubvms_gym.sim import kernel as K
env = gym.make("UBVMS-Station-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
names = ["_integrate_block", "_integrate_block_arm", "load_arm_lanes", "observe_arm", "reference_lanes",
         "reference_targets", "observe_look_ahead", "_reset_reference", "_reset_schedule"]
print(json.dumps({n: len(getattr(K, n).signatures) for n in names}))
"""


def _run(args: list[str], cache: Path, **env: str) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != "UBVMS_GYM_QUIET"}
    return subprocess.run(
        [sys.executable, *args],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env={**environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT), **env},
    )


@pytest.mark.slow
def test_a_station_env_compiles_its_own_build_only_says_so_once_and_the_command_adds_the_rest(tmp_path: Path) -> None:
    first = _run(["-c", _STATION_PROBE], tmp_path)
    compiled = json.loads(first.stdout.splitlines()[-1])
    assert compiled["_integrate_block"] == 1
    # Neither the arm nor the reference paths: their branches are pruned before typing.
    others = {name: count for name, count in compiled.items() if name != "_integrate_block"}
    assert others == dict.fromkeys(others, 0), others
    notices = [line for line in first.stderr.splitlines() if line.startswith(NOTICE)]
    assert notices == [f"{NOTICE} (station, fal), once: ~{K.COMPILE_SECONDS[K.STATION]} s"]
    # The next process loads the build from the cache: nothing compiles, nothing is said.
    second = _run(["-c", _STATION_PROBE], tmp_path)
    assert json.loads(second.stdout.splitlines()[-1])["_integrate_block"] == 0
    assert NOTICE not in second.stderr
    # The command compiles what is missing (the vector env's float32 entry point) into the same cache.
    args = ["-m", "ubvms_gym.compile", "--tasks", "station", "--thrust-models", "fal", "--no-threaded"]
    out = _run(args, tmp_path).stdout.splitlines()
    assert out[0].startswith("compiling station, fal, serial ... ") and out[0].endswith(" s")
    assert out[-1].startswith("done in ") and str(tmp_path) in out[-1]
    vector = _run(["-c", _STATION_PROBE.replace('gym.make("UBVMS-Station-v0")', _VECTOR)], tmp_path)
    assert NOTICE not in vector.stderr


_VECTOR = 'gym.make_vec("UBVMS-Station-v0", num_envs=2, vectorization_mode="vector_entry_point")'


def test_the_notice_names_the_build_once_and_keeps_quiet_when_asked(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    build = K.Build(K.INTERVENTION, 1, 0)
    event = K.numba_event.Event(
        "numba:compile", K.numba_event.EventStatus.START, {"dispatcher": K.compiled_build(build, True)}
    )
    monkeypatch.setenv("UBVMS_GYM_QUIET", "1")
    notice = K._CompileNotice()
    notice.on_start(event)
    assert capsys.readouterr().err == ""
    monkeypatch.delenv("UBVMS_GYM_QUIET")
    notice.on_start(event)
    notice.on_start(event)  # once per build and process
    other = K.numba_event.Event("numba:compile", K.numba_event.EventStatus.START, {"dispatcher": K.rng_uniform})
    notice.on_start(other)  # not a build: nothing
    assert (
        capsys.readouterr().err
        == f"{NOTICE} (intervention, flapping, threaded), once: ~{K.COMPILE_SECONDS[K.INTERVENTION]} s\n"
    )


def test_the_compile_command_refuses_an_unknown_task() -> None:
    from ubvms_gym.compile import main

    with pytest.raises(SystemExit) as exc:
        main(["--tasks", "swimming"])
    assert exc.value.code == 2


_GUARD_PROBE = """
import sys
from pathlib import Path
from ubvms_gym import _cache_guard
folder = Path(sys.argv[1])
if sys.argv[2] == "guard":
    _cache_guard.refresh(folder, [folder])
sys.path.insert(0, str(folder))
from a import f
print(f(1))
"""


def test_the_cache_guard_recompiles_a_caller_when_its_callee_s_file_changes(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "b.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef g(x):\n    return x + 1\n")
    (pkg / "a.py").write_text(
        "from numba import njit\nfrom b import g\n\n@njit(cache=True)\ndef f(x):\n    return g(x)\n"
    )

    def f_of_1(mode: str) -> str:
        return _run(["-c", _GUARD_PROBE, str(pkg), mode], tmp_path / "cache").stdout.split()[-1]

    assert f_of_1("guard") == "2"
    (pkg / "b.py").write_text((pkg / "b.py").read_text().replace("x + 1", "x + 100"))
    assert f_of_1("plain") == "2"  # numba alone keeps the cached caller with the old callee
    assert f_of_1("guard") == "101"
    assert f_of_1("plain") == "101"  # and the refilled cache holds the new code


_INNER_MODULE = """
from numba import njit
from ubvms_gym.sim.jit import inner_njit

@inner_njit(error_model="numpy")
def half(x, k):
    return x / k

@njit(cache=True)
def caller(x):
    return half(x, 2.0) + half(1.0, 0.0)
"""

_INNER_PROBE = """
import sys
sys.path.insert(0, sys.argv[1])
import m
if sys.argv[2] == "caller":
    print(m.caller(3.0), m.half.signatures)
else:  # from Python, in a process whose cache holds the wrapper-less compile of half
    print(m.half(3.0, 2.0), m.half(1.0, 0.0), m.half.signatures, m.half.twin().signatures)
"""


def test_an_inner_function_compiles_without_wrappers_and_python_calls_reach_its_twin(tmp_path: Path) -> None:
    from numba.core.registry import CPUDispatcher

    from ubvms_gym.sim import jit, physics

    assert isinstance(physics.sincos, jit.InnerDispatcher)
    assert physics.sincos.targetoptions["no_cpython_wrapper"] is True
    (tmp_path / "m.py").write_text(_INNER_MODULE)
    cache = tmp_path / "cache"
    first = _run(["-c", _INNER_PROBE, str(tmp_path), "caller"], cache).stdout.split()
    assert first[0] == "inf"  # 1.5 + 1/0: the numpy error model went through
    # A fresh process calls half from Python: it loads the caller's wrapper-less compile of half,
    # which numba alone would call through a missing wrapper (a crash); the twin answers instead.
    second = _run(["-c", _INNER_PROBE, str(tmp_path), "python"], cache).stdout
    assert second.split()[:2] == ["1.5", "inf"], second
    py = f"py{sys.version_info.major}{sys.version_info.minor}"
    names = sorted(p.name for p in cache.rglob("m.half*.nbi"))  # the twin's cache files are its own
    assert names == [f"m.half-5.{py}.nbi", f"m.half{jit.TWIN_SUFFIX}-5.{py}.nbi"], names
    twin = physics.sincos.twin()
    assert isinstance(twin, CPUDispatcher) and not isinstance(twin, jit.InnerDispatcher)
    assert twin(0.5) == physics.sincos(0.5) == physics.sincos.py_func(0.5)
