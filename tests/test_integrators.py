"""RK4's convergence order, events landing on their time, and the scipy solver path."""

import numpy as np

from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.experiments import build_scenario, ge1997_config, run_scenario
from adaptarm.rbf import make_network
from adaptarm.references import Setpoint
from adaptarm.robots import CartesianPointMass
from adaptarm.sim import PayloadChange, simulate
from adaptarm.sim.integrators import integrate_fixed, step_count


def test_rk4_is_fourth_order():
    """y' = y cos t, y(0) = 1 has y = exp(sin t); halving h divides the error by ≈ 16."""
    f = lambda t, y: y * np.cos(t)
    exact = np.exp(np.sin(2.0))
    errs = [abs(integrate_fixed(f, 0.0, np.array([1.0]), 2.0, h)[0] - exact) for h in (0.1, 0.05, 0.025, 0.0125)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.8) & (orders < 4.2)), orders


def test_step_count_hits_interval_end():
    assert step_count(0.0, 4.0, 1e-3) == 4000
    assert step_count(0.0, 0.0105, 1e-3) == 11


def _point_mass_loop():
    plant = CartesianPointMass(mass=1.0, dim=2)
    nets = (make_network(2, 2, 2, nodes=3), make_network(2, 2, 4, nodes=3), make_network(2, 1, 2, nodes=3))
    ctl = RBFTaskSpaceController(plant, *nets, K=5.0, Lambda=2.0)
    return plant, ctl, Setpoint((0.3, -0.2))


def test_event_lands_exactly_on_its_time():
    plant, ctl, ref = _point_mass_loop()
    t_ev = 0.0105  # not on the 1 ms grid
    res = simulate(plant, ctl, ref, q0=[0.0, 0.0], t_final=0.03, dt=1e-3, events=[PayloadChange(t_ev, 0.5)])
    assert res.ok
    assert np.any(res.t == t_ev)
    i = int(np.flatnonzero(res.t == t_ev)[0])
    assert np.all(res.payload[:i] == 0.0) and np.all(res.payload[i:] == 0.5)
    assert np.all(np.diff(res.t) <= 1e-3 + 1e-15)
    # the state at the event equals integrating the first segment on its own
    first = simulate(plant, ctl, ref, q0=[0.0, 0.0], t_final=t_ev, dt=1e-3)
    np.testing.assert_array_equal(first.q[-1], res.q[i])
    assert res.events == [{"type": "payload", "t": t_ev, "mass": 0.5}]


def test_payload_change_alters_the_dynamics():
    plant, ctl, ref = _point_mass_loop()
    a = simulate(plant, ctl, ref, q0=[0.0, 0.0], t_final=0.5, dt=1e-3)
    b = simulate(plant, ctl, ref, q0=[0.0, 0.0], t_final=0.5, dt=1e-3, events=[PayloadChange(0.2, 3.0)])
    i = np.searchsorted(a.t, 0.2)
    np.testing.assert_array_equal(a.q[: i + 1], b.q[: i + 1])
    assert np.abs(a.q[-1] - b.q[-1]).max() > 1e-3


def test_scipy_solver_agrees_with_rk4_on_the_paper_study():
    """2 s of Case 2 (through no event) with RK4 at 1 ms and with DOP853 at rtol 1e-9:
    RK4's global error at this step is ~1e-9, so the two agree to 1e-6 m."""
    rk = run_scenario(build_scenario(ge1997_config(2, t_final=2.0)))
    cfg = ge1997_config(2, t_final=2.0).model_copy(update={"solver": ge1997_config(2, t_final=2.0).solver.model_copy(update={"method": "DOP853", "rtol": 1e-9, "atol": 1e-11})})
    ad = run_scenario(build_scenario(cfg))
    assert rk.ok and ad.ok
    np.testing.assert_allclose(rk.t, ad.t, atol=1e-12)
    assert np.abs(rk.x - ad.x).max() < 1e-6
