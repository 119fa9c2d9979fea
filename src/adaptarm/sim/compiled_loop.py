"""The continuous loop's compiled twin: packing the loop for :func:`adaptarm.compiled.kernels.closed_loop_rk4`
and turning its recording matrix back into a :class:`~adaptarm.results.SimulationResult`.

It mirrors :class:`adaptarm.sim.steppers.CoSimRK4` on the numpy path (the same segments between
events, the same recording rule, the same statuses from :mod:`adaptarm.status`); the recording
matrix's columns come from :func:`adaptarm.signals.columns` and the kernels read their offsets by
the named indices of :mod:`adaptarm.compiled.spec`.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from numba.core.errors import NumbaIRAssumptionWarning

from .. import signals
from ..compiled import chain_spatial, note_compile, spec
from ..controllers.packed import collapse_weights, controller_work, pack_controller
from ..status import Status, status_message
from ..taskspace import DEFAULT_MAX_COND
from .faults import Faults
from .integrators import step_count

__all__ = ["run_closed_loop", "loop_work", "CHUNK_STEPS"]


#: Steps per call into the compiled loop: between calls Python sees Ctrl-C and reports progress.
CHUNK_STEPS = 20_000


def run_closed_loop(plant, controller, reference, *, y0, t_final, dt, events_later, record_every, state_bound,
                    faults=None, progress=None, chunk_steps: int = CHUNK_STEPS, record_analysis: bool = True):
    """RK4 closed loop in compiled code; returns its :class:`~adaptarm.sim.loop.Outcome` (times, signals, final state,
    status, message, events applied, info), which :func:`adaptarm.sim.loop.run` makes a result as the numpy path's.

    The loop advances ``chunk_steps`` steps per call into :func:`kernels.closed_loop_rk4` and
    resumes exactly where it paused, so a long run reports ``progress(t, t_final)`` and stops on
    Ctrl-C (``KeyboardInterrupt``) within one chunk; the result does not depend on the chunk size.
    ``record_analysis=False`` computes the plant's task-space analysis at the final sample only.
    """
    from ..compiled import kernels

    n, m = plant.n_joints, plant.task_dim
    breaks = [ev.t for ev in events_later] + [float(t_final)]
    t0s = [0.0] + breaks[:-1]
    seg = np.array([[a, b, step_count(a, b, dt)] for a, b in zip(t0s, breaks)], dtype=float)
    plants = [plant]
    for ev in events_later:
        plants.append(ev.apply(plants[-1]))
    faults = faults if faults is not None else Faults()
    loop_plant = _loop_plant(plants, controller.kinematics, faults.saturation(n), state_bound)
    nz = faults.compiled_noise(n, t_final)
    ref = kernels.Reference(*reference.compiled_form())
    cw = controller_work(controller)
    # identical weights (the paper's μ = 0 nodes) are integrated once, with their multiplicity
    y0 = np.asarray(y0, dtype=float)
    nw = controller.n_weights
    ctl, w_stored, expand = collapse_weights(pack_controller(controller), y0[2 * n: 2 * n + nw])
    y0 = np.concatenate([y0[: 2 * n], w_stored, y0[2 * n + nw:]])
    y = np.array(y0, dtype=float)
    cols = signals.columns(n, m, compiled=True)
    lw = loop_work(n, m, cols, (6, y.size))
    S = 1 + int(seg[:, 2].sum()) // record_every + len(seg)
    rec = np.zeros((S, cols["_width"][0]))
    note_compile(kernels.closed_loop_rk4)
    wall0 = time.perf_counter()
    cur = np.array([0, 0, 0, 0, 1], dtype=np.int64)
    while True:
        with warnings.catch_warnings():
            # the first call compiles: numba's SSA pass reports variables of the inlined plant kernels
            # as "not in scope" (an internal pedantic check, harmless: the kernels are pinned by tests)
            warnings.simplefilter("ignore", NumbaIRAssumptionWarning)
            status, t_stop, s, steps = kernels.closed_loop_rk4(
                y, seg, int(record_every), bool(record_analysis), loop_plant, nz, ref, ctl, cw, lw, rec, cur,
                int(chunk_steps))
        if status != Status.PAUSED:
            break
        if progress is not None:
            progress(float(t_stop), float(t_final))
    wall = time.perf_counter() - wall0
    ns = w_stored.size
    y = np.concatenate([y[: 2 * n], y[2 * n: 2 * n + ns][expand], y[2 * n + ns:]])  # every weight again
    rec = rec[:s]
    recorded = {}
    for name in signals.NAMES:
        if name not in cols:  # what the compiled recorder never writes (V with ideal weights)
            recorded[name] = np.full(signals.shape(name, s, n, m), np.nan)
            continue
        c, w = cols[name]
        # one copy each (contiguous), out of the recording matrix
        recorded[name] = np.ascontiguousarray(rec[:, c: c + w]) if name in signals.VECTORS else rec[:, c].copy()
    status = Status(int(status))
    message = status_message(status, t_stop, state_bound=state_bound,
                             detail=f"LinAlgError: mass matrix not positive definite at t={t_stop:.6g} s")
    t = rec[:, 0].copy()
    applied = [ev.describe() for ev in events_later
               if t.size and ev.t <= t[-1] and (status is Status.SUCCESS or ev.t < t_stop)]
    from .loop import Outcome

    return Outcome(t=t, signals=recorded, final_state=y, status=status, message=message, events=applied,
                   info={"method": "rk4", "mode": "continuous", "dt": dt, "rhs_evaluations": 4 * int(steps),
                         "steps": int(steps), "wall_s": wall})


def loop_work(n: int, m: int, cols: dict, stages: tuple) -> "spec.LoopWork":
    """A compiled loop's :class:`~adaptarm.compiled.spec.LoopWork` for ``n`` joints and ``m`` task rows, recording at
    the columns ``cols`` (:func:`adaptarm.signals.columns` with ``compiled=True``); ``stages`` the shape of the
    RK4 stages (``(1, 1)`` where there are none)."""
    M = max(m, n)
    return spec.LoopWork(pw=np.zeros((len(spec.PW), M)), pm=np.zeros((len(spec.PM), M, M)), dD=np.zeros((n, n, n)),
                         K6=np.zeros(stages), R3=np.zeros((3, m)), col=spec.record_columns(cols))


def _loop_plant(plants, kinematics, tau_max, state_bound):
    """The plant, one epoch per event-separated segment: a :class:`~adaptarm.compiled.spec.ChainPlant`
    (a planar chain's constant sums per epoch) or a :class:`~adaptarm.compiled.spec.SpatialPlant` (a
    spatial chain's inertias per epoch, and the controller's kinematics as a chain of its own)."""
    n = plants[0].n_joints
    payload = np.array([float(getattr(p, "payload", np.nan)) for p in plants])
    planar = getattr(plants[0], "chain_parameters", None)
    if planar is not None and planar() is not None:
        chains = [p.chain_parameters() for p in plants]
        ppar = spec.pack_ppar(chains[0]["lengths"], tau_max, g=chains[0]["g"], pose=float(chains[0]["pose"]),
                              max_cond=DEFAULT_MAX_COND, state_bound=state_bound)
        chain = spec.ChainPlant(np.ascontiguousarray(np.stack([c["Mc"] for c in chains])),
                                np.ascontiguousarray(np.stack([c["Ic"] for c in chains])),
                                np.ascontiguousarray(np.stack([c["w"] for c in chains])), ppar, payload)
        return chain
    epochs = [chain_spatial.from_robot(p)[0] for p in plants]
    kin, _ = chain_spatial.from_robot(kinematics)
    ch = epochs[0]
    ppar = spec.pack_ppar(np.zeros(n), tau_max, g=0.0, pose=0.0, max_cond=DEFAULT_MAX_COND, state_bound=state_bound)
    return spec.SpatialPlant(ch, np.ascontiguousarray(np.stack([e.mass for e in epochs])),
                             np.ascontiguousarray(np.stack([e.com for e in epochs])),
                             np.ascontiguousarray(np.stack([e.Icom for e in epochs])), kin,
                             chain_spatial.work_arrays(n), chain_spatial.work_arrays(n), ppar, payload)
