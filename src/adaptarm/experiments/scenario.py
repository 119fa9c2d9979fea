"""From a validated :class:`ScenarioConfig` to objects, and a run.

The scenario keeps the *plant* (true model, payload schedule) apart from the
*controller's knowledge*: the controller gets a kinematics-only copy of the arm
(no payload; only ``forward_kinematics`` and ``jacobian`` are ever called on it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..controllers import NullSpace
from ..errors import ConfigError, ShapeError
from ..rbf import make_network
from ..references import Reference, ReferenceContext, build_reference
from ..results import SimulationResult, load_result
from ..robots import Ge1997TwoLink, PlanarArm, RobotModel
from ..sim import PayloadChange, simulate
from ..sim.faults import Faults
from ..sim.kinds import check_step, plant_kind
from .config import NetworkConfig, ScenarioConfig

__all__ = ["Scenario", "build_scenario", "build_controller", "run_scenario", "build_robot"]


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
    faults: Faults = field(default_factory=Faults)
    warnings: tuple = ()  # what the start drew (outside the joint limits, outside the networks' reach)


class StartWarning(UserWarning):
    """The start of a run looks wrong (a joint outside its limits, the networks silent there)."""


def start_warnings(plant, controller, q0) -> list[str]:
    """One-line warnings about the start: a joint outside its limits; the paper's networks'
    Gaussians all ≈ 0 at q0 (the start far outside their centres and widths — a start in degrees?)."""
    out = []
    lo, hi = joint_limits(plant)
    names = getattr(plant, "joint_names", None) or [f"joint {i + 1}" for i in range(plant.n_joints)]
    for i in np.flatnonzero((q0 < lo - 1e-9) | (q0 > hi + 1e-9)):
        out.append(f"initial.q: {names[i]} = {q0[i]:.6g} is outside its limits [{lo[i]:.6g}, {hi[i]:.6g}]")
    nets = [getattr(controller, k, None) for k in ("D_net", "G_net")]
    if all(n is not None for n in nets):
        act = max(float(np.max(np.abs(n.evaluate(q0)), initial=0.0)) for n in nets)
        if act < 1e-6 and any(n.size for n in nets):
            out.append(f"initial.q: the networks' Gaussians are ≈ 0 at the start (largest {act:.2g}): q0 ="
                       f" {np.round(q0, 3).tolist()} is far outside their centres and widths (angles in radians?)")
    return out


def build_robot(cfg, solver=None) -> RobotModel:
    if cfg.model == "mjcf":
        from ..robots.mjcf import MujocoArm

        kw = dict(joints=cfg.joints, task=cfg.task, hold=cfg.hold, payload=cfg.payload,
                  payload_inertia=cfg.payload_inertia)
        try:
            if cfg.path is None:  # solver.plant = "gym": the environment's own model
                import copy

                from ..sim.gym_plant import make_env

                env = make_env(solver.env, solver.env_kwargs)
                try:
                    model = copy.copy(env.unwrapped.model)
                finally:
                    env.close()
                return MujocoArm(model, cfg.frame, name=solver.env, **kw)
            return MujocoArm.from_file(cfg.path, cfg.frame, **kw)
        except ShapeError as exc:
            raise ConfigError("robot", str(exc)) from None
    if cfg.model == "urdf":
        from ..robots.pinocchio_robot import PinocchioRobot

        if (cfg.name is None) == (cfg.path is None):
            raise ConfigError("robot", "give exactly one of robot.name (example-robot-data) or robot.path (URDF file)")
        kw = dict(task=cfg.task, lock=cfg.lock, payload=cfg.payload, payload_inertia=cfg.payload_inertia,
                  gravity=tuple(cfg.gravity))
        try:
            if cfg.name is not None:
                return PinocchioRobot.from_example(cfg.name, cfg.frame, **kw)
            return PinocchioRobot.from_urdf_file(cfg.path, cfg.frame, **kw)
        except ShapeError as exc:
            raise ConfigError("robot", str(exc)) from None
    try:
        if cfg.model == "ge1997_two_link":
            return Ge1997TwoLink(P=tuple(cfg.P), l1=cfg.l1, l2=cfg.l2, g=cfg.g, payload=cfg.payload)
        return PlanarArm(
            lengths=tuple(cfg.lengths), masses=tuple(cfg.masses),
            com=None if cfg.com is None else tuple(cfg.com),
            inertias=None if cfg.inertias is None else tuple(cfg.inertias),
            payload=cfg.payload, payload_inertia=cfg.payload_inertia, g=cfg.g, task=cfg.task,
            limits=None if cfg.limits is None else tuple(tuple(p) for p in cfg.limits),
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
        if hasattr(plant, "inverse_kinematics") and not isinstance(plant, Ge1997TwoLink):
            raise ConfigError("initial.x", "give initial.q for this robot (its task start follows from q)")
        if not isinstance(plant, Ge1997TwoLink):
            raise ConfigError("initial.x", "a task-space start is supported for the 2-link model only; give initial.q")
        try:
            q0 = plant.inverse_kinematics(ini.x, ini.elbow)
        except ShapeError as exc:
            raise ConfigError("initial.x", str(exc).partition(": ")[2]) from None
    else:  # the robot's zero (its neutral configuration)
        neutral = getattr(plant, "neutral", None)
        q0 = np.asarray(neutral(), dtype=float) if neutral is not None else np.zeros(n)
    if ini.qd is not None and len(ini.qd) != n:
        raise ConfigError("initial.qd", f"expected {n} joint velocities, got {len(ini.qd)}")
    qd0 = np.zeros(n) if ini.qd is None else np.array(ini.qd, dtype=float)
    return q0, qd0


def _reference(cfg, plant, q0) -> Reference:
    """The scenario's reference, built by its kind's builder (:mod:`adaptarm.references`)."""
    ctx = ReferenceContext(task_dim=plant.task_dim, x0=np.asarray(plant.forward_kinematics(q0), dtype=float),
                           position_dims=int(getattr(plant, "position_dims", plant.task_dim)),
                           kinematics=plant.with_payload(0.0), q0=np.asarray(q0, dtype=float),
                           horizon=cfg.solver.t_final)
    try:
        return build_reference(cfg.reference, ctx)
    except ShapeError as exc:
        field, _, msg = str(exc).partition(": ")
        raise ConfigError(f"reference.{field}" if msg else "reference", msg or field) from None


def _kinematics(cfg, plant):
    """The controller's knowledge of the arm: its kinematics, with ``kinematics_lengths`` if given."""
    kin = plant.with_payload(0.0)
    lengths = cfg.controller.kinematics_lengths
    if lengths is None:
        return kin
    if len(lengths) != plant.n_joints:
        raise ConfigError("controller.kinematics_lengths", f"expected {plant.n_joints} lengths, got {len(lengths)}")
    if isinstance(kin, Ge1997TwoLink):
        return kin.with_lengths(*lengths)
    return kin.with_lengths(tuple(lengths))


