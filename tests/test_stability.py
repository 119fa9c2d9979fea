"""Sampled-data margins: predicted limits against runs just inside and just past them."""

import numpy as np
import pytest

import adaptarm as aa
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, ge1997_config_dict, parse_config, run_scenario
from adaptarm.robots import CartesianPointMass
from adaptarm.stability import StabilityWarning, check_margins, sampled_margins

H = 1e-2  # a 100 Hz controller
ARM = CartesianPointMass(mass=2.0, dim=2)  # D_x = 2 kg·I everywhere: the limits are exact numbers
REF = aa.Setpoint((0.3, -0.2))


def _ctl(K, adapt=False, N=1.0, sigma=0.0):
    nets = (aa.make_network(2, 2, 2, nodes=1, sigma2=10.0), aa.make_network(2, 2, 4, nodes=1, sigma2=10.0),
            aa.make_network(2, 1, 2, nodes=1, sigma2=10.0))
    return aa.RBFTaskSpaceController(ARM, *nets, K=K, Lambda=1.0, adapt=adapt, Gamma=1e-9, Q=1e-9, N=N, sigma_mod=sigma)


def _margin(ctl, field):
    return next(m for m in sampled_margins(ARM, ctl, REF, [0.0, 0.0], [0.0, 0.0], 10.0, H) if m.field == field)


def _run(ctl, t_final=10.0):
    return aa.simulate(ARM, ctl, REF, q0=[0.0, 0.0], t_final=t_final, mode="sampled", control_dt=H, backend="numpy",
                       state_bound=1e3)


def test_K_margin_is_h_K_over_mass_and_marks_the_edge():
    limit_K = 2.0 * 2.0 / H  # h·K/m = 2
    assert _margin(_ctl(100.0), "controller.K").factor == pytest.approx(H * 100.0 / 2.0, rel=1e-12)
    inside, past = _run(_ctl(0.97 * limit_K)), _run(_ctl(1.03 * limit_K))
    assert inside.ok and inside.error_norm[-1] < 1e-3
    assert past.status == "diverged"


def test_adaptation_margin_marks_the_edge():
    """Integral action of the adaptation (here the G network alone): h·p/K < 1."""
    unit = _margin(_ctl(100.0, adapt=True, N=1.0), "controller.Gamma").factor
    N_limit = 1.0 / unit
    inside = _run(_ctl(100.0, adapt=True, N=0.97 * N_limit), 20.0)
    past = _run(_ctl(100.0, adapt=True, N=1.03 * N_limit), 20.0)
    assert _margin(_ctl(100.0, adapt=True, N=0.97 * N_limit), "controller.Gamma").factor == pytest.approx(0.97)
    assert inside.ok and inside.error_norm[-1] < 1e-3
    half = past.t.size // 2
    assert past.error_norm[-1] > 0.3 and past.error_norm[half:].max() > past.error_norm[:half].max()  # growing


def test_sigma_margin_marks_the_edge():
    N = 50.0
    inside = _run(_ctl(100.0, adapt=True, N=N, sigma=0.97 * 2.0 / (H * N)), 20.0)
    past = _run(_ctl(100.0, adapt=True, N=N, sigma=1.03 * 2.0 / (H * N)), 20.0)
    assert inside.ok and np.nanmax(inside.weight_norm) < 1.0
    assert past.status == "diverged" or np.nanmax(past.weight_norm) > 1e3


def _sampled_two_link(**controller):
    d = ge1997_config_dict(2, t_final=1.0)
    d["solver"].update(mode="sampled", control_dt=0.02)
    d["controller"].update(controller)
    return d


def test_a_run_past_its_margin_is_refused_naming_the_gain():
    base = build_scenario(parse_config(_sampled_two_link()))
    k10 = next(m for m in sampled_margins(base.plant, base.controller, base.reference, base.q0, base.qd0, 1.0, 0.02)
               if m.field == "controller.K").factor
    d = _sampled_two_link(K=10.0 * 2.5 / k10)  # 125 % of the K margin
    with pytest.raises(ConfigError, match=r"^controller\.K: sampled-data margin gone: h·λmax\(D_x⁻¹K\) = 2\.5 at"
                                          r" control_dt = 0\.02 s, limit 2"):
        run_scenario(build_scenario(parse_config(d)))
    d["solver"]["stability_check"] = "warn"
    with pytest.warns(StabilityWarning, match="controller.K: sampled-data margin gone"):
        res = run_scenario(build_scenario(parse_config(d)))
    assert any(m["field"] == "controller.K" and m["used"] > 1 for m in res.info["stability"])
    d["solver"]["stability_check"] = "off"
    res = run_scenario(build_scenario(parse_config(d)))
    assert "stability" not in res.info


