"""``adaptarm compare`` and ``adaptarm stress`` end to end (headless), asserting their results."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "adaptarm", *args], capture_output=True, text=True, timeout=900)


def test_compare_all_controllers_on_the_papers_study(tmp_path):
    """The shipped comparison on a 5 s horizon (payload at 4 s): every controller runs; the paper's
    adaptive controller beats PD by far; computed torque with the payload-free model is hurt by
    the payload while the adaptive ones are not."""
    base = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", "t_final = 5.0")
    base = base.replace("[[0.0, 4.0], [4.0, 10.0]]", "[[0.0, 4.0], [4.0, 5.0]]")
    (tmp_path / "ge1997_case2.toml").write_text(base)
    (tmp_path / "cmp.toml").write_text((ROOT / "configs" / "compare_ge1997.toml").read_text())
    out = tmp_path / "out"
    r = run_cli("compare", str(tmp_path / "cmp.toml"), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    with open(out / "comparison.csv") as fh:
        rows = {row["controller"]: row for row in csv.DictReader(fh)}
    assert set(rows) == {"ge1997_adaptive", "ge1997_emod", "pd", "computed_torque", "slotine_li", "lewis_nn"}
    assert all(row["status"] == "success" for row in rows.values())
    err = {k: float(v["rms_error_after_change"]) for k, v in rows.items()}
    assert err["ge1997_adaptive"] < 0.05 * err["pd"]
    assert err["ge1997_adaptive"] < err["computed_torque"]
    assert err["slotine_li"] < err["computed_torque"]
    for k in ("rms_error", "max_error", "rms_torque", "peak_torque"):
        assert float(rows["pd"][k]) > 0
    # the learned model's error (last 2 s): recorded for the networks of the paper's controller, NaN for PD
    assert 0.3 < float(rows["ge1997_adaptive"]["model_error_D"]) < 1.0 and float(rows["ge1997_adaptive"]["model_error_G"]) < 0.2
    assert rows["pd"]["model_error_D"] == "nan"
    # Slotine–Li's learned model is its parameters through the arm's structure; the payload (0.5 kg at 4 s) is read
    # off each learned Ĝ_x: detected, with the right sign, by both adaptive laws; no estimate for PD
    assert np.isfinite(float(rows["slotine_li"]["model_error_D"]))
    for k in ("ge1997_adaptive", "slotine_li"):
        assert 0.1 < float(rows[k]["payload_estimate"]) < 1.0, (k, rows[k]["payload_estimate"])
    assert rows["pd"]["payload_estimate"] == "nan"
    assert (out / "compare_error_torque.png").is_file() and (out / "compare_path.png").is_file()
    assert (out / "slotine_li.npz").is_file()


def test_compare_bad_file(tmp_path):
    (tmp_path / "b.toml").write_text('name = "x"\nbase = "nope.toml"\n[controllers.a]\n')
    r = run_cli("compare", str(tmp_path / "b.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "no such config" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "ge1997_case2.toml").write_text((ROOT / "configs" / "ge1997_case2.toml").read_text())
    (tmp_path / "c.toml").write_text('name = "x"\nbase = "ge1997_case2.toml"\n[controllers.a]\ntype = "pd"\nK = -1.0\n')
    r = run_cli("compare", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"))
    # refused when the comparison file is read, naming the comparison's own field
    assert r.returncode == 2 and r.stderr.strip() == "adaptarm: error: controllers.a.K: must be > 0, got -1", r.stderr


def test_compare_refuses_an_inapplicable_controller_before_running(tmp_path):
    (tmp_path / "planar3_circle.toml").write_text((ROOT / "configs" / "planar3_circle.toml").read_text())
    (tmp_path / "c.toml").write_text('name = "x"\nbase = "planar3_circle.toml"\n[controllers.paper]\n'
                                     '[controllers.sl]\ntype = "slotine_li"\n')
    r = run_cli("compare", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "controllers.sl" in r.stderr and "2-link" in r.stderr
    assert not (tmp_path / "o" / "paper.npz").exists()  # nothing ran


def test_stress_suite(tmp_path):
    """The whole seeded suite: every case meets its stated criterion, stopped runs keep their data."""
    r = run_cli("stress", "--out", str(tmp_path), "--quiet")
    summary = json.loads((tmp_path / "stress.json").read_text())
    failed = [(c["name"], c["metrics"]) for c in summary["cases"] if not c["passed"]]
    assert r.returncode == 0 and not failed, failed
    cases = {c["name"]: c for c in summary["cases"]}
    assert cases["noise_600s_plain"]["metrics"]["final_weight_norm"] > 2 * cases["noise_600s_sigma"]["metrics"]["final_weight_norm"]
    assert cases["divergence"]["status"] in ("diverged", "nonfinite", "failed") and cases["divergence"]["message"]
    # wind-up: plain adaptation's weights reach the hundreds, the saturation-aware laws' stay near their start
    plain = cases["windup_plain"]["metrics"]
    for aware in ("windup_conditional", "windup_augmented"):
        m = cases[aware]["metrics"]
        assert m["max_weight_norm"] < plain["max_weight_norm"] / 20
        assert m["rms_error_5_20"] <= cases["windup_off"]["metrics"]["rms_error_5_20"] < plain["rms_error_5_20"]
    for c in summary["cases"]:
        assert (tmp_path / f"{c['name']}.npz").is_file()
