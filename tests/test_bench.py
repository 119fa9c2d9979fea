"""The bench table holds every row to its own target (no wall-time assertions here)."""

import shutil
import subprocess
import sys

import pytest

from adaptarm.bench import PARTS, _table


def _res(**extra):
    res = {"paper_case2_s": 0.09, "paper_case2_speedup": 70.0, "paper_case2_max_abs_diff": 2e-13,
           "step_us_median_2link": 5.0, "step_us_p99_2link": 9.0, "paper_case2_numpy_s": 6.5,
           "step_us_median_2link_numpy": 66.0, "step_speedup_2link": 13.0, "scaling_nodes": [], "scaling_joints": []}
    res.update(extra)
    return res


def test_a_smaller_sweep_is_held_to_the_target_in_proportion():
    row = next(line for line in _table(_res(sweep_100_s=1.4)).splitlines() if "sweep_100_s" in line)
    assert "100 runs" in row and "≤ 1.5 s" in row and row.endswith("| yes |")
    row = next(line for line in _table(_res(sweep_100_s=1.6)).splitlines() if "sweep_100_s" in line)
    assert row.endswith("| no |")  # 1.6 s for 100 runs would be 16 s for 1,000: not met
    row = next(line for line in _table(_res(sweep_1000_s=14.0)).splitlines() if "sweep_1000_s" in line)
    assert "≤ 15 s (1,000 runs)" in row and row.endswith("| yes |")


def test_bad_bench_arguments_are_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "adaptarm", "bench", "--out", str(tmp_path), "--sweep-runs", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--sweep-runs" in r.stderr and r.stderr.count("\n") == 1


@pytest.mark.parametrize("sched", ["default", "fifo"])
def test_the_paced_loop_measures_what_it_says(sched):
    """The tail-latency part on a short paced run (200 periods of 1 ms each, Python and C): the percentiles are
    ordered, every period was timed, and the Python step, τ written into the loop's buffer, leaves nothing behind
    over 2,000 more steps (tracemalloc growth 0 bytes) — a property of the step, not a time. No wall time is
    asserted. Under ``--tail-sched fifo`` the result says what ran (SCHED_FIFO on one core, or why not), and the
    process's own scheduling is back as it was afterwards."""
    import os

    pytest.importorskip("pinocchio")
    from adaptarm import compiled
    from adaptarm.bench import TAIL, _tail_latency

    if not compiled.available():
        pytest.skip("numba not installed")
    before = os.sched_getscheduler(0), os.sched_getaffinity(0)
    r = _tail_latency(200, sched)
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before
    if sched == "default":
        assert r["tail_sched"] == "the default scheduler"
    else:
        assert r["tail_sched"].startswith(("SCHED_FIFO priority 80, pinned to CPU ",
                                          "the default scheduler (SCHED_FIFO refused")), r["tail_sched"]
    for arm in ("ur5", "panda"):
        for kind in ("step", "c_step") if shutil.which("cc") else ("step",):
            v = [r[f"tail_{arm}_{kind}_{name}_us"] for name, _ in TAIL]
            assert all(0 < a <= b for a, b in zip(v, v[1:])), (arm, kind, v)
        assert r[f"tail_{arm}_alloc_growth_bytes"] == 0
        assert 0 <= r[f"tail_{arm}_overruns"] <= 200


def test_the_mj_step_reference_steps_mujoco_as_the_plant_does():
    """The MuJoCo rows' reference (``mj_steps``: mj_step alone from one compiled loop) is the same physics as the
    plant's own ``advance``: 50 steps from the UR5 circle's start with no torque end in the same state, bit for bit."""
    pytest.importorskip("mujoco")
    pytest.importorskip("pinocchio")
    from pathlib import Path

    import numpy as np

    from adaptarm import compiled
    from adaptarm.experiments import build_scenario, load_config

    if not compiled.available():
        pytest.skip("numba not installed")
    from adaptarm.compiled.loop_sampled import mj_steps
    from adaptarm.sim.kinds import plant_kind

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "ur5_circle.toml")
    scn = build_scenario(cfg)
    a = plant_kind("mujoco").build(cfg.solver, scn.plant, None)
    b = plant_kind("mujoco").build(cfg.solver, scn.plant, None)
    for p in (a, b):
        p.reset(scn.q0, scn.qd0)
    mj_steps(a.compiled_io(1e-3).addr, 50)
    for _ in range(50):
        b.advance(np.zeros(6), 1e-3)
    for x, y in zip(a.state(), b.state()):
        np.testing.assert_array_equal(x, y)
    assert np.abs(a.state()[1]).max() > 1e-3  # the arm fell: the steps ran


