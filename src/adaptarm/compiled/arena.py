"""Structures packed into two flat buffers, for kernels called from Python once a sample.

Every array a kernel receives costs its call about 40–80 ns of numba's argument handling (type
look-up and unboxing); the real-time step's structures (:class:`~.spec.Controller`,
:class:`~.spec.ControllerWork`, and for a URDF arm :class:`~.chain_spatial.ChainSpatial` and its
work) hold 34 arrays, about 1.5–3 µs a call — as much as the UR5's whole spatial kinematics. An
arena holds the same arrays in one float64 and one int64 buffer (booleans as 0/1) plus a layout
table ``lay`` (one row per field: offset, shape padded with ones); the kernel rebuilds each
structure from views (``unpack_*``: slicing and reshaping, no copy, no allocation), and the Python
side keeps views of the same memory under the same names, so it reads what the kernel wrote.

Each ``unpack_*`` lists its structure's fields in order; ``tests/test_arena.py`` checks every one
against :func:`pack` (a field added to a structure and not here fails it).
"""

from __future__ import annotations

import numpy as np

from .chain_spatial import ChainSpatial, ChainSpatialWork
from .jit import kernel
from .spec import Controller, ControllerWork

__all__ = ["pack", "unpack_controller", "unpack_work", "unpack_chain", "unpack_chain_work"]

_ROW = 4  # offset, then up to three dimensions


def pack(*structures):
    """``(af, ai, lay, views)``: the arrays of ``structures`` (namedtuples of arrays) copied into one float and
    one integer buffer, the layout table, and each structure rebuilt from views of the buffers (same type,
    same field names) — the Python side reads and writes those."""
    fields = [a for s in structures for a in s]
    nf = sum(a.size for a in fields if a.dtype.kind == "f")
    ni = sum(a.size for a in fields if a.dtype.kind in "iub")
    af, ai = np.zeros(nf), np.zeros(ni, dtype=np.int64)
    lay = np.ones((len(fields), _ROW), dtype=np.int64)
    views, of, oi, row = [], 0, 0, 0
    for s in structures:
        vs = []
        for a in s:
            if a.ndim > _ROW - 1:
                raise ValueError(f"arena: an array of {a.ndim} dimensions (at most {_ROW - 1})")
            if a.dtype.kind == "f":
                buf, off = af, of
                of += a.size
            elif a.dtype.kind in "iub":
                buf, off = ai, oi
                oi += a.size
            else:
                raise ValueError(f"arena: dtype {a.dtype} is neither float nor integer")
            lay[row, 0] = off
            lay[row, 1 : 1 + a.ndim] = a.shape
            v = buf[off : off + a.size].reshape(a.shape)
            v[...] = a
            vs.append(v)
            row += 1
        views.append(type(s)(*vs))
    return af, ai, lay, views


@kernel(inline="always")
def _f1(buf, lay, i):
    o = lay[i, 0]
    return buf[o : o + lay[i, 1]]


@kernel(inline="always")
def _f2(buf, lay, i):
    o = lay[i, 0]
    return buf[o : o + lay[i, 1] * lay[i, 2]].reshape((lay[i, 1], lay[i, 2]))


@kernel(inline="always")
def _f3(buf, lay, i):
    o = lay[i, 0]
    return buf[o : o + lay[i, 1] * lay[i, 2] * lay[i, 3]].reshape((lay[i, 1], lay[i, 2], lay[i, 3]))


@kernel(inline="always")
def unpack_controller(af, ai, lay, r):
    """The :class:`~.spec.Controller` whose fields are rows ``r, r + 1, …`` of ``lay``."""
    return Controller(_f2(af, lay, r), _f1(af, lay, r + 1), _f2(ai, lay, r + 2), _f2(af, lay, r + 3),
                      _f3(af, lay, r + 4), _f1(ai, lay, r + 5), _f1(af, lay, r + 6))


@kernel(inline="always")
def unpack_work(af, ai, lay, r):
    """The :class:`~.spec.ControllerWork` at rows ``r, …`` of ``lay``."""
    return ControllerWork(_f2(af, lay, r), _f2(af, lay, r + 1), _f3(af, lay, r + 2), _f1(af, lay, r + 3),
                          _f1(af, lay, r + 4))


@kernel(inline="always")
def unpack_chain(af, ai, lay, r):
    """The :class:`~.chain_spatial.ChainSpatial` at rows ``r, …`` of ``lay`` (``anc`` as 0/1 integers)."""
    return ChainSpatial(_f1(ai, lay, r), _f1(ai, lay, r + 1), _f2(ai, lay, r + 2), _f2(af, lay, r + 3),
                        _f3(af, lay, r + 4), _f2(af, lay, r + 5), _f1(af, lay, r + 6), _f2(af, lay, r + 7),
                        _f3(af, lay, r + 8), _f1(ai, lay, r + 9), _f2(af, lay, r + 10), _f1(af, lay, r + 11),
                        _f2(af, lay, r + 12), _f1(af, lay, r + 13), _f1(af, lay, r + 14))


@kernel(inline="always")
def unpack_chain_work(af, ai, lay, r):
    """The :class:`~.chain_spatial.ChainSpatialWork` at rows ``r, …`` of ``lay``."""
    return ChainSpatialWork(_f3(af, lay, r), _f2(af, lay, r + 1), _f3(af, lay, r + 2), _f3(af, lay, r + 3),
                            _f3(af, lay, r + 4), _f3(af, lay, r + 5), _f3(af, lay, r + 6), _f2(af, lay, r + 7))
