r"""Output constraints of the paper's controller: a prescribed-performance funnel or a barrier
Lyapunov bound on each task axis' error (``controller.constraints``).

Both keep the structure of Section V: the filtered error is still :math:`r = \dot x_r - \dot x`, so
the r-loop :math:`D_x\dot r + (C_x + K)r = \tilde W^T\Phi + \dots` and the weight laws (5.6)–(5.8)
are the paper's, and what Theorem 5.1 gives (V non-increasing, r bounded) still holds. What changes
is how the task error enters ẋ_r (the funnel) or F_x (the barrier). Λ must be diagonal (one rate
:math:`\lambda_i` per axis). Axes left out of ``axes`` keep the paper's :math:`\dot x_r = \dot x_d + \lambda_i e_i`.

**Funnel** (prescribed performance; Bechlioulis & Rovithakis, "Robust adaptive control of feedback
linearizable MIMO nonlinear systems with prescribed performance", *IEEE TAC* 53(9), 2008). The
performance function

.. math:: \rho_i(t) = (\rho_{0,i} - \rho_{\infty,i})\,e^{-\ell_i t} + \rho_{\infty,i}

bounds the error, :math:`|e_i(t)| < \rho_i(t)`. With the normalised error :math:`\xi_i = e_i/\rho_i`
and the transformed error :math:`\varepsilon_i = T(\xi_i) = \xi_i/(1 - \xi_i^2)` (a smooth, odd, strictly
increasing bijection :math:`(-1,1)\to\mathbb R` with :math:`T'(0) = 1`, as the paper above asks of T),
the reference velocity is

.. math:: \dot x_{r,i} = \dot x_{d,i} - \dot\rho_i\,\xi_i + \lambda_i\,\rho_i\,\varepsilon_i ,

so that :math:`r_i = \rho_i(\dot\xi_i + \lambda_i\varepsilon_i)`, i.e.

.. math:: \dot\xi_i = -\lambda_i\,T(\xi_i) + r_i/\rho_i .

Near zero this is the paper's :math:`\dot x_r = \dot x_d + \Lambda e`. Its acceleration needs no
measured acceleration: :math:`\ddot x_{r,i} = \ddot x_{d,i} - \ddot\rho_i\xi_i - \dot\rho_i\dot\xi_i
+ \lambda_i(\dot\rho_i\varepsilon_i + \rho_i T'(\xi_i)\dot\xi_i)` with
:math:`\dot\xi_i = (\dot e_i - \dot\rho_i\xi_i)/\rho_i`. **Guarantee**: while :math:`|r_i(t)|/\rho_i(t) \le \bar s_i`, the right-hand side is negative for
:math:`\xi_i > T^{-1}(\bar s_i/\lambda_i)`, so

.. math:: |\xi_i(t)| \le \max\big(|\xi_i(0)|,\ T^{-1}(\bar s_i/\lambda_i)\big) < 1 ,

the error never reaches the funnel; Theorem 5.1 bounds r (:math:`\tfrac12 r^TD_xr \le V(0)`), and
:math:`\bar s_i \le \bar r/\rho_{\infty,i}`. T is rational rather than the artanh often used: artanh
grows only logarithmically, so pushing back a given :math:`r/\rho` takes :math:`1 - |\xi|` exponentially small
(at :math:`r/\rho = 25\lambda`, :math:`1 - \xi \approx 10^{-22}`: no fixed-step integrator or sampled loop keeps
that), where :math:`T^{-1}(25) = 0.98`. Assumed:
the start inside the funnel (checked before the run), the torque the law asks for available (it
grows as :math:`\xi\to\pm1`; with actuator saturation the guarantee is lost and violations are
counted, not prevented), continuous time (a sampled controller can step past the edge: the margins
include the funnel's linearised gain :math:`\lambda_iT'(\xi)` at :math:`|\xi| = 0.9`).

**Barrier** (the log barrier Lyapunov function of Tee, Ge & Tay, "Barrier Lyapunov functions for
the control of output-constrained nonlinear systems", *Automatica* 45(4), 2009). With a constant
bound :math:`k_{b,i}` and gain :math:`c` [J],

.. math:: V_b = \sum_i \frac{c}{2}\ln\frac{k_{b,i}^2}{k_{b,i}^2 - e_i^2},\qquad
          F_x \mathrel{+}= \nu,\quad \nu_i = c\,\frac{e_i}{k_{b,i}^2 - e_i^2},

with the paper's :math:`\dot x_r = \dot x_d + \Lambda e`. Since :math:`\dot e_i = r_i - \lambda_i e_i`,
:math:`\dot V_b = \sum_i \nu_i r_i - c\lambda_i e_i^2/(k_{b,i}^2 - e_i^2)`, and ν in F_x enters the
r-loop as :math:`-r^T\nu`, which cancels the first sum. For the V of (5.9) plus :math:`V_b`:

.. math:: \dot V = -r^TKr - k_s r^Ts(r) - \sum_i c\,\lambda_i\,\frac{e_i^2}{k_{b,i}^2 - e_i^2} \le 0

(when the networks represent the arm exactly; otherwise the bound of Theorem 5.1 with
:math:`V_b` in V). V bounded keeps :math:`V_b` finite, hence :math:`|e_i| < k_{b,i}` for all t.
The log form is chosen over the tan form (Jin, 2016) because it is the cited paper's, its terms are
rational (no trigonometric functions in a 1 kHz loop), and its :math:`V_b` is what the test checks.

Numerically both transformations are evaluated with :math:`|\xi_i|` clipped to
:data:`XI_CLIP` (a sampled or noisy measurement can land past the edge); in the clipped region the
transformation's rate is zero. A run counts the samples where the true error is outside
(``bound_violations``).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["TaskFunnel", "TaskBarrier", "XI_CLIP", "KINDS", "from_config", "transform", "transform_rate",
           "transform_inverse"]

#: the largest |ξ| the transformations are evaluated at
XI_CLIP = 1.0 - 1e-6
KINDS = ("funnel", "barrier")


def transform(xi):
    r"""The error transformation :math:`T(\xi) = \xi/(1 - \xi^2)` (module docstring)."""
    return xi / (1.0 - xi * xi)


def transform_rate(xi):
    r""":math:`T'(\xi) = (1 + \xi^2)/(1 - \xi^2)^2`."""
    d = 1.0 - xi * xi
    return (1.0 + xi * xi) / (d * d)


def transform_inverse(y):
    r""":math:`T^{-1}(y) = 2y/(1 + \sqrt{1 + 4y^2})`, in (−1, 1)."""
    y = np.asarray(y, dtype=float)
    return 2.0 * y / (1.0 + np.sqrt(1.0 + 4.0 * y * y))


def _per_axis(field: str, value, m: int, axes) -> np.ndarray:
    """One value, or one per constrained axis, as an array over all m axes (inf where unconstrained)."""
    v = np.asarray(value, dtype=float)
    k = len(axes)
    if v.ndim == 0:
        v = np.full(k, float(v))
    elif v.shape != (k,):
        raise ConfigError(field, f"expected one value or one per constrained axis ({k}), got {v.size}")
    if not np.all(np.isfinite(v) & (v > 0)):
        raise ConfigError(field, f"must be finite and > 0, got {v.tolist()}")
    out = np.full(m, np.inf)
    out[list(axes)] = v
    return out


def _axes(axes, m: int) -> tuple[int, ...]:
    if axes is None:
        return tuple(range(m))
    out = tuple(int(a) for a in axes)
    for i, a in enumerate(out):
        if not 0 <= a < m:
            raise ConfigError(f"controller.constraints.axes.{i}", f"task axis {a} does not exist: the task has {m}"
                              f" axes (0…{m - 1})")
    if len(set(out)) != len(out):
        raise ConfigError("controller.constraints.axes", f"an axis is named twice: {list(out)}")
    if not out:
        raise ConfigError("controller.constraints.axes", "name at least one task axis")
    return out


def _diag_lambda(Lambda) -> np.ndarray:
    L = np.asarray(Lambda, dtype=float)
    if not np.allclose(L, np.diag(np.diag(L)), rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(L).max()))):
        raise ConfigError("controller.Lambda", "constraints need a diagonal Λ (one rate per task axis), got a full matrix")
    return np.diag(L).copy()


class _Constraint:
    kind = ""

    def __init__(self, m: int, axes, enforce: bool):
        self.m = int(m)
        self.axes = _axes(axes, self.m)
        self.mask = np.zeros(self.m, dtype=bool)
        self.mask[list(self.axes)] = True
        self.enforce = bool(enforce)

    def normalized(self, t: float, e) -> np.ndarray:
        """ξ = e/ρ(t) per axis (0 on unconstrained axes): inside the bound while |ξ| < 1."""
        rho = self.bound(t)[0]
        return np.where(self.mask, np.asarray(e, float) / rho, 0.0)

    def bounds(self, ts) -> np.ndarray:
        """The bound at each time of ``ts``, (len(ts), m), NaN on free axes: the ``bound`` signal of a run whose
        loop does not record it (the compiled loops)."""
        out = np.array([self.bound(float(t))[0] for t in np.asarray(ts, float)]).reshape(-1, self.m)
        return np.where(np.isinf(out), np.nan, out)

    def check_start(self, e0) -> None:
        """Refuse (one line, naming the axis) a start whose task error is not inside the bound."""
        rho = self.bound(0.0)[0]
        for i in self.axes:
            if not abs(float(e0[i])) < rho[i]:
                raise ConfigError(self.start_field, f"the start's task error on axis {i} is {float(e0[i]):.4g},"
                                  f" outside the {self.kind} ±{rho[i]:.4g}: widen it or start on the path")


class TaskFunnel(_Constraint):
    """Prescribed-performance funnel ρ(t) per task axis (module docstring)."""

    kind = "funnel"
    start_field = "controller.constraints.rho_0"

    def __init__(self, m: int, rho_0, rho_inf, rate, *, axes=None, rearm_at=(), enforce: bool = True):
        super().__init__(m, axes, enforce)
        self.rho_0 = _per_axis("controller.constraints.rho_0", rho_0, self.m, self.axes)
        self.rho_inf = _per_axis("controller.constraints.rho_inf", rho_inf, self.m, self.axes)
        self.rate = _per_axis("controller.constraints.rate", rate, self.m, self.axes)
        for i in self.axes:
            if not self.rho_inf[i] < self.rho_0[i]:
                raise ConfigError("controller.constraints.rho_inf", f"axis {i}: ρ∞ = {self.rho_inf[i]:g} must be below"
                                  f" ρ₀ = {self.rho_0[i]:g} (a constant bound is kind = \"barrier\")")
        self._rinf = np.where(self.mask, self.rho_inf, 0.0)
        self._d = np.where(self.mask, self.rho_0, 0.0) - self._rinf
        self._rate = np.where(self.mask, self.rate, 0.0)
        times = np.asarray(sorted(float(t) for t in rearm_at), dtype=float)
        if times.size and not np.all(np.isfinite(times) & (times > 0)):
            raise ConfigError("controller.constraints.rearm", f"re-arm times must be finite and > 0, got {times.tolist()}")
        self.rearm_at = times

    def bound(self, t: float):
        """``(ρ, ρ̇, ρ̈)`` at time t (inf, 0, 0 on unconstrained axes); re-armed at each ``rearm_at`` time."""
        k = int(np.searchsorted(self.rearm_at, t, side="right"))
        t0 = self.rearm_at[k - 1] if k else 0.0
        d, rinf, rate = self._d, self._rinf, self._rate  # 0 on free axes (no inf − inf)
        ex = np.exp(-rate * (t - t0))
        rho = np.where(self.mask, d * ex + rinf, np.inf)
        return rho, -rate * d * ex, rate * rate * d * ex

    def shape(self, t, e, edot, v_d, a_d, lam):
        """``(ẋ_r, ẍ_r, ν)``: the funnel's reference velocity and acceleration, and no extra force."""
        rho, rd, rdd = self.bound(t)
        xr_dot = v_d + lam * e
        xr_ddot = a_d + lam * edot
        if not self.enforce:
            return xr_dot, xr_ddot, None
        c = self.mask
        xi_raw = e[c] / rho[c]
        xi = np.clip(xi_raw, -XI_CLIP, XI_CLIP)
        inside = np.abs(xi_raw) <= XI_CLIP
        eps = transform(xi)
        xid = (edot[c] - rd[c] * xi) / rho[c]
        eps_d = np.where(inside, transform_rate(xi) * xid, 0.0)
        L = lam[c]
        xr_dot[c] = v_d[c] - rd[c] * xi + L * rho[c] * eps
        xr_ddot[c] = a_d[c] - rdd[c] * xi - rd[c] * xid + L * (rd[c] * eps + rho[c] * eps_d)
        return xr_dot, xr_ddot, None

    def describe(self) -> dict:
        ax = list(self.axes)
        return {"kind": "funnel", "axes": ax, "rho_0": self.rho_0[ax].tolist(), "rho_inf": self.rho_inf[ax].tolist(),
                "rate": self.rate[ax].tolist(), "rearm_at": self.rearm_at.tolist(), "enforce": self.enforce}


