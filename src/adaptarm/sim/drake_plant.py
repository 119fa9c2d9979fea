r"""Drake's MultibodyPlant as the plant (extra ``drake``): ``solver.plant = "drake"``.

:class:`DrakePlant` parses the robot model's own URDF (meshes removed, locked joints fixed, with a
link ``adaptarm_payload`` fixed at the task frame, as for PyBullet) into a ``MultibodyPlant`` and runs
it alone under Drake's ``Simulator`` as the plant of the sampled-data loop: ``reset``,
``advance(τ, T)`` (τ held on the plant's *applied generalized force* input over ``T``), ``state``.

Time (``solver.drake_time``):

* ``"discrete"`` (the default): ``MultibodyPlant(time_step = solver.physics_dt)``, 1 ms unless set —
  Drake's discrete solver (SAP); with no contact its update is the semi-implicit Euler step
  :math:`v_{k+1} = v_k + h\,M^{-1}(\tau - C v_k - G)`, :math:`q_{k+1} = q_k + h\,v_{k+1}` (the
  MuJoCo and PyBullet plants' integrator). The control period must be a whole number of steps.
* ``"continuous"``: ``MultibodyPlant(time_step = 0)``, integrated by the Simulator's error-controlled
  third-order Runge–Kutta (``runge_kutta3``), accuracy ``solver.rtol``, steps at most ``physics_dt``.

Torque goes in through the applied generalized force port, so no actuator, transmission or effort limit
of the URDF is needed or applied (the loop's ``faults.tau_max`` saturates as on every plant); joint
position limits of the URDF are kept (Drake's discrete solver enforces them as constraints; the
continuous plant does not). Payload events set the ``adaptarm_payload`` body's mass and rotational
inertia as context parameters (``SetSpatialInertiaInBodyFrame``), so the mass sits exactly at the
frame, as in the robot model.

``mass_matrix``, ``bias`` (``CalcMassMatrix``, ``CalcBiasTerm`` − ``CalcGravityGeneralizedForces``),
``find_frame`` and ``frame_kinematics`` (``CalcPointsPositions``, ``CalcJacobianTranslationalVelocity``)
are what the pre-run consistency check compares with the robot model and the tests with Pinocchio.
The controller as a Drake system for a user's own Diagram is :mod:`adaptarm.drake`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, MissingExtraError
from ..robots.urdf import PAYLOAD_LINK, with_payload_link
from .kinds import PlantKind, register_plant_kind, whole_steps

__all__ = ["DrakePlant", "build_drake_plant", "drake_modules", "load_drake_arm", "TIMES"]

#: the two ways Drake's MultibodyPlant advances (``solver.drake_time``)
TIMES = ("discrete", "continuous")


def drake_modules():
    """pydrake's modules this project uses, or :class:`MissingExtraError` naming the extra."""
    try:
        from pydrake.math import RigidTransform
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.multibody.tree import JacobianWrtVariable, RotationalInertia, SpatialInertia
        from pydrake.systems.analysis import Simulator
    except ImportError:
        raise MissingExtraError("the Drake plant", "drake") from None
    return {"Parser": Parser, "MultibodyPlant": MultibodyPlant, "Simulator": Simulator,
            "JacobianWrtVariable": JacobianWrtVariable, "RigidTransform": RigidTransform,
            "SpatialInertia": SpatialInertia, "RotationalInertia": RotationalInertia}


