r"""A spatial chain (serial, or a tree of links) in compiled form: task kinematics x, J, J̇ and the dynamics D, C q̇ + G, q̈.

The compiled twin of :class:`adaptarm.robots.pinocchio_robot.PinocchioRobot` for arms of 1-DOF
revolute and prismatic joints in a tree (a hand's fingers or a second arm on branches of their own) (fixed and locked joints folded into the placements and
inertias, the payload in the task frame's body), built from the Pinocchio model by
``PinocchioRobot.chain_spatial()``; ``tests/test_chain_spatial.py`` pins every kernel here to
Pinocchio on the registry's arms. Everything is computed in the world frame, in one forward pass
for the poses, axes and velocities:

* joint ``i``'s frame, from its parent ``λ(i)``'s: ``R_i = R_λ R^p_i Rot(a_i, q_i)``, ``p_i = p_λ + R_λ p^p_i``
  (plus ``w_i q_i`` for a prismatic joint), world axis ``w_i = R_λ R^p_i a_i``; only a body's
  ancestors move it (``anc``);
* the task frame's Jacobian, linear rows world-aligned: ``w_j × (p_f − p_j)`` (revolute) or ``w_j``
  (prismatic), angular rows ``w_j`` or 0; the pose task's rotation rows
  ``Jlog3(R_0ᵀR_f) R_fᵀ J_ω`` (the orientation error relative to ``R_0``, as the numpy path);
* ``J̇`` analytically: ``ẇ_j = ω_j × w_j``, and for the rotation rows the derivative of
  ``Jlog3(r) = I + ½[r]× + α(θ)[r]×²`` along ``ṙ``;
* ``D = Σ_k m_k J_{c,k}ᵀ J_{c,k} + J_{ω,k}ᵀ (R_k I_k R_kᵀ) J_{ω,k}`` (the body Jacobians of each link's
  centre of mass), ``C q̇ + G`` by the recursive Newton–Euler algorithm with the base accelerating
  at ``−g``, and ``q̈ = D⁻¹(τ − C q̇ − G)`` by a Cholesky solve.

Layout (:class:`ChainSpatial`): ``jtype`` (n,) 0 revolute, 1 prismatic; ``parent`` (n,) each joint's
parent (−1: the base; parents come first); ``anc`` (n, n) 0/1, joint j moves body k; ``axis`` (n, 3) in the joint
frame; ``Rp`` (n, 3, 3), ``pp`` (n, 3) each joint's placement in its parent's frame; ``mass`` (n,),
``com`` (n, 3), ``Icom`` (n, 3, 3) each body's inertia about its centre of mass, in its joint frame;
``fpar`` (int) ``[frame's joint, task (0 planar, 1 position, 2 pose)]``; ``Rf`` (3, 3), ``pf`` (3,)
the task frame in its joint's frame; ``R0`` (3, 3) the orientation reference; ``g`` (3,) gravity; ``arm`` (n,) each
joint's armature (rotor inertia, added to D's diagonal: Pinocchio's ``model.armature``, MuJoCo's ``dof_armature``).
Work (:class:`ChainSpatialWork`): ``R`` (n + 1, 3, 3), ``P`` (n + 1, 3), ``V`` (k, n + 1, 3) the
per-joint vectors below, ``M3`` (8, 3, 3) small matrices, ``T`` (2, 6, n) Jacobian work, ``Jb`` (n, 6, n)
each body's centre-of-mass Jacobian, ``Iw`` (n, 3, 3) its world inertia, ``dJ`` (6, n) a derivative of one.
"""

from __future__ import annotations

import math
import weakref
from collections import namedtuple

import numpy as np

from .jit import kernel
from .linalg import spd_solve

__all__ = ["from_robot", "work_arrays", "task_rows", "TASK_DIMS", "ChainSpatial", "ChainSpatialWork", "spatial_forward", "spatial_task", "spatial_jdot",
           "spatial_mass_matrix", "spatial_bias", "spatial_coriolis_matrix", "spatial_forward_dynamics", "log3", "jlog3",
           "TASK_PLANAR", "TASK_POSITION", "TASK_POSE"]

ChainSpatial = namedtuple("ChainSpatial", ["jtype", "parent", "anc", "axis", "Rp", "pp", "mass", "com", "Icom", "fpar",
                                           "Rf", "pf", "R0", "g", "arm"])
ChainSpatialWork = namedtuple("ChainSpatialWork", ["R", "P", "V", "M3", "T", "Jb", "Iw", "dJ"])

TASK_PLANAR, TASK_POSITION, TASK_POSE = 0, 1, 2
#: the task rows of each task code (``fpar[1]``)
TASK_DIMS = {TASK_PLANAR: 2, TASK_POSITION: 3, TASK_POSE: 6}
#: rows of ``ChainSpatialWork.V`` (per joint, world frame): axis w, angular velocity ω, origin velocity v,
#: ω̇, origin acceleration a, centre of mass c, its acceleration, force F, moment N
V_W, V_OM, V_V, V_OMD, V_A, V_C, V_AC, V_F, V_N = range(9)
#: ``ChainSpatialWork.M3``: the task frame's R_f, R_rel, Jlog3, its derivative, scratch
M_RF, M_RREL, M_JLOG, M_DJLOG, M_S0, M_S1, M_S2, M_S3 = range(8)


