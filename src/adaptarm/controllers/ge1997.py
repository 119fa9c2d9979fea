r"""The adaptive RBF task-space controller of Ge, Hang & Woon (1997), Section V.

Errors and reference signals (eq. 5.1–5.3):

.. math::

   e = x_d - x, \qquad \dot x_r = \dot x_d + \Lambda e, \qquad r = \dot x_r - \dot x = \dot e + \Lambda e,

and :math:`\ddot x_r = \ddot x_d + \Lambda\dot e` (no acceleration measurement needed).
Control law (eq. 5.4) with :math:`\tau = J^T F_x` (from 4.6; no :math:`J^{-1}`):

.. math::

   F_x = [\{\hat\Theta\}^T\bullet\{\Xi(q)\}]\ddot x_r + [\{\hat A\}^T\bullet\{Z(z)\}]\dot x_r
         + [\{\hat B\}^T\bullet\{H(q)\}] + K r + k_s\, s(r),

where :math:`z = [q; \dot q]` and :math:`s` is ``sgn`` or, with a boundary layer of width
:math:`\varphi` (Remark 3), ``sat(r/φ)`` or ``tanh(r/φ)``. Adaptation law (eq. 5.6–5.8,
with the block form 5.13–5.15 when gains are block diagonal):

.. math::

   \dot{\hat\theta}_k = \Gamma_k\bullet\{\xi_k(q)\}\,\ddot x_r\, r_k,\qquad
   \dot{\hat\alpha}_k = Q_k\bullet\{\zeta_k(z)\}\,\dot x_r\, r_k,\qquad
   \dot{\hat\beta}_k = N_k\,\eta_k(q)\, r_k.

Robust adaptation (options; each replaces :math:`\dot{\hat w} = \Gamma\tau` above, with
:math:`\Gamma\tau` the law (5.6)–(5.8) and :math:`\hat w` the weight vector):

* σ-modification (Ioannou & Kokotovic, *Automatica* 20(5), 1984):
  :math:`\dot{\hat w} = \Gamma\tau - \sigma\Gamma\hat w`;
* e-modification (Narendra & Annaswamy, *IEEE TAC* 32(2), 1987):
  :math:`\dot{\hat w} = \Gamma\tau - \nu\|r\|\Gamma\hat w`;
* projection onto the ball :math:`\|\hat w\| \le R` (Ioannou & Sun, *Robust Adaptive Control*, 1996,
  §4.11.3): when :math:`\|\hat w\| \ge R` and :math:`\hat w^T\Gamma\tau > 0`,
  :math:`\dot{\hat w} = \Gamma\tau - \Gamma\hat w\,\hat w^T\Gamma\tau / (\hat w^T\Gamma\hat w)`
  (the flow is then tangent to the sphere; a fixed-step integrator creeps outward by O(dt²) per step);
* dead zone (Peterson & Narendra, *IEEE TAC* 27(6), 1982): :math:`\dot{\hat w} = 0` while
  :math:`\|r\| < \delta`.

Saturation-aware adaptation (``saturation``; needs the actuators' torque limits
:math:`\bar\tau`, ``tau_limits``). The controller models its actuators: the applied torque is
:math:`\tau_a = \mathrm{sat}(\tau, \bar\tau)` (element-wise clipping) and the deficit
:math:`\delta = \tau - \tau_a` is the part of the command the arm never receives. Each task
row's adaptation moves :math:`F_{x,k}` in the direction of :math:`r_k`: with (5.6)–(5.8),
:math:`\dot F_{x,k}|_{\hat w} = r_k p_k` with
:math:`p_k = \sum_j \xi_{kj}^T\Gamma_k\xi_{kj}\ddot x_{rj}^2 + \sum_j \zeta_{kj}^TQ_k\zeta_{kj}\dot x_{rj}^2
+ \eta_k^TN_k\eta_k \ge 0`, which reaches joint i as :math:`J_{ki} r_k p_k`.

* ``"conditional"`` (conditional integration, the anti-windup rule of integral control carried
  to the weights): row k's laws (5.6)–(5.8) are stopped — the law's :math:`r_k` is replaced by 0 —
  while some saturated joint i (:math:`\delta_i \ne 0`) would be driven further past its limit by
  that row, :math:`J_{ki}\, r_k\, \delta_i > 0`. Rows that would pull a saturated joint back, and
  every row while nothing saturates, adapt as in the paper. σ-/e-modification keep acting.
* ``"augmented"`` (the error augmentation of Karason & Annaswamy, "Adaptive control in the
  presence of input constraints", *IEEE TAC* 39(11), 1994): the deficit seen in task space,
  :math:`\Delta F = J^{-T}\delta` (solved from :math:`J^T\Delta F = \delta`, only while something
  saturates), drives a filter that models its effect on the filtered error,

  .. math::

     \dot\epsilon = \lambda_a\,(K^{-1}\Delta F - \epsilon),

  and the laws (5.6)–(5.8) use the augmented error :math:`r_u = r - \epsilon` in place of r. The
  r-loop :math:`D_x\dot r + (C_x + K) r = -\tilde W^T\Phi + \Delta F` answers a constant deficit
  with :math:`r = K^{-1}\Delta F`; the filter is that static response with the loop's unknown
  inertia replaced by a first-order lag of bandwidth :math:`\lambda_a` (``augmentation_bandwidth``),
  so the part of the error that the missing torque causes is not learned as model error.
  :math:`\epsilon` is controller state, after the weights: ``[θ̂ | α̂ | β̂ | ε]``.

Composite learning (``learning = "composite"``): the laws above drive only the tracking error, so
on a path that is not persistently exciting D̂_x and Ĉ_x need not approach D_x, C_x. Composite
adaptation adds the *prediction error* of the learned model on filtered signals (Slotine & Li,
"Composite adaptive control of robot manipulators", *Automatica* 25(4), 1989; with neural networks,
Pan & Yu, "Composite learning robot control with guaranteed parameter convergence", *Automatica* 89,
2018). With the first-order filter :math:`H(s) = \lambda_f/(s + \lambda_f)` (zero initial state)
the task-space model :math:`F_{x,k} = \sum_j\theta_{kj}^T\xi_{kj}\ddot x_j +
\sum_j\alpha_{kj}^T\zeta_{kj}\dot x_j + \beta_k^T\eta_k` is linear in the weights, and its filtered
form needs no acceleration: :math:`H[\xi\ddot x_j] = \lambda_f(\xi\dot x_j - H[\xi\dot x_j]) -
H[\dot\xi\dot x_j]` with :math:`\dot\xi` the basis' rate along :math:`\dot q` (exact when the
arm starts at rest; otherwise up to a transient :math:`\lambda_f\xi(q_0)\dot x_j(0)e^{-\lambda_f t}`).
Row k's filtered regressor is :math:`\phi_{f,k} = [H[\xi_{kj}\ddot x_j];\ H[\zeta_{kj}\dot x_j];\
H[\eta_k]]`, its prediction error :math:`\epsilon_k = H[F_{x,k}] - \hat w_k^T\phi_{f,k}`, and the
update of row k's weights becomes

.. math:: \dot{\hat w}_k = \Gamma_k\,(\phi_k\, r_k + \kappa\,\phi_{f,k}\,\epsilon_k)

(:math:`\Gamma_k` the row's gains Γ, Q, N; :math:`\kappa` ``composite_gain``). In (5.9)'s V the extra
term is :math:`-\kappa\sum_k \tilde w_k^T\phi_{f,k}\epsilon_k = -\kappa\|\epsilon\|^2` when the
networks represent the arm exactly (then :math:`\epsilon_k = \tilde w_k^T\phi_{f,k}`), so
:math:`\dot V = -r^TKr - k_s r^Ts(r) - \kappa\|\epsilon\|^2` and ŵ → w* when
:math:`\phi_f` is persistently exciting. F_x is the force the arm receives only for a square arm
without actuator saturation, so composite learning refuses a redundant arm and the
saturation-aware laws; σ-/e-modification and projection act on the combined update, and the dead
zone stops both terms. The filters are controller state after the weights:
``[θ̂ | α̂ | β̂ | H[ξẋ] | H[ξ̇ẋ] | H[ζẋ] | H[η] | H[F_x]]``.

The controller knows only the arm's kinematics (``kinematics.forward_kinematics`` and
``kinematics.jacobian``); it never sees :math:`D, C, G`. Its state is the flat weight
vector ``[θ̂ | α̂ | β̂]``; :meth:`output` and :meth:`state_derivative` are pure functions
of ``(t, q, q̇, reference, weights)``.
"""

