"""Packing the library's objects into the arrays the numba kernels take, and running them.

:func:`supports` says whether a (plant, controller, reference, events) combination has a
compiled form: planar-chain plants (the paper's arm, :class:`~adaptarm.robots.PlanarArm`),
the paper's controller with diagonal adaptation gains and a planar-chain kinematics,
circle or set-point references, payload events, RK4. Anything else runs on the numpy path.
"""

from __future__ import annotations

import time

import numpy as np

from ..controllers.ge1997 import SATURATION, SWITCHING, RBFTaskSpaceController
from ..references import Circle, Setpoint
from ..results import SimulationResult
from ..sim.events import PayloadChange
from ..sim.integrators import step_count
from ..taskspace import DEFAULT_MAX_COND

__all__ = ["supports", "pack_controller", "controller_work", "run_closed_loop"]

_STATUS = {0: "success", 1: "nonfinite", 2: "diverged", 3: "failed"}


def _chain(obj):
    fn = getattr(obj, "chain_parameters", None)
    return fn() if fn is not None else None


def supports(plant, controller, reference, events) -> tuple[bool, str]:
    """Whether the compiled path can run this loop, and if not, why."""
    if _chain(plant) is None:
        return False, f"plant {type(plant).__name__} has no compiled form"
    if type(controller) is not RBFTaskSpaceController:
        return False, f"controller {type(controller).__name__} has no compiled form"
    if _chain(controller.kinematics) is None:
        return False, "controller kinematics has no compiled form"
    if any(g.kind != "diagonal" for g in (controller.Gamma, controller.Q, controller.N)):
        return False, "full-block adaptation gains run on the numpy path"
    if not isinstance(reference, (Circle, Setpoint)):
        return False, f"reference {type(reference).__name__} has no compiled form"
    if not all(type(e) is PayloadChange for e in events):
        return False, "only payload events have a compiled form"
    return True, ""


