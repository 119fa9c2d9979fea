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
    with pytest.raises(ResultFileError) as info:
        load_result(tmp_path / "trunc.npz")
    assert str(info.value) == f"{tmp_path / 'trunc.npz'}: unreadable or truncated results file (BadZipFile)"
    np.savez(tmp_path / "foreign.npz", a=np.arange(3))
    with pytest.raises(ResultFileError, match="not an adaptarm"):
        load_result(tmp_path / "foreign.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ResultFileError):
        load_result(tmp_path / "text.npz")
    with pytest.raises(ResultFileError, match="no such"):
        load_result(tmp_path / "missing.npz")


# ------------------------------------------------------------------ found by mutation testing
# Each check below was absent or loose enough that a mutant of results.py (docs/mutation.md)
# passed the suite: the messages name the file and the entry, sizes are summed over entries, the
# loader reads every header version, and what was saved is what comes back.

import io  # noqa: E402
import json  # noqa: E402
import zipfile  # noqa: E402

from adaptarm.results import MAX_META_BYTES, MAX_RESULT_BYTES  # noqa: E402


def complete(n=21):
    """A result with every signal of the table (2 joints, a 2-D task), as a run would save it."""
    from adaptarm.signals import SIGNALS, VECTORS

    t = np.linspace(0.0, 2.0, n)
    sig = {k: (np.full((n, 2), 0.1) if k in VECTORS else np.ones(n)) for k in SIGNALS}
    return SimulationResult(t=t, signals=sig, final_state=np.arange(3.0), config={"name": "complete"})


def _npy(array=None, shape=None, descr="<f8", version=(1, 0)) -> bytes:
    """An .npy entry: a real array, or only a header declaring ``shape`` (no data)."""
    buf = io.BytesIO()
    if array is not None:
        np.lib.format.write_array(buf, np.asarray(array), version=version)
    else:
        header = {"descr": descr, "fortran_order": False, "shape": shape}
        (np.lib.format.write_array_header_1_0 if version == (1, 0) else np.lib.format.write_array_header_2_0)(
            buf, header)
    return buf.getvalue()


def _rewrite(src, dst, meta=None, replace=None, extra=None):
    """A copy of the result ``src`` with its metadata changed by ``meta(dict)``, entries replaced
    (name → bytes) and entries added before the others."""
    replace = dict(replace or {})
    with zipfile.ZipFile(src) as zs, zipfile.ZipFile(dst, "w") as zd:
        for name, data in (extra or {}).items():
            zd.writestr(name, data)
        for info in zs.infolist():
            data = zs.read(info)
            if info.filename == "__meta__.npy" and meta is not None:
                m = json.loads(str(np.load(io.BytesIO(data))))
                data = _npy(np.array(json.dumps(meta(m))))
            zd.writestr(info.filename, replace.pop(info.filename, data))
    return dst


def test_declared_sizes_are_summed_over_entries_and_named(tmp_path):
    """Two entries each under the cap but together over it are refused; so is one entry over it
    counted in bytes (shape × item size), an oversized metadata entry, and a non-.npy entry."""
    good = complete().save(tmp_path / "good.npz")
    half = (MAX_RESULT_BYTES // 8) // 2 + 1  # float64 elements: each entry just over half the cap
    two = _rewrite(good, tmp_path / "two.npz", extra={"a.npy": _npy(shape=(half,)), "b.npy": _npy(shape=(half,))})
    with pytest.raises(ResultFileError, match=rf"^{tmp_path / 'two.npz'}: arrays would take more than"):
        load_result(two)
    one = _rewrite(good, tmp_path / "one.npz", extra={"a.npy": _npy(shape=(MAX_RESULT_BYTES // 8 + 1,))})
    with pytest.raises(ResultFileError, match="refused before reading"):
        load_result(one)
    # the same count of one-byte items is under the cap: sizes are in bytes, not elements
    small = _rewrite(good, tmp_path / "small.npz", extra={"a.npy": _npy(shape=(MAX_RESULT_BYTES // 8 + 1,), descr="|u1")})
    assert load_result(small).ok  # passes the size check; an entry no signal lists is never read
    meta = _rewrite(good, tmp_path / "meta.npz", extra={"__meta__.npy": _npy(shape=(MAX_META_BYTES + 1,), descr="|u1")})
    with pytest.raises(ResultFileError, match=rf"^{tmp_path / 'meta.npz'}: metadata entry of {MAX_META_BYTES + 1} bytes"):
        load_result(meta)
    foreign = _rewrite(good, tmp_path / "foreign.npz", extra={"notes.txt": b"hello"})
    with pytest.raises(ResultFileError, match=r"not an adaptarm results file \(entry 'notes.txt'\)"):
        load_result(foreign)


def test_every_header_version_and_empty_arrays_load(tmp_path):
    """An entry written with the version-2.0 header is read, and an array with a zero-length
    dimension is a valid (empty) array, not a negative shape."""
    res = complete()
    res.final_state = np.zeros(0)
    good = res.save(tmp_path / "good.npz")
    assert load_result(good).final_state.shape == (0,)
    v2 = _rewrite(good, tmp_path / "v2.npz", replace={"t.npy": _npy(res.t, version=(2, 0))})
    np.testing.assert_array_equal(load_result(v2).t, res.t)
    # a time base of integers is still numbers
    ints = _rewrite(good, tmp_path / "ints.npz", replace={"t.npy": _npy(np.arange(res.t.size))})
    assert load_result(ints).t.dtype.kind == "i"


def test_what_is_saved_comes_back(tmp_path):
    res = complete()
    res.status, res.message = "diverged", "state bound at t = 1 s"
    res.events = [{"t": 2.0, "kind": "payload", "mass": 0.5}]
    res.info = {"position_dims": 2, "loop": "compiled"}
    back = load_result(res.save(tmp_path / "r.npz"))
    assert (back.status, back.message, back.events, back.info, back.config) == (
        res.status, res.message, res.events, res.info, res.config)
    np.testing.assert_array_equal(back.final_state, res.final_state)
    # a file without the optional 'info' field loads with an empty one
    no_info = _rewrite(tmp_path / "r.npz", tmp_path / "noinfo.npz", meta=lambda m: {k: v for k, v in m.items() if k != "info"})
    assert load_result(no_info).info == {}


@pytest.mark.parametrize("change,message", [
    (lambda m: [1, 2], "metadata is a list, not a mapping"),
    (lambda m: {**m, "format": "other"}, "not an adaptarm results file"),
    (lambda m: {**m, "version": 7}, "results format version 7 is not supported"),
    (lambda m: {**m, "info": [1]}, "metadata field 'info' is missing or not a dict"),
    (lambda m: {k: v for k, v in m.items() if k != "events"}, "metadata field 'events' is missing or not a list"),
    # 'info' may be absent, and the fields after it are still checked
    (lambda m: {**{k: v for k, v in m.items() if k != "info"}, "signals": "q"},
     "metadata field 'signals' is missing or not a list"),
    (lambda m: {**m, "signals": [*m["signals"], 3]}, "metadata field 'signals' must list signal names"),
    (lambda m: {**m, "signals": [s for s in m["signals"] if s not in ("x", "tau")]}, "signal 'tau' is missing"),
    # the values the readers use, by the metadata's schema (these were tracebacks in plots, animate, metrics)
    (lambda m: {**m, "events": [1]}, "metadata field 'events[0]': should be a mapping, got 1"),
    (lambda m: {**m, "events": [{"type": "payload"}]}, "metadata field 'events[0].t' is missing"),
    (lambda m: {**m, "events": [{"t": float("nan")}]}, "metadata field 'events[0].t': input should be a finite number,"
     " got nan"),
    (lambda m: {**m, "events": [{"t": "4"}]}, "metadata field 'events[0].t': input should be a valid number, got '4'"),
    (lambda m: {**m, "info": {"position_dims": "two"}}, "metadata field 'info.position_dims': input should be a valid"
     " integer, got 'two'"),
    (lambda m: {**m, "info": {"position_dims": 0}}, "metadata field 'info.position_dims': input should be greater than"
     " or equal to 1, got 0"),
    (lambda m: {**m, "info": {"torque_limits": [1.0, "a"]}}, "metadata field 'info.torque_limits[1]': input should be"
     " a valid number, got 'a'"),
    (lambda m: {**m, "info": {"joint_limits": {"lower": [0.0], "upper": "x"}}}, "metadata field"
     " 'info.joint_limits.upper': input should be a valid list, got 'x'"),
])
def test_each_metadata_defect_is_named_with_the_file(tmp_path, change, message):
    good = complete().save(tmp_path / "good.npz")
    bad = _rewrite(good, tmp_path / "bad.npz", meta=change)
    with pytest.raises(ResultFileError) as info:
        load_result(bad)
    assert str(info.value) == f"{bad}: {message}"


@pytest.mark.parametrize("entry,array,message", [
    ("t.npy", np.array(["a", "b"]), "time base 't' has shape (2,), expected one dimension"),
    ("t.npy", np.r_[np.linspace(0, 1, 20), np.nan], "time base 't' holds a non-finite time at sample 20"),
    ("t.npy", np.r_[np.linspace(0, 1, 20), 0.5], "time base 't' goes back in time at sample 20"),
    ("final_state.npy", np.zeros((2, 2)), "'final_state' has shape (2, 2), expected one dimension"),
    ("signal.x.npy", np.zeros(21), "signal 'x' has shape (21,), expected (samples, components)"),
    ("signal.qd.npy", np.zeros((21, 3)), "signals 'q' and 'qd' have different widths"),
])
def test_each_array_defect_is_named_with_the_file(tmp_path, entry, array, message):
    res = complete()
    good = res.save(tmp_path / "good.npz")
    bad = _rewrite(good, tmp_path / "bad.npz", replace={entry: _npy(array)})
    with pytest.raises(ResultFileError) as info:
        load_result(bad)
    assert str(info.value) == f"{bad}: {message}"
