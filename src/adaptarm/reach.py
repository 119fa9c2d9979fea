r"""Is a reference inside the arm's workspace? Checked before a run, not discovered after it.

:func:`check_reachable` samples the reference over the horizon and follows it with damped
least-squares inverse kinematics from the start configuration (each sample warm-started from
the last, so the arm's branch is kept), on the *plant's* kinematics:

.. math:: \Delta q = J^T (J J^T + \lambda^2 I)^{-1} (x_d - x(q)),

with :math:`\lambda` adapted Levenberg–Marquardt style. A sample whose residual stays above the
tolerance is outside the workspace; a sample reached only where :math:`\operatorname{cond}(J)`
exceeds ``max_cond`` passes (too near) a singularity, where the task-space controller's gains
blow up. Either is a one-line :class:`~adaptarm.errors.ConfigError` naming ``reference`` and the
time and point; ``reference.check_reach = false`` turns the check off for studies that leave the
workspace on purpose.

Where the robot file gives joint velocity limits (``velocity_limits()``), the least-norm joint rates
:math:`\dot q = J^+\dot x_d` along the path are checked against them in the same walk — for a
square arm the only rates that track the path, for a redundant one the smallest in norm.

This is a numerical check, not a proof: a point the local solver cannot reach from the previous
sample (across a workspace hole) is reported as unreachable — which, for a tracking controller
that starts at q0 and follows the path continuously, is the right answer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .errors import ConfigError

__all__ = ["Walk", "walk_reference", "check_reachable", "REACH_SAMPLES", "REACH_MAX_COND", "REACH_TOL"]

REACH_SAMPLES = 200
REACH_MAX_COND = 1e4
REACH_TOL = 1e-4


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in np.asarray(x, float)) + "]"


def _solve(kin, x_d, q, iters: int = 60, tol: float = REACH_TOL):
    """Damped least squares from ``q``; returns ``(q, residual norm)``."""
    lam = 1e-3
    err = x_d - kin.forward_kinematics(q)
    res = float(np.linalg.norm(err))
    for _ in range(iters):
        if res <= tol * 1e-2:
            break
        J = kin.jacobian(q)
        m = J.shape[0]
        dq = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(m), err)
        step = np.linalg.norm(dq)
        if step > 0.5:  # keep steps small enough to stay on the arm's branch
            dq *= 0.5 / step
        q_new = q + dq
        err_new = x_d - kin.forward_kinematics(q_new)
        res_new = float(np.linalg.norm(err_new))
        if res_new < res:
            q, err, res = q_new, err_new, res_new
            lam = max(lam * 0.3, 1e-9)
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return q, res


class Walk(NamedTuple):
    """The arm along a reference (:func:`walk_reference`): at each sample time ``t`` the joint positions ``q``
    the damped least squares reached, the task residual left, cond(J) there, and ``qd`` the least-norm joint
    rates that give ẋ_d (computed where the robot file gives velocity limits, NaN otherwise); ``J`` the task
    Jacobian at each ``q`` (what cond(J) was taken of; the pre-run margins read it)."""

    t: np.ndarray
    q: np.ndarray
    residual: np.ndarray
    cond: np.ndarray
    qd: np.ndarray
    J: np.ndarray


def _sample_times(reference, t_final: float, samples: int):
    ts = np.linspace(0.0, float(t_final), int(samples))
    wt = reference.waypoints()[0] if hasattr(reference, "waypoints") else np.zeros(0)
    return np.unique(np.concatenate([ts, wt[(wt >= 0) & (wt <= t_final)]]))  # every waypoint is a sample


def walk_reference(kin, reference, q0, t_final: float, *, samples: int = REACH_SAMPLES, tol: float = REACH_TOL) -> Walk:
    """Follow the reference from ``q0`` by damped least squares (module docstring) at ``samples`` times over the
    horizon and every waypoint, each solve warm-started from the last: the one walk that reachability
    (:func:`check_reachable`) and the pre-run margins (:class:`adaptarm.stability.ReferenceWalk`) read."""
    q = np.asarray(q0, dtype=float).copy()
    ts = _sample_times(reference, t_final, samples)
    N = ts.size
    qs, res, cond, qds = np.empty((N, q.size)), np.empty(N), np.empty(N), np.full((N, q.size), np.nan)
    Js = np.empty((N, int(kin.task_dim), q.size))
    limited = _velocity_limits(kin) is not None
    with np.errstate(all="ignore"):
        for i, t in enumerate(ts):
            x_d, v_d, _ = (np.asarray(a, dtype=float) for a in reference.evaluate(float(t)))
            q, res[i] = _solve(kin, x_d, q, tol=tol)
            qs[i] = q
            J = Js[i] = kin.jacobian(q)
            cond[i] = float(np.linalg.cond(J)) if J.shape[0] == J.shape[1] else float(np.linalg.cond(J @ J.T)) ** 0.5
            if limited:
                qds[i] = np.linalg.lstsq(J, v_d, rcond=None)[0]  # the least-norm joint rates that give ẋ_d
    return Walk(ts, qs, res, cond, qds, Js)


def _velocity_limits(kin):
    """The robot file's joint velocity limits, or None where it gives none."""
    vlim = np.asarray(kin.velocity_limits(), dtype=float) if hasattr(kin, "velocity_limits") else None
    return vlim if vlim is not None and np.any(np.isfinite(vlim)) else None


