"""The paper's controller as a Drake system, driving Drake's MultibodyPlant of the UR5 in a Diagram.

A Diagram of three Drake systems, run by Drake's own Simulator (extras ``drake`` and ``robots``):

* ``MultibodyPlant`` of the UR5 (example-robot-data's URDF, meshes removed), discrete at 1 ms, torque on its
  applied generalized force port;
* ``adaptarm.drake.AdaptiveController``: configs/ur5_circle.toml's controller and circle, sampled at 1 kHz,
  its weights the system's discrete state;
* a ``VectorLogSink`` of the plant's state and one of the tracking error (no Meshcat, no window).

Halfway through, a 2 kg payload is fixed to the tool by changing the payload body's inertia in the plant's
context, as a Drake user changes any parameter. Prints the rms tracking error before and after.

    python examples/drake_ur5.py [seconds]
"""

import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

import adaptarm as aa
from adaptarm.drake import controller_system
from adaptarm.robots.urdf import PAYLOAD_LINK, with_payload_link
from adaptarm.sim.drake_plant import load_drake_arm
from adaptarm.sim.mujoco_plant import frame_body, urdf_joints

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "ur5_circle.toml"


def build(scn, time_step: float = 1e-3):
    """``(diagram, plant, controller, state_log, error_log)``: the UR5 of ``scn`` in a MultibodyPlant, the
    scenario's controller as a Drake system, and two loggers, wired in one Diagram."""
    from pydrake.multibody.plant import MultibodyPlant

    arm = scn.plant
    link, offset = frame_body(arm)
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step))
    load_drake_arm(plant, with_payload_link(arm.model_urdf, link, offset), urdf_joints(arm), arm.gravity_vector)
    ctl = builder.AddSystem(controller_system(scn))
    builder.Connect(plant.get_state_output_port(), ctl.get_state_input_port())
    builder.Connect(ctl.get_tau_output_port(), plant.get_applied_generalized_force_input_port())
    dt = scn.config.solver.control_dt
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, dt)
    error_log = LogVectorOutput(ctl.GetOutputPort("tracking_error"), builder, dt)
    return builder.Build(), plant, ctl, state_log, error_log


def set_payload(plant, context, mass: float) -> None:
    """A point mass at the task frame: the payload body's spatial inertia in ``context`` (a plant parameter)."""
    from pydrake.multibody.tree import RotationalInertia, SpatialInertia

    body = plant.GetBodyByName(PAYLOAD_LINK)
    body.SetSpatialInertiaInBodyFrame(context, SpatialInertia.MakeFromCentralInertia(
        max(mass, 1e-9), np.zeros(3), RotationalInertia(0.0, 0.0, 0.0)))


def main(seconds: float = 10.0, payload_at: float | None = None, mass: float = 2.0) -> dict:
    cfg = aa.replace_fields(aa.load_config(CONFIG), {"solver.t_final": seconds, "events": []})
    scn = aa.build_scenario(cfg)
    diagram, plant, ctl, state_log, error_log = build(scn)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pc, scn.q0)
    plant.SetVelocities(pc, scn.qd0)
    simulator.Initialize()  # the controller's first sample, from this state
    t_load = seconds / 2 if payload_at is None else payload_at
    simulator.AdvanceTo(t_load)
    set_payload(plant, pc, mass)
    simulator.AdvanceTo(seconds)
    log = state_log.FindLog(root)
    elog = error_log.FindLog(root)
    t, e = elog.sample_times(), np.linalg.norm(elog.data()[:3], axis=0)  # the position part of e
    before, after = t < t_load, t >= t_load
    return {"t": log.sample_times(), "x": log.data().T, "e_t": t, "e": e,
            "rms_before": float(np.sqrt(np.mean(e[before] ** 2))), "rms_after": float(np.sqrt(np.mean(e[after] ** 2))),
            "weights": ctl.GetOutputPort("weights").Eval(ctl.GetMyContextFromRoot(root))}


if __name__ == "__main__":
    secs = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    r = main(secs)
    print(f"UR5 in Drake's MultibodyPlant, the paper's controller as a Drake system, {secs:g} s at 1 kHz:")
    print(f"  rms position error before the 2 kg payload {1e3 * r['rms_before']:.2f} mm,"
          f" after {1e3 * r['rms_after']:.2f} mm; |w| at the end {np.linalg.norm(r['weights']):.4g}")
