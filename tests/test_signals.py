"""The signal table is the one source: results, limits, both recorders and the statuses follow it."""

from __future__ import annotations

import numpy as np
import pytest

import adaptarm as aa
from adaptarm import signals
from adaptarm.experiments import build_scenario, ge1997_config
from adaptarm.limits import check_run_size
from adaptarm.results import SIGNALS, SimulationResult, load_result
from adaptarm.sim import PayloadChange, simulate
from adaptarm.status import Status, exit_code, status_message


@pytest.fixture(scope="module")
def short_runs():
    """The paper's Case 2 over 0.2 s (payload at 0.1 s) on both paths of both modes."""
    scn = build_scenario(ge1997_config(2, t_final=0.2))
    ev = (PayloadChange(0.1, 0.5),)
    out = {}
    for backend in ("numpy", "numba"):
        for mode in ("continuous", "sampled"):
            out[backend, mode] = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.2, events=ev,
                                          backend=backend, mode=mode)
    return out


def test_every_recorded_signal_is_in_the_table_with_its_shape(short_runs):
    """Both paths and both modes record exactly the table's signals, each with the table's width,
    and the paths agree on the samples they took (the recorders drift apart otherwise)."""
    n, m = 2, 2
    for (backend, mode), res in short_runs.items():
        assert res.ok and res.info["backend"] == backend and res.info["mode"] == mode
        assert set(res.signals) == set(signals.NAMES)
        for s in signals.TABLE:
            assert res.signals[s.name].shape == signals.shape(s.name, res.t.size, n, m), (s.name, res.info["backend"])
    # tolerance: the two paths differ only by floating-point reassociation (the reference-run pin is 1e-8)
    for mode in ("continuous", "sampled"):
        a, b = short_runs["numpy", mode], short_runs["numba", mode]
        np.testing.assert_array_equal(a.t, b.t)
        for name in signals.NAMES:
            np.testing.assert_allclose(a.signals[name], b.signals[name], rtol=1e-9, atol=1e-9, err_msg=f"{mode} {name}")


def test_compiled_columns_are_the_table_in_order_without_the_numpy_only_signals():
    n, m = 3, 2
    cols = signals.columns(n, m, compiled=True)
    names = [k for k in cols if k not in ("t", "_width")]
    assert names == [s.name for s in signals.TABLE if s.when not in signals.NOT_COMPILED]
    ends = [c + w for c, w in (cols[k] for k in names)]
    starts = [cols[k][0] for k in names]
    assert starts[0] == 1 and starts[1:] == ends[:-1]  # contiguous after the time column
    assert cols["_width"][0] == ends[-1] == signals.sample_width(n, m) - 1 - m  # all but V and the bound


def test_results_and_limits_derive_from_the_table():
    assert SIGNALS == {s.name: s.description for s in signals.TABLE}
    # the size estimate counts the table's numbers per sample: 1 + 3n + 11m + 16 for this table
    n, m = 6, 3
    assert signals.sample_width(n, m) == 1 + 3 * n + 11 * m + 16
    _, samples, nbytes = check_run_size(1.0, 1e-3, 1, n, m)
    assert nbytes == samples * (8 * signals.sample_width(n, m) + len(signals.TABLE) * 112)



def test_a_result_missing_a_table_signal_is_refused(tmp_path, short_runs):
    res = short_runs["numpy", "continuous"]
    sig = dict(res.signals)
    del sig["cond_J"]
    bad = SimulationResult(t=res.t, signals=sig, final_state=res.final_state)
    bad.save(tmp_path / "r.npz")
    with pytest.raises(aa.errors.ResultFileError, match="cond_J"):
        load_result(tmp_path / "r.npz")


def test_status_vocabulary_is_one():
    assert [s.label for s in Status] == ["success", "nonfinite", "diverged", "failed", "paused", "terminated"]
    assert all(Status.from_label(s.label) is s for s in Status)
    assert exit_code("success") == 0 and exit_code(Status.DIVERGED) == 1 and exit_code("terminated") == 1
    assert status_message(Status.SUCCESS, 1.0) == ""
    assert status_message(Status.DIVERGED, 0.25, state_bound=1e4) == "|q| or |q̇| exceeded state_bound=10000 at t=0.25 s"
    with pytest.raises(ValueError):
        Status.from_label("fine")


def test_numpy_and_compiled_stop_with_the_same_status_and_message():
    """A run that diverges stops with one status and one message on both paths."""
    scn = build_scenario(ge1997_config(2, t_final=2.0))
    runs = [simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=2.0, state_bound=1.6, backend=b)
            for b in ("numpy", "numba")]
    assert runs[0].status == runs[1].status == Status.DIVERGED.label
    assert runs[0].message == runs[1].message and runs[0].message.startswith("|q| or |q̇| exceeded state_bound=1.6")
    assert exit_code(runs[0].status) == 1
