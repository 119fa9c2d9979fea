"""The continuous closed loop in compiled form: reference, sensors, RK4 and the recorder.

The twin of :class:`adaptarm.sim.steppers.CoSimRK4` on a planar-chain plant (driven by
:func:`adaptarm.sim.compiled_loop.run_closed_loop`): the same segments between events, the same
recording rule, the statuses of :class:`adaptarm.status.Status`. The recorder writes each signal
at the column ``LoopWork.col`` gives it (from :func:`adaptarm.signals.columns`).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload

from .chain_planar import chain_coriolis_matrix, chain_dynamics, chain_fk_jac, chain_jdot
from .chain_spatial import (
    ChainSpatial,
    spatial_bias,
    spatial_coriolis_matrix,
    spatial_forward,
    spatial_jdot,
    spatial_mass_matrix,
    spatial_task,
)
from .jit import kernel
from .law import controller_core
from .linalg import cond2, inverse, matmul, spd_solve, weighted_square_sum
from .spec import (
    CUR_PENDING,
    CUR_SAMPLES,
    CUR_SEGMENT,
    CUR_STEP,
    CUR_STEPS,
    FP_LENGTHS,
    IP_KPOSE,
    IP_M,
    IP_N,
    IP_NW,
    M_C,
    M_COND,
    M_CX,
    M_D,
    M_DX,
    M_J,
    M_JD,
    M_JI,
    M_L,
    M_T1,
    M_T2,
    M_T3,
    PP_G,
    PP_LENGTHS,
    PP_MAX_COND,
    PP_POSE,
    PP_STATE_BOUND,
    REC_COND,
    REC_CXE,
    REC_CXHN,
    REC_CXN,
    REC_CXVE,
    REC_CXVN,
    REC_DXE,
    REC_DXHN,
    REC_DXN,
    REC_E,
    REC_FX,
    REC_GX,
    REC_GXE,
    REC_GXH,
    REC_GXHN,
    REC_GXN,
    REC_PAYLOAD,
    REC_PRED,
    REC_Q,
    REC_QD,
    REC_R,
    REC_T,
    REC_TAU,
    REC_VR,
    REC_WN,
    REC_X,
    REC_XD,
    REC_XDOT,
    REC_XDOTD,
    SIG_CLK,
    SIG_F,
    SIG_PRED,
    SIG_R,
    SIG_TAU,
    SIG_X,
    W_COS,
    W_G,
    W_H,
    W_Q,
    W_QD,
    W_QDD,
    W_QDM,
    W_QM,
    W_RHS,
    W_SIN,
    W_SPARE,
    W_X,
    SpatialPlant,
)

__all__ = ["pp_eval", "ref_eval", "measure", "saturate", "sense_and_control", "closed_loop_rhs", "record_sample", "record_core",
           "write_row", "closed_loop_rk4", "task_space_analysis", "spatial_analysis"]


@kernel
def pp_eval(t, knots, coef, periodic, xd, vd, ad):
    """Adds a piecewise polynomial's value and derivatives at ``t`` to ``xd, vd, ad``: the twin of
    :func:`adaptarm.references.base.pp_evaluate` (same segment rule, same Horner order). Called, not
    inlined: the reference is evaluated once per RK4 stage, and inlining it into every loop's stages
    only lengthened the first compilation."""
    K = coef.shape[0]
    order = coef.shape[1]
    m = coef.shape[2]
    t0 = knots[0]
    t1 = knots[K]
    tt = t
    held = False
    if periodic:
        P = t1 - t0
        tt = tt - P * math.floor((tt - t0) / P)
    elif tt >= t1:
        tt = t1
        held = True
    elif tt < t0:
        tt = t0
        held = True
    lo = 0  # the last i with knots[i] <= tt (searchsorted right − 1), in [0, K − 1]
    hi = K
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if knots[mid] <= tt:
            lo = mid
        else:
            hi = mid
    s = tt - knots[lo]
    for j in range(m):
        x = coef[lo, 0, j]
        for k in range(1, order):
            x = x * s + coef[lo, k, j]
        xd[j] += x
        if not held:
            if order > 1:
                v = (order - 1) * coef[lo, 0, j]
                for k in range(1, order - 1):
                    v = v * s + (order - 1 - k) * coef[lo, k, j]
                vd[j] += v
            if order > 2:
                a = (order - 1) * (order - 2) * coef[lo, 0, j]
                for k in range(1, order - 2):
                    a = a * s + (order - 1 - k) * (order - 2 - k) * coef[lo, k, j]
                ad[j] += a


@kernel(inline="always")
def ref_eval(t, ref, xd, vd, ad):
    """The compiled reference (:class:`adaptarm.references.CompiledReference`): the constant part,
    a circle (radius > 0, as :class:`~adaptarm.references.Circle`), the sines (as
    :class:`~adaptarm.references.Sines`) and a piecewise polynomial (splines and files), added in
    that order."""
    refc = ref.refc
    refp = ref.refp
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
    sn = ref.sines
    for j in range(sn.shape[0]):
        i = int(sn[j, 0])
        amp = sn[j, 1]
        w = sn[j, 2]
        th = w * t + sn[j, 3]
        s = math.sin(th)
        c = math.cos(th)
        xd[i] += amp * s
        vd[i] += amp * w * c
        ad[i] -= amp * w * w * s
    if ref.knots.size > 1:
        pp_eval(t, ref.knots, ref.coef, ref.ppar[0] != 0.0, xd, vd, ad)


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


@kernel()
def sense_and_control(t, y, plant, nz, ref, ctl, cw, lw, dw, dbase):
    """State ``y`` into ``pw`` (true q, q̇ in rows 6–7, measured in 10–11), the reference into ``R3``,
    then the controller on the measurements; the weight derivative goes to ``dw[dbase:]``."""
    pw, R3 = lw.pw, lw.R3
    n = ctl.ipar[IP_N]
    for i in range(n):
        pw[W_Q, i] = y[i]
        pw[W_QD, i] = y[n + i]
    measure(t, pw[W_Q, :n], pw[W_QD, :n], nz, pw[W_QM, :n], pw[W_QDM, :n])
    ref_eval(t, ref, R3[0], R3[1], R3[2])
    # the controller's kinematics (a planar chain, or the arm's spatial chain without payload), then the law
    controller_kinematics(plant, pw[W_QM, :n], pw[W_QDM, :n], cw.sig[SIG_X, : ctl.ipar[IP_M]], cw.J, ctl)
    cw.sig[SIG_CLK, 0] = t  # the law's time (a funnel's ρ(t))
    controller_core(pw[W_QM, :n], pw[W_QDM, :n], R3[0], R3[1], R3[2], y, 2 * n, ctl, cw, dw, dbase)


@kernel(inline="always")
def spatial_epoch(sp, ep):
    """A :class:`~adaptarm.compiled.spec.SpatialPlant`'s chain in payload epoch ``ep`` (the inertias
    change, nothing else)."""
    ch = sp.ch
    return ChainSpatial(ch.jtype, ch.parent, ch.anc, ch.axis, ch.Rp, ch.pp, sp.mass[ep], sp.com[ep], sp.Icom[ep], ch.fpar,
                        ch.Rf, ch.pf, ch.R0, ch.g, ch.arm)


# ------------------------------------------------------------------ the plant's kind, chosen by type
#
# The loop takes a ChainPlant (a planar chain) or a SpatialPlant (a URDF arm); these three functions
# are resolved by the plant's type when the loop compiles, so each kind gets its own specialization
# of the one loop with no branch in it (a runtime switch cost the planar loop ~10 %).


def controller_kinematics(plant, q, qd, x, J, ctl):
    """The controller's x and J at the measured ``q``: a planar chain's from ``ctl.fpar`` (as
    :func:`~adaptarm.compiled.law.controller_eval`), a spatial plant's from its kinematics chain."""


