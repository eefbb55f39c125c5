"""Dense float64 linear algebra with the same bits on every CPU: the MPCs' set-up (``baselines.mpc``).

``scipy.linalg.expm``, ``solve_discrete_are`` and ``null_space`` and ``np.linalg.inv``, ``solve`` and
``@`` go through OpenBLAS and LAPACK, whose kernel is picked per CPU and rounds differently, so the
MPC's condensed QP, and the episodes behind it, differed in their last bits between CPUs
(docs/leaderboard.md, "Rounding"). Here every value comes from ``+ - * /``, ``sqrt`` and comparisons
in a fixed order (numba's default IEEE arithmetic: no reassociation, no fused multiply-add), as in
``baselines.controllers.row_products`` and ``ubvms_gym.sim.flippers.pseudo_inverse``:

- ``matmul``: each entry a sum over the inner index in index order (``row_products``' order).
- ``solve``, ``inv``: Gauss-Jordan elimination with partial pivoting (the first largest pivot).
- ``expm``: scaling and squaring of a Taylor series. ``A`` is scaled by ``2^-s``, the least ``s >= 0``
  with ``|A 2^-s|_1 <= 1``, the series summed to degree ``TAYLOR_TERMS = 18`` by Horner's rule, and
  squared ``s`` times. For ``|X|_1 <= 1`` the series' remainder is at most
  ``sum_{k > 18} 1/k! < 1.06 / 19! < 8.7e-18``, and ``|e^X|_1 >= e^-1``, so the truncation is below
  ``2.4e-17`` relative, a fifth of float64's unit roundoff (``1.1e-16``).
- ``solve_discrete_are``: the structure-preserving doubling algorithm (Chu, Fan and Lin 2005), to the
  first iterate whose update of ``X`` is at most ``eps |X|_1`` (1-norms, ``eps = 2^-52``), at most
  ``SDA_ITERATIONS``; its DARE residual is checked.
- ``null_space``: the 1-dim null space of a (3, 4) matrix of rank 3 from its signed 3x3 minors.

Against SciPy and NumPy they agree to about 1e-13 relative on the MPCs' matrices
(``tests/test_portable_linalg.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Terms of ``expm``'s Taylor series (module docstring: the truncation is below 2.4e-17 relative).
TAYLOR_TERMS = 18
#: The doubling iterations ``solve_discrete_are`` takes at most (it converges quadratically).
SDA_ITERATIONS = 100
#: The relative DARE residual (1-norms, against ``|Q|_1 + |A^T X A|_1``) above which a solution is refused:
#: the doubling loses accuracy for a cheap control (``R`` tiny against ``B^T Q B``; for the MPCs' model
#: from about ``r = 1e-8``), where SciPy's Schur method does not.
DARE_RESIDUAL = 1e-12
_EPS = 2.0**-52


@njit(cache=True)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a b`` (n, m) of C-contiguous ``a`` (n, k), ``b`` (k, m): sums over k in index order."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for r in range(n):
        for i in range(k):
            x = a[r, i]
            for c in range(m):  # independent sums, one per column: vectorised without reordering any
                out[r, c] += x * b[i, c]
    return out


@njit(cache=True)
def _norm1(a: np.ndarray) -> float:
    """The 1-norm (largest column sum of ``|a|``) of ``a`` (n, m); NaN if an entry is."""
    best = 0.0
    for c in range(a.shape[1]):
        s = 0.0
        for r in range(a.shape[0]):
            s += abs(a[r, c])
        if s != s:  # NaN: sticky, so the callers' ``not norm < inf`` guards see it
            return s
        if s > best:
            best = s
    return best


@njit(cache=True)
def _solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(a^-1 b (n, m), ok)`` for ``a`` (n, n), ``b`` (n, m) by Gauss-Jordan with partial pivoting;
    ``ok`` False if a pivot is zero or not finite. Plain loops (array expressions compile slowly)."""
    n, m = a.shape[0], b.shape[1]
    g = np.empty((n, n + m))  # [a | b], reduced to [I | a^-1 b]
    for i in range(n):
        for j in range(n):
            g[i, j] = a[i, j]
        for j in range(m):
            g[i, n + j] = b[i, j]
    ok = True
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(g[i, c]) > abs(g[piv, c]):
                piv = i
        p = abs(g[piv, c])
        if not (p > 0.0 and p < np.inf):
            ok = False
            break
        for j in range(n + m):
            t = g[c, j]
            g[c, j] = g[piv, j]
            g[piv, j] = t
        d = g[c, c]
        for j in range(c, n + m):
            g[c, j] = g[c, j] / d
        for i in range(n):
            f = g[i, c]
            if i != c and f != 0.0:
                for j in range(c, n + m):
                    g[i, j] = g[i, j] - f * g[c, j]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            out[i, j] = g[i, n + j]
    return out, ok


