r"""Sampled-data stability margins of the paper's controller, checked before a run.

A controller that runs every :math:`h` = ``control_dt`` under a zero-order hold, with its
adaptation advanced by forward Euler, is a discrete-time system, and gains that are stable in
continuous time stop being so when :math:`h` times a loop's rate passes a limit. Each factor
below is that product, computed along the reference (joint positions by damped least squares on
the plant's kinematics, :func:`adaptarm.reach.walk_reference`) from the *plant's* inertia —
the robot model's :math:`D(q)` plus the MuJoCo armature when the run sets one:

* **K** — the filtered-error loop :math:`D_x\dot r = -K r + \dots` held over one period gives
  :math:`r_{k+1} \approx (I - hD_x^{-1}K)\,r_k`, stable while

  .. math:: \rho_K = h\,\max_t \lambda_{\max}\big(D_x^{-1}(q(t))\,K\big) < 2,

  with :math:`D_x^{-1} = J D^{-1} J^T` (eq. 4.3; no :math:`J^{-1}` is formed).
* **Λ** — with the r-loop fast, :math:`\dot x` follows :math:`\dot x_r = \dot x_d + \Lambda e` held
  over a period: :math:`e_{k+1} \approx (I - h\Lambda)e_k`, so :math:`\rho_\Lambda = h\,\lambda_{\max}(\Lambda) < 2`.
* **Γ, Q, N** — by (5.6)–(5.8) the adaptation moves row k's force as
  :math:`\dot F_{x,k} = p_k r_k`, :math:`p_k = \sum_j \xi_{kj}^T\Gamma_k\xi_{kj}\ddot x_{rj}^2 +
  \sum_j\zeta_{kj}^TQ_k\zeta_{kj}\dot x_{rj}^2 + \eta_k^TN_k\eta_k` — an integral action on r. Per
  row, :math:`d\,\dot r = -K r - \int p\,r` under forward Euler has the characteristic polynomial
  :math:`z^2 - (2 - a)z + (1 - a + b)` with :math:`a = hK_{kk}/d`, :math:`b = h^2 p_k/d`; Jury's test
  gives stability iff :math:`b < a` (and :math:`2a - b < 4`, implied by the K margin): the
  inertia d cancels and

  .. math:: \rho_{\mathrm{adapt}} = h\,\max_{t,k} p_k(t) / K_{kk} < 1,

  with :math:`\dot x_r, \ddot x_r` taken as :math:`\dot x_d, \ddot x_d` along the reference (the
  transient from an initial error adds to them) and :math:`K_{kk}` the smallest eigenvalue of K
  for a full matrix.
* **σ-modification** — the leak alone is :math:`\hat w_{k+1} = (1 - h\sigma\gamma)\hat w_k`:
  :math:`\rho_\sigma = h\,\sigma\,\gamma_{\max} < 2` (past it the weights oscillate and run to
  infinity; well below it, a large σ just switches adaptation off).
* **e-modification** — the same with :math:`\nu\|r\|` for σ, evaluated at the initial
  :math:`\|r(0)\| = \|\dot x_d(0) + \Lambda e(0) - J\dot q_0\|` (the largest ‖r‖ of a run that
  converges is near its start): :math:`\rho_\nu = h\,\nu\|r(0)\|\gamma_{\max} < 2`.
* **augmentation filter** — :math:`\rho_a = h\lambda_a < 2`.
* **task-error bounds** (``controller.constraints``) — the funnel's transformed error linearised at
  :math:`|\xi| = 0.9` has the rate :math:`\lambda_iT'(\xi) = \lambda_i(1+\xi^2)/(1-\xi^2)^2`:
  :math:`50\,h\lambda_{\max} < 2`; the
  barrier's force is a spring of stiffness :math:`c(1+\xi^2)/((1-\xi^2)^2k_b^2)` there:
  :math:`h\sqrt{\lambda_{\max}(D_x^{-1})\,\cdot\,\text{stiffness}} < 2`; and the hold acts about h/2 late,
  so the arm lags the reference by :math:`|\dot x_d|h/2`: :math:`\max|\dot x_{d,i}|\,h/(2\rho_{\infty,i}) < 1`.

The limits are those of the linearised loops, so a factor near its limit is a warning (from 80 %
of it) and a factor past it is refused before the run; ``solver.stability_check = "warn"`` runs
anyway and ``"off"`` skips the check. Tests run loops just inside and just past the predicted
limits.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .references.base import evaluate_along

__all__ = ["Margin", "sampled_margins", "check_margins", "inverse_task_inertias", "largest_passing_gains",
           "continuous_margins", "reference_inertias", "RK4_LIMIT", "StabilityWarning", "WARN_FRACTION",
           "ReferenceWalk", "reference_walk", "pre_run_margins"]

#: A factor at or above this fraction of its limit is reported as a warning.
WARN_FRACTION = 0.8


class StabilityWarning(UserWarning):
    """A sampled-data margin is nearly used up."""


@dataclass(frozen=True)
class Margin:
    """One loop's factor, its limit, the config field that sets it, and where it is worst."""

    field: str
    what: str
    factor: float
    limit: float
    where: str = ""
    extra: dict = field(default_factory=dict)
    hint: str = ""  # a value that would pass, said with a refusal

    @property
    def used(self) -> float:
        """The fraction of the limit used (≥ 1: unstable as linearised)."""
        return self.factor / self.limit

    def describe(self) -> dict:
        return {"field": self.field, "what": self.what, "factor": self.factor, "limit": self.limit,
                "used": self.used, "where": self.where}


