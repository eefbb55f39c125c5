"""``baselines.portable_linalg`` against SciPy and NumPy (the independent references), on random matrices
and on the MPCs' own set-up, and the condensed QP's bytes under several OpenBLAS kernels."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import baselines
import baselines.mpc as mpc
from baselines.controllers import row_products
from baselines.lqr import body_state_model, linear_model
from baselines.portable_linalg import expm, inv, matmul, null_space, solve, solve_discrete_are
from ubvms_gym.sim.flippers import pseudo_inverse
from ubvms_gym.sim.params import NOMINAL_FLIPPERS

ROOT = Path(__file__).resolve().parents[1]
#: The MPC entrants whose default set-up the tests check (all on the default station config).
ENTRANTS = ("mpc", "dobc_mpc", "dobc_mpc_sst", "dobc_mpc_ripple")
EPS = np.finfo(np.float64).eps


def _rel(x: np.ndarray, ref: np.ndarray) -> float:
    """The largest difference relative to the reference's largest entry (0 or inf for a zero reference)."""
    diff, scale = float(np.abs(x - ref).max()), float(np.abs(ref).max())
    return diff / scale if scale else (0.0 if diff == 0.0 else np.inf)


def _setups() -> dict[str, dict[str, np.ndarray]]:
    """Each entrant's set-up inputs: the zero-order hold's exponents, the DARE's arguments, H, B."""
    out = {}
    for name in ENTRANTS:
        ctrl = baselines.make(name, None)
        g, ts = ctrl.gains, ctrl.qp.ts
        a_nu, b_tau = linear_model(ctrl.plant)
        a, bf = body_state_model(a_nu, b_tau @ ctrl.b)
        big = np.zeros((16, 16))
        big[:9, :9], big[:9, 9:13], big[0:3, 13:16] = a, bf, np.eye(3)
        idx = np.r_[0:6, np.flatnonzero(g.state_weights()[6:] > 0.0) + 6]
        q = ts * np.diag(g.state_weights())
        out[name] = {
            "exponent": big * ts, "ad": ctrl.qp.ad[np.ix_(idx, idx)], "bd": ctrl.qp.bd[idx],
            "q": q[np.ix_(idx, idx)], "r": ts * g.r * np.eye(4), "h": ctrl.qp.h, "b": ctrl.b, "b_tau": b_tau,
            "a_nu": a_nu,
        }  # fmt: skip
    return out


SETUPS = _setups()


def _random(n: int, m: int, seed: int, scale: float = 1.0) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((n, m)) * scale


@pytest.mark.parametrize(("n", "k", "m"), [(1, 1, 1), (9, 9, 12), (12, 9, 30), (3, 40, 4)])
def test_matmul_is_numpys_within_the_dot_product_bound_and_row_products_bytes(n: int, k: int, m: int) -> None:
    a, b = _random(n, k, 1), _random(k, m, 2) * 1e3
    out = matmul(a, b)
    assert out.shape == (n, m) and out.dtype == np.float64
    assert (np.abs(out - a @ b) <= 2 * k * EPS * (np.abs(a) @ np.abs(b))).all()
    assert out.tobytes() == row_products(a, b.T).tobytes()
    assert matmul(np.asfortranarray(a), np.asfortranarray(b)).tobytes() == out.tobytes()
    with pytest.raises(ValueError, match=r"a must be \(n, k\) and b \(k, m\)"):
        matmul(a, b.T if k != m else b[:-1])


def _square_cases() -> list[np.ndarray]:
    cases = [_random(n, n, n) for n in (1, 3, 9, 12)] + [_random(5, 5, 7, 1e-6), _random(6, 6, 8, 1e4)]
    cases += [s["h"] for s in SETUPS.values()] + [s["b_tau"] for s in SETUPS.values()]
    return cases


