"""The evaluation path's linear algebra without BLAS (docs/leaderboard.md, "Rounding"):
``baselines.controllers.row_products`` has ``np.matmul``'s values and the same bytes in any batch, with
any OpenBLAS kernel and for any CPU numba compiles for; ``ubvms_gym.sim.flippers.pseudo_inverse`` has
``np.linalg.pinv``'s values and the same bytes with any OpenBLAS kernel."""

from __future__ import annotations

import glob
import inspect
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from baselines.controllers import _row_products_kernel, row_products
from ubvms_gym.sim.flippers import pseudo_inverse
from ubvms_gym.sim.params import NOMINAL_FLIPPERS

ROOT = Path(__file__).resolve().parents[1]
#: The station task's first layer, (n, 15) x (64, 15): OpenBLAS's Haswell and SkylakeX kernels round
#: such a product differently (k = 15 is not a multiple of their vector width), so np.matmul's bytes move.
SHAPES = {"float32": (300, 15, 64), "float64": (300, 39, 27)}


def _inputs(dtype: str) -> tuple[np.ndarray, np.ndarray]:
    n, k, j = SHAPES[dtype]
    rng = np.random.default_rng(29)
    return rng.standard_normal((n, k)).astype(dtype), rng.standard_normal((j, k)).astype(dtype)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_row_products_are_matmuls_values(dtype: str) -> None:
    """Within the float32 (float64) dot-product error bound ``k eps sum_i |x_i m_i|`` of np.matmul,
    and within half a unit in the last place (plus the float64 sums' error) of the exact product."""
    x, m = _inputs(dtype)
    out = row_products(x, m)
    assert out.dtype == np.dtype(dtype) and out.shape == (x.shape[0], m.shape[0])
    k, eps = x.shape[1], np.finfo(dtype).eps
    scale = np.abs(x).astype(np.float64) @ np.abs(m).astype(np.float64).T
    diff = np.abs(out.astype(np.float64) - (x @ m.T).astype(np.float64))
    assert (diff <= 2 * k * eps * scale).all()
    if dtype == "float32":  # the float64 sums' error (~k 1e-16 of scale) is far below half a float32 ulp
        exact = x.astype(np.float64) @ m.astype(np.float64).T
        assert (np.abs(out - exact) <= 0.5 * np.spacing(np.abs(out)).astype(np.float64) + 1e-13 * scale).all()


def test_mixed_and_strided_inputs_are_float64_rows() -> None:
    x, m = _inputs("float32")
    wide = row_products(x.astype(np.float64), m)
    assert wide.dtype == np.float64
    np.testing.assert_array_equal(wide, row_products(x.astype(np.float64), m.astype(np.float64)))
    cols = np.asfortranarray(np.hstack([x, x]).astype(np.float64))[:, ::2]  # neither C nor F contiguous
    np.testing.assert_array_equal(row_products(cols, m), row_products(np.ascontiguousarray(cols), m))
    with pytest.raises(ValueError, match=r"x must be \(n, k\) and m \(j, k\)"):
        row_products(x, m.T)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_a_rows_product_does_not_depend_on_the_rows_beside_it(dtype: str) -> None:
    x, m = _inputs(dtype)
    full = row_products(x, m)  # 300 rows
    rng = np.random.default_rng(1)
    for i in (0, 150, 299):
        alone = row_products(x[i : i + 1], m)
        others = rng.standard_normal((7, x.shape[1])).astype(dtype) * 1e3  # other rows, other magnitudes
        others[3] = x[i]
        assert alone.tobytes() == full[i].tobytes() == row_products(others, m)[3].tobytes()


def _openblas_core_name() -> str | None:
    """OpenBLAS's kernel in this process (numpy's bundled scipy-openblas), or None without one."""
    import ctypes

    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), "..", "numpy.libs", "*openblas*"))
    if not libs:
        return None
    lib = ctypes.CDLL(libs[0])  # the library numpy has loaded
    for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
        if hasattr(lib, name):
            getattr(lib, name).restype = ctypes.c_char_p
            return getattr(lib, name)().decode()
    return None


def _save_inputs(path: Path) -> Path:
    np.savez(path, **{f"{part}_{dtype}": a for dtype in SHAPES for part, a in zip("xm", _inputs(dtype))})
    return path