def test_the_sweep_efficiency_row():
    """``sweep_over_ideal`` (the sweep's wall over its own runs done one by one ÷ workers) is held to 1.15; a sweep
    key is only ``sweep_<runs>_s`` (``sweep_serial_s`` is not one)."""
    rows = _table(_res(sweep_100_s=1.4, sweep_serial_s=2.5, sweep_over_ideal=1.12)).splitlines()
    assert next(r for r in rows if "sweep_over_ideal" in r).endswith("| yes |")
    assert not any("sweep_serial_s" in r for r in rows)
    rows = _table(_res(sweep_100_s=1.4, sweep_over_ideal=1.3)).splitlines()
    assert next(r for r in rows if "sweep_over_ideal" in r).endswith("| no |")


def test_bench_parts_are_checked_and_a_part_alone_writes_its_table(tmp_path):
    r = subprocess.run([sys.executable, "-m", "adaptarm", "bench", "--out", str(tmp_path), "--parts", "paper,warp"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--parts" in r.stderr and "'warp'" in r.stderr and r.stderr.count("\n") == 1
    h = subprocess.run([sys.executable, "-m", "adaptarm", "bench", "--help"], capture_output=True, text=True)
    listed = " ".join(h.stdout.split())  # argparse wraps the help
    assert h.returncode == 0 and all(f" {part}," in listed or f" {part} (" in listed for part in PARTS), listed
    row = next(line for line in _table({"first_reproduce_s": 75.0}).splitlines() if "`first_reproduce_s`" in line)
    assert "≤ 60 s" in row and row.endswith("| no |")  # only the part's own rows: no KeyError for the others
    assert "not measured" in _table({"first_reproduce_s": 40.0})  # every row of a whole run, measured or not
    assert "not measured" not in _table({"first_reproduce_s": 40.0, "parts": ["first"]})  # a part's own rows only


def test_the_arms_part_alone_writes_its_summary_lines():
    """``--parts arms`` without ``arms-step``: the own plant's continuous line stands alone (it had read the
    step's latency and failed), and the step's line comes only with that part."""
    arms = {"parts": ["arms"], "ur5_circle_mujoco_s": 0.2, "ur5_circle_mujoco_numpy_s": 2.5,
            "ur5_circle_mujoco_no_analysis_s": 0.15, "ur5_circle_mujoco_no_analysis_numpy_s": 1.5,
            "ur5_own_plant_s": 0.25, "ur5_own_plant_no_analysis_s": 0.17, "ur5_own_plant_numpy_s": 5.2,
            "ur5_own_plant_continuous_s": 0.27, "ur5_own_plant_continuous_numpy_s": 5.7}
    text = _table(arms)
    assert "compiled 0.270 s, numpy 5.70 s" in text and "real-time step along" not in text
    step = {"step_us_median_ur5": 9.4, "step_us_median_ur5_numpy": 150.0, "step_us_p99_ur5": 12.0, "step_us_median_panda": 10.0, "step_us_p99_panda": 14.0}
    text = _table({**arms, **step, "parts": ["arms", "arms-step"]})
    assert "UR5 9.4 µs median, 12.0 µs p99" in text


def test_a_refused_real_time_scheduler_is_said_and_not_applied(monkeypatch):
    """Without the privilege to set SCHED_FIFO, ``--tail-sched fifo`` runs the loops as they are and says why."""
    import os

    from adaptarm.bench import _Scheduling

    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    rt = _Scheduling("fifo")
    assert rt.kind == "default" and rt.what.startswith("the default scheduler (SCHED_FIFO refused:")
    assert "Operation not permitted" in rt.what
    before = os.sched_getaffinity(0)
    rt.apply()
    assert os.sched_getaffinity(0) == before  # nothing applied
    rt.restore()
