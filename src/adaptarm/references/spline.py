r"""``reference.type = "spline"``: a smooth path through waypoints, with holds, time scaling and orientation.

**Which spline, and why.** Between holds the path is the *quintic* interpolating spline through the
waypoints (``scipy.interpolate.make_interp_spline``, k = 5) with zero velocity and zero acceleration
at both ends. It is C⁴ inside a piece, passes through every waypoint at its time without stopping,
and — because both end derivatives vanish — a piece starts from rest, joins a hold and leaves it
with :math:`\ddot x_d` continuous: the whole path is C² (a clamped *cubic* has zero end velocity but
not zero end acceleration, so ẍ_d would jump at every hold and at the start). Two waypoints give the
minimum-jerk segment. ``periodic = true`` closes the path back to its first waypoint with the
periodic quintic spline (C⁴ across the seam) and repeats it.

**Times.** Give ``times`` (the arrival time at each waypoint; a hold keeps the arm at waypoint i
from ``times[i]`` for ``hold[i]`` seconds, which must end before the next arrival), or leave them
out and they follow from the limits: segment durations in proportion to the distance (position
and, for a pose task, rotation angle), then one uniform time scaling — which scales velocities by
1/s and accelerations by 1/s² exactly — so that the peak ‖ẋ_d‖ and ‖ẍ_d‖ meet ``max_velocity`` and
``max_acceleration`` (peaks sampled 64 times per interval, then 1 % margin). With ``duration`` the
scaling must fit in it: limits it cannot meet are refused, naming what the path would need.

**Orientation** (pose tasks): each waypoint's last three coordinates are the task's own orientation
coordinates, the rotation vector relative to the start rotation; or give ``quaternions``
([w, x, y, z], the base frame) and only the positions in ``points``. The quintic runs in those log
coordinates, so e = 0 on the path exactly (:mod:`adaptarm.references.piecewise`). Quaternions
within 1e-3 of unit norm are normalised; farther ones are refused (a typo is not a rotation).
Consecutive orientations (nearly) half a turn apart are refused — which way to turn is ambiguous —
and so are orientations within 3° of a half turn from the start, where the coordinates are singular.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, ShapeError
from .base import ReferenceContext, reference_kind
from .piecewise import PiecewisePolynomial, bspline_table

__all__ = ["quintic_path", "spline_reference", "build_spline", "orientation_coordinates"]

#: the largest rotation (rad) a pose waypoint may be from the start: log coordinates are singular at π
MAX_ROTATION = np.pi - np.deg2rad(3.0)
#: consecutive orientations closer than this to a half turn apart are ambiguous
HALF_TURN_MARGIN = np.deg2rad(3.0)
_F = "reference"


def _zeros_bc(m):
    z = np.zeros(m)
    return ([(1, z), (2, z)], [(1, z), (2, z)])


def _piece(t, y):
    """``(knots, coef)`` of the clamped quintic through ``y`` at ``t``."""
    from scipy.interpolate import make_interp_spline

    spl = make_interp_spline(t, y, k=5, bc_type=_zeros_bc(y.shape[1]))
    return bspline_table(spl, t[0], t[-1])


def _constant(t0, t1, y, order):
    coef = np.zeros((1, order, y.size))
    coef[0, -1] = y
    return np.array([t0, t1]), coef


def quintic_path(times, points, hold=None, periodic: bool = False):
    """``(knots, coef)`` of the module's spline: ``times`` (N,), ``points`` (N, m), ``hold`` (N,) seconds."""
    t = np.asarray(times, dtype=float)
    p = np.asarray(points, dtype=float)
    if periodic:
        from scipy.interpolate import make_interp_spline

        closed = np.vstack([p[:-1], p[:1]]) if np.allclose(p[-1], p[0]) else None
        if closed is None:
            raise ValueError("periodic path needs the closing waypoint")
        spl = make_interp_spline(t, closed, k=5, bc_type="periodic")
        return bspline_table(spl, t[0], t[-1])
    hold = np.zeros(t.size) if hold is None else np.asarray(hold, dtype=float)
    cuts = [0] + [i for i in range(1, t.size - 1) if hold[i] > 0] + [t.size - 1]
    parts = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if hold[a] > 0:  # at waypoint a from its time for hold[a] seconds, then on
            parts.append(_constant(t[a], t[a] + hold[a], p[a], 6))
        tt = t[a:b + 1].copy()
        tt[0] += hold[a]
        parts.append(_piece(tt, p[a:b + 1]))
    knots = np.concatenate([parts[0][0]] + [k[1:] for k, _ in parts[1:]])
    coef = np.concatenate([c for _, c in parts])
    return knots, coef


