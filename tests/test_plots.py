"""Figures say what they show: axis labels with units, read back from the matplotlib objects."""

import numpy as np
import pytest

from adaptarm.experiments import build_scenario, ge1997_config, run_scenario
from adaptarm.plots import norm_comparison, position_tracking, tracking_error, velocity_tracking


@pytest.fixture(scope="module")
def case2():
    return run_scenario(build_scenario(ge1997_config(2, t_final=5.0)))


def labels(fig):
    return [ax.get_ylabel() for ax in fig.axes]


def test_position_task_in_metres_and_the_payload_line_named(case2):
    assert labels(position_tracking(case2)) == ["$x_1$ (m)", "$x_2$ (m)"]
    assert labels(velocity_tracking(case2)) == ["$\\dot{x_1}$ (m/s)", "$\\dot{x_2}$ (m/s)"]
    legend = [t.get_text() for t in position_tracking(case2).axes[0].get_legend().get_texts()]
    assert "payload 0.5 kg at 4 s" in legend


@pytest.mark.parametrize("which,unit", [("D", "(kg)"), ("C", "(kg/s)"), ("G", "(N)")])
def test_norm_figures_have_units(case2, which, unit):
    (ylabel,) = labels(norm_comparison(case2, which))
    assert ylabel.endswith(unit) and which + "_x" in ylabel


def test_pose_task_orientation_in_radians(planar3_pose_run):
    res = planar3_pose_run
    assert labels(position_tracking(res)) == ["$x_1$ (m)", "$x_2$ (m)", "$\\phi$ (rad)"]
    assert labels(velocity_tracking(res))[-1] == "$\\dot{\\phi}$ (rad/s)"
    assert "mix" in labels(norm_comparison(res, "D"))[0]


def test_tracking_error_figure_is_log_scale_in_metres(case2):
    fig = tracking_error({"Case 2": case2})
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "$\\|x_d - x\\|$ (m)"
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata()[5], max(case2.error_norm[5], 1e-12))


def test_error_lines_do_not_clip_small_errors():
    """The compare figure once clipped ‖e‖ at 1e-6, so computed torque's exponentially decaying
    error looked like it stalled there; the lines now go down to ERROR_FLOOR (1e-12 m)."""
    from types import SimpleNamespace

    from matplotlib.figure import Figure

    from adaptarm.plots import ERROR_FLOOR, error_lines

    t = np.linspace(0.0, 4.0, 41)
    run = SimpleNamespace(t=t, error_norm=0.2 * np.exp(-8.0 * t), events=[{"type": "payload", "mass": 0.5, "t": 2.0}])
    ax = Figure().subplots()
    error_lines(ax, {"computed_torque": run})
    y = ax.get_lines()[0].get_ydata()
    assert y.min() < 1e-6 and y.min() == max(run.error_norm.min(), ERROR_FLOOR)
    assert ax.get_ylabel() == "$\\|x_d - x\\|$ (m)" and ax.get_yscale() == "log"
