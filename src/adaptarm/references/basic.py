r"""The paper's kinds of reference: a circle, a set-point, and straight segments (refused by the controllers).

Each is registered by its config tag (``reference.type``) with its builder beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import finite_array
from ..errors import ConfigError, ShapeError
from .base import Reference, ReferenceContext, anchor, compiled_reference, reference_kind

__all__ = ["Circle", "Setpoint", "Polyline", "Ge1997Circle"]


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

    def compiled_form(self):
        """The centre and ``[ρ, ω, φ, a₀, a₁]`` of the compiled reference's circle part."""
        return compiled_reference(self.dim, center=self.center,
                                  circle=[self.radius, self.omega, self.phase, self.axes[0], self.axes[1]])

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

    def compiled_form(self):
        """The constant part alone (a circle of radius zero)."""
        return compiled_reference(self.dim, center=self.target,
                                  circle=[0.0, 0.0, 0.0, 0.0, 1.0 if self.dim > 1 else 0.0])

    def describe(self):
        return {"type": "setpoint", "target": list(self.target)}


@dataclass(frozen=True, eq=False)
class Polyline(Reference):
    """Straight segments through ``points`` at ``times`` (held after the last). Continuous but not
    differentiable at its corners (``smoothness = 0``): ẍ_d does not exist there."""

    times: tuple
    points: tuple
    smoothness: int = 0

    def __post_init__(self):
        t = finite_array("times", self.times, (None,))
        p = finite_array("points", self.points, (t.size, None))
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise ShapeError("times: need at least two strictly increasing times")
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_p", p)

    @property
    def dim(self) -> int:
        return self._p.shape[1]

    def evaluate(self, t):
        i = int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self._t.size - 2))
        if t >= self._t[-1]:
            return self._p[-1].copy(), np.zeros(self.dim), np.zeros(self.dim)
        u = (t - self._t[i]) / (self._t[i + 1] - self._t[i])
        v = (self._p[i + 1] - self._p[i]) / (self._t[i + 1] - self._t[i])
        return self._p[i] + u * (self._p[i + 1] - self._p[i]), v, np.zeros(self.dim)

    def waypoints(self):
        return self._t.copy(), self._p.copy()

    def describe(self):
        return {"type": "polyline", "times": self._t.tolist(), "points": self._p.tolist()}


def Ge1997Circle() -> Circle:
    """The paper's reference: radius 0.2 m about (1, 1) m, ω = π rad/s (Section VI)."""
    return Circle(center=(1.0, 1.0), radius=0.2, omega=np.pi)


@reference_kind("circle")
def build_circle(r, ctx: ReferenceContext) -> Circle:
    m = ctx.task_dim
    center = anchor(r.center, r.offset, ctx.x0, m, "center")
    if not all(0 <= a < m for a in r.axes) or r.axes[0] == r.axes[1]:
        raise ConfigError("reference.axes", f"need two distinct task axes below {m}")
    return Circle(center=center, radius=r.radius, omega=r.omega, phase=r.phase, axes=tuple(r.axes))


@reference_kind("setpoint")
def build_setpoint(r, ctx: ReferenceContext) -> Setpoint:
    return Setpoint(anchor(r.target, r.offset, ctx.x0, ctx.task_dim, "target"))


@reference_kind("polyline")
def build_polyline(r, ctx: ReferenceContext) -> Polyline:
    m = ctx.task_dim
    if any(len(p) != m for p in r.points):
        raise ConfigError("reference.points", f"every waypoint needs {m} coordinates")
    try:
        return Polyline(tuple(r.times), tuple(tuple(p) for p in r.points))
    except ShapeError as exc:
        raise ConfigError("reference", str(exc)) from None
