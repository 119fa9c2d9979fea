r"""The project's controllers as Drake systems (extra ``drake``).

:class:`AdaptiveController` is a ``LeafSystem`` that drops into a user's ``Diagram`` next to Drake's
own controllers: input port ``state`` ([q; q̇], as a MultibodyPlant's state output), optionally
``reference`` ([x_d; ẋ_d; ẍ_d]) when the reference is not given to it, and output ports ``tau``
(joint torques, held between samples), ``tracking_error`` (e = x_d − x at the last sample) and
``weights`` (the controller's state ŵ). It runs any shipped controller — the paper's (5.4)–(5.8)
and the baselines — in the sampled-data form of the project's own loop (:class:`~adaptarm.sim.ZOH`):

.. math:: \tau_k = \operatorname{sat}\big(\tau(t_k, q_k, \dot q_k, \hat w_k)\big), \qquad
          \hat w_{k+1} = \hat w_k + T\,\dot{\hat w}(t_k, q_k, \dot q_k, \hat w_k),

with :math:`\tau_k` held over :math:`[t_k, t_{k+1})` and the weights, the held torque and e kept as
the system's discrete state.

**When it samples.** Drake performs every discrete update due at one instant from the same context,
so a controller sampling at :math:`t_k = kT` would hand a *discrete* MultibodyPlant updating at the
same instant the previous period's torque (a one-period delay that the project's loop does not
have). This system therefore takes sample 0 in an initialization event (at ``Simulator.Initialize``,
from the context's initial state) and sample k ≥ 1 a hair before :math:`t_k` (``lead``, default 1 ns),
where a discrete plant's state already is :math:`x(t_k)`; the reference is read at :math:`t_k` itself.
With a discrete plant whose time step divides T, a Diagram of MultibodyPlant + this system gives the
project's sampled loop on ``solver.plant = "drake"`` to round-off (tested); with a continuous plant
the hold switches ``lead`` seconds early.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, MissingExtraError

__all__ = ["AdaptiveController", "controller_system"]


try:  # this module is the Drake integration: importing it without pydrake names the extra
    from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
except ImportError:
    raise MissingExtraError("adaptarm.drake (the controller as a Drake system)", "drake") from None


def _saturation(tau_max, n: int) -> np.ndarray:
    if tau_max is None:
        return np.full(n, np.inf)
    v = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
    if not np.all(v > 0):  # NaN too
        raise ConfigError("tau_max", f"torque limits must be > 0, got {v.tolist()}")
    return v


class AdaptiveController(LeafSystem):
    """A shipped controller as a Drake ``LeafSystem`` sampled every ``control_dt`` (module docstring).

    ``controller``: any of the project's controllers (``evaluate(t, q, q̇, ref, w)``, ``init_state()``);
    ``reference``: an :mod:`adaptarm.references` object, or ``None`` for a ``reference`` input port;
    ``tau_max``: torque limits (one value or one per joint), None for none; ``q_index``/``v_index``:
    where the robot's joints sit in the state port's positions and velocities (default: in order, as a
    MultibodyPlant of the robot's URDF alone has them), also where ``tau`` puts each joint's torque.
    """

    def __init__(self, controller, *, control_dt: float, reference=None, tau_max=None, q_index=None,
                 v_index=None, n_positions: int | None = None, n_velocities: int | None = None,
                 lead: float = 1e-9):
        LeafSystem.__init__(self)
        if not (np.isfinite(control_dt) and control_dt > 0):
            raise ConfigError("control_dt", f"must be finite and > 0, got {control_dt}")
        if not (np.isfinite(lead) and 0 < lead < 0.01 * control_dt):
            raise ConfigError("lead", f"must be > 0 and below 1 % of control_dt, got {lead}")
        for name in ("evaluate", "init_state"):
            if not callable(getattr(controller, name, None)):
                raise ConfigError("controller", f"{type(controller).__name__} has no {name}(): not a controller")
        self.controller, self.reference = controller, reference
        self.dt, self.lead = float(control_dt), float(lead)
        n, m = int(controller.n), int(controller.m)
        self.n, self.m = n, m
        self._qi = np.arange(n) if q_index is None else np.asarray(q_index, dtype=int)
        self._vi = np.arange(n) if v_index is None else np.asarray(v_index, dtype=int)
        nq = n if n_positions is None else int(n_positions)
        nv = n if n_velocities is None else int(n_velocities)
        if self._qi.shape != (n,) or self._vi.shape != (n,) or self._qi.max(initial=0) >= nq \
                or self._vi.max(initial=0) >= nv:
            raise ConfigError("q_index", f"expected {n} joint indices inside {nq} positions and {nv} velocities")
        self.nq, self.nv = nq, nv
        self.tau_max = _saturation(tau_max, n)
        w0 = np.asarray(controller.init_state(), dtype=float).ravel()
        self.n_weights = w0.size
        # discrete state: [ŵ, τ held (n), e (m), k (the last sample's index)]
        self._s_tau = slice(w0.size, w0.size + n)
        self._s_e = slice(w0.size + n, w0.size + n + m)
        self._s_k = w0.size + n + m
        x0 = np.concatenate([w0, np.zeros(n), np.zeros(m), [-1.0]])
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self._state_in = self.DeclareVectorInputPort("state", nq + nv)
        self._ref_in = self.DeclareVectorInputPort("reference", 3 * m) if reference is None else None
        self.DeclareInitializationDiscreteUpdateEvent(self._initial)
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, self.dt - self.lead, self._periodic)
        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort("tau", nv, self._out_tau, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("tracking_error", m, self._out_e, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("weights", w0.size, self._out_w, prerequisites_of_calc=ticket)

    # ------------------------------------------------------------ ports
    def get_state_input_port(self):
        return self._state_in

    def get_reference_input_port(self):
        if self._ref_in is None:
            raise ConfigError("reference", "this controller system holds its own reference: it has no"
                              " reference input port")
        return self._ref_in

    def get_tau_output_port(self):
        return self.GetOutputPort("tau")

    # ------------------------------------------------------------ the sample
    def _sample(self, context, discrete_state, k: int):
        x = np.asarray(self._state_in.Eval(context), dtype=float)
        q, qd = x[self._qi], x[self.nq + self._vi]
        t = k * self.dt
        if self._ref_in is None:
            ref = self.reference.evaluate(t)
        else:
            r = np.asarray(self._ref_in.Eval(context), dtype=float)
            ref = (r[: self.m], r[self.m: 2 * self.m], r[2 * self.m:])
        s = context.get_discrete_state_vector().CopyToVector()
        w = s[: self.n_weights]
        out = self.controller.evaluate(t, q, qd, ref, w)
        new = s.copy()
        new[: self.n_weights] = w + self.dt * np.asarray(out.dw, dtype=float)
        new[self._s_tau] = np.clip(np.asarray(out.tau, dtype=float), -self.tau_max, self.tau_max)
        new[self._s_e] = np.asarray(out.e, dtype=float)
        new[self._s_k] = k
        discrete_state.get_mutable_vector().SetFromVector(new)
        return EventStatus.Succeeded()

    def _initial(self, context, discrete_state):
        return self._sample(context, discrete_state, 0)

    def _periodic(self, context, discrete_state):
        return self._sample(context, discrete_state, int(round((context.get_time() + self.lead) / self.dt)))

    def _held(self, context):
        return context.get_discrete_state_vector().get_value()

    def _out_tau(self, context, output):
        tau = np.zeros(self.nv)
        tau[self._vi] = self._held(context)[self._s_tau]
        output.SetFromVector(tau)

    def _out_e(self, context, output):
        output.SetFromVector(self._held(context)[self._s_e])

    def _out_w(self, context, output):
        output.SetFromVector(self._held(context)[: self.n_weights])


def controller_system(scenario, *, control_dt: float | None = None, reference: bool = True, **kw):
    """The :class:`AdaptiveController` of a built scenario (:func:`adaptarm.build_scenario`): its controller,
    its reference (``reference=False``: a ``reference`` input port instead), ``faults.tau_max`` as the torque
    limits, and ``solver.control_dt`` unless ``control_dt`` is given."""
    dt = float(control_dt if control_dt is not None else scenario.config.solver.control_dt)
    return AdaptiveController(scenario.controller, control_dt=dt, reference=scenario.reference if reference else None,
                              tau_max=scenario.faults.tau_max, **kw)