@pytest.mark.parametrize("a", _square_cases(), ids=lambda a: f"{a.shape[0]}x{a.shape[0]}")
def test_solve_and_inv_are_numpys_within_the_condition_number_bound(a: np.ndarray) -> None:
    """``|x - x_np| <= 10 n cond(a) eps |x|`` (max-norms), the backward-stable solvers' forward bound."""
    n = a.shape[0]
    bound = 10 * n * np.linalg.cond(a) * EPS
    b = _random(n, 3, 11)
    assert _rel(solve(a, b), np.linalg.solve(a, b)) <= bound
    assert _rel(solve(a, b[:, 0]), np.linalg.solve(a, b[:, 0])) <= bound
    assert solve(a, b[:, 0]).shape == (n,)
    assert _rel(inv(a), np.linalg.inv(a)) <= bound


def test_the_mpcs_own_inverses_agree_with_lapack_to_1e_13() -> None:
    for s in SETUPS.values():
        assert _rel(inv(s["h"]), np.linalg.inv(s["h"])) <= 1e-13
        assert _rel(solve(s["b_tau"], s["a_nu"]), np.linalg.solve(s["b_tau"], s["a_nu"])) <= 1e-15


def test_bad_input_is_named() -> None:
    with pytest.raises(np.linalg.LinAlgError, match=r"solve: a\(0, 1\) is not finite"):
        solve(np.array([[1.0, np.nan], [0.0, 1.0]]), np.ones(2))
    with pytest.raises(np.linalg.LinAlgError, match=r"solve: b\(1,\) is not finite"):
        solve(np.eye(2), np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match=r"inv: a must be \(n, n\), got \(\)"):
        inv(np.float64(3.0))
    s = SETUPS["mpc"]
    with pytest.raises(np.linalg.LinAlgError, match="solve_discrete_are: q has a non-finite entry"):
        solve_discrete_are(s["ad"], s["bd"], s["q"] * np.nan, s["r"])
    with pytest.raises(np.linalg.LinAlgError, match=r"relative residual \d\.\d\de[-+]\d+ above DARE_RESIDUAL = 1e-12"):
        solve_discrete_are(s["ad"], s["bd"], s["q"], s["r"] * 1e-10)
    with pytest.raises(np.linalg.LinAlgError, match="the doubling met a singular or non-finite step"):
        solve_discrete_are(s["ad"], s["bd"], s["q"], s["r"] * 1e-28)
    with pytest.raises(ValueError, match=r"b must be \(n, m\)"):
        solve_discrete_are(s["ad"], s["bd"][:, 0], s["q"], s["r"])
    with pytest.raises(np.linalg.LinAlgError, match="null_space: b has a non-finite entry"):
        null_space(np.full((3, 4), np.nan))


def test_a_singular_matrix_raises() -> None:
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        inv(np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        solve(np.array([[1.0, 1.0], [1.0, 1.0]]), np.ones(2))
    with pytest.raises(ValueError, match=r"a must be \(n, n\)"):
        solve(np.ones((2, 3)), np.ones(2))


def _exponent_cases() -> list[np.ndarray]:
    cases = [np.zeros((4, 4)), _random(3, 3, 1, 1e-9), _random(9, 9, 2, 0.3), _random(9, 9, 3, 4.0)]
    cases += [np.array([[-30.0, 1.0], [0.0, -29.0]]), np.triu(_random(6, 6, 4))]
    return cases + [s["exponent"] for s in SETUPS.values()]


@pytest.mark.parametrize("a", _exponent_cases(), ids=lambda a: f"{a.shape[0]}x{a.shape[0]}-{np.abs(a).max():.0e}")
def test_expm_is_scipys(a: np.ndarray) -> None:
    """Within ``1e-14 max(1, |A|_1)^2`` of SciPy's Pade result, relative to its largest entry (the
    squarings' rounding grows with the scaling)."""
    ref = scipy.linalg.expm(a)
    assert _rel(expm(a), ref) <= 1e-14 * max(1.0, float(np.abs(a).sum(axis=0).max())) ** 2


def test_expm_of_the_mpcs_exponents_is_scipys_to_1e_15() -> None:
    for s in SETUPS.values():
        assert _rel(expm(s["exponent"]), scipy.linalg.expm(s["exponent"])) <= 1e-15
    assert np.isnan(expm(np.array([[np.inf]]))).all()


def _dare_cases() -> list[tuple[np.ndarray, ...]]:
    cases = [(s["ad"], s["bd"], s["q"], s["r"]) for s in SETUPS.values()]
    rng = np.random.default_rng(5)
    for n, m in ((2, 1), (5, 2), (8, 3)):
        a = rng.standard_normal((n, n))
        a *= 1.2 / np.abs(np.linalg.eigvals(a)).max()  # unstable, controllable with a random B
        c = rng.standard_normal((n, n))
        cases.append((a, rng.standard_normal((n, m)), c @ c.T + np.eye(n), np.eye(m) * (m + 0.5)))
    return cases


def _residual(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, x: np.ndarray) -> float:
    gain = np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a)
    res = a.T @ x @ a - x - a.T @ x @ b @ gain + q
    return float(np.abs(res).max() / (np.abs(q).max() + np.abs(a.T @ x @ a).max()))


