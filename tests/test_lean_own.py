"""The project's own plant in sampled mode in one kernel (``compiled.loop_sampled.sampled_model``: sense, control,
hold, the plant's RK4 sub-steps on its spatial chain, record) against the Python loop it replaces, where the plant
is :class:`~adaptarm.sim.plant.ModelPlant` (RK4 of Pinocchio's forward dynamics): every recorded signal, the
saturation count, the final state, a stopped run's status and message; events, sensor noise, torque limits,
sub-steps, decimated recording, the analysis off, pausing between calls; and the arms it leaves to Python."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_signals, python_and_compiled

from adaptarm import compiled
from adaptarm.experiments import build_scenario, parse_config, run_scenario
from adaptarm.sim.steppers import ZOH

pytest.importorskip("pinocchio")
pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

ROOT = Path(__file__).resolve().parents[1]


def ur5(**solver):
    d = tomllib.loads((ROOT / "configs" / "ur5_circle.toml").read_text())
    d["solver"].update({"plant": "internal", "mode": "sampled", "t_final": 1.0, **solver})
    d["events"] = [{"t": 0.5, "payload": 2.0}]
    d["metrics"] = {"windows": [[0.0, 0.5], [0.5, 1.0]]}
    return d


@pytest.mark.parametrize("case", ["event-noise-decimated", "limits-no-analysis-substeps"])
def test_the_own_plant_in_one_kernel_equals_the_python_loop(case):
    """Every signal within conftest's tolerances (1e-9 of each signal's scale; measured over 2 s: q 1e-13 rad,
    τ 2.6e-9 N·m of ~150): the kernel's RK4 is the Python step's, operation for operation, and its q̈ a Cholesky
    solve of the chain's D against Pinocchio's ABA (round-off apart)."""
    if case == "event-noise-decimated":
        d = ur5(record_every=3, physics_dt=1e-3)
        d["faults"] = {"noise_q": 1e-4, "noise_qd": 1e-3, "noise_dt": 2e-3, "seed": 4}
    else:  # four RK4 sub-steps per period, torque limits that bite, the analysis at the end only
        d = ur5(record_analysis=False, physics_dt=2.5e-4)
        d["faults"] = {"tau_max": [150.0, 36.0, 20.0, 28.0, 28.0, 28.0]}
    a, b = python_and_compiled(d)
    assert a.ok and b.ok
    assert_same_signals(a, b)
    assert a.info["saturated_samples"] == b.info["saturated_samples"]
    if case == "limits-no-analysis-substeps":
        assert b.info["saturated_samples"] > 0
        assert np.all(np.isnan(b.signals["Dx_norm"][:-1])) and np.isfinite(b.signals["Dx_norm"][-1])
    else:
        assert np.ptp(b.signals["payload"]) == 2.0  # the event reached the plant and the recorded model
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_a_stopped_run_and_a_paused_one():
    """A run past its state bound stops at the same sample with the same message; pausing the kernel every 7
    samples (Ctrl-C and progress between calls) changes no signal at all."""
    d = ur5(state_bound=2.0)  # |q| starts at 1.97 rad and passes 2 as the arm moves
    a, b = python_and_compiled(d)
    assert a.status == b.status == "diverged" and a.message == b.message
    assert_same_signals(a, b)
    d = ur5(t_final=0.3, backend="numba")
    whole = run_scenario(build_scenario(parse_config(d)))
    ticks = []
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(ZOH, "lean_budget", 7)
        paused = run_scenario(build_scenario(parse_config(d)), progress=lambda t, tf: ticks.append(t))
    finally:
        mp.undo()
    assert len(ticks) > 20
    for k in whole.signals:
        np.testing.assert_array_equal(whole.signals[k], paused.signals[k], err_msg=k)


def test_a_planar_own_plant_stays_in_python_and_says_why():
    """The paper's 2-link arm (a planar chain, not a spatial one) in sampled mode: the Python loop, the reason
    recorded."""
    from adaptarm.experiments import ge1997_config, replace_fields

    res = run_scenario(build_scenario(replace_fields(ge1997_config(2), {"solver.mode": "sampled", "solver.t_final": 0.05})))
    assert res.ok and res.info["loop"] == "python"
    assert "own plant's model has no compiled spatial chain" in res.info["loop_note"]