def plant_dynamics(ep, plant, q, qd, lw):
    """The plant's ``D`` (``pm[M_D]``), ``C q̇`` (``pw[W_H]``) and ``G`` (``pw[W_G]``) at epoch ``ep``; a
    spatial chain gives ``C q̇ + G`` in one Newton–Euler pass (``pw[W_G]`` is then zero)."""


def plant_kinematics(ep, plant, q, qd, x, Jp, Jd, C, lw, analysis):
    """For the recorder: the plant's task x and J, and with ``analysis`` its J̇, C and G (``pw[W_G]``); after
    :func:`plant_dynamics` at the same state (a spatial chain takes G from its ``C q̇ + G`` there)."""


@overload(controller_kinematics, inline="always")
def _controller_kinematics(plant, q, qd, x, J, ctl):
    if plant.instance_class is SpatialPlant:
        def impl(plant, q, qd, x, J, ctl):
            spatial_forward(plant.kin, q, qd, plant.kwork)
            spatial_task(plant.kin, q, plant.kwork, x, J[:, :])  # J[:, :]: see loop_sampled.sample_control
        return impl

    def impl(plant, q, qd, x, J, ctl):
        n = q.size
        chain_fk_jac(ctl.fpar[FP_LENGTHS: FP_LENGTHS + n], ctl.ipar[IP_KPOSE] != 0, q, x, J)
    return impl


