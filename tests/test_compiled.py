"""The compiled (numba) path pinned to the readable numpy path.

Both integrate the same equations with the same RK4 steps; they differ only in the order of
floating-point operations (vectorised block sums, hand-written small linear algebra), so over
the paper's 10 s study every recorded signal agrees to 1e-9 (observed: ~1e-13).
"""

import numpy as np
import pytest

from adaptarm import compiled
from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, ge1997_config
from adaptarm.rbf import make_network
from adaptarm.references import Circle, Setpoint
from adaptarm.robots import CartesianPointMass, PlanarArm
from adaptarm.sim import PayloadChange, simulate

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

TOL = 1e-9


def both(plant, ctl, ref, **kw):
    a = simulate(plant, ctl, ref, backend="numpy", **kw)
    b = simulate(plant, ctl, ref, backend="numba", **kw)
    assert a.info["backend"] == "numpy" and b.info["backend"] == "numba"
    return a, b


def max_diff(a, b):
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    assert set(a.signals) == set(b.signals)
    out = {}
    for k in a.signals:
        x, y = a.signals[k], b.signals[k]
        assert x.shape == y.shape, k
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        out[k] = float(np.nanmax(np.abs(x - y))) if np.any(np.isfinite(x)) else 0.0
    return out


@pytest.mark.parametrize("case", [1, 2])
def test_paper_study_identical_on_both_paths(case):
    scn = build_scenario(ge1997_config(case))
    a, b = both(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=10.0, dt=1e-3, events=scn.events)
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]
    np.testing.assert_allclose(a.final_state, b.final_state, atol=TOL)
    assert a.events == b.events


def test_planar3_pose_ragged_lhs_networks_with_bias_and_boundary_layer():
    """A 3-link arm, pose task, ragged per-element LHS networks with bias nodes, sat boundary layer,
    payload on and off: everything the compiled path supports, against numpy."""
    arm = PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), task="pose")
    ranges_q = [[-2, 2]] * 3
    D = make_network(3, 3, 3, layout="lhs", nodes=np.arange(9).reshape(3, 3) + 2, ranges=ranges_q, seed=1,
                     per_element=True, bias=True, sigma2=2.0)
    C = make_network(3, 3, 6, layout="random", nodes=6, ranges=[[-2, 2]] * 6, seed=2, sigma2=4.0)
    G = make_network(3, 1, 3, layout="lattice", ranges=ranges_q, points=3, bias=True, sigma2=1.0)
    ctl = RBFTaskSpaceController(arm, D, C, G, K=[8.0, 8.0, 2.0], Lambda=4.0, ks=0.5, switching="sat",
                                 boundary_layer=0.05, Gamma=[0.5, 0.4, 0.3], Q=0.1, N=[3.0, 3.0, 1.0])
    q0 = np.array([0.3, 0.9, -0.6])
    x0 = arm.forward_kinematics(q0)
    ref = Circle(center=tuple(x0), radius=0.08, omega=2.0, axes=(0, 1))
    ev = [PayloadChange(0.7, 0.4), PayloadChange(1.3, 0.0)]
    a, b = both(arm, ctl, ref, q0=q0, t_final=2.0, dt=1e-3, events=ev, record_every=3)
    assert a.ok and b.ok
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]


def test_tanh_switching_and_setpoint():
    scn = build_scenario(ge1997_config(2, t_final=1.0))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, ks=2.0,
                                 switching="tanh", boundary_layer=0.02, Gamma=0.02, Q=0.1, N=5.0)
    a, b = both(scn.plant, ctl, Setpoint((1.1, 0.9)), q0=scn.q0, t_final=1.0, dt=1e-3)
    assert max(max_diff(a, b).values()) < TOL


def test_divergence_stops_with_the_same_status_on_both_paths():
    """A destabilising (huge) adaptation gain with a tight state bound: both stop at the same step."""
    scn = build_scenario(ge1997_config(2))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0,
                                 Gamma=2e3, Q=2e3, N=5e3)
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=10.0, dt=1e-3, state_bound=50.0)
    assert a.status == b.status and a.status in ("diverged", "nonfinite", "failed")
    assert a.t.size == b.t.size and a.t.size > 1
    assert a.message == b.message


def test_auto_falls_back_to_numpy_where_there_is_no_compiled_form():
    plant = CartesianPointMass(mass=1.0, dim=2)
    nets = (make_network(2, 2, 2, nodes=3), make_network(2, 2, 4, nodes=3), make_network(2, 1, 2, nodes=3))
    ctl = RBFTaskSpaceController(plant, *nets)
    res = simulate(plant, ctl, Setpoint((0.1, 0.1)), q0=[0.0, 0.0], t_final=0.01)
    assert res.info["backend"] == "numpy"
    with pytest.raises(ConfigError, match="no compiled form"):
        simulate(plant, ctl, Setpoint((0.1, 0.1)), q0=[0.0, 0.0], t_final=0.01, backend="numba")
    scn = build_scenario(ge1997_config(2, t_final=0.05))
    res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.05, method="RK45")
    assert res.info["backend"] == "numpy"


@pytest.mark.parametrize("robust", [dict(sigma_mod=0.05), dict(e_mod=0.2), dict(projection_radius=1.0),
                                    dict(dead_zone=0.02)], ids=["sigma", "emod", "projection", "deadzone"])
def test_noise_saturation_and_robust_adaptation_on_both_paths(robust):
    from adaptarm.sim.faults import Faults

    scn = build_scenario(ge1997_config(2))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, Gamma=0.02, Q=0.1,
                                 N=5.0, **robust)
    faults = Faults(noise_q=1e-3, noise_qd=1e-2, seed=4, tau_max=(60.0, 15.0))
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=3.0, dt=1e-3, events=scn.events, faults=faults)
    assert a.ok and b.ok
    assert np.abs(a.tau[:, 0]).max() <= 60.0 + 1e-12
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]
