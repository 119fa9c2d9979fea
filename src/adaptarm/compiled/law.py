"""The paper's controller in compiled form: Gaussians (3.2), GL products (2.5, 4.14–4.16), the
control law (5.4) and the adaptation laws (5.6)–(5.8) with their robust and saturation-aware
modifications — the twin of :meth:`adaptarm.controllers.RBFTaskSpaceController.evaluate`, pinned to
it by the tests. Parameters are read by the named indices of :mod:`adaptarm.compiled.spec`.
"""

from __future__ import annotations

import math

from numba import uint64

from .arena import unpack_chain, unpack_chain_work, unpack_controller, unpack_work
from .chain_planar import chain_fk_jac
from .chain_spatial import spatial_forward, spatial_task
from .jit import kernel
from .linalg import spd_solve, vexp
from .spec import (
    BLK_BASE,
    BLK_BIAS,
    BLK_J,
    BLK_K,
    BLK_KIND,
    BLK_LO,
    BLK_MULT,
    BLK_NG,
    BLK_STRIDE,
    CON_BARRIER,
    CON_FUNNEL,
    FP_AUG,
    FP_CON_CLIP,
    FP_CON_GAIN,
    FP_DEAD_ZONE,
    FP_KAPPA,
    FP_KS,
    FP_LAMF,
    FP_LAMM,
    FP_LENGTHS,
    FP_NU,
    FP_PHI,
    FP_RADIUS,
    FP_SIGMA,
    H_NSA,
    H_NSL,
    IP_ADAPT,
    IP_BLOCK_GAIN,
    IP_COMPOSITE,
    IP_CON,
    IP_KPOSE,
    IP_M,
    IP_MEMORY,
    IP_N,
    IP_NREARM,
    IP_NULL,
    IP_NWD,
    IP_SATURATION,
    IP_SWITCHING,
    IP_UC0,
    IP_UC1,
    MAT_K,
    MAT_KINV,
    MAT_LAMBDA,
    SAT_AUGMENTED,
    SAT_CONDITIONAL,
    SAT_NONE,
    SIG_CLK,
    SIG_DEL,
    SIG_DF,
    SIG_E,
    SIG_F,
    SIG_NSB,
    SIG_NSC,
    SIG_NSY,
    SIG_ONE,
    SIG_PRED,
    SIG_R,
    SIG_RL,
    SIG_T0,
    SIG_TAU,
    SIG_X,
    SIG_XDOT,
    SIG_XRD,
    SIG_XRDD,
    SIG_Z,
    SWITCH_SAT,
    SWITCH_SIGN,
)

__all__ = ["gaussians", "gl_fused", "controller_eval", "controller_core", "saturation_aware", "null_space_torque",
           "realtime_step_xj", "realtime_step", "realtime_step_spatial", "realtime_core", "gl_euler", "composite_terms", "composite_memory", "ARENA_CONTROLLER", "ARENA_WORK", "ARENA_CHAIN", "ARENA_CHAIN_WORK", "VEXP_MIN_NODES"]


#: from this many distinct nodes on, the Gaussians go through :func:`~adaptarm.compiled.linalg.vexp` (below,
#: one call costs more than the scalar exps it would replace)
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


@kernel(inline="always")
def block_fields(blk, e):
    """Element block ``e``'s columns (``BLK``): its first weight, first node, stride, nodes, the kind of its
    network, its row k and column j, the multiplicity of its stored weight (indices unsigned)."""
    return (uint64(blk[e, BLK_LO]), uint64(blk[e, BLK_BASE]), blk[e, BLK_STRIDE], uint64(blk[e, BLK_NG]),
            blk[e, BLK_KIND], blk[e, BLK_K], blk[e, BLK_J], float(blk[e, BLK_MULT]))


@kernel(inline="always")
def signal_row(kind):
    """The ``sig`` row of the signal v each network's products and laws multiply: ẍ_r for D̂_x (4.14,
    5.6), ẋ_r for Ĉ_x (4.15, 5.7), 1 for Ĝ_x (4.16, 5.8)."""
    return SIG_XRDD if kind == 0 else (SIG_XRD if kind == 1 else SIG_ONE)