def pack_controller(ctl: RBFTaskSpaceController):
    """The controller as a :class:`kernels.Controller` (its layout is documented in :mod:`.kernels`)."""
    from .kernels import Controller

    n, m = ctl.n, ctl.m
    kin = _chain(ctl.kinematics) or {"lengths": np.zeros(n), "pose": False}  # x, J supplied by the caller
    cents, sigs, blks = [], [], []
    ranges = []
    u0 = 0
    w0 = 0
    for kind, net in enumerate((ctl.D_net, ctl.C_net, ctl.G_net)):
        c, s, blocks = net.node_table()
        padded = np.zeros((c.shape[0], 2 * n))
        padded[:, : c.shape[1]] = c
        cents.append(padded)
        sigs.append(s)
        rows, cols = net.shape
        off = net.layout.offsets
        for e in range(rows * cols):
            base, stride, ng, bias = blocks[e]
            blks.append((w0 + off[e], u0 + base, stride, ng, bias, kind, e // cols, e % cols, 1))
        ranges += [u0, u0 + c.shape[0]]
        u0 += c.shape[0]
        w0 += net.size
    g = np.concatenate([ctl.Gamma.diagonal, ctl.Q.diagonal, ctl.N.diagonal])
    gain = np.ascontiguousarray(np.stack([g, np.ones_like(g)]))  # gains; multiplicity 1: every weight stored
    mats = np.ascontiguousarray(np.stack([ctl.K, ctl.Lambda, ctl._K_inv]))
    ipar = np.array([int(ctl.adapt), int(bool(kin["pose"])), SWITCHING.index(ctl.switching), n, m, *ranges,
                     SATURATION.index(ctl.saturation), ctl.n_weights], dtype=np.int64)
    limits = ctl.tau_limits if ctl.tau_limits is not None else np.full(n, np.inf)
    fpar = np.concatenate([[ctl.ks, ctl.boundary_layer or 1.0, ctl.sigma_mod, ctl.e_mod, ctl.projection_radius or 0.0,
                            ctl.dead_zone], kin["lengths"], [ctl.augmentation_bandwidth], limits]).astype(float)
    # centres transposed, one row per input coordinate: the distance loops then run over nodes (vectorised)
    return Controller(np.ascontiguousarray(np.concatenate(cents).T), np.ascontiguousarray(np.concatenate(sigs)),
                      np.ascontiguousarray(np.array(blks, dtype=np.int64).reshape(-1, 9)), gain, mats, ipar, fpar)


def collapse_weights(ctl, w0):
    """The exact reduction of identical weights: ``(ctl, w0, expand)``, a :class:`kernels.Controller`
    and its initial weights that store once the weights of every block whose nodes are one
    Gaussian (``stride = 0``), whose gains are equal and whose initial weights are equal — their derivatives (5.6)–(5.8) and every robust modification
    are then equal too, so they stay equal for all time. The block keeps one stored weight with
    multiplicity ``gaussians`` (the GL product multiplies by it; norms and the projection count it).
    ``expand`` maps every full weight to its stored index (``w_full = w_stored[expand]``).
    """
    blk, gain, ipar = ctl.blk, ctl.gain, ctl.ipar
    g, w0 = gain[0], np.asarray(w0, dtype=float)
    new_blk, new_g, new_m, new_w, expand = [], [], [], [], np.empty(g.size, dtype=np.int64)
    pos = 0
    for row in blk:
        lo, base, stride, ng, bias = (int(v) for v in row[:5])
        seg = slice(lo, lo + ng)
        same = ng > 1 and stride == 0 and np.all(g[seg] == g[lo]) and np.all(w0[seg] == w0[lo])
        if same:
            new_blk.append((pos, base, 0, 1, bias, *row[5:8], ng))
            new_g.append(g[lo])
            new_m.append(float(ng))
            new_w.append(w0[lo])
            expand[seg] = pos
            pos += 1
        else:
            new_blk.append((pos, base, stride, ng, bias, *row[5:8], 1))
            new_g.extend(g[seg])
            new_m.extend([1.0] * ng)
            new_w.extend(w0[seg])
            expand[seg] = np.arange(pos, pos + ng)
            pos += ng
        if bias:
            new_g.append(g[lo + ng])
            new_m.append(1.0)
            new_w.append(w0[lo + ng])
            expand[lo + ng] = pos
            pos += 1
    ipar = ipar.copy()
    ipar[12] = pos
    ctl = ctl._replace(blk=np.ascontiguousarray(np.array(new_blk, dtype=np.int64).reshape(-1, 9)),
                       gain=np.ascontiguousarray(np.stack([np.array(new_g), np.array(new_m)])), ipar=ipar)
    return ctl, np.array(new_w), expand


def controller_work(ctl: RBFTaskSpaceController):
    """The work arrays of :func:`kernels.controller_eval`, a :class:`kernels.ControllerWork`."""
    from .kernels import ControllerWork

    n, m = ctl.n, ctl.m
    U = sum(net.node_table()[0].shape[0] for net in (ctl.D_net, ctl.C_net, ctl.G_net))
    sig = np.zeros((13, max(m, 2 * n)))
    sig[9, :] = 1.0  # SIG_ONE: the "v = 1" of the G networks' adaptation (5.8)
    return ControllerWork(sig, np.zeros((m, n)), np.zeros((4, m, m)), np.zeros(2 * U), np.zeros(ctl.init_state().size))


def _ref_arrays(reference):
    if isinstance(reference, Circle):
        return (np.asarray(reference.center, float),
                np.array([reference.radius, reference.omega, reference.phase, reference.axes[0], reference.axes[1]], float))
    return np.asarray(reference.target, float), np.array([0.0, 0.0, 0.0, 0.0, 1.0 if reference.dim > 1 else 0.0])


def rec_columns(n: int, m: int) -> dict:
    """Column slices of the recording matrix written by :func:`kernels.record_sample`."""
    cols = {}
    c = 0
    for name, width in (("t", 1), ("q", n), ("qd", n), ("tau", n), ("x", m), ("xdot", m), ("x_d", m), ("xdot_d", m),
                        ("Fx", m), ("r", m), ("e", m), ("Gx_hat", m), ("Gx", m), ("Dx_norm", 1), ("Dx_hat_norm", 1),
                        ("Cx_norm", 1), ("Cx_hat_norm", 1), ("Gx_norm", 1), ("Gx_hat_norm", 1), ("V_r", 1),
                        ("weight_norm", 1), ("payload", 1), ("cond_J", 1)):
        cols[name] = (slice(c, c + width), width)
        c += width
    cols["_width"] = c
    return cols


#: Steps per call into the compiled loop: between calls Python sees Ctrl-C and reports progress.
CHUNK_STEPS = 20_000


def run_closed_loop(plant, controller, reference, *, y0, t_final, dt, events_later, record_every, state_bound, config,
                    faults=None, progress=None, chunk_steps: int = CHUNK_STEPS, record_analysis: bool = True):
    """RK4 closed loop in compiled code; returns a :class:`SimulationResult` like the numpy path's.

    The loop advances ``chunk_steps`` steps per call into :func:`kernels.closed_loop_rk4` and
    resumes exactly where it paused, so a long run reports ``progress(t, t_final)`` and stops on
    Ctrl-C (``KeyboardInterrupt``) within one chunk; the result does not depend on the chunk size.
    ``record_analysis=False`` computes the plant's task-space analysis at the final sample only.
    """
    from . import kernels

    n, m = plant.n_joints, plant.task_dim
    breaks = [ev.t for ev in events_later] + [float(t_final)]
    t0s = [0.0] + breaks[:-1]
    seg = np.array([[a, b, step_count(a, b, dt)] for a, b in zip(t0s, breaks)], dtype=float)
    plants = [plant]
    for ev in events_later:
        plants.append(ev.apply(plants[-1]))
    chains = [_chain(p) for p in plants]
    Mc = np.ascontiguousarray(np.stack([c["Mc"] for c in chains]))
    Ic = np.ascontiguousarray(np.stack([c["Ic"] for c in chains]))
    wv = np.ascontiguousarray(np.stack([c["w"] for c in chains]))
    payload = np.array([float(getattr(p, "payload", np.nan)) for p in plants])
    from ..sim.faults import Faults

    faults = faults if faults is not None else Faults()
    ppar = np.concatenate([[chains[0]["g"], float(chains[0]["pose"]), DEFAULT_MAX_COND, state_bound],
                           chains[0]["lengths"], faults.saturation(n)]).astype(float)
    if faults.has_noise:
        tab = faults.noise_table(n, t_final)
        nz = np.zeros((tab.shape[0] + 1, 2 * n))
        nz[0, :2] = (faults.noise_dt, 1.0)
        nz[1:] = tab
    else:
        nz = np.zeros((2, max(2, 2 * n)))
    ref = kernels.Reference(*_ref_arrays(reference))
    chain = kernels.ChainPlant(Mc, Ic, wv, ppar, payload)
    cw = controller_work(controller)
    # identical weights (the paper's μ = 0 nodes) are integrated once, with their multiplicity
    y0 = np.asarray(y0, dtype=float)
    nw = controller.n_weights
    ctl, w_stored, expand = collapse_weights(pack_controller(controller), y0[2 * n: 2 * n + nw])
    y0 = np.concatenate([y0[: 2 * n], w_stored, y0[2 * n + nw:]])
    M = max(m, n)
    y = np.array(y0, dtype=float)
    lw = kernels.LoopWork(pw=np.zeros((12, M)), pm=np.zeros((12, M, M)), dD=np.zeros((n, n, n)), K6=np.zeros((6, y.size)),
                          R3=np.zeros((3, m)))
    cols = rec_columns(n, m)
    S = 1 + int(seg[:, 2].sum()) // record_every + len(seg)
    rec = np.zeros((S, cols["_width"]))
    from . import note_compile

    note_compile(kernels.closed_loop_rk4)
    wall0 = time.perf_counter()
    cur = np.array([0, 0, 0, 0, 1], dtype=np.int64)
    while True:
        status, t_stop, s, steps = kernels.closed_loop_rk4(
            y, seg, int(record_every), bool(record_analysis), chain, nz, ref, ctl, cw, lw, rec, cur, int(chunk_steps))
        if status != 4:
            break
        if progress is not None:
            progress(float(t_stop), float(t_final))
    wall = time.perf_counter() - wall0
    ns = w_stored.size
    y = np.concatenate([y[: 2 * n], y[2 * n: 2 * n + ns][expand], y[2 * n + ns:]])  # every weight again
    rec = rec[:s]
    vectors = {"q", "qd", "tau", "x", "xdot", "x_d", "xdot_d", "Fx", "r", "e", "Gx_hat", "Gx"}
    signals = {}
    for name, spec in cols.items():
        if name in ("_width", "t"):
            continue
        sl = spec[0]
        # one copy each (contiguous), out of the recording matrix
        signals[name] = np.ascontiguousarray(rec[:, sl]) if name in vectors else rec[:, sl.start].copy()
    signals["V"] = np.full(s, np.nan)
    msgs = {
        1: f"state became non-finite at t={t_stop:.6g} s",
        2: f"|q| or |q̇| exceeded state_bound={state_bound:g} at t={t_stop:.6g} s",
        3: f"LinAlgError: mass matrix not positive definite at t={t_stop:.6g} s",
    }
    t = rec[:, 0].copy()
    applied = [ev.describe() for ev in events_later if t.size and ev.t <= t[-1] and (status == 0 or ev.t < t_stop)]
    return SimulationResult(
        t=t, signals=signals, final_state=y, status=_STATUS[int(status)], message=msgs.get(int(status), ""),
        config=config or {}, events=applied,
        info={"method": "rk4", "mode": "continuous", "dt": dt, "rhs_evaluations": 4 * int(steps), "steps": int(steps), "wall_s": wall,
              "backend": "numba", "faults": faults.describe()},
    )
