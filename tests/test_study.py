"""The paper's study (Section VI), full 10 s horizon, headless: what the paper reports must hold.

Thresholds sit about 10 % beyond the values measured on this repository (RK4, dt = 1 ms; the
README's table), so that a real regression fails while integration round-off cannot: the exact
trajectories are pinned separately (``test_reference_run.py``)."""

import numpy as np

from adaptarm.results import tracking_metrics


def test_adaptation_cuts_the_tracking_error(paper_runs):
    """Case 2's error is far below Case 1's (Figs. 2 vs 5), before and after the payload."""
    m1 = tracking_metrics(paper_runs["nonadaptive"])
    m2 = tracking_metrics(paper_runs["adaptive"])
    assert m1["status"] == m2["status"] == "success"
    # measured: Case 2 rms 0.0268, 4–10 s 0.0098, max after 1 s 0.0161, final 0.0100 (m)
    assert m2["rms_error"] < 0.0295
    assert m2["rms_error_4_10"] < 0.0108
    assert m2["max_error_after_1s"] < 0.0178
    assert m2["final_error"] < 0.011
    # Case 1 is PD only: gravity is uncompensated and the arm sags (measured rms 0.708, 4–10 s 0.739)
    assert 0.64 < m1["rms_error"] < 0.78
    assert 0.66 < m1["rms_error_4_10"] < 0.81


def test_payload_is_rejected_by_adaptation(paper_runs):
    """After the 0.5 kg payload at 4 s the adaptive case recovers: its last-2 s error is
    no larger than just before the payload."""
    res = paper_runs["adaptive"]
    err = res.error_norm
    before = err[(res.t >= 3.0) & (res.t < 4.0)].max()
    late = err[res.t >= 8.0].max()
    assert late <= before * 1.05  # measured: 0.0151 after, 0.0154 before


def test_gx_hat_converges_but_dx_hat_and_cx_hat_need_not(paper_runs):
    """End of Section VI: Ĝ_x → G_x while D̂_x, Ĉ_x do not (the circle is not persistently exciting)."""
    res = paper_runs["adaptive"]
    late = res.t >= 8.0
    rel = lambda a, b: np.mean(np.abs(res.signals[a][late] - res.signals[b][late]) / np.abs(res.signals[a][late]))
    # measured over the last 2 s: Ĝ_x 4.5 % off, D̂_x 42 % off, Ĉ_x 255 % off; final Ĝ_x 3.0 %
    assert rel("Gx_norm", "Gx_hat_norm") < 0.05
    assert tracking_metrics(res)["gx_final_relative_error"] < 0.033
    # "do not converge" means learned but not to the truth: bounded on both sides, so a D or C
    # network that learns nothing (relative error 1) or learns with a broken law fails here
    assert 0.37 < rel("Dx_norm", "Dx_hat_norm") < 0.46
    assert 2.3 < rel("Cx_norm", "Cx_hat_norm") < 2.8
    assert res.Dx_hat_norm[late].min() > 0.2 * res.Dx_norm[late].min() and res.Cx_hat_norm[late].max() > 0.1


def test_weights_stay_bounded_and_nonadaptive_weights_stay_zero(paper_runs):
    assert np.all(paper_runs["nonadaptive"].weight_norm == 0.0)
    w = paper_runs["adaptive"].weight_norm
    assert np.all(np.isfinite(w)) and 6.1 < w.max() < 7.5 and 4.4 < w[-1] < 5.4  # measured 6.81, 4.90


def test_initial_state_is_the_papers(paper_runs):
    for res in paper_runs.values():
        np.testing.assert_allclose(res.q[0], [0.0, np.pi / 2], atol=1e-14)
        np.testing.assert_allclose(res.x[0], [1.0, 1.0], atol=1e-14)
        assert res.payload[res.t < 4.0].max() == 0.0 and res.payload[res.t >= 4.0].min() == 0.5
