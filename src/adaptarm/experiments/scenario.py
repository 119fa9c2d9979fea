"""From a validated :class:`ScenarioConfig` to objects, and a run.

The scenario keeps the *plant* (true model, payload schedule) apart from the
*controller's knowledge*: the controller gets a kinematics-only copy of the arm
(no payload; only ``forward_kinematics`` and ``jacobian`` are ever called on it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controllers import RBFTaskSpaceController
from ..errors import ConfigError, ShapeError
from ..rbf import make_network
from ..references import Circle, Reference, Setpoint
from ..results import SimulationResult, load_result
from ..robots import Ge1997TwoLink, PlanarArm, RobotModel
from ..sim import PayloadChange, simulate
from .config import NetworkConfig, ScenarioConfig

__all__ = ["Scenario", "build_scenario", "run_scenario", "build_robot"]


@dataclass(frozen=True)
class Scenario:
    name: str
    config: ScenarioConfig
    plant: RobotModel
    controller: object
    reference: Reference
    events: tuple
    q0: np.ndarray
    qd0: np.ndarray


def build_robot(cfg) -> RobotModel:
    try:
        if cfg.model == "ge1997_two_link":
            return Ge1997TwoLink(P=tuple(cfg.P), l1=cfg.l1, l2=cfg.l2, g=cfg.g, payload=cfg.payload)
        return PlanarArm(
            lengths=tuple(cfg.lengths), masses=tuple(cfg.masses),
            com=None if cfg.com is None else tuple(cfg.com),
            inertias=None if cfg.inertias is None else tuple(cfg.inertias),
            payload=cfg.payload, payload_inertia=cfg.payload_inertia, g=cfg.g, task=cfg.task,
        )
    except ShapeError as exc:
        field, _, msg = str(exc).partition(": ")
        raise ConfigError(f"robot.{field}", msg) from None


def _network(cfg: NetworkConfig, name: str, rows: int, cols: int, input_dim: int, n: int):
    samples = None
    if cfg.layout == "kmeans":
        if cfg.samples_from is None:
            raise ConfigError(f"controller.networks.{name}.samples_from", "kmeans layout needs a recorded result file")
        rec = load_result(cfg.samples_from)
        if rec.q.shape[1] != n:
            raise ConfigError(f"controller.networks.{name}.samples_from", f"recorded run has {rec.q.shape[1]} joints, need {n}")
        samples = rec.q if input_dim == n else np.hstack([rec.q, rec.qd])
    nodes = np.asarray(cfg.nodes)
    if nodes.ndim == 2 and nodes.shape != (rows, cols):
        raise ConfigError(f"controller.networks.{name}.nodes", f"expected a {rows}x{cols} table of node counts, got {nodes.shape}")
    try:
        return make_network(
            rows, cols, input_dim, layout=cfg.layout, nodes=nodes, sigma2=cfg.sigma2, bias=cfg.bias,
            ranges=cfg.ranges, points=cfg.points, seed=cfg.seed, samples=samples, per_element=cfg.per_element,
        )
    except ShapeError as exc:
        raise ConfigError(f"controller.networks.{name}", str(exc)) from None


def _initial(cfg: ScenarioConfig, plant: RobotModel):
    ini, n = cfg.initial, plant.n_joints
    if ini.q is not None and ini.x is not None:
        raise ConfigError("initial", "give either q or x, not both")
    if ini.q is not None:
        if len(ini.q) != n:
            raise ConfigError("initial.q", f"expected {n} joint angles, got {len(ini.q)}")
        q0 = np.array(ini.q, dtype=float)
    elif ini.x is not None:
        if not isinstance(plant, Ge1997TwoLink):
            raise ConfigError("initial.x", "a task-space start is supported for the 2-link model only; give initial.q")
        try:
            q0 = plant.inverse_kinematics(ini.x, ini.elbow)
        except ShapeError as exc:
            raise ConfigError("initial.x", str(exc).partition(": ")[2]) from None
    else:
        raise ConfigError("initial", "give the initial joint angles q (or, for the 2-link arm, a position x)")
    if ini.qd is not None and len(ini.qd) != n:
        raise ConfigError("initial.qd", f"expected {n} joint velocities, got {len(ini.qd)}")
    qd0 = np.zeros(n) if ini.qd is None else np.array(ini.qd, dtype=float)
    return q0, qd0


def _reference(cfg, m: int) -> Reference:
    r = cfg.reference
    if r.type == "circle":
        if len(r.center) != m:
            raise ConfigError("reference.center", f"the task is {m}-D, the circle's centre has {len(r.center)} entries")
        if not all(0 <= a < m for a in r.axes) or r.axes[0] == r.axes[1]:
            raise ConfigError("reference.axes", f"need two distinct task axes below {m}")
        return Circle(center=tuple(r.center), radius=r.radius, omega=r.omega, phase=r.phase, axes=tuple(r.axes))
    if len(r.target) != m:
        raise ConfigError("reference.target", f"the task is {m}-D, the target has {len(r.target)} entries")
    return Setpoint(tuple(r.target))


def build_scenario(cfg: ScenarioConfig) -> Scenario:
    """Build plant, controller, reference and events; checks everything that depends on the robot."""
    plant = build_robot(cfg.robot)
    n, m = plant.n_joints, plant.task_dim
    kinematics = plant.with_payload(0.0)
    c = cfg.controller
    nets = c.networks
    D = _network(nets.D, "D", m, m, n, n)
    C = _network(nets.C, "C", m, m, 2 * n, n)
    G = _network(nets.G, "G", m, 1, n, n)
    try:
        controller = RBFTaskSpaceController(
            kinematics, D, C, G, K=c.K, Lambda=c.Lambda, ks=c.ks, switching=c.switching,
            boundary_layer=c.boundary_layer, Gamma=c.Gamma, Q=c.Q, N=c.N, adapt=c.adapt,
        )
    except ShapeError as exc:
        raise ConfigError("controller", str(exc)) from None
    reference = _reference(cfg, m)
    q0, qd0 = _initial(cfg, plant)
    events = tuple(PayloadChange(e.t, e.payload) for e in cfg.events)
    return Scenario(cfg.name, cfg, plant, controller, reference, events, q0, qd0)


def run_scenario(scn: Scenario, progress=None) -> SimulationResult:
    """Simulate a built scenario with its solver settings; the config is embedded in the result."""
    s = scn.config.solver
    return simulate(
        scn.plant, scn.controller, scn.reference, q0=scn.q0, qd0=scn.qd0, t_final=s.t_final, dt=s.dt,
        method=s.method, events=scn.events, record_every=s.record_every, rtol=s.rtol, atol=s.atol,
        state_bound=s.state_bound, progress=progress, config=scn.config.model_dump(mode="json"),
    )
