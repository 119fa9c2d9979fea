"""Small dense linear algebra and a vectorisable exp for the kernels (no allocation).

Cholesky solve (the mass matrix), matrix products and a Gauss–Jordan inverse for the task-space
analysis (4.3)–(4.5), the Jacobian's 2-norm condition number by one-sided Jacobi rotations, and
:func:`vexp`. Written by hand because they run inside the compiled loop, where numpy's calls
would allocate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import uint64

from .jit import kernel

__all__ = ["spd_solve", "matmul", "inverse", "cond2", "vexp", "vexp_array", "weighted_square_sum", "christoffel"]


# ------------------------------------------------------------------ a vectorisable exp
#
# llvmlite from PyPI has no vector math library, so ``math.exp`` in a loop stays one scalar call
# per node. ``vexp`` is exp by the textbook reduction, written so that LLVM vectorises each loop:
# x = k ln2 + r with k = round(x log₂e) and |r| ≤ ln2/2 (Cody–Waite: ln2 in two parts, so k·ln2_hi is
# exact), e^r by its Taylor polynomial to degree 13 (truncation < 5e-18 relative on |r| ≤ ln2/2),
# and 2^k built from its bits: x log₂e + 1.5·2⁵² rounds to k + 1.5·2⁵², which holds k in the low
# mantissa bits, and (k + 1023) << 52 is 2^k. Pinned to ``math.exp`` within 4e-16 relative on
# [−708, 709] (tested); arguments are clamped to that range (exp(−708) ≈ 3e-308 stands for anything
# smaller).

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_MAGIC = 6755399441055744.0  # 1.5 · 2⁵²
_MAGIC_BITS = 0x4338000000000000
_INV_FACT = (1.0, 1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720, 1.0 / 5040, 1.0 / 40320, 1.0 / 362880,
             1.0 / 3628800, 1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800)


@kernel(inline="always")
def spd_solve(A, b, L, out):
    """Solve ``A out = b`` for SPD ``A`` by Cholesky into work matrix ``L``; returns False if not SPD."""
    n = b.size
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]
    return True


@kernel(inline="always")
def matmul(A, B, C, ta):
    """``C = A @ B`` (or ``Aᵀ @ B`` with ``ta``) for small dense matrices."""
    r = A.shape[1] if ta else A.shape[0]
    k = A.shape[0] if ta else A.shape[1]
    c = B.shape[1]
    for i in range(r):
        for j in range(c):
            s = 0.0
            for l in range(k):
                s += (A[l, i] if ta else A[i, l]) * B[l, j]
            C[i, j] = s


@kernel()
def inverse(A, Ainv, W):
    """Gauss–Jordan inverse with partial pivoting (small square ``A``); False if singular."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            W[i, j] = A[i, j]
            Ainv[i, j] = 1.0 if i == j else 0.0
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(W[i, c]) > abs(W[p, c]):
                p = i
        if W[p, c] == 0.0:
            return False
        if p != c:
            for j in range(n):
                W[c, j], W[p, j] = W[p, j], W[c, j]
                Ainv[c, j], Ainv[p, j] = Ainv[p, j], Ainv[c, j]
        d = W[c, c]
        for j in range(n):
            W[c, j] /= d
            Ainv[c, j] /= d
        for i in range(n):
            if i != c:
                f = W[i, c]
                if f != 0.0:
                    for j in range(n):
                        W[i, j] -= f * W[c, j]
                        Ainv[i, j] -= f * Ainv[c, j]
    return True


