"""Robot models: kinematics against finite differences, dynamics' structural properties, energy.

Finite differences are central with h = 1e-6: truncation ~h²·|f'''| ≈ 1e-12 and round-off
~eps/h ≈ 1e-10, so 1e-7 (absolute, quantities of order 1–10) leaves a wide margin.
"""

import numpy as np
import pytest

from adaptarm.robots import CartesianPointMass, Ge1997TwoLink, PlanarArm
from adaptarm.sim.integrators import integrate_fixed

H = 1e-6
FD_TOL = 1e-7

MODELS = {
    "ge1997": Ge1997TwoLink(payload=0.3),
    "planar3_pose": PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), (0.2, 0.25, 0.1), (0.05, 0.03, 0.01), payload=0.4,
                              payload_inertia=0.002, task="pose"),
    "planar4_position": PlanarArm((0.4, 0.4, 0.3, 0.2), (2.0, 1.5, 1.0, 0.5), payload=0.2),
}


def states(rng, n, count=5):
    return [(rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)) for _ in range(count)]


def D_dot(model, q, qd):
    return (model.mass_matrix(q + H * qd) - model.mass_matrix(q - H * qd)) / (2 * H)


@pytest.mark.parametrize("name", MODELS)
def test_jacobian_and_its_derivative_match_finite_differences(name, rng):
    model = MODELS[name]
    n = model.n_joints
    for q, qd in states(rng, n):
        J = model.jacobian(q)
        J_fd = np.column_stack([(model.forward_kinematics(q + H * e) - model.forward_kinematics(q - H * e)) / (2 * H)
                                for e in np.eye(n)])
        np.testing.assert_allclose(J, J_fd, atol=FD_TOL)
        Jd_fd = (model.jacobian(q + H * qd) - model.jacobian(q - H * qd)) / (2 * H)
        np.testing.assert_allclose(model.jacobian_dot(q, qd), Jd_fd, atol=FD_TOL)


@pytest.mark.parametrize("name", MODELS)
def test_mass_matrix_spd_and_skew_symmetry(name, rng):
    model = MODELS[name]
    for q, qd in states(rng, model.n_joints):
        D = model.mass_matrix(q)
        np.testing.assert_allclose(D, D.T, atol=1e-14)
        assert np.linalg.eigvalsh(D).min() > 0
        N = D_dot(model, q, qd) - 2 * model.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N, -N.T, atol=FD_TOL)  # Property 2, joint space


@pytest.mark.parametrize("name", MODELS)
def test_gravity_is_gradient_of_potential(name, rng):
    model = MODELS[name]
    n = model.n_joints
    for q, _ in states(rng, n, 3):
        grad = [(model.potential_energy(q + H * e) - model.potential_energy(q - H * e)) / (2 * H) for e in np.eye(n)]
        np.testing.assert_allclose(model.gravity(q), grad, atol=1e-6)


def test_christoffel_coriolis_matches_lagrange_equations(rng):
    """C(q,q̇)q̇ equals Ḋq̇ − ½ ∂(q̇ᵀDq̇)/∂q for the planar arm (an independent route)."""
    model = MODELS["planar3_pose"]
    for q, qd in states(rng, 3):
        grad_T = [(model.kinetic_energy(q + H * e, qd) - model.kinetic_energy(q - H * e, qd)) / (2 * H) for e in np.eye(3)]
        np.testing.assert_allclose(model.coriolis_matrix(q, qd) @ qd, D_dot(model, q, qd) @ qd - np.array(grad_T), atol=1e-6)


def test_planar_two_link_equals_lumped_model(rng):
    """The physical planar arm and the paper's lumped form agree when P is computed from link data."""
    m1, m2, l1, l2, c1, c2, I1, I2 = 2.0, 1.5, 1.0, 0.8, 0.45, 0.35, 0.2, 0.1
    arm = PlanarArm((l1, l2), (m1, m2), (c1, c2), (I1, I2), g=9.8, payload=0.3)
    P = (m1 * c1**2 + m2 * l1**2 + I1, m2 * c2**2 + I2, m2 * l1 * c2, m1 * c1 + m2 * l1, m2 * c2)
    lump = Ge1997TwoLink(P=P, l1=l1, l2=l2, payload=0.3)
    for q, qd in states(rng, 2):
        for f in ("mass_matrix", "gravity", "forward_kinematics", "jacobian"):
            np.testing.assert_allclose(getattr(arm, f)(q), getattr(lump, f)(q), atol=1e-13)
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd), lump.coriolis_matrix(q, qd), atol=1e-13)


def test_paper_payload_is_tip_point_mass():
    """M = P + p_l L (Section VI) is exactly a point mass p_l at the tip."""
    base, loaded = Ge1997TwoLink(), Ge1997TwoLink(payload=0.5)
    q = np.array([0.3, 1.1])
    Jt = base.jacobian(q)
    np.testing.assert_allclose(loaded.mass_matrix(q) - base.mass_matrix(q), 0.5 * Jt.T @ Jt, atol=1e-14)
    np.testing.assert_allclose(loaded.gravity(q) - base.gravity(q), 0.5 * 9.8 * Jt[1], atol=1e-14)


def test_paper_inverse_kinematics_default_start():
    arm = Ge1997TwoLink()
    np.testing.assert_allclose(arm.inverse_kinematics([1.0, 1.0], "positive"), [0.0, np.pi / 2], atol=1e-14)
    np.testing.assert_allclose(arm.inverse_kinematics([1.0, 1.0], "negative"), [np.pi / 2, -np.pi / 2], atol=1e-14)


@pytest.mark.parametrize("model", [Ge1997TwoLink(g=0.0), PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), g=0.0)],
                         ids=["ge1997", "planar3"])
def test_energy_conserved_without_torque_and_gravity(model, rng):
    """Zero torque, zero gravity: kinetic energy is constant. RK4 at h = 1 ms over 2 s of
    motion keeps the relative drift far below 1e-8 (global error O(h⁴))."""
    n = model.n_joints
    q0, qd0 = rng.uniform(-1, 1, n), rng.normal(size=n)

    def f(t, y):
        return np.concatenate([y[n:], model.forward_dynamics(y[:n], y[n:], np.zeros(n))])

    y1 = integrate_fixed(f, 0.0, np.concatenate([q0, qd0]), 2.0, 1e-3)
    E0, E1 = model.total_energy(q0, qd0), model.total_energy(y1[:n], y1[n:])
    assert abs(E1 - E0) / E0 < 1e-8


def test_energy_with_gravity_also_conserved(rng):
    model = PlanarArm((0.5, 0.4), (2.0, 1.5))
    y0 = np.array([0.3, -0.2, 0.5, -0.4])

    def f(t, y):
        return np.concatenate([y[2:], model.forward_dynamics(y[:2], y[2:], np.zeros(2))])

    y1 = integrate_fixed(f, 0.0, y0, 2.0, 1e-3)
    assert abs(model.total_energy(y1[:2], y1[2:]) - model.total_energy(y0[:2], y0[2:])) < 1e-7


def test_point_mass():
    pm = CartesianPointMass(mass=2.0, dim=3, force_field=lambda q: q, potential=lambda q: 0.5 * q @ q)
    q = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(pm.forward_dynamics(q, np.zeros(3), np.zeros(3)), -q / 2)
    np.testing.assert_array_equal(pm.jacobian(q), np.eye(3))
    assert pm.with_payload(1.0).mass_matrix(q)[0, 0] == 3.0
