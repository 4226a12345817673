"""Arithmetic whose result is the same on every CPU: small linear algebra in a stated order of
operations, and the transcendental functions of one library, for the truth path and the flight
software (the convention is stated here, once; ``tests/test_portable.py`` holds it).

Why not numpy's ``@``, ``np.dot``, the vector ``np.linalg.norm``, ``np.linalg.inv`` or
``np.sin`` on an array:

- ``@``, ``np.dot`` and ``np.linalg.norm`` of a vector call BLAS, ``np.linalg.inv`` LAPACK:
  OpenBLAS in numpy's and scipy's wheels, built with ``DYNAMIC_ARCH``, which picks its kernels
  by the CPU when it loads (Haswell, SkylakeX, Zen, ...). The kernels differ in their use of
  fused multiply-adds and in the order of their partial sums, so one product differs in its last
  bits from one CPU to another. Measured on this project's default scenario: forcing the
  Sandybridge kernels (``OPENBLAS_CORETYPE=Sandybridge``) instead of the default moved a 2 h
  closed-loop record by 2.6 mm in range and 7e-6 rad/s in wheel speed (80 columns of 115).
- numpy dispatches its float64 ``sin``, ``cos``, ``exp``, ``log``, ``tanh`` by CPU feature level
  (X86_V3: AVX2 and FMA; X86_V4: AVX-512), and ``arctan2``, ``power``, ``arcsin``, ``tan``,
  ``sinh``, ... to an AVX-512 implementation where the CPU has it
  (``numpy.lib.introspect.opt_func_info``); the implementations differ by an ulp.

Here instead: Python floats (IEEE-754 double operations, each rounded once, never contracted into
a fused multiply-add) or numpy's element-wise multiply and add (each element one IEEE operation,
whatever the vector width), summed in index order; transcendental functions from Python's
``math`` module, which is the C library's libm, the one numba's compiled kernels call too (numba
lowers ``math.sin`` to libm's ``sin`` unless Intel's SVML is installed: ``sim.platform`` records
whether it is). What remains machine-dependent is libm itself: glibc's ``sin``, ``exp``, ``pow``
are not correctly rounded, and its x86-64 build picks an FMA variant on CPUs that have FMA, so a
CPU without FMA (before 2013) or another C library may differ by an ulp.

Costs: on 3-vectors these are as fast as numpy's calls or faster (``dot`` of two 3-vectors about
0.4 us against 1.1 us for ``float(a @ b)``); :func:`matmul` is vectorised over its outer
dimensions, for the flight software's (N, 3) x (3, J) products.
"""

from __future__ import annotations

import math

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum_k a_k b_k`` of two 1-D arrays, summed in index order."""
    s = 0.0
    for x, y in zip(a.tolist(), b.tolist(), strict=True):
        s += x * y
    return s


def norm(a: np.ndarray) -> float:
    """Euclidean norm ``sqrt(a . a)`` of a 1-D array (:func:`dot` order)."""
    s = 0.0
    for x in a.tolist():
        s += x * x
    return math.sqrt(s)


def rowdot(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Row-wise dot products ``sum_j A[:, j] B[:, j]`` of two (N, k) arrays, in ``j`` order
    (element-wise: vectorised over the rows)."""
    out = A[:, 0] * B[:, 0]
    for j in range(1, A.shape[1]):
        out = out + A[:, j] * B[:, j]
    return out


def matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M v`` for a 2-D ``M`` (n, k) and a 1-D ``v`` (k,): each row by :func:`dot`'s order."""
    vs = v.tolist()
    out = []
    for row in M.tolist():
        s = 0.0
        for x, y in zip(row, vs, strict=True):
            s += x * y
        out.append(s)
    return np.array(out)


def matTvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M^T v`` for a 2-D ``M`` (k, n) and a 1-D ``v`` (k,), without forming ``M^T``."""
    return matmul(v[None, :], M)[0]


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A B`` for 2-D ``A`` (m, k) and ``B`` (k, n): ``sum_j A[:, j] B[j, :]`` accumulated in
    ``j`` order, element-wise (vectorised over m and n, so fast for tall or wide operands)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or B.ndim != 2 or A.shape[1] != B.shape[0]:
        raise ValueError(f"matmul: shapes {A.shape} and {B.shape} do not multiply")
    out = A[:, 0:1] * B[0:1, :]
    for j in range(1, A.shape[1]):
        out += A[:, j : j + 1] * B[j : j + 1, :]
    return out


def inv3(M: np.ndarray) -> np.ndarray:
    """Inverse of a 3x3 matrix by its adjugate over the determinant (cofactor expansion along
    the first row); raises ValueError if it is singular or not finite."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(M, dtype=float).tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if det == 0.0 or not math.isfinite(det):
        raise ValueError(f"matrix is singular or not finite (det = {det!r})")
    return np.array(
        [
            [A / det, (c * h - b * i) / det, (b * f - c * e) / det],
            [B / det, (a * i - c * g) / det, (c * d - a * f) / det],
            [C / det, (b * g - a * h) / det, (a * e - b * d) / det],
        ]
    )


def solve3(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``M x = b`` for a 3x3 ``M``: Gaussian elimination with partial pivoting (the
    first row of largest magnitude in each column); raises ValueError if ``M`` is singular."""
    rows = [
        [*r, y]
        for r, y in zip(np.asarray(M, float).tolist(), np.asarray(b, float).tolist(), strict=True)
    ]
    for k in range(3):
        p = max(range(k, 3), key=lambda i: abs(rows[i][k]))
        if rows[p][k] == 0.0 or not math.isfinite(rows[p][k]):
            raise ValueError("matrix is singular or not finite")
        rows[k], rows[p] = rows[p], rows[k]
        for i in range(k + 1, 3):
            f = rows[i][k] / rows[k][k]
            for j in range(k, 4):
                rows[i][j] -= f * rows[k][j]
    x = [0.0, 0.0, 0.0]
    for i in (2, 1, 0):
        s = rows[i][3]
        for j in range(i + 1, 3):
            s -= rows[i][j] * x[j]
        x[i] = s / rows[i][i]
    return np.array(x)


def cholesky_solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``M x = b`` for a symmetric positive definite ``M`` (n x n, small): Cholesky
    ``M = L L^T`` (Golub & Van Loan 2013, Algorithm 4.2.2) and two triangular solves; raises
    ValueError if a pivot is not positive."""
    A = np.asarray(M, dtype=float).tolist()
    y = np.asarray(b, dtype=float).tolist()
    n = len(A)
    L = [[0.0] * n for _ in range(n)]
    for j in range(n):
        d = A[j][j]
        for k in range(j):
            d -= L[j][k] * L[j][k]
        if not (d > 0.0 and math.isfinite(d)):
            raise ValueError("matrix is not positive definite")
        L[j][j] = math.sqrt(d)
        for i in range(j + 1, n):
            s = A[i][j]
            for k in range(j):
                s -= L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    for i in range(n):  # L z = b
        s = y[i]
        for k in range(i):
            s -= L[i][k] * y[k]
        y[i] = s / L[i][i]
    for i in range(n - 1, -1, -1):  # L^T x = z
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k][i] * y[k]
        y[i] = s / L[i][i]
    return np.array(y)


def nnls(A: np.ndarray, b: np.ndarray, max_iter: int | None = None) -> tuple[np.ndarray, float]:
    """``(x, |A x - b|)`` minimising ``|A x - b|`` subject to ``x >= 0``: the active-set method of
    Lawson & Hanson (1974, ch. 23) on the normal equations (Bro & De Jong 1997), the algorithm of
    ``scipy.optimize.nnls`` (whose compiled code reaches LAPACK). For the small problems of the
    flight software (a thruster allocation: 6 x 12)."""
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    m, n = A.shape
    AtA = matmul(A.T, A)
    Atb = matTvec(A, b)
    tol = 10.0 * max(m, n) * np.finfo(float).eps * max(1.0, float(np.max(np.abs(AtA))))
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    w = Atb.copy()
    limit = 3 * n if max_iter is None else int(max_iter)

    def solve_passive() -> np.ndarray:
        s = np.zeros(n)
        idx = np.flatnonzero(passive)
        s[idx] = cholesky_solve(AtA[np.ix_(idx, idx)], Atb[idx])
        return s

    for _ in range(limit):
        free = ~passive
        # Done when no free variable would lower the residual, or when m columns are in use
        # (they span the data: more would be dependent, their normal equations singular).
        if not free.any() or not np.any(w[free] > tol) or passive.sum() >= m:
            break
        j = int(np.argmax(np.where(free, w, -np.inf)))
        passive[j] = True
        s = solve_passive()
        while np.any(s[passive] <= tol):
            neg = passive & (s <= tol)
            alpha = float(np.min(x[neg] / (x[neg] - s[neg])))
            x = x + alpha * (s - x)
            passive &= x > tol
            x[~passive] = 0.0
            s = solve_passive()
        x = s
        w = Atb - matvec(AtA, x)
    return x, norm(matvec(A, x) - b)


