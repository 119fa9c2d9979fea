"""Saturation-aware adaptation: the rules written out, the compiled path pinned to numpy."""

import numpy as np
import pytest

from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, parse_config, run_scenario
from adaptarm.experiments.stress import WINDUP_LIMITS, _windup
from adaptarm.rbf import make_network
from adaptarm.robots import Ge1997TwoLink

compiled = pytest.importorskip("numba")


def _ctl(saturation="none", limits=(6.0, 3.0), **kw):
    kin = Ge1997TwoLink()
    nets = (make_network(2, 2, 2, layout="lhs", nodes=7, sigma2=1.0, ranges=[[-1, 2], [-1, 2]], seed=1),
            make_network(2, 2, 4, layout="lhs", nodes=9, sigma2=2.0, ranges=[[-1, 2], [-1, 2], [-3, 3], [-3, 3]], seed=2),
            make_network(2, 1, 2, layout="lhs", nodes=5, sigma2=1.0, ranges=[[-1, 2], [-1, 2]], seed=3, bias=True))
    return RBFTaskSpaceController(kin, *nets, K=[12.0, 8.0], Lambda=4.0, Gamma=0.3, Q=0.2, N=3.0,
                                  saturation=saturation, tau_limits=None if saturation == "none" else limits, **kw)


def _sample(seed, ctl):
    rng = np.random.default_rng(seed)
    q, qd = rng.uniform(-0.5, 1.5, 2), rng.normal(0, 1.0, 2)
    ref = (np.array([1.0, 1.0]) + rng.normal(0, 0.3, 2), rng.normal(0, 1, 2), rng.normal(0, 3, 2))
    w = np.concatenate([rng.normal(0, 0.5, ctl.n_weights), rng.normal(0, 0.05, ctl.n_aug)])
    return q, qd, ref, w


def test_without_saturation_both_rules_are_the_papers_law():
    plain = _ctl()
    for mode in ("conditional", "augmented"):
        aware = _ctl(mode, limits=(1e9, 1e9))
        for seed in range(5):
            q, qd, ref, w = _sample(seed, plain)
            a = plain.evaluate(0.0, q, qd, ref, w)
            b = aware.evaluate(0.0, q, qd, ref, np.concatenate([w, np.zeros(aware.n_aug)]))
            assert np.array_equal(a.tau, b.tau)
            assert np.array_equal(a.dw, b.dw[: plain.n_weights])
            if aware.n_aug:  # ε stays at rest: ε̇ = λ_a(0 − 0)
                assert np.array_equal(b.dw[plain.n_weights:], np.zeros(2))


def test_conditional_rule_row_by_row():
    """Row k's laws stop exactly when J_ki r_k δ_i > 0 for a saturated joint i; other rows adapt
    as the paper's law does (compared row block by row block)."""
    plain, cond = _ctl(), _ctl("conditional")
    rows = {"theta": plain.D_net.layout.row_of, "alpha": plain.C_net.layout.row_of, "beta": plain.G_net.layout.row_of}
    seen_frozen = seen_free = 0
    for seed in range(40):
        q, qd, ref, w = _sample(seed, plain)
        a = plain.evaluate(0.0, q, qd, ref, w)
        b = cond.evaluate(0.0, q, qd, ref, w)
        delta = a.tau - np.clip(a.tau, -np.array(WINDUP_LIMITS), WINDUP_LIMITS)
        J = plain.kinematics.jacobian(q)
        frozen = [bool(np.any(J[k] * a.r[k] * delta > 0)) for k in range(2)]
        for name, row_of in rows.items():  # row_of: the task row k of every weight entry
            sl = plain.slices[name]
            da, db = a.dw[sl], b.dw[sl]
            stop = np.array(frozen)[row_of]
            assert np.all(db[stop] == 0.0)
            np.testing.assert_array_equal(db[~stop], da[~stop])
        seen_frozen += sum(frozen)
        seen_free += 2 - sum(frozen)
    assert seen_frozen > 5 and seen_free > 5  # both branches exercised