@kernel()
def cond2(J, A):
    """2-norm condition number of ``J`` (m×n, m ≤ n) as σ_max/σ_min, the singular values by one-sided
    (Hestenes) Jacobi rotations of the columns of J (square) or of Jᵀ (a redundant arm's m×n J), held
    as the rows of the work matrix ``A`` (at least m×n) so that every rotation runs over contiguous memory.

    Rotating the vectors themselves, never forming JᵀJ, keeps the small singular values to
    full relative accuracy, so the result agrees with ``numpy.linalg.cond`` (LAPACK SVD) to
    round-off up to and beyond the singularity cut-off of 1e8 (tested at the boundary). The squared
    norms are computed afresh each sweep and updated exactly by each rotation within it
    (α' = α − tγ), so a pair costs two dot products, not three. A pair counts as orthogonal at
    |γ| ≤ 1e-15·√(αβ) (about 4.5 ulp): a threshold below round-off (it was 1e-16) can keep rotating
    forever — seen on one UR5 Jacobian in 200, which ran the 80-sweep cap — and the singular values
    keep their relative accuracy (1e-13 against LAPACK on those 200).
    """
    m, n = J.shape
    rows = m  # the vectors rotated: J's columns (m = n), or Jᵀ's m columns (J's rows) of length n
    size = n
    if m == n:
        for i in range(n):
            for j in range(n):
                A[j, i] = J[i, j]
    else:
        for i in range(m):
            for j in range(n):
                A[i, j] = J[i, j]
    for sweep in range(80):
        rotated = False
        for p in range(rows):
            ap = A[p, :size]
            alpha = 0.0
            for k in range(size):
                alpha += ap[k] * ap[k]
            for q in range(p + 1, rows):
                aq = A[q, :size]
                beta = 0.0
                gamma = 0.0
                for k in range(size):
                    beta += aq[k] * aq[k]
                    gamma += ap[k] * aq[k]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for k in range(size):
                    akp = ap[k]
                    akq = aq[k]
                    ap[k] = c * akp - s * akq
                    aq[k] = s * akp + c * akq
                alpha -= t * gamma  # p's squared norm after the rotation
        if not rotated:
            break
    lo = np.inf
    hi = 0.0
    for j in range(rows):
        v = 0.0
        for k in range(size):
            v += A[j, k] * A[j, k]
        v = math.sqrt(v)
        lo = min(lo, v)
        hi = max(hi, v)
    if lo <= 0.0:
        return np.inf
    return hi / lo


@kernel(fastmath={"contract"}, inline="always")
def vexp(a, count, scratch):
    """``a[:count] = exp(a[:count])`` in place; ``scratch`` (at least ``count`` float64) is work space."""
    bits = scratch.view(np.int64)
    for u in range(count):
        x = min(max(a[u], -708.0), 709.0)
        big = x * _LOG2E + _MAGIC  # k = round(x log₂e) in the low mantissa bits
        kf = big - _MAGIC
        r = (x - kf * _LN2_HI) - kf * _LN2_LO
        # the same polynomial with a shorter chain of dependent FMAs than Horner's 13: the high
        # terms by Estrin's scheme, the leading 1 + r + r²(…) last, so its rounding stays that of Horner's
        r2 = r * r
        r4 = r2 * r2
        q1 = (_INV_FACT[4] + _INV_FACT[5] * r) + r2 * (_INV_FACT[6] + _INV_FACT[7] * r)
        q2 = (_INV_FACT[8] + _INV_FACT[9] * r) + r2 * (_INV_FACT[10] + _INV_FACT[11] * r)
        q3 = _INV_FACT[12] + _INV_FACT[13] * r
        tail = q1 + r4 * (q2 + r4 * q3)
        p = 1.0 + (r + r2 * ((_INV_FACT[2] + _INV_FACT[3] * r) + r2 * tail))
        a[u] = p
        scratch[u] = big
    for u in range(count):
        bits[u] = (bits[u] - _MAGIC_BITS + 1023) << 52
    for u in range(count):
        a[u] *= scratch[u]


@kernel(fastmath={"contract"})
def vexp_array(x, out, scratch):
    """:func:`vexp` of ``x`` into ``out`` (for tests and benchmarks)."""
    for u in range(x.size):
        out[u] = x[u]
    vexp(out, x.size, scratch)


@kernel(fastmath=True)
def weighted_square_sum(m, y, lo, count):
    """``Σ_i m_i y_{lo+i}²`` over ``count`` entries, vectorised (``fastmath``: the sum may be reordered)."""
    s = 0.0
    ulo = uint64(lo)
    for i in range(uint64(0), uint64(count)):
        v = y[ulo + i]
        s += m[i] * v * v
    return s


@kernel(inline="always")
def christoffel(dD, qd, C):
    """``C_kj = Σ_i ½(∂D_kj/∂q_i + ∂D_ki/∂q_j − ∂D_ij/∂q_k) q̇_i`` from ``dD[i] = ∂D/∂q_i`` (the
    Christoffel form of C, shared by the planar and the spatial chain)."""
    n = qd.size
    for k in range(n):
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += 0.5 * (dD[i, k, j] + dD[j, k, i] - dD[k, i, j]) * qd[i]
            C[k, j] = s
