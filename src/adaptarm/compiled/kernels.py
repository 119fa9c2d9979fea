r"""numba kernels: the planar-chain plant, the paper's controller, and the RK4 closed loop.

These are the compiled twins of the readable numpy code (:mod:`adaptarm.robots.planar`,
:mod:`adaptarm.controllers.ge1997`, :mod:`adaptarm.sim.simulate`); tests pin them
together. Written by hand because they *are* the project's arithmetic: no library
offers the GL product or this closed loop.

Planar chain (covers the paper's lumped arm and :class:`~adaptarm.robots.PlanarArm`):
:math:`D = S(M_c\circ\cos\Delta)S^T + I_c`, and the Christoffel form gives the compact

.. math:: C(q,\dot q)\dot q = S c,\qquad c_k = \sum_{k'} (M_c)_{kk'}\sin(\phi_k-\phi_{k'})\,\dot\phi_{k'}^2,

(:math:`\dot\phi = S^T\dot q`), so the right-hand side never forms :math:`C`; the full
:math:`C` matrix is built only when task-space quantities are recorded.
All kernels write into caller-provided arrays: no allocation at all (hence no reference counting,
see :data:`kernel`).
"""

from __future__ import annotations

import math

import functools
from collections import namedtuple

import numpy as np
from numba import njit, uint64
from numba.core.options import DefaultOptions

#: The decorator of every kernel that never allocates: numba's reference-counting runtime (NRT)
#: off. With it on, each array view (``pw[6, :n]``, ``Mc[ep]``, …) costs an atomic increment and
#: decrement of its parent's count, and inside the RK4 loop those calls were about half of all
#: the time (profiled with ``perf``; the paper's Case 2 loop 47 ms with NRT, 20 ms without).
#: These kernels only write into caller-provided arrays, so nothing needs counting. (``_nrt`` is an
#: option numba keeps for this use; a numba without it runs the same kernels with counting.)
_NO_NRT = {"_nrt": False} if hasattr(DefaultOptions, "_nrt") else {}
kernel = functools.partial(njit, cache=True, **_NO_NRT)

# ------------------------------------------------------------------ planar chain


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
    for k in range(n):
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += 0.5 * (dD[i, k, j] + dD[j, k, i] - dD[k, i, j]) * qd[i]
            C[k, j] = s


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


#: from this many distinct nodes on, the Gaussians go through :func:`vexp` (below, one call costs more
#: than the scalar exps it would replace)
VEXP_MIN_NODES = 16


@kernel(fastmath={"contract"})
def gaussians(cent, isig, z, n, uC0, uC1, a):
    """Every distinct Gaussian node's value ``a[u] = exp(−‖z − μ_u‖² / σ_u²)`` (eq. 3.2): the D and G
    nodes read q = z[:n], the C nodes (``uC0 ≤ u < uC1``) z = [q; q̇]. Loops run over the nodes
    (centres stored one row per input coordinate), so they vectorise; ``a`` holds 2U numbers, the
    second half work space for :func:`vexp`."""
    U = cent.shape[1]
    for u in range(U):
        a[u] = 0.0
    for i in range(n):
        zi = z[i]
        for u in range(U):
            diff = cent[i, u] - zi
            a[u] += diff * diff
    for i in range(n, 2 * n):
        zi = z[i]
        for u in range(uint64(uC0), uint64(uC1)):  # unsigned: no negative-index handling, so it vectorises
            diff = cent[i, u] - zi
            a[u] += diff * diff
    for u in range(U):
        a[u] *= -isig[u]
    if U >= VEXP_MIN_NODES:
        vexp(a, U, a[U:])
    else:
        for u in range(U):
            a[u] = math.exp(a[u])


@kernel(fastmath={"contract"})
def vexp_array(x, out, scratch):
    """:func:`vexp` of ``x`` into ``out`` (for tests and benchmarks)."""
    for u in range(x.size):
        out[u] = x[u]
    vexp(out, x.size, scratch)


