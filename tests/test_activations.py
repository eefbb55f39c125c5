"""``agents.activations``: against NumPy's float64 functions, and the same bytes as on other CPUs
(a fresh interpreter with NumPy's SIMD loops, glibc's FMA routines and numba's target switched as
on a CPU without AVX2 and FMA), where NumPy's own float32 ``tanh`` and ``exp`` differ."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import activations as A

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).resolve().parents[1]


def _grid() -> np.ndarray:
    """Dense in [-25, 25], log-spaced magnitudes down to 1e-30, and the edges of the branches."""
    rng = np.random.default_rng(0)
    dense = np.linspace(-25.0, 25.0, 200_001)
    tiny = np.geomspace(1e-30, 1.0, 2001)
    edges = np.array([0.0, -0.0, 20.0, -20.0, 40.0, -40.0, 0.5 * np.log(2.0), np.log(2.0), 1e-8])
    return np.concatenate([dense, tiny, -tiny, edges, rng.normal(0.0, 3.0, 50_000)])


def test_tanh_logistic_and_expm1_match_float64_numpy() -> None:
    x = _grid()
    t = A.tanh(x)
    assert t.dtype == np.float64
    np.testing.assert_allclose(t, np.tanh(x), rtol=1e-15, atol=0.0)
    deep = np.concatenate([x, np.linspace(-745.0, -40.0, 20_001)])  # exp(x) down to the subnormals
    with np.errstate(under="ignore"):
        e = np.exp(-np.abs(deep))
    ref = np.where(deep >= 0, 1.0 / (1.0 + e), e / (1.0 + e))
    normal = ref >= np.finfo(np.float64).tiny  # below, both are subnormal and agree to a few of its units
    np.testing.assert_allclose(A.logistic(deep)[normal], ref[normal], rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(A.logistic(deep)[~normal], ref[~normal], rtol=0.0, atol=1e-322)
    y = np.concatenate([x, np.linspace(-60.0, 709.0, 100_001)])
    np.testing.assert_allclose(A.expm1(y), np.expm1(y), rtol=1e-15, atol=0.0)
    assert np.array_equal(np.signbit(A.tanh(np.array([0.0, -0.0]))), [False, True])  # tanh keeps zero's sign


def test_the_edges_the_limits_and_nan() -> None:
    special = np.array([np.inf, -np.inf, np.nan, 1e308, -1e308, 709.78, 710.0])
    np.testing.assert_array_equal(A.tanh(special)[:5], [1.0, -1.0, np.nan, 1.0, -1.0])
    np.testing.assert_array_equal(A.logistic(special)[:5], [1.0, 0.0, np.nan, 1.0, 0.0])
    e = A.expm1(special)
    np.testing.assert_array_equal(e[[0, 1, 2, 4, 6]], [np.inf, -1.0, np.nan, -1.0, np.inf])
    assert np.isclose(e[5], np.expm1(709.78), rtol=1e-15)
    # no floating-point flag where NumPy's own functions raise none (a tiny input's products underflowed)
    tiny = np.array([1e-300, -1e-300, 5e-324])
    with np.errstate(all="raise"):
        np.testing.assert_array_equal(A.tanh(tiny), np.tanh(tiny))
        np.testing.assert_array_equal(A.expm1(tiny), np.expm1(tiny))
    assert A.logistic(np.float32(-50.0)) == np.float32(1.0 / (1.0 + np.exp(50.0)))  # not 0


def test_float32_in_float32_out_within_one_ulp_of_numpy() -> None:
    x = _grid().astype(np.float32)
    for ours, ref in ((A.tanh, np.tanh), (A.expm1, np.expm1)):
        got = ours(x)
        assert got.dtype == np.float32
        # the float64 value rounded once: the correctly rounded float32 but at a rounding boundary
        np.testing.assert_array_equal(got, ours(x.astype(np.float64)).astype(np.float32))
        ulp = np.spacing(np.abs(ref(x.astype(np.float64)).astype(np.float32)))
        assert np.all(np.abs(got.astype(np.float64) - ref(x.astype(np.float64))) <= ulp)


_PROBE = """
import json, sys
import numpy as np
from agents import activations as A
x = np.random.default_rng(1).normal(0.0, 4.0, 200_000).astype(np.float32)
out = {f.__name__: f(x).tobytes().hex() for f in (A.tanh, A.logistic, A.expm1)}
out["numpy_tanh"] = np.tanh(x).tobytes().hex()
json.dump(out, sys.stdout)
"""


def _golden_module():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("make_golden_rollouts", DATA / "make_golden_rollouts.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _probe(env: dict[str, str]) -> dict[str, str]:
    env = {**env, "PYTHONPATH": str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")}
    done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


@pytest.mark.slow
def test_the_same_bytes_as_on_a_cpu_without_avx2_and_fma(tmp_path: Path) -> None:
    """This host's bytes (a fresh interpreter) and those as on a Sandy Bridge (``avx_no_fma``: numba
    for sandybridge, NumPy's baseline loops, glibc's SSE2 routines): ours the same, NumPy's float32
    ``tanh`` not (that it differs shows the emulation took)."""
    import llvmlite.binding as ll

    if not all(ll.get_host_cpu_features().get(f, False) for f in ("avx2", "fma")):
        pytest.skip("this CPU has no AVX2 and FMA to switch off")
    golden = _golden_module()
    here = _probe(golden.cpu_environment({}, str(tmp_path / "host")))
    there = _probe(golden.cpu_environment("avx_no_fma", str(tmp_path / "other")))
    assert here["numpy_tanh"] != there["numpy_tanh"]
    for name in ("tanh", "logistic", "expm1"):
        assert here[name] == there[name], name
