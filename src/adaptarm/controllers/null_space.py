r"""The null-space posture term of a redundant arm (n joints, an m-D task, n > m).

A task-space law commands :math:`\tau = J^T F_x`; with n > m the arm has n − m directions the task
does not see, and a posture task :math:`\tau_0` acts there through the transposed null-space
projector (Khatib, *IEEE J. Robotics and Automation* 3(1), 1987):

.. math::

   \tau = J^T F_x + N^T \tau_0, \qquad N^T = I - J^T \bar J^T, \qquad
   \bar J = W^{-1} J^T (J W^{-1} J^T)^{-1}, \qquad
   \tau_0 = -K_0 (q - q_0) - B_0 \dot q,

with ``projector``

* ``"kinematic"``: :math:`W = I`, :math:`\bar J = J^+ = J^T(JJ^T)^{-1}`, :math:`N^T = I - J^+J`
  (symmetric). Needs nothing but J, as the paper's controller; the projected posture torque reaches
  the task as a bounded disturbance :math:`\bar J_D^T N^T\tau_0` (with :math:`\bar J_D` the
  dynamically consistent inverse of the true inertia), which the robust term and the networks answer;
* ``"dynamic"``: :math:`W = \hat D`, an estimate of the joint inertia (the robot model's
  :math:`D(q)` without payload, ``inertia = "model"``, or a constant matrix or diagonal). With the
  true inertia, :math:`\bar J^T N^T = 0`: the posture torque produces no task acceleration at all
  (dynamic consistency); with an estimate, only the estimate's error leaks into the task.

:math:`\tau_0` pulls the arm toward the rest posture :math:`q_0` with stiffness :math:`K_0` and
damps the joint velocity with :math:`B_0` (diagonal, one value or one per joint); the damping is what
keeps the self-motion bounded (Sadeghian, Villani, Keshmiri & Siciliano, *IEEE Trans. Robotics* 30(2),
2014; docs/controllers.md).

Joint limits (``controller.joint_limits.gain`` :math:`k_l > 0`): :math:`\tau_0` gains
:math:`-k_l\nabla\phi(q)`, the gradient of the log barrier
:math:`\phi = -\sum_i\ln\frac{(q_i - a_i)(b_i - q_i)}{((b_i - a_i)/2)^2}` on the kept range
:math:`[a_i, b_i]` (the robot file's limits less a margin) — the gradient-projection idea of Liégeois
(*IEEE SMC* 7(12), 1977) with a barrier potential. It acts through :math:`N^T` only, so it keeps the
task's priority and does **not** guarantee the limits: where the task itself drives a joint to its
limit, the self-motion cannot hold it back (the run counts it: ``joint_limit_violations``).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["NullSpace", "PROJECTORS"]

PROJECTORS = ("kinematic", "dynamic")


def _per_joint(field, v, n):
    a = np.asarray(v, dtype=float)
    a = np.full(n, float(a)) if a.ndim == 0 else a
    if a.shape != (n,):
        raise ConfigError(field, f"expected one value or {n} (one per joint), got {a.size}")
    if not np.all(np.isfinite(a) & (a >= 0)):
        raise ConfigError(field, f"values must be finite and >= 0, got {a.tolist()}")
    return a


class NullSpace:
    """Posture task in the null space of an m×n Jacobian (see the module docstring).

    Parameters
    ----------
    n
        Number of joints.
    posture
        Rest posture :math:`q_0` (n,).
    stiffness, damping
        :math:`K_0`, :math:`B_0`: one value or one per joint, ≥ 0.
    projector
        ``"kinematic"`` or ``"dynamic"``.
    inertia
        For ``"dynamic"``: a callable ``q -> D̂(q)`` (n×n), a constant n×n matrix or n diagonal values.
    """

    def __init__(self, n: int, posture, *, stiffness=10.0, damping=2.0, projector: str = "kinematic", inertia=None,
                 limits=None, limit_gain: float = 0.0):
        self.n = int(n)
        self._set_limits(limits, limit_gain)
        if projector not in PROJECTORS:
            raise ConfigError("controller.null_space.projector",
                              f"expected one of {', '.join(PROJECTORS)}, got {projector!r}")
        q0 = np.asarray(posture, dtype=float)
        if q0.shape != (self.n,):
            raise ConfigError("controller.null_space.posture", f"expected {self.n} joint values, got {q0.size}")
        if not np.all(np.isfinite(q0)):
            raise ConfigError("controller.null_space.posture", f"values must be finite, got {q0.tolist()}")
        self.posture = q0
        self.stiffness = _per_joint("controller.null_space.stiffness", stiffness, self.n)
        self.damping = _per_joint("controller.null_space.damping", damping, self.n)
        self.projector = projector
        self._inertia_fn = None
        self._Winv = None  # constant W⁻¹ (identity for "kinematic")
        if projector == "kinematic":
            self._Winv = np.eye(self.n)
        elif callable(inertia):
            self._inertia_fn = inertia
        else:
            if inertia is None:
                raise ConfigError("controller.null_space.inertia",
                                  "projector = 'dynamic' needs an inertia estimate ('model', a matrix or a diagonal)")
            W = np.asarray(inertia, dtype=float)
            W = np.diag(W) if W.ndim == 1 else W
            if W.shape != (self.n, self.n):
                raise ConfigError("controller.null_space.inertia",
                                  f"expected {self.n} diagonal values or a {self.n}x{self.n} matrix, got shape {W.shape}")
            self._Winv = self._inverse(W, "the constant estimate")

    def _set_limits(self, limits, gain) -> None:
        """The kept joint range ``(a, b)`` (±inf where a joint is free) and the barrier's gain k_l."""
        if not (np.isfinite(gain) and gain >= 0):
            raise ConfigError("controller.joint_limits.gain", f"must be finite and >= 0, got {gain}")
        self.limit_gain = float(gain)
        if limits is None:
            self.limits = None
            return
        a, b = (np.asarray(v, dtype=float) for v in limits)
        if a.shape != (self.n,) or b.shape != (self.n,):
            raise ConfigError("controller.joint_limits", f"expected {self.n} lower and upper limits")
        if np.any(b <= a):
            raise ConfigError("controller.joint_limits", f"an empty kept range: {a.tolist()} … {b.tolist()}")
        self.limits = (a, b)

    def limit_gradient(self, q) -> np.ndarray:
        r""":math:`\nabla\phi(q)` of the joint-limit barrier :math:`\phi = -\sum_i \ln\frac{(q_i - a_i)(b_i - q_i)}{((b_i - a_i)/2)^2}`
        (zero at the middle of the kept range, infinite at its ends; free joints contribute nothing).
        Past an end the gradient is the one at 10⁻⁶ of the range inside it."""
        g = np.zeros(self.n)
        if self.limits is None:
            return g
        a, b = self.limits
        f = np.isfinite(a) & np.isfinite(b)
        eps = 1e-6 * (b[f] - a[f])
        lo = np.maximum(q[f] - a[f], eps)
        hi = np.maximum(b[f] - q[f], eps)
        g[f] = 1.0 / hi - 1.0 / lo
        return g

    @staticmethod
    def _inverse(W, where: str) -> np.ndarray:
        if not np.all(np.isfinite(W)):
            raise ConfigError("controller.null_space.inertia", f"{where} is not finite")
        Ws = 0.5 * (W + W.T)
        if not np.allclose(W, Ws, rtol=1e-9, atol=1e-12):
            raise ConfigError("controller.null_space.inertia", f"{where} is not symmetric")
        ev = np.linalg.eigvalsh(Ws)
        if ev[0] <= 1e-12 * max(1.0, ev[-1]):
            raise ConfigError("controller.null_space.inertia",
                              f"{where} is singular or not positive definite (smallest eigenvalue {ev[0]:.3g})")
        return np.linalg.inv(Ws)

    def check_inertia_at(self, q) -> None:
        """A one-line error if a ``q``-dependent inertia estimate is singular at ``q`` (e.g. the start)."""
        if self._inertia_fn is not None:
            self._inverse(np.asarray(self._inertia_fn(np.asarray(q, float)), float), f"the estimate D̂(q) at q = "
                          f"{np.round(np.asarray(q, float), 4).tolist()}")

    @property
    def constant_weight_inverse(self):
        """:math:`W^{-1}` when it is constant (``"kinematic"``, or ``"dynamic"`` with a constant estimate), else None."""
        return self._Winv

    def posture_torque(self, q, qd) -> np.ndarray:
        """:math:`\\tau_0 = -K_0(q - q_0) - B_0\\dot q - k_l\\nabla\\phi(q)` (the last with ``limit_gain``)."""
        tau0 = -self.stiffness * (q - self.posture) - self.damping * qd
        if self.limit_gain:
            tau0 = tau0 - self.limit_gain * self.limit_gradient(q)
        return tau0

    def project(self, q, J, tau0) -> np.ndarray:
        """:math:`N^T\\tau_0 = \\tau_0 - J^T (J W^{-1} J^T)^{-1} J W^{-1} \\tau_0`."""
        Winv = self._Winv if self._inertia_fn is None else np.linalg.inv(self._inertia_fn(q))
        y = Winv @ tau0
        A = J @ Winv @ J.T
        return tau0 - J.T @ np.linalg.solve(A, J @ y)

    def torque(self, q, qd, J) -> np.ndarray:
        """:math:`N^T\\tau_0` at ``(q, q̇)`` with the controller's Jacobian ``J``."""
        return self.project(q, J, self.posture_torque(q, qd))

    def describe(self) -> dict:
        return {"projector": self.projector,
                "inertia": "model" if self._inertia_fn is not None else (
                    None if self.projector == "kinematic" else np.linalg.inv(self._Winv).tolist()),
                "posture": self.posture.tolist(), "stiffness": self.stiffness.tolist(),
                "damping": self.damping.tolist(), "limit_gain": self.limit_gain}
