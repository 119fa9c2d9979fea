r"""The one closed loop: checks, events, faults, progress, interruption, recording and status — once.

:func:`run` drives any plant under a chosen discretisation, a *stepper*
(:mod:`adaptarm.sim.steppers`): :class:`~adaptarm.sim.steppers.CoSimRK4`, the paper's continuous
co-simulation (arm and weights in one ODE), or :class:`~adaptarm.sim.steppers.ZOH`, the
sampled-data loop (the controller every period, τ held). The two differ in how they advance a
segment, not in what surrounds the advance:

1. :func:`check_problem` — the checks every run needs (shapes, horizon, reference, controller,
   size limits), then the stepper's own (``stepper.check``);
2. events at ``t ≤ 0`` applied up front; later events split the run into segments, so a payload
   change takes effect exactly at its time and the sample at that time sees the new plant;
3. :func:`adaptarm.compiled.select.choose_backend` decides the path once; a stepper whose whole
   loop has a compiled twin hands the run to it;
4. ``stepper.segment(ctx, t0, t1, last)`` advances each segment, reporting each state through
   :meth:`Context.check` (non-finite, diverged), each sample through ``ctx.record`` and time
   through :meth:`Context.tick` (progress);
5. the result: the recorded samples up to a stop, its :class:`~adaptarm.status.Status` and message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from .._checks import finite_array
from ..compiled.select import choose_backend, enforce
from ..errors import AdaptarmError, ConfigError, ShapeError
from ..limits import check_run_size
from ..results import SimulationResult
from ..status import Status, status_message
from .faults import Faults
from .recorder import Recorder

__all__ = ["Problem", "Context", "Stop", "Outcome", "run", "check_problem"]


@dataclass
class Problem:
    """Everything one closed-loop run is made of (the discretisation apart: that is the stepper)."""

    plant: object  # a robot model (CoSimRK4) or any Plant (ZOH)
    controller: object
    reference: object
    q0: np.ndarray
    qd0: np.ndarray | None = None
    t_final: float = 10.0
    events: tuple = ()
    faults: Faults = field(default_factory=Faults)
    state_bound: float = 1e4
    record_every: int = 1
    record_analysis: bool = True
    ideal_weights: np.ndarray | None = None
    config: dict | None = None
    progress: Callable[[float, float], None] | None = None
    backend: str = "auto"


class Stop(Exception):
    """Raised inside a segment to end the run with a status; what was recorded is kept."""

    def __init__(self, status: Status, message: str):
        self.status = Status(status)
        self.message = message
        super().__init__(message)


class Context:
    """What a stepper sees of the loop while it advances: the checks, the recorder, the clock."""

    def __init__(self, problem: Problem, n: int, recorder: Recorder):
        self.problem = problem
        self.n = n
        self.recorder = recorder
        self.t_final = float(problem.t_final)
        self.state_bound = float(problem.state_bound)
        self._progress = problem.progress
        self._last_report = -1.0

    def check(self, t: float, q, qd) -> None:
        """Stop the run if the joint state is non-finite or past the state bound."""
        a, b = float(np.max(np.abs(q))), float(np.max(np.abs(qd)))  # NaN propagates through max
        if a <= self.state_bound and b <= self.state_bound:
            return
        if not (math.isfinite(a) and math.isfinite(b)):
            raise Stop(Status.NONFINITE, status_message(Status.NONFINITE, t))
        raise Stop(Status.DIVERGED, status_message(Status.DIVERGED, t, state_bound=self.state_bound))

    def tick(self, t: float, *, force: bool = False) -> None:
        """Report progress at most every 1 % of the horizon (always with ``force``)."""
        if self._progress is not None and (force or t - self._last_report >= 0.01 * self.t_final):
            self._progress(float(t), self.t_final)
            self._last_report = t


def check_problem(p: Problem, n: int, m: int, *, dt: float, dt_field: str) -> tuple[np.ndarray, np.ndarray]:
    """The checks every run needs, before anything runs; returns ``(q0, q̇0)`` as float arrays."""
    if getattr(p.controller, "n", n) != n:
        raise ShapeError(f"controller is built for {p.controller.n} joints, the plant has {n}")
    q0 = finite_array("q0", p.q0, (n,))
    qd0 = np.zeros(n) if p.qd0 is None else finite_array("qd0", p.qd0, (n,))
    if not (np.isfinite(p.t_final) and p.t_final > 0):
        raise ConfigError("solver.t_final", f"must be finite and > 0, got {p.t_final}")
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(dt_field, f"must be finite and > 0, got {dt}")
    if int(p.record_every) < 1:
        raise ConfigError("solver.record_every", "must be >= 1")
    ref = p.reference
    if ref.dim != m:
        raise ShapeError(f"reference is {ref.dim}-D, the controller's task is {m}-D")
    if getattr(ref, "smoothness", 2) < 2:
        raise ConfigError("reference.type", f"{type(ref).__name__} is not twice differentiable, but the controller"
                          " needs ẍ_d; use a smooth reference (circle, set-point)")
    ref0 = ref.evaluate(0.0)
    if len(ref0) != 3 or any(np.shape(r) != (m,) for r in ref0):
        raise ShapeError(f"reference.evaluate(t) must return (x_d, ẋ_d, ẍ_d), each of shape ({m},)")
    if not all(np.all(np.isfinite(r)) for r in ref0):
        raise ShapeError("reference: x_d, ẋ_d or ẍ_d is NaN or inf at t = 0")
    check_run_size(float(p.t_final), float(dt), int(p.record_every), n, m, dt_field=dt_field)
    return q0, qd0


def fill_bound(recorded: dict, controller, t) -> None:
    """The ``bound`` signal of a constrained controller at the samples where the loop did not record it (the
    compiled step and loops write no "constraints" signal; after a compiled loop the final sample is the
    numpy path's, which does): the bound is a function of time alone."""
    con = getattr(controller, "constraint", None)
    b = recorded.get("bound")
    if con is None or b is None or not b.size:
        return
    missing = np.all(np.isnan(b.reshape(b.shape[0], -1)), axis=1)
    if np.any(missing):
        b = b.copy()
        b[missing] = np.asarray(con.bounds(np.asarray(t)[missing]))
        recorded["bound"] = b


def run(problem: Problem, stepper) -> SimulationResult:
    """Run ``problem`` under ``stepper`` (see the module docstring); never raises for numerical
    trouble (the result's status says how the run ended), only for a bad problem."""
    p = problem
    n = int(p.plant.n_joints)
    m = int(getattr(p.controller, "m", p.reference.dim))
    faults = p.faults if p.faults is not None else Faults()
    p.faults = faults
    stepper.check(p, n, m)
    q0, qd0 = check_problem(p, n, m, dt=stepper.dt, dt_field=stepper.dt_field)
    events = sorted(p.events, key=lambda e: e.t)
    now = [e for e in events if e.t <= 0]
    later = [e for e in events if 0 < e.t < p.t_final]
    stepper.check_events(p, later)

    choice = choose_backend(p.backend, p.controller, stepper.loop_needs(p, later))
    choice = enforce(p.backend, choice)
    stepper.begin(p, now, choice)
    if choice.backend == "numba" and stepper.compiled_loop:  # the whole run in one kernel: its outcome, as below
        out = stepper.run_compiled(p, q0, qd0, later)
        if p.progress is not None:
            p.progress(float(out.t[-1]), p.t_final)
        return _result(p, out, choice)

    nseg = len(later) + 1
    rows = (math.ceil(p.t_final / stepper.dt - 1e-9) + nseg) // int(p.record_every) + 2 * nseg + 3
    lyapunov = None
    if p.ideal_weights is not None:
        ideal = np.asarray(p.ideal_weights, dtype=float)

        def lyapunov(w):  # the weight part of (5.9)
            return p.controller.weight_lyapunov(w, ideal)

    rec = Recorder(rows, n, m, n_weights=getattr(p.controller, "n_weights", None), analysis=p.record_analysis,
                   cond=stepper.cond_function(m, n), lyapunov=lyapunov,
                   compiled_analysis=stepper.compiled_analysis(n, m))
    ctx = Context(p, n, rec)
    status, message, applied = Status.SUCCESS, "", []
    wall0 = time.perf_counter()
    breaks = [e.t for e in later] + [float(p.t_final)]
    stepper.start(ctx, q0, qd0)
    t0 = 0.0
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            stepper.record_start(ctx)
            for i, t1 in enumerate(breaks):
                last = i == len(breaks) - 1
                stepper.segment(ctx, t0, t1, last)
                if not last:
                    stepper.apply_event(ctx, later[i])
                    applied.append(later[i].describe())
                stepper.segment_end(ctx, t1, last)
                ctx.tick(t1, force=True)
                t0 = t1
    except Stop as stop:
        status, message = stop.status, stop.message
    except (np.linalg.LinAlgError, ArithmeticError, AdaptarmError) as exc:
        status, message = Status.FAILED, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - wall0
    if p.progress is not None and stepper.reports_last_sample:
        p.progress(rec.last_t, p.t_final)
    out = Outcome(t=rec.times(), signals=rec.signals(), final_state=stepper.final_state(), status=status,
                  message=message, events=applied, info={**stepper.info(), "wall_s": wall})
    return _result(p, out, choice)


class Outcome(NamedTuple):
    """What a run's loop produced, before it is a result: the recorded times and signals, the final state, how it
    ended (:class:`~adaptarm.status.Status` and its message), the events applied and the stepper's info. The
    Python loop above and the compiled whole loop (:func:`adaptarm.sim.compiled_loop.run_closed_loop`) each
    give one; :func:`_result` makes either the same :class:`SimulationResult`."""

    t: np.ndarray
    signals: dict
    final_state: np.ndarray
    status: Status
    message: str
    events: list
    info: dict


def _result(p: Problem, out: Outcome, choice) -> SimulationResult:
    """The :class:`SimulationResult` of a loop's :class:`Outcome`: the bound signal where the loop left it
    out, the backend and its reason, the faults, the problem's config."""
    recorded = dict(out.signals)
    fill_bound(recorded, p.controller, out.t)
    info = {**out.info, "backend": choice.backend, "faults": p.faults.describe(),
            **({"backend_note": choice.reason} if choice.reason else {})}
    return SimulationResult(t=out.t, signals=recorded, final_state=out.final_state, status=out.status.label,
                            message=out.message, config=p.config or {}, events=out.events, info=info)