from __future__ import annotations

import numpy as np

from .._checks import finite_array, gain_matrix
from ..errors import ConfigError, ShapeError
from ..gl import flat_gl_product
from ..protocols import ControlOutput
from ..rbf import ElementwiseRBF
from .common import check_null_space, task_shape, tracking_signals
from .constraints import _diag_lambda
from .constraints import from_config as task_constraint
from .gains import as_row_gains
from .kinds import controller_kind

__all__ = ["RBFTaskSpaceController", "ControlOutput", "SWITCHING", "SATURATION", "LEARNING"]

SWITCHING = ("sign", "sat", "tanh")
SATURATION = ("none", "conditional", "augmented")
LEARNING = ("gradient", "composite")


def _task_deficit(J, delta):
    r"""ΔF with :math:`J^T\Delta F = \delta`: the solution for a square J, the least-squares one
    :math:`(JJ^T)^{-1}J\delta` for a redundant arm (the part of δ the task can see)."""
    if J.shape[0] == J.shape[1]:
        return np.linalg.solve(J.T, delta)
    return np.linalg.solve(J @ J.T, J @ delta)


class RBFTaskSpaceController:
    """Adaptive neural-network task-space controller (eq. 5.4, 5.6–5.8).

    Parameters
    ----------
    kinematics
        Object with ``forward_kinematics(q)`` and ``jacobian(q)`` (a robot model; only
        these two methods are used). The task has at most as many rows as the arm has joints
        (``task_dim <= n_joints``); a redundant arm (n > m) takes ``null_space``.
    D_net, C_net, G_net
        :class:`~adaptarm.rbf.ElementwiseRBF` bases of :math:`\\{\\Xi(q)\\}` (m×m, input q),
        :math:`\\{Z(z)\\}` (m×m, input z = [q; q̇]) and :math:`\\{H(q)\\}` (m×1, input q).
    K, Lambda
        SPD gains (scalar, diagonal or m×m matrix).
    ks, switching, boundary_layer
        Robust term :math:`k_s s(r)`, ``switching`` in ``"sign"``, ``"sat"``, ``"tanh"``;
        ``sat``/``tanh`` use width ``boundary_layer`` > 0.
    Gamma, Q, N
        Adaptation gains for θ̂, α̂, β̂ (see :class:`~adaptarm.controllers.gains.RowGains`).
    adapt
        ``False`` freezes the weights (the paper's Case 1).
    initial_weights
        Flat ``[θ̂ | α̂ | β̂]``; zero by default.
    constraint
        A :class:`~adaptarm.controllers.constraints.TaskFunnel` or
        :class:`~adaptarm.controllers.constraints.TaskBarrier` on the task error (needs a diagonal Λ).
    null_space
        A :class:`~adaptarm.controllers.null_space.NullSpace` posture term for a redundant arm:
        :math:`\tau = J^T F_x + N^T\tau_0`. ``None``: :math:`\tau = J^T F_x` only (the self-motion
        is then neither driven nor damped). Ignored for a square task (:math:`N = 0`).
    """

    def __init__(
        self,
        kinematics,
        D_net: ElementwiseRBF,
        C_net: ElementwiseRBF,
        G_net: ElementwiseRBF,
        *,
        K=10.0,
        Lambda=5.0,
        ks: float = 0.0,
        switching: str = "sign",
        boundary_layer: float = 0.0,
        Gamma=0.02,
        Q=0.1,
        N=5.0,
        adapt: bool = True,
        initial_weights=None,
        sigma_mod: float = 0.0,
        e_mod: float = 0.0,
        projection_radius: float | None = None,
        dead_zone: float = 0.0,
        saturation: str = "none",
        tau_limits=None,
        augmentation_bandwidth: float = 10.0,
        null_space=None,
        learning: str = "gradient",
        composite_gain: float = 1.0,
        filter_bandwidth: float = 10.0,
        memory_forgetting: float | None = None,
        constraint=None,
    ):
        self.kinematics = kinematics
        n = int(kinematics.n_joints)
        m = int(kinematics.task_dim)
        self.n, self.m = task_shape(kinematics)
        self.null_space = check_null_space(null_space, n, m)
        for name, net, shape, dim in (
            ("D_net", D_net, (m, m), n),
            ("C_net", C_net, (m, m), 2 * n),
            ("G_net", G_net, (m, 1), n),
        ):
            if net.shape != shape:
                raise ShapeError(f"{name}: expected a {shape[0]}x{shape[1]} matrix of networks, got {net.shape}")
            if net.input_dim != dim:
                raise ShapeError(f"{name}: expected input dimension {dim}, got {net.input_dim}")
        self.D_net, self.C_net, self.G_net = D_net, C_net, G_net
        self.K = gain_matrix("controller.K", K, m, field=True)
        self.Lambda = gain_matrix("controller.Lambda", Lambda, m, field=True)
        if not (np.isfinite(ks) and ks >= 0):
            raise ConfigError("controller.ks", f"must be a finite number >= 0, got {ks}")
        if switching not in SWITCHING:
            raise ConfigError("controller.switching", f"expected one of {', '.join(SWITCHING)}, got {switching!r}")
        if switching != "sign" and not (np.isfinite(boundary_layer) and boundary_layer > 0):
            raise ConfigError("controller.boundary_layer", f"must be > 0 for switching={switching!r}")
        for name, v in (("sigma_mod", sigma_mod), ("e_mod", e_mod), ("dead_zone", dead_zone)):
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"controller.{name}", f"must be a finite number >= 0, got {v}")
        if projection_radius is not None and not (np.isfinite(projection_radius) and projection_radius > 0):
            raise ConfigError("controller.projection_radius", f"must be > 0, got {projection_radius}")
        self.sigma_mod, self.e_mod, self.dead_zone = float(sigma_mod), float(e_mod), float(dead_zone)
        self.projection_radius = None if projection_radius is None else float(projection_radius)
        self.ks = float(ks)
        self.switching = switching
        self.boundary_layer = float(boundary_layer)
        self.adapt = bool(adapt)
        gains_spec = {"Gamma": Gamma, "Q": Q, "N": N} if adapt else {"Gamma": 1.0, "Q": 1.0, "N": 1.0}
        self.Gamma = as_row_gains(D_net.layout, gains_spec["Gamma"], "controller.Gamma")
        self.Q = as_row_gains(C_net.layout, gains_spec["Q"], "controller.Q")
        self.N = as_row_gains(G_net.layout, gains_spec["N"], "controller.N")

        nD, nC, nG = D_net.size, C_net.size, G_net.size
        self.slices = {"theta": slice(0, nD), "alpha": slice(nD, nD + nC), "beta": slice(nD + nC, nD + nC + nG)}
        self.n_weights = nD + nC + nG
        if saturation not in SATURATION:
            raise ConfigError("controller.saturation", f"expected one of {', '.join(SATURATION)}, got {saturation!r}")
        self.saturation = saturation
        if saturation != "none":
            if tau_limits is None:
                raise ConfigError("controller.tau_limits", f"saturation = {saturation!r} needs the actuators' torque limits"
                                  " (controller.tau_limits, faults.tau_max or the plant's actuators)")
            lim = np.asarray(tau_limits, dtype=float)
            lim = np.full(n, float(lim)) if lim.ndim == 0 else lim
            if lim.shape != (n,):
                raise ConfigError("controller.tau_limits", f"expected one limit or {n}, got {lim.size}")
            if not np.all(np.isfinite(lim) & (lim > 0)):
                raise ConfigError("controller.tau_limits", f"limits must be finite and > 0, got {lim.tolist()}")
            if not (np.isfinite(augmentation_bandwidth) and augmentation_bandwidth > 0):
                raise ConfigError("controller.augmentation_bandwidth", f"must be finite and > 0, got {augmentation_bandwidth}")
            self.tau_limits = lim
        else:
            self.tau_limits = None
        self.augmentation_bandwidth = float(augmentation_bandwidth)
        self._K_inv = np.linalg.inv(self.K)
        self._check_learning(learning, composite_gain, filter_bandwidth)
        self.constraint = constraint
        if constraint is not None:
            if int(constraint.m) != m:
                raise ShapeError(f"controller.constraints: made for a {constraint.m}-D task, the task is {m}-D")
            self._lam = _diag_lambda(self.Lambda)
        self._setup_memory(memory_forgetting)
        #: length of the augmentation filter state ε after the weights (0 unless "augmented" and adapting)
        self.n_aug = m if (saturation == "augmented" and self.adapt) else 0
        if initial_weights is None:
            w0 = np.zeros(self.n_weights)
        else:
            w0 = finite_array("initial_weights", initial_weights, (self.n_weights,))
        #: length of composite learning's filter states after the weights (and ε): H[ξẋ], H[ξ̇ẋ], H[ζẋ], H[η], H[F_x]
        self.n_filt = (2 * nD + nC + nG + m) if self.composite else 0
        w0 = np.concatenate([w0, np.zeros(self.n_aug + self.n_filt + self.n_mem)])
        w0.setflags(write=False)
        self._w0 = w0
        # element (k, j) of each GL layout -> row k and column j, for the adaptation products
        self._D_row, self._D_col = D_net.layout.row_of, D_net.layout.col_of
        self._C_row, self._C_col = C_net.layout.row_of, C_net.layout.col_of
        self._G_row = G_net.layout.row_of

    def _check_learning(self, learning, gain, bandwidth):
        if learning not in LEARNING:
            raise ConfigError("controller.learning", f"expected one of {', '.join(LEARNING)}, got {learning!r}")
        self.learning = learning
        self.composite = learning == "composite"
        if not self.composite:
            self.composite_gain, self.filter_bandwidth = 0.0, float(bandwidth)
            return
        if not self.adapt:
            raise ConfigError("controller.learning", "composite learning needs adapt = true")
        if self.m < self.n:
            raise ConfigError("controller.learning", "composite learning needs a square task (the force a redundant"
                                                     " arm's task receives is not F_x)")
        if self.saturation != "none":
            raise ConfigError("controller.learning", f"composite learning cannot join saturation = {self.saturation!r}"
                                                     " (the applied force is not the commanded F_x while saturated)")
        if not (np.isfinite(gain) and gain > 0):
            raise ConfigError("controller.composite.gain", f"must be finite and > 0, got {gain}")
        if not (np.isfinite(bandwidth) and bandwidth > 0):
            raise ConfigError("controller.composite.filter_bandwidth", f"must be finite and > 0, got {bandwidth}")
        self.composite_gain, self.filter_bandwidth = float(gain), float(bandwidth)

    #: the largest row regressor the memory form keeps a p×p matrix of (p² numbers per task row)
    MAX_MEMORY_ROW = 1000

    def _setup_memory(self, forgetting):
        """The memory form: per task row k the indices of its weights in the flat vector and the offsets of
        Θ_k (p_k × p_k) and N_k (p_k) in the state, after the filters."""
        self.memory_forgetting = None
        self.n_mem = 0
        self._rows = []
        if forgetting is None:
            return
        if not self.composite:
            raise ConfigError("controller.composite.memory", "the memory form needs learning = 'composite'")
        if not (np.isfinite(forgetting) and forgetting >= 0):
            raise ConfigError("controller.composite.forgetting", f"must be finite and >= 0, got {forgetting}")
        self.memory_forgetting = float(forgetting)
        s = self.slices
        rows_D, rows_C, rows_G = self.D_net.layout.row_of, self.C_net.layout.row_of, self.G_net.layout.row_of
        off = 0
        for k in range(self.m):
            idx = np.concatenate([np.flatnonzero(rows_D == k), s["alpha"].start + np.flatnonzero(rows_C == k),
                                  s["beta"].start + np.flatnonzero(rows_G == k)])
            p = idx.size
            if p > self.MAX_MEMORY_ROW:
                raise ConfigError("controller.composite.memory", f"task row {k} has {p} weights; the memory form keeps a"
                                  f" {p}x{p} matrix per row (at most {self.MAX_MEMORY_ROW} weights per row: use a smaller layout)")
            self._rows.append((idx, off, p))
            off += p * p + p
        self.n_mem = off

    def memory(self, state):
        """``[(Θ_k, N_k)]`` of the memory form, one per task row (views into ``state``)."""
        base = self.n_weights + self.n_aug + self.n_filt
        out = []
        for _idx, off, p in self._rows:
            a = base + off
            out.append((np.asarray(state)[a: a + p * p].reshape(p, p), np.asarray(state)[a + p * p: a + p * p + p]))
        return out

    def excitation(self, state) -> list[float]:
        """λ_min(Θ_k) per task row: the memory's excitation level (interval excitation when it is > 0)."""
        return [float(np.linalg.eigvalsh(0.5 * (T + T.T))[0]) for T, _ in self.memory(state)]

    # ------------------------------------------------------------------ compiled form
    def form_obstacle(self) -> tuple[str, str] | None:
        """What the packed form (the compiled kernels and the C export share it) cannot carry yet:
        ``(config field, what)``, or None."""
        if any(g.kind != "diagonal" for g in (self.Gamma, self.Q, self.N)):
            return "controller.Gamma/Q/N", "full-block adaptation gains"
        if self.null_space is not None and self.null_space.limit_gain:
            return "controller.joint_limits.gain", "a null-space joint-limit barrier"
        if self.null_space is not None and self.null_space.constant_weight_inverse is None:
            return "controller.null_space.inertia", "a null-space projector with the model's inertia D̂(q)"
        if self.m < self.n and self.saturation == "augmented":
            return "controller.saturation", "saturation = 'augmented' on a redundant arm"
        return None

    def compiled_obstacle(self) -> str:
        """Why this controller has no compiled form ("" when it has one: :meth:`compiled_form`)."""
        if type(self) is not RBFTaskSpaceController:
            return f"controller {type(self).__name__} has no compiled form"
        found = self.form_obstacle()
        return f"{found[1]}: the compiled form does not carry it yet" if found else ""

    def compiled_form(self):
        """The controller packed for the compiled kernels (:func:`adaptarm.controllers.packed.pack_controller`)."""
        from .packed import pack_controller

        return pack_controller(self)

    # ------------------------------------------------------------------ state
    @property
    def K_inv(self) -> np.ndarray:
        """:math:`K^{-1}`, the augmented saturation law's gain (a copy)."""
        return self._K_inv.copy()

    def init_state(self) -> np.ndarray:
        """Initial state ``[θ̂ | α̂ | β̂]`` (plus ``ε``, zero, with ``saturation = "augmented"``), a fresh copy."""
        return self._w0.copy()

    def starting_from(self, weights) -> "RBFTaskSpaceController":
        """The same controller with initial weights ``weights`` (``[θ̂ | α̂ | β̂]``, a warm start); the
        augmentation and filter states start at zero."""
        import copy

        w0 = np.concatenate([finite_array("initial_weights", weights, (self.n_weights,)),
                             np.zeros(self.n_aug + self.n_filt + self.n_mem)])
        w0.setflags(write=False)
        new = copy.copy(self)
        new._w0 = w0
        return new

    def weights_of(self, state) -> np.ndarray:
        """The weight part ``[θ̂ | α̂ | β̂]`` of a controller state."""
        return np.asarray(state)[: self.n_weights]

    def saturation_deficit(self, tau) -> np.ndarray:
        """``δ = τ − sat(τ, τ̄)``: the commanded torque the actuators cannot apply (zero without limits)."""
        if self.tau_limits is None:
            return np.zeros_like(tau)
        return tau - np.clip(tau, -self.tau_limits, self.tau_limits)

    def split_weights(self, w):
        """``(θ̂, α̂, β̂)`` views of a flat weight vector."""
        s = self.slices
        return w[s["theta"]], w[s["alpha"]], w[s["beta"]]

    # ------------------------------------------------------------------ laws
    def _switch(self, r):
        if self.switching == "sign":
            return np.sign(r)
        if self.switching == "sat":
            return np.clip(r / self.boundary_layer, -1.0, 1.0)
        return np.tanh(r / self.boundary_layer)

    def evaluate(self, t, q, qd, ref, w) -> ControlOutput:
        """Control law (5.4) and adaptation law (5.6)–(5.8) at one instant.

        ``ref`` is ``(x_d, ẋ_d, ẍ_d)``; ``w`` the weight vector. Returns a :class:`ControlOutput`.
        """
        # (5.1)–(5.3): e = x_d − x, ẋ_r = ẋ_d + Λe, r = ẋ_r − ẋ, and ẍ_r = ẍ_d + Λė
        x, J, xdot, e, xr_dot, r, xr_ddot = tracking_signals(self.kinematics, self.Lambda, q, qd, ref)
        nu = bound = None
        if self.constraint is not None:  # the funnel's ẋ_r, ẍ_r or the barrier's force (constraints.py)
            v_d, a_d = np.asarray(ref[1], float), np.asarray(ref[2], float)
            xr_dot, xr_ddot, nu = self.constraint.shape(t, e, v_d - xdot, v_d, a_d, self._lam)
            r = xr_dot - xdot
            bound = self.constraint.bound(t)[0]

        theta, alpha, beta = self.split_weights(w)
        if self.composite:
            xi, xi_rate = self.D_net.evaluate_rate(q, qd)
        else:
            xi = self.D_net.evaluate(q)
        zeta = self.C_net.evaluate(np.concatenate([q, qd]))
        eta = self.G_net.evaluate(q)
        Dx_hat = flat_gl_product(self.D_net.layout, theta, xi)  # (4.14) without E_D
        Cx_hat = flat_gl_product(self.C_net.layout, alpha, zeta)  # (4.15)
        Gx_hat = flat_gl_product(self.G_net.layout, beta, eta)[:, 0]  # (4.16)
        Fx = Dx_hat @ xr_ddot + Cx_hat @ xr_dot + Gx_hat + self.K @ r  # (5.4)
        if self.ks:
            Fx = Fx + self.ks * self._switch(r)
        if nu is not None:
            Fx = Fx + nu
        tau = J.T @ Fx
        if self.null_space is not None:
            tau = tau + self.null_space.torque(q, qd, J)

        eps_pred = None
        if self.adapt:
            rl = r  # the error the laws use
            if self.saturation != "none":
                delta = self.saturation_deficit(tau)
                saturated = bool(np.any(delta != 0.0))
                if self.saturation == "conditional" and saturated:
                    # row k stops while it drives a saturated joint further past its limit
                    push = (J * r[:, None]) * delta[None, :]
                    rl = np.where(np.any(push > 0.0, axis=1), 0.0, r)
                elif self.saturation == "augmented":
                    eps = w[self.n_weights:]
                    rl = r - eps
                    dF = _task_deficit(J, delta) if saturated else np.zeros(self.m)
                    deps = self.augmentation_bandwidth * (self._K_inv @ dF - eps)
            uD = xi * (xr_ddot[self._D_col] * rl[self._D_row])  # (5.6) before its gain
            uC = zeta * (xr_dot[self._C_col] * rl[self._C_row])  # (5.7)
            uG = eta * rl[self._G_row]  # (5.8)
            if self.composite:
                eps_pred, (cD, cC, cG), dfilt = self._composite(w, xi, xi_rate, zeta, eta, xdot, Fx)
                uD, uC, uG = uD + cD, uC + cC, uG + cG
            dw = self._robust(np.concatenate([self.Gamma.apply(uD), self.Q.apply(uC), self.N.apply(uG)]),
                              w[: self.n_weights], r)
            if self.n_aug:
                dw = np.concatenate([dw, deps])
            if self.n_filt:
                dw = np.concatenate([dw, dfilt])
        else:
            dw = np.zeros(self._w0.size)
        return ControlOutput(tau, Fx, dw, x, xdot, e, r, xr_dot, xr_ddot, Dx_hat, Cx_hat, Gx_hat, eps_pred, bound)

    def filter_states(self, state):
        """Composite learning's filter states ``(H[ξẋ], H[ξ̇ẋ], H[ζẋ], H[η], H[F_x])`` of a controller state."""
        nD, nC, nG = self.D_net.size, self.C_net.size, self.G_net.size
        base = self.n_weights + self.n_aug
        f = np.asarray(state)[base: base + self.n_filt]
        cuts = np.cumsum([nD, nD, nC, nG])
        return tuple(np.split(f, cuts))

    def filtered_regressor(self, state, q, qd):
        r"""Row k's filtered regressor :math:`\phi_{f}` (flat over the D, C, G layouts) and
        :math:`H[F_x]` from the filter states at ``(q, q̇)``."""
        yD, yDd, yC, yG, yF = self.filter_states(state)
        xdot = self.kinematics.jacobian(q) @ qd
        xi = self.D_net.evaluate(q)
        phiD = self.filter_bandwidth * (xi * xdot[self._D_col] - yD) - yDd  # H[ξ ẍ_j], no ẍ measured
        return phiD, yC, yG, yF

    def _composite(self, w, xi, xi_rate, zeta, eta, xdot, Fx):
        """The prediction error ε = H[F_x] − ŵᵀφ_f, the composite terms κφ_f ε (before the gains) and the
        filters' derivatives (module docstring)."""
        theta, alpha, beta = self.split_weights(w)
        yD, yDd, yC, yG, yF = self.filter_states(w)
        lam = self.filter_bandwidth
        gD = xi * xdot[self._D_col]
        phiD = lam * (gD - yD) - yDd
        pred = (flat_gl_product(self.D_net.layout, theta, phiD).sum(axis=1)
                + flat_gl_product(self.C_net.layout, alpha, yC).sum(axis=1)
                + flat_gl_product(self.G_net.layout, beta, yG)[:, 0])
        eps = yF - pred
        k = self.composite_gain
        g = np.concatenate([gD, xi_rate * xdot[self._D_col], zeta * xdot[self._C_col], eta, Fx])
        base = self.n_weights + self.n_aug
        dfilt = lam * (g - w[base: base + self.n_filt])
        if not self.n_mem:
            terms = (k * phiD * eps[self._D_row], k * yC * eps[self._C_row], k * yG * eps[self._G_row])
            return eps, terms, dfilt
        # memory form: ε_k = N_k − Θ_k ŵ_k with Θ̇_k = −λ_m Θ_k + φ_f,k φ_f,kᵀ, Ṅ_k = −λ_m N_k + φ_f,k H[F_x,k]
        phi = np.concatenate([phiD, yC, yG])
        c = np.zeros(self.n_weights)
        dmem = np.empty(self.n_mem)
        lm = self.memory_forgetting
        for row, ((idx, off, p), (T, Nv)) in enumerate(zip(self._rows, self.memory(w))):
            ph = phi[idx]
            c[idx] = k * (Nv - T @ w[idx])
            dmem[off: off + p * p] = (np.outer(ph, ph) - lm * T).ravel()
            dmem[off + p * p: off + p * p + p] = ph * yF[row] - lm * Nv
        s = self.slices
        return eps, (c[s["theta"]], c[s["alpha"]], c[s["beta"]]), np.concatenate([dfilt, dmem])

    def _gain_times(self, v):
        th, al, be = self.split_weights(v)
        return np.concatenate([self.Gamma.apply(th), self.Q.apply(al), self.N.apply(be)])

    def _robust(self, dw, w, r):
        """σ-, e-modification, projection and dead zone (see the module docstring)."""
        if not (self.sigma_mod or self.e_mod or self.projection_radius or self.dead_zone):
            return dw
        rn = float(np.linalg.norm(r))
        if self.dead_zone and rn < self.dead_zone:
            return np.zeros_like(dw)
        leak = self.sigma_mod + self.e_mod * rn
        if leak:
            dw = dw - leak * self._gain_times(w)
        R = self.projection_radius
        if R is not None and float(w @ w) >= R * R:
            wd = float(w @ dw)
            gw = self._gain_times(w)
            wgw = float(w @ gw)
            if wd > 0 and wgw > 0:
                dw = dw - (wd / wgw) * gw
        return dw

    def output(self, t, q, qd, ref, w) -> np.ndarray:
        """Joint torque :math:`\\tau = J^T F_x` (eq. 5.4 and 4.6)."""
        return self.evaluate(t, q, qd, ref, w).tau

    def state_derivative(self, t, q, qd, ref, w) -> np.ndarray:
        """Weight derivative (eq. 5.6–5.8)."""
        return self.evaluate(t, q, qd, ref, w).dw

    # ------------------------------------------------------------------ analysis
    def weight_lyapunov(self, w, w_star) -> float:
        """Weight part of V (eq. 5.9): ½Σθ̃ᵀΓ⁻¹θ̃ + ½Σα̃ᵀQ⁻¹α̃ + ½Σβ̃ᵀN⁻¹β̃, with ``θ̃ = θ* − θ̂``."""
        err = np.asarray(w_star, dtype=float) - np.asarray(w, dtype=float)[: self.n_weights]
        th, al, be = self.split_weights(err)
        return 0.5 * (self.Gamma.inverse_quadratic(th) + self.Q.inverse_quadratic(al) + self.N.inverse_quadratic(be))

    def describe(self) -> dict:
        return {
            "type": "ge1997",
            "adapt": self.adapt,
            "K": self.K.tolist(),
            "Lambda": self.Lambda.tolist(),
            "ks": self.ks,
            "switching": self.switching,
            "boundary_layer": self.boundary_layer,
            "sigma_mod": self.sigma_mod, "e_mod": self.e_mod, "projection_radius": self.projection_radius,
            "dead_zone": self.dead_zone,
            "saturation": self.saturation,
            "tau_limits": None if self.tau_limits is None else self.tau_limits.tolist(),
            "augmentation_bandwidth": self.augmentation_bandwidth,
            "learning": self.learning, "composite_gain": self.composite_gain, "filter_bandwidth": self.filter_bandwidth,
            "memory_forgetting": self.memory_forgetting,
            "constraints": None if self.constraint is None else self.constraint.describe(),
            "null_space": None if self.null_space is None else self.null_space.describe(),
            "networks": {"D": self.D_net.describe(), "C": self.C_net.describe(), "G": self.G_net.describe()},
            "n_weights": self.n_weights,
        }


