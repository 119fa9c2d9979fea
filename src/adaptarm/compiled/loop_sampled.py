"""The sampled-data loop in compiled form: sense, control, hold, the plant's step, record — around MuJoCo
(:func:`sampled_mujoco`, ``mj_step``) or the project's own plant (:func:`sampled_model`, RK4 on its spatial chain).

The twin of :class:`adaptarm.sim.steppers.ZOH` with a :class:`~adaptarm.sim.mujoco_plant.MujocoPlant`
whose controller and analysis model are spatial chains (URDF arms through Pinocchio): every
control period runs in one kernel — the joint state read from MuJoCo's ``qpos``/``qvel`` (views of
its memory), the state checks, sensor noise, the reference, the controller's kinematics and law
with its forward-Euler update (:func:`~adaptarm.compiled.law.realtime_core`), the torque held
through ``qfrc_applied`` or the motors' ``ctrl`` (clipped to their ranges), ``mj_step`` called
through its C symbol (``libmujoco`` loaded into the process's symbol table by
:func:`adaptarm.sim.mujoco_plant.compiled_io`), what the actuators applied, and the recorded
sample with the plant's task-space analysis (:func:`~adaptarm.compiled.loop.spatial_analysis`). The
Python loop had done the same in ~20 small calls a period, ~60 µs of Python around ~5 µs of
``mj_step``. Tests pin every recorded signal to the Python loop's.

``MujocoIO`` (:func:`adaptarm.sim.mujoco_plant.MujocoPlant.compiled_io`): ``addr`` [mjModel*, mjData*];
``qpos``, ``qvel``, ``qfrc`` (``qfrc_applied``), ``ctrl``, ``afrc`` (``actuator_force``) views of
MjData; ``idx`` (3, n) the arm's qpos and dof addresses and its actuators (−1: none, torques go to
``qfrc_applied``); ``act`` (5, n) each actuator's joint torque per unit ctrl, ctrl range low and high,
gear, and 1 where the ctrl is rounded to float32 first (a Gymnasium environment's action,
:meth:`adaptarm.sim.gym_plant.GymPlant.compiled_io`: its ``step`` is ``mj_step`` ``frame_skip`` times on
the action, and the kernel steps the same data without it); ``n_sub`` MuJoCo steps per control period.

:func:`sampled_model` is the same period with :class:`~adaptarm.sim.plant.ModelPlant` (a URDF arm through
Pinocchio as its own plant): the state is the plant's own array ``y = [q, q̇]`` (``ModelIO``), and the plant's
step is ``n_sub`` classical RK4 sub-steps of the arm's spatial chain in the segment's payload epoch
(:func:`model_rk4`, q̈ by a Cholesky solve of D(q) against C q̇ + G by Newton–Euler) under the held torque —
:meth:`ModelPlant.advance`'s step, operation for operation, with Pinocchio's ABA replaced by the chain (the two
agree to round-off; ``tests/test_lean_own.py``). :func:`sample_control` and :func:`sample_record` are the
period's two halves that both loops share.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import types

from .chain_spatial import spatial_forward, spatial_forward_dynamics, spatial_task
from .jit import kernel
from .law import realtime_core
from .linalg import weighted_square_sum
from .loop import measure, ref_eval, saturate, spatial_analysis, write_row
from .spec import (
    IP_M,
    IP_N,
    IP_NW,
    M_CX,
    M_DX,
    M_J,
    REC_GX,
    SC_PARITY,
    SC_ROWS,
    SC_SAMPLE,
    SC_SATURATED,
    SIG_CLK,
    SIG_R,
    SIG_TAU,
    SIG_X,
    W_Q,
    W_QD,
    W_QDM,
    W_QM,
    W_RHS,
    W_X,
)

__all__ = ["MujocoIO", "ModelIO", "sampled_mujoco", "sampled_model", "mj_steps", "MJ_STEP"]

MujocoIO = namedtuple("MujocoIO", ["addr", "qpos", "qvel", "qfrc", "ctrl", "afrc", "idx", "act", "n_sub"])

#: the own plant's side (:meth:`adaptarm.sim.plant.ModelPlant.compiled_io`): its state ``y`` = [q, q̇] (the
#: plant's own array, advanced in place), ``n_sub`` RK4 sub-steps per control period, and their work
ModelIO = namedtuple("ModelIO", ["y", "n_sub", "chw", "pk", "pkm"])

#: ``mj_step(const mjModel*, mjData*)``, resolved by name when the kernel is linked (pointers as integers)
MJ_STEP = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))


@kernel(inline="always")
def sample_control(k, dt, q, qd, state_bound, nz, ref, ctl, cw, kin, kw, lw, W2, p):
    """Sample ``k`` once the true state is in ``q``, ``q̇``: the state checks (as ``Context.check``), sensor
    noise, the reference, the controller's kinematics and law with its forward-Euler update from ``W2[p]``
    into ``W2[1 − p]``; the commanded τ is in ``cw.sig[SIG_TAU]``. Returns 0, or the status of a state
    that is non-finite (1) or past ``state_bound`` (2)."""
    n = q.size
    m = ctl.ipar[IP_M]
    pw, R3, sig = lw.pw, lw.R3, cw.sig
    qm = pw[W_QM, :n]
    qdm = pw[W_QDM, :n]
    t = k * dt
    big_q = 0.0
    big_qd = 0.0
    for i in range(n):
        big_q = max(big_q, abs(q[i])) if q[i] == q[i] else math.nan
        big_qd = max(big_qd, abs(qd[i])) if qd[i] == qd[i] else math.nan
    if not (big_q <= state_bound and big_qd <= state_bound):
        return 2 if math.isfinite(big_q) and math.isfinite(big_qd) else 1
    measure(t, q, qd, nz, qm, qdm)
    ref_eval(t, ref, R3[0], R3[1], R3[2])
    spatial_forward(kin, qm, qdm, kw)
    # cw.J[:, :] is typed as any layout, as the analysis' pm[M_J, :m, :n]: spatial_task then compiles once for both
    spatial_task(kin, qm, kw, sig[SIG_X, :m], cw.J[:, :])
    sig[SIG_CLK, 0] = t  # the law's time (a funnel's ρ(t))
    realtime_core(qm, qdm, R3[0], R3[1], R3[2], W2[p], W2[1 - p], dt, ctl, cw)
    return 0


@kernel(inline="always")
def sample_record(k, k0, dt, record_every, analysis, max_cond, payload, q, qd, tau, w, ach, aw, ctl, cw, lw, rec,
                  stats, cur):
    """Record sample ``k`` as the Python loop does (every ``record_every``-th, and the first of a later
    segment) into row ``cur[SC_ROWS]`` of ``rec``, with the plant's task-space analysis from ``ach``."""
    if not (k % record_every == 0 or (k == k0 and k0 > 0)):
        return
    n = q.size
    m = ctl.ipar[IP_M]
    pw, pm, R3, col, sig = lw.pw, lw.pm, lw.R3, lw.col, cw.sig
    x = pw[W_X, :m]
    J = pm[M_J, :m, :n]
    gx0 = col[REC_GX]
    s = cur[SC_ROWS]
    spatial_analysis(ach, q, qd, sig[SIG_R, :m], analysis, max_cond, aw, pw, pm, lw.dD, x, rec[s, gx0: gx0 + m],
                     stats)
    wn = math.sqrt(weighted_square_sum(ctl.gain[1], w, 0, ctl.ipar[IP_NW]))
    write_row(s, k * dt, q, qd, tau, x, J, R3, sig, cw.H, stats[0], stats[1], stats[2], stats[3], stats[4], wn, payload,
              rec, col, pm[M_DX, :m, :m], pm[M_CX, :m, :m])
    cur[SC_ROWS] = s + 1


