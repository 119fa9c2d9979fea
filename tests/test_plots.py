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
    # the dot on the letter, not on its subscript (Fig. 6)
    assert labels(velocity_tracking(case2)) == ["$\\dot{x}_1$ (m/s)", "$\\dot{x}_2$ (m/s)"]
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


def test_legends_sit_off_the_data(case2):
    """Every legend of the time plots is outside its axes (anchored right of x = 1 in axes
    coordinates), so the last period of a curve is never covered."""
    for fig in (position_tracking(case2), velocity_tracking(case2), tracking_error({"a": case2}),
                norm_comparison(case2, "G")):
        fig.canvas.draw()
        for ax in fig.axes:
            leg = ax.get_legend()
            if leg is None:
                continue
            box = leg.get_window_extent().transformed(ax.transAxes.inverted())
            assert box.x0 >= 1.0, (fig._suptitle.get_text(), box)


def test_new_figures_of_a_run(case2, tmp_path):
    from adaptarm.plots import adaptation_figure, error_rows, path_figure, scenario_figures

    made = {p.name for p in scenario_figures(case2, tmp_path, "c2")}
    assert {"path.png", "error_rows.png", "adaptation.png", "learned.png"} <= made
    from adaptarm.plots import learned_model

    lm = learned_model(case2).axes[0]
    ok = case2.Dx_norm > 0
    np.testing.assert_allclose(lm.get_lines()[0].get_ydata()[ok], (case2.Dx_err / case2.Dx_norm)[ok], rtol=1e-12)
    assert lm.get_yscale() == "log"
    ax = path_figure(case2).axes[0]
    xs, ys = ax.get_lines()[1].get_data()  # the tip's path is the recorded x
    np.testing.assert_array_equal(xs, case2.x[:, 0])
    np.testing.assert_array_equal(ys, case2.x[:, 1])
    er = error_rows(case2)
    assert er.axes[0].get_yscale() == "log" and er.axes[0].get_ylabel() == "$|e_i|$ (m)"
    ad = adaptation_figure(case2)
    np.testing.assert_array_equal(ad.axes[0].get_lines()[0].get_ydata(), case2.signals["weight_norm"])
    assert ad.axes[1].get_yscale() == "log"


def test_pose_error_rows_split_metres_and_radians(planar3_pose_run):
    from adaptarm.plots import error_rows

    fig = error_rows(planar3_pose_run)
    assert [ax.get_ylabel() for ax in fig.axes] == ["$|e_i|$ (m)", "$|e_i|$ (rad)"]


def test_torques_shade_the_samples_at_a_limit(tmp_path):
    from adaptarm.experiments import replace_fields
    from adaptarm.plots import control_torques

    res = run_scenario(build_scenario(replace_fields(ge1997_config(2, t_final=1.0), {"faults.tau_max": 60.0})))
    assert res.info["torque_limits"] == [60.0, 60.0]
    fig = control_torques(res)
    shaded = [c for c in fig.axes[0].collections if c.get_label() == "at the limit"]
    assert shaded and np.any(np.abs(res.tau[:, 0]) >= 60.0 - 1e-9)
    assert not [c for c in fig.axes[1].collections if c.get_label() == "at the limit"]  # τ₂ never saturates
    free = run_scenario(build_scenario(ge1997_config(2, t_final=0.2)))
    assert "torque_limits" not in free.info and not control_torques(free).axes[0].collections


def test_sweep_axes_follow_the_sampling_and_carry_units():
    from types import SimpleNamespace

    from adaptarm.experiments.sweep import _label, _log_axis, _metric_label

    cfg = SimpleNamespace(parameters=[SimpleNamespace(field="controller.K", log=True),
                                      SimpleNamespace(field="controller.Lambda", log=False)])
    assert _log_axis(cfg, "controller.K", [2.0, 3.0]) and not _log_axis(cfg, "controller.Lambda", [1.0, 5.0])
    assert _log_axis(cfg, "controller.Lambda", [0.1, 10.0])  # a wide positive span
    assert _label("controller.K") == "controller.K (N·s/m per task row)" and _label("controller.Lambda").endswith("(1/s)")
    assert _metric_label("rms_error_4_10") == "rms_error_4_10 (m)"
