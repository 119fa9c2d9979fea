"""adaptarm tune: a persistent Optuna study that resumes, shares workers and writes a runnable best.toml."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("optuna")

from adaptarm.errors import ConfigError  # noqa: E402
from adaptarm.experiments import build_scenario, load_config, run_scenario  # noqa: E402
from adaptarm.experiments.tune import objective_value, run_tune, tune_space  # noqa: E402

SCENARIO = """name = "tune_me"
[robot]
model = "ge1997_two_link"
[initial]
q = [0.0, 1.5707963267948966]
[reference]
type = "circle"
center = [1.0, 1.0]
radius = 0.2
omega = 3.141592653589793
[[events]]
t = 1.0
payload = 0.5
[controller]
networks.D.nodes = 5
networks.C.nodes = 5
networks.G.nodes = 5
[solver]
t_final = 2.0
dt = 0.002
[tune]
seed = 3
"""


def _config(tmp_path, text=SCENARIO, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(out):
    with open(out / "trials.csv") as fh:
        return list(csv.DictReader(fh))


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "adaptarm", *args], capture_output=True, text=True)


def test_repeated_tune_continues_the_study_and_best_toml_runs(tmp_path):
    cfg, out = _config(tmp_path), tmp_path / "out"
    out.mkdir()
    s1 = run_tune(cfg, out, 4)
    s2 = run_tune(cfg, out, 4)
    assert (s1["trials"], s2["trials"], s2["added"]) == (4, 8, 4)
    rows = _rows(out)
    assert [int(r["number"]) for r in rows] == list(range(8))
    assert {r["state"] for r in rows} <= {"complete", "pruned"}
    assert (out / "history.png").stat().st_size > 5_000
    best = load_config(out / "best.toml")  # runs as is
    res = run_scenario(build_scenario(best))
    m = objective_value(res, (1.0, 2.0), None, 0.01, 0.0, run_weight=1.0, settle_time=1.0)
    assert m["objective"] == pytest.approx(s2["best_value"], rel=1e-9)  # the run reproduces the trial
    assert all(r["rms_error_run"] for r in rows if r["state"] == "complete")  # the run part is in the table
    done = [r for r in rows if r["state"] == "complete"]
    assert min(float(r["objective"]) for r in done) == pytest.approx(s2["best_value"], rel=1e-5)
    assert best.controller.K == pytest.approx([s2["best_params"]["K_position"]] * 2)


def test_two_workers_share_one_study(tmp_path):
    cfg, out = _config(tmp_path), tmp_path / "out"
    out.mkdir()
    s = run_tune(cfg, out, 4, workers=2)
    assert s["trials"] == 4 and len(_rows(out)) == 4


def test_a_killed_tune_is_continued(tmp_path):
    cfg, out = _config(tmp_path), tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "adaptarm", "tune", str(cfg), "--trials", "200", "--out", str(out),
                          "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "tune.db").exists():
        time.sleep(0.2)
    time.sleep(4.0)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    r = run_cli("tune", str(cfg), "--trials", "2", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "tune.json").read_text())
    assert summary["added"] == 2 and summary["trials"] >= 3  # what the killed process did is kept
    assert summary["complete"] >= 2


def test_a_study_of_another_scenario_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    run_tune(_config(tmp_path), out, 1)
    other = _config(tmp_path, SCENARIO.replace("radius = 0.2", "radius = 0.1"), "other.toml")
    with pytest.raises(ConfigError, match="another scenario or search space"):
        run_tune(other, out, 1)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "tune.db").write_text("not a database")
    with pytest.raises(ConfigError, match="not an Optuna study"):
        run_tune(_config(tmp_path), tmp_path / "junk", 1)


BAD_TUNE = [
    ('[tune.ranges]\nK_position = [10.0, 1.0]\n', "tune.ranges.K_position"),
    ('[tune.ranges]\nK_position = [0.0, 1.0]\n', "tune.ranges.K_position"),
    ('[tune.ranges]\nGamma_position = [-1.0, 1.0]\n', "tune.ranges.Gamma_position"),
    ('[tune.ranges]\nfoo = [1.0, 2.0]\n', "tune.ranges.foo"),
    ('parameters = ["K_position", "stiffness"]\n', "tune.parameters.1"),
    ('parameters = ["K_orientation"]\n', "tune.parameters.0"),
]


@pytest.mark.parametrize("table,field", BAD_TUNE, ids=[f"{i}-{f}" for i, (_, f) in enumerate(BAD_TUNE)])
def test_bad_tune_tables_name_the_field(tmp_path, table, field):
    text = SCENARIO.replace("[tune]\nseed = 3\n", "[tune]\nseed = 3\n" + table)
    r = run_cli("tune", str(_config(tmp_path, text)), "--trials", "1", "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2 and f"adaptarm: error: {field}" in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_space_groups_follow_the_task():
    space, _ = tune_space({}, 6, 3)
    assert {"K_position", "K_orientation", "N_orientation"} <= set(space) and "sigma_mod" not in space
    space, _ = tune_space({"tune": {"parameters": ["K_position", "sigma_mod"], "ranges": {"sigma_mod": [1e-3, 1e-1]}}}, 2, 2)
    assert space == {"K_position": (0.1, 3000.0), "sigma_mod": (1e-3, 1e-1)}


def test_objective_parts():
    from types import SimpleNamespace

    t = np.linspace(0.0, 2.0, 201)
    err = np.where(t >= 1.0, 0.01, 1.0)
    res = SimpleNamespace(t=t, error_norm=err, tau=np.column_stack([np.where(t < 0.5, 5.0, 1.0), np.ones_like(t)]))
    m = objective_value(res, (1.0, 2.0), [5.0, 10.0], saturation_weight=0.1, torque_weight=0.001)
    assert m["rms_error"] == pytest.approx(0.01)
    assert m["saturated_fraction"] == pytest.approx(np.mean(t < 0.5))
    assert m["objective"] == pytest.approx(0.01 + 0.1 * np.mean(t < 0.5) + 0.001 * 5.0)
    # the default objective of adaptarm tune counts the transient too: here the window hides a 1 m
    # error over [0, 1) s, which the run part after a 0.5 s settling time sees
    w = objective_value(res, (1.0, 2.0), None, 0.0, 0.0, run_weight=1.0, settle_time=0.5)
    run = np.sqrt(np.mean(err[t >= 0.5] ** 2))
    assert w["rms_error_run"] == pytest.approx(run) and w["objective"] == pytest.approx(0.01 + run)
    assert w["objective"] > 10 * m["rms_error"]


def test_best_toml_is_toml_with_the_tune_table(tmp_path):
    cfg, out = _config(tmp_path), tmp_path / "out"
    out.mkdir()
    run_tune(cfg, out, 2)
    data = tomllib.loads((out / "best.toml").read_text())
    # the scenario has no description: best.toml's says only where its gains came from
    assert data["tune"]["seed"] == 3 and data["description"].startswith("gains from adaptarm tune (trial ")
    assert "the scenario tuned" not in data["description"]
    assert Path(out / "tune.db").read_bytes()[:15] == b"SQLite format 3"


def test_trials_on_a_local_dask_cluster_join_the_study(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg, out = _config(tmp_path), tmp_path / "out"
    out.mkdir()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        s = run_tune(cfg, out, 4, scheduler=cluster.scheduler_address)
    assert s["trials"] == 4 and len(_rows(out)) == 4
    s = run_tune(cfg, out, 1)  # and the local path continues that study
    assert s["trials"] == 5


def test_trials_whose_margin_is_gone_are_pruned_before_they_run(tmp_path):
    """With gains past the sampled-data margin every trial is refused by the margin check, before
    its run (a trial that ran and diverged would also end pruned: the reason tells them apart)."""
    text = SCENARIO.replace("t_final = 2.0\ndt = 0.002", 't_final = 2.0\ndt = 0.002\nmode = "sampled"\ncontrol_dt = 0.01')
    text = text.replace("[tune]\nseed = 3", "[tune]\nseed = 3\nparameters = [\"K_position\"]\nranges.K_position = [2000.0, 5000.0]")
    out = tmp_path / "out"
    out.mkdir()
    run_tune(_config(tmp_path, text), out, 3)
    rows = _rows(out)
    assert len(rows) == 3
    assert all(r["state"] == "pruned" and "sampled-data margin gone" in r["note"] for r in rows), rows


def test_progress_with_workers(tmp_path):
    """--workers 2: progress is reported while the workers run (from the study's finished trials),
    not only at the end, and reaches the number of trials."""
    cfg, out = _config(tmp_path), tmp_path / "w"
    out.mkdir()
    seen = []
    s = run_tune(cfg, out, 6, workers=2, progress=lambda done, total: seen.append((done, total)))
    assert s["added"] == 6 and len(seen) >= 2 and seen[-1] == (6, 6)  # workers take seconds to start: several reports
    assert all(total == 6 and 0 <= done <= 6 for done, total in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)  # never goes back