@kernel(inline="always")
def _rot_axis(a, q, out):
    """Rodrigues: ``out = Rot(a, q)`` for a unit axis ``a``."""
    c = math.cos(q)
    s = math.sin(q)
    v = 1.0 - c
    x, y, z = a[0], a[1], a[2]
    out[0, 0] = c + x * x * v
    out[0, 1] = x * y * v - z * s
    out[0, 2] = x * z * v + y * s
    out[1, 0] = y * x * v + z * s
    out[1, 1] = c + y * y * v
    out[1, 2] = y * z * v - x * s
    out[2, 0] = z * x * v - y * s
    out[2, 1] = z * y * v + x * s
    out[2, 2] = c + z * z * v


@kernel(inline="always")
def _mm3(A, B, C):
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@kernel(inline="always")
def _mv3(A, x, out):
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@kernel(inline="always")
def _cross(a, b, out):
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    out[0] = x
    out[1] = y
    out[2] = z


@kernel(inline="always")
def _point_column(revolute, w, pj, point, d, out):
    """Column j of a point's Jacobian (``out``: 6, linear rows first) for joint j at ``pj`` with world
    axis ``w``: ``[w × (point − p_j); w]`` (revolute) or ``[w; 0]`` (prismatic); ``d`` work."""
    if revolute:
        for i in range(3):
            d[i] = point[i] - pj[i]
        _cross(w, d, out[0:3])
        for i in range(3):
            out[3 + i] = w[i]
    else:
        for i in range(3):
            out[i] = w[i]
            out[3 + i] = 0.0


@kernel()
def spatial_forward(ch, q, qd, cw):
    """Poses ``R[i+1], P[i+1]`` of every joint frame (row 0 the base), world axes, and — with the
    joint velocities — angular velocities and origin velocities (rows ``V_OM``, ``V_V``)."""
    R, P, V, S = cw.R, cw.P, cw.V, cw.M3
    n = q.size
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
        P[0, i] = 0.0
        V[V_OM, 0, i] = 0.0
        V[V_V, 0, i] = 0.0
    for k in range(n):
        pk = ch.parent[k] + 1  # the parent's row (0: the base)
        Rq = S[M_S0]
        Rpre = S[M_S1]
        _mm3(R[pk], ch.Rp[k], Rpre)  # parent frame then the placement
        _mv3(R[pk], ch.pp[k], P[k + 1])
        _mv3(Rpre, ch.axis[k], V[V_W, k + 1])
        for i in range(3):
            P[k + 1, i] += P[pk, i]
        if ch.jtype[k] == 0:
            _rot_axis(ch.axis[k], q[k], Rq)
            _mm3(Rpre, Rq, R[k + 1])
        else:
            for i in range(3):
                for j in range(3):
                    R[k + 1, i, j] = Rpre[i, j]
                P[k + 1, i] += V[V_W, k + 1, i] * q[k]
        # velocities: ω_k = ω_{k−1} + w_k q̇_k, v_k = v_{k−1} + ω_{k−1} × (p_k − p_{k−1}) (+ w_k q̇_k)
        d = S[M_S2, 0]
        c = S[M_S2, 1]
        for i in range(3):
            d[i] = P[k + 1, i] - P[pk, i]
        _cross(V[V_OM, pk], d, c)
        for i in range(3):
            wq = V[V_W, k + 1, i] * qd[k]
            V[V_V, k + 1, i] = V[V_V, pk, i] + c[i] + (wq if ch.jtype[k] == 1 else 0.0)
            V[V_OM, k + 1, i] = V[V_OM, pk, i] + (wq if ch.jtype[k] == 0 else 0.0)


