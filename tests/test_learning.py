"""What the networks learn: the learned-model error signals, warm starts, the payload estimate, and
composite learning's refusals (the Lyapunov identity of composite learning is in test_theorem51.py)."""

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, ge1997_config_dict
from adaptarm.experiments.config import parse_config
from adaptarm.experiments.scenario import run_scenario
from adaptarm.learning import layout_fingerprint, model_error_summary, payload_estimate
from adaptarm.results import SimulationResult
from adaptarm.taskspace import task_space_dynamics

ROOT = Path(__file__).resolve().parents[1]

T_FINAL = 6.0  # the payload (0.5 kg) arrives at 4 s


def paper(t_final=T_FINAL, **controller):
    d = ge1997_config_dict(2, t_final=t_final)
    d["controller"].update(controller)
    return d


@pytest.fixture(scope="module")
def cold(tmp_path_factory):
    res = run_scenario(build_scenario(parse_config(paper())))
    path = tmp_path_factory.mktemp("warm") / "cold.npz"
    res.save(path)
    return res, path


def test_recorded_model_errors_are_the_plants_own_task_space_matrices(cold):
    """Dx_err, Cx_err, Gx_err at recorded samples equal ‖D̂_x − D_x‖ etc. recomputed from the plant model
    (numpy task_space_dynamics, J̇ by central differences: 1e-6 relative in C_x) with Ĝ_x as recorded."""
    res, _ = cold
    scn = build_scenario(parse_config(paper()))
    for i in (100, 2500, 5500):
        plant = scn.plant if res.payload[i] == 0 else scn.events[0].apply(scn.plant)
        ts = task_space_dynamics(plant, res.q[i], res.qd[i])
        assert res.Gx_err[i] == pytest.approx(np.linalg.norm(res.Gx_hat[i] - ts.Gx), rel=1e-9)
        assert res.Dx_norm[i] == pytest.approx(np.linalg.norm(0.5 * (ts.Dx + ts.Dx.T)), rel=1e-9)
        # the Coriolis force: ‖C_x ẋ‖ of the plant, and ‖(Ĉ_x − C_x)ẋ‖ ≤ ‖Ĉ_x − C_x‖_F ‖ẋ‖
        assert res.Cxv_norm[i] == pytest.approx(np.linalg.norm(ts.Cx @ res.xdot[i]), rel=1e-5)
        assert res.Cxv_err[i] <= res.Cx_err[i] * np.linalg.norm(res.xdot[i]) * (1 + 1e-12)
    s = model_error_summary(res)
    assert set(s) == {"D", "C", "G", "Cv"} and np.isfinite(s["Cv"])
    assert 0.3 < s["D"] < 1.0 and s["G"] < 0.15  # the paper's layout cannot represent D_x(q) (README)


def test_representation_errors_tell_the_layout_from_the_law(cold):
    """The layout's least-squares fit of the plant's own D_x, G_x along the run: the paper's identical nodes
    (one Gaussian value per element) cannot represent D_x(q), so D's best fit stays tens of percent off —
    near the learned error; a lattice over the visited joint range fits both to < 1 % (measured 1e-4), far
    below what a 10 s run learns."""
    from adaptarm.learning import representation_errors

    res, _ = cold
    scn = build_scenario(parse_config(paper()))
    loaded = scn.events[0].apply(scn.plant)
    plant = lambda m: loaded if m > 0 else scn.plant  # noqa: E731
    fit = representation_errors(scn.controller, plant, res)
    assert fit["D"] > 0.1 and fit["G"] < model_error_summary(res)["G"] + 0.05
    lattice = tomllib.loads((ROOT / "configs" / "ge1997_lattice.toml").read_text())
    lattice["solver"] = {"t_final": 2.0}
    scn = build_scenario(parse_config(lattice))
    res2 = run_scenario(scn)
    fit = representation_errors(scn.controller, lambda m: scn.plant, res2)
    assert fit["D"] < 0.01 and fit["G"] < 0.01


