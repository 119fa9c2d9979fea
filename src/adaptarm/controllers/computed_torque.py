r"""Task-space computed-torque control with a model of the arm — the paper's point of contrast.

The commanded task acceleration :math:`a = \ddot x_d + K_d\dot e + K_p e` is mapped to joints
through the inverse Jacobian and the model's dynamics (Khatib, *IEEE J. Robotics and
Automation* 3(1), 1987; Craig, *Introduction to Robotics*, §10):

.. math:: \ddot q_c = J^{-1}(a - \dot J\dot q),\qquad \tau = \hat D\ddot q_c + \hat C\dot q + \hat G.

With an exact model the error obeys :math:`\ddot e + K_d\dot e + K_p e = 0`. The model here is
what the scenario gives the controller — by default the arm without its payload, so an unknown
payload is a model error, exactly the situation the paper's adaptive controller addresses. Needs
:math:`J^{-1}`: near a singularity it fails (status ``failed``) rather than commanding garbage.
"""

from __future__ import annotations

import numpy as np

from .._checks import gain_matrix
from ..errors import SingularityError
from ..taskspace import DEFAULT_MAX_COND
from .common import nan_matrix, square_task
from .ge1997 import ControlOutput

__all__ = ["ComputedTorque"]


class ComputedTorque:
    """Computed torque in task space with model ``model`` (a robot model with D, C, G)."""

    def __init__(self, model, *, Kp=100.0, Kd=20.0):
        self.kinematics = model
        self.model = model
        self.n, self.m = square_task(model)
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
        qdd_c = np.linalg.solve(J, a - md.jacobian_dot(q, qd) @ qd)
        tau = md.mass_matrix(q) @ qdd_c + md.coriolis_matrix(q, qd) @ qd + md.gravity(q)
        Fx = np.linalg.solve(J.T, tau)
        nan = nan_matrix(self.m)
        return ControlOutput(tau, Fx, np.zeros(0), x, xdot, e, edot + e, v_d, a_d, nan, nan.copy(), np.full(self.m, np.nan))

    def describe(self):
        return {"type": "computed_torque", "Kp": self.Kp.tolist(), "Kd": self.Kd.tolist()}