@overload(plant_dynamics, inline="always")
def _plant_dynamics(ep, plant, q, qd, lw):
    if plant.instance_class is SpatialPlant:
        def impl(ep, plant, q, qd, lw):
            pw, pm = lw.pw, lw.pm
            n = q.size
            ch = spatial_epoch(plant, ep)
            spatial_forward(ch, q, qd, plant.work)
            spatial_mass_matrix(ch, q, plant.work, pm[M_D, :n, :n])
            spatial_bias(ch, q, qd, plant.work, pw[W_H, :n], True)
            for i in range(n):
                pw[W_G, i] = 0.0
        return impl

    def impl(ep, plant, q, qd, lw):
        pw, pm = lw.pw, lw.pm
        n = q.size
        chain_dynamics(plant.Mc[ep], plant.Ic[ep], plant.wv[ep], plant.ppar[PP_G], q, qd, pw[W_COS, :n], pw[W_SIN, :n],
                       pm[M_D, :n, :n], pw[W_H, :n], pw[W_G, :n])
    return impl


@overload(plant_kinematics, inline="always")
def _plant_kinematics(ep, plant, q, qd, x, Jp, Jd, C, lw, analysis):
    if plant.instance_class is SpatialPlant:
        def impl(ep, plant, q, qd, x, Jp, Jd, C, lw, analysis):
            pw = lw.pw
            n = q.size
            ch = spatial_epoch(plant, ep)
            spatial_forward(ch, q, qd, plant.work)
            spatial_task(ch, q, plant.work, x, Jp)
            if analysis:  # J̇, C at the state's velocity, and G = (C q̇ + G) − C q̇ from plant_dynamics' pw[W_H]
                spatial_jdot(ch, q, qd, plant.work, Jp, Jd)
                spatial_coriolis_matrix(ch, q, qd, plant.work, lw.dD, C)
                for i in range(n):
                    g = pw[W_H, i]
                    for jj in range(n):
                        g -= C[i, jj] * qd[jj]
                    pw[W_G, i] = g
        return impl

    def impl(ep, plant, q, qd, x, Jp, Jd, C, lw, analysis):
        pw = lw.pw
        n = q.size
        plen = plant.ppar[PP_LENGTHS: PP_LENGTHS + n]
        pose = plant.ppar[PP_POSE] != 0.0
        chain_fk_jac(plen, pose, q, x, Jp)
        if analysis:
            chain_jdot(plen, pose, q, qd, Jd)
            chain_coriolis_matrix(plant.Mc[ep], q, qd, pw[W_COS, :n], pw[W_SIN, :n], lw.dD, C)
    return impl


