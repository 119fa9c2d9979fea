r"""Task-space dynamics of a robot model (paper eq. 4.2–4.6), for analysis and plots.

.. math::

   D_x = J^{-T} D J^{-1}                          \qquad (4.3)\\
   C_x = J^{-T}(C - D J^{-1}\dot J) J^{-1}         \qquad (4.4)\\
   G_x = J^{-T} G                                  \qquad (4.5)\\
   F_x = J^{-T}\tau                                \qquad (4.6)

so that :math:`D_x\ddot x + C_x\dot x + G_x = F_x` (4.2). These need a square,
non-singular Jacobian; the controller itself never uses them. Near a singularity
(condition number of :math:`J` above ``max_cond``) the functions here raise
:class:`~adaptarm.errors.SingularityError`, or, in :func:`task_space_dynamics` with
``on_singular="nan"``, return NaN-filled matrices flagged ``singular=True``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SingularityError
from .robots.base import RobotModel

__all__ = ["TaskSpaceDynamics", "task_space_dynamics", "task_force", "DEFAULT_MAX_COND"]

DEFAULT_MAX_COND = 1e8


@dataclass(frozen=True)
class TaskSpaceDynamics:
    """:math:`D_x, C_x, G_x` at one state, the Jacobian's condition number and a singular flag."""

    Dx: np.ndarray
    Cx: np.ndarray
    Gx: np.ndarray
    cond: float
    singular: bool


def _check_square(model: RobotModel, J: np.ndarray):
    if J.shape[0] != J.shape[1]:
        raise SingularityError(
            f"task-space dynamics need a square Jacobian; this task is {J.shape[0]}-D on {J.shape[1]} joints"
        )


def task_space_dynamics(
    model: RobotModel, q, qd, *, max_cond: float = DEFAULT_MAX_COND, on_singular: str = "raise"
) -> TaskSpaceDynamics:
    """:math:`D_x, C_x, G_x` (eq. 4.3–4.5) at ``(q, q̇)``."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    J = model.jacobian(q)
    _check_square(model, J)
    cond = float(np.linalg.cond(J))
    if not np.isfinite(cond) or cond > max_cond:
        if on_singular == "nan":
            n = J.shape[0]
            nan = np.full((n, n), np.nan)
            return TaskSpaceDynamics(nan, nan.copy(), np.full(n, np.nan), cond, True)
        raise SingularityError(f"Jacobian is singular at q={np.round(q, 6).tolist()} (condition number {cond:.3g})")
    D = model.mass_matrix(q)
    C = model.coriolis_matrix(q, qd)
    G = model.gravity(q)
    Jd = model.jacobian_dot(q, qd)
    Jinv = np.linalg.inv(J)
    JinvT = Jinv.T
    Dx = JinvT @ D @ Jinv
    Dx = 0.5 * (Dx + Dx.T)  # symmetric by (4.3); remove round-off asymmetry
    Cx = JinvT @ (C - D @ Jinv @ Jd) @ Jinv
    Gx = JinvT @ G
    return TaskSpaceDynamics(Dx, Cx, Gx, cond, False)


def task_force(model: RobotModel, q, tau, *, max_cond: float = DEFAULT_MAX_COND) -> np.ndarray:
    """:math:`F_x = J^{-T}\\tau` (eq. 4.6)."""
    J = model.jacobian(np.asarray(q, dtype=float))
    _check_square(model, J)
    cond = float(np.linalg.cond(J))
    if not np.isfinite(cond) or cond > max_cond:
        raise SingularityError(f"Jacobian is singular (condition number {cond:.3g})")
    return np.linalg.solve(J.T, np.asarray(tau, dtype=float))
