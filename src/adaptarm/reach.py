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

import numpy as np

from .errors import ConfigError

__all__ = ["check_reachable", "REACH_SAMPLES", "REACH_MAX_COND", "REACH_TOL"]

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


def check_reachable(kin, reference, q0, t_final: float, *, samples: int = REACH_SAMPLES,
                    max_cond: float = REACH_MAX_COND, tol: float = REACH_TOL) -> dict:
    """Refuse a reference that leaves the workspace or passes near a singularity (module docstring).

    Returns ``{"max_residual", "max_cond", "samples"}`` when the reference is fine.
    """
    q = np.asarray(q0, dtype=float).copy()
    worst_res, worst_cond = 0.0, 0.0
    wt, wp = reference.waypoints() if hasattr(reference, "waypoints") else (np.zeros(0), None)
    ts = np.linspace(0.0, float(t_final), int(samples))
    ts = np.unique(np.concatenate([ts, wt[(wt >= 0) & (wt <= t_final)]]))  # every waypoint is a sample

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

    vlim = np.asarray(kin.velocity_limits(), dtype=float) if hasattr(kin, "velocity_limits") else None
    names = getattr(kin, "joint_names", None)
    worst_rate = 0.0
    with np.errstate(all="ignore"):
        for t in ts:
            x_d, v_d, _ = (np.asarray(a, dtype=float) for a in reference.evaluate(float(t)))
            q, res = _solve(kin, x_d, q, tol=tol)
            if not np.isfinite(res) or res > tol:
                raise ConfigError("reference", f"x_d(t={t:.3g} s) = {_fmt(x_d)}{where(t)} is outside the arm's workspace"
                                  f" (the closest pose found is {res:.3g} away); set reference.check_reach = false to"
                                  " run anyway")
            J = kin.jacobian(q)
            c = float(np.linalg.cond(J)) if J.shape[0] == J.shape[1] else float(np.linalg.cond(J @ J.T)) ** 0.5
            if not np.isfinite(c) or c > max_cond:
                raise ConfigError("reference", f"x_d(t={t:.3g} s) = {_fmt(x_d)}{where(t)} is reached only near a"
                                  f" singularity (cond(J) = {c:.3g} > {max_cond:g}); set reference.check_reach = false"
                                  " to run anyway")
            worst_res, worst_cond = max(worst_res, res), max(worst_cond, c)
            if vlim is not None and np.any(np.isfinite(vlim)):
                # the least-norm joint rates that give ẋ_d (a square arm's only ones)
                qd = np.linalg.lstsq(J, v_d, rcond=None)[0]
                ratio = np.abs(qd) / vlim
                j = int(np.argmax(ratio))
                worst_rate = max(worst_rate, float(ratio[j]))
                if ratio[j] > 1.0:
                    name = names[j] if names is not None else f"joint {j + 1}"
                    raise ConfigError("reference", f"x_d(t={t:.3g} s){where(t)} needs {name} to move at"
                                      f" {abs(qd[j]):.3g} rad/s, above its velocity limit {vlim[j]:.3g} rad/s (the"
                                      " robot file's): slow the path, or set reference.check_reach = false")
    return {"max_residual": worst_res, "max_cond": worst_cond, "samples": int(ts.size),
            "max_velocity_ratio": worst_rate}


def follow_reference(kin, reference, q0, t_final: float, samples: int = 50):
    """Joint positions along the reference by the same damped least squares: ``(t, q)`` arrays of
    ``samples`` rows, each solve started from the previous one (for checks that need the arm's
    configuration along the path, e.g. :mod:`adaptarm.stability`)."""
    q = np.asarray(q0, dtype=float).copy()
    ts = np.linspace(0.0, float(t_final), int(samples))
    out = np.empty((ts.size, q.size))
    with np.errstate(all="ignore"):
        for i, t in enumerate(ts):
            q, _ = _solve(kin, np.asarray(reference.evaluate(float(t))[0], dtype=float), q)
            out[i] = q
    return ts, out