def torque_limits(cfg: ScenarioConfig, plant: RobotModel):
    """The torque limits a saturation-aware controller assumes: ``controller.tau_limits``, else
    ``faults.tau_max``, else the MuJoCo model's actuators (a one-line error if none is known)."""
    c = cfg.controller
    if c.tau_limits is not None:
        lim, field = c.tau_limits, "controller.tau_limits"
    elif cfg.faults.tau_max is not None:
        lim, field = cfg.faults.tau_max, "faults.tau_max"
    elif plant_kind(cfg.solver.plant).actuator_limits:
        lim = plant_kind(cfg.solver.plant).build(cfg.solver, plant, getattr(cfg.robot, "path", None)).torque_limits
        field = "controller.tau_limits"
        if lim is None or not np.all(np.isfinite(lim)):
            raise ConfigError("controller.tau_limits", f"saturation = {c.saturation!r}: the {cfg.solver.plant} plant's"
                              " arm has no limited motor actuators; give controller.tau_limits or faults.tau_max")
        lim = [float(v) for v in lim]
    else:
        raise ConfigError("controller.tau_limits", f"saturation = {c.saturation!r} needs the actuators' torque limits:"
                          " give controller.tau_limits or faults.tau_max")
    if isinstance(lim, list) and len(lim) != plant.n_joints:
        raise ConfigError(field, f"expected {plant.n_joints} values, got {len(lim)}")
    return lim


