r"""A sum of sinusoids per task axis about a centre — the persistently exciting reference.

.. math:: x_{d,a}(t) = c_a + \sum_{j:\,a_j = a} A_j \sin(\omega_j t + \varphi_j)

The paper notes (Section VI) that its circle is not persistently exciting, so :math:`\hat D_x` and
:math:`\hat C_x` need not converge; several incommensurate frequencies per axis make the regressors
rich (a Lissajous figure is two axes with one term each). Smooth of every order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import finite_array
from ..errors import ConfigError, ShapeError
from .base import Reference, ReferenceContext, anchor, compiled_reference, reference_kind

__all__ = ["Sines"]


@dataclass(frozen=True, eq=False)
class Sines(Reference):
    """``center`` (m,) plus the terms, rows ``[axis, amplitude, ω (rad/s), phase (rad)]``."""

    center: tuple
    terms: tuple
    smoothness: int = 2

    def __post_init__(self):
        c = finite_array("center", self.center, (None,))
        rows = finite_array("terms", self.terms, (None, 4)) if len(self.terms) else np.zeros((0, 4))
        for j, (axis, amp, _w, _ph) in enumerate(rows):
            if axis != int(axis) or not 0 <= axis < c.size:
                raise ShapeError(f"terms[{j}].axis: must be a task axis below {c.size}, got {axis:g}")
            if amp < 0:
                raise ShapeError(f"terms[{j}].amplitude: must be non-negative")
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_rows", np.ascontiguousarray(rows))

    @property
    def dim(self) -> int:
        return len(self.center)

    def evaluate(self, t):
        x = self._c.copy()
        v = np.zeros(self.dim)
        a = np.zeros(self.dim)
        for axis, amp, w, ph in self._rows:  # the kernel's order and arithmetic
            i = int(axis)
            s, c = np.sin(w * t + ph), np.cos(w * t + ph)
            x[i] += amp * s
            v[i] += amp * w * c
            a[i] -= amp * w * w * s
        return x, v, a

    def compiled_form(self):
        return compiled_reference(self.dim, center=self.center, sines=self._rows)

    def describe(self):
        return {"type": "sines", "center": list(self.center),
                "terms": [{"axis": int(r[0]), "amplitude": r[1], "omega": r[2], "phase": r[3]} for r in self._rows]}


@reference_kind("sines")
def build_sines(r, ctx: ReferenceContext) -> Sines:
    m = ctx.task_dim
    center = anchor(r.center, r.offset, ctx.x0, m, "center")
    for j, term in enumerate(r.terms):
        if term.axis >= m:
            raise ConfigError(f"reference.terms.{j}.axis", f"the task is {m}-D: axes are 0 … {m - 1}, got {term.axis}")
    rows = tuple((float(t.axis), t.amplitude, t.omega, t.phase) for t in r.terms)
    return Sines(center, rows)
