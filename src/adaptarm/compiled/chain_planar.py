r"""The planar serial chain in compiled form: kinematics, J̇, D, C q̇, G and the full C.

The compiled twin of :class:`adaptarm.robots.PlanarArm` and the paper's lumped arm
(:mod:`adaptarm.robots.planar`, :mod:`adaptarm.robots.two_link`; tests pin them together):
:math:`D = S(M_c\circ\cos\Delta)S^T + I_c`, and the Christoffel form gives the compact

.. math:: C(q,\dot q)\dot q = S c,\qquad c_k = \sum_{k'} (M_c)_{kk'}\sin(\phi_k-\phi_{k'})\,\dot\phi_{k'}^2,

(:math:`\dot\phi = S^T\dot q`), so the right-hand side never forms :math:`C`; the full :math:`C`
matrix is built only when task-space quantities are recorded.
"""

from __future__ import annotations

import math

from .jit import kernel
from .linalg import christoffel

__all__ = ["chain_angles", "chain_fk_jac", "chain_jdot", "chain_dynamics", "chain_coriolis_matrix"]


@kernel(inline="always")
def chain_angles(q, phi, phid, qd):
    s = 0.0
    sd = 0.0
    for k in range(q.size):
        s += q[k]
        sd += qd[k]
        phi[k] = s
        phid[k] = sd


@kernel(inline="always")
def chain_fk_jac(lengths, pose, q, x, J):
    """Task position ``x`` and Jacobian ``J`` (m × n) of a planar chain.

    ``J[:, j] = Σ_{k ≥ j} l_k (−sin φ_k, cos φ_k)``: one sine and cosine per link, then suffix sums.
    """
    n = q.size
    phi = 0.0
    px = 0.0
    py = 0.0
    for k in range(n):
        phi += q[k]
        c = math.cos(phi)
        s = math.sin(phi)
        px += lengths[k] * c
        py += lengths[k] * s
        J[0, k] = -lengths[k] * s
        J[1, k] = lengths[k] * c
        if pose:
            J[2, k] = 1.0
    x[0] = px
    x[1] = py
    if pose:
        x[2] = phi
    for j in range(n - 2, -1, -1):
        J[0, j] += J[0, j + 1]
        J[1, j] += J[1, j + 1]


@kernel()
def chain_jdot(lengths, pose, q, qd, Jd):
    """``J̇[:, j] = Σ_{k ≥ j} −l_k φ̇_k (cos φ_k, sin φ_k)``."""
    n = q.size
    phi = 0.0
    phid = 0.0
    for k in range(n):
        phi += q[k]
        phid += qd[k]
        Jd[0, k] = -lengths[k] * math.cos(phi) * phid
        Jd[1, k] = -lengths[k] * math.sin(phi) * phid
        if pose:
            Jd[2, k] = 0.0
    for j in range(n - 2, -1, -1):
        Jd[0, j] += Jd[0, j + 1]
        Jd[1, j] += Jd[1, j + 1]


@kernel(inline="always")
def chain_dynamics(Mc, Ic, w, g, q, qd, phi, phid, D, h, G):
    """``D(q)``, ``h = C(q, q̇) q̇`` and ``G(q)`` of a planar chain (in place).

    With ``c_k = cos φ_k``, ``s_k = sin φ_k`` (one each per link): ``cos(φ_k − φ_k') = c_k c_k' + s_k s_k'``
    and ``sin(φ_k − φ_k') = s_k c_k' − c_k s_k'``; ``D = S (M_c ∘ cos Δ) Sᵀ + I_c`` is then two
    suffix sums, ``h = S c`` with ``c_k = Σ_k' (M_c)_{kk'} sin(φ_k − φ_k') φ̇_k'²``, ``G = g S (w ∘ c)``.
    ``phi``/``phid`` receive cos φ and sin φ here (work arrays).
    """
    n = q.size
    a = 0.0
    for k in range(n):
        a += q[k]
        phi[k] = math.cos(a)
        phid[k] = math.sin(a)
    # X = Mc ∘ cos Δ into D, then suffix sums over columns and rows
    for k in range(n):
        for kk in range(n):
            D[k, kk] = Mc[k, kk] * (phi[k] * phi[kk] + phid[k] * phid[kk])
    for k in range(n):
        for l in range(n - 2, -1, -1):
            D[k, l] += D[k, l + 1]
    for j in range(n - 2, -1, -1):
        for l in range(n):
            D[j, l] += D[j + 1, l]
    for j in range(n):
        for l in range(n):
            D[j, l] += Ic[j, l]
    # h and G: per-link terms, then suffix sums
    for k in range(n):
        ck = 0.0
        vd = 0.0
        for kk in range(n):
            vd += qd[kk]
            ck += Mc[k, kk] * (phid[k] * phi[kk] - phi[k] * phid[kk]) * vd * vd
        h[k] = ck
        G[k] = g * w[k] * phi[k]
    for j in range(n - 2, -1, -1):
        h[j] += h[j + 1]
        G[j] += G[j + 1]


@kernel()
def chain_coriolis_matrix(Mc, q, qd, phi, phid, dD, C):
    """Full Christoffel ``C(q, q̇)`` (for recording task-space quantities only)."""
    n = q.size
    chain_angles(q, phi, phid, qd)
    # B = −Mc ∘ sin Δ, kept in C until C itself is formed (one sine per pair of links)
    for k in range(n):
        for kk in range(n):
            C[k, kk] = -Mc[k, kk] * math.sin(phi[k] - phi[kk]) if k != kk else 0.0
    # dD[l, j, m] = sum_{k>=j, k'>=m} B[k, k'] ([l<=k] - [l<=k'])
    for l in range(n):
        for j in range(n):
            for m in range(n):
                s = 0.0
                for k in range(j, n):
                    for kk in range(m, n):
                        sel = (1.0 if l <= k else 0.0) - (1.0 if l <= kk else 0.0)
                        if sel != 0.0:
                            s += C[k, kk] * sel
                dD[l, j, m] = s
    christoffel(dD, qd, C)