class TaskBarrier(_Constraint):
    """Log barrier Lyapunov bound |e_i| < k_b,i (module docstring)."""

    kind = "barrier"
    start_field = "controller.constraints.k_b"

    def __init__(self, m: int, k_b, gain: float, *, axes=None, enforce: bool = True):
        super().__init__(m, axes, enforce)
        self.k_b = _per_axis("controller.constraints.k_b", k_b, self.m, self.axes)
        if not (np.isfinite(gain) and gain > 0):
            raise ConfigError("controller.constraints.gain", f"must be finite and > 0, got {gain}")
        self.gain = float(gain)

    def bound(self, t: float):
        return self.k_b.copy(), np.zeros(self.m), np.zeros(self.m)

    def _clipped(self, e):
        c = self.mask
        kb = self.k_b[c]
        ec = np.clip(e[c], -XI_CLIP * kb, XI_CLIP * kb)
        return c, kb, ec

    def shape(self, t, e, edot, v_d, a_d, lam):
        """``(ẋ_r, ẍ_r, ν)``: the paper's ẋ_r, ẍ_r and the barrier force ν = c e/(k_b² − e²)."""
        xr_dot = v_d + lam * e
        xr_ddot = a_d + lam * edot
        if not self.enforce:
            return xr_dot, xr_ddot, None
        c, kb, ec = self._clipped(e)
        nu = np.zeros(self.m)
        nu[c] = self.gain * ec / (kb * kb - ec * ec)
        return xr_dot, xr_ddot, nu

    def lyapunov(self, e) -> float:
        """:math:`V_b = \\sum_i (c/2)\\ln(k_b^2/(k_b^2 - e_i^2))`."""
        c, kb, ec = self._clipped(np.asarray(e, float))
        return float(0.5 * self.gain * np.sum(np.log(kb * kb / (kb * kb - ec * ec))))

    def dissipation(self, e, lam) -> float:
        """:math:`\\sum_i c\\lambda_i e_i^2/(k_b^2 - e_i^2)`, the barrier's part of −V̇."""
        c, kb, ec = self._clipped(np.asarray(e, float))
        return float(self.gain * np.sum(np.asarray(lam, float)[c] * ec * ec / (kb * kb - ec * ec)))

    def describe(self) -> dict:
        ax = list(self.axes)
        return {"kind": "barrier", "axes": ax, "k_b": self.k_b[ax].tolist(), "gain": self.gain, "enforce": self.enforce}


def from_config(cc, m: int, *, rearm_at=()):
    """The constraint of a ``controller.constraints`` table (None when unset)."""
    if cc is None:
        return None
    if cc.kind == "funnel":
        return TaskFunnel(m, cc.rho_0, cc.rho_inf, cc.rate, axes=cc.axes,
                          rearm_at=rearm_at if cc.rearm else (), enforce=cc.enforce)
    return TaskBarrier(m, cc.k_b, cc.gain, axes=cc.axes, enforce=cc.enforce)