@controller_kind("ge1997")
def build_ge1997(c, ctx):
    """The paper's controller from its config table: networks D, C, G of ``controller.networks``
    (inputs q, [q; q̇], q), the gains and the robust and saturation-aware laws."""
    kin = ctx.kinematics
    n, m = int(kin.n_joints), int(kin.task_dim)
    D = ctx.network("D", m, m, n)
    C = ctx.network("C", m, m, 2 * n)
    G = ctx.network("G", m, 1, n)
    return RBFTaskSpaceController(
        kin, D, C, G, K=c.K, Lambda=c.Lambda, ks=c.ks, switching=c.switching, boundary_layer=c.boundary_layer,
        Gamma=c.Gamma, Q=c.Q, N=c.N, adapt=c.adapt, sigma_mod=c.sigma_mod, e_mod=c.e_mod,
        projection_radius=c.projection_radius, dead_zone=c.dead_zone, saturation=c.saturation,
        tau_limits=ctx.torque_limits() if c.saturation != "none" else None,
        augmentation_bandwidth=c.augmentation_bandwidth, null_space=ctx.null_space,
        learning=c.learning, composite_gain=c.composite.gain, filter_bandwidth=c.composite.filter_bandwidth,
        memory_forgetting=c.composite.forgetting if c.composite.memory else None,
        constraint=task_constraint(c.constraints, m, rearm_at=ctx.event_times),
    )
