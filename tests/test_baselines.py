"""Baseline controllers, robust adaptation laws and faults."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from adaptarm.controllers import ComputedTorque, LewisNN, RBFTaskSpaceController, SlotineLi2Link, TaskSpacePD
from adaptarm.controllers.slotine_li import regressor_2link
from adaptarm.errors import ConfigError, ShapeError
from adaptarm.experiments import build_scenario, ge1997_config, ge1997_config_dict, parse_config, run_scenario
from adaptarm.references import Circle, Polyline, Setpoint
from adaptarm.results import tracking_metrics
from adaptarm.robots import Ge1997TwoLink
from adaptarm.sim import simulate
from adaptarm.sim.faults import Faults


def test_pd_baseline_is_the_papers_case_1():
    scn = build_scenario(ge1997_config(1, t_final=2.0))
    a = run_scenario(scn)
    b = simulate(scn.plant, TaskSpacePD(scn.controller.kinematics, K=10.0, Lambda=5.0), scn.reference, q0=scn.q0,
                 t_final=2.0, dt=1e-3, events=scn.events, backend="numpy")
    np.testing.assert_allclose(a.x, b.x, atol=1e-10)
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-8)


def test_computed_torque_with_the_exact_model_gives_linear_error_dynamics():
    """With the exact model (payload known), ë + K_d ė + K_p e = 0: the error equals the solution of
    that linear ODE from the same initial error (tolerance: RK4 at 1 ms, ~1e-9)."""
    plant = Ge1997TwoLink(payload=0.5)
    ref = Circle(center=(1.0, 1.0), radius=0.2, omega=np.pi)
    Kp, Kd = 64.0, 16.0
    ctl = ComputedTorque(plant, Kp=Kp, Kd=Kd)
    q0 = plant.inverse_kinematics([1.0, 1.0])
    res = simulate(plant, ctl, ref, q0=q0, t_final=2.0, dt=1e-3)
    x0, v0, _ = ref.evaluate(0.0)
    e0 = x0 - plant.forward_kinematics(q0)
    ed0 = v0 - plant.jacobian(q0) @ np.zeros(2)
    lin = solve_ivp(lambda t, y: np.concatenate([y[2:], -Kd * y[2:] - Kp * y[:2]]), (0, 2.0), np.concatenate([e0, ed0]),
                    t_eval=res.t, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(res.e, lin.y[:2].T, atol=1e-7)


def test_slotine_li_regressor_reproduces_the_model(rng):
    """Y(q, q̇, q̇_r, q̈_r) M = D q̈_r + C q̇_r + G for the lumped 2-link arm (eq. 6.1)."""
    arm = Ge1997TwoLink(payload=0.3)
    for _ in range(10):
        q, qd, vr, ar = rng.normal(size=(4, 2))
        Y = regressor_2link(q, qd, vr, ar, arm.g)
        np.testing.assert_allclose(Y @ arm.M, arm.mass_matrix(q) @ ar + arm.coriolis_matrix(q, qd) @ vr + arm.gravity(q),
                                   rtol=1e-12, atol=1e-12)


def test_slotine_li_reports_its_learned_model_in_task_space(rng):
    """Slotine–Li's learned model is the arm's structure with the estimated parameters M̂: at M̂ = M (the plant's
    own) its D̂_x, Ĉ_x, Ĝ_x are the plant's task-space D_x, C_x, G_x (eq. 4.3–4.5) to round-off."""
    from adaptarm.taskspace import task_space_dynamics

    arm = Ge1997TwoLink(payload=0.3)
    ctl = SlotineLi2Link(arm, Gamma=[2, 2, 2, 5, 5])
    for _ in range(5):
        q = np.array([0.1, 1.4]) + 0.2 * rng.normal(size=2)
        qd = rng.normal(size=2)
        ref = (arm.forward_kinematics(q) + 0.01, rng.normal(size=2), rng.normal(size=2))
        out = ctl.evaluate(0.0, q, qd, ref, arm.M)
        ts = task_space_dynamics(arm, q, qd)
        for hat, true in ((out.Dx_hat, ts.Dx), (out.Cx_hat, ts.Cx), (out.Gx_hat, ts.Gx)):
            np.testing.assert_allclose(hat, true, rtol=1e-10, atol=1e-10 * np.abs(true).max())
    # a run reports what it learned, as the paper's controller does (metrics.json's "learned")
    d = ge1997_config_dict(2, t_final=2.5)
    d["controller"] = {"type": "slotine_li", "K": 10.0, "Lambda": 5.0, "Gamma": [2.0, 2.0, 2.0, 5.0, 5.0]}
    res = run_scenario(build_scenario(parse_config(d)))
    errors = res.info["learned"]["model_error_last_2s"]
    assert all(np.isfinite(errors[k]) for k in ("D", "C", "G", "Cv")) and errors["D"] < 1.0