@kernel(fastmath=True)
def gl_fused(ctl, cw, w, wbase, adapt, dw, dbase):
    """One pass over all weights: ``H[kind] = [{W}ᵀ•{B}]`` (eq. 2.5, 4.14–4.16) and, if ``adapt``,
    ``dw[i] = γ_i b_i v_j r_k`` for each entry i of block (k, j) (eq. 5.6–5.8, diagonal gains), with
    the laws' error (``sig[SIG_RL]``: r, or r − ε with the error augmentation).

    The filtered signals v (ẍ_r, ẋ_r or 1) and r do not depend on the weights, so both products
    share one read of weights and bases. Indices are unsigned (no negative-index handling) so
    the block loops vectorise; ``fastmath`` lets the block sums be reordered (round-off only). With
    one gain per block (``IP_BLOCK_GAIN``) the gain is read once a block, not once a weight (the same
    numbers: a third less memory read in the pass).
    """
    blk, gain, a, sig, H = ctl.blk, ctl.gain, cw.a, cw.sig, cw.H
    uw = uint64(wbase)
    ud = uint64(dbase)
    one_gain = ctl.ipar[IP_BLOCK_GAIN] != 0
    for e in range(blk.shape[0]):
        lo, base, stride, ng, kind, k, j, mult = block_fields(blk, e)
        vrow = signal_row(kind)
        f = sig[vrow, j] * sig[SIG_RL, k] if adapt else 0.0
        s = 0.0
        if stride == 1 and one_gain:
            g = gain[0, lo]
            for t in range(uint64(0), ng):
                at = a[base + t]
                s += w[uw + lo + t] * at
                dw[ud + lo + t] = g * (at * f)
        elif stride == 1:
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
        if blk[e, BLK_BIAS]:
            s += w[uw + lo + ng]
            dw[ud + lo + ng] = gain[0, lo + ng] * f
        H[kind, k, j] = s


@kernel(inline="always")
def controller_eval(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase):
    """Control law (5.4) and adaptation law (5.6)–(5.8), diagonal gains; outputs in ``sig``, ``H``, ``dw``.

    The controller's kinematics is a planar chain (lengths in ``fpar``); see :func:`controller_core`
    for the same law with x and J given (any robot).
    """
    n = ctl.ipar[IP_N]
    chain_fk_jac(ctl.fpar[FP_LENGTHS : FP_LENGTHS + n], ctl.ipar[IP_KPOSE] != 0, q, cw.sig[SIG_X, : ctl.ipar[IP_M]], cw.J)
    controller_core(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase)


@kernel(inline="always")
def controller_core(q, qd, xd, vd, ad, w, wbase, ctl, cw, dw, dbase):
    """The law given the task position ``cw.sig[SIG_X]`` and Jacobian ``cw.J`` already filled in:
    joint state ``q``, ``qd``, reference ``xd``, ``vd``, ``ad``; the weights are ``w[wbase:]`` and
    their derivative goes to ``dw[dbase:]``."""
    law_signals(q, qd, xd, vd, ad, w, wbase, ctl, cw)
    gl_fused(ctl, cw, w, wbase, ctl.ipar[IP_ADAPT] != 0, dw, dbase)
    law_output(q, qd, ctl, cw)
    if ctl.ipar[IP_COMPOSITE] != 0:
        composite_terms(q, qd, w, wbase, ctl, cw, dw, dbase)
    adaptation_post(w, wbase, ctl, cw, dw, dbase)


@kernel(inline="always")
def composite_regressor(a, xj, w, fb, nD, lo, base, stride, ng, kind, t, lam):
    """Weight ``i = lo + t`` of a block (its fields from :func:`block_fields`; ``t = ng``: its bias), ``xj`` the
    block's ẋ_j: ``(i, b, φ_f)`` — its basis value and filtered regressor (``controllers.ge1997``'s module
    docstring): D: φ_f = λ_f(b ẋ_j − H[b ẋ_j]) − H[ḃ ẋ_j], C: φ_f = H[b ẋ_j], G: φ_f = H[b]. The filter states
    follow the weights at ``fb``: H[b ẋ_j] of D's weights at ``fb + i``, the second filter of every weight
    (H[ḃ ẋ_j], H[b ẋ_j], H[b]) at ``fb + nD + i``."""
    i = lo + t
    b = 1.0 if t == ng else a[base + uint64(stride) * t]
    y2 = w[fb + nD + i]
    if kind == 0:
        phi = lam * (b * xj - w[fb + i]) - y2
    else:
        phi = y2
    return i, b, phi