def _probe(code: str, inputs: Path, env: dict[str, str]) -> dict[str, str]:
    """``code``'s last line of output (JSON) in a subprocess with ``env``, ``INPUTS`` the saved inputs."""
    script = f"import sys; sys.path.insert(0, {str(ROOT)!r}); INPUTS = {str(inputs)!r}\n" + code
    res = subprocess.run(
        [sys.executable, "-c", script], env={**os.environ, **env}, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


#: The kernel OpenBLAS picked, and the bytes (hex) of row_products and of np.matmul row by row.
_BLAS_PROBE = f"""
import glob, json, os
import numpy as np
from baselines.controllers import row_products
from ubvms_gym.sim.flippers import pseudo_inverse
from ubvms_gym.sim.params import NOMINAL_FLIPPERS
exec({inspect.getsource(_openblas_core_name)!r})
a = np.load(INPUTS)
b = NOMINAL_FLIPPERS.allocation_matrix()
out = {{"core": _openblas_core_name(), "ours_pinv": pseudo_inverse(b).tobytes().hex(), "lapack_pinv": np.linalg.pinv(b).tobytes().hex()}}
for dtype in {tuple(SHAPES)!r}:
    x, m = a["x_" + dtype], a["m_" + dtype]
    out["ours_" + dtype] = row_products(x, m).tobytes().hex()
    out["matmul_" + dtype] = np.matmul(x[:, None, :], m.T)[:, 0, :].tobytes().hex()
print(json.dumps(out))
"""


@pytest.mark.skipif(
    platform.machine() not in ("x86_64", "AMD64") or _openblas_core_name() is None, reason="x86-64 OpenBLAS"
)
def test_the_bytes_are_the_same_with_every_openblas_kernel(tmp_path: Path) -> None:
    """Haswell (AVX2), SkylakeX (AVX-512, where the CPU has it) and Prescott (SSE3): np.matmul's and
    np.linalg.pinv's bytes differ between the kernels for these inputs, row_products' and
    pseudo_inverse's do not."""
    inputs = _save_inputs(tmp_path / "inputs.npz")
    runs = {
        core: _probe(_BLAS_PROBE, inputs, {"OPENBLAS_CORETYPE": core}) for core in ("Haswell", "SkylakeX", "Prescott")
    }
    by_kernel = {r["core"]: r for r in runs.values()}  # SkylakeX falls back to Haswell without AVX-512
    assert len(by_kernel) >= 2, {core: r["core"] for core, r in runs.items()}
    for dtype in SHAPES:
        assert len({r["ours_" + dtype] for r in by_kernel.values()}) == 1, dtype
        assert len({r["matmul_" + dtype] for r in by_kernel.values()}) > 1, f"{dtype}: inputs np.matmul rounds alike"
        assert runs["Haswell"]["ours_" + dtype] == row_products(*_inputs(dtype)).tobytes().hex()
    assert len({r["ours_pinv"] for r in by_kernel.values()}) == 1
    assert len({r["lapack_pinv"] for r in by_kernel.values()}) > 1, "np.linalg.pinv's bytes alike"


def _undecorated(func: object) -> str:
    """``func``'s source without its decorator lines."""
    return "".join(line for line in inspect.getsourcelines(func)[0] if not line.startswith("@"))


#: The kernel's own source compiled afresh (numba, no cache, nothing else imported) for NUMBA_CPU_NAME.
_NUMBA_PROBE = f"""
import json
import numpy as np
from numba import njit
ns = {{"np": np}}
exec({_undecorated(_row_products_kernel.py_func)!r}, ns)
kernel = njit(ns["_row_products_kernel"])
a = np.load(INPUTS)
out = {{}}
for dtype in {tuple(SHAPES)!r}:
    x, m = a["x_" + dtype], a["m_" + dtype]
    res = np.empty((x.shape[0], m.shape[0]), dtype=dtype)
    kernel(x, np.ascontiguousarray(m.T), res)
    out[dtype] = res.tobytes().hex()
print(json.dumps(out))
"""


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 CPU names")
def test_the_bytes_are_the_same_for_every_cpu_numba_compiles_for(tmp_path: Path) -> None:
    """This CPU (AVX-512 vectors where it has them), Haswell (AVX2 with FMA) and generic x86-64 (SSE2):
    the same bytes as row_products' own, since the sums are neither reordered nor fused."""
    from llvmlite import binding

    inputs = _save_inputs(tmp_path / "inputs.npz")
    cpus = (binding.get_host_cpu_name(), "haswell", "generic")
    runs = [_probe(_NUMBA_PROBE, inputs, {"NUMBA_CPU_NAME": cpu, "NUMBA_CPU_FEATURES": ""}) for cpu in cpus]
    for dtype in SHAPES:
        assert {r[dtype] for r in runs} == {row_products(*_inputs(dtype)).tobytes().hex()}, dtype


def test_pseudo_inverse_is_lapacks_within_a_few_ulps_and_a_right_inverse() -> None:
    b = NOMINAL_FLIPPERS.allocation_matrix()
    rng = np.random.default_rng(3)
    for m in (b, rng.standard_normal((3, 4)), rng.standard_normal((2, 5)) * 1e3):
        p = pseudo_inverse(m)
        assert p.shape == m.T.shape and p.flags.c_contiguous
        np.testing.assert_allclose(p, np.linalg.pinv(m), rtol=0, atol=1e-13 * np.abs(p).max())
        np.testing.assert_allclose(m @ p, np.eye(m.shape[0]), rtol=0, atol=1e-13)


def test_pseudo_inverse_without_full_row_rank_is_lapacks() -> None:
    b = NOMINAL_FLIPPERS.allocation_matrix()
    low = np.vstack([b[:2], b[0] + b[1]])  # rank 2
    np.testing.assert_array_equal(pseudo_inverse(low), np.linalg.pinv(low))