@kernel(inline="always")
def log3(R, r):
    """``r = log(R)`` (the rotation vector), as Pinocchio's ``log3`` (robust up to θ = π); returns θ."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    vx = 0.5 * (R[2, 1] - R[1, 2])
    vy = 0.5 * (R[0, 2] - R[2, 0])
    vz = 0.5 * (R[1, 0] - R[0, 1])
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = 0.5 * (tr - 1.0)
    th = math.atan2(s, c)
    if s > 1e-3 or c > 0.0:
        f = th / s if s > 1e-12 else 1.0 + th * th / 6.0
        r[0] = f * vx
        r[1] = f * vy
        r[2] = f * vz
        return th
    # near θ = π the skew part vanishes: the axis from the symmetric part (R + Rᵀ)/2 = cI + (1 − c) a aᵀ,
    # its largest component from the diagonal and the others from the off-diagonals (no small square
    # roots), its sign from the skew part (which is sin θ · a)
    k = 1.0 / (1.0 - c)
    d0, d1, d2 = R[0, 0], R[1, 1], R[2, 2]
    if d0 >= d1 and d0 >= d2:
        ax = math.sqrt(max(0.0, (d0 - c) * k))
        ay = 0.5 * (R[0, 1] + R[1, 0]) * k / ax
        az = 0.5 * (R[0, 2] + R[2, 0]) * k / ax
    elif d1 >= d2:
        ay = math.sqrt(max(0.0, (d1 - c) * k))
        ax = 0.5 * (R[0, 1] + R[1, 0]) * k / ay
        az = 0.5 * (R[1, 2] + R[2, 1]) * k / ay
    else:
        az = math.sqrt(max(0.0, (d2 - c) * k))
        ax = 0.5 * (R[0, 2] + R[2, 0]) * k / az
        ay = 0.5 * (R[1, 2] + R[2, 1]) * k / az
    if ax * vx + ay * vy + az * vz < 0.0:
        ax, ay, az = -ax, -ay, -az
    nrm = math.sqrt(ax * ax + ay * ay + az * az)
    r[0] = th * ax / nrm
    r[1] = th * ay / nrm
    r[2] = th * az / nrm
    return th


@kernel(inline="always")
def _alpha(th):
    """α(θ) = 1/θ² − (1 + cos θ)/(2θ sin θ) of Jlog3, and dα/dθ (series below θ = 1e-3)."""
    if th < 1e-3:
        t2 = th * th
        return 1.0 / 12.0 + t2 / 720.0, th / 360.0 + t2 * th / 15120.0
    s = math.sin(th)
    c = math.cos(th)
    half_cot = (1.0 + c) / s  # cot(θ/2)
    a = 1.0 / (th * th) - half_cot / (2.0 * th)
    csc2h = 2.0 / (1.0 - c)  # csc²(θ/2)
    da = -2.0 / (th * th * th) + (th * csc2h + 2.0 * half_cot) / (4.0 * th * th)
    return a, da


@kernel(inline="always")
def _skew(r, K):
    K[0, 0] = 0.0
    K[0, 1] = -r[2]
    K[0, 2] = r[1]
    K[1, 0] = r[2]
    K[1, 1] = 0.0
    K[1, 2] = -r[0]
    K[2, 0] = -r[1]
    K[2, 1] = r[0]
    K[2, 2] = 0.0


@kernel(inline="always")
def jlog3(r, th, K, K2, out):
    """``Jlog3 = I + ½[r]× + α(θ)[r]×²`` into ``out`` (``K``, ``K2`` work)."""
    a, _ = _alpha(th)
    _skew(r, K)
    _mm3(K, K, K2)
    for i in range(3):
        for j in range(3):
            out[i, j] = (1.0 if i == j else 0.0) + 0.5 * K[i, j] + a * K2[i, j]


@kernel()
def spatial_task(ch, q, cw, x, J):
    """Task position ``x`` (m,) and Jacobian ``J`` (m × n) at ``q`` (after :func:`spatial_forward`)."""
    R, P, V, S, T = cw.R, cw.P, cw.V, cw.M3, cw.T
    n = q.size
    fj = ch.fpar[0] + 1
    task = ch.fpar[1]
    Rf = S[M_RF]
    _mm3(R[fj], ch.Rf, Rf)
    pfw = S[M_S3, 0]
    _mv3(R[fj], ch.pf, pfw)
    for i in range(3):
        pfw[i] += P[fj, i]
    # world Jacobian of the frame: T[0] rows 0–2 linear, 3–5 angular
    d = S[M_S3, 1]
    c = S[M_S3, 2]
    for j in range(n):
        if not ch.anc[j, fj - 1]:  # joint j does not move the frame
            for i in range(6):
                T[0, i, j] = 0.0
            continue
        _point_column(ch.jtype[j] == 0, V[V_W, j + 1], P[j + 1], pfw, d, T[0, :, j])
    rows = 2 if task == TASK_PLANAR else 3
    for i in range(rows):
        x[i] = pfw[i]
        for j in range(n):
            J[i, j] = T[0, i, j]
    if task != TASK_POSE:
        return
    Rrel = S[M_RREL]
    for i in range(3):
        for j in range(3):
            Rrel[i, j] = ch.R0[0, i] * Rf[0, j] + ch.R0[1, i] * Rf[1, j] + ch.R0[2, i] * Rf[2, j]
    r = S[M_S3, 1]
    th = log3(Rrel, r)
    for i in range(3):
        x[3 + i] = r[i]
    Jl = S[M_JLOG]
    jlog3(r, th, S[M_S0], S[M_S1], Jl)
    # rotation rows: Jlog3 · R_fᵀ · J_ω (the angular columns in the frame's own axes)
    for j in range(n):
        for i in range(3):
            c[i] = Rf[0, i] * T[0, 3, j] + Rf[1, i] * T[0, 4, j] + Rf[2, i] * T[0, 5, j]
        for i in range(3):
            J[3 + i, j] = Jl[i, 0] * c[0] + Jl[i, 1] * c[1] + Jl[i, 2] * c[2]


@kernel()
def spatial_jdot(ch, q, qd, cw, J, Jd):
    """``J̇`` (m × n) at ``(q, q̇)``, after :func:`spatial_forward` and :func:`spatial_task` (``J``)."""
    P, V, S, T = cw.P, cw.V, cw.M3, cw.T
    n = q.size
    fj = ch.fpar[0] + 1
    task = ch.fpar[1]
    Rf = S[M_RF]
    pfw = S[M_S3, 0]  # left there by spatial_task
    # the frame's velocity: v_f = v_fj + ω_fj × (p_f − p_fj), angular ω_fj
    d = S[M_S3, 1]
    vf = S[M_S3, 2]
    for i in range(3):
        d[i] = pfw[i] - P[fj, i]
    _cross(V[V_OM, fj], d, vf)
    for i in range(3):
        vf[i] += V[V_V, fj, i]
    om_f = V[V_OM, fj]
    e = S[M_S2, 0]
    f = S[M_S2, 1]
    g = S[M_S2, 2]
    for j in range(n):
        if not ch.anc[j, fj - 1]:
            for i in range(6):
                T[1, i, j] = 0.0
            continue
        w = V[V_W, j + 1]
        _cross(V[V_OM, j + 1], w, e)  # ẇ_j
        if ch.jtype[j] == 0:
            for i in range(3):
                d[i] = pfw[i] - P[j + 1, i]
                g[i] = vf[i] - V[V_V, j + 1, i]
            _cross(e, d, f)
            _cross(w, g, d)
            for i in range(3):
                T[1, i, j] = f[i] + d[i]
                T[1, 3 + i, j] = e[i]
        else:
            for i in range(3):
                T[1, i, j] = e[i]
                T[1, 3 + i, j] = 0.0
    rows = 2 if task == TASK_PLANAR else 3
    for i in range(rows):
        for j in range(n):
            Jd[i, j] = T[1, i, j]
    if task != TASK_POSE:
        return
    # rotation rows: d/dt [Jlog3(r) R_fᵀ J_ω] = J̇log3 R_fᵀ J_ω + Jlog3 R_fᵀ (J̇_ω − ω_f × J_ω)
    r = S[M_S3, 1]
    Rrel = S[M_RREL]
    th = log3(Rrel, r)
    rd = S[M_S3, 2]
    for i in range(3):
        s = 0.0
        for j in range(n):
            s += J[3 + i, j] * qd[j]
        rd[i] = s  # ṙ = J_rot q̇
    a, da = _alpha(th)
    thd = (r[0] * rd[0] + r[1] * rd[1] + r[2] * rd[2]) / th if th > 1e-12 else 0.0
    K = S[M_S0]
    Kd = S[M_S1]
    _skew(r, K)
    _skew(rd, Kd)
    Dj = S[M_DJLOG]
    for i in range(3):
        for k in range(3):
            kk = 0.0
            kkd = 0.0
            for m in range(3):
                kk += K[i, m] * K[m, k]
                kkd += Kd[i, m] * K[m, k] + K[i, m] * Kd[m, k]
            Dj[i, k] = 0.5 * Kd[i, k] + da * thd * kk + a * kkd
    Jl = S[M_JLOG]
    for j in range(n):
        for i in range(3):
            e[i] = Rf[0, i] * T[0, 3, j] + Rf[1, i] * T[0, 4, j] + Rf[2, i] * T[0, 5, j]  # R_fᵀ J_ω
        _cross(om_f, T[0, 3:6, j], f)
        for i in range(3):
            g[i] = T[1, 3 + i, j] - f[i]
        for i in range(3):
            f[i] = Rf[0, i] * g[0] + Rf[1, i] * g[1] + Rf[2, i] * g[2]  # R_fᵀ (J̇_ω − ω_f × J_ω)
        for i in range(3):
            Jd[3 + i, j] = (Dj[i, 0] * e[0] + Dj[i, 1] * e[1] + Dj[i, 2] * e[2]
                            + Jl[i, 0] * f[0] + Jl[i, 1] * f[1] + Jl[i, 2] * f[2])


@kernel()
def spatial_mass_matrix(ch, q, cw, D):
    """``D(q)`` (n × n) after :func:`spatial_forward`: the sum over links of their centre-of-mass
    Jacobians weighted by mass and world inertia (:func:`_body_jacobians`), plus the joints' armature."""
    S = cw.M3
    n = q.size
    _body_jacobians(ch, cw)
    u = S[M_S3, 2]
    for i in range(n):
        for j in range(n):
            D[i, j] = 0.0
    for k in range(n):
        Jk, Iw, mk = cw.Jb[k], cw.Iw[k], ch.mass[k]
        for a in range(k + 1):
            if not ch.anc[a, k]:
                continue
            _mv3(Iw, Jk[3:6, a], u)
            for b in range(a + 1):
                if not ch.anc[b, k]:
                    continue
                s = mk * (Jk[0, a] * Jk[0, b] + Jk[1, a] * Jk[1, b] + Jk[2, a] * Jk[2, b])
                s += u[0] * Jk[3, b] + u[1] * Jk[4, b] + u[2] * Jk[5, b]
                D[a, b] += s
    for a in range(n):
        D[a, a] += ch.arm[a]
        for b in range(a + 1, n):
            D[a, b] = D[b, a]


