r"""Piecewise-polynomial references: the one compiled form of splines and recorded trajectories.

:class:`PiecewisePolynomial` holds breakpoints :math:`t_0 < … < t_K` and, per interval, the
power-basis coefficients of every task coordinate in the local time :math:`s = t - t_i` (scipy's
``PPoly`` layout, highest degree first). The numpy :meth:`~PiecewisePolynomial.evaluate` and the
kernel's ``pp_eval`` apply the same Horner rule to the same table. Outside :math:`[t_0, t_K]` the
path is held at its end value with zero derivatives, or wrapped when periodic.

**Orientation.** A pose task's coordinates are :math:`[p;\ \phi]` with :math:`\phi = \log(R_0^T R)` the
rotation vector relative to the orientation reference :math:`R_0` (the start's; see
:mod:`adaptarm.robots.pinocchio_robot`). A polynomial in those log coordinates *is* an orientation
path, :math:`R_d(t) = R_0 \exp([\phi_d(t)]_\times)`, and since the controller's error is
:math:`e = x_d - x` in the same coordinates, :math:`e = 0` exactly on the path. Its body angular
velocity is :math:`\omega = J_r(\phi_d)\,\dot\phi_d` (:func:`right_jacobian`), continuous wherever
:math:`\dot\phi_d` is, and its angular acceleration continuous wherever :math:`\ddot\phi_d` is: a C²
polynomial gives a C² orientation path while :math:`\|\phi_d\| < \pi`.
"""

from __future__ import annotations

import numpy as np

from .._checks import finite_array
from ..errors import ShapeError
from .base import Reference, compiled_reference, pp_evaluate, pp_evaluate_many

__all__ = ["PiecewisePolynomial", "right_jacobian", "bspline_table", "hat"]


def hat(w) -> np.ndarray:
    """The skew matrix :math:`[w]_\\times`."""
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def right_jacobian(phi) -> np.ndarray:
    r"""The right Jacobian of SO(3), :math:`J_r(\phi) = I - \frac{1-\cos\theta}{\theta^2}[\phi]_\times
    + \frac{\theta - \sin\theta}{\theta^3}[\phi]_\times^2`: the body angular velocity of
    :math:`\exp([\phi(t)]_\times)` is :math:`J_r(\phi)\dot\phi` (series near θ = 0)."""
    phi = np.asarray(phi, dtype=float)
    th = float(np.linalg.norm(phi))
    K = hat(phi)
    if th < 1e-6:
        a, b = 0.5 - th**2 / 24.0, 1.0 / 6.0 - th**2 / 120.0
    else:
        a, b = (1.0 - np.cos(th)) / th**2, (th - np.sin(th)) / th**3
    return np.eye(3) - a * K + b * K @ K


def bspline_table(spl, t0: float, t1: float):
    """``(knots, coef)`` of a (vector-valued) scipy ``BSpline`` on ``[t0, t1]`` in the power basis:
    coef (K, k + 1, m); intervals of zero length dropped."""
    from scipy.interpolate import BSpline, PPoly

    c = np.asarray(spl.c, dtype=float)
    c = c.reshape(c.shape[0], -1)
    cols = [PPoly.from_spline(BSpline(spl.t, c[:, j], spl.k)) for j in range(c.shape[1])]
    x = cols[0].x
    keep = np.flatnonzero((x[1:] > x[:-1]) & (x[:-1] >= t0 - 1e-12) & (x[1:] <= t1 + 1e-12))
    knots = np.append(x[keep], x[keep[-1] + 1])
    coef = np.stack([p.c[:, keep].T for p in cols], axis=-1)  # (K, order, m)
    return knots, coef


