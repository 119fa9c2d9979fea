r"""GL matrix and GL product operator (Ge & Lee; paper Section II, eq. 2.1–2.6).

A GL matrix :math:`\{\Theta\}` is an ``rows × cols`` array whose element
:math:`\theta_{kj}` is itself a column vector of length :math:`n_{kj}` (eq. 2.2);
lengths may differ from element to element ("ragged" blocks). The GL product of
two GL matrices of the same layout is the ordinary matrix of block inner products
(eq. 2.5)

.. math:: [\{\Theta\}^T \bullet \{\Xi\}]_{kj} = \theta_{kj}^T \xi_{kj},

and the product of a square matrix :math:`\Gamma_k = [\gamma_{k1} \cdots \gamma_{kn}]`
(column blocks :math:`\gamma_{kj} \in R^{m \times n_{kj}}`, :math:`m = \sum_j n_{kj}`)
with the GL row vector :math:`\{\xi_k\}` is (eq. 2.6)

.. math:: \Gamma_k \bullet \{\xi_k\} = [\gamma_{k1}\xi_{k1} \; \cdots \; \gamma_{kn}\xi_{kn}] \in R^{m \times n}.

Storage: the blocks of a GL matrix are laid out row-major, element (0,0) first,
in one contiguous vector, so a GL matrix of network weights is directly a slice
of the controller's state vector. :class:`GLLayout` holds the block lengths and
offsets; the products here are vectorised over that flat storage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ShapeError

__all__ = ["GLLayout", "GLMatrix", "gl_product", "gl_row_product", "flat_gl_product"]


@dataclass(frozen=True, eq=False)
class GLLayout:
    """Block lengths :math:`n_{kj}` of a ``rows × cols`` GL matrix and their flat offsets."""

    sizes: np.ndarray  # (rows, cols) int
    offsets: np.ndarray = field(init=False)  # (rows*cols + 1,) start of each block in row-major order
    segment: np.ndarray = field(init=False)  # (total,) flat element index of each entry
    row_of: np.ndarray = field(init=False)  # (total,) row index k of each entry
    col_of: np.ndarray = field(init=False)  # (total,) column index j of each entry

    def __post_init__(self):
        sizes = np.asarray(self.sizes)
        if sizes.ndim != 2 or not np.issubdtype(sizes.dtype, np.integer) or np.any(sizes < 0):
            raise ShapeError(f"GL block sizes must be a 2-D array of non-negative integers, got {self.sizes!r}")
        sizes = sizes.astype(np.int64)
        sizes.setflags(write=False)
        object.__setattr__(self, "sizes", sizes)
        flat = sizes.ravel()
        offsets = np.concatenate([[0], np.cumsum(flat)])
        segment = np.repeat(np.arange(flat.size), flat)
        rows, cols = sizes.shape
        for name, arr in (
            ("offsets", offsets),
            ("segment", segment),
            ("row_of", segment // cols),
            ("col_of", segment % cols),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def uniform(cls, rows: int, cols: int, length: int) -> "GLLayout":
        """Every block of the same length."""
        return cls(np.full((rows, cols), length, dtype=np.int64))

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.sizes.shape)  # type: ignore[return-value]

    @property
    def total(self) -> int:
        """Number of scalar entries (weights) in the GL matrix."""
        return int(self.offsets[-1])

    def block_slice(self, k: int, j: int) -> slice:
        i = k * self.shape[1] + j
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    def row_slice(self, k: int) -> slice:
        """Entries of the GL row vector :math:`\\{\\theta_k\\}` (eq. 2.1), concatenated."""
        cols = self.shape[1]
        return slice(int(self.offsets[k * cols]), int(self.offsets[(k + 1) * cols]))

    def row_length(self, k: int) -> int:
        """:math:`m = \\sum_j n_{kj}` for row ``k``."""
        return int(self.sizes[k].sum())

    def same_as(self, other: "GLLayout") -> bool:
        return self.sizes.shape == other.sizes.shape and bool(np.all(self.sizes == other.sizes))


@dataclass(frozen=True, eq=False)
class GLMatrix:
    """A GL matrix: a :class:`GLLayout` and the flat vector of its blocks."""

    layout: GLLayout
    data: np.ndarray

    def __post_init__(self):
        data = np.asarray(self.data, dtype=float)
        if data.shape != (self.layout.total,):
            raise ShapeError(f"GL matrix data must have shape ({self.layout.total},), got {data.shape}")
        object.__setattr__(self, "data", data)

    @classmethod
    def from_blocks(cls, blocks) -> "GLMatrix":
        """Build from a nested list ``blocks[k][j]`` of 1-D arrays (eq. 2.2)."""
        rows = len(blocks)
        cols = len(blocks[0]) if rows else 0
        if any(len(row) != cols for row in blocks):
            raise ShapeError("GL matrix rows must all have the same number of blocks")
        arrays = [[np.atleast_1d(np.asarray(b, dtype=float)) for b in row] for row in blocks]
        sizes = np.array([[a.size for a in row] for row in arrays], dtype=np.int64).reshape(rows, cols)
        data = np.concatenate([a.ravel() for row in arrays for a in row]) if sizes.sum() else np.zeros(0)
        return cls(GLLayout(sizes), data)

    def block(self, k: int, j: int) -> np.ndarray:
        """The block :math:`\\theta_{kj}`."""
        return self.data[self.layout.block_slice(k, j)]

    def row(self, k: int) -> np.ndarray:
        """The GL row vector :math:`\\{\\theta_k\\}` as one concatenated vector."""
        return self.data[self.layout.row_slice(k)]


def flat_gl_product(layout: GLLayout, theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """The GL product (2.6) on flat arrays: ``theta`` and ``xi`` laid out by ``layout``, one sum per element."""
    rows, cols = layout.shape
    out = np.bincount(layout.segment, weights=theta * xi, minlength=rows * cols)
    return out.reshape(rows, cols)


def gl_product(theta, xi) -> np.ndarray:
    """:math:`[\\{\\Theta\\}^T \\bullet \\{\\Xi\\}]` (eq. 2.5): the matrix of blockwise inner products.

    Both arguments are :class:`GLMatrix` of the same layout. Blocks of length zero
    give zero elements.
    """
    if not theta.layout.same_as(xi.layout):
        raise ShapeError(
            f"GL product needs equal layouts, got {theta.layout.sizes.tolist()} and {xi.layout.sizes.tolist()}"
        )
    return flat_gl_product(theta.layout, theta.data, xi.data)


def gl_row_product(gamma, xi: GLMatrix, k: int) -> np.ndarray:
    """:math:`\\Gamma_k \\bullet \\{\\xi_k\\}` (eq. 2.6), an ``m × cols`` matrix.

    ``gamma`` is the ``m × m`` matrix :math:`\\Gamma_k`, ``m = Σ_j n_kj`` for row ``k``
    of ``xi``; column ``j`` of the result is :math:`\\gamma_{kj}\\xi_{kj}` where
    :math:`\\gamma_{kj}` is the column block of :math:`\\Gamma_k` belonging to element ``j``.
    """
    layout = xi.layout
    m = layout.row_length(k)
    gamma = np.asarray(gamma, dtype=float)
    if gamma.shape != (m, m):
        raise ShapeError(f"Gamma_{k} must have shape ({m}, {m}), got {gamma.shape}")
    cols = layout.shape[1]
    out = np.empty((m, cols))
    start = 0
    for j in range(cols):
        n_kj = int(layout.sizes[k, j])
        out[:, j] = gamma[:, start : start + n_kj] @ xi.block(k, j)
        start += n_kj
    return out
