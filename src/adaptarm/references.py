r"""Task-space reference trajectories :math:`x_d(t)` with their first two derivatives.

The controller (eq. 5.1–5.4) needs :math:`x_d`, :math:`\dot x_d` and :math:`\ddot x_d`;
every reference here gives all three analytically through ``evaluate(t)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import finite_array
from .errors import ShapeError

__all__ = ["Reference", "Circle", "Setpoint", "Ge1997Circle"]


class Reference:
    """Base class: ``evaluate(t) -> (x_d, ẋ_d, ẍ_d)``, each of length :attr:`dim`."""

    dim: int

    def evaluate(self, t: float):  # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> dict:
        return {"type": type(self).__name__}


@dataclass(frozen=True, eq=False)
class Circle(Reference):
    r"""A circle in the plane of task axes ``axes`` (default the first two):

    :math:`x_{d,a_0} = c_{a_0} + \rho\cos(\omega t + \varphi)`,
    :math:`x_{d,a_1} = c_{a_1} + \rho\sin(\omega t + \varphi)`; other axes stay at ``center``.
    The paper's reference (Section VI) is ``Circle([1, 1], 0.2, π)``.
    """

    center: tuple
    radius: float
    omega: float
    phase: float = 0.0
    axes: tuple = (0, 1)

    def __post_init__(self):
        c = finite_array("center", self.center, (None,))
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        for name in ("radius", "omega", "phase"):
            if not np.isfinite(getattr(self, name)):
                raise ShapeError(f"{name}: must be finite")
        if self.radius < 0:
            raise ShapeError("radius: must be non-negative")
        a0, a1 = self.axes
        if not (0 <= a0 < c.size and 0 <= a1 < c.size and a0 != a1):
            raise ShapeError(f"axes: need two distinct axes below {c.size}, got {self.axes}")
        object.__setattr__(self, "_c", c)

    @property
    def dim(self) -> int:
        return len(self.center)

    def evaluate(self, t):
        a0, a1 = self.axes
        th = self.omega * t + self.phase
        c, s = np.cos(th), np.sin(th)
        x = self._c.copy()
        xd = np.zeros(self.dim)
        xdd = np.zeros(self.dim)
        rho, w = self.radius, self.omega
        x[a0] += rho * c
        x[a1] += rho * s
        xd[a0], xd[a1] = -rho * w * s, rho * w * c
        xdd[a0], xdd[a1] = -rho * w * w * c, -rho * w * w * s
        return x, xd, xdd

    def describe(self):
        return {"type": "circle", "center": list(self.center), "radius": self.radius, "omega": self.omega,
                "phase": self.phase, "axes": list(self.axes)}


@dataclass(frozen=True, eq=False)
class Setpoint(Reference):
    """A constant target ``x_d``; its derivatives are zero."""

    target: tuple

    def __post_init__(self):
        x = finite_array("target", self.target, (None,))
        object.__setattr__(self, "target", tuple(float(v) for v in x))
        object.__setattr__(self, "_x", x)

    @property
    def dim(self) -> int:
        return len(self.target)

    def evaluate(self, t):
        return self._x.copy(), np.zeros(self.dim), np.zeros(self.dim)

    def describe(self):
        return {"type": "setpoint", "target": list(self.target)}


def Ge1997Circle() -> Circle:
    """The paper's reference: radius 0.2 m about (1, 1) m, ω = π rad/s (Section VI)."""
    return Circle(center=(1.0, 1.0), radius=0.2, omega=np.pi)
