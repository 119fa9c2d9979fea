r"""``reference.type = "file"``: a recorded or planned trajectory from a CSV or ``.npz`` file.

**Format.** CSV: an optional header row, then one row per sample: the time, then the task
coordinates (m columns); or the time, x (m), ẋ (m) and ẍ (m). ``.npz``: arrays ``t`` (N,) and ``x``
(N, m), optionally ``xd`` and ``xdd``. With ``space = "joint"`` the columns (or the array ``q``) are
the arm's joint positions, mapped to the task through the controller's forward kinematics at each
sample. Sampling may be non-uniform; times must be strictly increasing.

**Derivatives.** Given ẋ and ẍ, the path is the piecewise *quintic Hermite* interpolant matching
x, ẋ, ẍ at every sample (``scipy.interpolate.BPoly.from_derivatives``): C² and exact at the samples.
Given only x — a recording, usually noisy — each coordinate is the *cubic smoothing spline*
(``scipy.interpolate.make_smoothing_spline``) minimising
:math:`\sum_i (x_i - f(t_i))^2 + \lambda \int f''(t)^2\,dt`, with λ chosen per coordinate by
generalized cross-validation (``smoothing = "gcv"``, the default) or given (``smoothing = λ``;
0 interpolates). A smoothing spline is C² with a piecewise-linear ẍ_d, so noisy data give a bounded
ẍ_d (differentiating the samples twice would amplify the noise by 1/Δt²). Outside the file's time
span the path is held at its end sample; a recording that ends moving makes ẋ_d jump there
(reported in the description as ``end_speed``).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from .._io import read_user_file
from ..errors import ConfigError
from ..limits import MAX_TRAJECTORY_BYTES, MAX_TRAJECTORY_SAMPLES
from .base import ReferenceContext, reference_kind
from .piecewise import PiecewisePolynomial, bspline_table

__all__ = ["read_trajectory", "build_file", "smooth_table", "hermite_table"]

_F = "reference.path"


def _parse_csv(text: str, name: str):
    rows, header = [], None
    for lineno, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in row]
        vals = []
        for col, c in enumerate(cells, start=1):
            try:
                v = float(c)
            except ValueError:
                if not rows and header is None:
                    vals = None
                    break
                raise ConfigError(_F, f"{name} line {lineno}, column {col}: {c[:40]!r} is not a number") from None
            if not np.isfinite(v):
                raise ConfigError(_F, f"{name} line {lineno}, column {col}: {c[:40]!r} is not a finite number")
            vals.append(v)
        if vals is None:
            header = cells
            continue
        if rows and len(vals) != len(rows[0][1]):
            raise ConfigError(_F, f"{name} line {lineno}: {len(vals)} columns, the first row has {len(rows[0][1])}")
        rows.append((lineno, vals))
        if len(rows) > MAX_TRAJECTORY_SAMPLES:
            raise ConfigError(_F, f"{name}: more than {MAX_TRAJECTORY_SAMPLES} samples")
    if not rows:
        raise ConfigError(_F, f"{name}: no numeric rows (a header, then t and the coordinates in each row)")
    data = np.array([v for _, v in rows], dtype=float)
    return data, [ln for ln, _ in rows], header


def _parse_npz(raw: bytes, name: str, joint: bool):
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files if k in ("t", "x", "xd", "xdd", "q")}
    except Exception as exc:  # a damaged zip, an object array: one line either way
        raise ConfigError(_F, f"{name}: not a readable .npz file ({type(exc).__name__})") from None
    key = "q" if joint else "x"
    if "t" not in arrays or key not in arrays:
        raise ConfigError(_F, f"{name}: needs arrays 't' and {key!r}")
    t = arrays["t"]
    cols = [arrays[key]] + ([arrays["xd"], arrays["xdd"]] if not joint and "xd" in arrays and "xdd" in arrays else [])
    if t.ndim != 1 or any(c.ndim != 2 or c.shape[0] != t.size for c in cols):
        raise ConfigError(_F, f"{name}: 't' must be (N,) and {key!r} (N, m) with the same N")
    if any(not np.issubdtype(a.dtype, np.number) for a in [t] + cols):
        raise ConfigError(_F, f"{name}: arrays must be numeric")
    if t.size > MAX_TRAJECTORY_SAMPLES:
        raise ConfigError(_F, f"{name}: more than {MAX_TRAJECTORY_SAMPLES} samples")
    data = np.column_stack([t.astype(float)] + [c.astype(float) for c in cols])
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        i, j = bad[0]
        raise ConfigError(_F, f"{name}: sample {i} has NaN or inf (column {j})")
    return data, list(range(t.size))


def read_trajectory(path, m: int, n_joints: int | None = None, space: str = "task"):
    """``(t, x, xd, xdd)`` from a trajectory file (module docstring); ``xd``, ``xdd`` are None when the
    file has no derivative columns. Joint-space files return q as ``x``. Every refusal names the
    file, line and column."""
    p = Path(path)
    raw = read_user_file(p, "trajectory", MAX_TRAJECTORY_BYTES)
    name = p.name
    joint = space == "joint"
    if p.suffix.lower() == ".npz":
        data, lines = _parse_npz(raw, name, joint)
    else:
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ConfigError(_F, f"{name}: not a CSV text file (not UTF-8)") from None
        data, lines, _ = _parse_csv(text, name)
    width = data.shape[1] - 1
    if joint:
        if width != n_joints:
            raise ConfigError(_F, f"{name}: {width} columns after t, the arm has {n_joints} joints (space = \"joint\")")
    elif width not in (m, 3 * m):
        raise ConfigError(_F, f"{name}: {width} columns after t, the task is {m}-D (give {m} columns: x; or {3 * m}:"
                          " x, ẋ, ẍ)")
    if data.shape[0] < 5:
        raise ConfigError(_F, f"{name}: {data.shape[0]} samples; a trajectory needs at least 5")
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ConfigError(_F, f"{name} line {lines[i]}: times must be strictly increasing (t = {t[i]:g} after"
                          f" {t[i - 1]:g})")
    if joint or width == m:
        return t, data[:, 1:], None, None
    return t, data[:, 1:1 + m], data[:, 1 + m:1 + 2 * m], data[:, 1 + 2 * m:]


def smooth_table(t, x, smoothing="gcv"):
    """``(knots, coef)`` of the cubic smoothing spline of each column of ``x`` (module docstring)
    and the λ used per column."""
    from scipy.interpolate import make_smoothing_spline

    lam = None if smoothing == "gcv" else float(smoothing)
    tables, lams = [], []
    for j in range(x.shape[1]):
        if lam == 0.0:
            from scipy.interpolate import make_interp_spline

            spl = make_interp_spline(t, x[:, j], k=3, bc_type="natural")
        else:
            spl = make_smoothing_spline(t, x[:, j], lam=lam)
        tables.append(bspline_table(spl, t[0], t[-1]))
        lams.append(getattr(spl, "lam", lam) if lam is not None else None)
    knots = tables[0][0]
    coef = np.concatenate([c for _, c in tables], axis=2)
    return knots, coef, lams


def hermite_table(t, x, xd, xdd):
    """``(knots, coef)`` of the piecewise quintic matching x, ẋ, ẍ at every sample."""
    from scipy.interpolate import BPoly, PPoly

    cols = []
    for j in range(x.shape[1]):
        bp = BPoly.from_derivatives(t, np.column_stack([x[:, j], xd[:, j], xdd[:, j]]))
        cols.append(PPoly.from_bernstein_basis(bp).c.T)  # (K, order)
    return np.asarray(t, dtype=float), np.stack(cols, axis=-1)


@reference_kind("file")
def build_file(r, ctx: ReferenceContext) -> PiecewisePolynomial:
    m, pd = ctx.task_dim, ctx.position_dims
    kin = ctx.kinematics
    n = getattr(kin, "n_joints", None)
    t, x, xd, xdd = read_trajectory(r.path, m, n, r.space)
    if r.space == "joint":
        try:
            x = np.array([kin.forward_kinematics(q) for q in x])
        except Exception as exc:  # the robot's own refusal of a joint vector, in one line
            raise ConfigError(_F, f"{Path(r.path).name}: forward kinematics failed ({exc})") from None
    if r.origin == "start":
        shift = np.asarray(ctx.x0, dtype=float) - x[0]
        x = x + shift
    if xd is not None:
        knots, coef = hermite_table(t, x, xd, xdd)
        how = {"derivatives": "given (quintic Hermite)"}
    else:
        knots, coef, lams = smooth_table(t, x, r.smoothing)
        how = {"derivatives": "smoothing spline", "smoothing": r.smoothing,
               "lambda": [None if v is None else float(v) for v in lams]}
    orient = slice(pd, m) if m > pd else None
    path = PiecewisePolynomial(knots, coef, smoothness=2, kind="file", orientation_rows=orient,
                               info={"file": Path(r.path).name, "space": r.space, "samples": int(t.size), **how})
    _, v_end, _ = path.evaluate(float(np.nextafter(knots[-1], -np.inf)))
    path.info["end_speed"] = float(np.linalg.norm(v_end[:pd]))
    return path
