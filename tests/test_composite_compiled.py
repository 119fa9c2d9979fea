"""Composite learning on the compiled paths (``compiled.law.composite_terms``) and in the C99 export, each pinned
to the numpy path (:meth:`RBFTaskSpaceController.evaluate` with ``learning = "composite"``).

Tolerances: one evaluation differs from numpy's only by the order of the sums (1e-12 relative, the issue's pin);
over a closed-loop run the paths' round-off grows as in ``tests/test_compiled.py`` (every recorded signal and the
final state, filters included, within 1e-9 of scale; measured 1e-14 over 0.5 s of the lattice layout).
"""

import ctypes
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_signals, python_and_compiled

from adaptarm import compiled
from adaptarm.controllers import RealtimeStepper
from adaptarm.controllers.export_c import export_c
from adaptarm.experiments import build_scenario, parse_config, run_scenario
from adaptarm.sim import simulate

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("cc") or shutil.which("gcc")


def lattice(t_final=1.0, **controller):
    d = tomllib.loads((ROOT / "configs" / "ge1997_lattice.toml").read_text())
    d["controller"].update({"learning": "composite", **controller})
    d.setdefault("solver", {})["t_final"] = t_final
    return d


def both(scn, t_final):
    kw = dict(q0=scn.q0, t_final=t_final, dt=1e-3, events=scn.events)
    a = simulate(scn.plant, scn.controller, scn.reference, backend="numpy", **kw)
    b = simulate(scn.plant, scn.controller, scn.reference, backend="numba", **kw)
    assert a.info["backend"] == "numpy" and b.info["backend"] == "numba"
    return a, b


def test_continuous_loop_equals_numpy_through_the_payload_event():
    """The lattice layout (5×5 / 3⁴ Gaussians with bias nodes), 0.2 s either side of the 0.5 kg payload:
    every signal, the prediction error ε and the final state (weights and every filter state) within 1e-9
    of scale; ε is recorded (not NaN) on both paths and moves."""
    d = lattice()
    d["events"] = [{"type": "payload", "t": 0.2, "payload": 0.5}]
    scn = build_scenario(parse_config(d))
    a, b = both(scn, 0.4)
    assert_same_signals(a, b, loose={})
    assert np.all(np.isfinite(b.prediction_error)) and np.ptp(b.prediction_error) > 0.0
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())
    ctl = scn.controller
    filters = b.final_state[2 * ctl.n + ctl.n_weights:]
    assert filters.size == ctl.n_filt and np.abs(filters).max() > 0.0


@pytest.mark.parametrize("robust", [{"sigma_mod": 0.05}, {"e_mod": 0.2}, {"projection_radius": 5.0},
                                    {"dead_zone": 0.5}, {"ks": 1.0, "switching": "tanh", "boundary_layer": 0.05}])
def test_composite_with_the_robust_laws_on_both_paths(robust):
    """σ-/e-modification and projection act on the combined update, the dead zone stops both terms (the filters
    run on): as on the numpy path. Short runs (0.15 s) in which ‖r‖ falls from 1.4 through the dead zone's 0.5
    and ‖ŵ‖ passes the projection's radius 5."""
    scn = build_scenario(parse_config(lattice(**robust)))
    a, b = both(scn, 0.15)
    rn = np.linalg.norm(b.r, axis=1)
    if "dead_zone" in robust:
        assert rn.max() > 0.5 > rn.min()
    if "projection_radius" in robust:
        assert b.weight_norm.max() > 5.0
    assert_same_signals(a, b, loose={})
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_identical_nodes_are_not_collapsed_under_composite_learning():
    """The paper's identical μ = 0 nodes (the reproduction's composite case): the compiled loop keeps every weight
    (its filters follow the full weights) and equals numpy's."""
    d = lattice(networks={k: {"layout": "paper", "nodes": 3, "sigma2": 10.0} for k in "DCG"})
    scn = build_scenario(parse_config(d))
    a, b = both(scn, 0.3)
    assert_same_signals(a, b, loose={})
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_realtime_step_equals_numpy_to_1e_12(rng):
    """200 real-time steps at scattered states: τ and the whole state (weights, filters) to 1e-12 relative."""
    ctl = build_scenario(parse_config(lattice())).controller
    fast, slow = RealtimeStepper(ctl, dt=1e-3), RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    assert fast.backend == "numba" and fast.weights.size == ctl.n_weights + ctl.n_filt
    for _ in range(200):
        q = np.array([0.1, 1.4]) + 0.1 * rng.normal(size=2)
        qd = rng.normal(size=2)
        ref = (np.array([1.1, 0.95]), rng.normal(size=2), rng.normal(size=2))
        a, b = fast.step(q, qd, ref), slow.step(q, qd, ref)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    np.testing.assert_allclose(fast.weights, slow.weights, rtol=0, atol=1e-12 * np.abs(slow.weights).max())
    assert np.abs(slow.weights[ctl.n_weights:]).max() > 0.0  # the filters moved