@kernel()
def composite_terms(q, qd, w, wbase, ctl, cw, dw, dbase):
    """Composite learning (``learning = "composite"``, :mod:`adaptarm.controllers.ge1997`): after the law's
    products and F_x, the prediction error ε_k = H[F_x,k] − ŵ_kᵀφ_f,k into ``sig[SIG_PRED]``, the term
    γ_i κ φ_f,i ε_k added to each weight's derivative (before the robust modifications, as on the numpy
    path) and the filters' derivatives λ_f(g − H[g]) after the weights, g = [ξẋ_j, ξ̇ẋ_j, ζẋ_j, η, F_x],
    with ξ̇_u = −2 ξ_u (q − μ_u)ᵀq̇ / σ_u² of each D node. Weights are stored uncollapsed here
    (:func:`adaptarm.controllers.packed.collapse_weights`), so ``mult`` is 1."""
    blk, gain, a, sig, cent, isig = ctl.blk, ctl.gain, cw.a, cw.sig, ctl.cent, ctl.isig
    ipar, fpar = ctl.ipar, ctl.fpar
    n = ipar[IP_N]
    m = ipar[IP_M]
    nw = stored_weights(ctl)
    nD = uint64(ipar[IP_NWD])
    uw = uint64(wbase)
    ud = uint64(dbase)
    fb = uw + nw  # the filter states' first entry in w (no augmented error with composite learning)
    fd = ud + nw
    lam = fpar[FP_LAMF]
    kap = fpar[FP_KAPPA]
    for k in range(m):
        sig[SIG_PRED, k] = 0.0
    for e in range(blk.shape[0]):
        lo, base, stride, ng, kind, k, j, mult = block_fields(blk, e)
        xj = sig[SIG_XDOT, j]
        for t in range(ng + uint64(blk[e, BLK_BIAS])):
            i, b, phi = composite_regressor(a, xj, w, fb, nD, lo, base, stride, ng, kind, t, lam)
            sig[SIG_PRED, k] += w[uw + i] * phi
            if kind == 0:
                rate = 0.0
                if t < ng:  # a Gaussian (the bias node's rate is 0)
                    u = base + uint64(stride) * t
                    s = 0.0
                    for l in range(n):
                        s += (q[l] - cent[l, u]) * qd[l]
                    rate = -2.0 * b * s * isig[u]
                dw[fd + i] = lam * (b * xj - w[fb + i])  # H[ξ ẋ_j]
                g2 = rate * xj  # H[ξ̇ ẋ_j]
            elif kind == 1:
                g2 = b * xj  # H[ζ ẋ_j]
            else:
                g2 = b  # H[η]
            dw[fd + nD + i] = lam * (g2 - w[fb + nD + i])
    yf = fb + nD + nw
    for k in range(m):
        yk = w[yf + uint64(k)]
        sig[SIG_PRED, k] = yk - sig[SIG_PRED, k]  # ε_k = H[F_x,k] − ŵ_kᵀφ_f,k
        dw[fd + nD + nw + uint64(k)] = lam * (sig[SIG_F, k] - yk)  # H[F_x]
    if ipar[IP_ADAPT] == 0:
        return
    if ipar[IP_MEMORY] != 0:
        composite_memory(w, ctl, cw, dw, fb, fd, nD, nw, uw, ud, lam, kap)
        return
    for e in range(blk.shape[0]):
        lo, base, stride, ng, kind, k, j, mult = block_fields(blk, e)
        ek = kap * sig[SIG_PRED, k]
        xj = sig[SIG_XDOT, j]
        for t in range(ng + uint64(blk[e, BLK_BIAS])):
            i, b, phi = composite_regressor(a, xj, w, fb, nD, lo, base, stride, ng, kind, t, lam)
            dw[ud + i] += gain[0, i] * (phi * ek)


