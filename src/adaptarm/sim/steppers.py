r"""The two discretisations of the closed loop, as steppers of :func:`adaptarm.sim.loop.run`.

* :class:`CoSimRK4` — the paper's mode: the ODE state ``y = [q, q̇, s]`` (``s`` the controller's
  state, the network weights) is integrated as one system, so the adaptation law (5.6)–(5.8) is
  integrated with the arm's accuracy. Per stage: reference → controller ``evaluate(t, q, q̇, ref, s)``
  → τ = Jᵀ F_x (5.4) → ``q̈ = D⁻¹(τ − C q̇ − G)`` and ``ṡ``. Fixed-step RK4 (``method = "rk4"``),
  or one of scipy's ``solve_ivp`` methods with ``rtol``/``atol`` (recorded on the grid ``k·dt``).
  Its whole loop has a compiled twin (:mod:`adaptarm.sim.compiled_loop`).
* :class:`ZOH` — sampled data: every ``control_dt`` the controller reads q, q̇ (plus sensor noise),
  evaluates (5.4), and τ is held over the period while the plant advances itself (any
  :class:`~adaptarm.sim.plant.Plant`); the weights advance by forward Euler — exactly
  :class:`~adaptarm.controllers.RealtimeStepper`'s discretisation, compiled when it can be.

A stepper checks what is particular to it (``check``, ``check_events``), says what a compiled
whole loop would need (``loop_needs``), and advances one event-free segment at a time
(``segment``); everything else is the loop's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .. import signals
from ..compiled.select import LoopNeeds
from ..errors import ConfigError, ShapeError
from ..status import Status, status_message
from .integrators import rk4_step, step_count
from .loop import Stop
from .plant import Plant, is_robot_model

__all__ = ["CoSimRK4", "ZOH", "SOLVERS"]

SOLVERS = ("rk4", "RK45", "DOP853", "LSODA", "Radau", "BDF")


@dataclass
class _Lean:
    """The compiled sampled loop's arrays for one run (:meth:`ZOH._lean_loop`)."""

    io: object
    parts: tuple
    ref: object
    nz: np.ndarray
    lw: object
    cols: dict
    budget: int
    W2: np.ndarray
    rec: np.ndarray
    stats: np.ndarray
    aw: object
    max_cond: float
    parity: int = 0


def _payload_of(*objs) -> float:
    """The payload carried now: the first figure any of ``objs`` reports."""
    for o in objs:
        p = getattr(o, "payload", None) if o is not None else None
        if p is not None:
            return float(p)
    return np.nan