@kernel()
def closed_loop_rhs(t, y, ep, plant, nz, ref, ctl, cw, lw, out):
    """Closed-loop right-hand side ``[q̇, q̈, ẇ]`` at plant epoch ``ep``; returns False if D is not SPD."""
    ppar = plant.ppar
    pw, pm, sig = lw.pw, lw.pm, cw.sig
    n = ctl.ipar[IP_N]
    # the weight derivative goes straight into out[2n:]
    sense_and_control(t, y, plant, nz, ref, ctl, cw, lw, out, 2 * n)
    q = pw[W_Q, :n]
    qd = pw[W_QD, :n]
    plant_dynamics(ep, plant, q, qd, lw)
    for i in range(n):
        pw[W_RHS, i] = saturate(sig[SIG_TAU, i], ppar[PP_LENGTHS + n + i]) - pw[W_H, i] - pw[W_G, i]
    ok = spd_solve(pm[M_D, :n, :n], pw[W_RHS, :n], pm[M_L, :n, :n], pw[W_QDD, :n])
    for i in range(n):
        out[i] = qd[i]
        out[n + i] = pw[W_QDD, i]
    return ok


@kernel()
def record_sample(s, t, y, ep, plant, nz, ref, ctl, cw, lw, rec, analysis):
    """Every recorded signal at one sample into row ``s`` of ``rec`` (at the columns ``lw.col`` gives).

    Work: ``pw`` (12, M) vectors, ``pm`` (12, M, M) matrices, ``dD`` (n, n, n); no allocation.
    """
    pw = lw.pw
    n = ctl.ipar[IP_N]
    sense_and_control(t, y, plant, nz, ref, ctl, cw, lw, cw.dw, n - n)  # an int64 base, not a literal 0: one compiled form
    plant_dynamics(ep, plant, pw[W_Q, :n], pw[W_QD, :n], lw)
    record_core(s, t, y, ep, plant, ctl, cw, lw, rec, analysis)


@kernel()
def record_core(s, t, y, ep, plant, ctl, cw, lw, rec, analysis):
    """The recording part of :func:`record_sample`, once the reference (``R3``), the controller
    (``sig``, ``H``) and the plant's ``D``, ``G`` (``pm[M_D]``, ``pw[W_G]``) are evaluated at ``(t, y)``
    — as they are right after the right-hand side's first RK4 stage, which the loop reuses.
    Without ``analysis`` the plant's task-space quantities (D_x, C_x, G_x, their norms, V_r) are
    left NaN and not computed."""
    ppar, payload = plant.ppar, plant.payload
    ipar, gain = ctl.ipar, ctl.gain
    sig, H = cw.sig, cw.H
    pw, pm, R3 = lw.pw, lw.pm, lw.R3
    n = ipar[IP_N]
    m = ipar[IP_M]
    q = pw[W_Q, :n]
    qd = pw[W_QD, :n]
    max_cond = ppar[PP_MAX_COND]
    x = pw[W_X, :m]
    Jp = pm[M_J, :m, :n]
    Jd = pm[M_JD, :m, :n]
    D = pm[M_D, :n, :n]
    C = pm[M_C, :n, :n]
    plant_kinematics(ep, plant, q, qd, x, Jp, Jd, C, lw, analysis)
    col = lw.col  # each signal's first column in rec (from the signal table)
    gx0 = col[REC_GX]
    tau = pw[W_SPARE, :n]
    for i in range(n):
        tau[i] = saturate(sig[SIG_TAU, i], ppar[PP_LENGTHS + n + i])
    cond, nD, nC, nG, vr = task_space_analysis(Jp, Jd, D, C, pw[W_G, :n], sig[SIG_R, :m], pm, max_cond, analysis,
                                               rec[s, gx0: gx0 + m])
    ww = weighted_square_sum(gain[1], y, 2 * n, ipar[IP_NW])  # the weights, not ε; each as often as it stands for
    write_row(s, t, q, qd, tau, x, Jp, R3, sig, H, cond, nD, nC, nG, vr, math.sqrt(ww), payload[ep], rec, col,
              pm[M_DX, :m, :m], pm[M_CX, :m, :m])