@njit(cache=True)
def _combine(a: np.ndarray, b: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """``alpha a + beta b`` (n, m) of ``a``, ``b`` (n, m), entry by entry (``a`` alone if ``beta`` is 0)."""
    out = np.empty(a.shape)
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[i, j] = alpha * a[i, j] + beta * b[i, j] if beta != 0.0 else alpha * a[i, j]
    return out


@njit(cache=True)
def _transpose(a: np.ndarray) -> np.ndarray:
    """``a^T`` (m, n) of ``a`` (n, m), C-contiguous."""
    out = np.empty((a.shape[1], a.shape[0]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[j, i] = a[i, j]
    return out


@njit(cache=True)
def _columns(a: np.ndarray, start: int, stop: int) -> np.ndarray:
    """``a[:, start:stop]`` as a C-contiguous copy."""
    out = np.empty((a.shape[0], stop - start))
    for i in range(a.shape[0]):
        for j in range(start, stop):
            out[i, j - start] = a[i, j]
    return out


@njit(cache=True)
def _expm(a: np.ndarray) -> np.ndarray:
    """``e^a`` (n, n) by scaling and squaring of ``TAYLOR_TERMS`` Taylor terms (module docstring)."""
    n = a.shape[0]
    norm = _norm1(a)
    if not norm < np.inf:
        return _combine(a, a, np.nan, 0.0)
    s, scale = 0, 1.0
    while norm * scale > 1.0:
        s, scale = s + 1, scale * 0.5  # powers of two: the scaling is exact
    x = _combine(a, a, scale, 0.0)
    t = _combine(a, a, 0.0, 0.0)  # Horner: T = I + X/k T for k = N, ..., 1
    for i in range(n):
        t[i, i] = 1.0
    for k in range(TAYLOR_TERMS, 0, -1):
        t = _matmul(x, t)
        for i in range(n):
            for j in range(n):
                t[i, j] = t[i, j] / k
            t[i, i] += 1.0
    for _ in range(s):
        t = _matmul(t, t)
    return t


@njit(cache=True)
def _sym(a: np.ndarray) -> np.ndarray:
    """``(a + a^T) / 2`` of ``a`` (n, n)."""
    return _combine(a, _transpose(a), 0.5, 0.5)


@njit(cache=True)
def _sda(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, int]:
    """``(X (n, n), status)`` of the DARE (``solve_discrete_are``) by doubling; status 0 converged, 1 a
    singular or non-finite step, 2 no convergence within ``SDA_ITERATIONS``."""
    n = a.shape[0]
    rinv_bt, ok = _solve(r, _transpose(b))
    if not ok:
        return q.copy(), 1
    ak, gk, hk = a.copy(), _sym(_matmul(b, rinv_bt)), _sym(q)
    rhs = np.empty((n, 2 * n))
    for _ in range(SDA_ITERATIONS):
        w = _matmul(gk, hk)
        for i in range(n):
            w[i, i] += 1.0
            for j in range(n):
                rhs[i, j], rhs[i, n + j] = ak[i, j], gk[i, j]
        y, ok = _solve(w, rhs)  # W^-1 [A_k | G_k]
        if not ok:
            return hk, 1
        akt, y1, y2 = _transpose(ak), _columns(y, 0, n), _columns(y, n, 2 * n)
        h_next = _sym(_combine(hk, _matmul(_matmul(akt, hk), y1), 1.0, 1.0))
        gk = _sym(_combine(gk, _matmul(_matmul(ak, y2), akt), 1.0, 1.0))
        ak = _matmul(ak, y1)
        step = _norm1(_combine(h_next, hk, 1.0, -1.0))
        hk = h_next
        if not step < np.inf:
            return hk, 1
        if step <= _EPS * _norm1(hk):
            return hk, 0
    return hk, 2


@njit(cache=True)
def _dare_residual(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, x: np.ndarray) -> float:
    """``|A^T X A - X - A^T X B (R + B^T X B)^-1 B^T X A + Q|_1 / (|Q|_1 + |A^T X A|_1)``; inf if singular."""
    at, bt = _transpose(a), _transpose(b)
    atxa = _matmul(_matmul(at, x), a)
    btxa = _matmul(_matmul(bt, x), a)
    k, ok = _solve(_combine(r, _matmul(_matmul(bt, x), b), 1.0, 1.0), btxa)
    if not ok:
        return np.inf
    res = _combine(_combine(_combine(atxa, x, 1.0, -1.0), _matmul(_transpose(btxa), k), 1.0, -1.0), q, 1.0, 1.0)
    return _norm1(res) / (_norm1(q) + _norm1(atxa))


@njit(cache=True)
def _null_vector(b: np.ndarray) -> np.ndarray:
    """``n`` (4,) with ``n_j = (-1)^(j+1) det(b without column j)`` for ``b`` (3, 4), unnormalised."""
    out = np.empty(4)
    for j in range(4):
        c = [k for k in range(4) if k != j]
        det = (
            b[0, c[0]] * (b[1, c[1]] * b[2, c[2]] - b[1, c[2]] * b[2, c[1]])
            - b[0, c[1]] * (b[1, c[0]] * b[2, c[2]] - b[1, c[2]] * b[2, c[0]])
            + b[0, c[2]] * (b[1, c[0]] * b[2, c[1]] - b[1, c[1]] * b[2, c[0]])
        )
        out[j] = det if j % 2 else -det
    return out


def _f64(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array."""
    return np.ascontiguousarray(a, dtype=np.float64)


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` (n, m) of ``a`` (n, k) and ``b`` (k, m), float64; the bytes of ``row_products(a, b.T)``."""
    aa, bb = _f64(a), _f64(b)
    if aa.ndim != 2 or bb.ndim != 2 or aa.shape[1] != bb.shape[0]:
        raise ValueError(f"matmul: a must be (n, k) and b (k, m), got {aa.shape} and {bb.shape}")
    return np.asarray(_matmul(aa, bb))


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a x = b`` for ``a`` (n, n) and ``b`` (n,) or (n, m) (x has b's shape), float64.

    Raises ``np.linalg.LinAlgError`` if a pivot is zero (``a`` singular to working precision) or an entry
    of ``x`` is not finite.
    """
    aa, bb = _f64(a), _f64(b)
    if aa.ndim != 2 or aa.shape[0] != aa.shape[1] or bb.ndim not in (1, 2) or bb.shape[0] != aa.shape[0]:
        raise ValueError(f"solve: a must be (n, n) and b (n,) or (n, m), got {aa.shape} and {bb.shape}")
    if not (np.isfinite(aa).all() and np.isfinite(bb).all()):
        bad = int(np.flatnonzero(~np.isfinite(np.concatenate([aa.ravel(), bb.ravel()])))[0])
        name, shape, flat = ("a", aa.shape, bad) if bad < aa.size else ("b", bb.shape, bad - aa.size)
        where = f"{name}{tuple(int(i) for i in np.unravel_index(flat, shape))}"
        raise np.linalg.LinAlgError(f"solve: {where} is not finite")
    x, ok = _solve(aa, bb.reshape(aa.shape[0], -1))
    if not (ok and np.isfinite(x).all()):
        raise np.linalg.LinAlgError(f"solve: the {aa.shape[0]}x{aa.shape[0]} matrix is singular to working precision")
    return np.asarray(x).reshape(bb.shape)


def inv(a: np.ndarray) -> np.ndarray:
    """``a^-1`` (n, n) of ``a`` (n, n), float64 (``solve(a, I)``); raises ``np.linalg.LinAlgError`` if singular."""
    if np.ndim(a) != 2:
        raise ValueError(f"inv: a must be (n, n), got {np.shape(a)}")
    return solve(a, np.eye(np.shape(a)[0]))


def expm(a: np.ndarray) -> np.ndarray:
    """The matrix exponential ``e^a`` (n, n) of ``a`` (n, n), float64 (module docstring); NaN if ``a``
    has a non-finite entry."""
    aa = _f64(a)
    if aa.ndim != 2 or aa.shape[0] != aa.shape[1]:
        raise ValueError(f"expm: a must be (n, n), got {aa.shape}")
    return np.asarray(_expm(aa))


def solve_discrete_are(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The stabilising ``X`` (n, n) of ``X = A^T X A - A^T X B (R + B^T X B)^-1 B^T X A + Q`` for ``a``
    (n, n), ``b`` (n, m), ``q`` (n, n) symmetric >= 0, ``r`` (m, m) symmetric > 0 (SciPy's argument order).

    Doubling (module docstring), symmetric by construction. Raises ``np.linalg.LinAlgError`` if a step
    is singular or not finite, if it does not converge, or if the relative residual exceeds ``DARE_RESIDUAL``.
    """
    aa, bb, qq, rr = _f64(a), _f64(b), _f64(q), _f64(r)
    if bb.ndim != 2:
        raise ValueError(f"solve_discrete_are: b must be (n, m), got {bb.shape}")
    n, m = bb.shape
    if aa.shape != (n, n) or qq.shape != (n, n) or rr.shape != (m, m):
        raise ValueError(f"solve_discrete_are: shapes {aa.shape}, {bb.shape}, {qq.shape}, {rr.shape}")
    for name, arr in (("a", aa), ("b", bb), ("q", qq), ("r", rr)):
        if not np.isfinite(arr).all():
            raise np.linalg.LinAlgError(f"solve_discrete_are: {name} has a non-finite entry")
    x, status = _sda(aa, bb, qq, rr)
    if status:
        why = f"did not converge in {SDA_ITERATIONS} iterations" if status == 2 else "met a singular or non-finite step"
        raise np.linalg.LinAlgError(f"solve_discrete_are: the doubling {why}")
    residual = _dare_residual(aa, bb, qq, rr, x)
    if not residual <= DARE_RESIDUAL:
        raise np.linalg.LinAlgError(
            f"solve_discrete_are: relative residual {residual:.2e} above DARE_RESIDUAL = {DARE_RESIDUAL:g}"
        )
    return np.asarray(x)


def null_space(b: np.ndarray) -> np.ndarray:
    """An orthonormal basis (4, 1) of the null space of ``b`` (3, 4) of rank 3: its signed 3x3 minors
    ``n_j = (-1)^(j+1) det(b without column j)``, divided by their norm (for the nominal allocation, SciPy's
    sign). Raises ``np.linalg.LinAlgError`` for a rank below 3 (the minors' norm below 1e-12 of the product
    of the rows' norms, their bound)."""
    bb = _f64(b)
    if bb.shape != (3, 4):
        raise ValueError(f"null_space: b must be (3, 4), got {bb.shape}")
    if not np.isfinite(bb).all():
        raise np.linalg.LinAlgError("null_space: b has a non-finite entry")
    v = np.asarray(_null_vector(bb))
    norm = math.sqrt(math.fsum(float(x) * float(x) for x in v))
    if not norm > 1e-12 * math.prod(math.sqrt(math.fsum(float(x) * float(x) for x in row)) for row in bb):
        raise np.linalg.LinAlgError("null_space: b has rank below 3")
    return (v / norm).reshape(4, 1)


__all__ = ["DARE_RESIDUAL", "SDA_ITERATIONS", "TAYLOR_TERMS", "expm", "inv", "matmul", "null_space", "solve",
           "solve_discrete_are"]  # fmt: skip
