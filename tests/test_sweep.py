"""Sweeps: sampling, resumption after a kill, failed runs recorded, Dask execution."""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from adaptarm.errors import ConfigError
from adaptarm.experiments.sweep import load_sweep, run_sweep, sweep_points

ROOT = Path(__file__).resolve().parents[1]


def write_sweep(tmp_path, body: str, horizon: float = 0.3) -> Path:
    base = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", f"t_final = {horizon}")
    (tmp_path / "base.toml").write_text(base)
    p = tmp_path / "sweep.toml"
    p.write_text('name = "t"\nbase = "base.toml"\n' + body)
    return p


GRID = """
[sampling]
method = "grid"
[[parameters]]
field = "controller.K"
values = [5.0, 10.0, 20.0]
[[parameters]]
field = "controller.networks.G.sigma2"
values = [1.0, 10.0]
[[plots]]
metric = "rms_error"
fields = ["controller.K", "controller.networks.G.sigma2"]
[[plots]]
metric = "rms_error"
fields = ["controller.K"]
"""


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_grid_and_lhs_points(tmp_path):
    cfg, _ = load_sweep(write_sweep(tmp_path, GRID))
    pts = sweep_points(cfg)
    assert len(pts) == 6 and {p["controller.K"] for p in pts} == {5.0, 10.0, 20.0}
    lhs = write_sweep(tmp_path, """
[sampling]
method = "lhs"
samples = 50
seed = 3
[[parameters]]
field = "controller.K"
low = 1.0
high = 100.0
log = true
[[parameters]]
field = "controller.networks.C.nodes"
low = 10
high = 50
integer = true
""")
    cfg, _ = load_sweep(lhs)
    pts = sweep_points(cfg)
    k = np.log10([p["controller.K"] for p in pts])
    assert len(pts) == 50 and k.min() >= 0 and k.max() <= 2
    assert sorted(np.floor(k * 25).astype(int)) == list(range(50))  # one sample per log-stratum
    assert all(isinstance(p["controller.networks.C.nodes"], int) for p in pts)
    assert sweep_points(cfg) == pts  # seeded


def test_a_sampled_value_is_rounded_to_its_step_so_an_event_lands_on_the_control_grid(tmp_path):
    """Random event times rounded to the 1 ms period: every point is a valid run (unrounded, every one of them
    would be refused: "event ... is not on the control grid")."""
    cfg, base = load_sweep(write_sweep(tmp_path, """
[sampling]
method = "random"
samples = 40
seed = 1
[[parameters]]
field = "events.0.t"
low = 0.05
high = 0.25
step = 0.001
"""))
    pts = sweep_points(cfg)
    t = np.array([p["events.0.t"] for p in pts])
    np.testing.assert_allclose(t * 1000, np.round(t * 1000), rtol=0, atol=1e-9)
    assert len(set(t.tolist())) > 30 and t.min() >= 0.05 and t.max() <= 0.25


def test_sweep_runs_writes_table_and_figures(tmp_path):
    cfg, base = load_sweep(write_sweep(tmp_path, GRID))
    out = tmp_path / "out"
    summary = run_sweep(cfg, base, out, workers=2, progress=False)
    assert summary["statuses"] == {"success": 6}
    rows = read_csv(out / "results.csv")
    assert len(rows) == 6
    assert {"controller.K", "controller.networks.G.sigma2", "rms_error", "max_torque_1"} <= set(rows[0])
    # the swept gain really reached the runs: larger K, smaller error at this short horizon
    by_k = {}
    for r in rows:
        by_k.setdefault(float(r["controller.K"]), []).append(float(r["rms_error"]))
    assert np.mean(by_k[20.0]) < np.mean(by_k[5.0])
    assert len(summary["figures"]) == 2 and all(Path(f).stat().st_size > 5000 for f in summary["figures"])


def test_failed_and_invalid_runs_are_recorded_and_the_sweep_goes_on(tmp_path):
    p = write_sweep(tmp_path, """
[sampling]
method = "grid"
[[parameters]]
field = "controller.N"
values = [5.0, 1e7]
[[parameters]]
field = "solver.state_bound"
values = [20.0]
[[parameters]]
field = "controller.K"
values = [10.0, -1.0]
""", horizon=2.0)
    cfg, base = load_sweep(p)
    summary = run_sweep(cfg, base, tmp_path / "o", workers=1, progress=False)
    rows = read_csv(tmp_path / "o" / "results.csv")
    st = {(float(r["controller.N"]), float(r["controller.K"])): (r["status"], r["message"]) for r in rows}
    assert st[(5.0, 10.0)][0] == "success"
    assert st[(1e7, 10.0)][0] in ("diverged", "nonfinite", "failed") and st[(1e7, 10.0)][1]
    assert st[(5.0, -1.0)] [0] == "invalid" and "controller.K" in st[(5.0, -1.0)][1]
    assert summary["runs"] == 4