@pytest.mark.parametrize("case", _dare_cases(), ids=lambda c: f"n{c[0].shape[0]}m{c[1].shape[1]}")
def test_the_dare_solution_is_scipys_and_satisfies_the_equation(case: tuple[np.ndarray, ...]) -> None:
    x = solve_discrete_are(*case)
    ref = scipy.linalg.solve_discrete_are(*case)
    assert _rel(x, ref) <= 1e-12
    assert np.array_equal(x, x.T)
    assert _residual(*case, x) <= 1e-14
    a, b, _, r = case  # stabilising: the closed loop's spectral radius below 1
    assert np.abs(np.linalg.eigvals(a - b @ np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a))).max() < 1.0


def test_the_mpcs_riccati_solutions_are_scipys_to_1e_13() -> None:
    for s in SETUPS.values():
        args = (s["ad"], s["bd"], s["q"], s["r"])
        assert _rel(solve_discrete_are(*args), scipy.linalg.solve_discrete_are(*args)) <= 1e-13


def test_a_cheap_control_is_refused_and_the_mpc_falls_back_to_scipy() -> None:
    """The doubling loses accuracy for a tiny ``R``: its residual check refuses the solution; the MPC
    then takes SciPy's, which still solves ``r = 1e-30`` (and raises at 1e-300, tests/test_hostile_round4)."""
    s = SETUPS["mpc"]
    with pytest.raises(np.linalg.LinAlgError):
        solve_discrete_are(s["ad"], s["bd"], s["q"], s["r"] * 1e-28)
    ctrl = baselines.make("mpc", None, r=1e-30)
    assert np.isfinite(ctrl.qp.p).all()
    with pytest.raises(ValueError, match="solve_discrete_are: shapes"):
        solve_discrete_are(s["ad"], s["bd"], s["q"], np.eye(3))


def test_null_space_is_scipys_up_to_sign_and_scipys_sign_for_the_nominal_allocation() -> None:
    b = NOMINAL_FLIPPERS.allocation_matrix()
    np.testing.assert_allclose(null_space(b), scipy.linalg.null_space(b), rtol=0, atol=1e-15)
    rng = np.random.default_rng(9)
    for m in [rng.standard_normal((3, 4)) * 10.0**k for k in (-3, 0, 3)]:
        n, ref = null_space(m), scipy.linalg.null_space(m)
        assert n.shape == (4, 1) and abs(float(np.linalg.norm(n)) - 1.0) <= 4 * EPS
        np.testing.assert_allclose(n * np.sign(n[0, 0] * ref[0, 0]), ref, rtol=0, atol=1e-14)
        assert np.abs(m @ n).max() <= 1e-14 * np.abs(m).max()
    with pytest.raises(np.linalg.LinAlgError, match="rank below 3"):
        null_space(np.vstack([b[:2], b[0] + b[1]]))


