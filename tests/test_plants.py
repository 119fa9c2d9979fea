"""`adaptarm plants`: one scenario on every plant, its tracking, the plants' dynamics against the robot model and the
closed loops' distance, measured — and a missing extra or a bad row named."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from adaptarm.errors import ConfigError

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from adaptarm.experiments import load_config, replace_fields  # noqa: E402
from adaptarm.experiments.plants import plants_table, run_plants  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_the_plant_table_of_the_ur5_circle(tmp_path):
    """The UR5 circle over 0.5 s (payload at 0.25 s) on the own plant, PyBullet and both Drake plants through the CLI:
    exit 0, one row each in plants.json and plants.md. The own plant and Drake's continuous one integrate the same
    flow (RK4 at 1 ms; RK3 at accuracy 1e-8): tool within 1e-6 mm (measured 1.6e-7 mm over 10 s); PyBullet and
    Drake's discrete plant are both semi-implicit Euler: each other's twin, and 0.01–1 mm from the RK4 loop
    (measured 0.15 mm over 10 s); every plant's D(q) and C q̇ + G within 1e-8 of the model's along the run
    (measured 1.6e-10: the URDF's printed digits)."""
    pytest.importorskip("pybullet")
    pytest.importorskip("pydrake")
    r = subprocess.run([sys.executable, "-m", "adaptarm", "plants", str(ROOT / "configs" / "ur5_circle.toml"),
                        "--plants", "own,pybullet,drake,drake-continuous", "--set", "solver.t_final=0.5",
                        "--set", "events=[{t = 0.25, payload = 2.0}]", "--set", "metrics.windows=[[0.0, 0.25], [0.25, 0.5]]",
                        "--out", str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {row["plant"]: row for row in json.loads((tmp_path / "plants.json").read_text())["rows"]}
    assert list(rows) == ["own", "pybullet", "drake", "drake-continuous"]
    assert all(row["status"] == "success" for row in rows.values())
    assert rows["drake-continuous"]["gap_tool"] < 1e-9
    assert 1e-5 < rows["pybullet"]["gap_tool"] < 1e-3
    assert abs(rows["pybullet"]["gap_tool"] - rows["drake"]["gap_tool"]) < 1e-12
    assert abs(rows["pybullet"]["rms_error"] - rows["drake"]["rms_error"]) < 1e-12
    for name in ("pybullet", "drake", "drake-continuous"):
        assert rows[name]["gap_D"] < 1e-8 and rows[name]["gap_bias"] < 1e-8
    assert rows["own"]["gap_D"] is None  # the model itself: nothing to measure (NaN, written as null)
    md = (tmp_path / "plants.md").read_text()
    assert md.count("\n| ") == 4 and "| own | RK4, 1 ms |" in md and "the model" in md
    assert "| drake | semi-implicit Euler (discrete), 1 ms |" in r.stdout


def test_a_missing_extra_is_a_row_and_a_bad_row_is_an_error(monkeypatch):
    """PyBullet not installed: its row says which extra, the others run; no row able to run is an error; an unknown
    row, an arm that is not a URDF or planar arm: one line each."""
    cfg = replace_fields(load_config(ROOT / "configs" / "ur5_circle.toml"), {"solver.t_final": 0.05, "events": []})
    monkeypatch.setitem(sys.modules, "pybullet", None)
    rows = run_plants(cfg, ["own", "pybullet"])
    assert rows[0]["status"] == "success" and "pip install 'adaptarm[pybullet]'" in rows[1]["skipped"]
    assert "not run: " in plants_table(rows, cfg.metrics.windows)
    from adaptarm.experiments.plants import check_rows_ran

    with pytest.raises(Exception, match="no plant could run"):
        check_rows_ran(run_plants(cfg, ["pybullet"]))
    with pytest.raises(ConfigError, match="--plants: unknown plant 'bullet'"):
        run_plants(cfg, ["bullet"])
    with pytest.raises(ConfigError, match="robot.model: the plant table takes a URDF or planar arm"):
        run_plants(load_config(ROOT / "configs" / "ge1997_case2.toml"))
