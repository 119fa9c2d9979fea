r"""Theorem 5.1 as a test.

On a Cartesian point mass whose gravity field is itself an RBF expansion, the
networks represent the task-space dynamics exactly: D_x = mI through a bias node,
C_x = 0, G_x = B*ᵀη(q). With k_s = 0 and no modelling error, (5.12) holds with
equality, so along the closed loop

    V(t) + ∫₀ᵗ rᵀ K r dτ = V(0),

V from (5.9) with the weight errors. RK4 at 1 ms has global error ~1e-10 here and the
trapezoidal integral of rᵀKr on the 1 ms samples errs by ~dt²/12·∫|f''| ≈ 1e-6 of V(0),
so the identity is checked to 1e-5 · V(0). The tracking error must also decay (e → 0).
"""

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.rbf import ElementwiseRBF, GaussianRBF, lattice_centres, random_centres
from adaptarm.references import Circle
from adaptarm.robots import CartesianPointMass
from adaptarm.sim import simulate

MASS = 2.0


def exact_plant():
    """The point mass, its networks (D, C, G) and the ideal weights that represent it exactly:
    θ*_kk = m on the bias node, everything else of D_x and all of C_x zero, G_x = B*ᵀη(q)."""
    rng = np.random.default_rng(7)
    eta_basis = GaussianRBF(lattice_centres([[-1, 1], [-1, 1]], 3), 0.8)
    beta_star = rng.normal(scale=3.0, size=(2, eta_basis.size))
    plant = CartesianPointMass(mass=MASS, dim=2, force_field=lambda q: beta_star @ eta_basis(q))
    d_basis = GaussianRBF(random_centres(4, [[-1, 1], [-1, 1]], seed=1), 1.0, bias=True)
    c_basis = GaussianRBF(random_centres(5, [[-1, 1]] * 4, seed=2), 2.0)
    nets = (ElementwiseRBF([[d_basis, d_basis], [d_basis, d_basis]]), ElementwiseRBF([[c_basis, c_basis], [c_basis, c_basis]]),
            ElementwiseRBF([[eta_basis], [eta_basis]]))
    theta = np.zeros(nets[0].size)
    for k in range(2):
        theta[nets[0].layout.block_slice(k, k).stop - 1] = MASS
    return plant, nets, np.concatenate([theta, np.zeros(nets[1].size), beta_star.ravel()])


REF = Circle(center=(0.2, -0.1), radius=0.3, omega=2.0)


@pytest.fixture(scope="module")
def exact_setup():
    plant, nets, w_star = exact_plant()
    ctl = RBFTaskSpaceController(plant, *nets, K=4.0, Lambda=3.0, ks=0.0, Gamma=0.5, Q=0.3, N=2.0)
    return simulate(plant, ctl, REF, q0=[0.6, 0.4], t_final=10.0, dt=1e-3, ideal_weights=w_star)


def test_networks_represent_the_plant_exactly(exact_setup):
    res = exact_setup
    assert res.ok
    # the ideal weights reproduce D_x: V's r-part equals ½ m |r|²
    np.testing.assert_allclose(res.V_r, 0.5 * MASS * np.sum(res.r**2, axis=1), rtol=1e-12)


def test_lyapunov_identity_holds(exact_setup):
    res = exact_setup
    rKr = 4.0 * np.sum(res.r**2, axis=1)
    dissipated = cumulative_trapezoid(rKr, res.t, initial=0.0)
    V0 = res.V[0]
    assert V0 > 1.0
    assert np.max(np.abs(res.V + dissipated - V0)) < 1e-5 * V0
    # and V is non-increasing (5.12), to integration accuracy
    assert np.all(np.diff(res.V) < 1e-9 * V0)


def test_tracking_error_converges(exact_setup):
    """e → 0: the windowed rms error falls window after window (measured 0.28, 0.11, 0.041, 0.023 m over the
    four 2.5 s windows), the last window's peak is under a tenth of the start's (measured 7 %), and r ∈ L2
    with ∫rᵀKr ≤ V(0)."""
    res = exact_setup
    err = res.error_norm
    rms = [np.sqrt(np.mean(err[(res.t >= a) & (res.t < a + 2.5)] ** 2)) for a in (0.0, 2.5, 5.0, 7.5)]
    assert all(a > 1.5 * b for a, b in zip(rms, rms[1:])), rms
    assert err[res.t >= 7.5].max() < 0.1 * err[0]
    dissipated = np.trapezoid(4.0 * np.sum(res.r**2, axis=1), res.t)
    assert dissipated <= res.V[0] * (1 + 1e-6)


# ---------------------------------------------------------------- composite learning
KAPPA = 0.5


@pytest.fixture(scope="module")
def composite_setup():
    """The exact setup of :func:`exact_setup` with composite learning: the networks represent the plant
    exactly and the arm starts at rest, so the prediction error is ε_k = w̃_kᵀφ_f,k and
    V̇ = −rᵀKr − κ‖ε‖² (docs/controllers.md, "Composite learning")."""
    plant, nets, w_star = exact_plant()
    ctl = RBFTaskSpaceController(plant, *nets, K=4.0, Lambda=3.0, ks=0.0, Gamma=0.5, Q=0.3, N=2.0,
                                 learning="composite", composite_gain=KAPPA, filter_bandwidth=8.0)
    return simulate(plant, ctl, REF, q0=[0.6, 0.4], t_final=8.0, dt=1e-3, ideal_weights=w_star)


