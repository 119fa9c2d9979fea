r"""MuJoCo as the plant (extra ``mujoco``), with a sampled-data controller.

The controller runs at the control period :math:`T_c` under a zero-order hold: at each sample it
reads only :math:`q, \dot q` from MuJoCo (plus seeded sensor noise if asked), computes
:math:`x`, :math:`J` from its *own* kinematics, returns :math:`\tau` (saturated if asked), and its
adaptation law is advanced by forward Euler (:class:`~adaptarm.controllers.RealtimeStepper`'s
discretisation). MuJoCo integrates the arm with its own RK4 at the physics step :math:`T_p`
(:math:`T_c` a multiple of :math:`T_p`) with the torque applied through ``qfrc_applied``. Payload
changes set the mass (and inertia) of a payload body welded at the end-effector, at the sample
boundary where they fall. Results have the project's form, so metrics, figures and comparisons
work unchanged; the task-space analysis quantities (D_x, C_x, G_x) are those of the scenario's own
robot model (checked equal to MuJoCo's in the tests).

The paper's lumped 2-link arm as MJCF (:func:`ge1997_mjcf`): the paper's P is not a rigid-body
parameter set (a rigid link 2 needs :math:`p_3 = l_1 p_5`, but 0.63 ≠ 1.25), so the MJCF matches the
inertia exactly — :math:`m_2 = 1`, :math:`c_2 = 0.63`, :math:`I_2 = p_2 - m_2c_2^2`, :math:`m_1 = 1`,
:math:`c_1 = 0.5`, :math:`I_1 = p_1 - m_2l_1^2 - m_1c_1^2` — and reproduces the gravity terms
:math:`p_4, p_5` with extra constant weights at the links' centres of mass (MuJoCo ``xfrc_applied``,
a factor :math:`\kappa_i` of each link's weight; MuJoCo's ``gravcomp`` only lightens bodies):
:math:`(1+\kappa_2)m_2c_2 = p_5`, :math:`(1+\kappa_1)m_1c_1 + (1+\kappa_2)m_2l_1 = p_4`. The payload is
a point mass at the tip with true gravity, as :math:`M = P + p_lL`. The tests check MuJoCo's mass
matrix and bias forces against eq. 6.1.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ConfigError, MissingExtraError
from ..results import SimulationResult

__all__ = ["MujocoPlant", "ge1997_mjcf", "simulate_mujoco"]


def _mj():
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError("MuJoCo as the plant", "mujoco") from None
    return mujoco


def ge1997_mjcf(P=(1.66, 0.42, 0.63, 3.75, 1.25), l1: float = 1.0, l2: float = 1.0, g: float = 9.8):
    """``(MJCF, extra weights)`` of the paper's lumped 2-link arm (see the module docstring)."""
    p1, p2, p3, p4, p5 = P
    m2, m1, c1 = 1.0, 1.0, 0.5 * l1
    c2 = p3 / (m2 * l1)
    I2 = p2 - m2 * c2**2
    I1 = p1 - m2 * l1**2 - m1 * c1**2
    if I1 <= 0 or I2 <= 0:
        raise ConfigError("robot.P", "these lumped parameters have no MJCF equivalent with unit link masses")
    k2 = p5 / (m2 * c2) - 1.0
    k1 = (p4 - (1.0 + k2) * m2 * l1) / (m1 * c1) - 1.0
    return f"""<mujoco model="ge1997_two_link">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 {-g!r} 0" timestep="0.001" integrator="RK4"/>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1" damping="0" armature="0"/>
      <inertial pos="{c1!r} 0 0" mass="{m1!r}" diaginertia="1e-6 {I1!r} {I1!r}"/>
      <body name="link2" pos="{l1!r} 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1" damping="0" armature="0"/>
        <inertial pos="{c2!r} 0 0" mass="{m2!r}" diaginertia="1e-6 {I2!r} {I2!r}"/>
        <body name="payload" pos="{l2!r} 0 0">
          <inertial pos="0 0 0" mass="1e-12" diaginertia="1e-12 1e-12 1e-12"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
""", {"link1": k1, "link2": k2}