class CoSimRK4:
    """Continuous co-simulation of a robot model and the controller (see the module docstring)."""

    mode = "continuous"
    dt_field = "solver.dt"
    compiled_loop = True
    reports_last_sample = False

    def __init__(self, dt: float = 1e-3, method: str = "rk4", rtol: float = 1e-8, atol: float = 1e-10):
        self.dt, self.method, self.rtol, self.atol = dt, method, rtol, atol

    # ------------------------------------------------------------ checks
    def check(self, p, n: int, m: int) -> None:
        if not is_robot_model(p.plant):
            raise ConfigError("solver.mode", f"{type(p.plant).__name__} is not a robot model: it runs sampled only")
        if self.method not in SOLVERS:
            raise ConfigError("solver.method", f"expected one of {', '.join(SOLVERS)}, got {self.method!r}")
        if p.reference.dim != p.plant.task_dim:
            raise ShapeError(f"reference is {p.reference.dim}-D, the plant's task is {p.plant.task_dim}-D")
        f = p.faults
        if f.delay and (self.method != "rk4" or f.delay < self.dt - 1e-15):
            raise ConfigError("faults.delay", f"a measurement delay needs the rk4 solver and delay >= dt ({self.dt:g} s)")
        self.tau_max = f.saturation(n)

    def check_events(self, p, later) -> None:
        pass

    def loop_needs(self, p, later) -> LoopNeeds:
        return LoopNeeds(p.plant, p.reference, tuple(later), self.method, p.faults, p.ideal_weights)

    def cond_function(self, m: int, n: int):
        return None  # numpy's, as the analysis itself

    def compiled_analysis(self, n: int, m: int):
        return None  # the numpy path records with numpy (the compiled loop records in its kernel)

    # ------------------------------------------------------------ the compiled twin
    def begin(self, p, now, choice) -> None:
        self.p = p
        self.plant = p.plant
        for e in now:
            self.plant = e.apply(self.plant)
        self.counts = {"rhs": 0, "steps": 0}

    def run_compiled(self, p, q0, qd0, later):
        from .compiled_loop import run_closed_loop

        y0 = np.concatenate([q0, qd0, np.asarray(p.controller.init_state(), dtype=float)])
        res = run_closed_loop(self.plant, p.controller, p.reference, y0=y0, t_final=float(p.t_final),
                              dt=float(self.dt), events_later=later, record_every=int(p.record_every),
                              state_bound=float(p.state_bound), faults=p.faults, progress=p.progress,
                              record_analysis=p.record_analysis)
        res.info["position_dims"] = int(self.plant.position_dims)
        if p.faults is not None and p.faults.tau_max is not None:
            res.info["torque_limits"] = [float(v) for v in self.tau_max]
        return res  # an Outcome: loop.run makes it the result

    # ------------------------------------------------------------ the numpy path
    def start(self, ctx, q0, qd0) -> None:
        p, n = self.p, ctx.n
        self.n = n
        self.y = np.concatenate([q0, qd0, np.asarray(p.controller.init_state(), dtype=float)])
        self.hist_t, self.hist_q, self.hist_qd = [0.0], [q0.copy()], [qd0.copy()]

    def _measure(self, t, q, qd):
        """What the controller's sensors report at time t (delay, then noise)."""
        f, n = self.p.faults, self.n
        if f.delay:
            q, qd = self._delayed(t - f.delay, q, qd)
        if f.has_noise:
            nz = f.noise_at(t, n, self.p.t_final)
            q, qd = q + nz[:n], qd + nz[n:]
        return q, qd

    def _delayed(self, td, q, qd):
        """The state at ``td`` from the step history: cubic Hermite interpolation of q, its derivative for q̇."""
        ht = self.hist_t
        if td <= 0.0:
            return self.hist_q[0], self.hist_qd[0]
        i = min(max(int(np.searchsorted(ht, td)) - 1, 0), len(ht) - 2)
        t0_, t1_ = ht[i], ht[i + 1]
        h_ = t1_ - t0_
        u = (td - t0_) / h_
        p0, p1, v0, v1 = self.hist_q[i], self.hist_q[i + 1], self.hist_qd[i], self.hist_qd[i + 1]
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        q = h00 * p0 + h10 * h_ * v0 + h01 * p1 + h11 * h_ * v1
        dh00, dh10, dh01, dh11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
        qd = (dh00 * p0 + dh01 * p1) / h_ + dh10 * v0 + dh11 * v1
        return q, qd

    def _actuate(self, tau):
        return np.clip(tau, -self.tau_max, self.tau_max) if self.p.faults.tau_max is not None else tau

    def _rhs(self, t, yy):
        p, n = self.p, self.n
        q, qd, s = yy[:n], yy[n: 2 * n], yy[2 * n:]
        qm, qdm = self._measure(t, q, qd)
        out = p.controller.evaluate(t, qm, qdm, p.reference.evaluate(t), s)
        tau = self._actuate(out.tau)
        if p.faults.active:
            tau = p.faults.plant_torque(self.plant, t, q, qd, tau)
        qdd = self.plant.forward_dynamics(q, qd, tau)
        self.counts["rhs"] += 1
        return np.concatenate([qd, qdd, out.dw])

    def _check(self, ctx, t, y):
        n = self.n
        if not np.all(np.isfinite(y)):
            raise Stop(Status.NONFINITE, f"state became non-finite at t={t:.6g} s")
        ctx.check(t, y[:n], y[n: 2 * n])

    def _record(self, ctx, t, y, final=False):
        p, n = self.p, self.n
        q, qd, s = y[:n], y[n: 2 * n], y[2 * n:]
        ref = p.reference.evaluate(t)
        qm, qdm = self._measure(t, q, qd)
        out = p.controller.evaluate(t, qm, qdm, ref, s)
        ctx.recorder(t, q, qd, ref, self._actuate(out.tau), out, s, kinematics=self.plant, model=self.plant,
                     payload=_payload_of(self.plant), final=final)

    def record_start(self, ctx) -> None:
        self._record(ctx, 0.0, self.y)

    def segment(self, ctx, t0: float, t1: float, last: bool) -> None:
        n, p = self.n, self.p
        if self.method != "rk4":
            return self._segment_ivp(ctx, t0, t1)
        steps = step_count(t0, t1, self.dt)
        h = (t1 - t0) / steps
        y = self.y
        for i in range(steps):
            y_new = rk4_step(self._rhs, t0 + i * h, y, h)
            self.counts["steps"] += 1
            t_now = t1 if i == steps - 1 else t0 + (i + 1) * h
            self._check(ctx, t_now, y_new)
            y = self.y = y_new
            if p.faults.delay:
                self.hist_t.append(t_now)
                self.hist_q.append(y[:n].copy())
                self.hist_qd.append(y[n: 2 * n].copy())
            if i == steps - 1:
                break
            if self.counts["steps"] % p.record_every == 0:
                self._record(ctx, t_now, y)
            ctx.tick(t_now)

    def _segment_ivp(self, ctx, t0, t1):
        step = self.dt * self.p.record_every
        grid = np.arange(t0 + step, t1 - 1e-12, step)
        sol = solve_ivp(self._rhs, (t0, t1), self.y, method=self.method, t_eval=np.append(grid, t1),
                        rtol=self.rtol, atol=self.atol)
        for k in range(sol.y.shape[1] - 1):
            self._check(ctx, sol.t[k], sol.y[:, k])
            self._record(ctx, sol.t[k], sol.y[:, k])
        if sol.status != 0 or sol.y.shape[1] == 0:
            at = sol.t[-1] if sol.t.size else t0
            raise Stop(Status.FAILED, f"solver {self.method} stopped at t={at:.6g} s: {sol.message}")
        self._check(ctx, t1, sol.y[:, -1])
        self.y = sol.y[:, -1]
        self.counts["steps"] += int(sol.t.size)

    def apply_event(self, ctx, ev) -> None:
        self.plant = ev.apply(self.plant)

    def segment_end(self, ctx, t1: float, last: bool) -> None:
        self._record(ctx, t1, self.y, final=last)

    def final_state(self) -> np.ndarray:
        return self.y

    def info(self) -> dict:
        out = {"method": self.method, "mode": "continuous", "dt": self.dt, "rhs_evaluations": self.counts["rhs"],
               "steps": self.counts["steps"], "position_dims": int(self.plant.position_dims)}
        if self.p.faults.tau_max is not None:
            out["torque_limits"] = [float(v) for v in self.tau_max]
        return out


