r"""Task-space computed-torque control with a model of the arm — the paper's point of contrast.

The commanded task acceleration :math:`a = \ddot x_d + K_d\dot e + K_p e` is mapped to joints
through the inverse Jacobian and the model's dynamics (Khatib, *IEEE J. Robotics and
Automation* 3(1), 1987; Craig, *Introduction to Robotics*, §10):

.. math:: \ddot q_c = J^{-1}(a - \dot J\dot q),\qquad \tau = \hat D\ddot q_c + \hat C\dot q + \hat G.

On a redundant arm (n > m) it is Khatib's operational-space law with the model's inertia:
:math:`\hat\Lambda = (J\hat D^{-1}J^T)^{-1}`, :math:`\bar J = \hat D^{-1}J^T\hat\Lambda` and

.. math:: \tau = J^T\hat\Lambda(a - \dot J\dot q) + \hat C\dot q + \hat G + (I - J^T\bar J^T)\tau_0,

with the posture torque :math:`\tau_0` of ``null_space`` (the model's inertia is the projector's).

With an exact model the error obeys :math:`\ddot e + K_d\dot e + K_p e = 0`. The model here is
what the scenario gives the controller — by default the arm without its payload, so an unknown
payload is a model error, exactly the situation the paper's adaptive controller addresses. Needs
:math:`J^{-1}`: near a singularity it fails (status ``failed``) rather than commanding garbage.
"""

from __future__ import annotations

import numpy as np

from .._checks import gain_matrix
from ..errors import SingularityError
from ..protocols import ControlOutput
from ..taskspace import DEFAULT_MAX_COND
from .common import check_null_space, nan_matrix, task_shape
from .kinds import controller_kind

__all__ = ["ComputedTorque"]


class ComputedTorque:
    """Computed torque in task space with model ``model`` (a robot model with D, C, G)."""

    def __init__(self, model, *, Kp=100.0, Kd=20.0, null_space=None):
        self.kinematics = model
        self.model = model
        self.n, self.m = task_shape(model)
        self.null_space = check_null_space(null_space, self.n, self.m)
        self.Kp = gain_matrix("controller.Kp", Kp, self.m, field=True)
        self.Kd = gain_matrix("controller.Kd", Kd, self.m, field=True)
        self.n_weights = 0

    def init_state(self):
        return np.zeros(0)

    def evaluate(self, t, q, qd, ref, s) -> ControlOutput:
        x_d, v_d, a_d = ref
        md = self.model
        x, J = md.forward_kinematics(q), md.jacobian(q)
        xdot = J @ qd
        e, edot = x_d - x, v_d - xdot
        a = a_d + self.Kd @ edot + self.Kp @ e
        cond = np.linalg.cond(J)
        if not np.isfinite(cond) or cond > DEFAULT_MAX_COND:
            raise SingularityError(f"computed torque needs J⁻¹, but J is singular (condition number {cond:.3g})")
        D, h = md.mass_matrix(q), md.coriolis_matrix(q, qd) @ qd + md.gravity(q)
        if self.m == self.n:
            qdd_c = np.linalg.solve(J, a - md.jacobian_dot(q, qd) @ qd)
            tau = D @ qdd_c + h
            Fx = np.linalg.solve(J.T, tau)
        else:
            DiJT = np.linalg.solve(D, J.T)
            Lam = np.linalg.inv(J @ DiJT)
            Jbar = DiJT @ Lam
            Fx = Lam @ (a - md.jacobian_dot(q, qd) @ qd) + Jbar.T @ h
            tau = J.T @ Lam @ (a - md.jacobian_dot(q, qd) @ qd) + h
            if self.null_space is not None:
                t0 = self.null_space.posture_torque(q, qd)
                tau = tau + t0 - J.T @ (Jbar.T @ t0)
        nan = nan_matrix(self.m)
        return ControlOutput(tau, Fx, np.zeros(0), x, xdot, e, edot + e, v_d, a_d, nan, nan.copy(), np.full(self.m, np.nan))

    def describe(self):
        return {"type": "computed_torque", "Kp": self.Kp.tolist(), "Kd": self.Kd.tolist()}


@controller_kind("computed_torque")
def build_computed_torque(c, ctx):
    """Computed torque on the robot model with ``model_payload`` (its kinematics the controller's own
    when ``controller.kinematics_lengths`` changes them)."""
    model = (ctx.kinematics if ctx.own_lengths else ctx.plant).with_payload(c.model_payload)
    return ComputedTorque(model, Kp=c.Kp, Kd=c.Kd, null_space=ctx.null_space)