def spline_reference(times, points, hold=None, periodic: bool = False) -> PiecewisePolynomial:
    """The module's quintic through ``points`` (N, m) at ``times`` (N,), as a reference: holds (N,)
    in seconds, ``periodic`` to close the path (its last point must repeat the first)."""
    t = np.asarray(times, dtype=float)
    p = np.asarray(points, dtype=float)
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.size or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ShapeError("times, points: need N ≥ 2 strictly increasing times and an (N, m) array of points")
    knots, coef = quintic_path(t, p, hold, periodic)
    return PiecewisePolynomial(knots, coef, periodic=periodic, waypoint_times=t, waypoint_points=p, kind="spline")


def _unit_quaternion(qv, i):
    q = np.asarray(qv, dtype=float)
    nrm = float(np.linalg.norm(q))
    if not np.isfinite(nrm) or abs(nrm - 1.0) > 1e-3:
        raise ConfigError(f"{_F}.quaternions.{i}", f"waypoint {i}'s quaternion has norm {nrm:.6g}, not 1 (give [w, x, y,"
                          " z] of unit norm; within 1e-3 of 1 it is normalised)")
    return q / nrm


def orientation_coordinates(quaternions, R0) -> np.ndarray:
    """Rotation vectors φ_i = log(R0ᵀ R_i) of quaternions [w, x, y, z], checked (module docstring)."""
    from scipy.spatial.transform import Rotation

    base = Rotation.from_matrix(np.asarray(R0, dtype=float).T)
    rots = [Rotation.from_quat(_unit_quaternion(q, i), scalar_first=True) for i, q in enumerate(quaternions)]
    out = np.array([(base * r).as_rotvec() for r in rots])
    return out


def _check_orientations(phi, first: int = 0):
    from scipy.spatial.transform import Rotation

    for i, f in enumerate(phi):
        ang = float(np.linalg.norm(f))
        if ang > MAX_ROTATION:
            raise ConfigError(f"{_F}.points", f"waypoint {first + i}'s orientation is {np.rad2deg(ang):.1f}° from the"
                              " start rotation: the pose task's coordinates are singular at 180°; keep every waypoint"
                              " within 177° of the start")
    for i in range(len(phi) - 1):
        rel = Rotation.from_rotvec(phi[i]).inv() * Rotation.from_rotvec(phi[i + 1])
        ang = float(np.linalg.norm(rel.as_rotvec()))
        if ang > np.pi - HALF_TURN_MARGIN:
            raise ConfigError(f"{_F}.points", f"waypoints {first + i} and {first + i + 1} are {np.rad2deg(ang):.1f}°"
                              " apart: half a turn is ambiguous (which way to turn?); add a waypoint between them")


def _auto_durations(pts, pos_rows, vmax, amax, wmax, alpha):
    """Segment durations in proportion to distance (a rest-to-rest quintic needs ~1.875·d/v_peak)."""
    d = []
    for a, b in zip(pts[:-1], pts[1:]):
        dp = float(np.linalg.norm((b - a)[pos_rows]))
        dr = float(np.linalg.norm((b - a)[pos_rows.stop:])) if pos_rows.stop < pts.shape[1] else 0.0
        cands = [1.875 * dp / vmax if vmax else dp, 1.875 * dr / wmax if wmax else dr]
        if amax:
            cands.append(np.sqrt(5.8 * dp / amax))
        if alpha:
            cands.append(np.sqrt(5.8 * dr / alpha))
        d.append(max(cands))
    return np.array(d)


