r"""A Cartesian point mass: the plant on which the paper's networks can be exact.

Joint coordinates are Cartesian positions, so :math:`x = q`, :math:`J = I`,
:math:`\dot J = 0`, and :math:`D = mI`, :math:`C = 0`, :math:`G(q) = f(q)` for a given
force field :math:`f` (zero by default). Its task-space dynamics are therefore
:math:`D_x = mI` (represented exactly by a bias node), :math:`C_x = 0` and
:math:`G_x = f`, which an RBF expansion represents exactly when :math:`f` is one —
the setting in which Theorem 5.1's identity :math:`V(t) + \int_0^t r^TKr = V(0)` holds
with equality (no modelling error, :math:`k_s = 0`).

``potential`` may be given for energy checks; for a non-conservative field it is
not defined and :meth:`potential_energy` raises.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ..errors import ShapeError
from .base import RobotModel

__all__ = ["CartesianPointMass"]


@dataclass(frozen=True, eq=False)
class CartesianPointMass(RobotModel):
    """Point mass ``mass`` (+ ``payload``) moving freely in ``dim`` Cartesian directions."""

    mass: float = 1.0
    dim: int = 2
    force_field: Callable[[np.ndarray], np.ndarray] | None = None
    potential: Callable[[np.ndarray], float] | None = None
    payload: float = 0.0
    n_joints: int = field(init=False)
    task_dim: int = field(init=False)

    def __post_init__(self):
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ShapeError("mass: must be positive and finite")
        if int(self.dim) < 1:
            raise ShapeError("dim: must be at least 1")
        object.__setattr__(self, "n_joints", int(self.dim))
        object.__setattr__(self, "task_dim", int(self.dim))

    def mass_matrix(self, q):
        return (self.mass + self.payload) * np.eye(self.dim)

    def coriolis_matrix(self, q, qd):
        return np.zeros((self.dim, self.dim))

    def gravity(self, q):
        if self.force_field is None:
            return np.zeros(self.dim)
        return np.asarray(self.force_field(q), dtype=float)

    def potential_energy(self, q):
        if self.force_field is None:
            return 0.0
        if self.potential is None:
            raise ShapeError("potential_energy: this force field has no potential given")
        return float(self.potential(q))

    def forward_kinematics(self, q):
        return np.array(q, dtype=float)

    def jacobian(self, q):
        return np.eye(self.dim)

    def jacobian_dot(self, q, qd):
        return np.zeros((self.dim, self.dim))

    def with_payload(self, mass):
        return replace(self, payload=float(mass))

    def describe(self):
        return {**super().describe(), "mass": self.mass, "payload": self.payload}