def test_payload_estimator_reads_an_exact_model_exactly(cold):
    """With the plant's own G_x in place of Ĝ_x the estimator returns the payload: a point mass m at the
    task point adds −m·g to G_x = J⁻ᵀG (module docstring); the nearest-q match errs by < 1 %."""
    res, _ = cold
    exact = SimulationResult(t=res.t, signals={**res.signals, "Gx_hat": res.Gx}, final_state=res.final_state)
    (p,) = payload_estimate(exact, [0.0, -9.8])
    assert p["true"] == 0.5 and abs(p["estimate"] - 0.5) < 0.005 and p["settle_s"] < 0.05
    (learned,) = res.info["learned"]["payload_estimate"]
    assert learned["true"] == 0.5 and learned["estimate"] > 0.25  # detected, with the right sign


def test_warm_start_begins_from_the_final_weights_and_tracks_better(cold, tmp_path):
    res, path = cold
    d = paper()
    d["controller"]["networks"]["initial"] = str(path)
    scn = build_scenario(parse_config(d))
    n = scn.plant.n_joints
    np.testing.assert_array_equal(scn.controller.init_state(), res.final_state[2 * n:])
    warm = run_scenario(scn)
    assert warm.info["networks"]["warm_start"] and not res.info["networks"]["warm_start"]

    def rms(r, a, b):
        m = (r.t >= a) & (r.t < b)
        return float(np.sqrt(np.mean(r.error_norm[m] ** 2)))

    # after the start's 0.2 m offset has decayed (it alone gives ~0.03 m rms over 0–4 s, warm or cold)
    assert rms(warm, 1.0, 4.0) < 0.95 * rms(res, 1.0, 4.0)


@pytest.mark.parametrize("change,needle", [
    ({"networks": {"D": {"layout": "paper", "nodes": 50, "sigma2": 10.0}}}, "D networks (node counts differ"),
    ({"networks": {"G": {"layout": "paper", "nodes": 100, "sigma2": 5.0}}}, "G networks (centres or widths differ"),
])
def test_warm_start_from_another_layout_is_refused(cold, change, needle):
    _, path = cold
    d = paper()
    nets = d["controller"]["networks"]
    nets.update(change["networks"])
    nets["initial"] = str(path)
    with pytest.raises(ConfigError) as exc:
        build_scenario(parse_config(d))
    assert exc.value.field == "controller.networks.initial" and needle in str(exc.value)


def test_warm_start_from_another_robot_or_a_foreign_file_is_refused(cold, tmp_path):
    _, path = cold
    d = paper()
    d["robot"]["l1"] = 1.1
    d["controller"]["networks"]["initial"] = str(path)
    with pytest.raises(ConfigError, match=r"another robot or task: robot.l1 = 1.0 there, 1.1 here"):
        build_scenario(parse_config(d))
    d = paper()
    d["robot"]["payload"] = 0.5  # the payload is what a warm start is for: allowed
    d["controller"]["networks"]["initial"] = str(path)
    build_scenario(parse_config(d))
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    damaged = tmp_path / "damaged.npz"
    damaged.write_bytes(path.read_bytes()[:5000])
    pd = run_scenario(build_scenario(parse_config({**paper(t_final=0.1), "controller": {"type": "pd"}})))
    pd_path = tmp_path / "pd.npz"
    pd.save(pd_path)
    for f, needle in ((foreign, "not an adaptarm result"), (damaged, ""), (pd_path, "holds no learned networks")):
        d["controller"]["networks"]["initial"] = str(f)
        with pytest.raises(ConfigError) as exc:
            build_scenario(parse_config(d))
        assert exc.value.field == "controller.networks.initial" and needle in str(exc.value), str(exc.value)


def test_cli_warm_start_mismatch_is_one_line_exit_2(cold, tmp_path):
    _, path = cold
    cfg = (tmp_path / "warm.toml")
    text = (__import__("pathlib").Path(__file__).parents[1] / "configs" / "ge1997_case2.toml").read_text()
    cfg.write_text(text.replace("[controller.networks]", f"[controller.networks]\ninitial = {str(path)!r}", 1)
                   .replace("l1 = 1.0", "l1 = 1.2"))
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(cfg), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(lines) == 1 and "controller.networks.initial" in lines[0] and "robot.l1" in lines[0]