class MujocoPlant:
    """A MuJoCo model of the arm with a payload body at the end-effector; ``q``, ``q̇`` in, τ applied."""

    def __init__(self, xml: str, *, physics_dt: float = 1e-3, payload_body: str = "payload", payload: float = 0.0,
                 payload_inertia: float = 0.0, extra_weight: dict | None = None):
        mujoco = _mj()
        if isinstance(xml, str):
            try:
                self.model = mujoco.MjModel.from_xml_string(xml)
            except Exception as exc:  # MuJoCo reports XML problems as ValueError with a long message
                raise ConfigError("robot", f"MuJoCo cannot load this model ({str(exc).splitlines()[0]})") from None
        else:
            self.model = xml
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
        self.model.opt.timestep = float(physics_dt)
        self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        self.pid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, payload_body)
        if self.pid < 0:
            raise ConfigError("robot", f"the MuJoCo model has no payload body {payload_body!r}")
        self.n_joints = int(self.model.nv)
        # constant extra weights (a factor of a body's own weight, applied at its centre of mass)
        self._xfrc = np.zeros((self.model.nbody, 6))
        for name, k in (extra_weight or {}).items():
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0:
                raise ConfigError("robot", f"the MuJoCo model has no body {name!r}")
            self._xfrc[bid, :3] = k * self.model.body_mass[bid] * self.model.opt.gravity
        self.set_payload(payload, payload_inertia)

    @classmethod
    def from_urdf(cls, urdf: str, frame_body: str, offset, **kw) -> "MujocoPlant":
        """A URDF (meshes removed) with a payload body added to ``frame_body`` at ``offset``."""
        mujoco = _mj()
        from ..robots.urdf import strip_meshes

        spec = mujoco.MjSpec.from_string(strip_meshes(urdf))
        spec.compiler.fusestatic = False  # keep the welded payload body (and URDF fixed links) as bodies
        body = spec.body(frame_body)
        if body is None:
            raise ConfigError("robot.frame", f"MuJoCo has no body {frame_body!r} for the payload")
        child = body.add_body()
        child.name = "payload"
        child.pos = np.asarray(offset, dtype=float)
        child.ipos = np.zeros(3)  # centre of mass at the body origin (the frame), set explicitly
        child.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        child.mass = 1e-12
        child.inertia = np.full(3, 1e-12)
        child.explicitinertial = True
        try:
            model = spec.compile()
        except Exception as exc:
            raise ConfigError("robot", f"MuJoCo cannot load this URDF ({str(exc).splitlines()[0]})") from None
        return cls(model, **kw)

    def set_payload(self, mass: float, inertia: float = 0.0):
        self.model.body_mass[self.pid] = max(float(mass), 1e-12)
        self.model.body_inertia[self.pid] = max(float(inertia), 1e-12)
        self.payload = float(mass)

    def reset(self, q0, qd0):
        self.data.qpos[:] = q0
        self.data.qvel[:] = qd0
        self.data.qfrc_applied[:] = 0.0
        self.data.xfrc_applied[:] = self._xfrc
        self._mj.mj_forward(self.model, self.data)

    def state(self):
        return self.data.qpos.copy(), self.data.qvel.copy()

    def step(self, tau, n_steps: int):
        self.data.qfrc_applied[:] = tau
        for _ in range(n_steps):
            self._mj.mj_step(self.model, self.data)

    def mass_matrix(self, q):
        self.data.qpos[:] = q
        self._mj.mj_forward(self.model, self.data)
        M = np.zeros((self.n_joints, self.n_joints))
        self._mj.mj_fullM(self.model, self.data, M)
        return M

    def bias(self, q, qd):
        """C(q, q̇)q̇ + G(q) as MuJoCo's dynamics see it: ``qfrc_bias`` minus the generalised extra weights."""
        mj = self._mj
        self.data.qpos[:] = q
        self.data.qvel[:] = qd
        mj.mj_forward(self.model, self.data)
        extra = np.zeros(self.n_joints)
        for b in range(self.model.nbody):
            if np.any(self._xfrc[b]):
                mj.mj_applyFT(self.model, self.data, self._xfrc[b, :3], self._xfrc[b, 3:], self.data.xipos[b], b, extra)
        return self.data.qfrc_bias.copy() - extra


