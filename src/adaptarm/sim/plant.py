r"""Plants as an interface, and the one sampled-data closed loop that drives any of them.

A *plant* is anything that can be reset to a joint state, advanced by one control period under a
held torque, and asked for its joint state — the project's own robot models
(:class:`ModelPlant`), MuJoCo (:class:`~adaptarm.sim.mujoco_plant.MujocoPlant`), a Gymnasium
environment (:class:`~adaptarm.sim.gym_plant.GymPlant`) or a user's own class. The protocol is
:class:`Plant`; nothing else is required. Optional members:

* ``set_payload(mass, inertia=0.0)`` — for payload events;
* ``applied_torque`` — the torque the actuators really applied in the last period (after their
  limits), recorded as ``tau`` and compared with the command to report saturation;
* ``control_dt`` — the period the plant imposes (a Gymnasium env's ``frame_skip × timestep``).

:func:`simulate_sampled` runs the controller at ``control_dt`` under a zero-order hold — the
sampled-data mode of :func:`~adaptarm.sim.simulate`: at each sample it reads only q, q̇ (plus
seeded sensor noise), evaluates the control law (5.4) with the controller's own kinematics,
holds τ (saturated by ``faults.tau_max`` if given) over the period, and advances the adaptation
law (5.6)–(5.8) by forward Euler — exactly :class:`~adaptarm.controllers.RealtimeStepper`'s
discretisation, compiled when numba is installed. The paper's continuous-time co-simulation (the
weights integrated with the arm by RK4) stays :func:`~adaptarm.sim.simulate`'s default mode.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

import numpy as np

from .._checks import finite_array
from ..errors import ConfigError, ShapeError
from ..limits import check_run_size
from ..results import SimulationResult
from ..taskspace import task_space_dynamics

__all__ = ["Plant", "ModelPlant", "simulate_sampled"]


@runtime_checkable
class Plant(Protocol):
    """What :func:`simulate_sampled` needs from a plant (see the module docstring)."""

    n_joints: int

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Put the plant at rest at ``q0`` moving with ``qd0``."""

    def advance(self, tau: np.ndarray, dt: float) -> None:
        """Apply the joint torque ``tau``, held constant, for ``dt`` seconds."""

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint positions and velocities now (copies)."""


class ModelPlant:
    """A :class:`~adaptarm.robots.RobotModel` as a plant: RK4 sub-steps of ``physics_dt`` under the
    held torque, ``q̈`` from the model's ``forward_dynamics`` (Pinocchio's ABA for URDF arms).

    Payload events replace the model by ``model.with_payload(mass)``.
    """

    def __init__(self, model, physics_dt: float = 1e-3):
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
        self.model = model
        self.n_joints = int(model.n_joints)
        self.physics_dt = float(physics_dt)
        self._y = np.zeros(2 * self.n_joints)

    @property
    def payload(self) -> float:
        return float(getattr(self.model, "payload", 0.0))

    def set_payload(self, mass: float, inertia: float = 0.0) -> None:
        """The model's own ``with_payload`` (its payload inertia, if any, is kept)."""
        self.model = self.model.with_payload(float(mass))

    def reset(self, q0, qd0) -> None:
        n = self.n_joints
        self._y = np.concatenate([finite_array("q0", q0, (n,)), finite_array("qd0", qd0, (n,))])

    def state(self):
        n = self.n_joints
        return self._y[:n].copy(), self._y[n:].copy()

    def advance(self, tau, dt: float) -> None:
        n, model = self.n_joints, self.model
        tau = np.asarray(tau, dtype=float)
        steps = max(1, int(round(dt / self.physics_dt)))
        h = dt / steps
        y = self._y

        def f(yy):
            return np.concatenate([yy[n:], model.forward_dynamics(yy[:n], yy[n:], tau)])

        for _ in range(steps):
            k1 = f(y)
            k2 = f(y + 0.5 * h * k1)
            k3 = f(y + 0.5 * h * k2)
            k4 = f(y + h * k3)
            y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        self._y = y


