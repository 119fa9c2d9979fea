"""Nothing lost, nothing stale, nothing hangs: sweeps' identity, interruption, locking and workers;
output folders; size limits; hostile files and names; damaged result files."""

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from adaptarm._io import atomic_write, prepare_output_dir
from adaptarm.errors import AdaptarmError, ConfigError, ResultFileError
from adaptarm.experiments import build_scenario, ge1997_config, load_config
from adaptarm.experiments.sweep import SweepInterrupted, load_sweep, run_sweep
from adaptarm.results import load_result

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def run_cli(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "adaptarm", *args], capture_output=True, text=True, timeout=timeout,
                          env=ENV, **kw)


def one_line_error(r, needle=None):
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.startswith("adaptarm:")]
    assert len(lines) == 1, r.stderr
    if needle:
        assert needle in lines[0], lines[0]
    return lines[0]


def base_config(tmp_path, horizon=0.3, replace=()):
    text = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", f"t_final = {horizon}")
    for a, b in replace:
        assert a in text
        text = text.replace(a, b)
    (tmp_path / "base.toml").write_text(text)
    return tmp_path / "base.toml"


def write_sweep(tmp_path, body, horizon=0.3, replace=()):
    base_config(tmp_path, horizon, replace)
    p = tmp_path / "sweep.toml"
    p.write_text('name = "t"\nbase = "base.toml"\n' + body)
    return p


K_GRID = '[sampling]\nmethod = "grid"\n[[parameters]]\nfield = "controller.K"\nvalues = [5.0, 20.0]\n'
RANDOM = '[sampling]\nmethod = "random"\nsamples = {n}\nseed = 1\n[[parameters]]\nfield = "controller.K"\nlow = 5.0\nhigh = 20.0\n'


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


# ------------------------------------------------------------------ 1. identity


def test_changed_base_reruns_and_the_summary_says_so(tmp_path):
    p = write_sweep(tmp_path, K_GRID)
    out = tmp_path / "out"
    first = run_sweep(*load_sweep(p), out, workers=1, progress=False)
    assert first["ran_now"] == 2 and first["reused"] == 0
    assert all(float(r["final_weight_norm"]) > 0 for r in rows(out / "results.csv"))
    # the base changes (adaptation off): the same sweep command must rerun both points
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("adapt = true", "adapt = false"))
    assert "adapt = false" in (tmp_path / "base.toml").read_text()
    second = run_sweep(*load_sweep(p), out, workers=1, progress=False)
    assert second["ran_now"] == 2 and second["reused"] == 0 and second["not_reused"] == 2
    assert all(float(r["final_weight_norm"]) == 0.0 for r in rows(out / "results.csv"))
    # the horizon changes too: reruns again
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("t_final = 0.3", "t_final = 0.2"))
    third = run_sweep(*load_sweep(p), out, workers=1, progress=False)
    assert third["ran_now"] == 2
    assert all(abs(float(r["t_final"]) - 0.2) < 1e-12 for r in rows(out / "results.csv"))
    # back to the first base: its records are reused, nothing runs
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("adapt = false", "adapt = true")
                                        .replace("t_final = 0.2", "t_final = 0.3"))
    fourth = run_sweep(*load_sweep(p), out, workers=1, progress=False)
    assert fourth["ran_now"] == 0 and fourth["reused"] == 2
    assert all(float(r["final_weight_norm"]) > 0 for r in rows(out / "results.csv"))


def test_the_version_is_part_of_a_runs_identity(tmp_path, monkeypatch):
    from adaptarm.experiments import sweep as sweep_mod

    cfg, base = load_sweep(write_sweep(tmp_path, K_GRID))
    a = sweep_mod.run_identity(base, {"controller.K": 5.0})
    monkeypatch.setattr(sweep_mod, "__version__", "9.9.9")
    assert sweep_mod.run_identity(base, {"controller.K": 5.0}) != a
    monkeypatch.undo()
    # a default made explicit in the base is the same scenario, the same run
    base2 = json.loads(json.dumps(base))
    assert sweep_mod.run_identity(base2, {"controller.K": 5.0}) == a