def simulate_mujoco(mj: MujocoPlant, analysis_model, controller, reference, *, q0, qd0=None, t_final: float,
                    control_dt: float = 1e-3, physics_dt: float = 1e-3, events=(), faults=None,
                    state_bound: float = 1e4, config=None, progress=None) -> SimulationResult:
    """Closed loop with MuJoCo as the plant and the controller sampled at ``control_dt`` (ZOH)."""
    from ..controllers.realtime import RealtimeStepper
    from ..taskspace import task_space_dynamics
    from .faults import Faults

    faults = faults if faults is not None else Faults()
    if faults.delay or faults.has_ext_force or np.any(np.asarray(faults.viscous)) or np.any(np.asarray(faults.coulomb)):
        raise ConfigError("faults", "with the MuJoCo plant only sensor noise and torque saturation are supported")
    ratio = control_dt / physics_dt
    if not (control_dt > 0 and physics_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
        raise ConfigError("solver.control_dt", f"must be a positive multiple of physics_dt ({physics_dt:g} s)")
    sub = int(round(ratio))
    n = mj.n_joints
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, float)
    steps = int(round(t_final / control_dt))
    ev = sorted(events, key=lambda e: e.t)
    ev_steps = {}
    for e in ev:
        k = e.t / control_dt
        if abs(k - round(k)) > 1e-9:
            raise ConfigError("events", f"event at t={e.t} is not on the control grid ({control_dt:g} s)")
        ev_steps.setdefault(int(round(k)), []).append(e)
    stepper = RealtimeStepper(controller, dt=control_dt)
    w = stepper.init_state()
    tau_max = faults.saturation(n)
    mj.reset(q0, qd0)
    plant_model = analysis_model
    rows: dict[str, list] = {}
    t_list = []
    status, message = "success", ""
    applied = []
    wall0 = time.perf_counter()
    for k in range(steps + 1):
        t = k * control_dt
        for e in ev_steps.get(k, []):
            plant_model = e.apply(plant_model)
            mj.set_payload(plant_model.payload, getattr(plant_model, "payload_inertia", 0.0))
            applied.append(e.describe())
        q, qd = mj.state()
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            status, message = "nonfinite", f"state became non-finite at t={t:.6g} s"
            break
        if np.max(np.abs(np.concatenate([q, qd]))) > state_bound:
            status, message = "diverged", f"|q| or |q̇| exceeded state_bound={state_bound:g} at t={t:.6g} s"
            break
        qm, qdm = q, qd
        if faults.has_noise:
            nz = faults.noise_at(t, n, t_final)
            qm, qdm = q + nz[:n], qd + nz[n:]
        x_d, v_d, a_d = reference.evaluate(t)
        ev_out = controller.evaluate(t, qm, qdm, (x_d, v_d, a_d), w)
        tau = np.clip(ev_out.tau, -tau_max, tau_max)
        ts = task_space_dynamics(plant_model, q, qd, on_singular="nan")
        x = plant_model.forward_kinematics(q)
        row = {"q": q, "qd": qd, "x": x, "xdot": plant_model.jacobian(q) @ qd, "x_d": x_d, "xdot_d": v_d, "tau": tau,
               "Fx": ev_out.Fx, "r": ev_out.r, "e": x_d - x, "Dx_norm": np.linalg.norm(ts.Dx),
               "Dx_hat_norm": np.linalg.norm(ev_out.Dx_hat), "Cx_norm": np.linalg.norm(ts.Cx),
               "Cx_hat_norm": np.linalg.norm(ev_out.Cx_hat), "Gx_norm": np.linalg.norm(ts.Gx),
               "Gx_hat_norm": np.linalg.norm(ev_out.Gx_hat), "Gx": ts.Gx, "Gx_hat": ev_out.Gx_hat,
               "V_r": 0.5 * float(ev_out.r @ ts.Dx @ ev_out.r), "V": np.nan, "weight_norm": np.linalg.norm(w),
               "payload": mj.payload, "cond_J": ts.cond}
        t_list.append(t)
        for key, v in row.items():
            rows.setdefault(key, []).append(np.array(v, dtype=float, copy=True))
        if k == steps:
            break
        w = w + control_dt * ev_out.dw  # forward-Euler adaptation (the real-time discretisation)
        mj.step(tau, sub)
        if progress is not None and k % max(1, steps // 100) == 0:
            progress(t, t_final)
    if progress is not None:
        progress(t_final, t_final)
    del stepper
    return SimulationResult(
        t=np.asarray(t_list), signals={k: np.asarray(v) for k, v in rows.items()},
        final_state=np.concatenate([*mj.state(), w]), status=status, message=message, config=config or {},
        events=applied,
        info={"method": "mujoco", "control_dt": control_dt, "physics_dt": physics_dt, "backend": "mujoco",
              "wall_s": time.perf_counter() - wall0, "faults": faults.describe(),
              "position_dims": int(getattr(analysis_model, "position_dims", len(reference.evaluate(0.0)[0])))},
    )
