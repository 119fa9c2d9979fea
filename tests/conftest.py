import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless GL for the renderer's tests, before anything imports mujoco

import numpy as np
import pytest

from adaptarm.experiments import build_scenario, ge1997_config, parse_config, run_scenario


@pytest.fixture(scope="session")
def paper_runs():
    """Both cases of the paper's study, full 10 s horizon at dt = 1 ms (run once per session)."""
    out = {}
    for name, case in (("nonadaptive", 1), ("adaptive", 2)):
        out[name] = run_scenario(build_scenario(ge1997_config(case)))
    return out


@pytest.fixture(scope="session")
def planar3_pose_run():
    """A 50 ms run of a planar 3-link arm with a pose task (x, y, φ), holding its start."""
    d = {"name": "p3", "robot": {"model": "planar", "lengths": [0.5, 0.4, 0.3], "masses": [2.0, 1.5, 1.0],
                                 "task": "pose"},
         "initial": {"q": [0.3, 0.9, -0.6]}, "reference": {"type": "setpoint", "target": "start"},
         "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
         "solver": {"t_final": 0.05}}
    return run_scenario(build_scenario(parse_config(d)))


def python_and_compiled(d):
    """A scenario mapping run on the numpy backend (the Python sampled loop) and on numba (the compiled one):
    ``(python, compiled)``, each checked to have taken its loop."""
    runs = {}
    for backend in ("numpy", "numba"):
        d["solver"]["backend"] = backend
        runs[backend] = run_scenario(build_scenario(parse_config(d)))
    a, b = runs["numpy"], runs["numba"]
    assert a.info["loop"] == "python" and b.info["loop"] == "compiled", b.info.get("loop_note")
    return a, b


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def assert_same_signals(a, b, loose=None):
    """Every signal of two runs of one scenario on two code paths: NaN exactly where the other is NaN,
    else within 1e-9 of the signal's own scale (x and J equal to 1e-15; over thousands of closed-loop
    samples the paths' round-off grows to ~4e-11 of τ). ``loose`` (default: ‖C_x‖ and ‖Ĉ_x − C_x‖ 1e-5,
    cond J 1e-8) for the signals the paths compute differently: the numpy path's J̇ of a URDF arm (or a pose
    task's rotation rows) is a central difference (~1e-6 relative in C_x), the compiled cond J a
    Jacobi SVD against LAPACK's (~1e-9)."""
    loose = {"Cx_norm": 1e-5, "Cx_err": 1e-5, "Cxv_norm": 1e-5, "Cxv_err": 1e-5, "cond_J": 1e-8} if loose is None else loose
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    for k in a.signals:
        x, y = a.signals[k], b.signals[k]
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        if np.any(np.isfinite(x)):
            scale = max(1.0, float(np.nanmax(np.abs(x))))
            tol = loose.get(k, 1e-9) * scale
            assert np.nanmax(np.abs(x - y)) < tol, (k, np.nanmax(np.abs(x - y)))


def assert_plant_dynamics_are_the_models(plant, loaded, model, heavy, *, frame_atol, loaded_atol):
    """A simulator's plant of a URDF arm against the robot model it was built from, at five seeded states (seed 3):
    D(q) and C(q, q̇)q̇ + G(q) within 1e-8 of their largest entry, the task frame's position and Jacobian rows
    within ``frame_atol``, and the plant built with a payload (``loaded``) against the payload model ``heavy``:
    its D(q) and G(q) within ``loaded_atol(reference value)``."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-2.0, 2.0, 6), rng.uniform(-1.0, 1.0, 6)
        D = model.mass_matrix(q)
        h = model.coriolis_matrix(q, qd) @ qd + model.gravity(q)
        np.testing.assert_allclose(plant.mass_matrix(q), D, rtol=0, atol=1e-8 * np.abs(D).max())
        np.testing.assert_allclose(plant.bias(q, qd), h, rtol=0, atol=1e-8 * np.abs(h).max())
        x, J = plant.frame_kinematics(q, plant.find_frame([model.frame]))
        np.testing.assert_allclose(x, model.forward_kinematics(q)[:3], atol=frame_atol)
        np.testing.assert_allclose(J, model.jacobian(q)[:3], atol=frame_atol)
        Dh, Gh = heavy.mass_matrix(q), heavy.gravity(q)
        np.testing.assert_allclose(loaded.mass_matrix(q), Dh, atol=loaded_atol(Dh))
        np.testing.assert_allclose(loaded.bias(q, np.zeros(6)), Gh, atol=loaded_atol(Gh))


def chain_quantities(ch, q, qd):
    """x, J, J̇, D, C q̇ + G and G of a compiled spatial chain at ``(q, q̇)`` (``compiled.chain_spatial``)."""
    from adaptarm.compiled import chain_spatial as cs

    n, m = q.size, cs.task_rows(ch)
    cw = cs.work_arrays(n)
    x, J, Jd, D, h, G = np.zeros(m), np.zeros((m, n)), np.zeros((m, n)), np.zeros((n, n)), np.zeros(n), np.zeros(n)
    cs.spatial_forward(ch, q, qd, cw)
    cs.spatial_task(ch, q, cw, x, J)
    cs.spatial_jdot(ch, q, qd, cw, J, Jd)
    cs.spatial_mass_matrix(ch, q, cw, D)
    cs.spatial_bias(ch, q, qd, cw, h, True)
    cs.spatial_forward(ch, q, np.zeros(n), cw)
    cs.spatial_bias(ch, q, np.zeros(n), cw, G, True)
    return x, J, Jd, D, h, G