def test_cli_summary_counts_reruns(tmp_path):
    p = write_sweep(tmp_path, K_GRID)
    out = tmp_path / "o"
    r = run_cli("sweep", str(p), "--out", str(out), "--workers", "1", "--quiet")
    assert r.returncode == 0 and "2 run now" in r.stdout and "reused" not in r.stdout
    r = run_cli("sweep", str(p), "--out", str(out), "--workers", "1", "--quiet")
    assert r.returncode == 0 and "0 run now; 2 reused" in r.stdout
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("adapt = true", "adapt = false"))
    r = run_cli("sweep", str(p), "--out", str(out), "--workers", "1", "--quiet")
    assert r.returncode == 0 and "2 run now" in r.stdout and "2 earlier records not reused" in r.stdout


def test_damaged_records_are_rerun(tmp_path):
    p = write_sweep(tmp_path, K_GRID)
    out = tmp_path / "o"
    run_sweep(*load_sweep(p), out, workers=1, progress=False)
    recs = sorted((out / "runs").glob("*.json"))
    recs[0].write_text("[]")
    d = json.loads(recs[1].read_text())
    del d["metrics"]
    recs[1].write_text(json.dumps(d))
    s = run_sweep(*load_sweep(p), out, workers=1, progress=False)
    assert s["damaged"] == 2 and s["ran_now"] == 2 and s["statuses"] == {"success": 2}


# ------------------------------------------------------------------ 2–4. Ctrl-C, dead parent, lock


def _children(pid):
    kids = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return kids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _wait_records(runs, k, proc, deadline=240):
    end = time.time() + deadline
    while time.time() < end and (not runs.is_dir() or len(list(runs.glob("*.json"))) < k):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    assert len(list(runs.glob("*.json"))) >= k


def _start_sweep(tmp_path, runs: int, workers: int, wait_for: int, horizon: float = 3.0):
    """A CLI sweep of ``runs`` runs of ``horizon`` seconds in the background, once ``wait_for``
    records are written (long enough that the sweep is still running when the test acts: a 3 s
    run takes ~25 ms on the compiled path)."""
    p = write_sweep(tmp_path, RANDOM.format(n=runs), horizon=horizon)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "adaptarm", "sweep", str(p), "--out", str(out), "--workers",
                             str(workers), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        _wait_records(out / "runs", wait_for, proc)
    except BaseException:
        proc.kill()
        raise
    return p, out, proc


needs_proc = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")


@needs_proc
def test_ctrl_c_stops_a_two_worker_sweep_early_and_writes_the_table(tmp_path):
    # no wall-time assertion (a loaded machine makes it flaky): the stop is early because the table
    # holds fewer runs than the sweep has, and communicate()'s 30 s timeout catches a hang
    p, out, proc = _start_sweep(tmp_path, runs=200, workers=2, wait_for=4)
    kids = _children(proc.pid)
    assert kids, "the sweep should run in worker processes"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    n_records = len(list((out / "runs").glob("*.json")))
    table = rows(out / "results.csv")
    assert 4 <= len(table) <= n_records < 200
    assert all(r["status"] == "success" for r in table)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["finished"] == len(table)
    time.sleep(1.5)  # nothing goes on writing after the exit
    assert len(list((out / "runs").glob("*.json"))) == n_records
    assert not any(_alive(k) for k in kids)
    # the same command resumes and finishes
    r = run_cli("sweep", str(p), "--out", str(out), "--workers", "2", "--quiet", timeout=900)
    assert r.returncode == 0, r.stderr
    assert len(rows(out / "results.csv")) == 200