# ------------------------------------------------------------------ RBF + controller
#
# The kernels take their arrays in a few named structures (namedtuples, which numba compiles to
# plain structs: reading a field costs nothing). ``Controller`` is the packed controller (built by
# ``backend.pack_controller``):
#
#   cent (2n, U), isig (U,)     distinct Gaussian nodes of the D, C and G networks (eq. 3.2), one row
#                               per input coordinate (D and G nodes use the first n)
#   blk (E, 9) int              per element block: lo, base, stride, gaussians, bias, kind, k, j, mult
#                               (kind 0: D, v = ẍ_r; 1: C, v = ẋ_r; 2: G, v = 1; mult: how many
#                               identical weights the block's one stored Gaussian weight stands for)
#   gain (2, nw)                diagonal adaptation gains Γ, Q, N; the multiplicity of each stored weight
#   mats (3, m, m)              K, Λ, K⁻¹
#   ipar int                    [adapt, kpose, switching, n, m, uD0, uD1, uC0, uC1, uG0, uG1, saturation, nw]
#                               (saturation 0: none, 1: conditional, 2: augmented; nw: number of weights)
#   fpar float                  [ks, φ, σ, ν, R, δ, l_1 … l_n, λ_a, τ̄_1 … τ̄_n]: robust term, boundary
#                               layer, σ- and e-modification, projection radius (0: off), dead zone;
#                               kinematics; augmentation bandwidth and torque limits
# ``ControllerWork`` (``backend.controller_work``) is where the law writes, and its outputs:
#   sig (13, M) rows x, ẋ, e, r, ẋ_r, ẍ_r, F_x, z, τ, ones, the laws' error, the deficit δ, ΔF;
#   J (m, n); H (4, m, m) D̂, Ĉ, Ĝ and a scratch matrix; a (2U,) Gaussian values, then work space;
#   dw (nw + m_ε,) the state derivative (weights, then ε with "augmented") where no caller's array takes it.

Controller = namedtuple("Controller", ["cent", "isig", "blk", "gain", "mats", "ipar", "fpar"])
ControllerWork = namedtuple("ControllerWork", ["sig", "J", "H", "a", "dw"])

SIG_X, SIG_XDOT, SIG_E, SIG_R, SIG_XRD, SIG_XRDD, SIG_F, SIG_Z, SIG_TAU, SIG_ONE, SIG_RL, SIG_DEL, SIG_DF = range(13)


@kernel(fastmath=True)
def gl_fused(ctl, cw, w, wbase, adapt, dw, dbase):
    """One pass over all weights: ``H[kind] = [{W}ᵀ•{B}]`` (eq. 2.5, 4.14–4.16) and, if ``adapt``,
    ``dw[i] = γ_i b_i v_j r_k`` for each entry i of block (k, j) (eq. 5.6–5.8, diagonal gains), with
    the laws' error (``sig[SIG_RL]``: r, or r − ε with the error augmentation).

    The filtered signals v (ẍ_r, ẋ_r or 1) and r do not depend on the weights, so both products
    share one read of weights and bases. Indices are unsigned (no negative-index handling) so
    the block loops vectorise; ``fastmath`` lets the block sums be reordered (round-off only).
    """
    blk, gain, a, sig, H = ctl.blk, ctl.gain, cw.a, cw.sig, cw.H
    uw = uint64(wbase)
    ud = uint64(dbase)
    for e in range(blk.shape[0]):
        lo = uint64(blk[e, 0])
        base = uint64(blk[e, 1])
        stride = blk[e, 2]
        ng = uint64(blk[e, 3])
        kind = blk[e, 5]
        k = blk[e, 6]
        j = blk[e, 7]
        mult = float(blk[e, 8])
        vrow = SIG_XRDD if kind == 0 else (SIG_XRD if kind == 1 else SIG_ONE)
        f = sig[vrow, j] * sig[SIG_RL, k] if adapt else 0.0
        s = 0.0
        if stride == 1:
            for t in range(uint64(0), ng):
                at = a[base + t]
                s += w[uw + lo + t] * at
                dw[ud + lo + t] = gain[0, lo + t] * (at * f)
        else:
            b = a[base] if ng > 0 else 0.0
            acc = 0.0
            for t in range(uint64(0), ng):
                acc += w[uw + lo + t]
            s = acc * b * mult  # mult identical weights stored once (exact: they stay identical)
            bf = b * f
            for t in range(uint64(0), ng):
                dw[ud + lo + t] = gain[0, lo + t] * bf
        if blk[e, 4]:
            s += w[uw + lo + ng]
            dw[ud + lo + ng] = gain[0, lo + ng] * f
        H[kind, k, j] = s


