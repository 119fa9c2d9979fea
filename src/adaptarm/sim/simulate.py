r"""Closed-loop simulation: plant, controller and reference advanced together.

The ODE state is ``y = [q, q̇, s]`` with ``s`` the controller's state (the paper's
network weights), so the adaptation law is integrated with the same accuracy as
the arm. Per stage: reference → controller ``evaluate(t, q, q̇, ref, s)`` →
``τ`` → plant ``q̈ = D^{-1}(τ − Cq̇ − G)`` and controller ``ṡ``.

Solvers: fixed-step RK4 (``method="rk4"``, default ``dt = 1 ms``) or any of scipy's
``solve_ivp`` methods (``"RK45"``, ``"DOP853"``, ``"LSODA"``, ``"Radau"``, ``"BDF"``) with
``rtol``/``atol``. Event times split the integration, so a payload change takes
effect exactly at its time and never inside a step.

A run whose state becomes non-finite, leaves ``|q|, |q̇| ≤ state_bound``, or whose
plant or controller fails numerically stops with a status
(``"nonfinite"``, ``"diverged"``, ``"failed"``) and a message; what was recorded up
to then is kept.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .._checks import finite_array
from ..errors import AdaptarmError, ConfigError, ShapeError
from ..limits import check_run_size
from ..results import SimulationResult
from ..taskspace import TaskSpaceDynamics, task_space_dynamics
from .integrators import rk4_step, step_count

__all__ = ["simulate", "SOLVERS"]

SOLVERS = ("rk4", "RK45", "DOP853", "LSODA", "Radau", "BDF")


class _Stop(Exception):
    def __init__(self, status, message):
        self.status = status
        self.message = message


class _Recorder:
    """Computes and stores the recorded signals at sample times."""

    def __init__(self, controller, reference, n, ideal_weights, measure, actuate, analysis=True):
        self.analysis = analysis  # the plant's D_x, C_x, G_x at every sample (else at the final one only)
        self.measure = measure
        self.actuate = actuate
        self.controller = controller
        self.reference = reference
        self.n = n
        self.ideal = None if ideal_weights is None else np.asarray(ideal_weights, dtype=float)
        self.rows: dict[str, list] = {}
        self.t: list[float] = []

    def __call__(self, t, y, plant, final=False):
        n = self.n
        q, qd, s = y[:n], y[n : 2 * n], y[2 * n :]
        ref = self.reference.evaluate(t)
        qm, qdm = self.measure(t, q, qd)
        out = self.controller.evaluate(t, qm, qdm, ref, s)
        tau = self.actuate(out.tau)
        x = plant.forward_kinematics(q)
        J = plant.jacobian(q)
        xdot = J @ qd
        if self.analysis or final:
            ts = task_space_dynamics(plant, q, qd, on_singular="nan")
        else:  # what record_analysis=False leaves out: NaN, the condition number kept
            nan_a = np.full((len(x), len(x)), np.nan)
            ts = TaskSpaceDynamics(nan_a, nan_a, np.full(len(x), np.nan), float(np.linalg.cond(J)), False)
        nan_m = np.full((len(x), len(x)), np.nan)
        Dx_hat = getattr(out, "Dx_hat", nan_m)
        Cx_hat = getattr(out, "Cx_hat", nan_m)
        Gx_hat = getattr(out, "Gx_hat", np.full(len(x), np.nan))
        r = out.r
        V_r = 0.5 * float(r @ ts.Dx @ r)
        if self.ideal is not None:
            V = V_r + self.controller.weight_lyapunov(s, self.ideal)
        else:
            V = np.nan
        row = {
            "q": q, "qd": qd, "x": x, "xdot": xdot, "x_d": ref[0], "xdot_d": ref[1],
            "tau": tau, "Fx": out.Fx, "r": r, "e": ref[0] - x,
            "Dx_norm": np.linalg.norm(ts.Dx), "Dx_hat_norm": np.linalg.norm(Dx_hat),
            "Cx_norm": np.linalg.norm(ts.Cx), "Cx_hat_norm": np.linalg.norm(Cx_hat),
            "Gx_norm": np.linalg.norm(ts.Gx), "Gx_hat_norm": np.linalg.norm(Gx_hat),
            "Gx": ts.Gx, "Gx_hat": Gx_hat, "V_r": V_r, "V": V,
            "weight_norm": np.linalg.norm(s[: getattr(self.controller, "n_weights", s.size)]), "payload": getattr(plant, "payload", np.nan), "cond_J": ts.cond,
        }
        self.t.append(float(t))
        for k, v in row.items():
            self.rows.setdefault(k, []).append(np.array(v, dtype=float, copy=True))

    def signals(self):
        return {k: np.asarray(v) for k, v in self.rows.items()}


def simulate(
    plant,
    controller,
    reference,
    *,
    q0,
    qd0=None,
    t_final: float,
    dt: float = 1e-3,
    method: str = "rk4",
    events=(),
    record_every: int = 1,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    state_bound: float = 1e4,
    ideal_weights=None,
    progress: Callable[[float, float], None] | None = None,
    config: dict | None = None,
    backend: str = "auto",
    faults=None,
    mode: str | None = None,
    control_dt: float | None = None,
    analysis_model=None,
    record_analysis: bool = True,
) -> SimulationResult:
    """Simulate the closed loop from rest (or ``qd0``) at ``q0`` for ``t_final`` seconds.

    ``events`` are :class:`~adaptarm.sim.events.Event` objects; ``record_every`` keeps
    every k-th RK4 step (the scipy solvers record on the grid ``k·dt``);
    ``ideal_weights`` (if the plant's ideal network weights are known) lets the
    full Lyapunov function (5.9) be recorded; ``progress(t, t_final)`` is called
    as the run advances; ``config`` is embedded in the result; ``faults`` is a
    :class:`~adaptarm.sim.faults.Faults` (noise, delay, saturation, friction, external force).

    ``backend``: ``"numpy"`` is the readable reference path; ``"numba"`` the compiled
    twin (RK4 only; needs the ``fast`` extra); ``"auto"`` (default) takes the compiled
    path when numba is installed and the loop has a compiled form
    (:func:`adaptarm.compiled.backend.supports`), else numpy. Both give the same
    result to round-off (tested).

    ``mode``: ``"continuous"`` (default for a robot model) is the paper's co-simulation above;
    ``"sampled"`` runs the controller every ``control_dt`` under a zero-order hold with
    forward-Euler adaptation (:func:`~adaptarm.sim.plant.simulate_sampled`). ``plant`` may then
    be any :class:`~adaptarm.sim.plant.Plant` — MuJoCo, a Gymnasium environment, your own — and a
    robot model is wrapped in :class:`~adaptarm.sim.plant.ModelPlant` (RK4 sub-steps of ``dt``).
    A plant that is not a robot model implies ``mode="sampled"``.

    ``record_analysis=False`` records the plant's own task-space quantities (D_x, C_x, G_x, their
    norms, V_r) at the final sample only and leaves them NaN before it: they are most of the cost
    of recording, and a sweep's metrics need only the final Ĝ_x error.
    """
    from .plant import ModelPlant, Plant, simulate_sampled

    is_model = hasattr(plant, "forward_dynamics") and hasattr(plant, "mass_matrix")
    if mode not in (None, "continuous", "sampled"):
        raise ConfigError("solver.mode", f"expected 'continuous' or 'sampled', got {mode!r}")
    if not is_model and not isinstance(plant, Plant):
        raise ShapeError(f"plant: {type(plant).__name__} is neither a robot model nor a plant (reset, advance, state)")
    if mode == "sampled" or not is_model:
        if mode == "continuous":
            raise ConfigError("solver.mode", f"{type(plant).__name__} is not a robot model: it runs sampled only")
        if method != "rk4":
            raise ConfigError("solver.method", "the sampled-data mode integrates the model plant with RK4")
        sampled_plant = ModelPlant(plant, physics_dt=dt) if is_model else plant
        return simulate_sampled(
            sampled_plant, controller, reference, q0=q0, qd0=qd0, t_final=t_final, control_dt=control_dt,
            analysis_model=analysis_model if analysis_model is not None else (plant if is_model else None),
            events=events, faults=faults, state_bound=state_bound, config=config, progress=progress,
            backend=backend, record_every=record_every, record_analysis=record_analysis)
    n = int(plant.n_joints)
    q0 = finite_array("q0", q0, (n,))
    qd0 = np.zeros(n) if qd0 is None else finite_array("qd0", qd0, (n,))
    if not (np.isfinite(t_final) and t_final > 0):
        raise ConfigError("solver.t_final", f"must be finite and > 0, got {t_final}")
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError("solver.dt", f"must be finite and > 0, got {dt}")
    if method not in SOLVERS:
        raise ConfigError("solver.method", f"expected one of {', '.join(SOLVERS)}, got {method!r}")
    if int(record_every) < 1:
        raise ConfigError("solver.record_every", "must be >= 1")
    check_run_size(float(t_final), float(dt), int(record_every), n, int(plant.task_dim))
    if getattr(controller, "n", n) != n:
        raise ShapeError(f"controller is built for {controller.n} joints, the plant has {n}")
    if reference.dim != plant.task_dim:
        raise ShapeError(f"reference is {reference.dim}-D, the plant's task is {plant.task_dim}-D")
    if getattr(reference, "smoothness", 2) < 2:
        raise ConfigError("reference.type", f"{type(reference).__name__} is not twice differentiable, but the controller"
                          " needs ẍ_d; use a smooth reference (circle, set-point)")
    ref0 = reference.evaluate(0.0)
    if len(ref0) != 3 or any(np.shape(r) != (plant.task_dim,) for r in ref0):
        raise ShapeError(f"reference.evaluate(t) must return (x_d, ẋ_d, ẍ_d), each of shape ({plant.task_dim},)")
    if not all(np.all(np.isfinite(r)) for r in ref0):
        raise ShapeError("reference: x_d, ẋ_d or ẍ_d is NaN or inf at t = 0")

    if backend not in ("auto", "numpy", "numba"):
        raise ConfigError("solver.backend", f"expected 'auto', 'numpy' or 'numba', got {backend!r}")
    if reference.dim != getattr(controller, "m", reference.dim):
        raise ShapeError(f"reference is {reference.dim}-D, the controller's task is {controller.m}-D")
    from .faults import Faults

    faults = faults if faults is not None else Faults()
    if faults.delay and (method != "rk4" or faults.delay < dt - 1e-15):
        raise ConfigError("faults.delay", f"a measurement delay needs the rk4 solver and delay >= dt ({dt:g} s)")
    tau_max = faults.saturation(n)
    events = sorted(events, key=lambda e: e.t)
    for ev in events:
        if ev.t <= 0:
            plant = ev.apply(plant)
    later = [ev for ev in events if 0 < ev.t < t_final]
    breaks = [ev.t for ev in later] + [float(t_final)]

    y = np.concatenate([q0, qd0, np.asarray(controller.init_state(), dtype=float)])

    fallback_reason = ""
    if backend != "numpy":
        from .. import compiled

        reason = ""
        if method != "rk4":
            reason = f"solver {method!r} runs on the numpy path (the compiled path is RK4)"
        elif ideal_weights is not None:
            reason = "recording V with ideal weights runs on the numpy path"
        elif faults.delay or faults.has_ext_force or np.any(np.asarray(faults.viscous)) or np.any(np.asarray(faults.coulomb)):
            reason = "delay, friction and external forces run on the numpy path"
        elif not compiled.available():
            reason = "numba is not installed"
        else:
            from ..compiled.backend import supports

            ok, reason = supports(plant, controller, reference, later)
            if ok:
                from ..compiled.backend import run_closed_loop

                res = run_closed_loop(
                    plant, controller, reference, y0=y, t_final=float(t_final), dt=float(dt), events_later=later,
                    record_every=int(record_every), state_bound=float(state_bound), config=config, faults=faults,
                    progress=progress, record_analysis=record_analysis,
                )
                if progress is not None:
                    progress(float(res.t[-1]), t_final)
                res.info["position_dims"] = int(plant.position_dims)
                return res
        fallback_reason = reason
        if backend == "auto":
            compiled.fallback(reason)
        if backend == "numba":
            if reason == "numba is not installed":
                from ..errors import MissingExtraError

                raise MissingExtraError("the compiled backend", "fast")
            raise ConfigError("solver.backend", f"no compiled form: {reason}")
    hist_t, hist_q, hist_qd = [0.0], [q0.copy()], [qd0.copy()]

    def measure(t, q, qd):
        """What the controller's sensors report at time t (delay, then noise)."""
        if faults.delay:
            td = t - faults.delay
            if td <= 0.0:
                q, qd = hist_q[0], hist_qd[0]
            else:
                i = min(max(int(np.searchsorted(hist_t, td)) - 1, 0), len(hist_t) - 2)
                t0_, t1_ = hist_t[i], hist_t[i + 1]
                h_ = t1_ - t0_
                u = (td - t0_) / h_
                p0, p1, v0, v1 = hist_q[i], hist_q[i + 1], hist_qd[i], hist_qd[i + 1]
                h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
                q = h00 * p0 + h10 * h_ * v0 + h01 * p1 + h11 * h_ * v1
                dh00, dh10, dh01, dh11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
                qd = (dh00 * p0 + dh01 * p1) / h_ + dh10 * v0 + dh11 * v1
        if faults.has_noise:
            nz = faults.noise_at(t, n, t_final)
            q, qd = q + nz[:n], qd + nz[n:]
        return q, qd

    def actuate(tau):
        return np.clip(tau, -tau_max, tau_max) if faults.tau_max is not None else tau

    recorder = _Recorder(controller, reference, n, ideal_weights, measure, actuate, analysis=record_analysis)
    current = {"plant": plant}
    counts = {"rhs": 0, "steps": 0}

    def rhs(t, yy):
        q, qd, s = yy[:n], yy[n : 2 * n], yy[2 * n :]
        qm, qdm = measure(t, q, qd)
        out = controller.evaluate(t, qm, qdm, reference.evaluate(t), s)
        tau = actuate(out.tau)
        if faults.active:
            tau = faults.plant_torque(current["plant"], t, q, qd, tau)
        qdd = current["plant"].forward_dynamics(q, qd, tau)
        counts["rhs"] += 1
        return np.concatenate([qd, qdd, out.dw])

    def check(t, yy):
        if not np.all(np.isfinite(yy)):
            raise _Stop("nonfinite", f"state became non-finite at t={t:.6g} s")
        if np.max(np.abs(yy[: 2 * n])) > state_bound:
            raise _Stop("diverged", f"|q| or |q̇| exceeded state_bound={state_bound:g} at t={t:.6g} s")

    status, message = "success", ""
    wall0 = time.perf_counter()
    t0 = 0.0
    last_report = -1.0
    applied = []
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            recorder(0.0, y, current["plant"])
            for seg_i, t1 in enumerate(breaks):
                if method == "rk4":
                    steps = step_count(t0, t1, dt)
                    h = (t1 - t0) / steps
                    for i in range(steps):
                        t = t0 + i * h
                        y_new = rk4_step(rhs, t, y, h)
                        counts["steps"] += 1
                        t_now = t1 if i == steps - 1 else t0 + (i + 1) * h
                        check(t_now, y_new)
                        y = y_new
                        if faults.delay:
                            hist_t.append(t_now)
                            hist_q.append(y[:n].copy())
                            hist_qd.append(y[n : 2 * n].copy())
                        if i == steps - 1:
                            break
                        if counts["steps"] % record_every == 0:
                            recorder(t_now, y, current["plant"])
                        if progress is not None and t_now - last_report >= 0.01 * t_final:
                            progress(t_now, t_final)
                            last_report = t_now
                else:
                    step = dt * record_every
                    grid = np.arange(t0 + step, t1 - 1e-12, step)
                    sol = solve_ivp(rhs, (t0, t1), y, method=method, t_eval=np.append(grid, t1), rtol=rtol, atol=atol)
                    for k in range(sol.y.shape[1] - 1):
                        check(sol.t[k], sol.y[:, k])
                        recorder(sol.t[k], sol.y[:, k], current["plant"])
                    if sol.status != 0 or sol.y.shape[1] == 0:
                        raise _Stop("failed", f"solver {method} stopped at t={sol.t[-1] if sol.t.size else t0:.6g} s: {sol.message}")
                    y = sol.y[:, -1]
                    check(t1, y)
                    counts["steps"] += int(sol.t.size)
                if seg_i < len(later):
                    current["plant"] = later[seg_i].apply(current["plant"])
                    applied.append(later[seg_i].describe())
                recorder(t1, y, current["plant"], final=seg_i == len(breaks) - 1)
                if progress is not None:
                    progress(t1, t_final)
                t0 = t1
    except _Stop as stop:
        status, message = stop.status, stop.message
    except (np.linalg.LinAlgError, ArithmeticError, AdaptarmError) as exc:
        status, message = "failed", f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - wall0

    return SimulationResult(
        t=np.asarray(recorder.t),
        signals=recorder.signals(),
        final_state=y,
        status=status,
        message=message,
        config=config or {},
        events=applied,
        info={"method": method, "mode": "continuous", "dt": dt, "rhs_evaluations": counts["rhs"], "steps": counts["steps"],
              "wall_s": wall, "backend": "numpy", "faults": faults.describe(), "position_dims": int(plant.position_dims),
              **({"backend_note": fallback_reason} if fallback_reason else {})},
    )