def load_drake_arm(plant, urdf: str, joints, gravity) -> tuple[list[int], list[int]]:
    """Parse ``urdf`` into the (unfinalised) ``plant``, weld its root to the world, set gravity and
    finalise; returns the position and velocity indices of ``joints`` (the robot's order). A URDF Drake
    cannot parse, a joint it does not have or one that is not a one-degree-of-freedom joint, and a joint
    Drake moves that is not the robot's are one-line :class:`ConfigError` s."""
    d = drake_modules()
    try:
        models = d["Parser"](plant).AddModelsFromString(urdf, "urdf")
    except (RuntimeError, ValueError) as exc:
        first = next((ln for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)
        raise ConfigError("robot.path", f"Drake cannot load this URDF ({first[:200]})") from None
    for model in models:  # a root link not joined to the world would float: weld it, as PyBullet's fixed base
        bodies = [plant.get_body(b) for b in plant.GetBodyIndices(model)]
        children = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices(model)}
        roots = [b for b in bodies if b.index() not in children and b.index() != plant.world_body().index()]
        if roots:
            plant.WeldFrames(plant.world_frame(), roots[0].body_frame())
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(gravity, dtype=float))
    plant.Finalize()
    by_name = {plant.get_joint(i).name(): plant.get_joint(i) for i in plant.GetJointIndices()}
    missing = [j for j in joints if j not in by_name]
    if missing:
        raise ConfigError("solver.plant", f"Drake's model has no joint {missing[0]!r}")
    odd = [j for j in joints if by_name[j].num_positions() != 1 or by_name[j].num_velocities() != 1]
    if odd:
        raise ConfigError("solver.plant", f"joint {odd[0]!r} is not a revolute or prismatic joint in Drake")
    qi = [by_name[j].position_start() for j in joints]
    vi = [by_name[j].velocity_start() for j in joints]
    if plant.num_positions() != len(joints) or plant.num_velocities() != len(joints):
        extra = [n for n, jt in by_name.items() if jt.num_velocities() > 0 and n not in joints]
        raise ConfigError("solver.plant", f"Drake's model moves joint {extra[0] if extra else '?'!r}, which is not"
                          " one of the robot's")
    if not plant.HasBodyNamed(PAYLOAD_LINK):
        raise ConfigError("robot.frame", "the URDF has no payload link at the task frame")
    return qi, vi