@kernel(inline="always")
def controller_eval(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase):
    """Control law (5.4) and adaptation law (5.6)–(5.8), diagonal gains; outputs in ``sig``, ``H``, ``dw``.

    The controller's kinematics is a planar chain (lengths in ``fpar``); see :func:`controller_core`
    for the same law with x and J given (any robot).
    """
    n = ctl.ipar[3]
    chain_fk_jac(ctl.fpar[6 : 6 + n], ctl.ipar[1] != 0, q, cw.sig[SIG_X, : ctl.ipar[4]], cw.J)
    controller_core(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase)


@kernel(inline="always")
def controller_core(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase):
    """The law given the task position ``cw.sig[SIG_X]`` and Jacobian ``cw.J`` already filled in:
    joint state ``q``, ``qd``, reference ``xd``, ``vd``, ``ad``; the weights are ``w[wbase:]`` and
    their derivative goes to ``dw[dbase:]``."""
    cent, isig, blk, gain, mats, ipar, fpar = ctl
    sig, J, H, a = cw.sig, cw.J, cw.H, cw.a
    adapt = ipar[0] != 0
    switching = ipar[2]
    n = ipar[3]
    m = ipar[4]
    ks = fpar[0]
    phi_bl = fpar[1]
    for i in range(m):
        s = 0.0
        for jj in range(n):
            s += J[i, jj] * qd[jj]
        sig[SIG_XDOT, i] = s
    for i in range(m):
        sig[SIG_E, i] = xd[i] - sig[SIG_X, i]  # (5.1)
    for i in range(m):
        s1 = vd[i]
        s2 = ad[i]
        for jj in range(m):
            s1 += mats[1, i, jj] * sig[SIG_E, jj]
            s2 += mats[1, i, jj] * (vd[jj] - sig[SIG_XDOT, jj])
        sig[SIG_XRD, i] = s1  # (5.2)
        sig[SIG_XRDD, i] = s2
        sig[SIG_R, i] = s1 - sig[SIG_XDOT, i]  # (5.3)
    sat_mode = ipar[11]
    nw = uint64(blk[blk.shape[0] - 1, 0] + blk[blk.shape[0] - 1, 3] + blk[blk.shape[0] - 1, 4])
    ud = uint64(dbase)
    uw = uint64(wbase)
    if sat_mode == 2 and adapt:  # the laws' error: the augmented r − ε (ε after the weights)
        ue = uw + nw
        for i in range(m):
            sig[SIG_RL, i] = sig[SIG_R, i] - w[ue + uint64(i)]
    else:  # the laws' error: r
        for i in range(m):
            sig[SIG_RL, i] = sig[SIG_R, i]
    for i in range(n):
        sig[SIG_Z, i] = q[i]
        sig[SIG_Z, n + i] = qd[i]
    # distinct Gaussians: D and G nodes take q, C nodes take z = [q; q̇] (eq. 3.2)
    gaussians(cent, isig, sig[SIG_Z], n, ipar[7], ipar[8], a)
    gl_fused(ctl, cw, w, wbase, adapt, dw, dbase)
    for i in range(m):
        s = H[2, i, 0]
        for jj in range(m):
            s += H[0, i, jj] * sig[SIG_XRDD, jj] + H[1, i, jj] * sig[SIG_XRD, jj] + mats[0, i, jj] * sig[SIG_R, jj]
        if ks != 0.0:
            ri = sig[SIG_R, i]
            if switching == 0:
                s += ks * (1.0 if ri > 0 else (-1.0 if ri < 0 else 0.0))
            elif switching == 1:
                v = ri / phi_bl
                s += ks * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))
            else:
                s += ks * math.tanh(ri / phi_bl)
        sig[SIG_F, i] = s  # (5.4)
    for jj in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, jj] * sig[SIG_F, i]
        sig[SIG_TAU, jj] = s  # τ = Jᵀ F_x
    if not adapt:
        for i in range(uint64(0), nw):
            dw[ud + i] = 0.0
        return
    if sat_mode != 0:
        saturation_aware(ctl, cw, w, uw, nw, dw, ud)
    # robust modifications of the adaptation law (see controllers.ge1997)
    rn = 0.0
    for i in range(m):
        rn += sig[SIG_R, i] * sig[SIG_R, i]
    rn = math.sqrt(rn)
    if fpar[5] > 0.0 and rn < fpar[5]:  # dead zone on ‖r‖
        for i in range(uint64(0), nw):
            dw[ud + i] = 0.0
        return
    leak = fpar[2] + fpar[3] * rn  # σ + ν‖r‖
    if leak != 0.0:
        for i in range(uint64(0), nw):
            dw[ud + i] -= leak * gain[0, i] * w[uw + i]
    R = fpar[4]
    if R > 0.0:  # projection onto the ball ‖ŵ‖ ≤ R
        ww = 0.0
        wd = 0.0
        wgw = 0.0
        for i in range(uint64(0), nw):
            wi = w[uw + i]
            mi = gain[1, i]  # a stored weight counts as many times as it stands for
            ww += mi * wi * wi
            wd += mi * wi * dw[ud + i]
            wgw += mi * wi * gain[0, i] * wi
        if ww >= R * R and wd > 0.0 and wgw > 0.0:
            c = wd / wgw
            for i in range(uint64(0), nw):
                dw[ud + i] -= c * gain[0, i] * w[uw + i]