@kernel(inline="always")
def write_row(s, t, q, qd, tau, x, J, R3, sig, H, cond, nD, nC, nG, vr, wn, payload, rec, col, Dx, Cx):
    """One recorded sample into row ``s`` of ``rec`` at the columns ``col`` gives (both compiled loops):
    the true q, q̇, the applied τ, x and ẋ = J q̇ of the plant, the reference (``R3``), the controller's
    F_x, r, e, Ĝ_x and the norms of D̂_x, Ĉ_x, Ĝ_x (``sig``, ``H``), the plant's analysis (cond J, ‖D_x‖,
    ‖C_x‖, ‖G_x‖, V_r; G_x itself is written by the analysis), ‖ŵ‖ and the payload, and the learned
    model's errors ‖D̂_x − D_x‖, ‖Ĉ_x − C_x‖, ‖Ĝ_x − G_x‖ against the analysis' ``Dx``, ``Cx`` (read only
    when the analysis succeeded, ``nD`` finite; NaN otherwise)."""
    n = q.size
    m = x.size
    rec[s, col[REC_T]] = t
    for i in range(n):
        rec[s, col[REC_Q] + i] = q[i]
        rec[s, col[REC_QD] + i] = qd[i]
        rec[s, col[REC_TAU] + i] = tau[i]
    for i in range(m):
        xdot = 0.0
        for jj in range(n):
            xdot += J[i, jj] * qd[jj]
        rec[s, col[REC_X] + i] = x[i]
        rec[s, col[REC_XDOT] + i] = xdot
        rec[s, col[REC_XD] + i] = R3[0, i]
        rec[s, col[REC_XDOTD] + i] = R3[1, i]
        rec[s, col[REC_FX] + i] = sig[SIG_F, i]
        rec[s, col[REC_R] + i] = sig[SIG_R, i]
        rec[s, col[REC_E] + i] = R3[0, i] - x[i]
        rec[s, col[REC_GXH] + i] = H[2, i, 0]
        rec[s, col[REC_PRED] + i] = sig[SIG_PRED, i]  # NaN without composite learning (controller_work)
    nDh = 0.0
    nCh = 0.0
    nGh = 0.0
    for i in range(m):
        nGh += H[2, i, 0] ** 2
        for jj in range(m):
            nDh += H[0, i, jj] ** 2
            nCh += H[1, i, jj] ** 2
    rec[s, col[REC_DXN]] = nD
    rec[s, col[REC_DXHN]] = math.sqrt(nDh)
    rec[s, col[REC_CXN]] = nC
    rec[s, col[REC_CXHN]] = math.sqrt(nCh)
    rec[s, col[REC_GXN]] = nG
    rec[s, col[REC_GXHN]] = math.sqrt(nGh)
    rec[s, col[REC_VR]] = vr
    rec[s, col[REC_WN]] = wn
    rec[s, col[REC_PAYLOAD]] = payload
    rec[s, col[REC_COND]] = cond
    eD = np.nan
    eC = np.nan
    eG = np.nan
    nV = np.nan
    eV = np.nan
    if math.isfinite(nD):
        eD = 0.0
        eC = 0.0
        eG = 0.0
        nV = 0.0
        eV = 0.0
        xd0 = col[REC_XDOT]
        for i in range(m):
            eG += (H[2, i, 0] - rec[s, col[REC_GX] + i]) ** 2
            cv = 0.0
            ev = 0.0
            for jj in range(m):
                eD += (H[0, i, jj] - 0.5 * (Dx[i, jj] + Dx[jj, i])) ** 2
                eC += (H[1, i, jj] - Cx[i, jj]) ** 2
                cv += Cx[i, jj] * rec[s, xd0 + jj]
                ev += (H[1, i, jj] - Cx[i, jj]) * rec[s, xd0 + jj]
            nV += cv * cv
            eV += ev * ev
        eD = math.sqrt(eD)
        eC = math.sqrt(eC)
        eG = math.sqrt(eG)
        nV = math.sqrt(nV)
        eV = math.sqrt(eV)
    rec[s, col[REC_DXE]] = eD
    rec[s, col[REC_CXE]] = eC
    rec[s, col[REC_GXE]] = eG
    rec[s, col[REC_CXVN]] = nV  # ‖C_x ẋ‖ with the plant's ẋ = J q̇
    rec[s, col[REC_CXVE]] = eV  # ‖(Ĉ_x − C_x)ẋ‖


