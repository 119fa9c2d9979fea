r"""Gaussian radial basis function networks (paper Section III, eq. 3.2–3.3; Remark 2).

A network of :math:`l` Gaussians with fixed centres :math:`\mu_i` and variance
:math:`\sigma^2` has basis vector

.. math:: a_i(y) = \exp\!\left(-\frac{(y-\mu_i)^T(y-\mu_i)}{\sigma^2}\right)   \qquad (3.2)

and output :math:`\hat f(W, y) = W^T a(y)` (3.3). Only the output weights adapt;
centres and variances stay fixed. An optional constant node (:math:`a \equiv 1`)
lets a network represent a constant exactly.

:class:`ElementwiseRBF` is the GL matrix of bases of eq. 4.14–4.16: one small
network per element of :math:`D_x`, :math:`C_x` or :math:`G_x`, all fed the same
input (``q`` or ``z = [q; q̇]``), evaluated into the flat storage of :mod:`adaptarm.gl`.

Centre layouts: :func:`paper_centres` (every :math:`\mu = 0`, as in Section VI),
:func:`lattice_centres`, :func:`random_centres`, :func:`lhs_centres`
(scipy.stats.qmc) and :func:`kmeans_centres` on recorded states (scipy.cluster;
Remark 2's off-line clustering step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.stats import qmc

from ._checks import finite_array
from .errors import ShapeError
from .gl import GLLayout

__all__ = [
    "GaussianRBF",
    "ElementwiseRBF",
    "paper_centres",
    "lattice_centres",
    "random_centres",
    "lhs_centres",
    "kmeans_centres",
    "make_network",
    "LAYOUTS",
]


@dataclass(frozen=True, eq=False)
class GaussianRBF:
    """A Gaussian RBF basis (eq. 3.2) with fixed ``centres`` (l × d) and variance ``sigma2``.

    ``sigma2`` is a positive scalar or one value per node. With ``bias`` a constant
    node equal to 1 is appended, so :attr:`size` is ``l + 1``.
    """

    centres: np.ndarray
    sigma2: float | np.ndarray = 10.0
    bias: bool = False
    _inv_s2: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        c = finite_array("centres", self.centres)
        if c.ndim != 2:
            raise ShapeError(f"centres: expected shape (nodes, input_dim), got {c.shape}")
        s2 = finite_array("sigma2", self.sigma2)
        if s2.ndim not in (0, 1) or (s2.ndim == 1 and s2.shape[0] != c.shape[0]):
            raise ShapeError(f"sigma2: expected a scalar or shape ({c.shape[0]},), got {s2.shape}")
        if np.any(s2 <= 0):
            raise ShapeError("sigma2: variance must be positive")
        c.setflags(write=False)
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "sigma2", float(s2) if s2.ndim == 0 else s2)
        object.__setattr__(self, "_inv_s2", np.broadcast_to(1.0 / s2, (c.shape[0],)).copy())

    @property
    def nodes(self) -> int:
        """Number of Gaussian nodes (without the bias node)."""
        return self.centres.shape[0]

    @property
    def size(self) -> int:
        """Length of the basis vector, bias node included."""
        return self.nodes + int(self.bias)

    @property
    def inv_sigma2(self) -> np.ndarray:
        """1/σ² of each node (the exponent's factor in eq. 3.2), read-only."""
        v = self._inv_s2.view()
        v.setflags(write=False)
        return v

    @property
    def input_dim(self) -> int:
        return self.centres.shape[1]

    def __call__(self, y) -> np.ndarray:
        """Basis vector :math:`a(y)` (eq. 3.2), bias node last."""
        y = np.asarray(y, dtype=float)
        diff = self.centres - y
        a = np.exp(-np.einsum("ij,ij->i", diff, diff) * self._inv_s2)
        if self.bias:
            a = np.append(a, 1.0)
        return a

    def output(self, weights, y) -> np.ndarray:
        """Network output :math:`W^T a(y)` (eq. 3.3)."""
        return np.asarray(weights).T @ self(y)

    def same_as(self, other: "GaussianRBF") -> bool:
        return (
            self is other
            or (
                self.bias == other.bias
                and self.centres.shape == other.centres.shape
                and np.array_equal(self.centres, other.centres)
                and np.array_equal(self._inv_s2, other._inv_s2)
            )
        )


# ---------------------------------------------------------------- centre layouts


def _ranges(ranges, dim: int | None = None) -> np.ndarray:
    r = finite_array("ranges", ranges)
    if r.ndim != 2 or r.shape[1] != 2 or (dim is not None and r.shape[0] != dim):
        want = f"({dim}, 2)" if dim is not None else "(input_dim, 2)"
        raise ShapeError(f"ranges: expected shape {want} of [low, high] pairs, got {r.shape}")
    if np.any(r[:, 1] < r[:, 0]):
        raise ShapeError("ranges: each [low, high] needs low <= high")
    return r


def paper_centres(nodes: int, dim: int) -> np.ndarray:
    """Every centre at the origin, as in the paper's Section VI (μ = 0).

    With one variance for all nodes these nodes are identical functions: the
    network behaves as one node whose adaptation gain is ``nodes`` times larger.
    Kept because it is what the paper simulated.
    """
    return np.zeros((int(nodes), int(dim)))


def lattice_centres(ranges, points) -> np.ndarray:
    """A regular lattice over ``ranges`` (input_dim × [low, high]) with ``points`` per axis.

    ``points`` is an int (same on every axis) or one int per axis; the node count is
    their product.
    """
    r = _ranges(ranges)
    pts = np.broadcast_to(np.asarray(points, dtype=int), (r.shape[0],))
    if np.any(pts < 1):
        raise ShapeError("points: need at least one lattice point per axis")
    axes = [np.linspace(lo, hi, p) if p > 1 else np.array([(lo + hi) / 2]) for (lo, hi), p in zip(r, pts)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def random_centres(nodes: int, ranges, seed: int = 0) -> np.ndarray:
    """``nodes`` centres drawn uniformly in ``ranges`` with a seeded generator."""
    r = _ranges(ranges)
    rng = np.random.default_rng(seed)
    return r[:, 0] + (r[:, 1] - r[:, 0]) * rng.random((int(nodes), r.shape[0]))


def lhs_centres(nodes: int, ranges, seed: int = 0) -> np.ndarray:
    """``nodes`` centres from a seeded Latin hypercube (scipy.stats.qmc) scaled to ``ranges``."""
    r = _ranges(ranges)
    if int(nodes) == 0:
        return np.zeros((0, r.shape[0]))
    sample = qmc.LatinHypercube(d=r.shape[0], seed=seed).random(int(nodes))
    lo, hi = r[:, 0], r[:, 1]
    return lo + (hi - lo) * sample


def kmeans_centres(samples, nodes: int, seed: int = 0) -> np.ndarray:
    """``nodes`` centres by k-means (scipy.cluster.vq.kmeans2, k-means++ start) on recorded states.

    This is Remark 2's off-line clustering step: ``samples`` (N × input_dim) are
    network inputs seen in an earlier run.
    """
    s = finite_array("samples", samples)
    if s.ndim != 2 or s.shape[0] < int(nodes):
        raise ShapeError(f"samples: need a (N, input_dim) array with N >= nodes={nodes}, got {s.shape}")
    centres, _ = kmeans2(s, int(nodes), seed=seed, minit="++")
    return centres


LAYOUTS = ("paper", "lattice", "random", "lhs", "kmeans")


# ---------------------------------------------------------------- element-wise networks


class ElementwiseRBF:
    r"""One :class:`GaussianRBF` per element of a ``rows × cols`` matrix, sharing one input.

    ``evaluate(y)`` returns the flat data of the basis GL matrix
    (:math:`\{\Xi(q)\}`, :math:`\{Z(z)\}` or :math:`\{H(q)\}` of eq. 4.14–4.16), whose
    :attr:`layout` has block lengths equal to the element networks' sizes. When all
    elements share one basis it is evaluated once and repeated.
    """

    def __init__(self, bases):
        rows = len(bases)
        if rows == 0 or any(len(row) != len(bases[0]) for row in bases) or len(bases[0]) == 0:
            raise ShapeError("ElementwiseRBF needs a non-empty rectangular nested list of bases")
        self.bases = tuple(tuple(row) for row in bases)
        flat = [b for row in self.bases for b in row]
        dims = {b.input_dim for b in flat}
        if len(dims) != 1:
            raise ShapeError(f"all element networks must share one input dimension, got {sorted(dims)}")
        self.input_dim = dims.pop()
        self.layout = GLLayout(np.array([[b.size for b in row] for row in self.bases], dtype=np.int64))
        first = flat[0]
        self.shared = all(b.same_as(first) for b in flat)
        self._n_elements = len(flat)
        if self.shared:
            self._basis = first
        else:
            # stack every Gaussian node; bias entries are filled with 1 afterwards
            gauss_idx, bias_idx, cents, inv = [], [], [], []
            for i, b in enumerate(flat):
                start = int(self.layout.offsets[i])
                gauss_idx.append(np.arange(start, start + b.nodes))
                cents.append(b.centres)
                inv.append(b.inv_sigma2)
                if b.bias:
                    bias_idx.append(start + b.nodes)
            self._gauss_idx = np.concatenate(gauss_idx)
            self._bias_idx = np.asarray(bias_idx, dtype=np.int64)
            self._centres = np.concatenate(cents, axis=0)
            self._inv_s2 = np.concatenate(inv)

    @property
    def shape(self) -> tuple[int, int]:
        return self.layout.shape

    @property
    def size(self) -> int:
        """Number of weights the networks of this matrix carry."""
        return self.layout.total

    def evaluate(self, y) -> np.ndarray:
        """Flat basis GL matrix at input ``y``."""
        if self.shared:
            return np.tile(self._basis(y), self._n_elements)
        y = np.asarray(y, dtype=float)
        out = np.empty(self.layout.total)
        diff = self._centres - y
        out[self._gauss_idx] = np.exp(-np.einsum("ij,ij->i", diff, diff) * self._inv_s2)
        out[self._bias_idx] = 1.0
        return out

    def evaluate_many(self, ys) -> np.ndarray:
        """:meth:`evaluate` at each row of ``ys`` (shape ``(S, input_dim)``): ``(S, total)``. Used where many
        inputs are known at once (the margins along a reference); the per-sample arithmetic is
        :meth:`evaluate`'s, in chunks of at most ~4 M numbers of work."""
        ys = np.asarray(ys, dtype=float)
        if ys.ndim != 2 or ys.shape[1] != self.input_dim:
            raise ShapeError(f"ys: expected shape (samples, {self.input_dim}), got {ys.shape}")
        if self.shared:
            b = self._basis
            cents, inv, bias = b.centres, b.inv_sigma2, b.bias
        else:
            cents, inv, bias = self._centres, self._inv_s2, False
        g = np.empty((ys.shape[0], cents.shape[0]))
        step = max(1, 4_000_000 // max(1, cents.size))
        for i in range(0, ys.shape[0], step):
            diff = cents[None, :, :] - ys[i:i + step, None, :]
            g[i:i + step] = np.exp(-np.einsum("sij,sij->si", diff, diff) * inv)
        if self.shared:
            if bias:
                g = np.concatenate([g, np.ones((g.shape[0], 1))], axis=1)
            return np.tile(g, (1, self._n_elements))
        out = np.empty((ys.shape[0], self.layout.total))
        out[:, self._gauss_idx] = g
        out[:, self._bias_idx] = 1.0
        return out

    def evaluate_rate(self, y, ydot):
        r"""``(a, ȧ)``: the flat basis GL matrix at ``y`` and its time derivative along ``ẏ``,
        :math:`\dot a_i = -2 a_i (y-\mu_i)^T\dot y/\sigma_i^2` for each Gaussian (0 for a bias node).
        Used by composite learning's filtered regressor (no acceleration is measured)."""
        y = np.asarray(y, dtype=float)
        ydot = np.asarray(ydot, dtype=float)
        if self.shared:
            b = self._basis
            diff = y - b.centres
            g = np.exp(-np.einsum("ij,ij->i", diff, diff) * b.inv_sigma2)
            gd = -2.0 * g * (diff @ ydot) * b.inv_sigma2
            if b.bias:
                g, gd = np.append(g, 1.0), np.append(gd, 0.0)
            return np.tile(g, self._n_elements), np.tile(gd, self._n_elements)
        out = np.empty(self.layout.total)
        rate = np.zeros(self.layout.total)
        diff = y - self._centres
        g = np.exp(-np.einsum("ij,ij->i", diff, diff) * self._inv_s2)
        out[self._gauss_idx] = g
        rate[self._gauss_idx] = -2.0 * g * (diff @ ydot) * self._inv_s2
        out[self._bias_idx] = 1.0
        return out, rate

    def node_table(self):
        """Distinct Gaussian nodes and, per element block, where its basis values come from.

        Returns ``(centres (U, d), inv_sigma2 (U,), blocks (rows*cols, 4))``. Row ``e`` of
        ``blocks`` is ``(base, stride, gaussians, bias)``: the block's Gaussian entries take the
        values ``a[base + stride*t]``, ``t < gaussians``, of the distinct nodes ``a``, followed
        by a constant 1 when ``bias``. A basis shared by several elements is stored once; a
        basis whose nodes are all identical (the paper's μ = 0) is stored as one node with
        ``stride = 0``. The values equal :meth:`evaluate`'s (tested); the compiled kernels use
        this to compute each distinct Gaussian once and to stream contiguous blocks.
        """
        cached = getattr(self, "_node_table", None)
        if cached is not None:
            return cached
        distinct: list[GaussianRBF] = []
        where: list[tuple[int, int]] = []  # table offset and stride of each distinct basis
        pieces = []
        offset = 0
        blocks = np.zeros((self._n_elements, 4), dtype=np.int64)
        for e, b in enumerate(b for row in self.bases for b in row):
            for i, d in enumerate(distinct):
                if d.same_as(b):
                    base, stride = where[i]
                    break
            else:
                c = np.column_stack([b.centres, b.inv_sigma2]) if b.nodes else np.zeros((0, self.input_dim + 1))
                collapsed = b.nodes > 1 and bool(np.all(c == c[0]))
                rows = c[:1] if collapsed else c
                base, stride = offset, (0 if collapsed else 1)
                distinct.append(b)
                where.append((base, stride))
                pieces.append(rows)
                offset += rows.shape[0]
            blocks[e] = (base, stride, b.nodes, int(b.bias))
        table = np.concatenate(pieces, axis=0) if pieces else np.zeros((0, self.input_dim + 1))
        out = (np.ascontiguousarray(table[:, :-1]), np.ascontiguousarray(table[:, -1]), blocks)
        for arr in out:
            arr.setflags(write=False)
        self._node_table = out  # the networks are immutable, so the table is computed once
        return out

    def describe(self) -> dict:
        """A JSON-able summary (node counts, shared or not)."""
        return {
            "shape": list(self.shape),
            "input_dim": self.input_dim,
            "nodes": self.layout.sizes.tolist(),
            "shared_basis": self.shared,
            "weights": self.size,
        }


def make_network(
    rows: int,
    cols: int,
    input_dim: int,
    *,
    layout: str = "paper",
    nodes=100,
    sigma2: float = 10.0,
    bias: bool = False,
    ranges=None,
    points=None,
    seed: int = 0,
    samples=None,
    per_element: bool = False,
) -> ElementwiseRBF:
    """Build the element networks of one matrix from a layout name.

    ``nodes`` is an int or a ``rows × cols`` array of node counts (ragged blocks).
    ``layout``: ``"paper"`` (μ = 0), ``"lattice"`` (``ranges`` and ``points``; node
    count is the lattice size), ``"random"`` / ``"lhs"`` (``ranges``, ``seed``),
    ``"kmeans"`` (``samples``, ``seed``). With ``per_element`` each element draws its
    own random/LHS/k-means centres (seed + element index); otherwise all elements
    share one set when their node counts agree.
    """
    if layout not in LAYOUTS:
        raise ShapeError(f"layout: unknown centre layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    counts = np.broadcast_to(np.asarray(nodes), (rows, cols))
    if not np.issubdtype(counts.dtype, np.integer) or np.any(counts < 0):
        raise ShapeError(f"nodes: expected non-negative integers, got {nodes!r}")
    from .limits import MAX_NODES

    try:
        pts = np.broadcast_to(np.asarray(points, dtype=float), (input_dim,)) if layout == "lattice" else None
    except (TypeError, ValueError):
        pts = None  # a malformed 'points' is reported by lattice_centres
    if pts is not None:
        total, what = float(np.prod(pts)) * rows * cols, "points"
    else:
        total, what = float(np.sum(counts, dtype=float)), "nodes"
    if total > MAX_NODES:
        raise ShapeError(f"{what}: the network would have {total:.3g} Gaussian nodes, more than the {MAX_NODES:.0e}"
                         " allowed for one matrix")

    def centres_for(count: int, element_seed: int) -> np.ndarray:
        if layout == "paper":
            return paper_centres(count, input_dim)
        if layout == "lattice":
            if ranges is None or points is None:
                raise ShapeError("lattice layout needs 'ranges' and 'points'")
            return lattice_centres(_ranges(ranges, input_dim), points)
        if layout in ("random", "lhs"):
            if ranges is None:
                raise ShapeError(f"{layout} layout needs 'ranges'")
            fn = random_centres if layout == "random" else lhs_centres
            return fn(count, _ranges(ranges, input_dim), element_seed)
        if samples is None:
            raise ShapeError("kmeans layout needs recorded 'samples'")
        s = finite_array("samples", samples)
        if s.ndim != 2 or s.shape[1] != input_dim:
            raise ShapeError(f"samples: expected shape (N, {input_dim}), got {s.shape}")
        return kmeans_centres(s, count, element_seed)

    cache: dict[int, GaussianRBF] = {}
    bases = []
    for k in range(rows):
        row = []
        for j in range(cols):
            count = int(counts[k, j])
            if per_element and layout in ("random", "lhs", "kmeans"):
                row.append(GaussianRBF(centres_for(count, seed + k * cols + j), sigma2, bias))
            else:
                if count not in cache:
                    cache[count] = GaussianRBF(centres_for(count, seed), sigma2, bias)
                row.append(cache[count])
        bases.append(row)
    return ElementwiseRBF(bases)