class ZOH:
    """Sampled-data loop: the controller every ``control_dt`` under a zero-order hold (module docstring).

    ``analysis_model`` (a robot model of the plant, e.g. the scenario's) supplies the recorded x,
    ẋ, D_x, C_x, G_x; without it x and ẋ come from the controller's kinematics and the plant's
    D_x, C_x, G_x signals are NaN. ``control_dt = None`` takes the plant's own period, else 1 ms.
    """

    mode = "sampled"
    dt_field = "solver.control_dt"
    compiled_loop = False
    reports_last_sample = True
    #: samples per call of the compiled sampled loop (None: a tenth of the run, at least 200)
    lean_budget: int | None = None

    def __init__(self, control_dt: float | None = None, analysis_model=None):
        self.control_dt = control_dt
        self.analysis_model = analysis_model
        self.dt = control_dt if control_dt is not None else 1e-3

    def run_compiled(self, p, q0, qd0, later):
        """None: there is no whole-run kernel (``compiled_loop = False``); whole periods run compiled
        inside :meth:`segment` (``compiled/loop_sampled.py``)."""
        raise NotImplementedError("ZOH has no whole-run kernel: its periods run compiled in segment()")

    # ------------------------------------------------------------ checks
    def check(self, p, n: int, m: int) -> None:
        plant = p.plant
        if not isinstance(plant, Plant):
            raise ShapeError(f"plant: {type(plant).__name__} is neither a robot model nor a plant (reset, advance, state)")
        own = getattr(plant, "control_dt", None)
        dt = self.control_dt if self.control_dt is not None else (own if own is not None else 1e-3)
        if own is not None and abs(dt - own) > 1e-12 * own:
            raise ConfigError("solver.control_dt", f"this plant runs at its own period {own:g} s, not {dt:g} s")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError("solver.control_dt", f"must be finite and > 0, got {dt}")
        self.dt = float(dt)
        if not (np.isfinite(p.t_final) and p.t_final > 0):
            raise ConfigError("solver.t_final", f"must be finite and > 0, got {p.t_final}")
        if not p.faults.only_sensing_and_saturation:
            raise ConfigError("faults", "in sampled-data mode only sensor noise and torque saturation are supported")
        self.steps = int(round(p.t_final / dt))
        if abs(self.steps * dt - p.t_final) > 1e-9 * max(1.0, p.t_final):
            raise ConfigError("solver.t_final", f"must be a whole number of control periods ({dt:g} s)")
        max_time = getattr(plant, "max_time", None)
        if max_time is not None and p.t_final > max_time + 1e-9:
            raise ConfigError("solver.t_final", f"{p.t_final:g} s is longer than the environment's episode"
                              f" ({max_time:g} s); make the environment with a larger max_episode_steps")
        self.tau_max = p.faults.saturation(n)
        self.check_events(p, p.events)

    def check_events(self, p, events) -> None:
        for e in events:
            k = e.t / self.dt
            if abs(k - round(k)) > 1e-9:
                raise ConfigError("events", f"event at t={e.t} is not on the control grid ({self.dt:g} s)")
        if events and not hasattr(p.plant, "set_payload"):
            raise ConfigError("events", f"{type(p.plant).__name__} cannot change its payload (it has no set_payload)")

    def loop_needs(self, p, later):
        return None  # only the controller is compiled: the plant advances itself

    def cond_function(self, m: int, n: int):
        if not self.compiled or m > n:
            return None
        from ..compiled.kernels import cond2  # the compiled 2-norm condition number, pinned to numpy's

        work = np.empty((m, n))
        return lambda J: float(cond2(np.ascontiguousarray(J, dtype=float), work))

    def compiled_analysis(self, n: int, m: int):
        """On the compiled path, a Pinocchio analysis model's x, J and D_x, C_x, G_x come from the
        compiled spatial chain (:class:`~adaptarm.sim.recorder.CompiledAnalysis`)."""
        if not self.compiled or self.model is None:
            return None
        from ..compiled.chain_spatial import from_robot
        from ..taskspace import DEFAULT_MAX_COND
        from .recorder import CompiledAnalysis

        return CompiledAnalysis(n, m, DEFAULT_MAX_COND) if from_robot(self.model)[0] is not None else None

    # ------------------------------------------------------------ the loop
    def begin(self, p, now, choice) -> None:
        self.p = p
        self.compiled = choice.backend == "numba"
        self.model = self.analysis_model
        self.stepper = None
        if self.compiled:
            from ..controllers.realtime import RealtimeStepper

            # the step compiles at its first use: a run in the compiled sampled loop never steps it
            self.stepper = RealtimeStepper(p.controller, dt=self.dt, backend="numba", warm=False)
        for e in now:
            self.apply_event(None, e)
        self.saturated = 0
        self.lean = None
        self.loop_note = ""

    def start(self, ctx, q0, qd0) -> None:
        self.n = ctx.n
        self.w = np.asarray(self.p.controller.init_state(), dtype=float).copy()
        self.w_next = self.w.copy()
        self.p.plant.reset(q0, qd0)
        self.report_every = max(1, self.steps // 100)
        self._applied = hasattr(self.p.plant, "applied_torque")
        self.lean = self._lean_loop(ctx) if self.stepper is not None else None
        if self.stepper is not None and self.lean is None:  # the periods run in Python, through the step's kernel
            from ..compiled import note_compile

            note_compile(self.stepper._kernel)

    def _lean_loop(self, ctx):
        """The compiled sampled loop (:mod:`adaptarm.compiled.loop_sampled`: a whole control period in one
        kernel, the plant's step included) when the plant offers ``compiled_io`` (MuJoCo's ``mj_step``, or
        the own plant's RK4 on its spatial chain), the controller's and the analysis model's kinematics are
        spatial chains and the reference has a compiled form, and no ideal weights are recorded (V); else
        ``None`` and the periods run in Python."""
        from ..compiled import chain_spatial, kernels, note_compile
        from ..compiled.loop_sampled import MujocoIO, sampled_model, sampled_mujoco
        from ..compiled.select import choose_sampled_loop
        from ..taskspace import DEFAULT_MAX_COND
        from .compiled_loop import loop_work

        p, parts = self.p, self.stepper.compiled_parts
        choice = choose_sampled_loop(p.plant, parts, self.model, p.reference, p.ideal_weights)
        if choice.backend != "numba":
            self.loop_note = choice.reason
            return None
        ref = kernels.Reference(*p.reference.compiled_form())
        n, m = ctx.n, self.stepper.m
        cols = signals.columns(n, m, compiled=True)
        lw = loop_work(n, m, cols, (1, 1))
        nz = p.faults.compiled_noise(n, p.t_final)
        budget = self.lean_budget or max(200, self.steps // 10)  # samples per call: Ctrl-C and progress between calls
        try:
            io = p.plant.compiled_io(self.dt)
        except (OSError, RuntimeError) as exc:  # libmujoco's symbols cannot be loaded: the periods run in Python
            self.loop_note = f"libmujoco's symbols cannot be loaded for compiled code ({type(exc).__name__})"
            return None
        note_compile(sampled_mujoco if isinstance(io, MujocoIO) else sampled_model)
        return _Lean(io=io, parts=parts, ref=ref, nz=nz, lw=lw, cols=cols, budget=budget,
                     W2=np.stack([self.w, self.w]), rec=np.zeros((budget // int(p.record_every) + 2, cols["_width"][0])),
                     stats=np.zeros(5), aw=chain_spatial.work_arrays(n), max_cond=float(DEFAULT_MAX_COND))

    def _lean_call(self, k0: int, k1: int, ach, payload: float, state_bound: float, cur):
        """One call of the compiled sampled loop's kernel for the plant's kind: ``(status, t)``."""
        from ..compiled.loop_sampled import MujocoIO, sampled_model, sampled_mujoco

        p, L = self.p, self.lean
        ctl, cw, kin, kw = L.parts
        head = (k0, k1, self.dt, int(p.record_every), bool(p.record_analysis))
        tail = (self.tau_max, state_bound, L.max_cond, payload, L.nz, L.ref, ctl, cw, kin, kw, ach, L.aw, L.lw, L.W2,
                L.rec, L.stats, cur, L.budget)
        if isinstance(L.io, MujocoIO):
            return sampled_mujoco(*head, L.io, *tail)
        io = L.io  # the own plant: its RK4 on this payload epoch's chain
        return sampled_model(*head, io.y, io.n_sub, p.plant.compiled_chain(), io.chw, io.pk, io.pkm, *tail)

    def _segment_lean(self, ctx, k0: int, k1: int) -> None:
        from ..compiled import chain_spatial, spec

        p, L = self.p, self.lean
        ach, _ = chain_spatial.from_robot(self.model)  # this epoch's inertias (events change the model)
        payload = _payload_of(p.plant, self.model)
        cur = np.array([k0, L.parity, 0, 0], dtype=np.int64)
        while True:
            status, t = self._lean_call(k0, k1, ach, payload, ctx.state_bound, cur)
            ctx.recorder.extend(L.rec[: cur[spec.SC_ROWS]], L.cols)
            cur[spec.SC_ROWS] = 0
            if status != Status.PAUSED:
                break
            ctx.tick(float(t), force=True)
        L.parity = int(cur[spec.SC_PARITY])
        self.saturated += int(cur[spec.SC_SATURATED])
        self.w[:] = L.W2[L.parity]
        if status != Status.SUCCESS:
            status = Status(int(status))
            raise Stop(status, status_message(status, float(t), state_bound=ctx.state_bound,
                                              detail=f"LinAlgError: mass matrix not positive definite at t={float(t):.6g} s"))

    def record_start(self, ctx) -> None:
        pass  # the first sample is the first period's

    def _sample(self, ctx, k, numpy: bool = False):
        """Sense and control at sample ``k``: ``(t, q, q̇, ref, τ commanded, τ held, output)``; ``numpy``: the
        controller's own ``evaluate`` even when the step is compiled."""
        p, n = self.p, self.n
        t = k * self.dt
        q, qd = p.plant.state()
        ctx.check(t, q, qd)
        qm, qdm = q, qd
        if p.faults.has_noise:
            nz = p.faults.noise_at(t, n, p.t_final)
            qm, qdm = q + nz[:n], qd + nz[n:]
        ref = p.reference.evaluate(t)
        if self.stepper is not None and not numpy:
            tau_cmd = self.stepper.advance(qm, qdm, ref, self.w, self.w_next, t)
            out = self.stepper.last()
            self._dw = None
        else:
            ev = p.controller.evaluate(t, qm, qdm, ref, self.w)
            tau_cmd, out, self._dw = np.asarray(ev.tau, float), ev, ev.dw
        return t, q, qd, ref, tau_cmd, np.clip(tau_cmd, -self.tau_max, self.tau_max), out

    def _record(self, ctx, t, q, qd, ref, tau, out, final=False):
        kin = self.p.controller.kinematics if self.model is None else None
        ctx.recorder(t, q, qd, ref, tau, out, self.w, kinematics=kin, model=self.model,
                     payload=_payload_of(self.p.plant, self.model), final=final)

    def segment(self, ctx, t0: float, t1: float, last: bool) -> None:
        p = self.p
        k0, k1 = int(round(t0 / self.dt)), int(round(t1 / self.dt))
        if self.lean is not None:
            self._segment_lean(ctx, k0, k1)
            return
        for k in range(k0, k1):
            t, q, qd, ref, tau_cmd, tau, out = self._sample(ctx, k)
            try:
                p.plant.advance(tau, self.dt)
            except (ArithmeticError, np.linalg.LinAlgError) as exc:  # EnvTerminated, a solver failure
                status = Status.from_label(getattr(exc, "status", "failed"))
                self._record(ctx, t, q, qd, ref, tau, out)
                raise Stop(status, f"{exc}" if status is not Status.FAILED else f"{type(exc).__name__}: {exc}") from None
            # what the actuators really applied over this period (their limits, if any, included)
            tau_applied = np.asarray(p.plant.applied_torque, dtype=float) if self._applied else tau
            if np.any(np.abs(tau_applied - tau_cmd) > 1e-5 * (1.0 + np.abs(tau_cmd))):  # float32 actions round
                self.saturated += 1
            if k % p.record_every == 0 or (k == k0 and k0 > 0):
                self._record(ctx, t, q, qd, ref, tau_applied, out)
            if self.stepper is not None:
                self.w, self.w_next = self.w_next, self.w
            else:
                self.w = self.w + self.dt * self._dw
            if k % self.report_every == 0:
                ctx.tick(t, force=True)

    def apply_event(self, ctx, ev) -> None:
        if self.model is not None:
            self.model = ev.apply(self.model)
        inertia = getattr(self.model, "payload_inertia", 0.0) if self.model is not None else 0.0
        self.p.plant.set_payload(ev.mass, inertia)

    def segment_end(self, ctx, t1: float, last: bool) -> None:
        if last:  # the final sample: sensed and evaluated, not applied
            # after the compiled loop the one sample left is evaluated on the numpy path (the same τ to
            # round-off, tested), so the step's own kernel is not compiled for it
            t, q, qd, ref, _, tau, out = self._sample(ctx, self.steps, numpy=self.lean is not None)
            self._record(ctx, t, q, qd, ref, tau, out, final=True)

    def final_state(self) -> np.ndarray:
        q, qd = self.p.plant.state()
        return np.concatenate([q, qd, self.w])

    def info(self) -> dict:
        plant, model = self.p.plant, self.model
        kin = self.p.controller.kinematics
        out = {"method": "sampled", "mode": "sampled", "control_dt": float(self.dt), "plant": type(plant).__name__,
               "saturated_samples": int(self.saturated), "loop": "compiled" if self.lean is not None else "python",
               "position_dims": int(getattr(model if model is not None else kin, "position_dims",
                                            self.p.reference.dim))}
        if self.stepper is not None and self.stepper.fallback_reason:
            out["backend_note"] = self.stepper.fallback_reason
        if self.lean is None and self.loop_note:
            out["loop_note"] = self.loop_note
        if hasattr(plant, "physics_dt"):
            out["physics_dt"] = float(plant.physics_dt)
        limits = np.asarray(self.tau_max, dtype=float) if self.p.faults.tau_max is not None else None
        plant_limits = getattr(plant, "torque_limits", None)
        if plant_limits is not None:
            pl = np.asarray(plant_limits, dtype=float)
            limits = pl if limits is None else np.minimum(limits, pl)
        if limits is not None and np.any(np.isfinite(limits)):
            out["torque_limits"] = [float(v) if np.isfinite(v) else None for v in limits]
        return out
