r"""The interface every robot model implements (paper eq. 4.1).

A model is an immutable description of an arm: joint-space dynamics

.. math:: D(q)\ddot q + C(q,\dot q)\dot q + G(q) = \tau          \qquad (4.1)

with :math:`C` in Christoffel form (so :math:`\dot D - 2C` is skew-symmetric),
forward kinematics :math:`x(q)` of its task, the Jacobian :math:`J = \partial x/\partial q`
and :math:`\dot J(q, \dot q)`. A payload is a model parameter: ``with_payload`` returns
a new model, which is how the simulator changes the plant at an event time.

Models never hold a mutable joint state.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ["RobotModel", "TASK_ROWS"]

#: task rows of each ``robot.task`` of a spatial arm (URDF or MJCF): planar (x, y), position (x, y, z),
#: pose (position and rotation vector)
TASK_ROWS = {"planar": 2, "position": 3, "pose": 6}


class RobotModel(abc.ABC):
    """Abstract robot model: ``n_joints`` joints, a task of dimension ``task_dim``."""

    n_joints: int
    task_dim: int
    payload: float

    @property
    def position_dims(self) -> int:
        """How many leading task coordinates are positions (metres); the rest are orientations."""
        return self.task_dim

    # ---- dynamics (eq. 4.1)
    @abc.abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """:math:`D(q)`, symmetric positive definite, ``n × n``."""

    @abc.abstractmethod
    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:math:`C(q, \\dot q)` from the Christoffel symbols of :math:`D`."""

    @abc.abstractmethod
    def gravity(self, q: np.ndarray) -> np.ndarray:
        """:math:`G(q) = \\partial U / \\partial q`."""

    @abc.abstractmethod
    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential :math:`U(q)` (its gradient is :meth:`gravity`)."""

    # ---- kinematics of the task
    @abc.abstractmethod
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Task coordinates :math:`x(q)`."""

    @abc.abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """:math:`J(q) = \\partial x / \\partial q`, ``task_dim × n``."""

    @abc.abstractmethod
    def jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:math:`\\dot J(q, \\dot q)`."""

    # ---- payload
    @abc.abstractmethod
    def with_payload(self, mass: float) -> "RobotModel":
        """The same arm carrying a payload of ``mass`` kg at its end effector."""

    # ---- derived quantities, shared by all models
    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """:math:`\\ddot q = D^{-1}(\\tau - C\\dot q - G)` (eq. 4.1 solved for the acceleration)."""
        rhs = tau - self.coriolis_matrix(q, qd) @ qd - self.gravity(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def total_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        return self.kinetic_energy(q, qd) + self.potential_energy(q)

    def describe(self) -> dict:
        """A JSON-able description of the model's parameters."""
        return {"model": type(self).__name__, "n_joints": self.n_joints, "task_dim": self.task_dim}
