r"""Task-space dynamics of a robot model (paper eq. 4.2–4.6), for analysis and plots.

.. math::

   D_x = J^{-T} D J^{-1}                          \qquad (4.3)\\
   C_x = J^{-T}(C - D J^{-1}\dot J) J^{-1}         \qquad (4.4)\\
   G_x = J^{-T} G                                  \qquad (4.5)\\
   F_x = J^{-T}\tau                                \qquad (4.6)

so that :math:`D_x\ddot x + C_x\dot x + G_x = F_x` (4.2). The controller itself never uses them.

A redundant arm (n joints, an m-D task, n > m) has no :math:`J^{-1}`; its task-space quantities are
those of Khatib's operational-space formulation (*IEEE J. Robotics and Automation* 3(1), 1987), with
the dynamically consistent inverse :math:`\bar J = D^{-1}J^T\Lambda` in place of :math:`J^{-1}`:

.. math::

   D_x = \Lambda = (J D^{-1} J^T)^{-1} = \bar J^T D \bar J, \qquad
   C_x = \bar J^T(C - D\bar J\dot J)\bar J, \qquad
   G_x = \bar J^T G, \qquad F_x = \bar J^T\tau,

equal to (4.3)–(4.6) when J is square (:math:`\bar J = J^{-1}`). Then
:math:`D_x\ddot x + C_x\dot x + G_x = F_x` holds up to the coupling with the null-space velocity
:math:`(I - \bar J J)\dot q`, and :math:`\dot D_x - 2C_x` is skew-symmetric (it is the task block of
the skew matrix of the full dynamics in the coordinates :math:`[\dot x; \text{null-space velocity}]`,
whose inertia is block diagonal; docs/controllers.md). Near a singularity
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


def _check_shape(model: RobotModel, J: np.ndarray):
    if J.shape[0] > J.shape[1]:
        raise SingularityError(
            f"task-space dynamics need at least as many joints as task rows; this task is {J.shape[0]}-D on"
            f" {J.shape[1]} joints"
        )


def _inverse(J, D):
    r""":math:`J^{-1}` for a square J, else the dynamically consistent :math:`\bar J = D^{-1}J^T\Lambda`."""
    if J.shape[0] == J.shape[1]:
        return np.linalg.inv(J)
    DiJT = np.linalg.solve(D, J.T)
    return DiJT @ np.linalg.inv(J @ DiJT)


def task_space_dynamics(
    model: RobotModel, q, qd, *, max_cond: float = DEFAULT_MAX_COND, on_singular: str = "raise"
) -> TaskSpaceDynamics:
    """:math:`D_x, C_x, G_x` (eq. 4.3–4.5) at ``(q, q̇)``."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    J = model.jacobian(q)
    _check_shape(model, J)
    cond = float(np.linalg.cond(J))
    if not np.isfinite(cond) or cond > max_cond:
        if on_singular == "nan":
            m = J.shape[0]
            nan = np.full((m, m), np.nan)
            return TaskSpaceDynamics(nan, nan.copy(), np.full(m, np.nan), cond, True)
        raise SingularityError(f"Jacobian is singular at q={np.round(q, 6).tolist()} (condition number {cond:.3g})")
    D = model.mass_matrix(q)
    C = model.coriolis_matrix(q, qd)
    G = model.gravity(q)
    Jd = model.jacobian_dot(q, qd)
    Jinv = _inverse(J, D)  # J⁻¹, or J̄ for a redundant arm
    JinvT = Jinv.T
    Dx = JinvT @ D @ Jinv
    Dx = 0.5 * (Dx + Dx.T)  # symmetric by (4.3); remove round-off asymmetry
    Cx = JinvT @ (C - D @ Jinv @ Jd) @ Jinv
    Gx = JinvT @ G
    return TaskSpaceDynamics(Dx, Cx, Gx, cond, False)


def task_force(model: RobotModel, q, tau, *, max_cond: float = DEFAULT_MAX_COND) -> np.ndarray:
    """:math:`F_x = J^{-T}\\tau` (eq. 4.6); :math:`\\bar J^T\\tau` on a redundant arm."""
    q = np.asarray(q, dtype=float)
    J = model.jacobian(q)
    _check_shape(model, J)
    cond = float(np.linalg.cond(J))
    if not np.isfinite(cond) or cond > max_cond:
        raise SingularityError(f"Jacobian is singular (condition number {cond:.3g})")
    if J.shape[0] == J.shape[1]:
        return np.linalg.solve(J.T, np.asarray(tau, dtype=float))
    return _inverse(J, model.mass_matrix(q)).T @ np.asarray(tau, dtype=float)
