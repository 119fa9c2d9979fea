r"""The paper's planar two-link arm in lumped-parameter form (Section VI, eq. 6.1–6.2).

.. math::

   D(q) = \begin{bmatrix} m_1 + m_2 + 2 m_3\cos q_2 & m_2 + m_3\cos q_2 \\
                          m_2 + m_3\cos q_2 & m_2 \end{bmatrix},\quad
   C(q,\dot q) = \begin{bmatrix} -m_3\dot q_2\sin q_2 & -m_3(\dot q_1+\dot q_2)\sin q_2 \\
                                  m_3\dot q_1\sin q_2 & 0 \end{bmatrix},

   G(q) = \begin{bmatrix} m_4 g\cos q_1 + m_5 g\cos(q_1+q_2) \\ m_5 g\cos(q_1+q_2)\end{bmatrix},
   \qquad M = P + p_l L,\; L = [l_1^2,\ l_2^2,\ l_1 l_2,\ l_1,\ l_2]^T.

Parameters from the paper: :math:`P = [1.66, 0.42, 0.63, 3.75, 1.25]^T`, :math:`l_1 = l_2 = 1`
m, :math:`g = 9.8` m/s². :math:`q_1` is measured from the horizontal x axis, :math:`q_2`
relative to link 1; gravity acts along −y. The task is the tip position
:math:`x = (l_1\cos q_1 + l_2\cos(q_1+q_2),\; l_1\sin q_1 + l_2\sin(q_1+q_2))`, whose
Jacobian is eq. 6.2. The payload :math:`p_l` is a point mass at the tip: ``M = P + p_l L``
is exactly what a tip point mass adds to each lumped parameter. The given :math:`C`
is the Christoffel form of this :math:`D`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .._checks import finite_array
from ..errors import ShapeError
from .base import RobotModel

__all__ = ["Ge1997TwoLink", "PAPER_P", "check_lumped_parameters"]

PAPER_P = (1.66, 0.42, 0.63, 3.75, 1.25)


def check_lumped_parameters(P) -> str:
    """Why ``P`` gives no physical arm, or ``""``.

    ``D(q)`` is positive definite for every ``q`` iff ``p2 > 0`` and ``p1 p2 > p3²``: its
    lower-right entry is ``p2`` and ``det D = p1 p2 − p3² cos² q2 ≥ p1 p2 − p3²``. A tip payload
    keeps both true (it adds ``p_l l²`` terms whose own determinant is zero).
    """
    p1, p2, p3 = (float(v) for v in P[:3])
    if not p2 > 0:
        return f"P[1] = {p2:g} must be > 0: D(q) would not be positive definite"
    if not p1 * p2 > p3 * p3:
        return (f"P[0]·P[1] = {p1 * p2:g} must exceed P[2]² = {p3 * p3:g}: D(q) would not be positive definite"
                " (det D = p1 p2 − p3² cos² q2)")
    return ""


def lumped_mass_matrix(M, q) -> np.ndarray:
    """D(q) of the lumped two-link arm for the lumped parameters ``M`` = [m1 … m5] (eq. 6.1)."""
    m1, m2, m3 = M[0], M[1], M[2]
    c2 = np.cos(q[1])
    return np.array([[m1 + m2 + 2 * m3 * c2, m2 + m3 * c2], [m2 + m3 * c2, m2]])


def lumped_coriolis_matrix(M, q, qd) -> np.ndarray:
    """C(q, q̇) of the lumped two-link arm (Christoffel form: Ḋ − 2C skew-symmetric)."""
    m3 = M[2]
    s2 = np.sin(q[1])
    return np.array([[-m3 * qd[1] * s2, -m3 * (qd[0] + qd[1]) * s2], [m3 * qd[0] * s2, 0.0]])


def lumped_gravity(M, q, g) -> np.ndarray:
    """G(q) of the lumped two-link arm."""
    m4, m5 = M[3], M[4]
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return g * np.array([m4 * c1 + m5 * c12, m5 * c12])


@dataclass(frozen=True)
class Ge1997TwoLink(RobotModel):
    """The lumped two-link arm of Section VI. ``P`` in kg·m² (and kg·m for p4, p5)."""

    P: tuple = PAPER_P
    l1: float = 1.0
    l2: float = 1.0
    g: float = 9.8
    payload: float = 0.0
    n_joints: int = field(default=2, init=False)
    task_dim: int = field(default=2, init=False)

    def __post_init__(self):
        P = finite_array("P", self.P, (5,))
        problem = check_lumped_parameters(P)
        if problem:
            raise ShapeError(f"P: {problem}")
        object.__setattr__(self, "P", tuple(float(p) for p in P))
        for name in ("l1", "l2"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ShapeError(f"{name}: link length must be positive and finite")
        if not (np.isfinite(self.payload) and self.payload >= 0):
            raise ShapeError("payload: must be a non-negative finite mass")
        if not np.isfinite(self.g):
            raise ShapeError("g: must be finite")

    @property
    def M(self) -> np.ndarray:
        """Lumped parameters :math:`M = P + p_l L`."""
        L = np.array([self.l1**2, self.l2**2, self.l1 * self.l2, self.l1, self.l2])
        return np.asarray(self.P) + self.payload * L

    def mass_matrix(self, q):
        return lumped_mass_matrix(self.M, q)

    def coriolis_matrix(self, q, qd):
        return lumped_coriolis_matrix(self.M, q, qd)

    def gravity(self, q):
        return lumped_gravity(self.M, q, self.g)

    def potential_energy(self, q):
        _, _, _, m4, m5 = self.M
        return float(self.g * (m4 * np.sin(q[0]) + m5 * np.sin(q[0] + q[1])))

    def forward_kinematics(self, q):
        a, b = q[0], q[0] + q[1]
        return np.array([self.l1 * np.cos(a) + self.l2 * np.cos(b), self.l1 * np.sin(a) + self.l2 * np.sin(b)])

    def jacobian(self, q):
        a, b = q[0], q[0] + q[1]
        s1, c1, s12, c12 = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        return np.array(
            [[-self.l1 * s1 - self.l2 * s12, -self.l2 * s12], [self.l1 * c1 + self.l2 * c12, self.l2 * c12]]
        )

    def jacobian_dot(self, q, qd):
        a, b = q[0], q[0] + q[1]
        w1, w12 = qd[0], qd[0] + qd[1]
        s1, c1, s12, c12 = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        return np.array(
            [
                [-self.l1 * c1 * w1 - self.l2 * c12 * w12, -self.l2 * c12 * w12],
                [-self.l1 * s1 * w1 - self.l2 * s12 * w12, -self.l2 * s12 * w12],
            ]
        )

    def inverse_kinematics(self, x, elbow: str = "positive") -> np.ndarray:
        """Joint angles reaching tip position ``x``; ``elbow`` is the sign of :math:`q_2`."""
        x = finite_array("x", x, (2,))
        r2 = float(x @ x)
        c2 = (r2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if not -1.0 <= c2 <= 1.0:
            raise ShapeError(f"x: position {x.tolist()} is outside the reachable workspace")
        if elbow not in ("positive", "negative"):
            raise ShapeError(f"elbow: expected 'positive' or 'negative', got {elbow!r}")
        q2 = np.arccos(c2) * (1 if elbow == "positive" else -1)
        q1 = np.arctan2(x[1], x[0]) - np.arctan2(self.l2 * np.sin(q2), self.l1 + self.l2 * np.cos(q2))
        return np.array([q1, q2])

    def chain_parameters(self) -> dict:
        """This arm as a planar chain (see :mod:`adaptarm.robots.planar`):
        :math:`M_c = [[m_1, m_3], [m_3, m_2]]`, :math:`I_c = 0`, :math:`w = [m_4, m_5]` reproduce
        eq. 6.1 exactly. Used by the compiled path."""
        m1, m2, m3, m4, m5 = self.M
        return {
            "Mc": np.array([[m1, m3], [m3, m2]]), "Ic": np.zeros((2, 2)), "w": np.array([m4, m5]),
            "lengths": np.array([self.l1, self.l2]), "g": float(self.g), "pose": False,
        }

    def with_payload(self, mass):
        return replace(self, payload=float(mass))

    def with_lengths(self, l1: float, l2: float) -> "Ge1997TwoLink":
        return replace(self, l1=float(l1), l2=float(l2))

    def describe(self):
        return {**super().describe(), "P": list(self.P), "l1": self.l1, "l2": self.l2, "g": self.g, "payload": self.payload}
