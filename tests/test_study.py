"""The paper's study (Section VI), full 10 s horizon, headless: what the paper reports must hold."""

import numpy as np

from adaptarm.results import tracking_metrics


def test_adaptation_cuts_the_tracking_error(paper_runs):
    """Case 2's error is far below Case 1's (Figs. 2 vs 5), before and after the payload."""
    m1 = tracking_metrics(paper_runs["nonadaptive"])
    m2 = tracking_metrics(paper_runs["adaptive"])
    assert m1["status"] == m2["status"] == "success"
    assert m2["rms_error"] < 0.1 * m1["rms_error"]
    assert m2["rms_error_4_10"] < 0.05 * m1["rms_error_4_10"]
    assert m2["max_error_after_1s"] < 0.05  # a few cm at most once learning has started
    assert m2["final_error"] < 0.02
    # Case 1 is PD only: gravity is uncompensated and the arm sags by tens of centimetres
    assert m1["rms_error"] > 0.3


def test_payload_is_rejected_by_adaptation(paper_runs):
    """After the 0.5 kg payload at 4 s the adaptive case recovers: its last-2 s error is
    no larger than just before the payload."""
    res = paper_runs["adaptive"]
    err = res.error_norm
    before = err[(res.t >= 3.0) & (res.t < 4.0)].max()
    late = err[res.t >= 8.0].max()
    assert late <= before * 1.2


def test_gx_hat_converges_but_dx_hat_and_cx_hat_need_not(paper_runs):
    """End of Section VI: Ĝ_x → G_x while D̂_x, Ĉ_x do not (the circle is not persistently exciting)."""
    res = paper_runs["adaptive"]
    late = res.t >= 8.0
    rel = lambda a, b: np.mean(np.abs(res.signals[a][late] - res.signals[b][late]) / np.abs(res.signals[a][late]))
    assert rel("Gx_norm", "Gx_hat_norm") < 0.1
    assert tracking_metrics(res)["gx_final_relative_error"] < 0.1
    assert rel("Dx_norm", "Dx_hat_norm") > 0.2
    assert rel("Cx_norm", "Cx_hat_norm") > 0.2


def test_weights_stay_bounded_and_nonadaptive_weights_stay_zero(paper_runs):
    assert np.all(paper_runs["nonadaptive"].weight_norm == 0.0)
    w = paper_runs["adaptive"].weight_norm
    assert np.all(np.isfinite(w)) and w.max() < 100.0


def test_initial_state_is_the_papers(paper_runs):
    for res in paper_runs.values():
        np.testing.assert_allclose(res.q[0], [0.0, np.pi / 2], atol=1e-14)
        np.testing.assert_allclose(res.x[0], [1.0, 1.0], atol=1e-14)
        assert res.payload[res.t < 4.0].max() == 0.0 and res.payload[res.t >= 4.0].min() == 0.5
