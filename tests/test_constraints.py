r"""Task-error bounds (``controller.constraints``): the funnel and the barrier keep what they promise.

On the exact point mass of the Theorem 5.1 test (the networks represent it exactly, k_s = 0):

* **barrier** — :math:`V + V_b + \int (r^TKr + \sum c\lambda e^2/(k_b^2 - e^2)) = V(0) + V_b(0)` along the
  run (RK4 at 1 ms, trapezoidal integral: 1e-5 of the total, as in test_theorem51), and the same balance
  with the barrier's force switched off (``enforce = false``) misses by more than 1e-2: the test can fail.
  The error never reaches k_b.
* **funnel** — the r-loop is the paper's, so V + ∫rᵀKr = V(0) still holds (1e-4: the funnel's gain makes
  the run stiffer than the paper's, RK4's error grows ~10×), and the normalised error obeys the bound of
  the module docstring, :math:`|\xi_i| \le \max(|\xi_i(0)|, T^{-1}(\max_t(|r_i|/\rho_i)/\lambda_i))`, with no
  sample outside; the paper's law on the same run (``enforce = false``) leaves the funnel.

Then the transformations' calculus (ẍ_r against a central difference of ẋ_r, T⁻¹), and every bad input
as one line with exit 2.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from test_theorem51 import REF, exact_plant

from adaptarm.cli import main
from adaptarm.controllers import RBFTaskSpaceController, TaskBarrier, TaskFunnel
from adaptarm.controllers.constraints import transform, transform_inverse, transform_rate
from adaptarm.errors import ConfigError
from adaptarm.results import bound_metrics
from adaptarm.sim import simulate

K, LAM = 4.0, 3.0
Q0 = [0.6, 0.4]  # e(0) = (−0.1, −0.5) on REF
KB = np.array([0.15, 0.55])
FUNNEL = dict(rho_0=0.6, rho_inf=0.03, rate=1.5)


def _run(constraint, t_final):
    plant, nets, w_star = exact_plant()
    ctl = RBFTaskSpaceController(plant, *nets, K=K, Lambda=LAM, ks=0.0, Gamma=0.5, Q=0.3, N=2.0, constraint=constraint)
    with pytest.warns(UserWarning, match="numpy path"):
        return simulate(plant, ctl, REF, q0=Q0, t_final=t_final, dt=1e-3, ideal_weights=w_star)


@pytest.fixture(scope="module")
def barrier_runs():
    return {on: _run(TaskBarrier(2, KB, 0.5, enforce=on), 5.0) for on in (True, False)}


@pytest.fixture(scope="module")
def funnel_runs():
    return {on: _run(TaskFunnel(2, enforce=on, **FUNNEL), 5.0) for on in (True, False)}


def _barrier_balance(res):
    bar = TaskBarrier(2, KB, 0.5)
    e = res.signals["e"]
    Vb = np.array([bar.lyapunov(x) for x in e])
    diss = K * np.sum(res.r**2, axis=1) + np.array([bar.dissipation(x, [LAM, LAM]) for x in e])
    total = res.V + Vb + cumulative_trapezoid(diss, res.t, initial=0.0)
    return np.max(np.abs(total - total[0])) / total[0]


def test_barrier_lyapunov_identity_holds_and_fails_without_its_force(barrier_runs):
    on, off = barrier_runs[True], barrier_runs[False]
    assert on.ok and off.ok
    assert _barrier_balance(on) < 1e-5
    assert _barrier_balance(off) > 1e-2


def test_barrier_keeps_the_error_inside_and_the_paper_law_does_not(barrier_runs):
    on, off = barrier_runs[True], barrier_runs[False]
    peak_on = np.max(np.abs(on.signals["e"]) / KB, axis=0)
    peak_off = np.max(np.abs(off.signals["e"]) / KB, axis=0)
    assert np.all(peak_on < 1.0) and peak_on[0] < 0.8, peak_on
    assert peak_off[0] > peak_on[0] + 0.1, (peak_on, peak_off)  # the barrier is what held axis 0 back
    m = bound_metrics(on)
    assert m["bound_violations"] == 0 and m["bound_peak"] == pytest.approx(np.max(peak_on))
    np.testing.assert_array_equal(on.signals["bound"][-1], KB)


def test_funnel_keeps_theorem51_and_its_own_bound(funnel_runs):
    res = funnel_runs[True]
    assert res.ok
    total = res.V + cumulative_trapezoid(K * np.sum(res.r**2, axis=1), res.t, initial=0.0)
    assert np.max(np.abs(total - total[0])) < 1e-4 * total[0]
    rho = res.signals["bound"]
    f = TaskFunnel(2, **FUNNEL)
    np.testing.assert_allclose(rho, np.array([f.bound(t)[0] for t in res.t]), rtol=1e-12)
    xi = np.abs(res.signals["e"]) / rho
    s = np.max(np.abs(res.r) / rho, axis=0)
    promised = np.maximum(xi[0], transform_inverse(s / LAM))
    assert np.all(xi.max(axis=0) <= promised + 1e-9), (xi.max(axis=0), promised)
    assert np.all(promised < 1.0)
    assert bound_metrics(res)["bound_violations"] == 0


def test_the_paper_law_leaves_the_same_funnel(funnel_runs):
    off = funnel_runs[False]
    m = bound_metrics(off)
    assert m["bound_violations"] > 100 and m["bound_peak"] > 1.5, m
    np.testing.assert_allclose(off.signals["bound"], funnel_runs[True].signals["bound"], rtol=0, atol=0)


@pytest.mark.parametrize("kind", ["funnel-rearmed", "barrier", "funnel-one-axis"])
def test_compiled_loop_and_realtime_step_are_the_numpy_law(kind):
    """The kernels' funnel (ρ(t) from the law's clock) and barrier force against the numpy law: every signal
    of a 1 s run of the paper's arm with a payload event (observed ~2e-13 on |τ| up to 100 N·m), and 300
    real-time steps (observed ~6e-15 relative)."""
    pytest.importorskip("numba")
    from test_compiled import both, max_diff

    from adaptarm.controllers import RealtimeStepper
    from adaptarm.experiments import build_scenario, ge1997_config
    from adaptarm.sim import PayloadChange

    scn = build_scenario(ge1997_config(2, t_final=1.0))
    c = scn.controller
    con = {"funnel-rearmed": TaskFunnel(2, 0.3, 0.01, 3.0, rearm_at=[0.6]), "barrier": TaskBarrier(2, [0.25, 0.21], 0.5),
           "funnel-one-axis": TaskFunnel(2, 0.3, 0.01, 3.0, axes=[1])}[kind]
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, Gamma=0.02, Q=0.1, N=5.0,
                                 constraint=con)
    assert ctl.compiled_obstacle() == ""
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=1.0, dt=1e-3, events=[PayloadChange(0.6, 0.5)])
    assert a.ok and b.ok
    d = max_diff(a, b)
    assert max(d.values()) < 1e-10, sorted(d.items(), key=lambda kv: -kv[1])[:3]
    assert bound_metrics(b) == bound_metrics(a)
    sa, sb = RealtimeStepper(ctl, 1e-3, backend="numpy"), RealtimeStepper(ctl, 1e-3, backend="numba")
    for k in range(300):
        ref = scn.reference.evaluate(k * 1e-3)
        ta, tb = sa.step(a.q[k], a.qd[k], ref), sb.step(a.q[k], a.qd[k], ref)
        np.testing.assert_allclose(tb, ta, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(ta).max())))
    assert sa.time == sb.time == pytest.approx(0.3)
    np.testing.assert_allclose(sb.weights, sa.weights, rtol=0, atol=1e-14)


def test_funnel_reference_acceleration_is_the_derivative_of_its_velocity():
    """ẍ_r of the funnel (no measured acceleration) against a central difference of ẋ_r along a smooth e(t)
    inside the funnel; a re-arm re-opens it to ρ₀."""
    f = TaskFunnel(2, [0.5, 0.4], [0.05, 0.02], [1.5, 0.7])
    lam = np.array([3.0, 2.0])

    def at(t):
        e = np.array([0.3 * np.cos(1.3 * t) * np.exp(-0.5 * t), 0.05 * np.sin(2 * t)])
        ed = np.array([0.3 * (-1.3 * np.sin(1.3 * t) - 0.5 * np.cos(1.3 * t)) * np.exp(-0.5 * t), 0.1 * np.cos(2 * t)])
        return f.shape(t, e, ed, np.array([np.sin(t), np.cos(t)]), np.array([np.cos(t), -np.sin(t)]), lam)

    for t in (0.3, 1.0, 1.7):
        h = 1e-6
        np.testing.assert_allclose(at(t)[1], (at(t + h)[0] - at(t - h)[0]) / (2 * h), rtol=1e-6, atol=1e-8)
    g = TaskFunnel(1, 0.5, 0.05, 2.0, rearm_at=[4.0])
    assert g.bound(3.99)[0][0] < 0.06 and g.bound(4.0)[0][0] == pytest.approx(0.5)
    # near zero, once the funnel has narrowed (ρ̇ → 0), it is the paper's ẋ_r = ẋ_d + Λe
    small = f.shape(100.0, np.array([1e-7, -1e-7]), np.zeros(2), np.zeros(2), np.zeros(2), lam)[0]
    np.testing.assert_allclose(small, lam * np.array([1e-7, -1e-7]), rtol=1e-6)


def test_transformation_is_an_odd_increasing_bijection():
    y = np.linspace(-50, 50, 1001)
    xi = transform_inverse(y)
    assert np.all(np.abs(xi) < 1) and np.all(np.diff(xi) > 0)
    np.testing.assert_allclose(transform(xi), y, rtol=1e-10, atol=1e-10)
    x = np.linspace(-0.95, 0.95, 11)
    np.testing.assert_allclose(transform_rate(x), (transform(x + 1e-7) - transform(x - 1e-7)) / 2e-7, rtol=1e-6)


def test_a_barrier_needs_a_diagonal_lambda_and_axes_that_exist():
    plant, nets, _ = exact_plant()
    with pytest.raises(ConfigError, match="controller.Lambda: constraints need a diagonal"):
        RBFTaskSpaceController(plant, *nets, Lambda=[[3.0, 0.5], [0.5, 3.0]], constraint=TaskBarrier(2, 0.3, 1.0))
    with pytest.raises(ConfigError, match="controller.constraints.axes.0: task axis 2 does not exist"):
        TaskBarrier(2, 0.3, 1.0, axes=[2])


CASE2 = "configs/ge1997_case2.toml"
BAD = [
    ('controller.constraints={kind = "funnel", rho_0 = 0.3, rho_inf = 0.3}', "controller.constraints.rho_inf", "below"),
    ('controller.constraints={kind = "funnel", rho_0 = 0.3, rho_inf = 0.01, rate = -1}', "controller.constraints.rate",
     "greater than 0"),
    ('controller.constraints={kind = "barrier", k_b = 0}', "controller.constraints.k_b", "greater than 0"),
    ('controller.constraints={kind = "funnel", rho_0 = 0.1, rho_inf = 0.01}', "controller.constraints.rho_0",
     "axis 0 is 0.2, outside the funnel ±0.1"),
    ('controller.constraints={kind = "barrier", k_b = 0.19}', "controller.constraints.k_b", "outside the barrier"),
    ('controller.constraints={kind = "barrier", k_b = 0.3, axes = [2]}', "controller.constraints.axes.0",
     "task axis 2 does not exist"),
    ('controller.constraints={kind = "barrier", k_b = [0.3, 0.3, 0.3]}', "controller.constraints.k_b",
     "one per constrained axis (2)"),
    ('controller.constraints={kind = "tube", k_b = 0.3}', "controller.constraints", "'funnel', 'barrier'"),
    ('controller.constraints="funnel"', "controller.constraints", "expected a table with its kind"),
]


@pytest.mark.parametrize("setting,field,words", BAD, ids=[b[1] + ":" + b[2][:12] for b in BAD])
def test_bad_constraints_are_one_line_with_exit_2(setting, field, words, capsys, tmp_path):
    code = main(["simulate", CASE2, "--set", setting, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"adaptarm: error: {field}") and words in err[0], err


def test_constraints_on_a_controller_that_has_none_are_named(capsys, tmp_path):
    code = main(["simulate", "configs/ge1997_case1.toml", "--set", 'controller={type = "pd", constraints ='
                 ' {kind = "barrier", k_b = 0.3}}', "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err == ("adaptarm: error: controller.constraints: the pd controller does not keep constraints"
                                 " (the paper's controller, type = \"ge1997\", does)")


def test_a_funnel_narrower_than_the_hold_allows_is_refused(capsys, tmp_path):
    """Sampled at 5 ms, the hold lags the 0.63 m/s circle by ~1.6 mm: a 1 mm funnel is refused before the run."""
    code = main(["simulate", CASE2, "--set", "solver.mode=sampled", "--set", "solver.control_dt=0.005",
                 "--set", "solver.dt=0.001", "--set", 'controller.constraints={kind = "funnel", rho_0 = 0.3,'
                 ' rho_inf = 0.001}', "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("adaptarm: error: controller.constraints.rho_inf: sampled-data margin gone: max|ẋ_d|·h/(2ρ∞)"), err


def test_a_constrained_run_reports_its_bound_and_draws_it(capsys, tmp_path):
    """The summary line, metrics.json and bound.png of a (compiled) run of the paper's arm with a funnel."""
    import json

    out = tmp_path / "o"
    code = main(["simulate", CASE2, "--set", "solver.t_final=0.5", "--set",
                 'controller.constraints={kind = "funnel", rho_0 = 0.3, rho_inf = 0.01, rate = 3.0}', "--out", str(out),
                 "--quiet"])
    text = capsys.readouterr().out
    assert code == 0 and "; inside its bound (peak " in text, text
    m = json.loads((out / "metrics.json").read_text())["cases"]["ge1997_case2"]
    assert m["bound_violations"] == 0 and 0.5 < m["bound_peak"] < 1.0
    assert (out / "bound.png").stat().st_size > 5000