@kernel()
def saturation_aware(ctl, cw, w, uw, nw, dw, ud):
    """Saturation-aware adaptation (see :mod:`adaptarm.controllers.ge1997`): the deficit
    δ = τ − sat(τ, τ̄); "conditional" stops the laws of each row k with J_ki r_k δ_i > 0 for some
    saturated joint i; "augmented" writes ε̇ = λ_a (K⁻¹ΔF − ε), Jᵀ ΔF = δ, after the weights."""
    blk, mats, ipar, fpar = ctl.blk, ctl.mats, ctl.ipar, ctl.fpar
    sig, J, H = cw.sig, cw.J, cw.H
    sat_mode = ipar[11]
    n = ipar[3]
    m = ipar[4]
    lam = fpar[6 + n]
    any_sat = False
    for i in range(n):
        tm = fpar[7 + n + i]
        t = sig[SIG_TAU, i]
        d = t - tm if t > tm else (t + tm if t < -tm else 0.0)
        sig[SIG_DEL, i] = d
        any_sat |= d != 0.0
    if sat_mode == 1:
        if not any_sat:
            return
        for e in range(blk.shape[0]):
            k = blk[e, 6]
            rk = sig[SIG_R, k]
            push = False
            for i in range(n):
                push |= J[k, i] * rk * sig[SIG_DEL, i] > 0.0
            if push:
                lo = uint64(blk[e, 0])
                for t in range(uint64(0), uint64(blk[e, 3] + blk[e, 4])):
                    dw[ud + lo + t] = 0.0
        return
    # augmented: ΔF from Jᵀ ΔF = δ by Gaussian elimination with partial pivoting (m = n)
    A = H[3]
    for i in range(m):
        sig[SIG_DF, i] = 0.0
    if any_sat:
        for i in range(m):
            for jj in range(m):
                A[i, jj] = J[jj, i]
            sig[SIG_DF, i] = sig[SIG_DEL, i]
        for c in range(m):
            p = c
            for i in range(c + 1, m):
                if abs(A[i, c]) > abs(A[p, c]):
                    p = i
            if p != c:
                for jj in range(m):
                    A[c, jj], A[p, jj] = A[p, jj], A[c, jj]
                sig[SIG_DF, c], sig[SIG_DF, p] = sig[SIG_DF, p], sig[SIG_DF, c]
            piv = A[c, c]
            for i in range(c + 1, m):
                f = A[i, c] / piv
                for jj in range(c, m):
                    A[i, jj] -= f * A[c, jj]
                sig[SIG_DF, i] -= f * sig[SIG_DF, c]
        for i in range(m - 1, -1, -1):
            s = sig[SIG_DF, i]
            for jj in range(i + 1, m):
                s -= A[i, jj] * sig[SIG_DF, jj]
            sig[SIG_DF, i] = s / A[i, i]
    for i in range(m):
        s = 0.0
        for jj in range(m):
            s += mats[2, i, jj] * sig[SIG_DF, jj]
        ui = uint64(i)
        dw[ud + nw + ui] = lam * (s - w[uw + nw + ui])


@kernel()
def realtime_step_xj(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw):
    """As :func:`realtime_step`, with ``cw.sig[SIG_X]`` and ``cw.J`` filled in by the caller (e.g. Pinocchio)."""
    ctl = Controller(*ctl)
    cw = ControllerWork(*cw)
    controller_core(q, qd, xd, vd, ad, w_in, 0, ctl, cw, cw.dw, 0)
    for i in range(w_in.size):
        w_out[i] = w_in[i] + dt * cw.dw[i]