def test_leak_and_filter_margins_are_reported():
    d = _sampled_two_link(sigma_mod=0.5, e_mod=0.1, saturation="augmented", tau_limits=100.0,
                          augmentation_bandwidth=50.0)
    scn = build_scenario(parse_config(d))
    got = {m.field: m for m in sampled_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, 1.0, 0.02)}
    assert got["controller.sigma_mod"].factor == pytest.approx(0.02 * 0.5 * 5.0)  # γmax = N = 5
    assert got["controller.augmentation_bandwidth"].factor == pytest.approx(1.0)
    # the e-modification margin h·ν·‖r(0)‖·γmax with r(0) = ẋ_d(0) + Λ(x_d(0) − x(0)) − J q̇(0), by hand
    # (a margin computed without the Λe(0) term survived a mutation run: this start is off the circle)
    ctl, q0 = scn.controller, np.asarray(scn.q0, float)
    x_d, v_d, _ = scn.reference.evaluate(0.0)
    r0 = v_d + ctl.Lambda @ (x_d - scn.plant.forward_kinematics(q0)) - scn.plant.jacobian(q0) @ scn.qd0
    assert np.linalg.norm(ctl.Lambda @ (x_d - scn.plant.forward_kinematics(q0))) > 0.1 * np.linalg.norm(r0)
    assert got["controller.e_mod"].factor == pytest.approx(0.02 * 0.1 * np.linalg.norm(r0) * 5.0, rel=1e-12)
    notes = check_margins([got["controller.augmentation_bandwidth"]], 0.02, "refuse")  # 50 %: no note
    assert notes == []


def test_cli_refuses_in_one_line(tmp_path):
    import subprocess
    import sys

    cfg = tmp_path / "fast.toml"
    cfg.write_text('name = "fast"\n[robot]\nmodel = "ge1997_two_link"\n[initial]\nq = [0.0, 1.5707963267948966]\n'
                   '[reference]\ntype = "circle"\ncenter = [1.0, 1.0]\nradius = 0.2\nomega = 3.141592653589793\n'
                   '[controller]\nK = 2000.0\n[solver]\nmode = "sampled"\ncontrol_dt = 0.02\nt_final = 1.0\n')
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(cfg), "--out", str(tmp_path / "o"), "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("adaptarm: error: controller.K: sampled-data margin gone")
    assert r.stderr.count("\n") == 1


def test_ur5_example_sits_near_its_K_margin():
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from adaptarm.experiments import load_config

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "ur5_circle.toml")
    scn = build_scenario(cfg)
    k = next(m for m in sampled_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, cfg.solver.t_final,
                                        cfg.solver.control_dt) if m.field == "controller.K")
    assert 1.6 < k.factor < 1.9  # 1.75: a warning, not a refusal


def test_reachability_and_the_margins_read_one_walk_of_the_arm(monkeypatch):
    """Building and running a scenario walks the arm along its reference once (``reach.walk_reference``): the
    reachability verdict and the pre-run margins read the same samples. The walk's verdict equals a walk made by
    ``check_reachable`` itself, and a bad reference is refused the same way from the kept walk."""
    from adaptarm import reach
    from adaptarm.experiments import ge1997_config
    from adaptarm.experiments.scenario import scenario_walk

    calls = []
    real = reach.walk_reference
    monkeypatch.setattr(reach, "walk_reference", lambda *a, **k: calls.append(a[3]) or real(*a, **k))
    d = ge1997_config(2).model_dump(mode="json")
    d["solver"]["t_final"] = 0.731  # a horizon no other test uses: a walk of its own (walks are kept by content)
    scn = build_scenario(parse_config(d))
    run_scenario(scn)
    assert calls == [0.731]
    walk = scenario_walk(scn)
    assert walk.reach() == reach.check_reachable(scn.plant, scn.reference, scn.q0, 0.731)
    assert walk.path[0].size == walk.walked.t.size >= reach.REACH_SAMPLES

    d["reference"]["radius"] = 5.0  # far outside the 2-link arm's 2 m reach
    with pytest.raises(ConfigError, match="outside the arm's workspace") as first:
        build_scenario(parse_config(d))
    with pytest.raises(ConfigError) as again:  # the kept walk's verdict, the same line
        build_scenario(parse_config(d))
    assert str(again.value) == str(first.value)