@needs_proc
def test_sigkill_of_the_sweep_ends_its_workers(tmp_path):
    p, out, proc = _start_sweep(tmp_path, runs=200, workers=2, wait_for=2)
    kids = _children(proc.pid)
    assert len(kids) >= 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    end = time.time() + 60  # a generous wait for the kernel to reap them, not a timing claim
    while time.time() < end and any(_alive(k) for k in kids):
        time.sleep(0.05)
    assert not any(_alive(k) for k in kids), [k for k in kids if _alive(k)]
    # the lock died with its holder: the same command resumes and completes every run
    r = run_cli("sweep", str(p), "--out", str(out), "--workers", "2", "--quiet", timeout=900)
    assert r.returncode == 0, r.stderr
    table = rows(out / "results.csv")
    assert len(table) == 200 and len({t["id"] for t in table}) == 200


def test_ctrl_c_in_process_and_on_dask(tmp_path):
    """An interrupt in the sweeping process (as Ctrl-C delivers it) on the one-worker path and on a
    Dask cluster: SweepInterrupted, the table of what finished, queued runs cancelled."""
    import _thread

    p = write_sweep(tmp_path, RANDOM.format(n=60), horizon=0.5)
    cfg, base = load_sweep(p)

    def interrupt_after(runs, k):
        def watch():
            end = time.time() + 240
            while time.time() < end and len(list(runs.glob("*.json"))) < k:
                time.sleep(0.02)
            _thread.interrupt_main()

        threading.Thread(target=watch, daemon=True).start()

    out = tmp_path / "local"
    (out / "runs").mkdir(parents=True)
    interrupt_after(out / "runs", 3)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(cfg, base, out, workers=1, progress=False)
    s = info.value.summary
    assert s["interrupted"] and 3 <= s["finished"] < 60 and len(rows(out / "results.csv")) == s["finished"]

    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        (out / "runs").mkdir(parents=True)
        interrupt_after(out / "runs", 3)
        with pytest.raises(SweepInterrupted) as info:
            run_sweep(cfg, base, out, scheduler=cluster.scheduler_address, progress=False)
        s = info.value.summary
        assert 3 <= s["finished"] < 60 and len(rows(out / "results.csv")) == s["finished"]
        # cancelled: the runs already executing on the workers (and any a busy worker had prefetched)
        # may still land, then nothing more is written — a behaviour check, not a count of a race
        time.sleep(1.5)
        landed = len(list((out / "runs").glob("*.json")))
        time.sleep(2.0)
        assert len(list((out / "runs").glob("*.json"))) == landed < 60


def test_a_second_sweep_into_the_same_folder_refuses_naming_the_holder(tmp_path):
    p, out, proc = _start_sweep(tmp_path, runs=5000, workers=1, wait_for=1)  # killed below, never finishes
    try:
        r = run_cli("sweep", str(p), "--out", str(out), "--workers", "1", "--quiet")
        line = one_line_error(r, "another sweep is running")
        assert f"pid {proc.pid}" in line
    finally:
        proc.kill()
        proc.wait()


def test_concurrent_atomic_writes_never_collide(tmp_path):
    target = tmp_path / "results.csv"
    errors = []

    def writer(i):
        try:
            for j in range(40):
                atomic_write(target, f"{i},{j}\n" * 50)
        except Exception as exc:  # noqa: BLE001 - any failure is the test's failure
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    lines = target.read_text().splitlines()
    assert len(lines) == 50 and len(set(lines)) == 1  # one writer's whole file, never a mix
    assert not list(tmp_path.glob(".*tmp"))


def test_workers_are_capped_by_the_number_of_runs(tmp_path, monkeypatch):
    import concurrent.futures as cf

    seen = []
    real = cf.ProcessPoolExecutor

    class Spy(real):
        def __init__(self, max_workers=None, **kw):
            seen.append(max_workers)
            super().__init__(max_workers=max_workers, **kw)

    monkeypatch.setattr(cf, "ProcessPoolExecutor", Spy)
    s = run_sweep(*load_sweep(write_sweep(tmp_path, K_GRID)), tmp_path / "o", workers=500, progress=False)
    assert s["statuses"] == {"success": 2} and seen == [2]


# ------------------------------------------------------------------ 5. output folders and OS errors