@kernel()
def realtime_step(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw):
    """One sample of the controller: τ (in ``cw.sig[SIG_TAU]``) and ``w_out = w_in + dt·ẇ`` (forward Euler).

    ``ctl`` and ``cw`` are the fields of a :class:`Controller` and a :class:`ControllerWork` as
    plain tuples: numba reads a plain tuple's type in C, a namedtuple's in Python (about 1 µs per
    call, a tenth of a UR5 step); the names are put back here.
    """
    ctl = Controller(*ctl)
    cw = ControllerWork(*cw)
    controller_eval(q, qd, xd, vd, ad, w_in, 0, ctl, cw, cw.dw, 0)
    for i in range(w_in.size):
        w_out[i] = w_in[i] + dt * cw.dw[i]


# ------------------------------------------------------------------ closed loop
#
# Plant (planar chain): Mc (E, n, n), Ic (E, n, n), wv (E, n) per payload epoch; ppar float
# [g, pose, max_cond, state_bound, l_1 … l_n, τmax_1 … τmax_n]. Plant work: pw (12, M) rows
# cos φ, sin φ, h, G, q̈, rhs, q, q̇, x, –, measured q, measured q̇; pm (12, M, M) D, L, …
# Sensor noise: nz (R + 1, 2n); row 0 = [noise_dt, on]; row 1 + ⌊t/noise_dt⌋ = [δq, δq̇].
# Reference: refc (m,) centre, refp [radius, ω, phase, axis0, axis1]; R3 (3, m) its value now.

ChainPlant = namedtuple("ChainPlant", ["Mc", "Ic", "wv", "ppar", "payload"])
Reference = namedtuple("Reference", ["refc", "refp"])
LoopWork = namedtuple("LoopWork", ["pw", "pm", "dD", "K6", "R3"])


@kernel(inline="always")
def ref_eval(t, refc, refp, xd, vd, ad):
    """Circle (radius > 0) or set-point (radius = 0), as :class:`adaptarm.references.Circle`."""
    for i in range(refc.size):
        xd[i] = refc[i]
        vd[i] = 0.0
        ad[i] = 0.0
    radius = refp[0]
    if radius != 0.0:
        omega = refp[1]
        a0 = int(refp[3])
        a1 = int(refp[4])
        th = omega * t + refp[2]
        c = math.cos(th)
        s = math.sin(th)
        xd[a0] += radius * c
        xd[a1] += radius * s
        vd[a0] = -radius * omega * s
        vd[a1] = radius * omega * c
        ad[a0] = -radius * omega * omega * c
        ad[a1] = -radius * omega * omega * s


@kernel(inline="always")
def measure(t, q, qd, nz, qm, qdm):
    """Sensor readings: the true state plus sample-and-hold seeded noise (if any)."""
    n = q.size
    if nz[0, 1] != 0.0:
        row = 1 + min(int(t / nz[0, 0]), nz.shape[0] - 2)
        for i in range(n):
            qm[i] = q[i] + nz[row, i]
            qdm[i] = qd[i] + nz[row, n + i]
    else:
        for i in range(n):
            qm[i] = q[i]
            qdm[i] = qd[i]


@kernel(inline="always")
def saturate(v, vmax):
    return vmax if v > vmax else (-vmax if v < -vmax else v)


@kernel(inline="always")
def sense_and_control(t, y, nz, ref, ctl, cw, lw, dw, dbase):
    """State ``y`` into ``pw`` (true q, q̇ in rows 6–7, measured in 10–11), the reference into ``R3``,
    then the controller on the measurements; the weight derivative goes to ``dw[dbase:]``."""
    pw, R3 = lw.pw, lw.R3
    n = ctl.ipar[3]
    for i in range(n):
        pw[6, i] = y[i]
        pw[7, i] = y[n + i]
    measure(t, pw[6, :n], pw[7, :n], nz, pw[10, :n], pw[11, :n])
    ref_eval(t, ref.refc, ref.refp, R3[0], R3[1], R3[2])
    controller_eval(pw[10, :n], pw[11, :n], R3[0], R3[1], R3[2], y, 2 * n, ctl, cw, dw, dbase)