def build_spline_path(r, pts, pos_rows, orient) -> PiecewisePolynomial:
    """The path of a validated ``spline`` table through ``pts`` (N, m), times scaled if asked."""
    N = pts.shape[0]
    hold = np.zeros(N) if r.hold is None else np.asarray(r.hold, dtype=float)
    if r.hold is not None and len(r.hold) != N:
        raise ConfigError(f"{_F}.hold", f"give one hold time per waypoint ({N}), got {len(r.hold)}")
    if r.periodic and np.any(hold > 0):
        raise ConfigError(f"{_F}.hold", "a periodic path does not stop: holds need periodic = false")
    if r.periodic:
        pts = np.vstack([pts, pts[:1]])
        hold = np.append(hold, 0.0)
    vmax, amax = r.max_velocity, r.max_acceleration
    wmax, alpha = r.max_angular_velocity, r.max_angular_acceleration
    limited = any(v is not None for v in (vmax, amax, wmax, alpha))
    if r.times is not None:
        want = pts.shape[0]
        if len(r.times) != want:
            extra = " (periodic: one more, the time the path is back at its first waypoint)" if r.periodic else ""
            raise ConfigError(f"{_F}.times", f"give one time per waypoint{extra}: {want}, got {len(r.times)}")
        times = np.asarray(r.times, dtype=float)
        bad = np.flatnonzero(np.diff(times) <= 0)
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"{_F}.times", f"times must be strictly increasing: waypoint {i + 1} at {times[i + 1]:g} s"
                              f" follows waypoint {i} at {times[i]:g} s")
        for i in range(N - 1):
            if hold[i] >= times[i + 1] - times[i]:
                raise ConfigError(f"{_F}.hold", f"the hold at waypoint {i} ({hold[i]:g} s) does not end before the"
                                  f" next arrival at {times[i + 1]:g} s")
        if r.duration is not None:
            raise ConfigError(f"{_F}.duration", "give times or a duration, not both")
    else:
        if not limited and r.duration is None:
            raise ConfigError(f"{_F}.times", "give the waypoints' times, a duration, or velocity/acceleration limits"
                              " to scale them")
        same = [i for i in range(pts.shape[0] - 1) if np.allclose(pts[i], pts[i + 1], atol=1e-12)]
        if same:
            raise ConfigError(f"{_F}.points", f"waypoints {same[0]} and {same[0] + 1} are the same point: to stop there,"
                              " give a hold")
        seg = _auto_durations(pts, pos_rows, vmax, amax, wmax, alpha)
        seg = np.maximum(seg, 1e-9)
        if r.duration is not None:
            free = r.duration - float(np.sum(hold))
            if free <= 0:
                raise ConfigError(f"{_F}.duration", f"the holds ({np.sum(hold):g} s) leave no time to move in"
                                  f" {r.duration:g} s")
            seg = seg * free / seg.sum()
        times = np.concatenate([[0.0], np.cumsum(seg + hold[:-1])])
    knots, coef = quintic_path(times, pts, hold, r.periodic)
    path = PiecewisePolynomial(knots, coef, periodic=r.periodic, waypoint_times=times[:N], waypoint_points=pts[:N],
                               kind="spline", orientation_rows=orient,
                               info={"waypoints_given": N, "timed": "given" if r.times is not None else "scaled"})
    if limited:
        path = _meet_limits(r, path, times, pts, hold, N, orient)
    return path


