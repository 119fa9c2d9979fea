r"""Fixed-step integration.

:func:`rk4_step` is the classical fourth-order Runge–Kutta step; its global error
is :math:`O(h^4)` for smooth right-hand sides (tested on a problem with a known
solution). :func:`step_count` splits an interval into equal steps no longer than
``dt`` so that an interval's end (an event time) is hit exactly.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rk4_step", "step_count", "integrate_fixed"]


def rk4_step(f, t: float, y: np.ndarray, h: float) -> np.ndarray:
    """One classical RK4 step of ``y' = f(t, y)`` from ``t`` to ``t + h``."""
    k1 = f(t, y)
    k2 = f(t + 0.5 * h, y + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, y + 0.5 * h * k2)
    k4 = f(t + h, y + h * k3)
    return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def step_count(t0: float, t1: float, dt: float) -> int:
    """Number of equal steps of length ≤ ``dt`` covering ``[t0, t1]`` (tolerant to round-off)."""
    return max(1, math.ceil((t1 - t0) / dt - 1e-9))


def integrate_fixed(f, t0: float, y0, t1: float, dt: float) -> np.ndarray:
    """Integrate with RK4 from ``t0`` to exactly ``t1``; returns ``y(t1)``."""
    n = step_count(t0, t1, dt)
    h = (t1 - t0) / n
    y = np.asarray(y0, dtype=float)
    for i in range(n):
        y = rk4_step(f, t0 + i * h, y, h)
    return y