@kernel(inline="always")
def closed_loop_rhs(t, y, ep, plant, nz, ref, ctl, cw, lw, out):
    """Closed-loop right-hand side ``[q̇, q̈, ẇ]`` at plant epoch ``ep``; returns False if D is not SPD."""
    Mc, Ic, wv, ppar = plant.Mc, plant.Ic, plant.wv, plant.ppar
    pw, pm, sig = lw.pw, lw.pm, cw.sig
    n = ctl.ipar[3]
    # the weight derivative goes straight into out[2n:]
    sense_and_control(t, y, nz, ref, ctl, cw, lw, out, 2 * n)
    q = pw[6, :n]
    qd = pw[7, :n]
    chain_dynamics(Mc[ep], Ic[ep], wv[ep], ppar[0], q, qd, pw[0, :n], pw[1, :n], pm[0, :n, :n], pw[2, :n], pw[3, :n])
    for i in range(n):
        pw[5, i] = saturate(sig[SIG_TAU, i], ppar[4 + n + i]) - pw[2, i] - pw[3, i]
    ok = spd_solve(pm[0, :n, :n], pw[5, :n], pm[1, :n, :n], pw[4, :n])
    for i in range(n):
        out[i] = qd[i]
        out[n + i] = pw[4, i]
    return ok


@kernel(inline="always")
def _matmul(A, B, C, ta):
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
def _inverse(A, Ainv, W):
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
    """2-norm condition number of square ``J`` as σ_max/σ_min, the singular values by one-sided
    (Hestenes) Jacobi rotations of J's columns in the work matrix ``A``.

    Rotating the columns of J itself, never forming JᵀJ, keeps the small singular values to
    full relative accuracy, so the result agrees with ``numpy.linalg.cond`` (LAPACK SVD) to
    round-off up to and beyond the singularity cut-off of 1e8 (tested at the boundary).
    """
    n = J.shape[0]
    for i in range(n):
        for j in range(n):
            A[i, j] = J[i, j]
    for sweep in range(80):
        rotated = False
        for p in range(n):
            for q in range(p + 1, n):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for k in range(n):
                    alpha += A[k, p] * A[k, p]
                    beta += A[k, q] * A[k, q]
                    gamma += A[k, p] * A[k, q]
                if gamma == 0.0 or abs(gamma) <= 1e-16 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for k in range(n):
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
        if not rotated:
            break
    lo = np.inf
    hi = 0.0
    for j in range(n):
        v = 0.0
        for k in range(n):
            v += A[k, j] * A[k, j]
        v = math.sqrt(v)
        lo = min(lo, v)
        hi = max(hi, v)
    if lo <= 0.0:
        return np.inf
    return hi / lo


@kernel()
def record_sample(s, t, y, ep, plant, nz, ref, ctl, cw, lw, rec, analysis):
    """Every recorded signal at one sample into row ``s`` of ``rec`` (columns: ``backend.rec_columns``).

    Work: ``pw`` (12, M) vectors, ``pm`` (12, M, M) matrices, ``dD`` (n, n, n); no allocation.
    """
    pw, pm = lw.pw, lw.pm
    n = ctl.ipar[3]
    sense_and_control(t, y, nz, ref, ctl, cw, lw, cw.dw, 0)
    q = pw[6, :n]
    qd = pw[7, :n]
    chain_dynamics(plant.Mc[ep], plant.Ic[ep], plant.wv[ep], plant.ppar[0], q, qd, pw[0, :n], pw[1, :n], pm[0, :n, :n],
                   pw[2, :n], pw[3, :n])
    record_core(s, t, y, ep, plant, ctl, cw, lw, rec, analysis)


@kernel(fastmath=True)
def weighted_square_sum(m, y, lo, count):
    """``Σ_i m_i y_{lo+i}²`` over ``count`` entries, vectorised (``fastmath``: the sum may be reordered)."""
    s = 0.0
    ulo = uint64(lo)
    for i in range(uint64(0), uint64(count)):
        v = y[ulo + i]
        s += m[i] * v * v
    return s


