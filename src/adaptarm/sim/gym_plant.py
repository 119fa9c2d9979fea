"""A Gymnasium MuJoCo environment as the plant (extra ``gym``: ``gymnasium[mujoco]``).

:class:`GymPlant` closes the loop through an environment's own ``step`` at its own control rate
(``env.unwrapped.dt`` = ``frame_skip × timestep``), so whatever the environment does each step —
its actuators, its frame skip, its integrator — is what the controller meets:

* q, q̇ are read from the environment's MuJoCo data by joint name (not decoded from the
  observation: no atan2 or unwrapping of cos/sin features);
* τ becomes the action through the actuators' gear (``action = τ / (gear · gain)``), clipped to
  the action space; ``applied_torque`` is what the actuators then applied;
* the model's other actuated joints (arm joints the task does not use) are held at their values
  after the reset by a joint-space PD through their own actuators, critically damped with gains
  from the joint's inertia and the control period (k_d = ½·D_ii/h, k_p = k_d²/(4 D_ii)) — they do not
  drift; unactuated joints (a target's slide joints, an object) are left to the environment.

Use it with :func:`~adaptarm.sim.plant.simulate_sampled` (or ``adaptarm.simulate(..., plant=…)``)::

    env = gymnasium.make("Reacher-v5", max_episode_steps=500)
    plant = GymPlant(env, joints=("joint0", "joint1"), seed=0)
    res = simulate_sampled(plant, controller, reference, q0=..., t_final=10.0)

The episode must last the whole run: a horizon past the environment's time limit is refused
before the run (make the env with a larger ``max_episode_steps``), and an environment that
terminates early ends the run with status ``"terminated"`` and what was recorded up to then.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, MissingExtraError
from .kinds import PlantKind, register_plant_kind
from .mujoco_plant import joint_map, motor_actuators

__all__ = ["GymPlant", "EnvTerminated", "make_env"]


def make_env(env_id: str, kwargs: dict | None = None, t_final: float | None = None):
    """``gymnasium.make(env_id, **kwargs)`` with an episode long enough for ``t_final``; a one-line
    error for an id that is not installed or an environment without a MuJoCo model."""
    try:
        import gymnasium as gym
    except ImportError:
        raise MissingExtraError("a Gymnasium environment as the plant (solver.plant = \"gym\")", "gym") from None
    kwargs = dict(kwargs or {})
    try:
        probe = gym.spec(env_id)
    except Exception as exc:  # gymnasium.error.NameNotFound, NamespaceNotFound, VersionNotFound
        raise ConfigError("solver.env", f"no Gymnasium environment {env_id!r} is installed ({str(exc).splitlines()[0]})"
                          ) from None
    steps = None
    if t_final is not None:
        try:
            env = gym.make(env_id, **kwargs)
        except TypeError as exc:
            raise ConfigError("solver.env_kwargs", f"{env_id} does not take these arguments ({exc})") from None
        except Exception as exc:
            raise ConfigError("solver.env", f"{env_id} cannot be made here ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
        dt = float(getattr(env.unwrapped, "dt", 0.0) or 0.0)
        env.close()
        steps = int(np.ceil(t_final / dt - 1e-9)) + 1 if dt > 0 else None
    try:
        env = gym.make(env_id, max_episode_steps=steps, **kwargs) if steps else gym.make(env_id, **kwargs)
    except TypeError as exc:
        raise ConfigError("solver.env_kwargs", f"{env_id} does not take these arguments ({exc})") from None
    except Exception as exc:
        raise ConfigError("solver.env", f"{env_id} cannot be made here ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    u = env.unwrapped
    if not (hasattr(u, "model") and hasattr(u, "data") and hasattr(u, "set_state")):
        env.close()
        raise ConfigError("solver.env", f"{env_id} ({probe.entry_point}) has no MuJoCo model: only Gymnasium MuJoCo"
                          " environments can be the plant")
    return env


class EnvTerminated(ArithmeticError):
    """The environment reported ``terminated`` during a run (the run ends with this status)."""

    status = "terminated"


class GymPlant:
    """A Gymnasium MuJoCo environment as a :class:`~adaptarm.sim.plant.Plant` (module docstring)."""

    def __init__(self, env, joints, *, seed: int | None = 0, hold: bool = True):
        try:
            import mujoco
        except ImportError:
            raise MissingExtraError("a Gymnasium MuJoCo environment as the plant", "gym") from None
        self.env = env
        u = env.unwrapped
        if not (hasattr(u, "model") and hasattr(u, "data") and hasattr(u, "set_state")):
            raise ConfigError("env", f"{type(u).__name__} is not a Gymnasium MuJoCo environment (no model, data, set_state)")
        self.model, self.data, self._mj = u.model, u.data, mujoco
        self.joint_names, self.joint_ids, self.qadr, self.dadr = joint_map(mujoco, self.model, joints, field="joints")
        self.n_joints = len(self.joint_ids)
        found = motor_actuators(mujoco, self.model, self.joint_ids, self.joint_names, field="joints")
        if found is None:
            raise ConfigError("joints", "no actuator of the environment drives the named joints")
        self.act_ids, self.gear, _ = found
        space = env.action_space
        shape = getattr(space, "shape", None)
        if shape != (self.model.nu,):
            raise ConfigError("env", f"the action space has shape {shape}, the model has {self.model.nu} actuators")
        self.low = np.asarray(space.low, dtype=float)[self.act_ids]
        self.high = np.asarray(space.high, dtype=float)[self.act_ids]
        if not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high)) and np.all(self.low < self.high)):
            raise ConfigError("env", "the action space must be a bounded box on the arm's actuators")
        self.control_dt = float(u.dt)
        self.physics_dt = float(self.model.opt.timestep)
        self.seed = seed
        self.steps = 0
        self.applied_torque = np.zeros(self.n_joints)
        self._action = np.zeros(self.model.nu, dtype=np.asarray(space.low).dtype)
        # actuated joints outside the arm: held in place (module docstring)
        self._hold_acts = np.zeros(0, dtype=int)
        if hold:
            mine = set(int(a) for a in self.act_ids)
            acts, dofs, qadr, gear = [], [], [], []
            for a in range(self.model.nu):
                if a in mine or int(self.model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
                    continue
                j = int(self.model.actuator_trnid[a, 0])
                acts.append(a)
                dofs.append(int(self.model.jnt_dofadr[j]))
                qadr.append(int(self.model.jnt_qposadr[j]))
                gear.append(float(self.model.actuator_gear[a, 0] * self.model.actuator_gainprm[a, 0]))
            self._hold_acts = np.array(acts, dtype=int)
            self._hold_dofs, self._hold_qadr, self._hold_gear = np.array(dofs, int), np.array(qadr, int), np.array(gear)
        self.held_joints = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT,
                                              int(self.model.actuator_trnid[a, 0])) for a in self._hold_acts]

    hold_qpos = None  # the kinematics below take the other joints at the model's qpos0

    #: environments whose ``step`` is ``do_simulation`` (``ctrl`` = the action, ``mj_step`` ``frame_skip`` times,
    #: ``mj_rnePostConstraint``, which writes no state) followed by the observation and reward only, and never
    #: terminates: the compiled sampled loop may step their MuJoCo data itself (:meth:`compiled_io`)
    STEP_IS_MJ_STEP = ("gymnasium.envs.mujoco.pusher_v5.PusherEnv", "gymnasium.envs.mujoco.reacher_v5.ReacherEnv")

    def compiled_problem(self) -> str:
        """Why the compiled sampled loop cannot step this environment ("" when it can): its ``step`` must be
        MuJoCo's ``mj_step`` on the action and nothing that changes the state (:data:`STEP_IS_MJ_STEP`), with no
        renderer, and no other actuated joint held by the PD (computed in Python)."""
        u = self.env.unwrapped
        name = f"{type(u).__module__}.{type(u).__qualname__}"
        if name not in self.STEP_IS_MJ_STEP:
            return f"the environment {type(u).__name__} runs its own step (only {', '.join(c.rsplit('.', 1)[1] for c in self.STEP_IS_MJ_STEP)} step as mj_step)"
        if getattr(u, "render_mode", None) is not None:
            return "the environment renders in its step"
        if self._hold_acts.size:
            return "the environment's other actuated joints are held by a PD in Python"
        return ""

    def compiled_io(self, control_dt: float):
        """What the compiled sampled loop drives this environment with
        (:class:`~adaptarm.compiled.loop_sampled.MujocoIO`): its MuJoCo data stepped as its ``step`` would —
        the action (τ through the actuators' gear, clipped to the action space, rounded to the action's float32)
        into ``ctrl``, ``mj_step`` ``frame_skip`` times — without Gymnasium's step around it (its observation,
        reward and episode counter are not computed; the state is the same, pinned by
        ``tests/test_lean_gym.py``). The other actuators' ctrl is zero, as :meth:`advance` sends."""
        from ..compiled.loop_sampled import MujocoIO
        from .mujoco_plant import load_symbols

        if abs(control_dt - self.control_dt) > 1e-12 * self.control_dt:
            raise ConfigError("solver.control_dt", f"the environment steps {self.control_dt:g} s at a time, not {control_dt:g} s")
        load_symbols(self._mj)
        m, d, n = self.model, self.data, self.n_joints
        d.ctrl[:] = 0.0
        idx = np.full((3, n), -1, dtype=np.int64)
        idx[0], idx[1], idx[2] = self.qadr, self.dadr, self.act_ids
        act = np.ones((5, n))
        act[0], act[1], act[2] = self.gear, self.low, self.high
        act[3] = m.actuator_gear[self.act_ids, 0]
        act[4] = 1.0 if self._action.dtype == np.float32 else 0.0
        n_sub = int(getattr(self.env.unwrapped, "frame_skip", 0) or round(self.control_dt / self.physics_dt))
        return MujocoIO(np.array([m._address, d._address], dtype=np.int64), d.qpos, d.qvel, d.qfrc_applied, d.ctrl,
                        d.actuator_force, idx, act, n_sub)

    def close(self) -> None:
        """Close the environment (its renderer and MuJoCo data)."""
        self.env.close()

    def find_frame(self, names):
        """As :meth:`adaptarm.sim.mujoco_plant.MujocoPlant.find_frame`, on the environment's model."""
        from .mujoco_plant import MujocoPlant

        return MujocoPlant.find_frame(self, names)

    def frame_kinematics(self, q, frame):
        """As :meth:`adaptarm.sim.mujoco_plant.MujocoPlant.frame_kinematics` (scratch data: the env is untouched)."""
        from .mujoco_plant import MujocoPlant

        return MujocoPlant.frame_kinematics(self, q, frame)

    @property
    def max_time(self) -> float | None:
        """How long an episode may last (``max_episode_steps × dt``), or ``None`` without a limit."""
        spec = getattr(self.env, "spec", None)
        steps = getattr(spec, "max_episode_steps", None) if spec is not None else None
        return None if steps is None else steps * self.control_dt

    def reset(self, q0, qd0) -> None:
        self.env.reset(seed=self.seed)
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        qpos[self.qadr] = q0
        qvel[self.dadr] = qd0
        self.env.unwrapped.set_state(qpos, qvel)
        self.steps = 0
        if self._hold_acts.size:
            self._hold_q = self.data.qpos[self._hold_qadr].copy()
            M = np.zeros((self.model.nv, self.model.nv))
            self._mj.mj_fullM(self.model, self.data, M)
            d = np.diag(M)[self._hold_dofs]
            self._hold_kd = 0.5 * d / self.control_dt
            self._hold_kp = self._hold_kd ** 2 / (4.0 * d)

    def state(self):
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy()

    def advance(self, tau, dt: float) -> None:
        if abs(dt - self.control_dt) > 1e-12 * self.control_dt:
            raise ConfigError("solver.control_dt", f"the environment steps {self.control_dt:g} s at a time, not {dt:g} s")
        a = self._action
        a[:] = 0.0
        a[self.act_ids] = np.clip(np.asarray(tau, dtype=float) / self.gear, self.low, self.high)
        if self._hold_acts.size:
            d = self.data
            th = -self._hold_kp * (d.qpos[self._hold_qadr] - self._hold_q) - self._hold_kd * d.qvel[self._hold_dofs]
            space = self.env.action_space
            a[self._hold_acts] = np.clip(th / self._hold_gear, np.asarray(space.low)[self._hold_acts],
                                         np.asarray(space.high)[self._hold_acts])
        _, _, terminated, _, _ = self.env.step(a)
        self.steps += 1
        self.applied_torque = self.data.actuator_force[self.act_ids] * self.model.actuator_gear[self.act_ids, 0]
        if terminated:
            raise EnvTerminated(f"the environment terminated the episode after {self.steps} steps")


def build_gym_plant(solver, model, robot_path=None) -> GymPlant:
    """``solver.plant = "gym"``: the environment ``solver.env`` (with ``env_kwargs``, an episode long
    enough for ``t_final``) as the plant, driving the robot's joints (``robot_path`` is unused: the
    environment brings its own model)."""
    env = make_env(solver.env, solver.env_kwargs, solver.t_final)
    joints = getattr(model, "joint_names", None)
    try:
        return GymPlant(env, joints=joints, seed=0)
    except ConfigError as exc:
        env.close()
        field = "robot.joints" if exc.field == "joints" else ("solver.env" if exc.field == "env" else exc.field)
        raise ConfigError(field, exc.message) from None


register_plant_kind(PlantKind(
    "gym", "a Gymnasium MuJoCo environment (solver.env) at its own control rate",
    sampled_only=True, own_rate=True, compares_model=True, build=build_gym_plant, extra="gym"))
