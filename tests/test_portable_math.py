"""``baselines.portable_math``: sin, cos and atan2 within a float64 unit of the exact values, and the
same bits on every CPU (where NumPy's own differ)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import mpmath
import numpy as np
import pytest

from baselines import portable_math as pm

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(0)
#: Phases as the ripple controller meets them (tens of rad), tiny ones, and multiples of pi/4.
X = np.concatenate([RNG.uniform(-40.0, 40.0, 100_000), RNG.uniform(-1e-3, 1e-3, 1000),
                    np.arange(-60, 61) * np.pi / 4, RNG.uniform(-1e6, 1e6, 1000), [0.0, -0.0, 1e-300]])  # fmt: skip


def _ulps(a: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.abs(a - exact) / np.spacing(np.maximum(np.abs(exact), 1e-300))


@pytest.mark.parametrize("name", ["sin", "cos"])
def test_sin_and_cos_are_within_one_unit_of_the_exact_value(name: str) -> None:
    mpmath.mp.prec = 120
    sample = X[::50]
    exact = np.array([float(getattr(mpmath, name)(mpmath.mpf(float(v)))) for v in sample])
    assert _ulps(getattr(pm, name)(sample), exact).max() <= 1.0
    assert _ulps(getattr(pm, name)(X), getattr(np, name)(X)).max() <= 1.0  # and of NumPy's, everywhere


def test_atan2_is_within_one_unit_of_the_exact_value_and_keeps_numpys_quadrants_and_zeros() -> None:
    mpmath.mp.prec = 120
    y = RNG.normal(size=20_000) * 10.0 ** RNG.uniform(-8, 8, 20_000)
    x = RNG.normal(size=20_000) * 10.0 ** RNG.uniform(-8, 8, 20_000)
    exact = np.array(
        [float(mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b)))) for a, b in zip(y, x, strict=True)]
    )
    assert _ulps(pm.atan2(y, x), exact).max() <= 1.0
    edges = [(0.0, 1.0), (-0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0),
             (1.0, 0.0), (-1.0, -0.0), (1.0, -1.0), (-1.0, -1.0), (1e308, 1e-308), (-1e-308, -1e308), (5.0, np.inf)]  # fmt: skip
    for a, b in edges:
        got, want = pm.atan2(a, b), np.arctan2(a, b)
        assert got == want and np.signbit(got) == np.signbit(want), (a, b)
    with np.errstate(all="raise"):  # no overflow of y / x reaches NumPy's error state
        assert pm.atan2(1e308, 1e-308) == np.pi / 2


def test_beyond_the_reduction_range_and_nan_give_nan() -> None:
    assert np.isnan(pm.sin(np.array([1.1e6, -2e6, np.inf, np.nan]))).all()
    assert np.isnan(pm.cos(np.array([np.nan]))).all() and np.isnan(pm.atan2(np.nan, 1.0))


_PROBE = """
import hashlib, json, sys
import numpy as np
from baselines import portable_math as pm
rng = np.random.default_rng(1)
x, y, z = rng.uniform(-40.0, 40.0, 200_000), rng.normal(size=200_000), rng.normal(size=200_000)
h = lambda a: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
json.dump({"sin": h(pm.sin(x)), "cos": h(pm.cos(x)), "atan2": h(pm.atan2(y, z)),
           "numpy_arctan2": h(np.arctan2(y, z)), "numpy_sin": h(np.sin(x))}, sys.stdout)
"""


def _probe(cpu: str, tmp: Path) -> dict[str, str]:
    spec = importlib.util.spec_from_file_location("make_golden_rollouts", ROOT / "tests/data/make_golden_rollouts.py")
    assert spec is not None and spec.loader is not None
    golden = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(golden)
    env = golden.cpu_environment({} if cpu == "host" else cpu, str(tmp / cpu))
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


@pytest.mark.slow
def test_the_same_bytes_on_cpus_without_avx512_and_without_avx2(tmp_path: Path) -> None:
    """This host's bytes against those of fresh interpreters emulating an AVX2 CPU without AVX-512 and a
    Sandy Bridge (``tests/data/make_golden_rollouts.py``'s ``CPUS``): ours the same; NumPy's ``arctan2``
    differs from an AVX-512 host's in both (that shows the emulation took)."""
    import llvmlite.binding as ll

    if not ll.get_host_cpu_features().get("avx512f", False):
        pytest.skip("this CPU has no AVX-512 to switch off")
    here = _probe("host", tmp_path)
    for cpu in ("avx2_fma", "avx_no_fma"):
        there = _probe(cpu, tmp_path)
        assert here["numpy_arctan2"] != there["numpy_arctan2"], cpu
        for name in ("sin", "cos", "atan2"):
            assert here[name] == there[name], (cpu, name)