@kernel()
def sampled_mujoco(k0, k1, dt, record_every, analysis, mj, tau_max, state_bound, max_cond, payload, nz, ref, ctl, cw,
                   kin, kw, ach, aw, lw, W2, rec, stats, cur, budget):
    """Samples ``k0 … k1 − 1`` of the sampled-data loop (one segment between events), resuming at sample
    ``cur[SC_SAMPLE]``; recording as the Python loop does (every ``record_every``-th sample, and the
    first of a later segment) into ``rec`` from row ``cur[SC_ROWS]``, the plant's task-space analysis
    from the analysis chain ``ach`` (its payload epoch's inertias; work ``aw``) at every recorded
    sample, or (``analysis`` false) x, J and cond J only. The controller's kinematics is the chain
    ``kin`` (work ``kw``); the weights are ``W2[p]``, ``p = cur[SC_PARITY]``: the update goes to the
    other row, then the rows swap. ``stats`` (5,) is work.

    Returns ``(status, t)``: 0 the segment is done, 1 non-finite state, 2 past ``state_bound`` (at
    sample ``cur[SC_SAMPLE]``, not recorded, as the Python loop's check), 4 paused after ``budget``
    samples (call again with the same arrays to go on).
    """
    n = ctl.ipar[IP_N]
    pw, sig = lw.pw, cw.sig
    q = pw[W_Q, :n]
    qd = pw[W_QD, :n]
    tau = pw[W_RHS, :n]
    idx, act = mj.idx, mj.act
    model, data = mj.addr[0], mj.addr[1]
    done = 0
    for k in range(cur[SC_SAMPLE], k1):
        if done >= budget:
            cur[SC_SAMPLE] = k
            return 4, k * dt
        done += 1
        for i in range(n):
            q[i] = mj.qpos[idx[0, i]]
            qd[i] = mj.qvel[idx[1, i]]
        p = cur[SC_PARITY]
        status = sample_control(k, dt, q, qd, state_bound, nz, ref, ctl, cw, kin, kw, lw, W2, p)
        if status != 0:
            cur[SC_SAMPLE] = k
            return status, k * dt
        for i in range(n):  # the torque held over the period, as MujocoPlant.advance applies it
            tau[i] = saturate(sig[SIG_TAU, i], tau_max[i])
            a = idx[2, i]
            if a < 0:
                mj.qfrc[idx[1, i]] = tau[i]
            else:
                u = tau[i] / act[0, i]
                u = act[1, i] if u < act[1, i] else (act[2, i] if u > act[2, i] else u)
                mj.ctrl[a] = float(np.float32(u)) if act[4, i] != 0.0 else u
        for _ in range(mj.n_sub):
            MJ_STEP(model, data)
        sat = False
        for i in range(n):  # what the actuators applied (the force after MuJoCo's forcerange)
            if idx[2, i] >= 0:
                tau[i] = mj.afrc[idx[2, i]] * act[3, i]
            sat |= abs(tau[i] - sig[SIG_TAU, i]) > 1e-5 * (1.0 + abs(sig[SIG_TAU, i]))
        if sat:
            cur[SC_SATURATED] += 1
        sample_record(k, k0, dt, record_every, analysis, max_cond, payload, q, qd, tau, W2[p], ach, aw, ctl, cw, lw,
                      rec, stats, cur)
        cur[SC_PARITY] = 1 - p  # the period done: the weights' rows swap
    cur[SC_SAMPLE] = k1
    return 0, k1 * dt