def check_reachable(kin, reference, q0, t_final: float, *, samples: int = REACH_SAMPLES,
                    max_cond: float = REACH_MAX_COND, tol: float = REACH_TOL, walk: Walk | None = None) -> dict:
    """Refuse a reference that leaves the workspace or passes near a singularity (module docstring), at the first
    sample of the walk (``walk``, or :func:`walk_reference` made here) that does.

    Returns ``{"max_residual", "max_cond", "samples", "max_velocity_ratio"}`` when the reference is fine.
    """
    w = walk_reference(kin, reference, q0, t_final, samples=samples, tol=tol) if walk is None else walk
    wt, wp = reference.waypoints() if hasattr(reference, "waypoints") else (np.zeros(0), None)

    def where(t):
        """``"waypoint i [..] (t = …)"`` or ``"on the way to waypoint i [..] at t = …"``, for refusals."""
        if not wt.size:
            return ""
        i = int(np.searchsorted(wt, t - 1e-12))
        if i >= wt.size:
            return ""
        if abs(wt[i] - t) <= 1e-12:
            return f" (waypoint {i})"
        return f", on the way to waypoint {i} {_fmt(wp[i])} at t = {wt[i]:.4g} s"

    vlim = _velocity_limits(kin)
    names = getattr(kin, "joint_names", None)
    ratios = np.abs(w.qd) / vlim if vlim is not None else np.zeros((w.t.size, 0))
    for i, t in enumerate(w.t):
        res, c = float(w.residual[i]), float(w.cond[i])
        if not np.isfinite(res) or res > tol:
            x_d = np.asarray(reference.evaluate(float(t))[0], dtype=float)
            raise ConfigError("reference", f"x_d(t={t:.3g} s) = {_fmt(x_d)}{where(t)} is outside the arm's workspace"
                              f" (the closest pose found is {res:.3g} away); set reference.check_reach = false to"
                              " run anyway")
        if not np.isfinite(c) or c > max_cond:
            x_d = np.asarray(reference.evaluate(float(t))[0], dtype=float)
            raise ConfigError("reference", f"x_d(t={t:.3g} s) = {_fmt(x_d)}{where(t)} is reached only near a"
                              f" singularity (cond(J) = {c:.3g} > {max_cond:g}); set reference.check_reach = false"
                              " to run anyway")
        j = int(np.argmax(ratios[i])) if ratios.shape[1] else 0
        if ratios.shape[1] and ratios[i, j] > 1.0:
            name = names[j] if names is not None else f"joint {j + 1}"
            raise ConfigError("reference", f"x_d(t={t:.3g} s){where(t)} needs {name} to move at"
                              f" {abs(w.qd[i, j]):.3g} rad/s, above its velocity limit {vlim[j]:.3g} rad/s (the"
                              " robot file's): slow the path, or set reference.check_reach = false")
    return {"max_residual": float(np.max(w.residual)) if w.t.size else 0.0,
            "max_cond": float(np.max(w.cond)) if w.t.size else 0.0, "samples": int(w.t.size),
            "max_velocity_ratio": float(np.max(ratios, initial=0.0, where=np.isfinite(ratios)))}