def test_composite_lyapunov_identity_holds(composite_setup):
    """V(t) + ∫rᵀKr + κ∫‖ε‖² = V(0) to the trapezoid's accuracy (1e-5 of V(0), as above), and V falls."""
    res = composite_setup
    assert res.ok
    eps = res.prediction_error
    assert np.all(np.isfinite(eps)) and np.max(np.abs(eps)) > 1e-2  # the extra term is at work
    dissipated = cumulative_trapezoid(4.0 * np.sum(res.r**2, axis=1) + KAPPA * np.sum(eps**2, axis=1), res.t, initial=0.0)
    V0 = res.V[0]
    assert np.max(np.abs(res.V + dissipated - V0)) < 1e-5 * V0
    assert np.all(np.diff(res.V) < 1e-9 * V0)
    # without the κ‖ε‖² term the balance is off by far more than the tolerance
    only_r = cumulative_trapezoid(4.0 * np.sum(res.r**2, axis=1), res.t, initial=0.0)
    assert np.max(np.abs(res.V + only_r - V0)) > 1e-2 * V0


def test_composite_prediction_error_decays(composite_setup, exact_setup):
    """ε ∈ L2 (the identity bounds κ∫‖ε‖² by V(0)), and it decays: its rms over the last 2 s is below a
    fifth of the first second's (measured 2.12 → 0.28 N). The gradient law records no ε (NaN)."""
    res = composite_setup
    e2 = np.sum(res.prediction_error**2, axis=1)
    rms = lambda a, b: np.sqrt(np.mean(e2[(res.t >= a) & (res.t < b)]))
    assert rms(6.0, 8.0) < 0.2 * rms(0.0, 1.0)
    assert KAPPA * np.trapezoid(e2, res.t) <= res.V[0]
    assert np.all(np.isnan(exact_setup.prediction_error))


@pytest.fixture(scope="module")
def memory_setup():
    """A point mass whose D_x (bias nodes), C_x = 0 (bias nodes) and G_x (a 3×3 lattice) the networks
    represent exactly, tracking a sum of sines, with composite learning's memory form (κ = 5, λ_m = 0.1/s)."""
    from adaptarm.references.sines import Sines

    rng = np.random.default_rng(7)
    eta_basis = GaussianRBF(lattice_centres([[-0.6, 0.6], [-0.6, 0.6]], 3), 0.5)
    beta_star = rng.normal(scale=3.0, size=(2, eta_basis.size))
    plant = CartesianPointMass(mass=MASS, dim=2, force_field=lambda q: beta_star @ eta_basis(q))
    b2, b4 = GaussianRBF(np.zeros((0, 2)), 1.0, bias=True), GaussianRBF(np.zeros((0, 4)), 1.0, bias=True)
    nets = (ElementwiseRBF([[b2, b2], [b2, b2]]), ElementwiseRBF([[b4, b4], [b4, b4]]), ElementwiseRBF([[eta_basis], [eta_basis]]))
    w_star = np.concatenate([[MASS, 0.0, 0.0, MASS], np.zeros(nets[1].size), beta_star.ravel()])
    ref = Sines(center=(0.0, 0.0), terms=[[0, 0.3, 1.3, 0.0], [0, 0.15, 3.1, 1.0], [1, 0.3, 1.7, 0.5], [1, 0.15, 2.3, 0.0]])
    ctl = RBFTaskSpaceController(plant, *nets, K=4.0, Lambda=3.0, ks=0.0, Gamma=0.5, Q=0.3, N=2.0, learning="composite",
                                 composite_gain=5.0, filter_bandwidth=8.0, memory_forgetting=0.1)
    return ctl, simulate(plant, ctl, ref, q0=[0.0, 0.0], t_final=6.0, dt=1e-3, ideal_weights=w_star)


def test_memory_form_dissipates_and_learns_the_weights(memory_setup):
    """The memory form adds −κ Σ_k w̃_kᵀΘ_k w̃_k ≤ 0 to V̇ (docs/controllers.md): V never rises, V(t) + ∫rᵀKr
    stays below V(0) by a margin (the memory's own dissipation), the accumulated Θ_k is positive definite
    (interval excitation reached), and the weight error falls to under 40 % of its start in 6 s (measured
    30 %; the gradient laws alone on the same run leave 66 % after 8 s)."""
    ctl, res = memory_setup
    assert res.ok
    V0 = res.V[0]
    assert np.all(np.diff(res.V) < 1e-9 * V0)
    only_r = cumulative_trapezoid(4.0 * np.sum(res.r**2, axis=1), res.t, initial=0.0)
    assert res.V[-1] + only_r[-1] < 0.9 * V0
    assert min(ctl.excitation(res.final_state[4:])) > 0
    Vw = res.V - res.V_r
    assert Vw[-1] < 0.4 * Vw[0]