@kernel()
def composite_memory(w, ctl, cw, dw, fb, fd, nD, nw, uw, ud, lam, kap):
    """Composite learning's memory form (``controller.composite.memory``): per task row k, with p_k its weights
    ŵ_k (the row's D, then C, then G weights in block order, as the numpy path's index), the term
    γ_i κ (N_k − Θ_k ŵ_k)_i added to each weight's derivative in place of the instantaneous κφ_f ε, and
    Θ̇_k = φ_f,k φ_f,kᵀ − λ_m Θ_k, Ṅ_k = φ_f,k H[F_x,k] − λ_m N_k. Θ_k (p_k × p_k, row-major) and N_k follow
    the filters, row after row. φ_f,k is gathered first into the slots of Ṅ_k (no other work array has the
    row's length), then the O(p_k²) pass runs over Θ_k's rows with the row's weights read block by block
    (each block's weights are contiguous), and last Ṅ_k replaces φ_f,k in its slots."""
    blk, gain, a_, sig = ctl.blk, ctl.gain, cw.a, cw.sig
    m = ctl.ipar[IP_M]
    lm = ctl.fpar[FP_LAMM]
    E = blk.shape[0]
    off = uint64(0)
    for k in range(m):
        p = uint64(0)
        for e in range(E):
            if blk[e, BLK_K] == k:
                p += uint64(blk[e, BLK_NG] + blk[e, BLK_BIAS])
        mt = fb + nD + nw + uint64(m) + off  # Θ_k in w; N_k after it
        mt_d = fd + nD + nw + uint64(m) + off
        ns = mt_d + p * p  # Ṅ_k's slots: φ_f,k until the end
        a = uint64(0)
        for e in range(E):
            if blk[e, BLK_K] != k:
                continue
            lo, base, stride, ng, kind, _k, j, _mult = block_fields(blk, e)
            xj = sig[SIG_XDOT, j]
            for t in range(ng + uint64(blk[e, BLK_BIAS])):
                _i, _b, phi = composite_regressor(a_, xj, w, fb, nD, lo, base, stride, ng, kind, t, lam)
                dw[ns + a] = phi
                a += uint64(1)
        a = uint64(0)
        for e1 in range(E):
            if blk[e1, BLK_K] != k:
                continue
            lo1 = uint64(blk[e1, BLK_LO])
            for t1 in range(uint64(blk[e1, BLK_NG] + blk[e1, BLK_BIAS])):
                phi1 = dw[ns + a]
                row = mt + a * p
                row_d = mt_d + a * p
                tw = 0.0
                b = uint64(0)
                for e2 in range(E):
                    if blk[e2, BLK_K] != k:
                        continue
                    lo2 = uw + uint64(blk[e2, BLK_LO])
                    for t2 in range(uint64(blk[e2, BLK_NG] + blk[e2, BLK_BIAS])):
                        th = w[row + b]
                        tw += th * w[lo2 + t2]
                        dw[row_d + b] = phi1 * dw[ns + b] - lm * th
                        b += uint64(1)
                i1 = lo1 + t1
                dw[ud + i1] += gain[0, i1] * (kap * (w[mt + p * p + a] - tw))
                a += uint64(1)
        yk = w[fb + nD + nw + uint64(k)]
        for a in range(p):
            dw[ns + a] = dw[ns + a] * yk - lm * w[mt + p * p + a]
        off += p * p + p


@kernel(inline="always")
def stored_weights(ctl):
    """How many weights the controller stores (the augmented error's ε comes after them)."""
    blk = ctl.blk
    e = blk.shape[0] - 1
    return uint64(blk[e, BLK_LO] + blk[e, BLK_NG] + blk[e, BLK_BIAS])


@kernel(inline="always")
def con_base(ipar):
    """Where the task-error bound's parameters start in ``fpar`` (:func:`adaptarm.compiled.spec.constraint_base`)."""
    n = ipar[IP_N]
    return FP_LENGTHS + 2 * n + (3 * n + n * n if ipar[IP_NULL] != 0 else 0)


@kernel(inline="always")
def funnel_signals(vd, ad, ctl, sig):
    """The funnel's ẋ_r, ẍ_r and r on its axes (:class:`adaptarm.controllers.constraints.TaskFunnel`) at the time
    ``sig[SIG_CLK, 0]``: ρ = (ρ₀ − ρ∞)e^{−ℓ(t − t₀)} + ρ∞ from the last re-arm t₀ ≤ t, ξ = e/ρ clipped,
    ε = ξ/(1 − ξ²), ẋ_r = ẋ_d − ρ̇ξ + λρε, ẍ_r = ẍ_d − ρ̈ξ − ρ̇ξ̇ + λ(ρ̇ε + ρT′(ξ)ξ̇)."""
    ipar, fpar, mats = ctl.ipar, ctl.fpar, ctl.mats
    m = ipar[IP_M]
    b = con_base(ipar)
    t = sig[SIG_CLK, 0]
    t0 = 0.0
    for k in range(ipar[IP_NREARM]):
        tk = fpar[b + 4 * m + k]
        if tk <= t:
            t0 = tk
    clip = fpar[FP_CON_CLIP]
    for i in range(m):
        if fpar[b + i] == 0.0:
            continue
        rate = fpar[b + 3 * m + i]
        rinf = fpar[b + 2 * m + i]
        d = fpar[b + m + i] - rinf
        ex = math.exp(-rate * (t - t0))
        rho = d * ex + rinf
        rd = -rate * d * ex
        rdd = rate * rate * d * ex
        raw = sig[SIG_E, i] / rho
        xi = clip if raw > clip else (-clip if raw < -clip else raw)
        one = 1.0 - xi * xi
        eps = xi / one
        xid = ((vd[i] - sig[SIG_XDOT, i]) - rd * xi) / rho
        epsd = (1.0 + xi * xi) / (one * one) * xid if abs(raw) <= clip else 0.0
        lam = mats[MAT_LAMBDA, i, i]
        sig[SIG_XRD, i] = vd[i] - rd * xi + lam * rho * eps
        sig[SIG_XRDD, i] = ad[i] - rdd * xi - rd * xid + lam * (rd * eps + rho * epsd)
        sig[SIG_R, i] = sig[SIG_XRD, i] - sig[SIG_XDOT, i]