@pytest.mark.parametrize("plant", ["internal", "mujoco"])
def test_sampled_loops_equal_the_python_loop(plant):
    """The UR5 pose circle in sampled mode, composite learning, a 2 kg payload at 0.1 s: the compiled sampled
    loop (own plant, MuJoCo) against the Python loop, every signal with conftest's tolerances."""
    pytest.importorskip("pinocchio")
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    d = tomllib.loads((ROOT / "configs" / "ur5_circle.toml").read_text())
    d["solver"].update({"plant": plant, "mode": "sampled", "t_final": 0.2})
    d["events"] = [{"t": 0.1, "payload": 2.0}]
    d["metrics"] = {"windows": [[0.0, 0.1], [0.1, 0.2]]}
    d["controller"]["learning"] = "composite"
    a, b = python_and_compiled(d)
    assert a.ok and b.ok
    assert_same_signals(a, b)
    assert np.all(np.isfinite(b.prediction_error))
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_memory_form_compiled_and_in_c_equal_numpy(tmp_path):
    """The memory form (Θ_k, N_k per task row after the filters, ``compiled.law.composite_memory``) on a small
    layout (3 identical nodes per element, bias: 20 weights per row) through a payload event: every signal and
    the final state — Θ_k and N_k included — within 1e-9 of scale; and the exported C step (its MEMORY block)
    equals the numpy step over 300 samples."""
    d = lattice(networks={k: {"layout": "paper", "nodes": 3, "sigma2": 10.0} for k in "DCG"},
                composite={"memory": True, "gain": 0.5, "forgetting": 0.2})
    d["events"] = [{"type": "payload", "t": 0.15, "payload": 0.5}]
    scn = build_scenario(parse_config(d))
    ctl = scn.controller
    assert ctl.n_mem > 0 and not ctl.compiled_obstacle()
    a, b = both(scn, 0.3)
    assert_same_signals(a, b, loose={})
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())
    (T, N), _ = ctl.memory(b.final_state[2 * ctl.n:])
    assert np.abs(T).max() > 0 and np.abs(N).max() > 0  # the memory filled
    if CC is not None:
        w = _c_pin(scn, tmp_path, 300)
        (T, N), _ = ctl.memory(w)
        assert np.abs(T).max() > 0


def _c_pin(scn, tmp_path, steps):
    """Drive the exported C step and the numpy step with the states of a closed-loop run: τ and the whole state
    to 1e-12 of scale (test_export_c.py's tolerance); returns the C state."""
    ctl = scn.controller
    h, c = export_c(ctl, tmp_path, 1e-3)
    assert "composite-learning filter states" in h.read_text()
    lib = tmp_path / "libctl.so"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared", "-fPIC", str(c),
                    "-o", str(lib), "-lm"], check=True, capture_output=True)
    lib = ctypes.CDLL(str(lib))
    state = (ctypes.c_double * ctl.init_state().size)()
    lib.adaptarm_init(state)
    py = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    res = run_scenario(scn)
    ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
    tau_c = np.zeros(ctl.n)
    for i in range(min(steps, res.t.size - 1)):
        q, qd = np.ascontiguousarray(res.q[i]), np.ascontiguousarray(res.qd[i])
        ref = [np.ascontiguousarray(r, dtype=float) for r in scn.reference.evaluate(float(res.t[i]))]
        tau_p = py.step(q, qd, ref)
        lib.adaptarm_step(state, ptr(q), ptr(qd), ptr(ref[0]), ptr(ref[1]), ptr(ref[2]), ptr(tau_c))
        np.testing.assert_allclose(tau_c, tau_p, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(tau_p).max()),
                                   err_msg=f"step {i}")
    w = np.array(state[:])
    np.testing.assert_allclose(w, py.weights, rtol=0, atol=1e-12 * np.abs(py.weights).max())
    assert np.abs(w[ctl.n_weights:]).max() > 0.0
    return w


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_c_export_equals_the_python_step(tmp_path):
    """The exported C step (composite block) driven with the numpy step over 1,500 samples of a closed-loop run
    of the lattice layout."""
    _c_pin(build_scenario(parse_config(lattice(t_final=1.5))), tmp_path, 1500)
