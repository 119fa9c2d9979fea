r"""Task-space PD control: the paper's Case 1 as a controller of its own.

:math:`F_x = K r = K(\dot e + \Lambda e)`, :math:`\tau = J^T F_x` — eq. (5.4) with every network
weight zero (Ge, Hang & Woon 1997, Section VI-A). No gravity compensation; no state. A redundant
arm adds the null-space posture term :math:`N^T\tau_0` (:mod:`adaptarm.controllers.null_space`).
"""

from __future__ import annotations

import numpy as np

from ..protocols import ControlOutput
from .common import check_null_space, gains, nan_matrix, null_torque, task_shape, tracking_signals
from .kinds import controller_kind

__all__ = ["TaskSpacePD"]


class TaskSpacePD:
    """:math:`\\tau = J^T K r` (Ge, Hang & Woon 1997, Section VI, Case 1)."""

    def __init__(self, kinematics, *, K=10.0, Lambda=5.0, null_space=None):
        self.kinematics = kinematics
        self.n, self.m = task_shape(kinematics)
        self.null_space = check_null_space(null_space, self.n, self.m)
        self.K, self.Lambda = gains(K, Lambda, self.m)
        self.n_weights = 0

    def init_state(self):
        return np.zeros(0)

    def evaluate(self, t, q, qd, ref, s) -> ControlOutput:
        x, J, xdot, e, xr_dot, r, xr_ddot = tracking_signals(self.kinematics, self.Lambda, q, qd, ref)
        Fx = self.K @ r
        nan = nan_matrix(self.m)
        return ControlOutput(J.T @ Fx + null_torque(self.null_space, q, qd, J), Fx, np.zeros(0), x, xdot, e, r, xr_dot, xr_ddot, nan, nan.copy(),
                             np.full(self.m, np.nan))

    def describe(self):
        return {"type": "pd", "K": self.K.tolist(), "Lambda": self.Lambda.tolist(),
                "null_space": None if self.null_space is None else self.null_space.describe()}


@controller_kind("pd")
def build_pd(c, ctx):
    return TaskSpacePD(ctx.kinematics, K=c.K, Lambda=c.Lambda, null_space=ctx.null_space)
