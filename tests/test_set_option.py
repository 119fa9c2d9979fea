"""`--set FIELD=VALUE` on compare, sweep and tune (simulate's is in test_config_cli): dotted paths,
validated as in the file, repeatable, recorded in the results' configs; bad keys and values are one
line, exit 2."""

from pathlib import Path

import pytest

from adaptarm.cli import main
from adaptarm.results import load_result

ROOT = Path(__file__).resolve().parents[1]


def test_compare_set_changes_the_base(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", str(ROOT / "configs" / "compare_ge1997.toml"), "--out", str(out), "--quiet",
                 "--set", "solver.t_final=0.3", "--set", "events=[]"]) == 0
    files = sorted(out.glob("*.npz"))
    assert files
    for f in files:
        res = load_result(f)
        assert res.config["solver"]["t_final"] == 0.3 and res.config["events"] == []
        assert res.t[-1] == pytest.approx(0.3)


def test_sweep_set_changes_every_point(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'name = "s"\nbase = "{ROOT / "configs" / "ge1997_case2.toml"}"\n[sampling]\nmethod = "grid"\n'
                     '[[parameters]]\nfield = "controller.K"\nvalues = [5.0, 10.0]\n')
    out = tmp_path / "o"
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet", "--workers", "1",
                 "--set", "solver.t_final=0.2"]) == 0
    import csv

    rows = list(csv.DictReader((out / "results.csv").open()))
    assert sorted(float(r["controller.K"]) for r in rows) == [5.0, 10.0]
    assert all(float(r["t_final"]) == pytest.approx(0.2) for r in rows)  # every point ran the changed base


def test_tune_set(tmp_path):
    pytest.importorskip("optuna")
    out = tmp_path / "t"
    # one parameter in a narrow range: both trials complete whatever the sampler draws
    assert main(["tune", str(ROOT / "configs" / "ge1997_case2.toml"), "--trials", "2", "--out", str(out), "--quiet",
                 "--set", "solver.t_final=0.5", "--set", "events=[]", "--set", "tune.window=[0.2, 0.5]",
                 "--set", 'tune.parameters=["K_position"]', "--set", "tune.ranges={K_position = [8.0, 12.0]}"]) == 0
    best = (out / "best.toml").read_text()
    assert "t_final = 0.5" in best


@pytest.mark.parametrize("cmd,config", [("compare", "compare_ge1997.toml"), ("sweep", "sweep_ge1997_gains.toml"),
                                        ("tune", "ge1997_case2.toml")])
@pytest.mark.parametrize("item,field", [("controller.nosuch=1", "controller.nosuch"),
                                        ("solver.t_final=\"long\"", "solver.t_final"),
                                        ("no_equals_sign", "--set")])
def test_bad_set_is_one_line(tmp_path, capsys, cmd, config, item, field):
    argv = [cmd, str(ROOT / "configs" / config), "--out", str(tmp_path / "o"), "--set", item]
    if cmd == "tune":
        pytest.importorskip("optuna")
        argv += ["--trials", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("adaptarm: error:") and field in err[0], err
    assert not any((tmp_path / "o").glob("**/*.npz"))  # refused before anything ran


def test_every_command_takes_quiet(tmp_path, capsys):
    """--quiet is accepted by every command (scripts pass it everywhere); plot and export then print nothing."""
    from adaptarm.cli import build_parser, main

    sub = next(a for a in build_parser()._actions if a.dest == "command" or getattr(a, "choices", None))
    for name, parser in sub.choices.items():
        assert any("--quiet" in a.option_strings for a in parser._actions), name
    assert main(["export", str(ROOT / "configs" / "ge1997_case2.toml"), "--out", str(tmp_path / "c"), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