@kernel()
def spatial_bias(ch, q, qd, cw, h, gravity):
    """``h = C(q, q̇) q̇ + G(q)`` (``gravity`` true) or ``C q̇`` alone, by recursive Newton–Euler
    with q̈ = 0, after :func:`spatial_forward` (same ``q̇``)."""
    R, P, V, S = cw.R, cw.P, cw.V, cw.M3
    n = q.size
    for i in range(3):
        V[V_OMD, 0, i] = 0.0
        V[V_A, 0, i] = -ch.g[i] if gravity else 0.0
    d = S[M_S3, 0]
    u = S[M_S3, 1]
    t = S[M_S3, 2]
    for k in range(n):
        pk = ch.parent[k] + 1
        om0 = V[V_OM, pk]
        om1 = V[V_OM, k + 1]
        w = V[V_W, k + 1]
        # ω̇_k = ω̇_{k−1} + ω_{k−1} × w_k q̇_k (revolute); a_k = a_{k−1} + ω̇_{k−1} × d + ω_{k−1} × (ω_{k−1} × d)
        # (+ 2 ω_{k−1} × w_k q̇_k prismatic), d = p_k − p_{k−1}
        _cross(om0, w, u)
        for i in range(3):
            V[V_OMD, k + 1, i] = V[V_OMD, pk, i] + (u[i] * qd[k] if ch.jtype[k] == 0 else 0.0)
            d[i] = P[k + 1, i] - P[pk, i]
        _cross(V[V_OMD, pk], d, t)
        _cross(om0, d, u)
        _cross(om0, u, d)
        for i in range(3):
            V[V_A, k + 1, i] = V[V_A, pk, i] + t[i] + d[i]
        if ch.jtype[k] == 1:
            _cross(om0, w, u)
            for i in range(3):
                V[V_A, k + 1, i] += 2.0 * u[i] * qd[k]
        # centre of mass: r = R c, a_c = a + ω̇ × r + ω × (ω × r); force m a_c, moment I ω̇ + ω × I ω
        _mv3(R[k + 1], ch.com[k], V[V_C, k + 1])
        r = V[V_C, k + 1]
        _cross(V[V_OMD, k + 1], r, t)
        _cross(om1, r, u)
        _cross(om1, u, d)
        for i in range(3):
            V[V_AC, k + 1, i] = V[V_A, k + 1, i] + t[i] + d[i]
            V[V_F, k + 1, i] = ch.mass[k] * V[V_AC, k + 1, i]
        Iw = S[M_S1]
        _mm3(R[k + 1], ch.Icom[k], S[M_S0])
        for i in range(3):
            for j in range(3):
                Iw[i, j] = S[M_S0, i, 0] * R[k + 1, j, 0] + S[M_S0, i, 1] * R[k + 1, j, 1] + S[M_S0, i, 2] * R[k + 1, j, 2]
        _mv3(Iw, V[V_OMD, k + 1], t)
        _mv3(Iw, om1, u)
        _cross(om1, u, d)
        for i in range(3):
            V[V_N, k + 1, i] = t[i] + d[i]
    # backward, children before parents (a child's index is larger): τ_k from the subtree's force and
    # moment about p_k, then F_parent += F_k, N_parent += N_k + (p_k − p_parent) × F_k
    for k in range(n):
        _cross(V[V_C, k + 1], V[V_F, k + 1], u)
        for i in range(3):
            V[V_N, k + 1, i] += u[i]
    for k in range(n - 1, -1, -1):
        w = V[V_W, k + 1]
        src = V[V_N, k + 1] if ch.jtype[k] == 0 else V[V_F, k + 1]
        h[k] = w[0] * src[0] + w[1] * src[1] + w[2] * src[2]
        pk = ch.parent[k] + 1
        if pk > 0:
            for i in range(3):
                d[i] = P[k + 1, i] - P[pk, i]
            _cross(d, V[V_F, k + 1], u)
            for i in range(3):
                V[V_F, pk, i] += V[V_F, k + 1, i]
                V[V_N, pk, i] += V[V_N, k + 1, i] + u[i]