def _per_sample_margins(scn, t_final, h):
    """The K and adaptation margins of the module docstring computed sample by sample, with numpy's one-matrix
    routines (``solve``, ``eig``, ``lstsq``) and one network evaluation per input: the reference the stacked
    computation of :func:`sampled_margins` is held to."""
    from adaptarm.stability import ReferenceWalk

    plant, ctl, ref = scn.plant, scn.controller, scn.reference
    ts, qs = ReferenceWalk(plant, ref, scn.q0, t_final).path
    K = ctl.K
    best_k, best_p, rows = (0.0, 0.0, 0), (0.0, 0.0, 0), []
    for t, q in zip(ts, qs):
        J = plant.jacobian(q)
        lam, vec = np.linalg.eig(J @ np.linalg.solve(plant.mass_matrix(q), J.T) @ K)
        if lam.real.max() > best_k[0]:
            best_k = (lam.real.max(), t, int(np.argmax(np.abs(vec[:, np.argmax(lam.real)]))))
        _x, vd, ad = ref.evaluate(t)
        qd = np.linalg.lstsq(J, vd, rcond=None)[0]
        p = np.zeros(ctl.m)
        for net, g, z, s in ((ctl.D_net, ctl.Gamma, q, ad), (ctl.C_net, ctl.Q, np.concatenate([q, qd]), vd),
                             (ctl.G_net, ctl.N, q, None)):
            v = net.evaluate(z)
            np.add.at(p, net.layout.row_of, v * g.apply(v) * (1.0 if s is None else np.asarray(s)[net.layout.col_of] ** 2))
        rows.append(p)
        k = int(np.argmax(p / np.diag(K)))
        if p[k] / K[k, k] > best_p[0]:
            best_p = (p[k] / K[k, k], t, k)
    return (h * best_k[0], best_k[1], best_k[2], h * best_p[0], best_p[1], best_p[2]), np.array(rows)


@pytest.mark.parametrize("arm", ["two-link-lhs", "two-link-lhs-chunks", "ur5"])
def test_the_margins_along_the_reference_are_each_samples_own(arm, monkeypatch):
    """:func:`sampled_margins` evaluates the 200 reference samples as stacks (one ``solve``, one ``eig``, one
    pseudo-inverse, the networks over all inputs at once): its K and adaptation margins, where they occur and
    their task rows, and every sample's p_k, equal a sample-by-sample computation to 1e-12 relative (the
    pseudo-inverse against ``lstsq``: round-off), on the paper's arm with 1,400 distinct Latin-hypercube
    Gaussians along a sum of sines (also with the samples in chunks of 7, their last one short) and on the UR5
    circle."""
    if arm == "ur5":
        pytest.importorskip("pinocchio")
        from pathlib import Path

        from adaptarm.experiments import load_config

        d = load_config(Path(__file__).resolve().parents[1] / "configs" / "ur5_circle.toml").model_dump(mode="json")
        d["controller"]["K"] = 5.0  # inside the margin: every factor a plain number
    else:
        d = _sampled_two_link(K=5.0)
        from adaptarm.bench import LHS_NETWORKS

        d["controller"]["networks"] = LHS_NETWORKS
        # rates of changing size (on a circle |ẋ_d|, |ẍ_d| are constant, and so is every sample's p_k's rate part)
        d["reference"] = {"type": "sines", "center": [1.0, 1.0], "terms": [
            {"axis": 0, "amplitude": 0.12, "omega": 3.0}, {"axis": 1, "amplitude": 0.05, "omega": 7.1, "phase": 1.0}]}
        if arm.endswith("chunks"):
            from adaptarm import stability

            monkeypatch.setattr(stability, "P_ROWS_CHUNK", 7 * 800)  # the widest network: C, 800 weights
    h, t_final = d["solver"]["control_dt"], d["solver"]["t_final"]
    scn = build_scenario(parse_config(d))
    got = {m.field: m for m in sampled_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, t_final, h)}
    (fk, tk, rk, fp, tp, rp), p_rows = _per_sample_margins(scn, t_final, h)
    from adaptarm import stability
    from adaptarm.references import evaluate_along

    walk = stability.ReferenceWalk(scn.plant, scn.reference, scn.q0, t_final)
    _x, vd, ad = evaluate_along(scn.reference, walk.path[0])
    qd = np.array([np.linalg.lstsq(J, v, rcond=None)[0] for J, v in zip(walk.walked.J, vd)])
    stacked = stability._p_rows(scn.controller, walk.path[1], qd, vd, ad)  # every sample's p_k, not only the worst
    np.testing.assert_allclose(stacked, p_rows, rtol=1e-12, atol=0)
    assert fp > 0 and fk > 0
    assert got["controller.K"].factor == pytest.approx(fk, rel=1e-12) and got["controller.K"].extra["row"] == rk
    assert got["controller.K"].where == f"t = {tk:.3g} s of the reference, task row {rk + 1}"
    assert got["controller.Gamma"].factor == pytest.approx(fp, rel=1e-12)
    assert got["controller.Gamma"].where == f"row {rp + 1} at t = {tp:.3g} s of the reference"


def test_block_gains_apply_to_a_stack_as_to_each_row(rng):
    """``RowGains.apply`` on a stack ``(S, total)`` (the margins' stacked p_k) is its row-by-row product, for
    diagonal rows and full SPD blocks."""
    from adaptarm.controllers.gains import RowGains
    from adaptarm.gl import GLLayout

    layout = GLLayout(np.array([[2, 3], [1, 2]]))
    a = rng.normal(size=(5, 5))
    g = RowGains(layout, [a @ a.T + 5 * np.eye(5), [0.5, 1.0, 2.0]], name="Gamma")
    assert g.kind == "block"
    v = rng.normal(size=(7, layout.total))
    np.testing.assert_allclose(g.apply(v), np.stack([g.apply(row) for row in v]), rtol=1e-14, atol=1e-15)
