r"""Task-space reference trajectories :math:`x_d(t)` with their first two derivatives.

The controller (eq. 5.1–5.4) needs :math:`x_d`, :math:`\dot x_d` and :math:`\ddot x_d`; every
reference gives all three through ``evaluate(t)`` and declares its dimension, smoothness and
compiled form (:mod:`adaptarm.references.base`). One module per kind, each registering its builder
under its config tag:

* :mod:`~adaptarm.references.basic` — ``circle`` (the paper's), ``setpoint``, ``polyline``;
* :mod:`~adaptarm.references.sines` — ``sines``, the persistently exciting sum of sinusoids;
* :mod:`~adaptarm.references.spline` — ``spline``, quintic through waypoints (holds, time scaling,
  orientation);
* :mod:`~adaptarm.references.file` — ``file``, a recorded trajectory from CSV or ``.npz``.
"""

from . import file as _file  # noqa: F401  (register their kinds)
from .base import (
    CompiledReference,
    Reference,
    ReferenceContext,
    build_reference,
    compiled_reference,
    evaluate_along,
    reference_kind,
    reference_kinds,
)
from .basic import Circle, Ge1997Circle, Polyline, Setpoint
from .piecewise import PiecewisePolynomial, right_jacobian
from .sines import Sines
from .spline import quintic_path, spline_reference

__all__ = ["Reference", "Circle", "Setpoint", "Polyline", "Ge1997Circle", "Sines", "PiecewisePolynomial",
           "CompiledReference", "compiled_reference", "ReferenceContext", "reference_kind", "reference_kinds",
           "build_reference", "right_jacobian", "quintic_path", "spline_reference", "evaluate_along"]
