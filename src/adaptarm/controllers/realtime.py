r"""Running the paper's controller one sample at a time, at a fixed rate (a real-time loop).

Between samples the adaptation law (5.6)–(5.8) is discretised by forward Euler with the
sample period :math:`T`, the usual sample-and-hold implementation:

.. math:: \hat w_{k+1} = \hat w_k + T\,\dot{\hat w}(q_k, \dot q_k, x_d(t_k), \hat w_k),
          \qquad \tau_k = J^T(q_k) F_x(q_k, \dot q_k, \hat w_k)

(5.4), with :math:`\tau_k` held over the sample. State goes in and comes out: ``step`` reads
``state`` and writes the next state into ``out`` (which may be ``state`` itself), with no
allocation per call. The returned torque is a view of an internal buffer, overwritten by
the next call — copy it if you keep it.

Example::

    stepper = RealtimeStepper(controller, dt=1e-3)
    w = stepper.init_state()
    while running:
        q, qd = read_sensors()
        x_d, v_d, a_d = reference.evaluate(t)
        tau = stepper.step(q, qd, x_d, v_d, a_d, w, w)   # w updated in place
        send_torques(tau)

With numba installed (extra ``fast``) and a planar-chain kinematics, each call runs one
compiled kernel; otherwise it falls back to :meth:`RBFTaskSpaceController.evaluate`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, ShapeError
from .ge1997 import RBFTaskSpaceController

__all__ = ["RealtimeStepper"]


class RealtimeStepper:
    """Fixed-rate, allocation-free stepping of an :class:`RBFTaskSpaceController`."""

    def __init__(self, controller: RBFTaskSpaceController, dt: float, backend: str = "auto"):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError("dt", f"sample period must be finite and > 0, got {dt}")
        if backend not in ("auto", "numpy", "numba"):
            raise ConfigError("backend", f"expected 'auto', 'numpy' or 'numba', got {backend!r}")
        self.controller = controller
        self.dt = float(dt)
        self.backend = "numpy"
        if backend != "numpy":
            from .. import compiled

            ok = compiled.available() and type(controller) is RBFTaskSpaceController and all(
                g.kind == "diagonal" for g in (controller.Gamma, controller.Q, controller.N))
            if ok:
                from ..compiled import kernels
                from ..compiled.backend import controller_work, pack_controller

                # planar chains: kinematics inside the kernel; any other robot (e.g. Pinocchio):
                # x and J from the robot model in Python, the law in the kernel
                self._chain = hasattr(controller.kinematics, "chain_parameters")
                self._kernel = kernels.realtime_step if self._chain else kernels.realtime_step_xj
                self._packed = pack_controller(controller)
                self._work = controller_work(controller)
                self._tau = self._work[0][kernels.SIG_TAU, : controller.n]
                self.backend = "numba"
                # compile (or load from cache) now, not in the first control period
                w = self.init_state()
                n, m = controller.n, controller.m
                self.step(np.zeros(n), np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(m), w, w.copy())
            elif backend == "numba":
                raise ConfigError("backend", "no compiled form for this controller (needs numba and diagonal gains)")

    def init_state(self) -> np.ndarray:
        return self.controller.init_state()

    def step(self, q, qd, x_d, xd_d, xdd_d, state, out) -> np.ndarray:
        """Torque for this sample; the next controller state is written into ``out``.

        All arguments are float64 arrays (``q``, ``qd``: n; references: m; states: n_weights).
        """
        if self.backend == "numba":
            cent, isig, blk, gain, mats, ipar, fpar = self._packed
            sig, J, H, a, dw = self._work
            if not self._chain:
                kin = self.controller.kinematics
                sig[0, : self.controller.m] = kin.forward_kinematics(q)
                J[:, :] = kin.jacobian(q)
            self._kernel(q, qd, x_d, xd_d, xdd_d, state, out, self.dt, cent, isig, blk, gain, mats, ipar, fpar,
                         sig, J, H, a, dw)
            return self._tau
        res = self.controller.evaluate(0.0, q, qd, (x_d, xd_d, xdd_d), state)
        np.add(state, self.dt * res.dw, out=out)
        return res.tau

    def check_inputs(self, q, qd, x_d, xd_d, xdd_d, state) -> None:
        """Shape and finiteness checks (kept out of :meth:`step`'s hot path; call once at start-up)."""
        n, m, nw = self.controller.n, self.controller.m, self.controller.n_weights
        for name, v, size in (("q", q, n), ("qd", qd, n), ("x_d", x_d, m), ("xd_d", xd_d, m), ("xdd_d", xdd_d, m),
                              ("state", state, nw)):
            a = np.asarray(v)
            if a.shape != (size,) or a.dtype != np.float64:
                raise ShapeError(f"{name}: expected a float64 array of shape ({size},), got {a.dtype} {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ShapeError(f"{name}: contains NaN or inf")