@kernel()
def _body_jacobians(ch, cw):
    """Every body's centre-of-mass Jacobian (``Jb[k]``: linear rows 0–2, angular 3–5) and world
    inertia about its centre (``Iw[k]``), after :func:`spatial_forward`; ``V[V_C]`` gets the centres."""
    R, P, V, S = cw.R, cw.P, cw.V, cw.M3
    n = ch.jtype.size
    c = S[M_S3, 0]
    d = S[M_S3, 1]
    for k in range(n):
        _mv3(R[k + 1], ch.com[k], c)
        for i in range(3):
            c[i] += P[k + 1, i]
            V[V_C, k + 1, i] = c[i]
        _mm3(R[k + 1], ch.Icom[k], S[M_S0])
        for i in range(3):
            for j in range(3):
                cw.Iw[k, i, j] = (S[M_S0, i, 0] * R[k + 1, j, 0] + S[M_S0, i, 1] * R[k + 1, j, 1]
                                  + S[M_S0, i, 2] * R[k + 1, j, 2])
        Jk = cw.Jb[k]
        for j in range(n):
            if ch.anc[j, k]:
                _point_column(ch.jtype[j] == 0, V[V_W, j + 1], P[j + 1], c, d, Jk[:, j])
            else:
                for i in range(6):
                    Jk[i, j] = 0.0


