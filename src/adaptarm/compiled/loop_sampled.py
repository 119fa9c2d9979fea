"""The sampled-data loop around MuJoCo in compiled form: sense, control, hold, ``mj_step``, record.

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
``qfrc_applied``); ``act`` (4, n) each actuator's joint torque per unit ctrl, ctrl range low and high,
and gear; ``n_sub`` MuJoCo steps per control period.
"""

from __future__ import annotations

import math
from collections import namedtuple

from numba import types

from .chain_spatial import spatial_forward, spatial_task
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

__all__ = ["MujocoIO", "sampled_mujoco", "MJ_STEP"]

MujocoIO = namedtuple("MujocoIO", ["addr", "qpos", "qvel", "qfrc", "ctrl", "afrc", "idx", "act", "n_sub"])

#: ``mj_step(const mjModel*, mjData*)``, resolved by name when the kernel is linked (pointers as integers)
MJ_STEP = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))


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
    m = ctl.ipar[IP_M]
    pw, pm, R3, col = lw.pw, lw.pm, lw.R3, lw.col
    sig = cw.sig
    q = pw[W_Q, :n]
    qd = pw[W_QD, :n]
    qm = pw[W_QM, :n]
    qdm = pw[W_QDM, :n]
    tau = pw[W_RHS, :n]
    x = pw[W_X, :m]
    J = pm[M_J, :m, :n]
    idx, act = mj.idx, mj.act
    model, data = mj.addr[0], mj.addr[1]
    gx0 = col[REC_GX]
    done = 0
    for k in range(cur[SC_SAMPLE], k1):
        if done >= budget:
            cur[SC_SAMPLE] = k
            return 4, k * dt
        done += 1
        t = k * dt
        big_q = 0.0
        big_qd = 0.0
        for i in range(n):
            q[i] = mj.qpos[idx[0, i]]
            qd[i] = mj.qvel[idx[1, i]]
            big_q = max(big_q, abs(q[i])) if q[i] == q[i] else math.nan
            big_qd = max(big_qd, abs(qd[i])) if qd[i] == qd[i] else math.nan
        if not (big_q <= state_bound and big_qd <= state_bound):  # as Context.check
            cur[SC_SAMPLE] = k
            return (2 if math.isfinite(big_q) and math.isfinite(big_qd) else 1), t
        measure(t, q, qd, nz, qm, qdm)
        ref_eval(t, ref, R3[0], R3[1], R3[2])
        p = cur[SC_PARITY]
        w = W2[p]
        spatial_forward(kin, qm, qdm, kw)
        spatial_task(kin, qm, kw, sig[SIG_X, :m], cw.J)
        sig[SIG_CLK, 0] = t  # the law's time (a funnel's ρ(t))
        realtime_core(qm, qdm, R3[0], R3[1], R3[2], w, W2[1 - p], dt, ctl, cw)
        for i in range(n):  # the torque held over the period, as MujocoPlant.advance applies it
            tau[i] = saturate(sig[SIG_TAU, i], tau_max[i])
            a = idx[2, i]
            if a < 0:
                mj.qfrc[idx[1, i]] = tau[i]
            else:
                u = tau[i] / act[0, i]
                mj.ctrl[a] = act[1, i] if u < act[1, i] else (act[2, i] if u > act[2, i] else u)
        for _ in range(mj.n_sub):
            MJ_STEP(model, data)
        sat = False
        for i in range(n):  # what the actuators applied (the force after MuJoCo's forcerange)
            if idx[2, i] >= 0:
                tau[i] = mj.afrc[idx[2, i]] * act[3, i]
            sat |= abs(tau[i] - sig[SIG_TAU, i]) > 1e-5 * (1.0 + abs(sig[SIG_TAU, i]))
        if sat:
            cur[SC_SATURATED] += 1
        if k % record_every == 0 or (k == k0 and k0 > 0):
            s = cur[SC_ROWS]
            spatial_analysis(ach, q, qd, sig[SIG_R, :m], analysis, max_cond, aw, pw, pm, lw.dD, x, J,
                             rec[s, gx0: gx0 + m], stats)
            wn = math.sqrt(weighted_square_sum(ctl.gain[1], w, 0, ctl.ipar[IP_NW]))
            write_row(s, t, q, qd, tau, x, J, R3, sig, cw.H, stats[0], stats[1], stats[2], stats[3], stats[4], wn, payload,
                      rec, col, pm[M_DX, :m, :m], pm[M_CX, :m, :m])
            cur[SC_ROWS] = s + 1
        cur[SC_PARITY] = 1 - p
    cur[SC_SAMPLE] = k1
    return 0, k1 * dt
