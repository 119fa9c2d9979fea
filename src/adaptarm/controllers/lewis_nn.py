r"""A single-network neural controller in the style of Lewis et al., with e-modification.

Lewis, Liu & Yesildirek, "Neural net robot controller with guaranteed tracking performance",
*IEEE Trans. Neural Networks* 6(3), 1995 (functional-link / one-layer form; the e-modification
tuning law is theirs, after Narendra & Annaswamy 1987). One network approximates the whole
task-space nonlinearity :math:`f = D_x\ddot x_r + C_x\dot x_r + G_x` from
:math:`z = [q;\ \dot q;\ \dot x_r;\ \ddot x_r]`:

.. math::

   F_x = \hat W^T\phi(z) + K r,\qquad \tau = J^T F_x,\qquad
   \dot{\hat W} = F\,\phi(z)\,r^T - \kappa\,F\,\|r\|\,\hat W,

with Gaussian RBF features :math:`\phi` (Latin-hypercube centres over ``ranges``) and
:math:`\hat W \in R^{L\times m}` the state. Unlike the paper's controller the network does not
exploit the structure of the dynamics (one network for all of f).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..limits import MAX_NODES
from ..protocols import ControlOutput
from ..rbf import GaussianRBF, lhs_centres
from .common import check_null_space, gains, nan_matrix, null_torque, task_shape, tracking_signals
from .kinds import controller_kind

__all__ = ["LewisNN"]


class LewisNN:
    """One RBF network for the whole task-space dynamics, e-modification tuning (Lewis et al. 1995)."""

    def __init__(self, kinematics, *, K=10.0, Lambda=5.0, nodes=100, sigma2=20.0, ranges=None, F=50.0, kappa=0.01, seed=0,
                 null_space=None):
        self.kinematics = kinematics
        self.n, self.m = task_shape(kinematics)
        self.null_space = check_null_space(null_space, self.n, self.m)
        self.K, self.Lambda = gains(K, Lambda, self.m)
        d = 2 * self.n + 2 * self.m
        if ranges is None:
            ranges = [[-np.pi, np.pi]] * self.n + [[-3.0, 3.0]] * (self.n + self.m) + [[-10.0, 10.0]] * self.m
        ranges = np.asarray(ranges, dtype=float)
        if ranges.shape != (d, 2):
            raise ConfigError("controller.ranges", f"expected {d} [low, high] pairs for z = [q, q̇, ẋ_r, ẍ_r]")
        if not (int(nodes) >= 1):
            raise ConfigError("controller.nodes", "must be >= 1")
        if int(nodes) > MAX_NODES:
            raise ConfigError("controller.nodes", f"{int(nodes):.3g} Gaussian nodes, more than the {MAX_NODES:.0e} a"
                              " network may have (adaptarm.limits)")
        for name, v in (("F", F), ("kappa", kappa), ("sigma2", sigma2)):
            if not (np.isfinite(v) and v >= 0) or (name != "kappa" and v == 0):
                raise ConfigError(f"controller.{name}", f"must be {'>= 0' if name == 'kappa' else '> 0'}, got {v}")
        self.basis = GaussianRBF(lhs_centres(int(nodes), ranges, seed), float(sigma2), bias=True)
        self.F, self.kappa = float(F), float(kappa)
        self.L = self.basis.size
        self.n_weights = self.L * self.m

    def init_state(self):
        return np.zeros(self.n_weights)

    def evaluate(self, t, q, qd, ref, s) -> ControlOutput:
        x, J, xdot, e, xr_dot, r, xr_ddot = tracking_signals(self.kinematics, self.Lambda, q, qd, ref)
        phi = self.basis(np.concatenate([q, qd, xr_dot, xr_ddot]))
        W = s.reshape(self.L, self.m)
        Fx = W.T @ phi + self.K @ r
        dW = self.F * (np.outer(phi, r) - self.kappa * np.linalg.norm(r) * W)
        nan = nan_matrix(self.m)
        return ControlOutput(J.T @ Fx + null_torque(self.null_space, q, qd, J), Fx, dW.ravel(), x, xdot, e, r, xr_dot, xr_ddot, nan, nan.copy(),
                             np.full(self.m, np.nan))

    def describe(self):
        return {"type": "lewis_nn", "K": self.K.tolist(), "Lambda": self.Lambda.tolist(), "nodes": self.L - 1,
                "F": self.F, "kappa": self.kappa}


@controller_kind("lewis_nn")
def build_lewis_nn(c, ctx):
    return LewisNN(ctx.kinematics, K=c.K, Lambda=c.Lambda, nodes=c.nodes, sigma2=c.sigma2, F=c.F, kappa=c.kappa,
                   seed=c.seed, ranges=c.ranges, null_space=ctx.null_space)
