"""The config is one schema: file paths marked in it and resolved in one place, cross-field rules
checked when a config is made (so a sweep refuses a bad point before running any), union tags
derived from it."""

from __future__ import annotations

import pytest

from adaptarm.errors import ConfigError
from adaptarm.experiments import ge1997_config
from adaptarm.experiments.config import (
    FilePath,
    ScenarioConfig,
    _scenario_tags,
    parse_config,
    replace_fields,
    resolve_paths,
)
from adaptarm.experiments.sweep import SweepConfig


def _file_fields(model, prefix=""):
    """Dotted paths of every field whose annotation carries the FilePath marker (walked independently)."""
    import typing

    out = []
    for name, info in model.model_fields.items():
        ann = info.annotation
        metas = list(info.metadata)
        stack = [ann]
        while stack:
            a = stack.pop()
            if typing.get_origin(a) is typing.Annotated:
                metas += list(typing.get_args(a)[1:])
            stack += list(typing.get_args(a))
        if any(isinstance(m, FilePath) for m in metas):
            out.append(prefix + name)
        for a in [ann, *typing.get_args(ann)]:
            for b in [a, *typing.get_args(a)]:
                if isinstance(b, type) and hasattr(b, "model_fields") and b is not model:
                    out += _file_fields(b, f"{prefix}{name}.")
    return sorted(set(out))


def test_every_file_field_is_marked_and_resolved_relative_to_the_file(tmp_path):
    marked = _file_fields(ScenarioConfig)
    assert {"robot.path", "solver.mjcf"} <= set(marked)
    assert any(p.endswith("samples_from") for p in marked)
    d = {"robot": {"model": "urdf", "path": "arm/a.urdf"}, "solver": {"mjcf": "/abs/m.xml"},
         "controller": {"networks": {"C": {"samples_from": "run.npz"}}}, "name": "rel/not/a/path"}
    out = resolve_paths(d, tmp_path)
    assert out["robot"]["path"] == str(tmp_path / "arm/a.urdf")
    assert out["solver"]["mjcf"] == "/abs/m.xml"  # absolute paths are left alone
    assert out["controller"]["networks"]["C"]["samples_from"] == str(tmp_path / "run.npz")
    assert out["name"] == "rel/not/a/path"  # only marked fields are paths
    assert resolve_paths({"base": "b.toml"}, tmp_path, SweepConfig)["base"] == str(tmp_path / "b.toml")


def test_union_tags_are_derived_from_the_schema():
    tags = _scenario_tags()
    assert {"ge1997_two_link", "planar", "urdf", "circle", "setpoint", "polyline", "ge1997", "pd", "computed_torque",
            "slotine_li", "lewis_nn"} <= tags
    # an error inside a union branch names the field without the branch's tag
    with pytest.raises(ConfigError) as e:
        replace_fields(ge1997_config(2), {"reference.radius": -1.0})
    assert e.value.field == "reference.radius"


@pytest.mark.parametrize("changes,field", [
    ({"solver.dt": 20.0}, "solver.dt"),
    ({"metrics.windows": [[4.0, 2.0]]}, "metrics.windows.0"),
    ({"controller.switching": "tanh", "controller.boundary_layer": 0.0}, "controller.boundary_layer"),
    ({"faults.delay": 1e-4}, "faults.delay"),
    ({"solver.plant": "mujoco", "solver.mode": "continuous"}, "solver.mode"),
    ({"solver.mjcf": "arm.xml"}, "solver.mjcf"),
    ({"solver.armature": 0.1}, "solver.armature"),
])
def test_cross_field_rules_refuse_when_the_config_is_made(changes, field):
    with pytest.raises(ConfigError) as e:
        replace_fields(ge1997_config(2), changes)
    assert e.value.field == field


def test_a_sweep_records_a_point_breaking_a_rule_as_invalid_without_building_it(tmp_path, monkeypatch):
    from adaptarm.experiments import scenario, sweep

    def never(*a, **k):  # the rule is the schema's: the scenario is never built
        raise AssertionError("built a scenario for an invalid point")

    monkeypatch.setattr(scenario, "build_scenario", never)
    base = ge1997_config(2, t_final=0.05).model_dump(mode="json")
    rec = sweep.run_point(base, {"faults.delay": 1e-4}, runs_dir=str(tmp_path))
    assert rec["status"] == "invalid" and "faults.delay" in rec["message"]
    assert (tmp_path / f"{rec['id']}.json").is_file()


def test_a_valid_config_still_parses():
    cfg = parse_config(ge1997_config(2).model_dump(mode="json"))
    assert cfg.solver.t_final == 10.0