@kernel()
def spatial_coriolis_matrix(ch, q, qd, cw, dD, C):
    """The Christoffel ``C(q, q̇)``, ``C_kj = Σ_i ½(∂D_kj/∂q_i + ∂D_ki/∂q_j − ∂D_ij/∂q_k) q̇_i`` (the
    matrix Pinocchio's ``computeCoriolisMatrix`` gives), computed as ``C = ½(Ḋ + M − Mᵀ)`` with
    ``Ḋ = Σ_i ∂D/∂q_i q̇_i`` and ``M = ∂(D q̇)/∂q`` (q̇ held): D being symmetric, the second term of
    the sum is ``M_kj`` and the third ``M_jk`` — the same matrix.

    For each body k and each joint m that moves it, the derivative ``dJ`` of the body's
    centre-of-mass Jacobian along q_m is exact (a revolute joint m turns everything beyond it about
    its axis: ``dv = w_m × v`` for a direction, ``w_m × (x − p_m)`` for a point, ``[w_m]× I − I [w_m]×``
    for an inertia; a prismatic one moves the points beyond it along ``w_m``); it gives the body's
    part of column m of M, ``m_k (dJ_vᵀ v_k + J_vᵀ dJ_v q̇) + dJ_ωᵀ I ω_k + J_ωᵀ (I dJ_ω q̇ + dI ω_k)``, and
    its ``J̇ = Σ_m q̇_m dJ``, from which the body's part of Ḋ follows (İ = [ω_k]× I − I [ω_k]×): O(n³)
    in all, where forming every ∂D/∂q_m was O(n⁴). Work: ``dD[0]`` (Ḋ), ``dD[1]`` (M, n > 1), the
    chain work's ``T[1]`` (a body's J̇), ``dJ`` and small vectors in ``M3``. After :func:`spatial_forward`.
    For recording only."""
    P, V, S = cw.P, cw.V, cw.M3
    n = q.size
    _body_jacobians(ch, cw)
    dJ = cw.dJ
    Jdk = cw.T[1]
    u = S[M_S3, 0]
    d = S[M_S3, 1]
    e = S[M_S3, 2]
    vk = S[M_DJLOG, 0]
    wk = S[M_DJLOG, 1]
    Iwk = S[M_DJLOG, 2]
    dv = S[M_JLOG, 0]
    dw = S[M_JLOG, 1]
    t3 = S[M_JLOG, 2]
    Dd = dD[0]
    M = dD[1 if n > 1 else 0]
    for a in range(n):
        for b in range(n):
            Dd[a, b] = 0.0
            if n > 1:
                M[a, b] = 0.0
    for k in range(n):
        Jk = cw.Jb[k]
        Ik = cw.Iw[k]
        mk = ch.mass[k]
        for i in range(3):
            s1 = 0.0
            s2 = 0.0
            for j in range(n):
                s1 += Jk[i, j] * qd[j]
                s2 += Jk[3 + i, j] * qd[j]
            vk[i] = s1  # the centre of mass's velocity
            wk[i] = s2  # the body's angular velocity
        _mv3(Ik, wk, Iwk)
        for i in range(6):
            for j in range(n):
                Jdk[i, j] = 0.0
        for m in range(n):
            if not ch.anc[m, k]:
                continue
            wm = V[V_W, m + 1]
            rev_m = ch.jtype[m] == 0
            for j in range(n):
                for i in range(6):
                    dJ[i, j] = 0.0
                if not ch.anc[j, k]:
                    continue
                beyond = ch.anc[m, j] != 0 and m != j  # m moves joint j itself
                wj = V[V_W, j + 1]
                if ch.jtype[j] == 0:
                    if rev_m and beyond:
                        _cross(wm, Jk[0:3, j], u)
                        _cross(wm, wj, e)
                        for i in range(3):
                            dJ[i, j] = u[i]
                            dJ[3 + i, j] = e[i]
                    elif rev_m:
                        for i in range(3):
                            d[i] = V[V_C, k + 1, i] - P[m + 1, i]
                        _cross(wm, d, e)
                        _cross(wj, e, u)
                        for i in range(3):
                            dJ[i, j] = u[i]
                    elif not beyond:
                        _cross(wj, wm, u)
                        for i in range(3):
                            dJ[i, j] = u[i]
                elif rev_m and beyond:
                    _cross(wm, wj, u)
                    for i in range(3):
                        dJ[i, j] = u[i]
            qdm = qd[m]
            for i in range(3):
                dv[i] = 0.0
                dw[i] = 0.0
            for j in range(n):
                for i in range(6):
                    Jdk[i, j] += qdm * dJ[i, j]
                for i in range(3):
                    dv[i] += dJ[i, j] * qd[j]
                    dw[i] += dJ[3 + i, j] * qd[j]
            if n == 1:
                continue
            _mv3(Ik, dw, t3)  # I dJ_ω q̇ + dI ω_k, dI ω = w_m × (I ω) − I (w_m × ω)
            if rev_m:
                _cross(wm, Iwk, u)
                _cross(wm, wk, d)
                _mv3(Ik, d, e)
                for i in range(3):
                    t3[i] += u[i] - e[i]
            for a in range(n):
                if not ch.anc[a, k]:
                    continue
                s_ = 0.0
                for i in range(3):
                    s_ += mk * (dJ[i, a] * vk[i] + Jk[i, a] * dv[i]) + dJ[3 + i, a] * Iwk[i] + Jk[3 + i, a] * t3[i]
                M[a, m] += s_
        # the body's part of Ḋ: m (J̇_vᵀJ_v + J_vᵀJ̇_v) + J̇_ωᵀ I J_ω + J_ωᵀ I J̇_ω + J_ωᵀ İ J_ω
        for a in range(n):
            if not ch.anc[a, k]:
                continue
            _mv3(Ik, Jk[3:6, a], u)  # I J_ω,a
            _mv3(Ik, Jdk[3:6, a], d)  # I J̇_ω,a
            _cross(wk, u, e)  # İ J_ω,a = ω × (I J_ω,a) − I (ω × J_ω,a)
            _cross(wk, Jk[3:6, a], t3)
            _mv3(Ik, t3, dv)
            for i in range(3):
                e[i] -= dv[i]
            for b in range(n):
                if not ch.anc[b, k]:
                    continue
                s_ = 0.0
                for i in range(3):
                    s_ += mk * (Jdk[i, a] * Jk[i, b] + Jk[i, a] * Jdk[i, b])
                    s_ += (d[i] + e[i]) * Jk[3 + i, b] + u[i] * Jdk[3 + i, b]
                Dd[a, b] += s_
    for a in range(n):
        for b in range(n):
            C[a, b] = 0.5 * (Dd[a, b] + M[a, b] - M[b, a]) if n > 1 else 0.5 * Dd[a, b]


@kernel()
def spatial_forward_dynamics(ch, q, qd, tau, cw, D, L, h, qdd):
    """``q̈ = D⁻¹(τ − C q̇ − G)`` by a Cholesky solve (``D``, ``L``, ``h`` work: left holding D, its
    factor and τ − C q̇ − G); returns False when D is not positive definite."""
    spatial_forward(ch, q, qd, cw)
    spatial_mass_matrix(ch, q, cw, D)
    spatial_bias(ch, q, qd, cw, h, True)
    for i in range(q.size):
        h[i] = tau[i] - h[i]
    return spd_solve(D, h, L, qdd)


# ------------------------------------------------------------------ from a Pinocchio model


def task_rows(ch) -> int:
    """How many task rows a chain's task has (2 planar, 3 position, 6 pose)."""
    return TASK_DIMS[int(ch.fpar[1])]


def work_arrays(n: int) -> ChainSpatialWork:
    """The work arrays of an ``n``-joint chain (:class:`ChainSpatialWork`)."""
    return ChainSpatialWork(np.zeros((n + 1, 3, 3)), np.zeros((n + 1, 3)), np.zeros((9, n + 1, 3)), np.zeros((8, 3, 3)),
                            np.zeros((2, 6, n)), np.zeros((n, 6, n)), np.zeros((n, 3, 3)), np.zeros((6, n)))