@kernel(inline="always")
def barrier_force(ctl, sig, i):
    """The barrier's force ν_i = c·e_i/(k_b² − e_i²) (|e_i| clipped below k_b), 0 on a free axis."""
    fpar = ctl.fpar
    b = con_base(ctl.ipar)
    if fpar[b + i] == 0.0:
        return 0.0
    kb = fpar[b + ctl.ipar[IP_M] + i]
    lim = fpar[FP_CON_CLIP] * kb
    e = sig[SIG_E, i]
    e = lim if e > lim else (-lim if e < -lim else e)
    return fpar[FP_CON_GAIN] * e / (kb * kb - e * e)


@kernel(inline="always")
def law_signals(q, qd, xd, vd, ad, w, wbase, ctl, cw):
    """Everything the law needs before the weights: ẋ = J q̇, e (5.1), ẋ_r, ẍ_r (5.2), r (5.3), the
    laws' error (r, or r − ε with the augmented error) and the Gaussians (3.2) at z = [q; q̇]."""
    cent, isig, mats, ipar = ctl.cent, ctl.isig, ctl.mats, ctl.ipar
    sig, J, a = cw.sig, cw.J, cw.a
    n = ipar[IP_N]
    m = ipar[IP_M]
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
            s1 += mats[MAT_LAMBDA, i, jj] * sig[SIG_E, jj]
            s2 += mats[MAT_LAMBDA, i, jj] * (vd[jj] - sig[SIG_XDOT, jj])
        sig[SIG_XRD, i] = s1  # (5.2)
        sig[SIG_XRDD, i] = s2
        sig[SIG_R, i] = s1 - sig[SIG_XDOT, i]  # (5.3)
    if ipar[IP_CON] == CON_FUNNEL:
        funnel_signals(vd, ad, ctl, sig)
    if ipar[IP_SATURATION] == SAT_AUGMENTED and ipar[IP_ADAPT] != 0:  # the laws' error: the augmented r − ε (ε after the weights)
        ue = uint64(wbase) + stored_weights(ctl)
        for i in range(m):
            sig[SIG_RL, i] = sig[SIG_R, i] - w[ue + uint64(i)]
    else:  # the laws' error: r
        for i in range(m):
            sig[SIG_RL, i] = sig[SIG_R, i]
    for i in range(n):
        sig[SIG_Z, i] = q[i]
        sig[SIG_Z, n + i] = qd[i]
    # distinct Gaussians: D and G nodes take q, C nodes take z = [q; q̇] (eq. 3.2)
    gaussians(cent, isig, sig[SIG_Z], n, ipar[IP_UC0], ipar[IP_UC1], a)


@kernel(inline="always")
def law_output(q, qd, ctl, cw):
    """The control law (5.4) from the products in ``H``: F_x = D̂_x ẍ_r + Ĉ_x ẋ_r + Ĝ_x + K r + k_s·s(r),
    τ = Jᵀ F_x, plus a redundant arm's null-space term."""
    mats, ipar, fpar = ctl.mats, ctl.ipar, ctl.fpar
    sig, J, H = cw.sig, cw.J, cw.H
    switching = ipar[IP_SWITCHING]
    n = ipar[IP_N]
    m = ipar[IP_M]
    ks = fpar[FP_KS]
    phi_bl = fpar[FP_PHI]
    for i in range(m):
        s = H[2, i, 0]
        for jj in range(m):
            s += H[0, i, jj] * sig[SIG_XRDD, jj] + H[1, i, jj] * sig[SIG_XRD, jj] + mats[MAT_K, i, jj] * sig[SIG_R, jj]
        if ks != 0.0:
            ri = sig[SIG_R, i]
            if switching == SWITCH_SIGN:
                s += ks * (1.0 if ri > 0 else (-1.0 if ri < 0 else 0.0))
            elif switching == SWITCH_SAT:
                v = ri / phi_bl
                s += ks * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))
            else:
                s += ks * math.tanh(ri / phi_bl)
        if ipar[IP_CON] == CON_BARRIER:
            s += barrier_force(ctl, sig, i)
        sig[SIG_F, i] = s  # (5.4)
    for jj in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, jj] * sig[SIG_F, i]
        sig[SIG_TAU, jj] = s  # τ = Jᵀ F_x
    if ipar[IP_NULL] != 0:
        null_space_torque(q, qd, ctl, cw)


