"""Every shipped implementation satisfies its contract (adaptarm.protocols).

``runtime_checkable`` protocols check that the members exist; the evaluations below check what
they return (a ControlOutput of the stated shapes, a reference's triple).
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptarm import protocols
from adaptarm.controllers import ComputedTorque, LewisNN, RBFTaskSpaceController, SlotineLi2Link, TaskSpacePD
from adaptarm.experiments import build_scenario, parse_config
from adaptarm.rbf import make_network
from adaptarm.references import Circle, PiecewisePolynomial, Polyline, Setpoint, Sines, quintic_path
from adaptarm.robots import Ge1997TwoLink, PlanarArm
from adaptarm.sim import ModelPlant
from adaptarm.sim.steppers import ZOH, CoSimRK4


def _controllers():
    arm = Ge1997TwoLink()
    nets = [make_network(2, 2, 2, nodes=3), make_network(2, 2, 4, nodes=3), make_network(2, 1, 2, nodes=3)]
    return [RBFTaskSpaceController(arm, *nets, K=10.0, Lambda=5.0), TaskSpacePD(arm, K=10.0, Lambda=5.0),
            ComputedTorque(arm, Kp=100.0, Kd=20.0), SlotineLi2Link(arm, K=10.0, Lambda=5.0, Gamma=1.0),
            LewisNN(arm, K=10.0, Lambda=5.0, nodes=5)]


@pytest.mark.parametrize("ctl", _controllers(), ids=lambda c: type(c).__name__)
def test_every_controller_is_a_controller_and_returns_a_control_output(ctl):
    assert isinstance(ctl, protocols.Controller)
    assert isinstance(ctl.kinematics, protocols.Kinematics)
    q, qd = np.array([0.1, 1.4]), np.array([0.2, -0.1])
    ref = (np.array([1.0, 1.0]), np.zeros(2), np.zeros(2))
    s = np.asarray(ctl.init_state(), dtype=float)
    out = ctl.evaluate(0.0, q, qd, ref, s)
    assert isinstance(out, protocols.ControlOutput)
    assert out.tau.shape == (ctl.n,) and out.Fx.shape == (ctl.m,) and out.dw.shape == s.shape
    assert np.all(np.isfinite(out.tau))


def test_every_robot_model_is_kinematics_and_every_plant_a_plant():
    arms = [Ge1997TwoLink(), PlanarArm(lengths=(0.5, 0.4), masses=(1.0, 1.0))]
    for arm in arms:
        assert isinstance(arm, protocols.Kinematics)
        assert isinstance(ModelPlant(arm), protocols.Plant)


def test_the_urdf_and_mujoco_plants_satisfy_the_protocols():
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from adaptarm.experiments.scenario import mujoco_plant

    cfg = parse_config({"name": "p", "robot": {"model": "urdf", "name": "ur5", "frame": "tool0"},
                        "initial": {"q": [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]},
                        "reference": {"type": "setpoint", "target": "start"},
                        "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
                        "solver": {"plant": "mujoco", "t_final": 0.01}})
    scn = build_scenario(cfg)
    assert isinstance(scn.plant, protocols.Kinematics)
    assert isinstance(mujoco_plant(scn), protocols.Plant)
    assert isinstance(scn.controller, protocols.Controller)


def test_both_steppers_are_steppers():
    assert isinstance(CoSimRK4(), protocols.Stepper)
    assert isinstance(ZOH(1e-3), protocols.Stepper)
    assert {CoSimRK4.mode, ZOH.mode} == {"continuous", "sampled"}


@pytest.mark.parametrize("ref", [Circle((1.0, 1.0), 0.2, np.pi), Setpoint((1.0, 1.0)), Polyline((0, 1), ((0, 0), (1, 1))),
                                 Sines((1.0, 1.0), ((0, 0.1, 2.0, 0.0),)),
                                 PiecewisePolynomial(*quintic_path([0, 1], [[0, 0], [1, 1]]))],
                         ids=lambda r: type(r).__name__)
def test_every_reference_kind_is_a_task_reference(ref):
    assert isinstance(ref, protocols.TaskReference)
    x, v, a = ref.evaluate(0.3)
    assert x.shape == v.shape == a.shape == (ref.dim,)
    form = ref.compiled_form()
    assert (form is None) == (ref.smoothness < 2)  # every smooth kind runs compiled
