r"""Adaptation gains :math:`\Gamma_k, Q_k, N_k` for the rows of a GL matrix of weights.

Theorem 5.1 asks for symmetric positive-definite :math:`\Gamma_k` (one per row
:math:`k`, of size :math:`m_k = \sum_j n_{kj}`). :class:`RowGains` accepts

* a scalar :math:`\gamma` — :math:`\Gamma_k = \gamma I` for every row (the paper: ``0.02``);
* a sequence with one entry per row, each a scalar, a diagonal (length :math:`m_k`) or a
  full :math:`m_k \times m_k` block — block-diagonal gains of Remark 1 (eq. 5.13) are
  the special case of a full block that is block diagonal.

``apply(v)`` returns :math:`\Gamma_k v_k` for every row, with :math:`v_k` the row's slice of a
flat GL vector; ``inverse_quadratic(v)`` gives :math:`\sum_k v_k^T\Gamma_k^{-1}v_k`, the
weight terms of the Lyapunov function (5.9).
"""

from __future__ import annotations

import numpy as np

from .._checks import finite_array, gain_matrix
from ..errors import ConfigError, ShapeError
from ..gl import GLLayout

__all__ = ["RowGains"]


class RowGains:
    """Per-row SPD adaptation gains for a GL layout (see module docstring)."""

    def __init__(self, layout: GLLayout, spec, name: str = "Gamma"):
        self.layout = layout
        self.name = name
        rows = layout.shape[0]
        arr = np.asarray(spec, dtype=object) if not np.isscalar(spec) else None
        if arr is None or (arr.ndim == 0):
            per_row = [spec] * rows
        else:
            per_row = list(spec)
            if len(per_row) != rows:
                raise ShapeError(f"{name}: expected a scalar or one gain per row ({rows}), got {len(per_row)}")
        self._diag = np.empty(layout.total)
        self._blocks: list[np.ndarray | None] = []
        self.kind = "diagonal"
        for k, g in enumerate(per_row):
            m = layout.row_length(k)
            sl = layout.row_slice(k)
            ga = finite_array(f"{name}[{k}]", g)
            if ga.ndim == 2:
                mat = gain_matrix(f"{name}[{k}]", ga, m)
                self._blocks.append(mat)
                self.kind = "block"
                self._diag[sl] = np.diag(mat)
            else:
                if ga.ndim == 0:
                    vec = np.full(m, float(ga))
                elif ga.ndim == 1 and ga.shape[0] == m:
                    vec = ga.astype(float)
                else:
                    raise ShapeError(f"{name}[{k}]: expected a scalar, a diagonal of length {m} or a {m}x{m} matrix")
                if np.any(vec <= 0):
                    raise ShapeError(f"{name}[{k}]: must be positive definite (a gain is <= 0)")
                self._blocks.append(None)
                self._diag[sl] = vec
        self._diag.setflags(write=False)

    @property
    def diagonal(self) -> np.ndarray:
        return self._diag

    def row_matrix(self, k: int) -> np.ndarray:
        """:math:`\\Gamma_k` as a dense matrix."""
        b = self._blocks[k]
        return b if b is not None else np.diag(self._diag[self.layout.row_slice(k)])

    def apply(self, v: np.ndarray) -> np.ndarray:
        """:math:`\\Gamma_k v_k` for every row ``k`` of the flat vector ``v`` (or of each row of a stack
        ``v`` of shape ``(S, total)``)."""
        if self.kind == "diagonal":
            return self._diag * v
        out = self._diag * v
        for k, b in enumerate(self._blocks):
            if b is not None:
                sl = self.layout.row_slice(k)
                if v.ndim == 1:
                    out[sl] = b @ v[sl]
                else:
                    out[:, sl] = v[:, sl] @ b.T
        return out

    def inverse_quadratic(self, v: np.ndarray) -> float:
        """:math:`\\sum_k v_k^T \\Gamma_k^{-1} v_k`."""
        total = 0.0
        for k, b in enumerate(self._blocks):
            sl = self.layout.row_slice(k)
            vk = v[sl]
            total += float(vk @ np.linalg.solve(b, vk)) if b is not None else float(vk @ (vk / self._diag[sl]))
        return total

    def describe(self):
        """A scalar when every gain is the same, else the kind and the diagonal."""
        if self._diag.size == 0:
            return None
        if self.kind == "diagonal" and np.all(self._diag == self._diag[0]):
            return float(self._diag[0])
        return {"kind": self.kind, "diagonal": self._diag.tolist()}


def as_row_gains(layout: GLLayout, spec, name: str) -> RowGains:
    try:
        return RowGains(layout, spec, name)
    except ShapeError as exc:  # surface as a config-style error with the gain's name
        raise ConfigError(name, str(exc).split(": ", 1)[-1]) from None