def _scipy_qp(monkeypatch: pytest.MonkeyPatch, name: str) -> tuple[mpc.CondensedQP, np.ndarray]:
    """``build_qp`` and ``H^-1`` as before the portable set-up: SciPy's and NumPy's (LAPACK, BLAS)."""
    ctrl = baselines.make(name, None)
    for attr, func in (("expm", scipy.linalg.expm), ("_dare", scipy.linalg.solve_discrete_are),
                       ("matmul", np.matmul), ("solve", np.linalg.solve), ("pseudo_inverse", np.linalg.pinv),
                       ("_null_rows", lambda b: scipy.linalg.null_space(b).T)):  # fmt: skip
        monkeypatch.setattr(mpc, attr, func)
    qp = mpc.build_qp(ctrl.gains, ctrl.dt, ctrl.b, ctrl.f_max, ctrl.plant)
    monkeypatch.undo()
    return qp, np.linalg.inv(qp.h)


@pytest.mark.parametrize("name", ENTRANTS)
def test_the_condensed_qp_is_the_scipy_built_one_to_1e_13(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    ref, ref_inv = _scipy_qp(monkeypatch, name)
    ctrl = baselines.make(name, None)
    for field in ("h", "gx", "gd", "gf", "a", "ad", "bd", "ed", "p", "gxs", "gfs", "gw"):
        assert _rel(getattr(ctrl.qp, field), getattr(ref, field)) <= 1e-13, field
    assert _rel(ctrl._h_inv, ref_inv) <= 1e-13
    np.testing.assert_array_equal(ctrl.qp.lower, ref.lower)
    assert pseudo_inverse(ctrl.b).tobytes() == ctrl.b_pinv.tobytes()


#: The bytes of every entrant's QP arrays and H^-1 (hex) and OpenBLAS's kernel, in a fresh interpreter.
_QP_PROBE = f"""
import hashlib, json
import numpy as np
import scipy.linalg
import baselines
from tests.test_blas_free import _openblas_core_name
out = {{"core": _openblas_core_name()}}
for name in {ENTRANTS!r}:
    ctrl = baselines.make(name, None)
    parts = [getattr(ctrl.qp, f).tobytes() for f in ("h", "gx", "gd", "gf", "a", "p", "gxs", "gfs", "gw")]
    out[name] = hashlib.sha256(b"".join(parts) + ctrl._h_inv.tobytes()).hexdigest()
lapack = scipy.linalg.solve_discrete_are(ctrl.qp.ad[:6, :6], ctrl.qp.bd[:6], np.eye(6), np.eye(4))
out["lapack"] = hashlib.sha256(scipy.linalg.expm(ctrl.qp.ad).tobytes() + lapack.tobytes()).hexdigest()
print(json.dumps(out))
"""


@pytest.mark.slow
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 OpenBLAS kernels")
def test_the_qp_has_the_same_bytes_with_every_openblas_kernel(tmp_path: Path) -> None:
    """Haswell (AVX2), SkylakeX (AVX-512, where the CPU has it) and Sandybridge (AVX without AVX2), and
    the whole environment of a CPU without AVX2 and FMA (numba's code for Sandy Bridge from an empty
    cache, NumPy's baseline loops, glibc's SSE2 routines): SciPy's ``expm`` and ``solve_discrete_are``
    differ between the kernels, the QP does not."""
    from ubvms_bench.tools.cross_cpu import cpu_environment

    envs = {core: {**os.environ, "OPENBLAS_CORETYPE": core} for core in ("Haswell", "SkylakeX", "Sandybridge")}
    envs["avx_no_fma"] = cpu_environment("avx_no_fma", str(tmp_path / "numba"))
    runs = {}
    for label, env in envs.items():
        script = f"import sys; sys.path.insert(0, {str(ROOT)!r})\n" + _QP_PROBE
        res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        runs[label] = json.loads(res.stdout.strip().splitlines()[-1])
    by_kernel = {r["core"]: r for label, r in runs.items() if label != "avx_no_fma"}
    assert len(by_kernel) >= 2, {label: r["core"] for label, r in runs.items()}
    for name in ENTRANTS:
        assert len({r[name] for r in runs.values()}) == 1, name
    assert len({r["lapack"] for r in by_kernel.values()}) > 1, "SciPy's expm and DARE alike with these kernels"