class DrakePlant:
    """A URDF arm as Drake's MultibodyPlant, run by Drake's Simulator as the plant of the sampled-data
    loop (module docstring)."""

    label = "Drake plant"

    def __init__(self, urdf: str, *, joints, frame_link: str, offset=(0.0, 0.0, 0.0), physics_dt: float = 1e-3,
                 time: str = "discrete", gravity=(0.0, 0.0, -9.81), payload: float = 0.0,
                 payload_inertia: float = 0.0, accuracy: float = 1e-8):
        d = drake_modules()
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
        if time not in TIMES:
            raise ConfigError("solver.drake_time", f"expected 'discrete' or 'continuous', got {time!r}")
        self._d = d
        self.physics_dt, self.time = float(physics_dt), time
        self.plant = d["MultibodyPlant"](self.physics_dt if time == "discrete" else 0.0)
        self._qi, self._vi = load_drake_arm(self.plant, with_payload_link(urdf, frame_link, offset), list(joints),
                                            gravity)
        self.joint_names, self.n_joints = list(joints), len(joints)
        self.simulator = d["Simulator"](self.plant)
        self.context = self.simulator.get_mutable_context()
        if time == "continuous":
            integ = self.simulator.get_mutable_integrator()
            integ.set_maximum_step_size(self.physics_dt)
            integ.set_target_accuracy(float(accuracy))
        self._force = self.plant.get_applied_generalized_force_input_port()
        self._payload_body = self.plant.GetBodyByName(PAYLOAD_LINK)
        self._ctx = self.plant.CreateDefaultContext()  # the model's own queries (consistency check, tests)
        self._W = self.plant.world_frame()
        self.payload = 0.0
        self.set_payload(payload, payload_inertia)
        self._force.FixValue(self.context, np.zeros(self.n_joints))
        self.applied_torque = np.zeros(self.n_joints)
        self._k, self._t = 0, 0.0
        self.simulator.Initialize()

    # ------------------------------------------------------------ the plant protocol
    def _spatial_inertia(self, m: float, i: float):
        d = self._d
        m = max(m, 1e-9)  # Drake keeps a body's mass positive; 1 ng is nothing at the frame
        return d["SpatialInertia"].MakeFromCentralInertia(m, np.zeros(3), d["RotationalInertia"](i, i, i))

    def set_payload(self, mass: float, inertia: float = 0.0) -> None:
        m, i = float(mass), float(inertia)
        if not (np.isfinite(m) and m >= 0 and np.isfinite(i) and i >= 0):
            raise ConfigError("events", f"a payload needs a finite mass and inertia >= 0, got {mass}, {inertia}")
        M = self._spatial_inertia(m, i)
        for ctx in (self.context, self._ctx):
            self._payload_body.SetSpatialInertiaInBodyFrame(ctx, M)
        self.payload = m

    def _full(self, values, index) -> np.ndarray:
        full = np.zeros(self.n_joints)
        full[index] = np.asarray(values, dtype=float)
        return full

    def reset(self, q0, qd0) -> None:
        """The arm at ``(q0, q̇0)`` and the clock at 0."""
        self.context.SetTime(0.0)
        self.plant.SetPositions(self.context, self._full(q0, self._qi))
        self.plant.SetVelocities(self.context, self._full(qd0, self._vi))
        self._k, self._t = 0, 0.0
        self.simulator.Initialize()

    def state(self):
        return (self.plant.GetPositions(self.context)[self._qi].copy(),
                self.plant.GetVelocities(self.context)[self._vi].copy())

    def check_period(self, dt: float) -> int:
        """The physics steps in one control period ``dt``; a period that is not a whole number of the discrete
        plant's time step is a one-line :class:`ConfigError` (before a run, and at every :meth:`advance`)."""
        if self.time == "continuous":
            return 1
        return whole_steps(dt, self.physics_dt, "Drake plant's time step (solver.physics_dt)")

    def advance(self, tau, dt: float) -> None:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_joints,):
            raise ConfigError("tau", f"expected {self.n_joints} joint torques, got shape {tau.shape}")
        n = self.check_period(dt)
        self._force.FixValue(self.context, self._full(tau, self._vi))
        if self.time == "discrete":
            # the updates at k·h … (k + n − 1)·h, and not the one at (k + n)·h: AdvanceTo's end half a step
            # before it, so that no sum of periods rounding past an update time adds or drops a step
            self.simulator.AdvanceTo((self._k + n - 0.5) * self.physics_dt)
            self._k += n
        else:
            self._t += float(dt)
            self.simulator.AdvanceTo(self._t)
        self.applied_torque = tau.copy()

    def close(self) -> None:
        pass  # Drake's objects free themselves

    # ------------------------------------------------------------ its model (consistency check, tests)
    def _at(self, q, qd=None):
        self.plant.SetPositions(self._ctx, self._full(q, self._qi))
        self.plant.SetVelocities(self._ctx, self._full(np.zeros(self.n_joints) if qd is None else qd, self._vi))
        return self._ctx

    def mass_matrix(self, q) -> np.ndarray:
        """Drake's joint-space inertia at ``q`` (``CalcMassMatrix``), in the robot's joint order."""
        M = self.plant.CalcMassMatrix(self._at(q))
        return M[np.ix_(self._vi, self._vi)]

    def bias(self, q, qd) -> np.ndarray:
        """C(q, q̇)q̇ + G(q): ``CalcBiasTerm`` minus ``CalcGravityGeneralizedForces`` (Drake's is the force)."""
        ctx = self._at(q, qd)
        return (self.plant.CalcBiasTerm(ctx) - self.plant.CalcGravityGeneralizedForces(ctx))[self._vi]

    def find_frame(self, names) -> tuple[str, object, str] | None:
        """The payload body's frame (at the robot's task frame) for the robot's frame name, or a body by name."""
        for name in names:
            if name and self.plant.HasBodyNamed(name):
                return "body", self.plant.GetBodyByName(name).body_frame(), name
        return "body", self._payload_body.body_frame(), PAYLOAD_LINK

    def frame_kinematics(self, q, frame) -> tuple[np.ndarray, np.ndarray]:
        """``(p, Jp)``: the world position of ``frame``'s origin (from :meth:`find_frame`) and its position
        Jacobian over the arm's joints at ``q``."""
        ctx, F = self._at(q), frame[1]
        p = self.plant.CalcPointsPositions(ctx, F, np.zeros(3), self._W)[:, 0]
        J = self.plant.CalcJacobianTranslationalVelocity(ctx, self._d["JacobianWrtVariable"].kV, F, np.zeros(3),
                                                         self._W, self._W)
        return p, J[:, self._vi]


# ------------------------------------------------------------------ the plant kind: its builder


def build_drake_plant(solver, model, robot_path=None) -> DrakePlant:
    """The Drake plant of a URDF arm (robot.model = "urdf", or a planar arm written as URDF): the robot
    model's own URDF text with the payload link at its task frame."""
    from .mujoco_plant import urdf_source

    return DrakePlant(**urdf_source(model, "Drake"), physics_dt=solver.physics_dt if solver.physics_dt is not None
                      else 1e-3, time=solver.drake_time or "discrete", payload=model.payload,
                      payload_inertia=getattr(model, "payload_inertia", 0.0), accuracy=float(solver.rtol))


register_plant_kind(PlantKind(
    "drake", "Drake's MultibodyPlant from the arm's URDF (discrete or continuous time), torque on its generalized"
    " force port", sampled_only=True, compares_model=True, build=build_drake_plant, extra="drake",
    name="Drake", own_fields=("drake_time",)))
