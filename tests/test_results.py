"""Result files and metrics."""


import numpy as np
import pytest

from adaptarm.errors import ResultFileError
from adaptarm.results import SimulationResult, load_result, tracking_metrics


def synthetic(t_final=10.0, dt=0.5):
    t = np.arange(0.0, t_final + 1e-9, dt)
    n = t.size
    err = np.where(t < 4.0, 0.3, 0.1)
    x_d = np.zeros((n, 2))
    x = np.column_stack([err, np.zeros(n)])
    sig = {"x": x, "x_d": x_d, "tau": np.column_stack([np.sin(t), -2 * np.cos(t)]),
           "Gx_norm": np.full(n, 10.0), "Gx_hat_norm": np.full(n, 9.0), "weight_norm": np.ones(n)}
    return SimulationResult(t=t, signals=sig, final_state=np.zeros(3), config={"name": "x"})


def test_metric_windows_follow_the_stated_convention():
    m = tracking_metrics(synthetic())
    assert m["rms_error_0_4"] == pytest.approx(0.3)  # t = 4 excluded
    assert m["rms_error_4_10"] == pytest.approx(0.1)  # t = 4 and t = 10 included
    assert m["final_error"] == pytest.approx(0.1)
    assert m["max_error_after_1s"] == pytest.approx(0.3)
    assert m["gx_final_relative_error"] == pytest.approx(0.1)
    assert m["max_torque"] == pytest.approx([1.0, 2.0], abs=0.02)


def test_save_load_roundtrip(tmp_path, paper_runs):
    res = paper_runs["adaptive"]
    p = res.save(tmp_path / "r.npz")
    back = load_result(p)
    assert back.status == res.status and back.config == res.config
    assert back.config["controller"]["Gamma"] == 0.02
    for k in res.signals:
        np.testing.assert_array_equal(back.signals[k], res.signals[k])
    assert tracking_metrics(back) == tracking_metrics(res)


def test_truncated_and_foreign_files_are_refused(tmp_path):
    p = synthetic().save(tmp_path / "good.npz")
    data = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultFileError, match="truncated"):
        load_result(tmp_path / "trunc.npz")
    np.savez(tmp_path / "foreign.npz", a=np.arange(3))
    with pytest.raises(ResultFileError, match="not an adaptarm"):
        load_result(tmp_path / "foreign.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ResultFileError):
        load_result(tmp_path / "text.npz")
    with pytest.raises(ResultFileError, match="no such"):
        load_result(tmp_path / "missing.npz")