def test_slotine_li_and_lewis_track_the_papers_circle():
    scn = build_scenario(ge1997_config(2, t_final=10.0))
    kin = scn.controller.kinematics
    for ctl, bound in ((SlotineLi2Link(kin, Gamma=[2, 2, 2, 5, 5]), 0.02), (LewisNN(kin), 0.05)):
        res = simulate(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=10.0, dt=1e-3, events=scn.events, record_every=5)
        m = tracking_metrics(res)
        assert res.ok and m["rms_error_4_10"] < bound, (type(ctl).__name__, m["rms_error_4_10"])


def test_lewis_tuning_law_is_e_modification(rng):
    kin = Ge1997TwoLink()
    ctl = LewisNN(kin, nodes=20, F=3.0, kappa=0.2)
    s = rng.normal(size=ctl.n_weights)
    q, qd = np.array([0.2, 1.2]), rng.normal(size=2)
    ref = (np.array([1.1, 0.9]), rng.normal(size=2), rng.normal(size=2))
    out = ctl.evaluate(0.0, q, qd, ref, s)
    phi = ctl.basis(np.concatenate([q, qd, out.xr_dot, out.xr_ddot]))
    W = s.reshape(ctl.L, 2)
    np.testing.assert_allclose(out.dw.reshape(ctl.L, 2), 3.0 * (np.outer(phi, out.r) - 0.2 * np.linalg.norm(out.r) * W))
    np.testing.assert_allclose(out.Fx, W.T @ phi + ctl.K @ out.r)


def _paper_ctl(**kw):
    c = build_scenario(ge1997_config(2)).controller
    return RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, Gamma=0.02, Q=0.1, N=5.0, **kw)