@kernel(inline="always")
def r_norm(ctl, cw):
    """‖r‖ (the dead zone's and the e-modification's argument)."""
    sig = cw.sig
    rn = 0.0
    for i in range(ctl.ipar[IP_M]):
        rn += sig[SIG_R, i] * sig[SIG_R, i]
    return math.sqrt(rn)


@kernel(inline="always")
def adaptation_post(w, wbase, ctl, cw, dw, dbase):
    """What the adaptation law (5.6)–(5.8) adds after the products: zero without adaptation, the
    saturation-aware laws, the dead zone, σ- and e-modification, the projection (see controllers.ge1997)."""
    gain, ipar, fpar = ctl.gain, ctl.ipar, ctl.fpar
    nw = stored_weights(ctl)
    ud = uint64(dbase)
    uw = uint64(wbase)
    if ipar[IP_ADAPT] == 0:
        for i in range(uint64(0), nw):
            dw[ud + i] = 0.0
        return
    if ipar[IP_SATURATION] != SAT_NONE:
        saturation_aware(ctl, cw, w, uw, nw, dw, ud)
    rn = r_norm(ctl, cw)
    if fpar[FP_DEAD_ZONE] > 0.0 and rn < fpar[FP_DEAD_ZONE]:  # dead zone on ‖r‖
        for i in range(uint64(0), nw):
            dw[ud + i] = 0.0
        return
    leak = fpar[FP_SIGMA] + fpar[FP_NU] * rn  # σ + ν‖r‖
    if leak != 0.0:
        for i in range(uint64(0), nw):
            dw[ud + i] -= leak * gain[0, i] * w[uw + i]
    R = fpar[FP_RADIUS]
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


@kernel(fastmath=True)
def gl_euler(ctl, cw, w_in, w_out, dt, adapt, leak):
    """:func:`gl_fused` and the forward-Euler update in one pass, for a controller with one gain per block
    (``IP_BLOCK_GAIN``) and no law that needs τ or all the weights first (no saturation-aware law, no
    projection): ``H[kind] = [{W}ᵀ•{B}]`` and ``w_out = w_in + dt·γ_e (b v_j r_k − (σ + ν‖r‖) w_in)``
    (5.6)–(5.8) — each weight read once and written once, where the two-pass form reads a weight,
    its gain and its derivative twice. ``leak`` is σ + ν‖r‖; ``adapt`` false (off, or inside the
    dead zone) copies the weights. ``w_out`` may be ``w_in``: the update is then in place, in a
    loop of its own (with two names for one array LLVM's overlap check fails and the loop would not
    vectorise)."""
    blk, gain, a, sig, H = ctl.blk, ctl.gain, cw.a, cw.sig, cw.H
    inplace = w_in.ctypes.data == w_out.ctypes.data
    for e in range(blk.shape[0]):
        lo, base, stride, ng, kind, k, j, mult = block_fields(blk, e)
        vrow = signal_row(kind)
        g = gain[0, lo] * dt
        f = sig[vrow, j] * sig[SIG_RL, k] * g if adapt else 0.0
        c1 = 1.0 - leak * g if adapt else 1.0
        s = 0.0
        if stride == 1 and inplace:
            for t in range(uint64(0), ng):
                at = a[base + t]
                wt = w_out[lo + t]
                s += wt * at
                w_out[lo + t] = wt * c1 + at * f
        elif stride == 1:
            for t in range(uint64(0), ng):
                at = a[base + t]
                wt = w_in[lo + t]
                s += wt * at
                w_out[lo + t] = wt * c1 + at * f
        else:
            b = a[base] if ng > 0 else 0.0
            acc = 0.0
            bf = b * f
            for t in range(uint64(0), ng):
                wt = w_in[lo + t]
                acc += wt
                w_out[lo + t] = wt * c1 + bf
            s = acc * b * mult  # mult identical weights stored once (exact: they stay identical)
        if blk[e, BLK_BIAS]:
            wt = w_in[lo + ng]
            s += wt
            w_out[lo + ng] = wt * c1 + f
        H[kind, k, j] = s