def from_robot(robot):
    """``(ChainSpatial or None, reason)``: the arrays of a :class:`~adaptarm.robots.pinocchio_robot.PinocchioRobot`
    (its reduced model: locked joints folded, the payload in the task frame's body) or of an MJCF arm,
    :class:`~adaptarm.robots.mjcf.MujocoArm` (:func:`_mujoco_arrays`: its held joints folded), or ``None`` and
    why when its joints are not all 1-DOF revolute or prismatic. Remembered per robot
    object (a robot's model never changes after it is made)."""
    key = id(robot)
    hit = _BUILT.get(key)
    if hit is not None and hit[0]() is robot:
        return hit[1]
    out = _arrays(robot)
    try:
        _BUILT[key] = (weakref.ref(robot, lambda _r, k=key: _BUILT.pop(k, None)), out)
    except TypeError:  # an object without weak references is not remembered
        pass
    return out


_BUILT: dict = {}


def _ancestors(parent) -> np.ndarray:
    """``anc[j, k] = 1``: joint j moves body k (j is k or one of its ancestors); 0/1 integers as in the arena, so the
    kernels compile once for a chain from here and one from an arena."""
    n = len(parent)
    anc = np.zeros((n, n), dtype=np.int64)
    for k in range(n):
        j = k
        while j >= 0:
            anc[j, k] = 1
            j = parent[j]
    return anc


def _arrays(robot):
    model = getattr(robot, "model", None)
    if model is not None and hasattr(model, "body_parentid") and hasattr(robot, "frame_site"):
        return _mujoco_arrays(robot)
    if model is None or not hasattr(model, "jointPlacements"):
        return None, f"{type(robot).__name__} is not a Pinocchio arm"
    n = int(model.nv)
    if model.nq != n:
        return None, "a joint with more than one configuration coordinate (continuous, spherical, free)"
    parent = np.array([int(model.parents[k + 1]) - 1 for k in range(n)], dtype=np.int64)
    if any(parent[k] >= k for k in range(n)):  # pragma: no cover - Pinocchio orders parents first
        return None, "the joints are not ordered parents first"
    anc = _ancestors(parent)
    jtype, axis = np.zeros(n, np.int64), np.zeros((n, 3))
    Rp, pp = np.zeros((n, 3, 3)), np.zeros((n, 3))
    mass, com, Icom = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for k in range(n):
        jm = model.joints[k + 1]
        if jm.nv != 1:
            return None, f"joint {model.names[k + 1]!r} has {jm.nv} degrees of freedom"
        jd = jm.createData()
        jm.calc(jd, np.zeros(1))
        S = np.asarray(jd.S).reshape(6)
        lin, ang = S[:3], S[3:]
        if np.linalg.norm(ang) > 0.5 and np.linalg.norm(lin) < 1e-12:
            jtype[k], axis[k] = 0, ang / np.linalg.norm(ang)
        elif np.linalg.norm(lin) > 0.5 and np.linalg.norm(ang) < 1e-12:
            jtype[k], axis[k] = 1, lin / np.linalg.norm(lin)
        else:
            return None, f"joint {model.names[k + 1]!r} is neither revolute nor prismatic"
        M = model.jointPlacements[k + 1]
        Rp[k], pp[k] = M.rotation, M.translation
        Y = model.inertias[k + 1]
        mass[k], com[k], Icom[k] = Y.mass, Y.lever, Y.inertia
    f = model.frames[robot.fid]
    jid = int(f.parentJoint if hasattr(f, "parentJoint") else f.parent)
    if jid < 1:
        return None, "the task frame is on the base, not on the arm"
    task = {"planar": TASK_PLANAR, "position": TASK_POSITION, "pose": TASK_POSE}[robot.task]
    fpar = np.array([jid - 1, task], dtype=np.int64)
    g = np.asarray(model.gravity.linear, dtype=float).copy()
    arm = np.asarray(getattr(model, "armature", np.zeros(n)), dtype=float).reshape(-1)[:n].copy()
    arrays = (jtype, parent, anc, axis, Rp, pp, mass, com, Icom, fpar, np.array(f.placement.rotation), np.array(f.placement.translation),
              np.array(robot.R0, dtype=float), g, arm)
    return ChainSpatial(*(np.ascontiguousarray(a) for a in arrays)), ""


# ------------------------------------------------------------------ from a MuJoCo model


