r"""Slotine–Li adaptive control in task space for the paper's 2-link arm (parameters linear).

Slotine & Li, "On the adaptive control of robot manipulators", *Int. J. Robotics Research* 6(3),
1987; task-space form as in Slotine & Li, *Applied Nonlinear Control* (1991), §9.3. With the
reference joint velocity :math:`\dot q_r = J^{-1}\dot x_r`, :math:`\ddot q_r = J^{-1}(\ddot x_r - \dot J\dot q_r)`
and :math:`s = \dot q - \dot q_r = -J^{-1}r`:

.. math::

   \tau = Y(q,\dot q,\dot q_r,\ddot q_r)\hat M + J^T K r,\qquad \dot{\hat M} = -\Gamma Y^T s,

where :math:`D\ddot q_r + C\dot q_r + G = Y\,M` is linear in the lumped parameters
:math:`M = [m_1 \dots m_5]` of Section VI (so the true structure is known; only the values are
learned). The regressor rows are

.. math::

   Y_1 = [\ddot q_{r1},\ \ddot q_{r1}+\ddot q_{r2},\ c_2(2\ddot q_{r1}+\ddot q_{r2}) - s_2(\dot q_2\dot q_{r1} + (\dot q_1+\dot q_2)\dot q_{r2}),\ g c_1,\ g c_{12}],

   Y_2 = [0,\ \ddot q_{r1}+\ddot q_{r2},\ c_2\ddot q_{r1} + s_2\dot q_1\dot q_{r1},\ 0,\ g c_{12}].

Needs :math:`J^{-1}`. The state is :math:`\hat M` (zero by default, like the paper's :math:`\hat P = 0`).
What it learned, in the task space (reported as the paper's controller reports its networks', so the
learned-model errors compare): :math:`\hat D_x = J^{-T}D(q;\hat M)J^{-1}`,
:math:`\hat C_x = J^{-T}(C(q,\dot q;\hat M) - D(q;\hat M)J^{-1}\dot J)J^{-1}`, :math:`\hat G_x = J^{-T}G(q;\hat M)`
(eq. 4.3–4.5 with the estimated parameters).
"""

from __future__ import annotations

import numpy as np

from .._checks import finite_array, gain_matrix
from ..errors import ConfigError, SingularityError
from ..protocols import ControlOutput
from ..robots.two_link import lumped_coriolis_matrix, lumped_gravity, lumped_mass_matrix
from ..taskspace import DEFAULT_MAX_COND
from .common import gains, tracking_signals
from .kinds import controller_kind

__all__ = ["SlotineLi2Link", "regressor_2link"]


def regressor_2link(q, qd, qr_d, qr_dd, g):
    """:math:`Y` with :math:`D\\ddot q_r + C\\dot q_r + G = Y M` for the lumped 2-link arm (eq. 6.1)."""
    c1, c2, s2, c12 = np.cos(q[0]), np.cos(q[1]), np.sin(q[1]), np.cos(q[0] + q[1])
    a1, a2 = qr_dd
    v1, v2 = qr_d
    return np.array([
        [a1, a1 + a2, c2 * (2 * a1 + a2) - s2 * (qd[1] * v1 + (qd[0] + qd[1]) * v2), g * c1, g * c12],
        [0.0, a1 + a2, c2 * a1 + s2 * qd[0] * v1, 0.0, g * c12],
    ])


class SlotineLi2Link:
    """Slotine–Li adaptive controller on the lumped 2-link model (``kinematics`` gives l1, l2, g)."""

    def __init__(self, kinematics, *, K=10.0, Lambda=5.0, Gamma=1.0, initial_params=None):
        if not hasattr(kinematics, "M") or kinematics.n_joints != 2:
            raise ConfigError("controller.type", "slotine_li needs the paper's 2-link model (its regressor is known)")
        self.kinematics = kinematics
        self.n = self.m = 2
        self.K, self.Lambda = gains(K, Lambda, 2)
        self.Gamma = gain_matrix("controller.Gamma", Gamma, 5, field=True)
        self.g = float(kinematics.g)
        self.n_weights = 5
        self._p0 = np.zeros(5) if initial_params is None else finite_array("controller.initial_params", initial_params, (5,))

    def init_state(self):
        return self._p0.copy()

    def evaluate(self, t, q, qd, ref, s) -> ControlOutput:
        x, J, xdot, e, xr_dot, r, xr_ddot = tracking_signals(self.kinematics, self.Lambda, q, qd, ref)
        cond = np.linalg.cond(J)
        if not np.isfinite(cond) or cond > DEFAULT_MAX_COND:
            raise SingularityError(f"Slotine–Li in task space needs J⁻¹, but J is singular (condition {cond:.3g})")
        qr_d = np.linalg.solve(J, xr_dot)
        qr_dd = np.linalg.solve(J, xr_ddot - self.kinematics.jacobian_dot(q, qd) @ qr_d)
        Y = regressor_2link(q, qd, qr_d, qr_dd, self.g)
        tau = Y @ s + J.T @ (self.K @ r)
        sv = qd - qr_d
        dM = -self.Gamma @ (Y.T @ sv)
        Fx = np.linalg.solve(J.T, tau)
        Jinv = np.linalg.inv(J)
        D = lumped_mass_matrix(s, q)
        Dx = Jinv.T @ D @ Jinv
        Cx = Jinv.T @ (lumped_coriolis_matrix(s, q, qd) - D @ Jinv @ self.kinematics.jacobian_dot(q, qd)) @ Jinv
        Gx = Jinv.T @ lumped_gravity(s, q, self.g)
        return ControlOutput(tau, Fx, dM, x, xdot, e, r, xr_dot, xr_ddot, 0.5 * (Dx + Dx.T), Cx, Gx)

    def describe(self):
        return {"type": "slotine_li", "K": self.K.tolist(), "Lambda": self.Lambda.tolist(), "Gamma": self.Gamma.tolist()}


@controller_kind("slotine_li", square_only="slotine_li has the 2-link arm's regressor only")
def build_slotine_li(c, ctx):
    return SlotineLi2Link(ctx.kinematics, K=c.K, Lambda=c.Lambda, Gamma=c.Gamma, initial_params=c.initial_params)