@kernel(inline="always")
def realtime_core(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw):
    """One sample given x and J in ``cw``: τ in ``cw.sig[SIG_TAU]`` and ``w_out = w_in + dt·ẇ``; in one pass
    over the weights (:func:`gl_euler`) where the controller allows it, else the law then the update."""
    ipar, fpar = ctl.ipar, ctl.fpar
    if (ipar[IP_BLOCK_GAIN] != 0 and ipar[IP_SATURATION] == SAT_NONE and not fpar[FP_RADIUS] > 0.0
            and ipar[IP_COMPOSITE] == 0):
        law_signals(q, qd, xd, vd, ad, w_in, 0, ctl, cw)
        rn = r_norm(ctl, cw)
        adapt = ipar[IP_ADAPT] != 0 and not (fpar[FP_DEAD_ZONE] > 0.0 and rn < fpar[FP_DEAD_ZONE])
        gl_euler(ctl, cw, w_in, w_out, dt, adapt, fpar[FP_SIGMA] + fpar[FP_NU] * rn)
        law_output(q, qd, ctl, cw)
    else:
        controller_core(q, qd, xd, vd, ad, w_in, 0, ctl, cw, cw.dw, 0)
        euler_step(w_in, w_out, dt, cw.dw)


@kernel()
def null_space_torque(q, qd, ctl, cw):
    """Adds the posture term of a redundant arm to ``sig[SIG_TAU]`` (:mod:`adaptarm.controllers.null_space`):
    τ₀ = −K₀(q − q₀) − B₀q̇ and Nᵀτ₀ = τ₀ − Jᵀ(J W⁻¹ Jᵀ)⁻¹ J W⁻¹ τ₀, with W⁻¹ from ``fpar`` (``IP_NULL`` = 2:
    the identity, its products skipped — exact, as multiplying by 1 and adding 0 are)."""
    ipar, fpar = ctl.ipar, ctl.fpar
    sig, J, H = cw.sig, cw.J, cw.H
    n = ipar[IP_N]
    m = ipar[IP_M]
    b0 = FP_LENGTHS + 2 * n  # after the link lengths and the torque limits
    bw = b0 + 3 * n
    for i in range(n):
        sig[SIG_T0, i] = -fpar[b0 + n + i] * (q[i] - fpar[b0 + i]) - fpar[b0 + 2 * n + i] * qd[i]
    if ipar[IP_NULL] == 2:  # W⁻¹ = I (the kinematic projector): J W⁻¹ τ₀ = J τ₀, J W⁻¹ Jᵀ = J Jᵀ
        for i in range(n):
            sig[SIG_NSY, i] = sig[SIG_T0, i]
    else:
        for i in range(n):
            s = 0.0
            for jj in range(n):
                s += fpar[bw + i * n + jj] * sig[SIG_T0, jj]
            sig[SIG_NSY, i] = s  # W⁻¹τ₀
    A = H[H_NSA]
    for i in range(m):
        s = 0.0
        for jj in range(n):
            s += J[i, jj] * sig[SIG_NSY, jj]
        sig[SIG_NSB, i] = s  # J W⁻¹ τ₀
        for k in range(i + 1):
            a = 0.0
            if ipar[IP_NULL] == 2:
                for jj in range(n):
                    a += J[i, jj] * J[k, jj]
            else:
                for jj in range(n):
                    wj = 0.0
                    for l in range(n):
                        wj += fpar[bw + jj * n + l] * J[k, l]
                    a += J[i, jj] * wj
            A[i, k] = a
            A[k, i] = a  # J W⁻¹ Jᵀ (symmetric)
    ok = spd_solve(A, sig[SIG_NSB, :m], H[H_NSL], sig[SIG_NSC, :m])
    if not ok:  # J lost rank: no null-space term this instant (the singularity check reports it)
        return
    for jj in range(n):
        s = sig[SIG_T0, jj]
        for i in range(m):
            s -= J[i, jj] * sig[SIG_NSC, i]
        sig[SIG_TAU, jj] += s