@kernel()
def record_core(s, t, y, ep, plant, ctl, cw, lw, rec, analysis):
    """The recording part of :func:`record_sample`, once the reference (``R3``), the controller
    (``sig``, ``H``) and the plant's ``D``, ``G`` (``pm[0]``, ``pw[3]``) are evaluated at ``(t, y)``
    — as they are right after the right-hand side's first RK4 stage, which the loop reuses.
    Without ``analysis`` the plant's task-space quantities (D_x, C_x, G_x, their norms, V_r) are
    left NaN and not computed."""
    Mc, ppar, payload = plant.Mc, plant.ppar, plant.payload
    ipar, gain = ctl.ipar, ctl.gain
    sig, H = cw.sig, cw.H
    pw, pm, dD, R3 = lw.pw, lw.pm, lw.dD, lw.R3
    n = ipar[3]
    m = ipar[4]
    q = pw[6, :n]
    qd = pw[7, :n]
    max_cond = ppar[2]
    plen = ppar[4 : 4 + n]
    pose = ppar[1] != 0.0
    x = pw[8, :m]
    Jp = pm[2, :m, :n]
    Jd = pm[3, :m, :n]
    D = pm[0, :n, :n]
    C = pm[4, :n, :n]
    chain_fk_jac(plen, pose, q, x, Jp)
    if analysis:
        chain_jdot(plen, pose, q, qd, Jd)
        chain_coriolis_matrix(Mc[ep], q, qd, pw[0, :n], pw[1, :n], dD, C)
    c = 0
    rec[s, c] = t
    c += 1
    for i in range(n):
        rec[s, c + i] = q[i]
        rec[s, c + n + i] = qd[i]
        rec[s, c + 2 * n + i] = saturate(sig[SIG_TAU, i], ppar[4 + n + i])
    c += 3 * n
    for i in range(m):
        xdot = 0.0
        for jj in range(n):
            xdot += Jp[i, jj] * qd[jj]
        rec[s, c + i] = x[i]
        rec[s, c + m + i] = xdot
        rec[s, c + 2 * m + i] = R3[0, i]
        rec[s, c + 3 * m + i] = R3[1, i]
        rec[s, c + 4 * m + i] = sig[SIG_F, i]
        rec[s, c + 5 * m + i] = sig[SIG_R, i]
        rec[s, c + 6 * m + i] = R3[0, i] - x[i]
        rec[s, c + 7 * m + i] = H[2, i, 0]
    c += 8 * m
    gx0 = c
    c += m
    nDh = 0.0
    nCh = 0.0
    nGh = 0.0
    for i in range(m):
        nGh += H[2, i, 0] ** 2
        for jj in range(m):
            nDh += H[0, i, jj] ** 2
            nCh += H[1, i, jj] ** 2
    cond = np.inf
    ok = False
    if m == n:
        cond = cond2(Jp, pm[5, :m, :m])
        if analysis and math.isfinite(cond) and cond <= max_cond:
            ok = _inverse(Jp, pm[6, :m, :m], pm[7, :m, :m])
    if ok:
        Ji = pm[6, :m, :m]
        T1 = pm[7, :n, :m]
        Dx = pm[8, :m, :m]
        _matmul(D, Ji, T1, False)  # D J⁻¹
        _matmul(Ji, T1, Dx, True)  # J⁻ᵀ D J⁻¹  (4.3)
        T2 = pm[9, :n, :n]
        _matmul(Ji, Jd, T2, False)  # J⁻¹ J̇
        T3 = pm[10, :n, :n]
        _matmul(D, T2, T3, False)
        for i in range(n):
            for jj in range(n):
                T3[i, jj] = C[i, jj] - T3[i, jj]  # C − D J⁻¹ J̇
        _matmul(T3, Ji, T1, False)
        Cx = pm[11, :m, :m]
        _matmul(Ji, T1, Cx, True)  # (4.4)
        nD = 0.0
        nC = 0.0
        nG = 0.0
        vr = 0.0
        for i in range(m):
            g = 0.0
            for l in range(n):
                g += Ji[l, i] * pw[3, l]  # J⁻ᵀ G  (4.5)
            rec[s, gx0 + i] = g
            nG += g * g
            for jj in range(m):
                dij = 0.5 * (Dx[i, jj] + Dx[jj, i])
                nD += dij * dij
                nC += Cx[i, jj] * Cx[i, jj]
                vr += sig[SIG_R, i] * dij * sig[SIG_R, jj]
        nD = math.sqrt(nD)
        nC = math.sqrt(nC)
        nG = math.sqrt(nG)
        vr *= 0.5
    else:
        nD = np.nan
        nC = np.nan
        nG = np.nan
        vr = np.nan
        for i in range(m):
            rec[s, gx0 + i] = np.nan
    ww = weighted_square_sum(gain[1], y, 2 * n, ipar[12])  # the weights, not ε; each as often as it stands for
    rec[s, c + 0] = nD
    rec[s, c + 1] = math.sqrt(nDh)
    rec[s, c + 2] = nC
    rec[s, c + 3] = math.sqrt(nCh)
    rec[s, c + 4] = nG
    rec[s, c + 5] = math.sqrt(nGh)
    rec[s, c + 6] = vr
    rec[s, c + 7] = math.sqrt(ww)
    rec[s, c + 8] = payload[ep]
    rec[s, c + 9] = cond