@kernel(inline="always")
def task_space_analysis(Jp, Jd, D, C, G, r, pm, max_cond, analysis, gx):
    """``(cond J, ‖D_x‖, ‖C_x‖, ‖G_x‖, V_r)`` and ``G_x`` into ``gx`` (eq. 4.3–4.5, 5.9) from the plant's
    J, J̇, D, C, G; without ``analysis`` (or a singular J) only cond J, the rest NaN. Work: ``pm``.
    A redundant arm (m < n) has J̄ = D⁻¹JᵀΛ, Λ = (J D⁻¹ Jᵀ)⁻¹ in place of J⁻¹ (:mod:`adaptarm.taskspace`)."""
    m, n = Jp.shape
    cond = np.inf
    ok = False
    cond = cond2(Jp, pm[M_COND, :m, :n])
    if analysis and math.isfinite(cond) and cond <= max_cond:
        if m == n:
            ok = inverse(Jp, pm[M_JI, :m, :m], pm[M_T1, :m, :m])
        else:
            ok = consistent_inverse(Jp, D, pm)
    if not ok:
        for i in range(m):
            gx[i] = np.nan
        return cond, np.nan, np.nan, np.nan, np.nan
    Ji = pm[M_JI, :n, :m]
    T1 = pm[M_T1, :n, :m]
    Dx = pm[M_DX, :m, :m]
    matmul(D, Ji, T1, False)  # D J⁻¹
    matmul(Ji, T1, Dx, True)  # J⁻ᵀ D J⁻¹  (4.3)
    T2 = pm[M_T2, :n, :n]
    matmul(Ji, Jd, T2, False)  # J⁻¹ J̇
    T3 = pm[M_T3, :n, :n]
    matmul(D, T2, T3, False)
    for i in range(n):
        for jj in range(n):
            T3[i, jj] = C[i, jj] - T3[i, jj]  # C − D J⁻¹ J̇
    matmul(T3, Ji, T1, False)
    Cx = pm[M_CX, :m, :m]
    matmul(Ji, T1, Cx, True)  # (4.4)
    nD = 0.0
    nC = 0.0
    nG = 0.0
    vr = 0.0
    for i in range(m):
        g = 0.0
        for l in range(n):
            g += Ji[l, i] * G[l]  # J⁻ᵀ G  (4.5)
        gx[i] = g
        nG += g * g
        for jj in range(m):
            dij = 0.5 * (Dx[i, jj] + Dx[jj, i])
            nD += dij * dij
            nC += Cx[i, jj] * Cx[i, jj]
            vr += r[i] * dij * r[jj]
    return cond, math.sqrt(nD), math.sqrt(nC), math.sqrt(nG), 0.5 * vr