@kernel()
def saturation_aware(ctl, cw, w, uw, nw, dw, ud):
    """Saturation-aware adaptation (see :mod:`adaptarm.controllers.ge1997`): the deficit
    δ = τ − sat(τ, τ̄); "conditional" stops the laws of each row k with J_ki r_k δ_i > 0 for some
    saturated joint i; "augmented" writes ε̇ = λ_a (K⁻¹ΔF − ε), Jᵀ ΔF = δ, after the weights."""
    blk, mats, ipar, fpar = ctl.blk, ctl.mats, ctl.ipar, ctl.fpar
    sig, J, H = cw.sig, cw.J, cw.H
    sat_mode = ipar[IP_SATURATION]
    n = ipar[IP_N]
    m = ipar[IP_M]
    lam = fpar[FP_AUG]
    any_sat = False
    for i in range(n):
        tm = fpar[FP_LENGTHS + n + i]
        t = sig[SIG_TAU, i]
        d = t - tm if t > tm else (t + tm if t < -tm else 0.0)
        sig[SIG_DEL, i] = d
        any_sat |= d != 0.0
    if sat_mode == SAT_CONDITIONAL:
        if not any_sat:
            return
        for e in range(blk.shape[0]):
            k = blk[e, BLK_K]
            rk = sig[SIG_R, k]
            push = False
            for i in range(n):
                push |= J[k, i] * rk * sig[SIG_DEL, i] > 0.0
            if push:
                lo = uint64(blk[e, BLK_LO])
                for t in range(uint64(0), uint64(blk[e, BLK_NG] + blk[e, BLK_BIAS])):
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
            s += mats[MAT_KINV, i, jj] * sig[SIG_DF, jj]
        ui = uint64(i)
        dw[ud + nw + ui] = lam * (s - w[uw + nw + ui])


@kernel(inline="always")
def euler_step(w_in, w_out, dt, dw):
    """``w_out = w_in + dt·ẇ``: the forward-Euler discretisation of the adaptation law (5.6)–(5.8)
    between two samples of the real-time step."""
    for i in range(w_in.size):
        w_out[i] = w_in[i] + dt * dw[i]


#: rows of the real-time step's arena layout (:mod:`adaptarm.compiled.arena`): the controller, its work, and for a
#: spatial chain the chain and its work
ARENA_CONTROLLER, ARENA_WORK, ARENA_CHAIN, ARENA_CHAIN_WORK = 0, 7, 12, 27


@kernel()
def realtime_step_xj(q, qd, xd, vd, ad, w_in, w_out, dt, af, ai, lay):
    """As :func:`realtime_step`, with ``cw.sig[SIG_X]`` and ``cw.J`` filled in by the caller (e.g. Pinocchio)."""
    ctl = unpack_controller(af, ai, lay, ARENA_CONTROLLER)
    cw = unpack_work(af, ai, lay, ARENA_WORK)
    realtime_core(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw)


@kernel()
def realtime_step(q, qd, xd, vd, ad, w_in, w_out, dt, af, ai, lay):
    """One sample of the controller: τ (in the work's ``sig[SIG_TAU]``) and ``w_out = w_in + dt·ẇ`` (forward
    Euler), x and J from the planar chain.

    The controller and its work arrive packed in an arena (:mod:`adaptarm.compiled.arena`: one float and
    one integer buffer and a layout table): numba's handling of each array argument costs 40–80 ns a
    call, and the structures hold 12 to 34 arrays — for the UR5 as much as its whole kinematics.
    """
    ctl = unpack_controller(af, ai, lay, ARENA_CONTROLLER)
    cw = unpack_work(af, ai, lay, ARENA_WORK)
    n = ctl.ipar[IP_N]
    chain_fk_jac(ctl.fpar[FP_LENGTHS : FP_LENGTHS + n], ctl.ipar[IP_KPOSE] != 0, q, cw.sig[SIG_X, : ctl.ipar[IP_M]], cw.J)
    realtime_core(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw)


@kernel()
def realtime_step_spatial(q, qd, xd, vd, ad, w_in, w_out, dt, af, ai, lay):
    """As :func:`realtime_step`, x and J from the compiled spatial chain in the arena: a URDF arm's
    controller step with no Python kinematics (:mod:`adaptarm.compiled.chain_spatial`)."""
    ctl = unpack_controller(af, ai, lay, ARENA_CONTROLLER)
    cw = unpack_work(af, ai, lay, ARENA_WORK)
    ch = unpack_chain(af, ai, lay, ARENA_CHAIN)
    chw = unpack_chain_work(af, ai, lay, ARENA_CHAIN_WORK)
    spatial_forward(ch, q, qd, chw)
    spatial_task(ch, q, chw, cw.sig[SIG_X, : ctl.ipar[IP_M]], cw.J[:, :])  # J[:, :]: see loop_sampled.sample_control
    realtime_core(q, qd, xd, vd, ad, w_in, w_out, dt, ctl, cw)
