"""An honest verdict: metrics.tolerance and the tracking verdict in metrics.json and on the summary
line, `simulate --strict`, and the warnings a wrong-looking start draws."""

import json
from pathlib import Path

import numpy as np
import pytest

from adaptarm.cli import main
from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario
from adaptarm.results import tracking_verdict

ROOT = Path(__file__).resolve().parents[1]
CASE2 = ROOT / "configs" / "ge1997_case2.toml"


def test_verdict_is_the_rms_after_settling(tmp_path):
    cfg = replace_fields(load_config(CASE2), {"solver.t_final": 2.0})
    res = run_scenario(build_scenario(cfg))
    v = tracking_verdict(res, position=0.01, settle=1.0)
    late = res.t >= 1.0
    e = res.signals["x_d"][late] - res.signals["x"][late]
    assert v["rms_position_after_settle"] == pytest.approx(np.sqrt(np.mean(np.sum(e ** 2, axis=1))), rel=1e-12)
    tight = tracking_verdict(res, position=0.5 * v["rms_position_after_settle"])
    loose = tracking_verdict(res, position=2.0 * v["rms_position_after_settle"])
    assert tight["tracking"] == "missed" and "m >" in tight["tracking_detail"] and loose["tracking"] == "ok"
    assert tracking_verdict(res, settle=5.0)["tracking"] == "n/a"  # nothing recorded after the settling time


def test_pose_verdict_judges_the_orientation_rows():
    pytest.importorskip("pinocchio")
    cfg = replace_fields(load_config(ROOT / "configs" / "planar3_circle.toml"), {"solver.t_final": 1.5})
    res = run_scenario(build_scenario(cfg))
    v = tracking_verdict(res, position=10.0, orientation=1e-9, settle=0.5)
    assert v["tracking"] == "missed" and "rad >" in v["tracking_detail"] and "m >" not in v["tracking_detail"]
    assert v["rms_orientation_after_settle"] > 0


def test_strict_exit_code_and_metrics_json(tmp_path, capsys):
    out = tmp_path / "a"
    base = ["simulate", str(CASE2), "--set", "solver.t_final=2.0", "--quiet", "--no-figures"]
    assert main(base + ["--out", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    m = json.loads((out / "metrics.json").read_text())["cases"]["ge1997_case2"]
    assert m["tolerance_position"] == 0.01 and m["settle_time"] == 1.0
    expected = "tracking ok" if m["tracking"] == "ok" else f"tracking {m['tracking_detail']}"
    assert line.endswith(f"[success, {expected}]"), line
    strict = base + ["--set", "metrics.tolerance.position=1e-6", "--strict", "--out", str(tmp_path / "b")]
    assert main(strict) == 3
    captured = capsys.readouterr()
    assert "[success, tracking" in captured.out and "m > 1e-06 m" in captured.out
    assert captured.err.strip().splitlines()[-1].startswith("adaptarm: --strict:")
    assert (tmp_path / "b" / "metrics.json").is_file()  # nothing lost: the results are written first
    assert main(base + ["--set", "metrics.tolerance.position=1e-6", "--out", str(tmp_path / "c")]) == 0  # not asked


def test_a_start_in_degrees_warns_and_strict_refuses(tmp_path, capsys):
    text = CASE2.read_text().replace("x = [1.0, 1.0]", "q = [0.0, 90.0]")
    cfg = tmp_path / "deg.toml"
    cfg.write_text(text)
    argv = ["simulate", str(cfg), "--set", "solver.t_final=0.2", "--quiet", "--no-figures"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "adaptarm: warning: initial.q: the networks' Gaussians are ≈ 0 at the start" in err
    assert main(argv + ["--strict", "--out", str(tmp_path / "b")]) == 3


def test_start_outside_the_joint_limits_is_named():
    pytest.importorskip("pinocchio")
    from adaptarm.experiments.scenario import StartWarning

    cfg = replace_fields(load_config(ROOT / "configs" / "panda_circle.toml"),
                         {"initial.q": [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785], "reference.check_reach": False})
    with pytest.warns(StartWarning, match=r"initial.q: panda_joint4 = 0.5 is outside its limits \[-3.07"):
        scn = build_scenario(cfg)
    assert len(scn.warnings) == 1


@pytest.mark.parametrize("value", ["-1", "abc", "[0.01, 0.02]", "0"])
def test_bad_tolerance_is_one_line(tmp_path, capsys, value):
    argv = ["simulate", str(CASE2), "--set", f"metrics.tolerance.position={value}", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("adaptarm: error: metrics.tolerance.position")