@kernel(inline="always")
def _model_rhs(ys, tau, ch, chw, D, L, h, qdd, out):
    """``out = [q̇, q̈]`` of the plant's chain at ``ys = [q, q̇]`` under ``tau``; False when D is not SPD."""
    n = tau.size
    ok = spatial_forward_dynamics(ch, ys[:n], ys[n:], tau, chw, D, L, h, qdd)
    for i in range(n):
        out[i] = ys[n + i]
        out[n + i] = qdd[i]
    return ok


@kernel(inline="always")
def model_rk4(y, tau, hs, ch, chw, pk, pkm):
    """One classical RK4 step of ``hs`` seconds of the plant's chain under the held ``tau``, in place on
    ``y = [q, q̇]`` (:func:`adaptarm.sim.integrators.rk4_step`, its operations in its order); work ``pk``
    (8, 2n): y₀, k₁…k₄, the stage's state, h, q̈; ``pkm`` (2, n, n): D and its factor. False: D not SPD."""
    N = y.size
    n = N // 2
    y0, k1, k2, k3, k4, yt = pk[0, :N], pk[1, :N], pk[2, :N], pk[3, :N], pk[4, :N], pk[5, :N]
    hv, qdd = pk[6, :n], pk[7, :n]
    D, L = pkm[0, :n, :n], pkm[1, :n, :n]
    half = 0.5 * hs
    for i in range(N):
        y0[i] = y[i]
    ok = _model_rhs(y0, tau, ch, chw, D, L, hv, qdd, k1)
    for i in range(N):
        yt[i] = y0[i] + half * k1[i]
    ok &= _model_rhs(yt, tau, ch, chw, D, L, hv, qdd, k2)
    for i in range(N):
        yt[i] = y0[i] + half * k2[i]
    ok &= _model_rhs(yt, tau, ch, chw, D, L, hv, qdd, k3)
    for i in range(N):
        yt[i] = y0[i] + hs * k3[i]
    ok &= _model_rhs(yt, tau, ch, chw, D, L, hv, qdd, k4)
    sixth = hs / 6.0
    for i in range(N):
        y[i] = y0[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return ok


@kernel()
def sampled_model(k0, k1, dt, record_every, analysis, y, n_sub, pch, pchw, pk, pkm, tau_max, state_bound, max_cond,
                  payload, nz, ref, ctl, cw, kin, kw, ach, aw, lw, W2, rec, stats, cur, budget):
    """:func:`sampled_mujoco` with the project's own plant in place of MuJoCo
    (:class:`~adaptarm.sim.plant.ModelPlant`): its state ``y = [q, q̇]`` (the plant's own array), and each
    control period ``n_sub`` RK4 sub-steps of the plant's spatial chain ``pch`` (this payload epoch's
    inertias; work ``pchw``, ``pk``, ``pkm``) under the held, saturated torque. Returns as
    :func:`sampled_mujoco`, and 3 when the plant's mass matrix is not positive definite."""
    n = ctl.ipar[IP_N]
    pw, sig = lw.pw, cw.sig
    q = pw[W_Q, :n]
    qd = pw[W_QD, :n]
    tau = pw[W_RHS, :n]
    hs = dt / n_sub
    done = 0
    for k in range(cur[SC_SAMPLE], k1):
        if done >= budget:
            cur[SC_SAMPLE] = k
            return 4, k * dt
        done += 1
        for i in range(n):
            q[i] = y[i]
            qd[i] = y[n + i]
        p = cur[SC_PARITY]
        status = sample_control(k, dt, q, qd, state_bound, nz, ref, ctl, cw, kin, kw, lw, W2, p)
        if status != 0:
            cur[SC_SAMPLE] = k
            return status, k * dt
        sat = False
        for i in range(n):  # the torque held over the period, as ZOH clips it (the plant has no actuators)
            tau[i] = saturate(sig[SIG_TAU, i], tau_max[i])
            sat |= abs(tau[i] - sig[SIG_TAU, i]) > 1e-5 * (1.0 + abs(sig[SIG_TAU, i]))
        for _ in range(n_sub):
            if not model_rk4(y, tau, hs, pch, pchw, pk, pkm):
                cur[SC_SAMPLE] = k
                return 3, k * dt
        if sat:
            cur[SC_SATURATED] += 1
        sample_record(k, k0, dt, record_every, analysis, max_cond, payload, q, qd, tau, W2[p], ach, aw, ctl, cw, lw,
                      rec, stats, cur)
        cur[SC_PARITY] = 1 - p  # the own plant's period done
    cur[SC_SAMPLE] = k1
    return 0, k1 * dt


@kernel()
def mj_steps(addr, steps):
    """``steps`` calls of ``mj_step`` on the model and data at ``addr`` ([mjModel*, mjData*]) and nothing
    else: MuJoCo's own cost, the reference ``adaptarm bench`` divides the compiled MuJoCo loop's time by."""
    for _ in range(steps):
        MJ_STEP(addr[0], addr[1])
