"""Argument checks shared by the public API: shapes, finiteness, definiteness.

Each check raises :class:`~adaptarm.errors.ShapeError` (or ``ConfigError`` when a
config field name is given) with a one-line message naming the argument.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, ShapeError


def _fail(name: str, message: str, field: bool):
    if field:
        raise ConfigError(name, message)
    raise ShapeError(f"{name}: {message}")


def finite_array(name: str, value, shape: tuple | None = None, *, field: bool = False) -> np.ndarray:
    """Return ``value`` as a float array, checking that it is finite and (optionally) its shape.

    ``shape`` entries of ``None`` match any length.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, f"expected numbers, got {value!r}", field)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            _fail(name, f"expected shape {want}, got {arr.shape}", field)
    if not np.all(np.isfinite(arr)):
        _fail(name, "contains NaN or inf", field)
    return arr


def gain_matrix(name: str, value, size: int, *, field: bool = False, semidefinite: bool = False) -> np.ndarray:
    """A symmetric positive-definite ``size × size`` gain from a scalar, a diagonal or a full matrix.

    Scalars mean ``value · I``; a 1-D array is the diagonal. With ``semidefinite``
    zero eigenvalues are allowed.
    """
    arr = finite_array(name, value, field=field)
    if arr.ndim == 0:
        mat = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        if arr.shape[0] != size:
            _fail(name, f"diagonal has length {arr.shape[0]}, expected {size}", field)
        mat = np.diag(arr)
    elif arr.ndim == 2:
        if arr.shape != (size, size):
            _fail(name, f"matrix has shape {arr.shape}, expected ({size}, {size})", field)
        if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
            _fail(name, "matrix is not symmetric", field)
        mat = arr.copy()
    else:
        _fail(name, f"expected a scalar, a diagonal or a matrix, got an array of rank {arr.ndim}", field)
    eig = np.linalg.eigvalsh(mat)
    if semidefinite:
        if eig.min() < 0:
            _fail(name, f"must be positive semidefinite (smallest eigenvalue {eig.min():.3g})", field)
    elif eig.min() <= 0:
        _fail(name, f"must be positive definite (smallest eigenvalue {eig.min():.3g})", field)
    return mat
