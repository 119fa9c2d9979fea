"""Kinds plug in: the registered reference and plant kinds are the config's tags, the mode and
period are decided once from the plant kind's declaration, and a kind added from outside the
package is built through the same mechanism as the shipped ones."""

from __future__ import annotations

from typing import get_args

import numpy as np
import pytest

from adaptarm.experiments import parse_config
from adaptarm.experiments.config import ScenarioConfig, SolverConfig
from adaptarm.references import Reference, ReferenceContext, build_reference, reference_kind, reference_kinds
from adaptarm.sim.kinds import check_step, control_period, plant_kind, plant_kinds, run_mode


def test_registered_reference_kinds_are_the_configs_tags():
    union = get_args(ScenarioConfig.model_fields["reference"].annotation)
    tags = {get_args(c.model_fields["type"].annotation)[0] for c in union}
    assert tags == set(reference_kinds())


def test_registered_plant_kinds_are_the_configs_tags():
    assert set(get_args(SolverConfig.model_fields["plant"].annotation)) == set(plant_kinds())


@pytest.mark.parametrize("plant,mode,want", [("internal", None, "continuous"), ("internal", "sampled", "sampled"),
                                             ("mujoco", None, "sampled"), ("gym", None, "sampled")])
def test_the_mode_is_the_plant_kinds_default(plant, mode, want):
    s = SolverConfig(plant=plant, mode=mode, env="Pusher-v5" if plant == "gym" else None)
    assert run_mode(s) == want
    assert check_step(s) == (s.control_dt if want == "sampled" else s.dt)


def test_a_plant_with_its_own_rate_sets_the_period():
    class Env:
        control_dt = 0.05

    assert control_period(SolverConfig(plant="gym", env="Pusher-v5"), Env()) == 0.05
    assert control_period(SolverConfig(plant="mujoco", control_dt=0.002), Env()) == 0.002
    assert plant_kind("gym").own_rate and not plant_kind("mujoco").own_rate


def test_a_sampled_only_plant_refuses_continuous_mode_naming_the_plant():
    from adaptarm.errors import ConfigError

    d = {"name": "x", "robot": {"model": "ge1997_two_link"}, "initial": {"x": [1.0, 1.0]},
         "reference": {"type": "setpoint", "target": "start"}, "solver": {"plant": "mujoco", "mode": "continuous"}}
    with pytest.raises(ConfigError) as exc:
        parse_config(d)
    assert exc.value.field == "solver.mode" and "the mujoco plant runs in sampled-data mode only" in exc.value.message


def test_unknown_kinds_are_refused_in_one_line():
    from adaptarm.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown plant 'bullet'; known: internal"):
        plant_kind("bullet")

    class Cfg:
        type = "nosuch"

    with pytest.raises(ConfigError, match="unknown reference kind 'nosuch'"):
        build_reference(Cfg(), ReferenceContext(2, np.zeros(2), 2))


def test_a_reference_kind_from_outside_the_package_plugs_in(monkeypatch):
    import adaptarm.references.base as base

    monkeypatch.setattr(base, "_KINDS", dict(base._KINDS))  # this test's kind is gone after it

    class Ramp(Reference):
        smoothness = 2

        def __init__(self, x0, v):
            self.x0, self.v = np.asarray(x0, float), np.asarray(v, float)
            self.dim = self.x0.size

        def evaluate(self, t):
            return self.x0 + self.v * t, self.v.copy(), np.zeros(self.dim)

    @reference_kind("test_ramp")
    def build_ramp(cfg, ctx):
        return Ramp(ctx.x0, cfg.velocity)

    class Cfg:
        type = "test_ramp"
        velocity = [0.1, 0.0]

    ref = build_reference(Cfg(), ReferenceContext(2, np.array([1.0, 1.0]), 2))
    assert np.allclose(ref.evaluate(2.0)[0], [1.2, 1.0])
    assert ref.compiled_form() is None  # no compiled form declared: the numpy path, and the loop says why
    with pytest.raises(ValueError, match="registered twice"):
        reference_kind("test_ramp")(build_ramp)


def test_the_kernels_codes_are_the_compiled_layers_own_tables_covering_every_controller_choice():
    from adaptarm.compiled import spec
    from adaptarm.controllers.ge1997 import SATURATION, SWITCHING

    assert set(spec.SWITCHING_CODES) == set(SWITCHING) and set(spec.SATURATION_CODES) == set(SATURATION)
    assert sorted(spec.SWITCHING_CODES.values()) == [0, 1, 2] and spec.SATURATION_CODES["none"] == spec.SAT_NONE == 0


def test_every_plant_builder_takes_the_declared_arguments():
    import inspect

    for tag in plant_kinds():
        params = list(inspect.signature(plant_kind(tag).build).parameters)
        assert params[:3] == ["solver", "model", "robot_path"], (tag, params)


def test_the_sampled_loops_choice_is_one_function_and_its_fallback_is_stated():
    from adaptarm.compiled.select import choose_sampled_loop
    from adaptarm.experiments import build_scenario as build
    from adaptarm.experiments import run_scenario

    d = {"name": "s", "robot": {"model": "ge1997_two_link"}, "initial": {"x": [1.0, 1.0]},
         "reference": {"type": "setpoint", "target": "start"},
         "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
         "solver": {"mode": "sampled", "t_final": 0.05}}
    res = run_scenario(build(parse_config(d)))
    assert res.info["loop"] == "python" and "own plant's model has no compiled spatial chain" in res.info["loop_note"]

    class Stepping:
        compiled_io = object()

    why = choose_sampled_loop(Stepping(), None, None, None)
    assert why.backend == "numpy" and why.reason == "the controller's step runs no compiled spatial chain"


def test_registered_controller_kinds_are_the_configs_tags():
    from adaptarm.controllers.kinds import controller_kind_of, controller_kinds

    union = [get_args(a)[0] for a in get_args(ScenarioConfig.model_fields["controller"].annotation)]
    tags = {get_args(c.model_fields["type"].annotation)[0] for c in union}
    assert tags == set(controller_kinds())
    assert controller_kind_of("slotine_li").square_only and not controller_kind_of("ge1997").square_only
