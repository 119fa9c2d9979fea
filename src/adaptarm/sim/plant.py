r"""Plants as an interface: what the sampled-data loop (:class:`~adaptarm.sim.steppers.ZOH`) drives.

A *plant* is anything that can be reset to a joint state, advanced by one control period under a
held torque, and asked for its joint state — the project's own robot models
(:class:`ModelPlant`), MuJoCo (:class:`~adaptarm.sim.mujoco_plant.MujocoPlant`), a Gymnasium
environment (:class:`~adaptarm.sim.gym_plant.GymPlant`) or a user's own class. The protocol is
:class:`adaptarm.protocols.Plant` (re-exported here); nothing else is required. Optional members:

* ``set_payload(mass, inertia=0.0)`` — for payload events;
* ``applied_torque`` — the torque the actuators really applied in the last period (after their
  limits), recorded as ``tau`` and compared with the command to report saturation;
* ``control_dt`` — the period the plant imposes (a Gymnasium env's ``frame_skip × timestep``).

:func:`~adaptarm.sim.simulate` with ``mode = "sampled"`` runs the controller at ``control_dt``
under a zero-order hold on any of them (:mod:`adaptarm.sim.steppers`); a robot model (anything
with ``forward_dynamics`` and ``mass_matrix``, :func:`is_robot_model`) is wrapped in
:class:`ModelPlant` for it.
"""

from __future__ import annotations

import numpy as np

from .._checks import finite_array
from ..errors import ConfigError
from ..protocols import Plant
from .integrators import rk4_step
from .kinds import PlantKind, register_plant_kind

__all__ = ["Plant", "ModelPlant", "is_robot_model", "model_physics_dt", "build_model_plant"]


def is_robot_model(obj) -> bool:
    """Whether ``obj`` is a robot model the continuous co-simulation can integrate."""
    return hasattr(obj, "forward_dynamics") and hasattr(obj, "mass_matrix")


class ModelPlant:
    """A :class:`~adaptarm.robots.RobotModel` as a plant: RK4 sub-steps of ``physics_dt`` under the
    held torque, ``q̈`` from the model's ``forward_dynamics`` (Pinocchio's ABA for URDF arms).

    Payload events replace the model by ``model.with_payload(mass)``.
    """

    def __init__(self, model, physics_dt: float = 1e-3):
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
        self.model = model
        self.n_joints = int(model.n_joints)
        self.physics_dt = float(physics_dt)
        self._y = np.zeros(2 * self.n_joints)

    @property
    def payload(self) -> float:
        return float(getattr(self.model, "payload", 0.0))

    def set_payload(self, mass: float, inertia: float = 0.0) -> None:
        """The model's own ``with_payload`` (its payload inertia, if any, is kept)."""
        self.model = self.model.with_payload(float(mass))

    def reset(self, q0, qd0) -> None:
        n = self.n_joints
        self._y = np.concatenate([finite_array("q0", q0, (n,)), finite_array("qd0", qd0, (n,))])

    def state(self):
        n = self.n_joints
        return self._y[:n].copy(), self._y[n:].copy()

    def advance(self, tau, dt: float) -> None:
        n, model = self.n_joints, self.model
        tau = np.asarray(tau, dtype=float)
        steps = max(1, int(round(dt / self.physics_dt)))
        h = dt / steps
        y = self._y

        def f(_t, yy):
            return np.concatenate([yy[n:], model.forward_dynamics(yy[:n], yy[n:], tau)])

        for _ in range(steps):
            y = rk4_step(f, 0.0, y, h)
        self._y = y

    # ------------------------------------------------------------ the compiled sampled loop's side
    def compiled_problem(self) -> str:
        """Why the compiled sampled loop cannot step this plant ("" when it can): its model is not a
        spatial chain (a URDF arm through Pinocchio) the kernels know."""
        from ..compiled.chain_spatial import from_robot

        chain, why = from_robot(self.model)
        return "" if chain is not None else f"the own plant's model has no compiled spatial chain ({why})"

    def compiled_chain(self):
        """The model's spatial chain in its current payload epoch (:mod:`adaptarm.compiled.chain_spatial`)."""
        from ..compiled.chain_spatial import from_robot

        return from_robot(self.model)[0]

    def compiled_io(self, control_dt: float):
        """What the compiled sampled loop drives this plant with (:class:`~adaptarm.compiled.loop_sampled.ModelIO`):
        the plant's state array itself (advanced in place by the kernel, as :meth:`advance` would), the RK4
        sub-steps of one control period (``advance``'s count) and their work."""
        from ..compiled.chain_spatial import work_arrays
        from ..compiled.loop_sampled import ModelIO

        n = self.n_joints
        self._y = np.ascontiguousarray(self._y, dtype=np.float64)
        steps = max(1, int(round(control_dt / self.physics_dt)))
        return ModelIO(self._y, steps, work_arrays(n), np.zeros((8, 2 * n)), np.zeros((2, n, n)))


def model_physics_dt(dt: float, control_dt: float | None, physics_dt: float | None = None) -> float:
    """The RK4 sub-step of a :class:`ModelPlant`: ``physics_dt`` if given, else the smaller of the
    solver's step and the control period (so a period shorter than dt is not one coarse step)."""
    if physics_dt is not None:
        return float(physics_dt)
    return float(min(dt, control_dt)) if control_dt is not None else float(dt)


def build_model_plant(solver, model, robot_path=None) -> ModelPlant:
    """The robot model as its own sampled plant (RK4 sub-steps, :func:`model_physics_dt`)."""
    return ModelPlant(model, physics_dt=model_physics_dt(solver.dt, solver.control_dt, solver.physics_dt))


register_plant_kind(PlantKind(
    "internal", "the robot model itself: co-simulated with the controller, or RK4 sub-steps under a held torque",
    build=build_model_plant))


def __getattr__(name):  # the old home of simulate_sampled (0.2.0.dev0), one minor version more
    if name == "simulate_sampled":
        import warnings

        from .simulate import simulate_sampled

        warnings.warn("adaptarm.sim.plant.simulate_sampled moved to adaptarm.sim.simulate_sampled", DeprecationWarning,
                      stacklevel=2)
        return simulate_sampled
    raise AttributeError(name)