def joint_limits(plant) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` joint position limits of a robot model (±inf where it has none)."""
    fn = getattr(plant, "joint_limits", None)
    if fn is None:
        return np.full(plant.n_joints, -np.inf), np.full(plant.n_joints, np.inf)
    return fn()


def kept_range(cfg: ScenarioConfig, plant) -> tuple[np.ndarray, np.ndarray] | None:
    """``controller.joint_limits``' kept range ``(lower + margin, upper − margin)`` (±inf where a joint is
    free), or None without the table; a margin as wide as half a joint's range is refused, naming it."""
    jl = getattr(cfg.controller, "joint_limits", None)
    if jl is None:
        return None
    lo, hi = joint_limits(plant)
    names = getattr(plant, "joint_names", None) or [f"joint {i + 1}" for i in range(plant.n_joints)]
    finite = np.isfinite(lo) & np.isfinite(hi)
    if not np.any(finite):
        raise ConfigError("controller.joint_limits", "this robot model has no joint position limits to keep")
    for i in np.flatnonzero(finite):
        if not 2.0 * jl.margin < hi[i] - lo[i]:
            raise ConfigError("controller.joint_limits.margin", f"{jl.margin:g} on each side is wider than {names[i]}'s"
                              f" range [{lo[i]:.6g}, {hi[i]:.6g}] allows")
    return np.where(finite, lo + jl.margin, -np.inf), np.where(finite, hi - jl.margin, np.inf)


def check_joint_start(cfg: ScenarioConfig, plant, q0) -> None:
    """With ``controller.joint_limits``: the start inside the kept range (one line naming the joint)."""
    kept = kept_range(cfg, plant)
    if kept is None:
        return
    a, b = kept
    names = getattr(plant, "joint_names", None) or [f"joint {i + 1}" for i in range(plant.n_joints)]
    bad = np.flatnonzero((q0 < a) | (q0 > b))
    if bad.size:
        i = int(bad[0])
        raise ConfigError("initial.q", f"{names[i]} = {q0[i]:.6g} starts outside its kept range [{a[i]:.6g}, {b[i]:.6g}]"
                          f" (its limits less controller.joint_limits.margin = {cfg.controller.joint_limits.margin:g})")


def check_joint_path(cfg: ScenarioConfig, plant, path) -> list[str]:
    """With ``controller.joint_limits``: the joints along the reference (``path`` = (t, q) of the walk) inside
    the kept range. A square arm's joints follow its task, so leaving the range is refused (one line naming the
    joint and the time); a redundant arm's walk is one of many solutions, so it is a warning."""
    kept = kept_range(cfg, plant)
    if kept is None:
        return []
    a, b = kept
    ts, qs = path
    names = getattr(plant, "joint_names", None) or [f"joint {i + 1}" for i in range(plant.n_joints)]
    for t, q in zip(ts, qs):
        bad = np.flatnonzero((q < a) | (q > b))
        if bad.size:
            i = int(bad[0])
            text = (f"the reference takes {names[i]} to {q[i]:.6g} at t = {float(t):.3g} s, outside its kept range"
                    f" [{a[i]:.6g}, {b[i]:.6g}]")
            if plant.task_dim >= plant.n_joints:
                raise ConfigError("controller.joint_limits", text + ": move the path or widen the margin")
            return [f"controller.joint_limits: {text} (on the walk's solution; the null space may keep it inside)"]
    return []


def build_null_space(cfg: ScenarioConfig, plant: RobotModel, kin, q0):
    """The posture term of a redundant arm (``controller.null_space``), or None for a square task."""
    ns = cfg.controller.null_space
    n, m = plant.n_joints, plant.task_dim
    if m >= n or ns.projector == "none":
        return None
    field = "controller.null_space"
    posture = np.asarray(q0 if ns.posture is None else ns.posture, dtype=float)
    if posture.shape != (n,):
        raise ConfigError(f"{field}.posture", f"expected {n} joint values, got {posture.size}")
    lo, hi = joint_limits(plant)
    out = np.flatnonzero((posture < lo - 1e-12) | (posture > hi + 1e-12))
    if ns.posture is not None and out.size:
        i = int(out[0])
        names = getattr(plant, "joint_names", None)
        name = names[i] if names is not None else f"joint {i}"
        raise ConfigError(f"{field}.posture", f"{name} = {posture[i]:.6g} is outside its limits"
                          f" [{lo[i]:.6g}, {hi[i]:.6g}]")
    inertia = None
    if ns.projector == "dynamic":
        if ns.inertia == "model":
            if not hasattr(kin, "mass_matrix"):
                raise ConfigError(f"{field}.inertia", "this robot model has no mass matrix: give the estimate as"
                                  " n diagonal values or an n×n matrix")
            inertia = kin.mass_matrix
        else:
            inertia = np.asarray(ns.inertia, dtype=float)
    tup = lambda v: np.asarray(v, dtype=float)
    stiffness, damping = ns.stiffness, ns.damping
    if stiffness is None or damping is None:  # scaled to the arm: a 5 rad/s critically damped loop per joint
        D = plant.mass_matrix(np.asarray(q0, dtype=float)) if hasattr(plant, "mass_matrix") else np.eye(n)
        d = np.diag(D).copy()
        # coupled light joints (a finger on a hand) can make D⁻¹·diag(B₀) much faster than B₀/D_ii:
        # scaled down where its fastest rate would use more than a quarter of the step's margin
        h = check_step(cfg.solver)
        with np.errstate(all="ignore"):
            rate = float(np.max(np.linalg.eigvals(np.linalg.solve(D, np.diag(10.0 * d))).real))
        s_ = max(1.0, rate * h / 0.5) if np.isfinite(rate) else 1.0
        stiffness = 25.0 * d / s_ ** 2 if stiffness is None else stiffness
        damping = 10.0 * d / s_ if damping is None else damping
    jl = getattr(cfg.controller, "joint_limits", None)
    out_ns = NullSpace(n, posture, stiffness=tup(stiffness), damping=tup(damping), projector=ns.projector,
                       inertia=inertia, limits=kept_range(cfg, plant) if jl is not None and jl.gain else None,
                       limit_gain=jl.gain if jl is not None else 0.0)
    out_ns.check_inertia_at(q0)
    return out_ns


def build_controller(cfg: ScenarioConfig, plant: RobotModel, q0=None):
    """The scenario's controller, of any ``controller.type`` (``q0``: the start, the default posture
    of a redundant arm's null-space term)."""
    from ..controllers.kinds import ControllerContext, build_controller_kind, controller_kind_of

    c = cfg.controller
    n, m = plant.n_joints, plant.task_dim
    kin = _kinematics(cfg, plant)
    kind = controller_kind_of(c.type)
    if m < n and kind.square_only:
        raise ConfigError("controller.type", kind.square_only)
    ns = build_null_space(cfg, plant, kin, np.zeros(n) if q0 is None else q0) if m < n else None
    networks = getattr(c, "networks", None)
    ctx = ControllerContext(
        kinematics=kin, plant=plant, null_space=ns,
        network=lambda name, rows, cols, dim: _network(getattr(networks, name), name, rows, cols, dim, n),
        torque_limits=lambda: torque_limits(cfg, plant), own_lengths=c.kinematics_lengths is not None,
        event_times=tuple(float(ev.t) for ev in cfg.events))
    try:
        ctl = build_controller_kind(c, ctx)
    except ShapeError as exc:
        raise ConfigError("controller", str(exc)) from None
    initial = getattr(networks, "initial", None)
    if initial is not None:
        from ..learning import warm_start_weights

        ctl = ctl.starting_from(warm_start_weights(initial, ctl, cfg.robot.model_dump(mode="json")))
    return ctl


def task_gravity(cfg: ScenarioConfig) -> list[float]:
    """Gravity in the task's position coordinates (the robot table's ``g`` or ``gravity``): what the
    payload estimate reads Ĝ_x along (:func:`adaptarm.learning.payload_estimate`)."""
    r = cfg.robot
    if hasattr(r, "gravity"):
        g = list(r.gravity)
        return g[:2] if getattr(r, "task", "position") == "planar" else g
    if hasattr(r, "g"):
        return [0.0, -float(r.g)]
    return [0.0, 0.0, -9.81]  # an MJCF arm: MuJoCo's default gravity


def _faults(cfg) -> Faults:
    f = cfg.faults
    tup = lambda v: tuple(v) if isinstance(v, list) else v
    try:
        faults = Faults(noise_q=f.noise_q, noise_qd=f.noise_qd, noise_dt=f.noise_dt, seed=f.seed, delay=f.delay,
                        tau_max=tup(f.tau_max), ext_force_step=tup(f.ext_force_step),
                        ext_force_step_time=f.ext_force_step_time, ext_force_amplitude=tup(f.ext_force_amplitude),
                        ext_force_omega=f.ext_force_omega, viscous=tup(f.viscous), coulomb=tup(f.coulomb),
                        coulomb_eps=f.coulomb_eps)
    except ShapeError as exc:
        field, _, msg = str(exc).partition(": ")
        raise ConfigError(field, msg) from None
    return faults


def reference_walk_of(cfg: ScenarioConfig, plant, reference, q0):
    """The process-wide :class:`~adaptarm.stability.ReferenceWalk` of a scenario's parts."""
    from ..stability import reference_walk

    return reference_walk(reference_key(cfg, reference), plant, reference, q0, cfg.solver.t_final)


def scenario_walk(scn: Scenario):
    """The scenario's :class:`~adaptarm.stability.ReferenceWalk` (keyed by :func:`reference_key`)."""
    return reference_walk_of(scn.config, scn.plant, scn.reference, scn.q0)


def _check_inertia(plant, q0) -> None:
    """A robot whose joint-space inertia is singular at the start cannot be simulated (a joint moves
    nothing with mass): a one-line error naming the joints."""
    if not hasattr(plant, "mass_matrix"):
        return
    D = plant.mass_matrix(np.asarray(q0, dtype=float))
    ev = np.linalg.eigvalsh(0.5 * (D + D.T)) if np.all(np.isfinite(D)) else np.array([np.nan])
    if not (np.all(np.isfinite(ev)) and ev[0] > 1e-12 * max(1.0, ev[-1])):
        names = getattr(plant, "joint_names", [f"joint {i + 1}" for i in range(plant.n_joints)])
        light = [names[i] for i in np.flatnonzero(np.diag(D) <= 1e-12 * max(1.0, float(np.max(np.abs(D)))))]
        which = f" ({', '.join(light[:6])} move no mass)" if light else ""
        raise ConfigError("robot", f"the arm's inertia matrix is singular at the start{which}: the URDF has links"
                          " without mass or inertia; lock those joints (robot.lock) or give the links inertias")


def reference_key(cfg: ScenarioConfig, reference) -> str:
    """What the robot's path along the reference depends on — robot, initial state, the reference's
    *content* (its compiled table, so a trajectory file edited between two runs is a new key) and the
    horizon — as a digest: sweep points that vary gains share it."""
    import hashlib
    import json

    h = hashlib.sha256(json.dumps([cfg.robot.model_dump(mode="json"), cfg.initial.model_dump(mode="json"),
                                   cfg.solver.t_final], sort_keys=True).encode())
    form = reference.compiled_form() if hasattr(reference, "compiled_form") else None
    if form is not None:
        for a in form:
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
            h.update(str(np.shape(a)).encode())
    else:
        h.update(json.dumps(reference.describe(), sort_keys=True, default=str).encode())
    return h.hexdigest()


def build_scenario(cfg: ScenarioConfig) -> Scenario:
    """Build plant, controller, reference, events and faults; checks everything that depends on the robot."""
    plant = build_robot(cfg.robot, cfg.solver)
    n, m = plant.n_joints, plant.task_dim
    q0, qd0 = _initial(cfg, plant)
    _check_inertia(plant, q0)
    if getattr(plant, "task", None) == "pose" and hasattr(plant, "with_orientation_reference"):
        # orientation coordinates relative to the initial rotation: φ(q0) = 0, far from |φ| = π
        plant = plant.with_orientation_reference(plant.rotation(q0))
    check_joint_start(cfg, plant, q0)
    jl = getattr(cfg.controller, "joint_limits", None)
    if jl is not None and jl.gain and m >= n:
        raise ConfigError("controller.joint_limits.gain", "a square arm has no self-motion to hold its joints away from"
                          " their limits (its task decides q): the gain is for redundant arms; the start and the path"
                          " are checked")
    if jl is not None and jl.gain and cfg.controller.null_space.projector == "none":
        raise ConfigError("controller.joint_limits.gain", "acts through the null-space term: null_space.projector ="
                          " \"none\" leaves none")
    controller = build_controller(cfg, plant, q0)
    reference = _reference(cfg, plant, q0)
    constraint = getattr(controller, "constraint", None)
    if constraint is not None:  # the start inside the bound, on the plant's own kinematics
        constraint.check_start(np.asarray(reference.evaluate(0.0)[0], float) - plant.forward_kinematics(q0))
    if cfg.reference.check_reach and getattr(reference, "smoothness", 2) >= 2:
        reference_walk_of(cfg, plant, reference, q0).reach()  # on the one walk: the margins read it again
    events = tuple(PayloadChange(e.t, e.payload) for e in cfg.events)
    faults = _faults(cfg)
    f = cfg.faults
    for name, v, size in (("tau_max", f.tau_max, n), ("viscous", f.viscous, n), ("coulomb", f.coulomb, n),
                          ("ext_force_step", f.ext_force_step, m), ("ext_force_amplitude", f.ext_force_amplitude, m)):
        if isinstance(v, list) and len(v) != size:
            raise ConfigError(f"faults.{name}", f"expected {size} values, got {len(v)}")
    found = start_warnings(plant, controller, q0)
    if jl is not None and getattr(reference, "smoothness", 2) >= 2:
        found += check_joint_path(cfg, plant, reference_walk_of(cfg, plant, reference, q0).path)
    if found:
        import warnings as _w

        for text in found:
            _w.warn(text, StartWarning, stacklevel=2)
    return Scenario(cfg.name, cfg, plant, controller, reference, events, q0, qd0, faults, tuple(found))


def mujoco_plant(scn: Scenario):
    """The MuJoCo plant of a built scenario (:func:`adaptarm.sim.mujoco_plant.build_mujoco_plant`)."""
    from ..sim.mujoco_plant import build_mujoco_plant

    return build_mujoco_plant(scn.config.solver, scn.plant, robot_path=getattr(scn.config.robot, "path", None))


def gym_plant(scn: Scenario):
    """The Gymnasium plant of a built scenario (:func:`adaptarm.sim.gym_plant.build_gym_plant`)."""
    from ..sim.gym_plant import build_gym_plant

    return build_gym_plant(scn.config.solver, scn.plant)


def run_scenario(scn: Scenario, progress=None) -> SimulationResult:
    """:func:`_run` with the reference's description (kind, waypoints, …) in ``info["reference"]``,
    so a saved result redraws what it tracked without the files it came from."""
    res = _run(scn, progress)
    res.info["reference"] = scn.reference.describe()
    lo, hi = joint_limits(scn.plant)
    if np.any(np.isfinite(lo) | np.isfinite(hi)):  # what joint_limit metrics and the joints figure read
        jl = getattr(scn.config.controller, "joint_limits", None)
        res.info["joint_limits"] = {"lower": [float(v) if np.isfinite(v) else None for v in lo],
                                    "upper": [float(v) if np.isfinite(v) else None for v in hi],
                                    "margin": 0.0 if jl is None else float(jl.margin),
                                    "names": list(getattr(scn.plant, "joint_names", None) or [])}
    ctl = scn.controller
    from ..learning import layout_fingerprint, learning_metrics

    if hasattr(ctl, "D_net"):  # what the networks learned (the learned model, a warm start's layout)
        res.info["networks"] = {"layout": layout_fingerprint(ctl), "n_weights": int(ctl.n_weights),
                                "learning": getattr(ctl, "learning", "gradient"),
                                "warm_start": scn.config.controller.networks.initial is not None}
    if np.any(np.isfinite(res.signals["Dx_hat_norm"])):  # any controller that reports a learned model (networks, Slotine–Li)
        res.info["learned"] = learning_metrics(res, task_gravity(scn.config))
    return res


def _run(scn: Scenario, progress=None) -> SimulationResult:
    """Build the plant its kind declares, check once, simulate (:func:`adaptarm.sim.simulate`).

    ``solver.mode`` picks the paper's continuous co-simulation or the sampled-data loop; a plant
    kind that advances itself (MuJoCo, Gymnasium) runs sampled only (:func:`adaptarm.sim.kinds.run_mode`).
    """
    from ..sim.kinds import close_plant, compare_model, control_period, plant_kind, run_mode
    from ..stability import pre_run_margins, reference_walk

    s = scn.config.solver
    key = reference_key(scn.config, scn.reference)  # what the walk along the reference depends on
    kind = plant_kind(s.plant)
    mode = run_mode(s)
    plant = kind.build(s, scn.plant, getattr(scn.config.robot, "path", None)) if mode == "sampled" else scn.plant
    try:
        h = control_period(s, plant)
        if mode == "sampled" and hasattr(plant, "check_period"):  # a period the plant cannot step: before any run
            plant.check_period(h)
        # checked once, before the first step, from what the plant kind declares: the margins on the one
        # walk along the reference (sampled at the control period with the plant's armature where it has
        # one, or RK4's step-size margins), then the robot model against a plant with its own task frame
        info = {}
        walk = reference_walk(key, scn.plant, scn.reference, scn.q0, s.t_final)
        found = pre_run_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, s.t_final, mode=mode,
                                step=h if mode == "sampled" else s.dt, method=s.method,
                                armature=s.armature if kind.armature else None, policy=s.stability_check, walk=walk)
        if found:
            info["stability"] = found
        if kind.compares_model and s.consistency_check == "on":
            info["consistency"] = compare_model(scn.plant, plant, scn.q0, frame=s.frame,
                                                tolerance=s.consistency_tolerance)
        res = simulate(
            plant, scn.controller, scn.reference, q0=scn.q0, qd0=scn.qd0, t_final=s.t_final, dt=s.dt,
            method=s.method, mode=mode, control_dt=h, analysis_model=scn.plant, events=scn.events,
            record_every=s.record_every, rtol=s.rtol, atol=s.atol, state_bound=s.state_bound, progress=progress,
            config=scn.config.model_dump(mode="json"), faults=scn.faults, backend=s.backend,
            record_analysis=s.record_analysis,
        )
        res.info.update(info)
        held = getattr(plant, "held_joints", None)
        if held is not None:
            res.info["held_joints"] = list(held)
        return res
    finally:
        if plant is not scn.plant:
            close_plant(plant)