def inverse_task_inertias(plant, qs, armature=None):
    """``(J(q), D_x⁻¹(q) = J D⁻¹ Jᵀ)`` at each configuration of ``qs``, D the model's mass matrix
    plus the joint ``armature`` (one value or one per joint); no J⁻¹ is formed."""
    Js, _Ds, Dx_inv = _task_inertias(plant, qs, armature)
    yield from zip(Js, Dx_inv)


def _task_inertias(plant, qs, armature=None, jacobians=None):
    """``(J, D, D_x⁻¹)`` stacked over the configurations ``qs`` (D with the ``armature``; ``jacobians``: J at
    ``qs`` if already known, as a walk along the reference has them): the solves are one stacked
    ``numpy.linalg.solve``; a singular inertia gives a NaN D_x⁻¹ (no finite margin: the scenario refuses it)."""
    n = plant.n_joints
    qs = list(qs)
    if not qs:
        m = plant.task_dim
        return np.zeros((0, m, n)), np.zeros((0, n, n)), np.zeros((0, m, m))
    arm = np.diag(np.zeros(n) if armature is None else np.broadcast_to(np.asarray(armature, float), (n,)))
    Js = (np.stack([np.asarray(plant.jacobian(q), float) for q in qs]) if jacobians is None
          else np.asarray(jacobians, float))
    Ds = np.stack([plant.mass_matrix(q) + arm for q in qs])
    with np.errstate(all="ignore"):
        try:
            Dx_inv = Js @ np.linalg.solve(Ds, Js.transpose(0, 2, 1))
        except np.linalg.LinAlgError:  # one singular inertia: solve one by one, NaN for the singular ones
            Dx_inv = np.empty((len(qs), Js.shape[1], Js.shape[1]))
            for i in range(len(qs)):
                try:
                    Dx_inv[i] = Js[i] @ np.linalg.solve(Ds[i], Js[i].T)
                except np.linalg.LinAlgError:
                    Dx_inv[i] = np.nan
    return Js, Ds, Dx_inv


def _walked(plant, reference, q0, t_final, samples, path, jacobians):
    """``((t, q), J)`` along the reference: the ``path`` given (with its ``jacobians``, or None to compute), else a
    walk made here (:class:`ReferenceWalk`) with the Jacobians it took."""
    if path is not None:
        return path, jacobians
    w = ReferenceWalk(plant, reference, q0, t_final, samples)
    return w.path, w.walked.J


#: numbers of one (samples × weights) array in :func:`_p_rows` (the samples go in chunks of this size)
P_ROWS_CHUNK = 1_000_000