def test_bad_sweep_files(tmp_path):
    with pytest.raises(ConfigError, match="does not name a field"):
        load_sweep(write_sweep(tmp_path, '[[parameters]]\nfield = "controller.nope.x"\nvalues = [1]\n'))
    with pytest.raises(ConfigError, match="samples"):
        load_sweep(write_sweep(tmp_path, '[sampling]\nmethod = "lhs"\n[[parameters]]\nfield = "controller.K"\nlow = 1.0\nhigh = 2.0\n'))
    with pytest.raises(ConfigError, match="values"):
        load_sweep(write_sweep(tmp_path, '[[parameters]]\nfield = "controller.K"\nlow = 1.0\nhigh = 2.0\n'))
    with pytest.raises(ConfigError, match="unknown key"):
        load_sweep(write_sweep(tmp_path, 'colour = 1\n[[parameters]]\nfield = "controller.K"\nvalues = [1.0]\n'))


def test_killed_sweep_resumes_without_losing_runs(tmp_path):
    """SIGKILL a CLI sweep after a few runs, start the same command again: it skips what is done,
    finishes the rest, and the final table has every run exactly once. (Enough runs, of 3 s each,
    that the sweep is still running when the test kills it, however the machine is loaded.)"""
    N = 400
    p = write_sweep(tmp_path, """
[sampling]
method = "random"
samples = {N}
seed = 5
[[parameters]]
field = "controller.K"
low = 5.0
high = 20.0
""".replace("{N}", str(N)), horizon=3.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "adaptarm", "sweep", str(p), "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    runs = out / "runs"
    deadline = time.time() + 240
    while time.time() < deadline and (not runs.is_dir() or len(list(runs.glob("*.json"))) < 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = {f.name for f in runs.glob("*.json")}
    assert 3 <= len(before) < N
    for f in runs.glob("*.json"):  # whatever is there is complete, valid JSON (atomic writes)
        json.loads(f.read_text())
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"{N - len(before)} run now" in r.stdout
    rows = read_csv(out / "results.csv")
    assert len(rows) == N and len({row["id"] for row in rows}) == N
    assert all(row["status"] == "success" for row in rows)


def test_sweep_on_a_local_dask_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg, base = load_sweep(write_sweep(tmp_path, GRID))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        summary = run_sweep(cfg, base, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert summary["statuses"] == {"success": 6}
    run_sweep(cfg, base, tmp_path / "local", workers=1, progress=False)
    a = {r["id"]: r["rms_error"] for r in read_csv(tmp_path / "dask" / "results.csv")}
    b = {r["id"]: r["rms_error"] for r in read_csv(tmp_path / "local" / "results.csv")}
    assert a == b  # same runs, same numbers, wherever they ran


def test_a_plot_over_a_text_field_draws_categories_and_loses_nothing(tmp_path):
    """[[plots]] over controller.switching (text values): the figure puts the names on the axis, and the table and
    summary.json are written (a plot over a text field used to raise after every run had finished)."""
    p = write_sweep(tmp_path, """
[sampling]
method = "grid"
[[parameters]]
field = "controller.switching"
values = ["sat", "tanh"]
[[parameters]]
field = "controller.K"
values = [5.0, 10.0]
[[plots]]
metric = "rms_error"
fields = ["controller.switching"]
[[plots]]
metric = "rms_error"
fields = ["controller.switching", "controller.K"]
""")
    base = p.parent / "base.toml"
    base.write_text(base.read_text().replace("ks = 0.0", "ks = 1.0\nboundary_layer = 0.05"))
    cfg, b = load_sweep(p)
    summary = run_sweep(cfg, b, tmp_path / "out", workers=1, progress=False)
    assert summary["statuses"] == {"success": 4} and "figure_error" not in summary
    assert len(summary["figures"]) == 2 and all(Path(f).stat().st_size > 5000 for f in summary["figures"])
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["finished"] == 4