def test_robust_laws(rng):
    base = _paper_ctl()
    w = rng.normal(size=base.n_weights) * 0.1
    q, qd = np.array([0.1, 1.4]), rng.normal(size=2)
    ref = (np.array([1.1, 0.95]), rng.normal(size=2), rng.normal(size=2))
    raw = base.evaluate(0.0, q, qd, ref, w)
    gw = base._gain_times(w)
    sig = _paper_ctl(sigma_mod=0.3).evaluate(0.0, q, qd, ref, w)
    np.testing.assert_allclose(sig.dw, raw.dw - 0.3 * gw, rtol=1e-12, atol=1e-15)
    em = _paper_ctl(e_mod=0.7).evaluate(0.0, q, qd, ref, w)
    np.testing.assert_allclose(em.dw, raw.dw - 0.7 * np.linalg.norm(raw.r) * gw, rtol=1e-12, atol=1e-15)
    dz = _paper_ctl(dead_zone=np.linalg.norm(raw.r) * 1.01).evaluate(0.0, q, qd, ref, w)
    assert dz.dw.shape == raw.dw.shape and not dz.dw.any()
    np.testing.assert_array_equal(_paper_ctl(dead_zone=np.linalg.norm(raw.r) * 0.99).evaluate(0.0, q, qd, ref, w).dw,
                                  raw.dw)  # outside the dead zone the law is untouched
    # projection, both branches. The paper's law does not depend on the weights, so ±w see the same
    # raw ẇ: at w_out it points out of the ball, at w_in = −w_out into it.
    w_out = w if w @ raw.dw > 0 else -w
    w_in = -w_out
    assert base.evaluate(0.0, q, qd, ref, w_in).dw @ w_in < 0 < base.evaluate(0.0, q, qd, ref, w_out).dw @ w_out
    R = 0.999 * float(np.linalg.norm(w))  # just inside the weights' norm: the projection is active
    proj = _paper_ctl(projection_radius=R)
    # outward on the surface: the normal component is removed and the norm stops growing (wᵀẇ = 0)
    pr = proj.evaluate(0.0, q, qd, ref, w_out)
    assert abs(w_out @ pr.dw) < 1e-10 * np.linalg.norm(raw.dw) * R
    assert np.linalg.norm(pr.dw - raw.dw) > 1e-3 * np.linalg.norm(raw.dw)  # it did act
    # inward: the law is left alone
    np.testing.assert_array_equal(proj.evaluate(0.0, q, qd, ref, w_in).dw, raw.dw)
    # inside the ball: left alone whatever the direction
    np.testing.assert_array_equal(_paper_ctl(projection_radius=2 * R).evaluate(0.0, q, qd, ref, w_out).dw, raw.dw)
    # small weights (found by mutation testing): 0 < wᵀẇ < 1 and wᵀΓw < 1 still project
    w_small = w_out * (0.01 / float(w_out @ raw.dw))
    assert 0 < w_small @ raw.dw < 1 and w_small @ base._gain_times(w_small) < 1
    pr = _paper_ctl(projection_radius=0.999 * float(np.linalg.norm(w_small))).evaluate(0.0, q, qd, ref, w_small)
    assert abs(w_small @ pr.dw) < 1e-10 * np.linalg.norm(raw.dw) * np.linalg.norm(w_small)


def test_projection_keeps_weights_in_the_ball():
    scn = build_scenario(ge1997_config(2, t_final=5.0))
    """Without projection the weights reach ‖ŵ‖ ≈ 4.9 (Case 2); with R = 2 they stay on the ball.
    In continuous time ‖ŵ‖ ≤ R exactly; RK4 steps along the tangent of the sphere creep outward by
    O(dt²·|ẇ|²/R) per step, so 1 % over 5 s is allowed."""
    res = simulate(scn.plant, _paper_ctl(projection_radius=2.0), scn.reference, q0=scn.q0, t_final=5.0, events=scn.events)
    free = simulate(scn.plant, _paper_ctl(), scn.reference, q0=scn.q0, t_final=5.0, events=scn.events)
    assert free.weight_norm.max() > 4.0
    assert res.ok and res.weight_norm.max() <= 2.0 * 1.01
    assert res.weight_norm.max() > 1.9


def test_faults_noise_is_seeded_and_saturation_clips():
    d = ge1997_config_dict(2, t_final=1.0)
    d["faults"] = {"noise_q": 1e-3, "noise_qd": 1e-2, "seed": 7, "tau_max": [30.0, 30.0]}
    a = run_scenario(build_scenario(parse_config(d)))
    b = run_scenario(build_scenario(parse_config(d)))
    d["faults"]["seed"] = 8
    c = run_scenario(build_scenario(parse_config(d)))
    np.testing.assert_array_equal(a.x, b.x)
    assert np.abs(a.x - c.x).max() > 1e-6
    assert np.abs(a.tau).max() <= 30.0 and np.isclose(np.abs(a.tau).max(), 30.0)
    assert a.info["faults"]["seed"] == 7