def test_output_folder_problems_are_one_line_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    cfg = ROOT / "configs" / "ge1997_case2.toml"
    # refused before the 10 s study runs: nothing but the blocking file in the folder afterwards
    r = run_cli("simulate", str(cfg), "--out", str(tmp_path / "afile" / "sub"), timeout=120)
    line = one_line_error(r, "afile")
    assert "is a file" in line and sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    one_line_error(run_cli("reproduce", "ge1997", "--out", str(tmp_path / "afile")), "not a directory")
    one_line_error(run_cli("sweep", str(write_sweep(tmp_path, K_GRID)), "--out", str(tmp_path / "afile" / "x")), "afile")


def test_unwritable_output_folder_is_refused(tmp_path, monkeypatch):
    """A full or read-only file system, as the probe write sees it (root ignores permission bits)."""
    import errno

    real_write = os.write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(AdaptarmError) as info:
        prepare_output_dir(tmp_path / "o")
    assert str(info.value) == f"--out: cannot write in {tmp_path / 'o'}: No space left on device"
    assert list((tmp_path / "o").iterdir()) == []  # the probe is removed when its write fails

    def read_only(self, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(Path, "mkdir", read_only)
    with pytest.raises(AdaptarmError) as info:
        prepare_output_dir(tmp_path / "ro", "--export")
    assert str(info.value) == f"--export: cannot create {tmp_path / 'ro'}: Read-only file system"
    monkeypatch.undo()
    monkeypatch.setattr(os, "write", real_write)
    assert prepare_output_dir(tmp_path / "o").is_dir()


def test_saving_failure_after_a_run_says_what_was_not_written(tmp_path, monkeypatch, capsys):
    import errno

    from adaptarm import cli
    from adaptarm.results import SimulationResult

    text = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", "t_final = 0.05")
    (tmp_path / "c.toml").write_text(text)

    def full(self, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(SimulationResult, "save", full)
    code = cli.main(["simulate", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--quiet", "--no-figures"])
    cap = capsys.readouterr()
    assert code == 2
    assert "rms error" in cap.out  # the run's numbers are still reported
    assert "result.npz (all signals) not written" in cap.err and "No space left" in cap.err
    assert (tmp_path / "o" / "metrics.json").is_file()  # what could be written, was


def test_result_files_get_the_umask_mode(tmp_path):
    scn = build_scenario(ge1997_config(2, t_final=0.01))
    from adaptarm.experiments import run_scenario

    old = os.umask(0o022)
    try:
        p = run_scenario(scn).save(tmp_path / "r.npz")
        atomic_write(tmp_path / "m.json", "{}")
    finally:
        os.umask(old)
    assert (p.stat().st_mode & 0o777) == 0o644
    assert ((tmp_path / "m.json").stat().st_mode & 0o777) == 0o644


# ------------------------------------------------------------------ 6. sizes


@pytest.mark.parametrize("replace,needle", [
    (("t_final = 10.0", "t_final = 1e9"), "steps"),
    (("dt = 0.001", "dt = 1e-12"), "steps"),
    (("nodes = 100", "nodes = 100000000"), "Gaussian nodes"),
])
def test_oversized_runs_are_refused_at_once_with_the_estimate(tmp_path, replace, needle):
    text = (ROOT / "configs" / "ge1997_case2.toml").read_text()
    assert replace[0] in text
    (tmp_path / "c.toml").write_text(text.replace(replace[0], replace[1], 1))
    # refused at once: the run would take hours, and the time-out is generous; no result is written
    one_line_error(run_cli("simulate", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), timeout=120), needle)
    assert not [p for p in tmp_path.rglob("*") if p.suffix in (".npz", ".json", ".png")]


def test_reproduce_with_a_tiny_step_is_refused():
    r = run_cli("reproduce", "ge1997", "--out", "/tmp/adaptarm-never-written", "--dt", "1e-12")
    one_line_error(r, "steps")
    assert not Path("/tmp/adaptarm-never-written").exists()


def test_recording_too_much_is_refused_and_sparse_recording_runs():
    from adaptarm.limits import check_run_size

    with pytest.raises(ConfigError, match="record_every"):
        check_run_size(100_000.0, 1e-3, 1, 6, 6)  # 1e8 samples of a 6-joint arm
    scn = build_scenario(ge1997_config(2, t_final=0.2))
    from adaptarm.sim import simulate

    res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.2, record_every=10**9)
    assert res.ok and res.t.tolist() == [0.0, 0.2]  # the first and the last sample only


@pytest.mark.parametrize("body,field", [
    ("[sampling]\nmethod = \"grid\"\n" + "".join(
        f"[[parameters]]\nfield = \"controller.{f}\"\nvalues = [{', '.join(str(1.0 + i) for i in range(100))}]\n"
        for f in ("K", "Lambda", "ks", "N", "Q", "Gamma")), "parameters"),
    ("[sampling]\nmethod = \"lhs\"\nsamples = 10000000000\n[[parameters]]\nfield = \"controller.K\"\nlow = 1.0\n"
     "high = 2.0\n", "sampling.samples"),
])
def test_oversized_sweeps_are_refused(tmp_path, body, field):
    with pytest.raises(ConfigError, match="more than the") as info:
        load_sweep(write_sweep(tmp_path, body))
    assert info.value.field == field


# ------------------------------------------------------------------ 7. hostile files


def test_non_regular_and_huge_config_files_are_refused(tmp_path):
    one_line_error(run_cli("simulate", "/dev/zero", "--out", str(tmp_path / "o"), timeout=30), "not a regular file")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    one_line_error(run_cli("simulate", str(fifo), "--out", str(tmp_path / "o"), timeout=30), "not a regular file")
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (2 * 2**20) + "\n")
    one_line_error(run_cli("simulate", str(big), "--out", str(tmp_path / "o"), timeout=30), "bytes")


@pytest.mark.parametrize("deep", ["a = " + "[" * 3000 + "]" * 3000 + "\n", "x = 1\n" + "".join(
    f"[{'.'.join(['t'] * k)}]\n" for k in range(1, 60))])
def test_deeply_nested_toml_is_one_line(tmp_path, deep):
    (tmp_path / "d.toml").write_text(deep)
    one_line_error(run_cli("simulate", str(tmp_path / "d.toml"), "--out", str(tmp_path / "o"), timeout=60))


# ------------------------------------------------------------------ 8–9. names


@pytest.mark.parametrize("name,needle", [("x" * 500_000, "at most 128"), ("x" * 10_000_000, "bytes, more than"),
                                         ("bad\x1b[31mred", "control character")],
                         ids=["long", "huge", "escape-sequence"])
def test_long_or_escaped_names_are_refused(tmp_path, name, needle):
    base_config(tmp_path)
    text = (tmp_path / "base.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("name"))
    escaped = json.dumps(name)  # a TOML basic string (\u001b for the escape)
    (tmp_path / "n.toml").write_text(text.replace(line, f"name = {escaped}"))
    err = one_line_error(run_cli("simulate", str(tmp_path / "n.toml"), "--out", str(tmp_path / "o"), timeout=120), needle)
    assert "\x1b" not in err and len(err) < 400


def test_names_through_the_api_are_checked_too():
    from adaptarm.experiments import parse_config

    cfg = ge1997_config(2).model_dump(mode="json")
    for bad in ("x" * 10_000_000, "a\x1b]0;title\x07", "line\nbreak"):
        with pytest.raises(ConfigError) as info:
            parse_config(dict(cfg, name=bad))
        assert info.value.field == "name" and len(str(info.value)) < 300


@pytest.mark.parametrize("cname", ["../escaped", "sub/dir/pd", ".hidden", "a" * 65, "tab\tname"],
                         ids=["parent", "subfolder", "hidden", "long", "tab"])
def test_compare_controller_names_cannot_escape_the_folder(tmp_path, cname):
    base_config(tmp_path, horizon=0.05)
    (tmp_path / "cmp.toml").write_text(f'name = "c"\nbase = "base.toml"\n[controllers.{json.dumps(cname)}]\ntype = "pd"\n')
    one_line_error(run_cli("compare", str(tmp_path / "cmp.toml"), "--out", str(tmp_path / "o")), "controller name")
    assert not (tmp_path / "escaped.npz").exists() and not (tmp_path / "o" / "sub").exists()


# ------------------------------------------------------------------ 10. result files


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    from adaptarm.experiments import run_scenario

    p = tmp_path_factory.mktemp("res") / "r.npz"
    run_scenario(build_scenario(ge1997_config(2, t_final=0.02))).save(p)
    return p


def _rewrite(src, dst, change):
    """Copy an .npz entry by entry; ``change(name, bytes) -> bytes | None`` (None drops the entry)."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            data = change(info.filename, zi.read(info))
            if data is not None:
                zo.writestr(info.filename, data)
    return dst


def _npy(arr):
    import io

    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def test_a_zip_bomb_is_refused_before_decompression(saved, tmp_path):
    import io

    # a header announcing 1e11 float64 samples over a few bytes of data
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**11,)})
    bomb = _rewrite(saved, tmp_path / "bomb.npz", lambda n, d: buf.getvalue() + b"\0" * 64 if n == "t.npy" else d)
    with pytest.raises(ResultFileError, match="decompressed"):
        load_result(bomb)


@pytest.mark.parametrize("change,needle", [
    (lambda n, d: _npy(np.array(json.dumps([1, 2]))) if n == "__meta__.npy" else d, "not a mapping"),
    (lambda n, d: _npy(np.array(3.0)) if n == "signal.q.npy" else d, "signal 'q'"),
    (lambda n, d: _npy(np.zeros(5)) if n == "signal.q.npy" else d, "signal 'q'"),
    (lambda n, d: _npy(np.array(1.0)) if n == "t.npy" else d, "time base"),
    (lambda n, d: None if n == "signal.tau.npy" else d, "missing"),
    (lambda n, d: _npy(np.array([None, 1], dtype=object)) if n == "signal.q.npy" else d, "Python objects"),
])
def test_damaged_result_entries_are_one_line_errors(saved, tmp_path, change, needle):
    bad = _rewrite(saved, tmp_path / "bad.npz", change)
    with pytest.raises(ResultFileError, match=needle):
        load_result(bad)


def test_kmeans_samples_from_a_damaged_result_is_a_config_error(saved, tmp_path):
    bad = _rewrite(saved, tmp_path / "bad.npz", lambda n, d: _npy(np.array(3.0)) if n == "signal.q.npy" else d)
    text = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", "t_final = 0.05")
    g = '[controller.networks.G]\nlayout = "paper"\nnodes = 100'
    assert g in text
    text = text.replace(g, f'[controller.networks.G]\nlayout = "kmeans"\nsamples_from = "{bad}"\nnodes = 5')
    (tmp_path / "k.toml").write_text(text)
    r = run_cli("simulate", str(tmp_path / "k.toml"), "--out", str(tmp_path / "o"))
    one_line_error(r, "signal 'q'")


# ------------------------------------------------------------------ 11. physical parameters


def test_a_two_link_arm_without_a_positive_definite_mass_matrix_is_refused_at_load(tmp_path):
    text = (ROOT / "configs" / "ge1997_case2.toml").read_text()
    assert "P = [1.66, 0.42, 0.63, 3.75, 1.25]" in text
    (tmp_path / "p.toml").write_text(text.replace("P = [1.66, 0.42, 0.63, 3.75, 1.25]", "P = [1.66, -0.42, 0.63, 3.75, 1.25]"))
    with pytest.raises(ConfigError, match="positive definite") as info:
        load_config(tmp_path / "p.toml")
    assert info.value.field == "robot"
    one_line_error(run_cli("simulate", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o")), "P[1]")
    (tmp_path / "p.toml").write_text(text.replace("P = [1.66, 0.42, 0.63, 3.75, 1.25]", "P = [0.3, 0.42, 0.63, 3.75, 1.25]"))
    with pytest.raises(ConfigError, match=r"P\[2\]"):
        load_config(tmp_path / "p.toml")
