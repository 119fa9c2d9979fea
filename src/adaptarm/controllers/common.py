"""Pieces shared by the task-space controllers: tracking errors (eq. 5.1–5.3) and a NaN output."""

from __future__ import annotations

import numpy as np

from .._checks import gain_matrix
from ..errors import ConfigError


def tracking_signals(kinematics, Lambda, q, qd, ref):
    """``x, J, ẋ, e, ẋ_r, r, ẍ_r`` (eq. 5.1–5.3, ẍ_r = ẍ_d + Λė) from the controller's kinematics."""
    x_d, v_d, a_d = ref
    x = kinematics.forward_kinematics(q)
    J = kinematics.jacobian(q)
    xdot = J @ qd
    e = x_d - x
    xr_dot = v_d + Lambda @ e
    r = xr_dot - xdot
    xr_ddot = a_d + Lambda @ (v_d - xdot)
    return x, J, xdot, e, xr_dot, r, xr_ddot


def square_task(kinematics, field: str = "robot.task"):
    n, m = int(kinematics.n_joints), int(kinematics.task_dim)
    if m != n:
        raise ConfigError(field, f"this controller needs a square Jacobian, but the task is {m}-D on {n} joints")
    return n, m


def task_shape(kinematics, field: str = "robot.task"):
    """``(n, m)`` for a task of at most n rows (n > m: a redundant arm, with a null-space term)."""
    n, m = int(kinematics.n_joints), int(kinematics.task_dim)
    if m > n:
        raise ConfigError(field, f"the task is {m}-D but the arm has only {n} joints: choose a task of at most"
                          f" {n} dimensions")
    return n, m


def check_null_space(null_space, n: int, m: int):
    """The null-space term a controller keeps: ``None`` for a square task (N = 0), else the one given."""
    if null_space is None or m == n:
        return None
    if int(null_space.n) != n:
        raise ConfigError("controller.null_space.posture", f"expected {n} joint values, got {null_space.n}")
    return null_space


def null_torque(null_space, q, qd, J):
    """:math:`N^T\tau_0`, or zero without a null-space term."""
    return 0.0 if null_space is None else null_space.torque(q, qd, J)


def gains(K, Lambda, m):
    return gain_matrix("controller.K", K, m, field=True), gain_matrix("controller.Lambda", Lambda, m, field=True)


def nan_matrix(m):
    return np.full((m, m), np.nan)
