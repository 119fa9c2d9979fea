"""The paper's study pinned to a stored reference run, and the controller's inputs pinned by hand.

``tests/data/ge1997_reference.npz`` holds both cases of Section VI (10 s, RK4, dt = 1 ms) as the
numpy reference path computed them (``tests/data/make_reference.py`` regenerates it and states
its provenance): every 10th sample of e, τ, r, F_x, ‖D̂_x‖, ‖Ĉ_x‖, Ĝ_x, ‖ŵ‖ and the final state
with all 1,400 weights. The study run here (compiled path when numba is installed, otherwise
numpy) must reproduce it to rtol 1e-8 / atol 1e-10: both paths differ only in floating-point
operation order (~1e-13 observed), while any change to an equation — a flipped sign in an
adaptation law, a wrong network input, a dropped term — moves these signals by far more.
"""

from pathlib import Path

import numpy as np
import pytest

from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.rbf import make_network
from adaptarm.robots import Ge1997TwoLink

REF = np.load(Path(__file__).parent / "data" / "ge1997_reference.npz")
SIGNALS = ("e", "tau", "r", "Fx", "Dx_hat_norm", "Cx_hat_norm", "Gx_hat", "weight_norm")


@pytest.mark.parametrize("case,name", [(1, "nonadaptive"), (2, "adaptive")])
def test_study_reproduces_the_stored_reference_run(paper_runs, case, name):
    res = paper_runs[name]
    np.testing.assert_array_equal(res.t[::10], REF[f"case{case}.t"])
    for k in SIGNALS:
        np.testing.assert_allclose(res.signals[k][::10], REF[f"case{case}.{k}"], rtol=1e-8, atol=1e-10, err_msg=k)
    np.testing.assert_allclose(res.final_state, REF[f"case{case}.final_state"], rtol=1e-8, atol=1e-10)


def test_reference_weights_are_the_papers_law_not_zero():
    """The stored Case 2 weights are non-trivial in all three networks (so the pin means something)."""
    fs = REF["case2.final_state"]
    w = fs[4:]
    assert w.size == 1400
    theta, alpha, beta = w[:400], w[400:1200], w[1200:]
    assert min(np.abs(theta).max(), np.abs(alpha).max(), np.abs(beta).max()) > 1e-3
    assert not REF["case1.final_state"][4:].any()


def _controller(**kw):
    kin = Ge1997TwoLink()
    D = make_network(2, 2, 2, layout="lhs", nodes=4, ranges=[[-2, 2]] * 2, seed=1, sigma2=1.5)
    C = make_network(2, 2, 4, layout="lhs", nodes=5, ranges=[[-2, 2]] * 4, seed=2, sigma2=1.5)
    G = make_network(2, 1, 2, layout="lhs", nodes=3, ranges=[[-2, 2]] * 2, seed=3, sigma2=1.5)
    return RBFTaskSpaceController(kin, D, C, G, K=7.0, Lambda=3.0, Gamma=0.3, Q=0.2, N=2.0, **kw)


def test_each_network_sees_its_own_input_and_each_law_its_own_sign(rng):
    """Ĉ_x from ζ(z), z = [q; q̇] (4.15); the laws (5.6)–(5.8) written out element by element."""
    ctl = _controller()
    w = rng.normal(size=ctl.n_weights)
    q, qd = np.array([0.3, 1.1]), np.array([0.7, -0.9])
    ref = (np.array([1.2, 0.8]), np.array([0.1, -0.2]), np.array([0.3, 0.5]))
    out = ctl.evaluate(0.0, q, qd, ref, w)
    th, al, be = ctl.split_weights(w)

    def element(net, weights, y):
        """Σ_l w_kj,l φ_kj,l(y) per element, from each element's own basis."""
        rows, cols = net.shape
        M = np.zeros((rows, cols))
        off = net.layout.offsets
        for k in range(rows):
            for j in range(cols):
                phi = net.bases[k][j](y)
                M[k, j] = weights[off[k * cols + j]: off[k * cols + j] + phi.size] @ phi
        return M

    z = np.concatenate([q, qd])
    # the logged task-space quantities (5.1): x(q), ẋ = J q̇, e = x_d − x
    np.testing.assert_allclose(out.x, ctl.kinematics.forward_kinematics(q), rtol=1e-15)
    np.testing.assert_allclose(out.xdot, ctl.kinematics.jacobian(q) @ qd, rtol=1e-14)
    np.testing.assert_allclose(out.e, ref[0] - out.x, rtol=1e-15)
    np.testing.assert_allclose(out.Cx_hat, element(ctl.C_net, al, z), rtol=1e-12, atol=1e-14)
    assert np.linalg.norm(out.Cx_hat - element(ctl.C_net, al, np.concatenate([q, 0 * qd]))) > 1e-3
    np.testing.assert_allclose(out.Dx_hat, element(ctl.D_net, th, q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out.Gx_hat, element(ctl.G_net, be, q)[:, 0], rtol=1e-12, atol=1e-14)
    # the laws, element by element: θ̇_kj = Γ_k ξ_kj ẍ_r,j r_k, α̇_kj = Q_k ζ_kj ẋ_r,j r_k, β̇_k = N_k η_k r_k
    dth, dal, dbe = ctl.split_weights(out.dw)
    r, xr_dot, xr_ddot = out.r, out.xr_dot, out.xr_ddot
    for net, d, gain, y, v in ((ctl.D_net, dth, 0.3, q, xr_ddot), (ctl.C_net, dal, 0.2, z, xr_dot),
                               (ctl.G_net, dbe, 2.0, q, np.ones(1))):
        rows, cols = net.shape
        off = net.layout.offsets
        for k in range(rows):
            for j in range(cols):
                e = k * cols + j
                phi = net.bases[k][j](y)
                np.testing.assert_allclose(d[off[e]: off[e] + phi.size], gain * phi * v[j] * r[k], rtol=1e-12,
                                           atol=1e-15)
