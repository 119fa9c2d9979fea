"""Config validation and the CLI: every user mistake is a one-line error naming the field, exit 2."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, ge1997_config_dict, load_config

ROOT = Path(__file__).resolve().parents[1]
CASE1 = (ROOT / "configs" / "ge1997_case1.toml").read_text()
CASE2 = (ROOT / "configs" / "ge1997_case2.toml").read_text()


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "adaptarm", *args], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.mark.parametrize("case", [1, 2])
def test_shipped_configs_are_the_papers_study(case):
    with open(ROOT / "configs" / f"ge1997_case{case}.toml", "rb") as fh:
        shipped = tomllib.load(fh)
    assert load_config(ROOT / "configs" / f"ge1997_case{case}.toml").model_dump() == \
        load_config_from(ge1997_config_dict(case)).model_dump()
    assert shipped["controller"]["adapt"] is (case == 2)


def load_config_from(d):
    from adaptarm.experiments import parse_config
    return parse_config(d)


BAD = [
    # (base, old, new, field named, build stage?)
    (CASE1, "ks = 0.0", "ks = 0.0\nfoo = 1", "controller.foo", False),
    (CASE1, "K = 10.0", 'K = "ten"', "controller.K", False),
    (CASE2, "Gamma = 0.02", "Gamma = -0.02", "controller.Gamma", False),
    (CASE1, "K = 10.0", "K = [[10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 10.0]]", "controller.K", True),
    (CASE1, "K = 10.0", "K = [[1.0, 2.0], [2.0, 1.0]]", "controller.K", True),
    (CASE1, "Lambda = 5.0", "Lambda = -5.0", "controller.Lambda", True),
    (CASE2, "Q = 0.1", "Q = [0.1, 0.1, 0.1]", "controller.Q", True),
    (CASE1, "ks = 0.0", "ks = -1.0", "controller.ks", False),
    (CASE1, "dt = 0.001", "dt = 0.0", "solver.dt", False),
    (CASE1, "dt = 0.001", "dt = -0.001", "solver.dt", False),
    (CASE1, "t_final = 10.0", "t_final = -1.0", "solver.t_final", False),
    (CASE1, "t_final = 10.0", "t_final = inf", "solver.t_final", False),
    (CASE1, "radius = 0.2", "radius = nan", "reference.radius", False),
    (CASE1, 'model = "ge1997_two_link"', 'model = "scara"', "robot", False),
    (CASE1, 'layout = "paper"\nnodes = 200', 'layout = "spiral"\nnodes = 200', "controller.networks.C.layout", False),
    (CASE1, "x = [1.0, 1.0]", "x = [3.0, 1.0]", "initial.x", True),
    (CASE1, "center = [1.0, 1.0]", "center = [1.0, 1.0, 1.0]", "reference.center", True),
]


@pytest.mark.parametrize("base,old,new,field,at_build", BAD, ids=[f"{i}-{b[3]}" for i, b in enumerate(BAD)])  # plain ids: a node id can be passed back
def test_bad_config_names_the_field(tmp_path, base, old, new, field, at_build):
    assert old in base
    p = tmp_path / "bad.toml"
    p.write_text(base.replace(old, new, 1))
    with pytest.raises(ConfigError) as exc:
        build_scenario(load_config(p))
    assert exc.value.field == field or exc.value.field.startswith(field), str(exc.value)


def test_cli_bad_config_is_one_line_exit_2(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(CASE1.replace("K = 10.0", "K = [[1.0, 2.0], [2.0, 1.0]]"))
    out = tmp_path / "out"
    r = run_cli("simulate", str(p), "--out", str(out))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "controller.K" in lines[0] and "positive definite" in lines[0]


@pytest.mark.parametrize("content,needle", [(None, "no such config"), ("a = [1,", "not valid TOML"), (b"\xff\xfe\x00", "not valid TOML")],
                         ids=["missing", "broken-toml", "binary"])
def test_cli_unreadable_or_non_toml(tmp_path, content, needle):
    p = tmp_path / "c.toml"
    if isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        p.write_text(content)
    r = run_cli("simulate", str(p), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = run_cli("simulate", str(tmp_path), "--out", str(tmp_path / "o"))  # a directory
    assert r.returncode == 2 and "cannot read" in r.stderr


def test_cli_help_everywhere():
    for args in ([], ["reproduce"], ["simulate"]):
        r = run_cli(*args, "--help")
        assert r.returncode == 0 and "usage: adaptarm" in r.stdout


def test_cli_simulate_writes_result_metrics_figures(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(CASE2.replace("t_final = 10.0", "t_final = 0.5").replace("[[0.0, 4.0], [4.0, 10.0]]", "[[0.0, 0.25], [0.25, 0.5]]"))
    out = tmp_path / "out"
    r = run_cli("simulate", str(p), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    case = m["cases"]["ge1997_case2"]
    for key in ("rms_error", "max_error_after_1s", "final_error", "rms_error_0_0p25", "gx_final_relative_error", "max_torque"):
        assert key in case
    assert len(case["max_torque"]) == 2
    assert (out / "result.npz").is_file() and (out / "position.png").is_file() and (out / "norm_G.png").is_file()


def test_cli_reproduce_short_horizon(tmp_path):
    out = tmp_path / "rep"
    r = run_cli("reproduce", "ge1997", "--out", str(out), "--t-final", "1.0", "--quiet")
    assert r.returncode == 0, r.stderr
    for i in range(2, 11):
        assert (out / f"fig{i:02d}.png").stat().st_size > 10_000
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["cases"]) == {"nonadaptive", "adaptive"}
    for case in m["cases"].values():
        assert {"rms_error", "max_error_after_1s", "final_error", "rms_error_0_4", "rms_error_4_10",
                "gx_final_relative_error", "max_torque"} <= set(case)
        assert case["rms_error_4_10"] is None  # the window lies beyond a 1 s horizon: null, not a number
    assert m["cases"]["adaptive"]["rms_error"] < m["cases"]["nonadaptive"]["rms_error"]
    assert "rms 4–10 s n/a m" in r.stdout and "nan" not in r.stdout  # the console says what metrics.json says
    # the summary names every file it wrote, and only those
    on_disk = sorted(p.name for p in out.iterdir())
    assert m["files"] == on_disk and f"wrote {len(on_disk)} files to {out}: {', '.join(on_disk)}" in r.stdout


def test_cli_reproduce_adds_the_composite_case(tmp_path):
    """--learning composite: a third case, Case 2 with composite learning, with its learned-model entry and
    figure; Cases 1 and 2 are unchanged by it."""
    out = tmp_path / "rep"
    r = run_cli("reproduce", "ge1997", "--out", str(out), "--t-final", "0.5", "--quiet", "--learning", "composite")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["cases"]) == {"nonadaptive", "adaptive", "composite"} and m["learning"] == "composite"
    assert set(m["cases"]["composite"]["learned"]["model_error_last_2s"]) == {"D", "C", "G", "Cv"}
    assert (out / "learned_composite.png").stat().st_size > 10_000 and (out / "composite.npz").is_file()
    assert m["cases"]["composite"]["rms_error"] != m["cases"]["adaptive"]["rms_error"]


def test_cli_version_no_figures_and_exit_codes_in_help(tmp_path):
    from adaptarm import __version__

    r = run_cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"adaptarm {__version__}"
    assert "exit codes" in run_cli("--help").stdout
    out = tmp_path / "nofig"
    r = run_cli("reproduce", "ge1997", "--out", str(out), "--t-final", "0.2", "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    assert (out / "metrics.json").is_file() and not list(out.glob("*.png"))
    cmp_file = ROOT / "configs" / "compare_ge1997.toml"
    r = run_cli("simulate", str(cmp_file), "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "is a comparison file" in r.stderr and "adaptarm compare" in r.stderr


def test_cli_reproduce_bad_arguments(tmp_path):
    r = run_cli("reproduce", "ge1997", "--out", str(tmp_path / "x"), "--dt", "-1")
    assert r.returncode == 2 and "--dt" in r.stderr and "Traceback" not in r.stderr
    f = tmp_path / "file"
    f.write_text("")
    r = run_cli("reproduce", "ge1997", "--out", str(f))
    assert r.returncode == 2 and "not a directory" in r.stderr
    r = run_cli("reproduce", "nope", "--out", str(tmp_path / "x"))
    assert r.returncode == 2


def test_cli_plot_redraws_a_saved_result(tmp_path):
    out = tmp_path / "rep"
    assert run_cli("reproduce", "ge1997", "--out", str(out), "--t-final", "0.2", "--quiet", "--no-figures").returncode == 0
    r = run_cli("plot", str(out / "adaptive.npz"), "--out", str(tmp_path / "fig"))
    assert r.returncode == 0, r.stderr
    made = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert {"position.png", "velocity.png", "torques.png", "norm_D.png"} <= set(made)
    assert all((tmp_path / "fig" / m).stat().st_size > 10_000 for m in made)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    r = run_cli("plot", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "fig2"))
    assert r.returncode == 2 and "unreadable" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("kind,key", [("scenario", "robot"), ("sweep", "parameters"), ("comparison", "controllers")])
def test_cli_schema_is_the_validators_json_schema(kind, key):
    r = run_cli("schema", kind)
    assert r.returncode == 0, r.stderr
    schema = json.loads(r.stdout)
    assert key in schema["properties"] and key in schema.get("required", [])
    assert "description" in schema["properties"]["name"]  # editors show the key's meaning


def test_cli_schema_markdown_is_the_docs_reference():
    from adaptarm.experiments.configdoc import config_reference

    r = run_cli("schema", "--markdown")
    assert r.returncode == 0, r.stderr
    assert r.stdout == config_reference() and "| `tau_max` |" in r.stdout


def test_replace_fields_gives_a_validated_copy():
    import adaptarm as aa

    cfg = aa.load_config(ROOT / "configs" / "ge1997_case2.toml")
    with pytest.raises(Exception):  # loaded configs are frozen
        cfg.controller.K = 20.0
    new = aa.replace_fields(cfg, {"controller.K": 20.0, "controller.networks.G.sigma2": 4.0}, name="stiffer")
    assert (new.controller.K, new.controller.networks.G.sigma2, new.name) == (20.0, 4.0, "stiffer")
    assert (cfg.controller.K, cfg.controller.networks.G.sigma2, cfg.name) == (10.0, 10.0, "ge1997_case2")
    assert new.model_dump(exclude={"controller", "name"}) == cfg.model_dump(exclude={"controller", "name"})
    pd = aa.replace_fields(cfg, {"controller": {"type": "pd", "K": 5.0}})
    assert pd.controller.type == "pd" and pd.controller.K == 5.0
    with pytest.raises(aa.ConfigError, match=r"^controller\.K: ") as exc:
        aa.replace_fields(cfg, {"controller.K": "stiff"})
    assert exc.value.field == "controller.K"
    with pytest.raises(aa.ConfigError, match="does not name a field"):
        aa.replace_fields(cfg, {"controler.K": 1.0})
    with pytest.raises(aa.ConfigError, match=r"solver\.dt"):
        aa.replace_fields(cfg, {"solver.dt": -1.0})


def test_simulate_set_changes_fields_and_refuses_bad_ones_in_one_line(tmp_path):
    import json as _json

    cfg = ROOT / "configs" / "ge1997_case2.toml"
    r = run_cli("simulate", str(cfg), "--out", str(tmp_path / "a"), "--no-figures", "--quiet",
                "--set", "solver.t_final=0.5", "--set", "controller.K=20", "--set", "name=\"k20\"")
    assert r.returncode == 0, r.stderr
    m = _json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert list(m["cases"]) == ["k20"] and m["cases"]["k20"]["t_final"] == 0.5
    for bad, needle in (("controller.K=\"10\"", "controller.K"), ("controller.nope=1", "controller.nope"),
                        ("controller.K", "FIELD=VALUE")):
        r = run_cli("simulate", str(cfg), "--out", str(tmp_path / "b"), "--quiet", "--set", bad)
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, (bad, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1