class PiecewisePolynomial(Reference):
    """A task path from a piecewise-polynomial table (module docstring).

    ``knots`` (K + 1,) strictly increasing, ``coef`` (K, order, m); ``periodic`` wraps t;
    ``smoothness`` is what the builder guarantees (C² for the shipped kinds); ``waypoint_times``
    and ``waypoint_points`` the points the user named; ``info`` a JSON-able description.
    """

    def __init__(self, knots, coef, *, periodic: bool = False, smoothness: int = 2, waypoint_times=(),
                 waypoint_points=(), kind: str = "piecewise", info: dict | None = None, orientation_rows=None):
        k = finite_array("knots", knots, (None,))
        c = finite_array("coef", coef, (None, None, None))
        if k.size < 2 or np.any(np.diff(k) <= 0):
            raise ShapeError("knots: need at least two strictly increasing breakpoints")
        if c.shape[0] != k.size - 1 or c.shape[1] < 1:
            raise ShapeError(f"coef: expected shape ({k.size - 1}, order, m), got {c.shape}")
        self._knots = np.ascontiguousarray(k)
        self._coef = np.ascontiguousarray(c)
        self.periodic = bool(periodic)
        self.smoothness = int(smoothness)
        self.kind = kind
        self._wt = np.asarray(waypoint_times, dtype=float).reshape(-1)
        self._wp = np.asarray(waypoint_points, dtype=float).reshape(self._wt.size, -1) if self._wt.size else \
            np.zeros((0, c.shape[2]))
        self.info = dict(info or {})
        self.orientation_rows = orientation_rows  # slice of φ rows in a pose task, else None

    @property
    def dim(self) -> int:
        return int(self._coef.shape[2])

    @property
    def knots(self) -> np.ndarray:
        return self._knots.copy()

    @property
    def coef(self) -> np.ndarray:
        return self._coef.copy()

    @property
    def duration(self) -> float:
        return float(self._knots[-1] - self._knots[0])

    def evaluate(self, t):
        return pp_evaluate(self._knots, self._coef, self.periodic, t)

    def evaluate_many(self, ts):
        return pp_evaluate_many(self._knots, self._coef, self.periodic, ts)

    def compiled_form(self):
        return compiled_reference(self.dim, knots=self._knots, coef=self._coef, periodic=self.periodic)

    def waypoints(self):
        return self._wt.copy(), self._wp.copy()

    def angular_velocity(self, t) -> np.ndarray:
        """The body angular velocity :math:`J_r(\\phi_d)\\dot\\phi_d` of a pose path (rad/s)."""
        if self.orientation_rows is None:
            raise ShapeError("angular_velocity: this path has no orientation coordinates")
        x, v, _ = self.evaluate(t)
        s = self.orientation_rows
        return right_jacobian(x[s]) @ v[s]

    def peaks(self, per_interval: int = 64) -> dict:
        """The largest ‖ẋ_d‖ and ‖ẍ_d‖ over the path (position rows, and orientation rows apart),
        sampled ``per_interval`` times in every interval, with the times they occur."""
        ts = np.concatenate([np.linspace(a, b, per_interval, endpoint=False) for a, b in
                             zip(self._knots[:-1], self._knots[1:])])
        _, V, A = pp_evaluate_many(self._knots, self._coef, False, ts)
        groups = {"position": slice(0, self.dim)}
        if self.orientation_rows is not None:
            groups = {"position": slice(0, self.orientation_rows.start), "orientation": self.orientation_rows}
        out = {}
        for name, s in groups.items():
            nv, na = np.linalg.norm(V[:, s], axis=1), np.linalg.norm(A[:, s], axis=1)
            out[name] = {"velocity": float(nv.max()), "velocity_t": float(ts[nv.argmax()]),
                         "acceleration": float(na.max()), "acceleration_t": float(ts[na.argmax()])}
        return out

    def describe(self):
        """The kind's own description, its size and its waypoints (the table itself: :attr:`knots`,
        :attr:`coef`; a result records x_d, so it redraws the path without the file it came from)."""
        d = {"type": self.kind, **self.info, "periodic": self.periodic, "intervals": int(self._coef.shape[0]),
             "order": int(self._coef.shape[1]), "t_start": float(self._knots[0]), "t_end": float(self._knots[-1])}
        if self._wt.size:
            d["waypoint_times"] = self._wt.tolist()
            d["waypoints"] = self._wp.tolist()
        return d