def test_delay_feeds_the_controller_the_past_state():
    """With delay d the controller's torque at t equals its torque computed from the state at t − d."""
    scn = build_scenario(ge1997_config(1, t_final=0.5))
    d = 0.02
    res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.5, dt=1e-3, faults=Faults(delay=d))
    i, j = np.searchsorted(res.t, 0.3), np.searchsorted(res.t, 0.3 - d)
    w = scn.controller.init_state()
    ref = scn.reference.evaluate(res.t[i])
    expected = scn.controller.evaluate(res.t[i], res.q[j], res.qd[j], ref, w).tau
    np.testing.assert_allclose(res.tau[i], expected, rtol=1e-10, atol=1e-10)
    with pytest.raises(ConfigError, match="delay"):
        simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.5, dt=1e-3, faults=Faults(delay=1e-4))


def test_friction_and_external_force_enter_the_plant():
    arm = Ge1997TwoLink()
    f = Faults(viscous=0.5, coulomb=0.3, coulomb_eps=0.01, ext_force_step=(2.0, -1.0), ext_force_step_time=1.0,
               ext_force_amplitude=(0.5, 0.0), ext_force_omega=2.0)
    q, qd, tau = np.array([0.2, 1.1]), np.array([0.4, -0.3]), np.array([1.0, 2.0])
    t = 1.5
    F = np.array([2.0, -1.0]) + np.array([0.5, 0.0]) * np.sin(3.0)
    expected = tau - 0.5 * qd - 0.3 * np.tanh(qd / 0.01) + arm.jacobian(q).T @ F
    np.testing.assert_allclose(f.plant_torque(arm, t, q, qd, tau), expected)
    np.testing.assert_allclose(f.ext_force(0.5, 2), [0.5 * np.sin(1.0), 0.0])  # step not yet on


def test_wrong_link_lengths_degrade_tracking():
    d = ge1997_config_dict(2, t_final=4.0)
    good = tracking_metrics(run_scenario(build_scenario(parse_config(d))))
    d["controller"]["kinematics_lengths"] = [1.1, 0.9]
    bad_res = run_scenario(build_scenario(parse_config(d)))
    bad = tracking_metrics(bad_res)
    assert bad_res.ok and bad["final_error"] > 3 * good["final_error"]  # the controller tracks the wrong point
    d["controller"]["kinematics_lengths"] = [1.0]
    with pytest.raises(ConfigError, match="kinematics_lengths"):
        build_scenario(parse_config(d))


def test_bad_references_and_arrays():
    scn = build_scenario(ge1997_config(2, t_final=0.1))
    poly = Polyline(times=(0.0, 1.0, 2.0), points=((1.0, 1.0), (1.2, 1.0), (1.2, 1.2)))
    with pytest.raises(ConfigError, match="twice differentiable"):
        simulate(scn.plant, scn.controller, poly, q0=scn.q0, t_final=0.1)

    class NaNRef(Setpoint):
        def evaluate(self, t):
            x, v, a = super().evaluate(t)
            return x, v, a * np.nan

    with pytest.raises(ShapeError, match="NaN"):
        simulate(scn.plant, scn.controller, NaNRef((1.0, 1.0)), q0=scn.q0, t_final=0.1)
    with pytest.raises(ShapeError, match="q0: contains NaN"):
        simulate(scn.plant, scn.controller, scn.reference, q0=[np.nan, 0.0], t_final=0.1)
    with pytest.raises(ShapeError, match="q0: expected shape"):
        simulate(scn.plant, scn.controller, scn.reference, q0=[0.0, 0.0, 0.0], t_final=0.1)
    d = ge1997_config_dict(2)
    d["reference"] = {"type": "polyline", "times": [0.0, 1.0], "points": [[1.0, 1.0], [1.1, 1.0]]}
    scn2 = build_scenario(parse_config(d))
    with pytest.raises(ConfigError, match="reference.type"):
        run_scenario(scn2)