@kernel()
def consistent_inverse(J, D, pm):
    """J̄ = D⁻¹Jᵀ(J D⁻¹ Jᵀ)⁻¹ into ``pm[M_JI, :n, :m]`` for an m×n J (m < n); False if D or J D⁻¹ Jᵀ is singular.
    Work: ``pm[M_T1]`` (D⁻¹Jᵀ), ``pm[M_T2]`` (Cholesky factor), ``pm[M_T3]`` (two vectors), ``pm[M_DX]``, ``pm[M_CX]``."""
    m, n = J.shape
    Y = pm[M_T1, :n, :m]
    L = pm[M_T2, :n, :n]
    b = pm[M_T3, 0, :n]
    y = pm[M_T3, 1, :n]
    for k in range(m):
        for i in range(n):
            b[i] = J[k, i]
        if not spd_solve(D, b, L, y):
            return False
        for i in range(n):
            Y[i, k] = y[i]
    A = pm[M_DX, :m, :m]
    matmul(J, Y, A, False)  # J D⁻¹ Jᵀ
    Lam = pm[M_CX, :m, :m]
    if not inverse(A, Lam, pm[M_COND, :m, :m]):
        return False
    matmul(Y, Lam, pm[M_JI, :n, :m], False)
    return True


@kernel()
def spatial_analysis(ch, q, qd, r, analysis, max_cond, chw, pw, pm, dD, x, gx, out):
    """The recorded task-space quantities of a spatial chain at one sample, for the sampled loop's
    recorder (the continuous loop records them in :func:`record_core`): ``x``, ``J`` (into
    ``pm[M_J, :m, :n]``: one array layout for every caller, so the kernel compiles once) and
    ``out = [cond J, ‖D_x‖, ‖C_x‖, ‖G_x‖, V_r]``, ``G_x`` into ``gx``. Work: ``pw``, ``pm``, ``dD``."""
    n = q.size
    m = x.size
    J = pm[M_J, :m, :n]
    Jd = pm[M_JD, :m, :n]
    D = pm[M_D, :n, :n]
    C = pm[M_C, :n, :n]
    G = pw[W_G, :n]
    if analysis:
        zero = pw[W_SPARE, :n]
        for i in range(n):
            zero[i] = 0.0
        spatial_forward(ch, q, zero, chw)
        spatial_bias(ch, q, zero, chw, G, True)
    spatial_forward(ch, q, qd, chw)
    spatial_task(ch, q, chw, x, J)
    if analysis:
        spatial_jdot(ch, q, qd, chw, J, Jd)
        spatial_mass_matrix(ch, q, chw, D)
        spatial_coriolis_matrix(ch, q, qd, chw, dD, C)
    cond, nD, nC, nG, vr = task_space_analysis(J, Jd, D, C, G, r, pm, max_cond, analysis, gx)
    out[0] = cond
    out[1] = nD
    out[2] = nC
    out[3] = nG
    out[4] = vr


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
    n = ctl.ipar[IP_N]
    N = y.size
    state_bound = plant.ppar[PP_STATE_BOUND]
    K6 = lw.K6
    k1 = K6[0]
    k2 = K6[1]
    k3 = K6[2]
    k4 = K6[3]
    yt = K6[4]
    yn = K6[5]
    nseg = seg.shape[0]
    sg0 = cur[CUR_SEGMENT]
    s = cur[CUR_SAMPLES]
    gstep = cur[CUR_STEPS]
    pending = cur[CUR_PENDING] != 0  # the current (t, y) is to be recorded, from the next first RK4 stage
    done = 0
    for sg in range(sg0, nseg):
        t0 = seg[sg, 0]
        t1 = seg[sg, 1]
        steps = int(seg[sg, 2])
        hh = (t1 - t0) / steps
        for i in range(cur[CUR_STEP] if sg == sg0 else 0, steps):
            t = t0 + i * hh
            if done >= budget:
                cur[CUR_SEGMENT] = sg
                cur[CUR_STEP] = i
                cur[CUR_SAMPLES] = s
                cur[CUR_STEPS] = gstep
                cur[CUR_PENDING] = 1 if pending else 0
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
    record_sample(s, seg[nseg - 1, 1], y, ep, plant, nz, ref, ctl, cw, lw, rec, analysis | True)  # a bool, not a literal: one compiled form
    s += 1
    return 0, 0.0, s, gstep
