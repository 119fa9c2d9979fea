"""The paper's controller: control law (5.4), adaptation law (5.6)–(5.8) against the GL definitions."""

import numpy as np
import pytest

from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.errors import ConfigError
from adaptarm.gl import GLMatrix, gl_product, gl_row_product
from adaptarm.rbf import ElementwiseRBF, GaussianRBF, make_network
from adaptarm.robots import Ge1997TwoLink, PlanarArm


class KinematicsOnly:
    """Exposes only what the controller may use: no D, C, G anywhere."""

    n_joints = 2
    task_dim = 2

    def __init__(self):
        self._arm = Ge1997TwoLink()

    def forward_kinematics(self, q):
        return self._arm.forward_kinematics(q)

    def jacobian(self, q):
        return self._arm.jacobian(q)


def ragged_nets(rng):
    def net(rows, cols, dim, base):
        return ElementwiseRBF([[GaussianRBF(rng.normal(size=(base + k + 2 * j, dim)), 1.0 + k, bias=(k + j) % 2 == 0)
                                for j in range(cols)] for k in range(rows)])
    return net(2, 2, 2, 3), net(2, 2, 4, 2), net(2, 1, 2, 4)


def make(rng, **kw):
    D, C, G = ragged_nets(rng)
    ctl = RBFTaskSpaceController(KinematicsOnly(), D, C, G, **kw)
    return ctl


def sample(rng):
    q = np.array([0.2, 1.3]) + 0.1 * rng.normal(size=2)
    qd = rng.normal(size=2)
    ref = (np.array([1.1, 0.9]), rng.normal(size=2), rng.normal(size=2))
    return q, qd, ref


def test_control_law_5_4_matches_gl_definitions(rng):
    ctl = make(rng, K=[[8.0, 1.0], [1.0, 6.0]], Lambda=[4.0, 3.0], ks=0.5, adapt=True)
    w = rng.normal(size=ctl.n_weights)
    q, qd, ref = sample(rng)
    out = ctl.evaluate(0.0, q, qd, ref, w)
    th, al, be = ctl.split_weights(w)
    Dh = gl_product(GLMatrix(ctl.D_net.layout, th), GLMatrix(ctl.D_net.layout, ctl.D_net.evaluate(q)))
    Ch = gl_product(GLMatrix(ctl.C_net.layout, al), GLMatrix(ctl.C_net.layout, ctl.C_net.evaluate(np.r_[q, qd])))
    Gh = gl_product(GLMatrix(ctl.G_net.layout, be), GLMatrix(ctl.G_net.layout, ctl.G_net.evaluate(q)))[:, 0]
    arm = Ge1997TwoLink()
    x, J = arm.forward_kinematics(q), arm.jacobian(q)
    e = ref[0] - x
    xr_d = ref[1] + ctl.Lambda @ e
    r = xr_d - J @ qd
    xr_dd = ref[2] + ctl.Lambda @ (ref[1] - J @ qd)
    F = Dh @ xr_dd + Ch @ xr_d + Gh + ctl.K @ r + 0.5 * np.sign(r)
    np.testing.assert_allclose(out.Fx, F, rtol=1e-12)
    np.testing.assert_allclose(out.tau, J.T @ F, rtol=1e-12)  # τ = Jᵀ F_x, no J⁻¹
    np.testing.assert_allclose(out.r, r, rtol=1e-12)


def test_adaptation_law_matches_eq_5_6_with_full_gain_blocks(rng):
    D, C, G = ragged_nets(rng)

    def spd(m):
        A = rng.normal(size=(m, m))
        return A @ A.T + m * np.eye(m)

    Gam = [spd(D.layout.row_length(k)) for k in range(2)]
    Qm = [spd(C.layout.row_length(k)) for k in range(2)]
    Nm = [spd(G.layout.row_length(k)) for k in range(2)]
    ctl = RBFTaskSpaceController(KinematicsOnly(), D, C, G, Gamma=Gam, Q=Qm, N=Nm)
    w = rng.normal(size=ctl.n_weights)
    q, qd, ref = sample(rng)
    out = ctl.evaluate(0.0, q, qd, ref, w)
    dth, dal, dbe = ctl.split_weights(out.dw)
    xi = GLMatrix(D.layout, D.evaluate(q))
    zeta = GLMatrix(C.layout, C.evaluate(np.r_[q, qd]))
    eta = GLMatrix(G.layout, G.evaluate(q))
    for k in range(2):
        np.testing.assert_allclose(dth[D.layout.row_slice(k)], gl_row_product(Gam[k], xi, k) @ out.xr_ddot * out.r[k], rtol=1e-11)
        np.testing.assert_allclose(dal[C.layout.row_slice(k)], gl_row_product(Qm[k], zeta, k) @ out.xr_dot * out.r[k], rtol=1e-11)
        np.testing.assert_allclose(dbe[G.layout.row_slice(k)], Nm[k] @ eta.row(k) * out.r[k], rtol=1e-11)  # (5.8)


def test_scalar_diagonal_and_block_gains_agree(rng):
    D, C, G = ragged_nets(rng)
    q, qd, ref = sample(rng)
    w = rng.normal(size=D.size + C.size + G.size)
    dws = []
    for spec in (0.3, [0.3, 0.3], [np.full(D.layout.row_length(k), 0.3) for k in range(2)],
                 [0.3 * np.eye(D.layout.row_length(k)) for k in range(2)]):
        ctl = RBFTaskSpaceController(KinematicsOnly(), D, C, G, Gamma=spec)
        dws.append(ctl.evaluate(0.0, q, qd, ref, w).dw)
    for dw in dws[1:]:
        np.testing.assert_allclose(dw, dws[0], rtol=1e-13)


def test_case_1_is_pd_and_does_not_adapt(rng):
    ctl = make(rng, adapt=False)
    q, qd, ref = sample(rng)
    out = ctl.evaluate(0.0, q, qd, ref, ctl.init_state())
    assert not out.dw.any()
    np.testing.assert_allclose(out.Fx, ctl.K @ out.r)


def test_boundary_layers(rng):
    q, qd, ref = sample(rng)
    base = make(rng, ks=0.0).evaluate(0.0, q, qd, ref, np.zeros(make(rng).n_weights))
    r = base.r
    for switching, s in (("sign", np.sign(r)), ("sat", np.clip(r / 0.05, -1, 1)), ("tanh", np.tanh(r / 0.05))):
        ctl = make(rng, ks=2.0, switching=switching, boundary_layer=0.05)
        out = ctl.evaluate(0.0, q, qd, ref, np.zeros(ctl.n_weights))
        np.testing.assert_allclose(out.Fx - base.Fx, 2.0 * s, rtol=1e-12)


def test_bad_gains_and_shapes_name_the_field(rng):
    with pytest.raises(ConfigError, match="controller.K.*positive definite"):
        make(rng, K=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ConfigError, match="controller.Lambda.*length 3"):
        make(rng, Lambda=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="controller.ks"):
        make(rng, ks=-1.0)
    with pytest.raises(ConfigError, match="controller.Gamma"):
        make(rng, Gamma=-0.1)
    with pytest.raises(ConfigError, match="boundary_layer"):
        make(rng, ks=1.0, switching="sat")
    with pytest.raises(ConfigError, match="robot.task: the task is 3-D but the arm has only 2 joints"):
        arm = PlanarArm((1.0, 1.0), (1.0, 1.0), task="pose")
        RBFTaskSpaceController(arm, make_network(3, 3, 2), make_network(3, 3, 4), make_network(3, 1, 2))