def _meet_limits(r, path, times, pts, hold, N, orient):
    pk = path.peaks()
    checks = [("max_velocity", r.max_velocity, pk["position"]["velocity"], pk["position"]["velocity_t"], 1, "m/s"),
              ("max_acceleration", r.max_acceleration, pk["position"]["acceleration"],
               pk["position"]["acceleration_t"], 2, "m/s²")]
    if "orientation" in pk:
        o = pk["orientation"]
        checks += [("max_angular_velocity", r.max_angular_velocity, o["velocity"], o["velocity_t"], 1, "rad/s"),
                   ("max_angular_acceleration", r.max_angular_acceleration, o["acceleration"], o["acceleration_t"], 2,
                    "rad/s²")]
    need = [(name, lim, val, t, p, unit) for name, lim, val, t, p, unit in checks if lim is not None]
    # the uniform time scaling s that brings the most demanding limit to equality (v/s, a/s²)
    scale = max([(val / lim) ** (1.0 / p) for _, lim, val, _, p, _ in need]) if need else 1.0
    if r.times is not None:
        over = [(name, lim, val, t, unit) for name, lim, val, t, _, unit in need if val > lim * (1 + 1e-9)]
        if over:
            name, lim, val, t, unit = over[0]
            raise ConfigError(f"{_F}.{name}", f"the path at the given times needs {val:.4g} {unit} at t = {t:.4g} s,"
                              f" above the limit {lim:g} {unit}: leave times unset to scale them, or slow the path")
        return path
    if r.duration is not None:
        # the durations already fill the duration: a limit the path exceeds cannot be met in it
        if scale > 1.0 + 1e-9:
            name, lim, val, _, p, unit = max(need, key=lambda c: (c[2] / c[1]) ** (1.0 / c[4]))
            moving = r.duration - float(np.sum(hold))
            raise ConfigError(f"{_F}.{name}", f"no time scaling within duration {r.duration:g} s meets {name} = {lim:g}"
                              f" {unit} (the path needs {val:.4g} {unit}; it would take ≥"
                              f" {moving * scale + float(np.sum(hold)):.4g} s)")
        return path
    if not need:
        return path
    scale *= 1.01
    t0 = times[0]
    seg = np.diff(times) - hold[:-1]
    new = np.concatenate([[t0], t0 + np.cumsum(seg * scale + hold[:-1])])
    knots, coef = quintic_path(new, pts, hold, r.periodic)
    return PiecewisePolynomial(knots, coef, periodic=r.periodic, waypoint_times=new[:N], waypoint_points=pts[:N],
                               kind="spline", orientation_rows=orient,
                               info={"waypoints_given": N, "timed": "scaled", "time_scale": float(scale)})


@reference_kind("spline")
def build_spline(r, ctx: ReferenceContext) -> PiecewisePolynomial:
    m, pd = ctx.task_dim, ctx.position_dims
    pose = m > pd
    N = len(r.points)
    if N < 2:
        raise ConfigError(f"{_F}.points", f"a spline needs at least 2 waypoints, got {N}")
    if r.periodic and N < 3:
        raise ConfigError(f"{_F}.points", f"a periodic spline needs at least 3 waypoints, got {N}")
    want = pd if r.quaternions is not None else m
    for i, p in enumerate(r.points):
        if len(p) != want:
            what = f"{pd} positions (the quaternions give the orientation)" if r.quaternions is not None else \
                f"{m} coordinates"
            raise ConfigError(f"{_F}.points.{i}", f"waypoint {i} has {len(p)} values; the task is {m}-D: give {what}")
    pts = np.asarray(r.points, dtype=float)
    if r.quaternions is not None:
        if m - pd != 3:
            raise ConfigError(f"{_F}.quaternions", f"quaternions need a spatial pose task (6-D); the task is {m}-D")
        if len(r.quaternions) != N:
            raise ConfigError(f"{_F}.quaternions", f"give one quaternion per waypoint ({N}), got {len(r.quaternions)}")
        R0 = getattr(ctx.kinematics, "R0", np.eye(3))
        pts = np.hstack([pts, orientation_coordinates(r.quaternions, R0)])
        if r.origin == "start":
            raise ConfigError(f"{_F}.origin", "origin = \"start\" offsets every coordinate from the start pose; with"
                              " quaternions (absolute orientations) give origin = \"base\" and absolute positions")
    if r.origin == "start":
        pts = pts + np.asarray(ctx.x0, dtype=float)
    orient = slice(pd, m) if pose else None
    if m - pd == 3:
        _check_orientations(pts[:, pd:])
    return build_spline_path(r, pts, slice(0, pd), orient)