def _p_rows(ctl, q, qd, xr_dot, xr_ddot) -> np.ndarray:
    """p_k of the adaptation loop (module docstring) at samples: ξᵀΓξ ẍ_r² + ζᵀQζ ẋ_r² + ηᵀNη per row, for
    stacks ``q``, ``q̇``, ``ẋ_r``, ``ẍ_r`` of shape ``(S, ·)``: ``(S, m)``."""
    m, S = ctl.m, q.shape[0]
    p = np.zeros((S, m))
    nets = ((ctl.D_net, ctl.Gamma, q, xr_ddot), (ctl.C_net, ctl.Q, np.concatenate([q, qd], axis=1), xr_dot),
            (ctl.G_net, ctl.N, q, None))
    width = max(net.layout.total for net, *_ in nets)
    step = max(1, P_ROWS_CHUNK // width)  # samples at a time: a few (samples × weights) arrays of ≤ 8 MB each
    for net, g, inputs, scale in nets:
        lay = net.layout
        rows = np.zeros((lay.total, m))
        rows[np.arange(lay.total), lay.row_of] = 1.0
        for i in range(0, S, step):
            v = net.evaluate_many(inputs[i:i + step])
            term = v * g.apply(v)
            if scale is not None:
                term *= scale[i:i + step, lay.col_of] ** 2
            p[i:i + step] += term @ rows
    return p


def _desired_rates(reference, ts, Js):
    """``(q̇, ẋ_d, ẍ_d)`` stacked along the reference samples ``ts``: the least-squares joint rates
    ``J⁺ẋ_d`` (the pseudo-inverse with ``lstsq``'s default cut-off, ε·max(m, n) of the largest singular value)."""
    _x, vd, ad = evaluate_along(reference, ts)
    with np.errstate(all="ignore"):
        qd = np.einsum("sij,sj->si", np.linalg.pinv(Js, rcond=np.finfo(float).eps * max(Js.shape[1:])), vd)
    return qd, vd, ad


def _composite_margins(ctl, samples, reference, t_final: float, step: float, limit: float, symbol: str) -> list:
    """Composite learning's fastest weight mode (adaptarm.controllers.ge1997): the prediction-error term
    moves row k's weights as ŵ̇_k ∋ −κΓ_kφ_f,kφ_f,kᵀŵ_k, whose rate κφ_f,kᵀΓ_kφ_f,k is estimated along the
    reference with φ_f ≈ φ at the desired ẋ_d, ẍ_d (the filters' steady state: p_k of (5.6)–(5.8) at
    ẋ_d, ẍ_d); the memory form's Θ_k accumulates it over min(1/λ_m, t_final). And the filters' own
    rate λ_f. ``samples``: ``(t, q, J)`` along the reference."""
    if not getattr(ctl, "composite", False):
        return []
    ts, qs, Js = zip(*samples)
    qd, vd, ad = _desired_rates(reference, ts, np.stack(Js))
    with np.errstate(all="ignore"):
        pmax = np.max(_p_rows(ctl, np.stack(qs), qd, vd, ad), axis=1)
    pmax = np.where(np.isnan(pmax), -np.inf, pmax)  # a NaN never won the scan's comparison
    i = int(np.argmax(pmax))  # the first largest, as a scan keeping the first strictly greater
    worst, at = (float(pmax[i]), float(ts[i])) if pmax[i] > 0 else (0.0, 0.0)
    lm = ctl.memory_forgetting
    span = 1.0 if lm is None else (min(1.0 / lm, t_final) if lm > 0 else t_final)
    what = f"{symbol}·κ·max φ_fᵀΓφ_f" + ("" if lm is None else "·min(1/λ_m, t_final)")
    return [Margin("controller.composite.gain", f"{what} (composite learning)", step * ctl.composite_gain * worst * span,
                   limit, f"t = {at:.3g} s of the reference"),
            Margin("controller.composite.filter_bandwidth", f"{symbol}·λ_f", step * ctl.filter_bandwidth, limit)]


#: the normalised error |ξ| = |e|/bound at which the constraints' linearised gains are checked
CONSTRAINT_XI = 0.9


def _constraint_margins(ctl, dx_inv_max: float, step: float, limit: float, symbol: str) -> list:
    """The task-error bound's fastest loops (adaptarm.controllers.constraints) at |ξ| = 0.9 of the bound:
    the funnel's ξ̇ = −λT(ξ) + … linearised there has the rate λT'(ξ) = λ(1 + ξ²)/(1 − ξ²)² (50 λ); the barrier's force
    c·e/(k_b² − e²) is a spring of stiffness c(k_b² + e²)/(k_b² − e²)² = 50 c/k_b² there, whose frequency
    through the task inertia is √(λmax(D_x⁻¹)·stiffness) (``dx_inv_max`` along the reference)."""
    con = getattr(ctl, "constraint", None)
    if con is None or not con.enforce:
        return []
    lam = np.diag(ctl.Lambda)[list(con.axes)]
    xi = CONSTRAINT_XI
    if con.kind == "funnel":
        from .controllers.constraints import transform_rate

        return [Margin("controller.constraints", f"{symbol}·λmax(Λ)·T'(ξ) at ξ = {xi} (the funnel's gain)",
                       step * float(np.max(lam)) * float(transform_rate(xi)), limit)]
    kb = float(np.min(con.k_b[list(con.axes)]))
    stiff = con.gain * (1.0 + xi * xi) / ((1.0 - xi * xi) ** 2 * kb * kb)
    with np.errstate(all="ignore"):
        omega = float(np.sqrt(dx_inv_max * stiff))
    return [Margin("controller.constraints.gain", f"{symbol}·√(λmax(D_x⁻¹)·c(1 + ξ²)/((1 − ξ²)²k_b²)) at ξ = {xi}"
                   " (the barrier's spring)", step * omega, limit, f"k_b = {kb:g}")]


def _max_dx_inv(samples) -> float:
    """max λmax(D_x⁻¹) over the samples (one stacked symmetric eigen-solve; a sample that is not finite, a
    singular inertia, counts as infinite, as in :func:`_worst_k`)."""
    D = list(samples)
    if not D:
        return 0.0
    D = np.stack(D)
    if not np.all(np.isfinite(D)):
        return float("inf")
    with np.errstate(all="ignore"):
        return float(np.max(np.linalg.eigvalsh(0.5 * (D + D.transpose(0, 2, 1)))))


def _worst_k(samples, K) -> tuple[float, float, int]:
    """``(max_t λmax(D_x⁻¹K), its t, the task row of its eigenvector)`` over ``(t, D_x⁻¹)`` samples (one
    stacked eigen-decomposition; a non-finite product or eigenvalue counts as an infinite rate)."""
    samples = list(samples)
    if not samples:
        return 0.0, 0.0, 0
    ts = [float(t) for t, _ in samples]
    with np.errstate(all="ignore"):
        A = np.stack([Dx_inv for _, Dx_inv in samples]) @ K  # a gain near the float range (K = 1e308) overflows
        finite = np.all(np.isfinite(A), axis=(1, 2))
        lk = np.full(len(samples), np.inf)
        lam = np.full((len(samples), K.shape[0]), np.nan, dtype=complex)
        vec = np.full((len(samples), K.shape[0], K.shape[0]), np.nan, dtype=complex)
        if np.any(finite):
            lam[finite], vec[finite] = np.linalg.eig(A[finite])
        ok = np.all(np.isfinite(lam), axis=1)
        lk[ok] = np.max(lam[ok].real, axis=1)
    i = int(np.argmax(lk))  # the first largest, as a scan keeping the first strictly greater
    if not lk[i] > 0:
        return 0.0, 0.0, 0
    j = i if np.isfinite(lk[i]) else (int(np.argmax(lk[:i])) if i > 0 else -1)  # an infinite rate has no row:
    row = int(np.argmax(np.abs(vec[j][:, int(np.argmax(lam[j].real))]))) if j >= 0 and lk[j] > 0 else 0  # the last finite worst's
    return float(lk[i]), ts[i], row


def _worst_damping(samples, damping) -> tuple[float, float]:
    """``(max_t λmax(D⁻¹B₀), its t)`` over ``(t, D)`` samples: the posture loop's fastest rate."""
    worst, at = 0.0, 0.0
    with np.errstate(all="ignore"):
        for t, D in samples:
            lam = np.linalg.eigvals(np.linalg.solve(D, np.diag(damping)))
            v = float(np.max(lam.real)) if np.all(np.isfinite(lam)) else np.inf
            if v > worst:
                worst, at = v, float(t)
    return worst, at


def sampled_margins(plant, controller, reference, q0, qd0, t_final: float, h: float, *,
                    armature=None, samples: int | None = None, path=None, jacobians=None) -> list[Margin]:
    """The margins of the module docstring for the paper's controller at control period ``h``.
    ``path``: ``(t, q)`` of the arm along the reference if already walked (:attr:`ReferenceWalk.path`; its task
    Jacobians ``jacobians``, if known), else a walk of ``samples`` points (default that of
    :class:`ReferenceWalk`) is made here."""
    from .controllers.ge1997 import RBFTaskSpaceController

    if not isinstance(controller, RBFTaskSpaceController):
        return []
    ctl = controller
    (ts, qs), jacobians = _walked(plant, reference, q0, t_final, samples, path, jacobians)
    K, Lam = ctl.K, ctl.Lambda
    k_min = float(np.min(np.linalg.eigvalsh(0.5 * (K + K.T))))
    Js, _Ds, Dx_invs = _task_inertias(plant, qs, armature, jacobians)
    along = [(float(t), q, J, Dx_inv) for t, q, J, Dx_inv in zip(ts, qs, Js, Dx_invs)]
    worst_k, at_k, row_k = _worst_k(((t, Dx_inv) for t, _, _, Dx_inv in along), K)
    worst_p, at_p, row_p = 0.0, 0.0, 0
    if ctl.adapt and along:
        qd, vd, ad = _desired_rates(reference, ts, Js)
        diagonal_k = np.allclose(K, np.diag(np.diag(K)))
        with np.errstate(all="ignore"):
            p = _p_rows(ctl, np.asarray(qs, float), qd, vd, ad)
            ks = np.argmax(p / np.diag(K), axis=1)
            v = p[np.arange(len(along)), ks] / (np.diag(K)[ks] if diagonal_k else k_min)
        v = np.where(np.isnan(v), -np.inf, v)  # a NaN never won the scan's comparison
        i = int(np.argmax(v))
        if v[i] > 0:
            worst_p, at_p, row_p = float(v[i]), along[i][0], int(ks[i])
    out = [
        Margin("controller.K", "h·λmax(D_x⁻¹K)", h * worst_k, 2.0, f"t = {at_k:.3g} s of the reference, task row"
               f" {row_k + 1}", extra={"row": row_k}, hint=_k_hint(K, h * worst_k, 2.0, row_k)),
        Margin("controller.Lambda", "h·λmax(Λ)", h * float(np.max(np.linalg.eigvals(Lam).real)), 2.0),
    ]
    ns = getattr(ctl, "null_space", None)
    if ns is not None and np.any(ns.damping > 0):
        # the posture loop's damping held over a period: q̇_{k+1} ≈ (I − h D⁻¹B₀) q̇_k (its null-space part)
        arm = 0.0 if armature is None else np.diag(np.broadcast_to(np.asarray(armature, float), (plant.n_joints,)))
        worst_b, at_b = _worst_damping(((t, plant.mass_matrix(q) + arm) for t, q in zip(ts, qs)), ns.damping)
        out.append(Margin("controller.null_space.damping", "h·λmax(D⁻¹B₀)", h * worst_b, 2.0,
                          f"t = {at_b:.3g} s of the reference"))
    if ctl.adapt:
        gmax = float(max(np.max(g.diagonal) if g.kind == "diagonal" else
                         max(np.max(np.linalg.eigvalsh(g.row_matrix(k))) for k in range(ctl.m))
                         for g in (ctl.Gamma, ctl.Q, ctl.N)))
        out.append(Margin("controller.Gamma", "h·max p_k/K_kk (adaptation, eq. 5.6–5.8)", h * worst_p, 1.0,
                          f"row {row_p + 1} at t = {at_p:.3g} s of the reference"))
        if ctl.sigma_mod:
            out.append(Margin("controller.sigma_mod", "h·σ·γmax", h * ctl.sigma_mod * gmax, 2.0))
        if ctl.e_mod:
            x0 = plant.forward_kinematics(np.asarray(q0, float))
            x_d, v_d, _ = reference.evaluate(0.0)
            r0 = np.asarray(v_d) + Lam @ (np.asarray(x_d) - x0) - plant.jacobian(np.asarray(q0, float)) @ np.asarray(qd0)
            out.append(Margin("controller.e_mod", "h·ν·‖r(0)‖·γmax", h * ctl.e_mod * float(np.linalg.norm(r0)) * gmax, 2.0,
                              f"‖r(0)‖ = {np.linalg.norm(r0):.3g}"))
        if ctl.n_aug:
            out.append(Margin("controller.augmentation_bandwidth", "h·λ_a", h * ctl.augmentation_bandwidth, 2.0))
        out += _composite_margins(ctl, ((t, q, J) for t, q, J, _ in along), reference, t_final, h, 2.0, "h")
    out += _constraint_margins(ctl, _max_dx_inv(D for _t, _q, _J, D in along), h, 2.0, "h")
    out += _funnel_floor(ctl, reference, ts, h)
    return out


def _funnel_floor(ctl, reference, ts, h: float) -> list:
    """The narrowest funnel a sampled controller can keep: the zero-order hold acts on average h/2 late,
    so the arm lags the reference by about |ẋ_d|·h/2 whatever the gains; ρ∞ must be wider than that
    (factor max_t |ẋ_d,i|·h/(2ρ∞,i) < 1, over the reference samples ``ts``)."""
    con = getattr(ctl, "constraint", None)
    if con is None or con.kind != "funnel" or not con.enforce:
        return []
    v = np.max(np.abs(evaluate_along(reference, ts)[1]), axis=0)
    ax = list(con.axes)
    f = v[ax] * h / (2.0 * con.rho_inf[ax])
    i = int(np.argmax(f))
    return [Margin("controller.constraints.rho_inf", "max|ẋ_d|·h/(2ρ∞) (the hold's lag against the funnel)", float(f[i]),
                   1.0, f"axis {ax[i]}: |ẋ_d| up to {v[ax[i]]:.3g}, ρ∞ = {con.rho_inf[ax[i]]:g}")]


def _k_hint(K, factor: float, limit: float, row: int) -> str:
    """What K would pass: the factor is linear in K, so K scaled by limit/factor sits on the limit."""
    if not (np.isfinite(factor) and factor > 0):
        return ""
    scale = limit / factor
    if scale >= 1:
        return ""
    return (f"K scaled by {scale:.3g} reaches the limit (task row {row + 1}: K = {K[row, row]:.4g} → below"
            f" {scale * K[row, row]:.4g})")


def largest_passing_gains(Dx_invs, h: float, *, limit: float = 2.0) -> dict:
    """The gains the K margin allows at period ``h`` over configurations whose ``D_x⁻¹`` are given:
    ``"scalar"``, the largest K = k·I with h·λmax(D_x⁻¹)·k below ``limit``, and ``"rows"``, per task
    row the largest diagonal K_kk with h·max (D_x⁻¹)_kk·K_kk below it (exact for a row that is
    decoupled from the others; with couplings the scalar bound is the safe one)."""
    lam_max, diag = 0.0, None
    for Dx_inv in Dx_invs:
        diag = np.zeros(Dx_inv.shape[0]) if diag is None else diag
        if np.all(np.isfinite(Dx_inv)):
            lam_max = max(lam_max, float(np.max(np.linalg.eigvalsh(0.5 * (Dx_inv + Dx_inv.T)))))
            diag = np.maximum(diag, np.diag(Dx_inv))
    diag = np.zeros(0) if diag is None else diag
    return {"scalar": limit / (h * lam_max) if lam_max > 0 else float("inf"),
            "rows": [float(limit / (h * d)) if d > 0 else float("inf") for d in diag]}


#: RK4's stability interval on the negative real axis: |R(z)| ≤ 1 for z ∈ [−2.785, 0]
RK4_LIMIT = 2.785


def reference_inertias(plant, reference, q0, t_final: float, samples: int | None = None, path=None,
                       jacobians=None) -> list:
    """``(t, q, J, D_x⁻¹, D)`` along the reference (joint positions by damped least squares): what the
    margins of K, Λ and the posture damping read. It depends on the robot, the start and the
    reference only, so a sweep that varies gains computes it once (:func:`continuous_margins`).
    ``path``: ``(t, q)`` along the reference if already walked (and its task Jacobians ``jacobians``, if known)."""
    (ts, qs), jacobians = _walked(plant, reference, q0, t_final, samples, path, jacobians)
    Js, Ds, Dx_inv = _task_inertias(plant, qs, jacobians=jacobians)
    return [(float(t), q, J, Dx, D) for t, q, J, Dx, D in zip(ts, qs, Js, Dx_inv, Ds)]


def continuous_margins(plant, controller, reference, q0, qd0, t_final: float, dt: float, *,
                       inertias: list | None = None) -> list[Margin]:
    """The step-size margins of the continuous mode's fixed-step RK4: the fast loops ṙ = −D_x⁻¹K r,
    ė = −Λe and the posture damping q̇' = −D⁻¹B₀q̇ integrated with step ``dt`` are stable while
    dt·λmax < 2.785 (RK4's real stability interval). The adaptation is part of the ODE there (no
    forward Euler), so it does not count. ``inertias``: :func:`reference_inertias`, if already known."""
    from .controllers.ge1997 import RBFTaskSpaceController

    if not isinstance(controller, RBFTaskSpaceController):
        return []
    rows = reference_inertias(plant, reference, q0, t_final) if inertias is None else inertias
    K = controller.K
    ns = controller.null_space
    worst_k, at_k, row_k = _worst_k(((t, Dx_inv) for t, _q, _J, Dx_inv, _D in rows), K)
    if ns is not None and np.any(ns.damping > 0):
        worst_b, at_b = _worst_damping(((t, D) for t, _q, _J, _Dx, D in rows), ns.damping)
    out = [Margin("controller.K", "dt·λmax(D_x⁻¹K)", dt * worst_k, RK4_LIMIT,
                  f"t = {at_k:.3g} s of the reference, task row {row_k + 1}", extra={"row": row_k},
                  hint=_k_hint(K, dt * worst_k, RK4_LIMIT, row_k)),
           Margin("controller.Lambda", "dt·λmax(Λ)", dt * float(np.max(np.linalg.eigvals(controller.Lambda).real)),
                  RK4_LIMIT)]
    if ns is not None and np.any(ns.damping > 0):
        out.append(Margin("controller.null_space.damping", "dt·λmax(D⁻¹B₀)", dt * worst_b, RK4_LIMIT,
                          f"t = {at_b:.3g} s of the reference"))
    out += _composite_margins(controller, ((t, q, J) for t, q, J, _Dx, _D in rows), reference, t_final, dt, RK4_LIMIT, "dt")
    out += _constraint_margins(controller, _max_dx_inv(Dx for _t, _q, _J, Dx, _D in rows), dt, RK4_LIMIT, "dt")
    return out


def check_margins(margins: list[Margin], h: float, policy: str = "refuse", *, step: str = "control_dt",
                  kind: str = "sampled-data margin") -> list[str]:
    """Refuse (``ConfigError`` naming the gain) a margin that is gone unless ``policy`` is "warn";
    return one-line warnings for the factors past :data:`WARN_FRACTION` of their limit. ``step``
    and ``kind`` name the period and the margin (``"dt"``, ``"RK4 step-size margin"`` for the
    continuous mode)."""
    notes = []
    lower = "the control period" if step == "control_dt" else "solver.dt"
    for mg in margins:
        where = f" ({mg.where})" if mg.where else ""
        text = (f"{mg.what} = {mg.factor:.3g} at {step} = {h:g} s, limit {mg.limit:g}{where}")
        if mg.used >= 1.0:
            if policy == "refuse":
                hint = f"; {mg.hint}" if mg.hint else ""
                raise ConfigError(mg.field, f"{kind} gone: {text}{hint}; lower the gain or {lower},"
                                  " or set solver.stability_check = \"warn\" to run anyway")
            notes.append(f"{mg.field}: {kind} gone: {text}")
        elif mg.used >= WARN_FRACTION:
            notes.append(f"{mg.field}: {mg.used:.0%} of the {kind} used: {text}")
    for note in notes:
        warnings.warn(note, StabilityWarning, stacklevel=2)
    return notes


class ReferenceWalk:
    """The one walk of the arm along a reference that reachability, the pre-run checks and the tuner share:
    ``walked`` = :func:`adaptarm.reach.walk_reference` (damped least squares at ``samples`` times and every
    waypoint, with each sample's residual, cond J and joint-rate ratio), ``path`` = its (t, q), ``inertias`` =
    (t, q, J, D_x⁻¹, D) along it (:func:`reference_inertias`), :meth:`reach` the reachability verdict on it;
    each computed when first asked, then kept."""

    def __init__(self, plant, reference, q0, t_final: float, samples: int | None = None):
        from .reach import REACH_SAMPLES

        self.plant, self.reference, self.q0, self.t_final = plant, reference, q0, t_final
        self.samples = REACH_SAMPLES if samples is None else int(samples)
        self._walked = self._inertias = self._verdict = None

    @property
    def walked(self):
        if self._walked is None:
            from .reach import walk_reference

            self._walked = walk_reference(self.plant, self.reference, self.q0, self.t_final, samples=self.samples)
        return self._walked

    @property
    def path(self):
        return self.walked.t, self.walked.q

    @property
    def inertias(self) -> list:
        if self._inertias is None:
            self._inertias = reference_inertias(self.plant, self.reference, self.q0, self.t_final, path=self.path,
                                                jacobians=self.walked.J)
        return self._inertias

    def reach(self) -> dict:
        """:func:`adaptarm.reach.check_reachable` on this walk, once: the same summary, or the same
        :class:`~adaptarm.errors.ConfigError` raised again."""
        if self._verdict is None:
            from .reach import check_reachable

            try:
                self._verdict = check_reachable(self.plant, self.reference, self.q0, self.t_final, walk=self.walked)
            except ConfigError as exc:
                self._verdict = exc
        if isinstance(self._verdict, ConfigError):
            raise self._verdict
        return self._verdict


_WALKS: dict = {}  # walks per content key (robot, start, reference content, horizon): a sweep's points share them


def reference_walk(key: str, plant, reference, q0, t_final: float) -> ReferenceWalk:
    """The :class:`ReferenceWalk` for ``key`` — a digest of everything the path depends on, made by the
    caller (the scenario's :func:`~adaptarm.experiments.scenario.reference_key`) — made once per process."""
    walk = _WALKS.get(key)
    if walk is None:
        if len(_WALKS) >= 64:
            _WALKS.clear()
        walk = _WALKS[key] = ReferenceWalk(plant, reference, q0, t_final)
    return walk


def pre_run_margins(plant, controller, reference, q0, qd0, t_final: float, *, mode: str, step: float,
                    method: str = "rk4", armature=None, policy: str = "refuse", walk: ReferenceWalk | None = None) -> list:
    """The margins a run checks before its first step, by ``policy`` (``"refuse"``, ``"warn"``, ``"off"``):
    the sampled-data margins at the control period ``step`` in sampled mode, the RK4 step-size margins
    at ``dt = step`` in continuous mode (``method = "rk4"``). Returns the sampled margins' descriptions
    (recorded in the result's info)."""
    if policy == "off":
        return []
    walk = walk if walk is not None else ReferenceWalk(plant, reference, q0, t_final)
    if mode == "sampled":
        found = sampled_margins(plant, controller, reference, q0, qd0, t_final, step, armature=armature,
                                path=walk.path, jacobians=walk.walked.J)
        check_margins(found, step, policy)
        return [m.describe() for m in found]
    if method == "rk4":
        found = continuous_margins(plant, controller, reference, q0, qd0, t_final, step, inertias=walk.inertias)
        check_margins(found, step, policy, step="dt", kind="RK4 step-size margin")
    return []