def _quat_mat(qt) -> np.ndarray:
    """The rotation matrix of a quaternion ``(w, x, y, z)`` (MuJoCo's order), normalised first as MuJoCo does."""
    w, x, y, z = (float(v) for v in np.asarray(qt, dtype=float) / np.linalg.norm(qt))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rot(a, th) -> np.ndarray:
    out = np.empty((3, 3))
    c, s, v = math.cos(th), math.sin(th), 1.0 - math.cos(th)
    x, y, z = a
    out[:] = [[c + x * x * v, x * y * v - z * s, x * z * v + y * s], [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
              [z * x * v - y * s, z * y * v + x * s, c + z * z * v]]
    return out


def _mujoco_arrays(arm):
    """The spatial chain of an MJCF arm (:class:`~adaptarm.robots.mjcf.MujocoArm`), read from its compiled MuJoCo
    model (the payload already merged into the frame's body) as ``mj_kinematics`` poses the bodies:

    * each body's frame is its parent's composed with ``body_pos``/``body_quat``, then its joints in order: a hinge
      rotates about its anchor ``jnt_pos`` by ``Rot(axis, qpos − qpos0)``, a slide translates by
      ``axis (qpos − qpos0)``, a ball by its quaternion about its anchor, a free joint sets the pose;
    * an arm joint becomes chain joint ``k`` (the robot's order): its frame at the anchor, with the body's
      orientation, its placement the pose reached so far relative to the chain joint below it (``qpos0``
      folded in: ``Rp = R·Rot(a, −q₀)`` for a hinge, ``pp`` shifted by ``−R a q₀`` for a slide); every other joint
      is held at the arm's hold value and folded into the placements as a fixed transform;
    * each body's inertia (``body_mass``, ``body_ipos``, ``body_iquat``/``body_inertia``) joins the chain joint that
      moves it (parallel-axis theorem; bodies no arm joint moves are left out, as they are from the arm's block of
      MuJoCo's mass matrix), ``dof_armature`` is the chain's armature, ``opt.gravity`` its gravity.

    The chain then gives x, J, J̇, D and C q̇ + G equal to MuJoCo's ``mj_kinematics``/``mj_jac``/``mj_jacDot``/
    ``mj_crb``/``mj_rne`` on the arm's joints to round-off (``tests/test_mjcf_chain.py``)."""
    import mujoco as mj

    model = arm.model
    n = int(arm.n_joints)
    hold = np.asarray(arm.hold_qpos, dtype=float)
    which = {int(j): k for k, j in enumerate(arm.joint_ids)}
    HINGE, SLIDE, BALL = int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE), int(mj.mjtJoint.mjJNT_BALL)
    jtype, parent, axis = np.zeros(n, np.int64), np.full(n, -1, np.int64), np.zeros((n, 3))
    Rp, pp, arm_inertia = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros(n)
    # each body's (chain joint below it or −1, R, p relative to that joint's frame)
    pose = [(-1, np.eye(3), np.zeros(3))]
    links = [[] for _ in range(n)]  # (mass, com, inertia about the com) per chain joint, in its frame
    seen = 0
    for b in range(1, model.nbody):
        c, R, p = pose[int(model.body_parentid[b])]
        p = p + R @ model.body_pos[b]
        R = R @ _quat_mat(model.body_quat[b])
        for j in range(int(model.body_jntadr[b]), int(model.body_jntadr[b]) + int(model.body_jntnum[b])):
            t, qa = int(model.jnt_type[j]), int(model.jnt_qposadr[j])
            a, anchor = np.array(model.jnt_axis[j], dtype=float), np.array(model.jnt_pos[j], dtype=float)
            if j in which:
                k = which[j]
                seen += 1
                q0 = float(model.qpos0[qa])
                jtype[k], parent[k], axis[k] = (0 if t == HINGE else 1), c, a
                pp[k] = p + R @ anchor
                if t == HINGE:
                    Rp[k] = R @ _rot(a, -q0)
                else:
                    Rp[k], pp[k] = R, pp[k] - (R @ a) * q0
                arm_inertia[k] = float(model.dof_armature[int(model.jnt_dofadr[j])])
                c, R, p = k, np.eye(3), -anchor
            elif t == HINGE or t == BALL:
                pa = p + R @ anchor
                R = R @ (_rot(a, hold[qa] - model.qpos0[qa]) if t == HINGE else _quat_mat(hold[qa: qa + 4]))
                p = pa - R @ anchor
            elif t == SLIDE:
                p = p + (R @ a) * (hold[qa] - model.qpos0[qa])
            else:  # a free joint: the body's pose in the world
                if c >= 0:  # pragma: no cover - MuJoCo allows free joints only in bodies on the world
                    return None, "a free joint below the arm's joints"
                R, p = _quat_mat(hold[qa + 3: qa + 7]), hold[qa: qa + 3].copy()
        pose.append((c, R, p))
        if c >= 0 and model.body_mass[b] > 0:
            Ri = R @ _quat_mat(model.body_iquat[b])
            links[c].append((float(model.body_mass[b]), p + R @ model.body_ipos[b],
                             Ri @ np.diag(model.body_inertia[b]) @ Ri.T))
    if seen != n:  # pragma: no cover - joint_map named hinge and slide joints of this model
        return None, "an arm joint is not in the model's body tree"
    if any(parent[k] >= k for k in range(n)):
        return None, "the arm's joints are not listed parents first (robot.joints)"
    mass, com, Icom = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for k, parts in enumerate(links):
        m = sum(pm for pm, _, _ in parts)
        if m <= 0:
            continue
        cm = sum(pm * pc for pm, pc, _ in parts) / m
        Ic = np.zeros((3, 3))
        for pm, pc, pI in parts:
            d = pc - cm
            Ic += pI + pm * (float(d @ d) * np.eye(3) - np.outer(d, d))
        mass[k], com[k], Icom[k] = m, cm, Ic
    anc = _ancestors(parent)
    site, body = arm.frame_site
    c, R, p = pose[body]
    if c < 0:
        return None, "the task frame is not moved by the arm's joints"
    if site >= 0:
        Rf, pf = R @ _quat_mat(model.site_quat[site]), p + R @ model.site_pos[site]
    else:
        Rf, pf = R, p
    task = {"planar": TASK_PLANAR, "position": TASK_POSITION, "pose": TASK_POSE}[arm.task]
    arrays = (jtype, parent, anc, axis, Rp, pp, mass, com, Icom, np.array([c, task], dtype=np.int64), Rf, pf,
              np.array(arm.R0, dtype=float), np.array(model.opt.gravity, dtype=float), arm_inertia)
    return ChainSpatial(*(np.ascontiguousarray(a) for a in arrays)), ""