@kernel()
def closed_loop_rk4(y, seg, record_every, analysis, plant, nz, ref, ctl, cw, lw, rec, cur, budget):
    """RK4 closed loop over event-separated segments ``seg`` (rows t0, t1, steps), recording every
    ``record_every``-th step into ``rec`` in place (with the plant's task-space ``analysis`` or
    without it; the final sample always has it): ``plant`` (a :class:`ChainPlant`, one epoch per
    segment) under the controller ``ctl`` (:class:`Controller`, work ``cw``), sensors with noise
    ``nz``, reference ``ref``; ``lw`` the loop's work arrays.

    Returns ``(status, t_stop, samples, steps)``: status 0 success, 1 non-finite, 2 state bound
    exceeded, 3 mass matrix not positive definite, 4 paused after ``budget`` steps. ``y`` holds the
    last good state. ``cur`` (int64: segment, step in it, samples, steps so far, sample pending)
    is where the loop starts and, when paused, where it stopped: calling again with the same
    arrays continues exactly where it left off (the caller checks for Ctrl-C and reports progress
    between calls; the result does not depend on ``budget``, tested).
    """
    n = ctl.ipar[3]
    N = y.size
    state_bound = plant.ppar[3]
    K6 = lw.K6
    k1 = K6[0]
    k2 = K6[1]
    k3 = K6[2]
    k4 = K6[3]
    yt = K6[4]
    yn = K6[5]
    nseg = seg.shape[0]
    sg0 = cur[0]
    s = cur[2]
    gstep = cur[3]
    pending = cur[4] != 0  # the current (t, y) is to be recorded, from the next first RK4 stage
    done = 0
    for sg in range(sg0, nseg):
        t0 = seg[sg, 0]
        t1 = seg[sg, 1]
        steps = int(seg[sg, 2])
        hh = (t1 - t0) / steps
        for i in range(cur[1] if sg == sg0 else 0, steps):
            t = t0 + i * hh
            if done >= budget:
                cur[0] = sg
                cur[1] = i
                cur[2] = s
                cur[3] = gstep
                cur[4] = 1 if pending else 0
                return 4, t, s, gstep
            done += 1
            ok = closed_loop_rhs(t, y, sg, plant, nz, ref, ctl, cw, lw, k1)
            if pending:
                record_core(s, t, y, sg, plant, ctl, cw, lw, rec, analysis)
                s += 1
                pending = False
            for jj in range(N):
                yt[jj] = y[jj] + 0.5 * hh * k1[jj]
            ok &= closed_loop_rhs(t + 0.5 * hh, yt, sg, plant, nz, ref, ctl, cw, lw, k2)
            for jj in range(N):
                yt[jj] = y[jj] + 0.5 * hh * k2[jj]
            ok &= closed_loop_rhs(t + 0.5 * hh, yt, sg, plant, nz, ref, ctl, cw, lw, k3)
            for jj in range(N):
                yt[jj] = y[jj] + hh * k3[jj]
            ok &= closed_loop_rhs(t + hh, yt, sg, plant, nz, ref, ctl, cw, lw, k4)
            bad = False
            for jj in range(N):
                v = y[jj] + (hh / 6.0) * (k1[jj] + 2.0 * k2[jj] + 2.0 * k3[jj] + k4[jj])
                yn[jj] = v
                bad |= not (abs(v) < np.inf)  # NaN or inf; an OR reduction vectorises
            gstep += 1
            t_now = t1 if i == steps - 1 else t0 + (i + 1) * hh
            if not ok:
                return 3, t_now, s, gstep
            if bad:
                return 1, t_now, s, gstep
            big = 0.0
            for jj in range(2 * n):
                v = abs(yn[jj])
                if v > big:
                    big = v
            if big > state_bound:
                return 2, t_now, s, gstep
            for jj in range(N):
                y[jj] = yn[jj]
            if i == steps - 1:
                break
            if gstep % record_every == 0:
                pending = True
        pending = True  # the segment's end, recorded with the next epoch's plant
    ep = nseg - 1
    record_sample(s, seg[nseg - 1, 1], y, ep, plant, nz, ref, ctl, cw, lw, rec, True)
    s += 1
    return 0, 0.0, s, gstep