def test_layout_fingerprint_tells_layouts_apart():
    a = build_scenario(parse_config(paper())).controller
    b = build_scenario(parse_config(paper(networks={"D": {"layout": "paper", "nodes": 100, "sigma2": 9.0},
                                                    "C": {"layout": "paper", "nodes": 200, "sigma2": 10.0},
                                                    "G": {"layout": "paper", "nodes": 100, "sigma2": 10.0}}))).controller
    fa, fb = layout_fingerprint(a), layout_fingerprint(b)
    assert fa["C"] == fb["C"] and fa["G"] == fb["G"] and fa["D"]["digest"] != fb["D"]["digest"]


@pytest.mark.parametrize("change,needle", [
    ({"learning": "composite", "saturation": "conditional", "tau_limits": 50.0}, "cannot join saturation = 'conditional'"),
    ({"learning": "composite", "adapt": False}, "needs adapt = true"),
])
def test_composite_learning_with_a_law_it_cannot_join_is_refused(change, needle):
    with pytest.raises(ConfigError) as exc:
        build_scenario(parse_config(paper(**change)))
    assert exc.value.field == "controller.learning" and needle in str(exc.value)


def test_composite_learning_refuses_a_redundant_arm():
    d = {"name": "r", "robot": {"model": "planar", "lengths": [0.5, 0.5, 0.4], "masses": [1.0, 1.0, 0.5]},
         "initial": {"q": [0.3, 0.9, -0.6]}, "reference": {"type": "setpoint", "target": "start"},
         "controller": {"learning": "composite", "networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
         "solver": {"t_final": 0.05}}
    with pytest.raises(ConfigError, match="needs a square task"):
        build_scenario(parse_config(d))


def test_composite_filters_are_exact_filters_of_the_regressor():
    """The filter states integrate ẏ = λ_f(g − y): on a short composite run of the paper's arm (numpy path),
    H[F_x] (the last m filter states) equals F_x filtered independently by scipy's lsim of λ/(s+λ) on the
    recorded F_x, to the recording's 1 ms zero-order-hold accuracy (2 % of its range)."""
    from scipy.signal import lsim

    d = paper(t_final=1.0, learning="composite", composite={"gain": 0.1, "filter_bandwidth": 10.0},
              networks={k: {"layout": "paper", "nodes": 2, "sigma2": 10.0} for k in "DCG"})
    scn = build_scenario(parse_config(d))
    res = run_scenario(scn)
    ctl = scn.controller
    yF = ctl.filter_states(res.final_state[2 * ctl.n:])[-1]
    for k in range(2):
        _, y, _ = lsim(([10.0], [1.0, 10.0]), res.Fx[:, k], res.t)
        assert abs(y[-1] - yF[k]) < 0.02 * np.ptp(res.Fx[:, k])
    assert np.all(np.isfinite(res.prediction_error))


def test_memory_form_is_refused_without_composite_or_for_a_too_large_row():
    with pytest.raises(ConfigError, match="needs learning = 'composite'"):
        build_scenario(parse_config(paper(composite={"memory": True})))
    big = {k: {"layout": "paper", "nodes": n, "sigma2": 10.0} for k, n in (("D", 300), ("C", 300), ("G", 100))}
    with pytest.raises(ConfigError, match=r"task row 0 has 1300 weights"):
        build_scenario(parse_config(paper(learning="composite", composite={"memory": True}, networks=big)))


def test_composite_gain_past_the_step_size_margin_is_refused_in_one_line():
    """κ·max φ_fᵀΓφ_f·dt (the prediction-error term's fastest weight mode, estimated along the reference)
    past RK4's 2.785: refused before the run, naming controller.composite.gain; a safe κ passes."""
    d = paper(learning="composite", composite={"gain": 1e4})
    with pytest.raises(ConfigError) as exc:
        run_scenario(build_scenario(parse_config(d)))
    assert exc.value.field == "controller.composite.gain" and "step-size margin gone" in str(exc.value)
    d = paper(t_final=0.01, learning="composite", composite={"gain": 1e-3, "memory": False})
    assert run_scenario(build_scenario(parse_config(d))).ok