def pinv_rows(A: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse ``A^T (A A^T)^-1`` of a (3, n) matrix of full row rank
    (a wheel or thruster geometry); raises ValueError if ``A A^T`` is singular."""
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != 3:
        raise ValueError(f"pinv_rows: A must have shape (3, n), got {A.shape}")
    return matmul(A.T, inv3(matmul(A, A.T)))


def _map(f, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return np.array([f(t) for t in a.ravel().tolist()]).reshape(a.shape)


def exp(x: np.ndarray) -> np.ndarray:
    """Element-wise ``e**x`` by libm (``math.exp``)."""
    return _map(math.exp, x)


def expm1(x: np.ndarray) -> np.ndarray:
    """Element-wise ``e**x - 1`` by libm (``math.expm1``)."""
    return _map(math.expm1, x)


def log(x: np.ndarray) -> np.ndarray:
    """Element-wise natural logarithm by libm; ``-inf`` at 0 (as numpy's), NaN below."""

    def f(t: float) -> float:
        return math.log(t) if t > 0.0 else (-math.inf if t == 0.0 else math.nan)

    return _map(f, x)


def sqrt_psd2(P: np.ndarray) -> np.ndarray:
    """``U`` with ``U^T U = P`` for a symmetric positive semi-definite 2x2 ``P``: the rows are
    the eigenvectors scaled by the square roots of their eigenvalues (ascending, as
    ``np.linalg.eigh`` orders them), in closed form (negative rounding clipped to 0)."""
    (a, b), (_, c) = np.asarray(P, dtype=float).tolist()
    h = 0.5 * (a - c)
    r = math.hypot(h, b)
    mid = 0.5 * (a + c)
    lam = (max(mid - r, 0.0), max(mid + r, 0.0))
    if r == 0.0:  # a multiple of the identity: any basis
        vecs = ((1.0, 0.0), (0.0, 1.0))
    else:  # the larger eigenvalue's eigenvector (h + r, b) / |.|, the smaller's perpendicular
        if h >= 0.0:
            vx, vy = h + r, b
        else:
            vx, vy = b, r - h
        n = math.hypot(vx, vy)
        vx, vy = vx / n, vy / n
        vecs = ((-vy, vx), (vx, vy))
    return np.array([[math.sqrt(lam[k]) * v for v in vecs[k]] for k in range(2)])


def cos(x: np.ndarray) -> np.ndarray:
    """Element-wise cosine by libm (``math.cos``)."""
    return _map(math.cos, x)


def sin(x: np.ndarray) -> np.ndarray:
    """Element-wise sine by libm (``math.sin``)."""
    return _map(math.sin, x)


def arccos(x: np.ndarray) -> np.ndarray:
    """Element-wise arc cosine by libm (``math.acos``); arguments in [-1, 1]."""
    return _map(math.acos, x)


def arctan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Element-wise ``atan2(y, x)`` by libm (``math.atan2``), for arrays of one shape."""
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    if y.shape != x.shape:
        raise ValueError(f"arctan2: shapes {y.shape} and {x.shape} differ")
    vals = [math.atan2(a, b) for a, b in zip(y.ravel().tolist(), x.ravel().tolist(), strict=True)]
    return np.array(vals).reshape(y.shape)


__all__ = [
    "arccos",
    "arctan2",
    "cholesky_solve",
    "cos",
    "dot",
    "exp",
    "expm1",
    "inv3",
    "log",
    "matTvec",
    "matmul",
    "matvec",
    "nnls",
    "norm",
    "pinv_rows",
    "rowdot",
    "sin",
    "solve3",
    "sqrt_psd2",
]