def simulate_sampled(plant, controller, reference, *, q0, qd0=None, t_final: float, control_dt: float | None = None,
                     analysis_model=None, events=(), faults=None, state_bound: float = 1e4, config=None,
                     progress=None, backend: str = "auto", record_every: int = 1,
                     record_analysis: bool = True) -> SimulationResult:
    """Closed loop in sampled-data mode: the controller every ``control_dt`` (ZOH), any :class:`Plant`.

    ``analysis_model`` (a robot model of the plant, e.g. the scenario's) supplies the recorded
    task-space quantities x, ẋ, D_x, C_x, G_x; without it x and ẋ come from the controller's
    kinematics and the D_x, C_x, G_x signals are NaN. ``backend`` picks the controller's path
    (``"auto"``, ``"numpy"``, ``"numba"``; the paper's controller only — others run their own
    ``evaluate``). ``record_analysis=False`` computes the plant's D_x, C_x, G_x at the final
    sample only (before it their signals and V_r are NaN): on a URDF arm they cost several times
    the control law. The result's ``info`` records ``mode = "sampled"``, the backend, and how many
    samples the actuators saturated (``saturated_samples``).
    """
    from ..controllers.ge1997 import RBFTaskSpaceController
    from .faults import Faults

    n = int(plant.n_joints)
    if getattr(controller, "n", n) != n:
        raise ShapeError(f"controller is built for {controller.n} joints, the plant has {n}")
    q0 = finite_array("q0", q0, (n,))
    qd0 = np.zeros(n) if qd0 is None else finite_array("qd0", qd0, (n,))
    own_dt = getattr(plant, "control_dt", None)
    if control_dt is None:
        control_dt = own_dt if own_dt is not None else 1e-3
    if own_dt is not None and abs(control_dt - own_dt) > 1e-12 * own_dt:
        raise ConfigError("solver.control_dt", f"this plant runs at its own period {own_dt:g} s, not {control_dt:g} s")
    if not (np.isfinite(control_dt) and control_dt > 0):
        raise ConfigError("solver.control_dt", f"must be finite and > 0, got {control_dt}")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ConfigError("solver.t_final", f"must be finite and > 0, got {t_final}")
    m = int(getattr(controller, "m", reference.dim))
    if reference.dim != m:
        raise ShapeError(f"reference is {reference.dim}-D, the controller's task is {m}-D")
    check_run_size(float(t_final), float(control_dt), int(record_every), n, m, dt_field="solver.control_dt")
    faults = faults if faults is not None else Faults()
    if faults.delay or faults.has_ext_force or np.any(np.asarray(faults.viscous)) or np.any(np.asarray(faults.coulomb)):
        raise ConfigError("faults", "in sampled-data mode only sensor noise and torque saturation are supported")
    steps = int(round(t_final / control_dt))
    if abs(steps * control_dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ConfigError("solver.t_final", f"must be a whole number of control periods ({control_dt:g} s)")
    ev_steps: dict[int, list] = {}
    for e in sorted(events, key=lambda e: e.t):
        k = e.t / control_dt
        if abs(k - round(k)) > 1e-9:
            raise ConfigError("events", f"event at t={e.t} is not on the control grid ({control_dt:g} s)")
        ev_steps.setdefault(int(round(k)), []).append(e)
    max_time = getattr(plant, "max_time", None)
    if max_time is not None and t_final > max_time + 1e-9:
        raise ConfigError("solver.t_final", f"{t_final:g} s is longer than the environment's episode ({max_time:g} s);"
                          " make the environment with a larger max_episode_steps")
    if ev_steps and not hasattr(plant, "set_payload"):
        raise ConfigError("events", f"{type(plant).__name__} cannot change its payload (it has no set_payload)")

    stepper = None
    if isinstance(controller, RBFTaskSpaceController):
        from ..controllers.realtime import RealtimeStepper

        stepper = RealtimeStepper(controller, dt=control_dt, backend=backend)
        used = stepper.backend
        if stepper.fallback_reason and backend == "auto":
            from .. import compiled

            compiled.fallback(stepper.fallback_reason)
    elif backend == "numba":
        raise ConfigError("solver.backend", f"no compiled form: {type(controller).__name__} runs on the numpy path")
    else:
        used = "numpy"
    w = np.asarray(controller.init_state(), dtype=float).copy()
    w_next = w.copy()
    tau_max = faults.saturation(n)
    kin = controller.kinematics
    model = analysis_model
    plant.reset(q0, qd0)
    rec = _Recorder(steps // record_every + 2, n, m, kin, getattr(controller, "n_weights", None),
                    analysis=record_analysis, compiled=used == "numba")
    status, message = "success", ""
    applied = []
    saturated = 0
    applied_attr = hasattr(plant, "applied_torque")
    wall0 = time.perf_counter()
    report_every = max(1, steps // 100)
    for k in range(steps + 1):
        t = k * control_dt
        for e in ev_steps.get(k, []):
            if model is not None:
                model = e.apply(model)
            plant.set_payload(e.mass, getattr(model, "payload_inertia", 0.0) if model is not None else 0.0)
            applied.append(e.describe())
        q, qd = plant.state()
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            status, message = "nonfinite", f"state became non-finite at t={t:.6g} s"
            break
        if np.max(np.abs(np.concatenate([q, qd]))) > state_bound:
            status, message = "diverged", f"|q| or |q̇| exceeded state_bound={state_bound:g} at t={t:.6g} s"
            break
        qm, qdm = q, qd
        if faults.has_noise:
            nz = faults.noise_at(t, n, t_final)
            qm, qdm = q + nz[:n], qd + nz[n:]
        ref = reference.evaluate(t)
        if stepper is not None:
            tau_cmd = stepper.advance(qm, qdm, ref, w, w_next)
            out = stepper.last()
            dw = None
        else:
            ev = controller.evaluate(t, qm, qdm, ref, w)
            tau_cmd, out, dw = np.asarray(ev.tau, float), ev, ev.dw
        tau = np.clip(tau_cmd, -tau_max, tau_max)
        if k == steps:
            rec(t, q, qd, ref, tau, out, w, model, _payload(plant, model), final=True)
            break
        try:
            plant.advance(tau, control_dt)
        except (ArithmeticError, np.linalg.LinAlgError) as exc:  # EnvTerminated, a solver failure
            status = getattr(exc, "status", "failed")
            message = f"{exc}" if status != "failed" else f"{type(exc).__name__}: {exc}"
            rec(t, q, qd, ref, tau, out, w, model, _payload(plant, model))
            break
        # what the actuators really applied over this period (their limits, if any, included)
        tau_applied = np.asarray(plant.applied_torque, dtype=float) if applied_attr else tau
        if np.any(np.abs(tau_applied - tau_cmd) > 1e-5 * (1.0 + np.abs(tau_cmd))):  # float32 actions round
            saturated += 1
        if k % record_every == 0:
            rec(t, q, qd, ref, tau_applied, out, w, model, _payload(plant, model))
        if stepper is not None:
            w, w_next = w_next, w
        else:
            w = w + control_dt * dw
        if progress is not None and k % report_every == 0:
            progress(t, t_final)
    if progress is not None:
        progress(float(rec.t[rec.i - 1]) if rec.i else 0.0, t_final)
    q, qd = plant.state()
    info = {"method": "sampled", "mode": "sampled", "control_dt": float(control_dt), "backend": used,
            "plant": type(plant).__name__, "wall_s": time.perf_counter() - wall0, "faults": faults.describe(),
            "saturated_samples": int(saturated),
            "position_dims": int(getattr(model if model is not None else kin, "position_dims", m))}
    if stepper is not None and stepper.fallback_reason:
        info["backend_note"] = stepper.fallback_reason
    if hasattr(plant, "physics_dt"):
        info["physics_dt"] = float(plant.physics_dt)
    return SimulationResult(
        t=rec.t[: rec.i].copy(), signals=rec.signals(),
        final_state=np.concatenate([q, qd, w]), status=status, message=message, config=config or {},
        events=applied, info=info,
    )


def _payload(plant, model) -> float:
    """The payload carried now: the plant's own figure, else the analysis model's."""
    p = getattr(plant, "payload", None)
    if p is None and model is not None:
        p = getattr(model, "payload", None)
    return np.nan if p is None else float(p)


class _Recorder:
    """Preallocated signal arrays, one row per recorded sample (no per-sample allocation)."""

    def __init__(self, rows: int, n: int, m: int, kin, n_weights=None, analysis=True, compiled=False):
        shapes = {"q": n, "qd": n, "tau": n, "x": m, "xdot": m, "x_d": m, "xdot_d": m, "Fx": m, "r": m, "e": m,
                  "Gx": m, "Gx_hat": m}
        self.sig = {k: np.full((rows, w), np.nan) for k, w in shapes.items()}
        for k in ("Dx_norm", "Dx_hat_norm", "Cx_norm", "Cx_hat_norm", "Gx_norm", "Gx_hat_norm", "V_r", "V",
                  "weight_norm", "payload", "cond_J"):
            self.sig[k] = np.full(rows, np.nan)
        self.t = np.zeros(rows)
        self.i = 0
        self.kin = kin
        self.analysis = analysis  # the plant's D_x, C_x, G_x at every sample (else at the final one only)
        self._cond_work = None
        if compiled and m == n:  # the compiled 2-norm condition number (pinned to numpy's): a tenth of the cost
            from ..compiled.kernels import _cond2

            self._cond2, self._cond_work = _cond2, np.empty((m, m))
        self.n_weights = n_weights  # the weight part of the controller state (None: all of it)

    def __call__(self, t, q, qd, ref, tau, out, w, model, payload, final=False):
        i, S = self.i, self.sig
        src = model if model is not None else self.kin
        x = src.forward_kinematics(q)
        J = src.jacobian(q)
        x_d, v_d, _ = ref
        r = out.r
        self.t[i] = t
        S["q"][i], S["qd"][i], S["tau"][i], S["x"][i], S["xdot"][i] = q, qd, tau, x, J @ qd
        S["x_d"][i], S["xdot_d"][i], S["Fx"][i], S["r"][i], S["e"][i] = x_d, v_d, out.Fx, r, x_d - x
        Gh = getattr(out, "Gx_hat", None)
        if Gh is not None:
            S["Gx_hat"][i] = Gh
            S["Gx_hat_norm"][i] = math.sqrt(float(Gh @ Gh))
            S["Dx_hat_norm"][i] = math.sqrt(float(np.vdot(out.Dx_hat, out.Dx_hat)))
            S["Cx_hat_norm"][i] = math.sqrt(float(np.vdot(out.Cx_hat, out.Cx_hat)))
        if model is not None and (self.analysis or final):
            ts = task_space_dynamics(model, q, qd, on_singular="nan")
            S["Gx"][i] = ts.Gx
            S["Dx_norm"][i], S["Cx_norm"][i], S["Gx_norm"][i] = (np.linalg.norm(ts.Dx), np.linalg.norm(ts.Cx),
                                                                  np.linalg.norm(ts.Gx))
            S["V_r"][i] = 0.5 * float(r @ ts.Dx @ r)
            S["cond_J"][i] = ts.cond
        elif J.shape[0] == J.shape[1]:
            S["cond_J"][i] = (float(np.linalg.cond(J)) if self._cond_work is None
                              else float(self._cond2(np.ascontiguousarray(J, dtype=float), self._cond_work)))
        wn = w[: self.n_weights]
        S["weight_norm"][i] = math.sqrt(float(wn @ wn))
        S["payload"][i] = payload
        self.i = i + 1

    def signals(self):
        return {k: v[: self.i].copy() for k, v in self.sig.items()}