def test_augmented_law_and_filter():
    """ε̇ = λ_a (K⁻¹ J⁻ᵀ δ − ε), and each row's laws scale with (r − ε)_k / r_k."""
    plain, aug = _ctl(), _ctl("augmented", augmentation_bandwidth=7.0)
    K_inv = np.linalg.inv(np.diag([12.0, 8.0]))
    for seed in range(10):
        q, qd, ref, w = _sample(seed, aug)
        a = plain.evaluate(0.0, q, qd, ref, w[: plain.n_weights])
        b = aug.evaluate(0.0, q, qd, ref, w)
        eps = w[aug.n_weights:]
        delta = a.tau - np.clip(a.tau, -np.array(WINDUP_LIMITS), WINDUP_LIMITS)
        J = plain.kinematics.jacobian(q)
        np.testing.assert_allclose(b.dw[aug.n_weights:], 7.0 * (K_inv @ np.linalg.solve(J.T, delta) - eps),
                                   rtol=1e-12, atol=1e-12)
        ratio = (a.r - eps) / a.r
        for name, net in (("theta", plain.D_net), ("alpha", plain.C_net), ("beta", plain.G_net)):
            sl = plain.slices[name]
            np.testing.assert_allclose(b.dw[sl], a.dw[sl] * ratio[net.layout.row_of], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("mode", ["conditional", "augmented"])
def test_compiled_closed_loop_pinned_to_numpy(mode):
    """The wind-up scenario (joints saturated much of the time) on both paths: 1e-9 on every signal."""
    d = _windup(mode)
    d["solver"]["t_final"] = 4.0
    out = {}
    for backend in ("numpy", "numba"):
        d["solver"]["backend"] = backend
        out[backend] = run_scenario(build_scenario(parse_config(dict(d, name="w"))))
        assert out[backend].info["backend"] == backend
    a, b = out["numpy"], out["numba"]
    assert np.mean(np.any(np.abs(a.tau) >= np.array(WINDUP_LIMITS) - 1e-12, axis=1)) > 0.1  # saturated for a good while
    for k in ("q", "qd", "tau", "Fx", "r", "Gx_hat", "weight_norm"):
        np.testing.assert_allclose(b.signals[k], a.signals[k], rtol=0, atol=1e-9, err_msg=k)
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9)


@pytest.mark.parametrize("mode", ["conditional", "augmented"])
def test_compiled_realtime_step_pinned_to_numpy(mode):
    from adaptarm.controllers import RealtimeStepper

    ctl = _ctl(mode)
    st_np, st_nb = RealtimeStepper(ctl, 1e-3, backend="numpy"), RealtimeStepper(ctl, 1e-3, backend="numba")
    assert st_nb.backend == "numba" and st_nb.n_state == ctl.n_weights + ctl.n_aug
    for seed in range(20):
        q, qd, ref, w = _sample(seed, ctl)
        o1, o2 = np.empty_like(w), np.empty_like(w)
        t1, t2 = st_np.advance(q, qd, ref, w, o1), st_nb.advance(q, qd, ref, w, o2)
        np.testing.assert_allclose(t2, t1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(o2, o1, rtol=0, atol=1e-12)


def test_sampled_mode_keeps_the_weights_bounded():
    """The wind-up scenario in sampled-data mode at 200 Hz: the same contrast as the continuous case."""
    norms = {}
    for mode in ("none", "augmented"):
        d = _windup(mode)
        d["solver"].update(mode="sampled", control_dt=5e-3, t_final=10.0)
        res = run_scenario(build_scenario(parse_config(dict(d, name="w"))))
        norms[mode] = (float(np.nanmax(res.weight_norm)), float(np.sqrt(np.mean(res.error_norm[res.t >= 5] ** 2))))
    assert norms["augmented"][0] < norms["none"][0] / 20 and norms["augmented"][1] < norms["none"][1]


def test_bad_limits_are_one_line_config_errors():
    d = _windup("conditional")
    d["faults"] = {}
    with pytest.raises(ConfigError, match=r"^controller\.tau_limits: .*needs the actuators' torque limits"):
        build_scenario(parse_config(dict(d, name="w")))
    d["controller"]["tau_limits"] = [6.0]
    with pytest.raises(ConfigError, match=r"^controller\.tau_limits: expected 2 values"):
        build_scenario(parse_config(dict(d, name="w")))
    for bad in (0.0, -1.0, [1.0, -2.0]):
        d["controller"]["tau_limits"] = bad
        with pytest.raises(ConfigError, match=r"^controller\.tau_limits"):
            parse_config(dict(d, name="w"))
    d["controller"]["tau_limits"] = 5.0
    d["controller"]["saturation"] = "clip"
    with pytest.raises(ConfigError, match=r"^controller\.saturation"):
        parse_config(dict(d, name="w"))
