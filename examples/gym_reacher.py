"""The paper's controller closing the loop through a Gymnasium MuJoCo environment (Reacher-v5).

The environment runs at its own rate (50 Hz: frame skip 2 × 10 ms); the controller reads q, q̇
from the env's MuJoCo data by joint name, sends τ through the env's actuators as actions
(τ / gear, clipped to the action space) and never sees the arm's armature (1 kg·m²) or joint
damping — it learns them. The fingertip follows a 4 cm circle; adaptation against the same
controller with adaptation off. Needs the extra ``gym`` (``gymnasium[mujoco]``).

    python examples/gym_reacher.py [seconds]
"""

import sys

import numpy as np

import adaptarm as aa
from adaptarm.rbf import make_network
from adaptarm.results import tracking_metrics
from adaptarm.robots import PlanarKinematics
from adaptarm.sim import GymPlant, simulate_sampled


def run(adapt: bool, seconds: float = 10.0) -> aa.SimulationResult:
    try:
        import gymnasium as gym
    except ImportError:  # the library's one line, as the command line gives it
        raise aa.MissingExtraError("examples/gym_reacher.py (a Gymnasium environment as the plant)",
                                          "gym") from None

    env = gym.make("Reacher-v5", max_episode_steps=int(round(seconds / 0.02)) + 1)
    plant = GymPlant(env, joints=("joint0", "joint1"), seed=0)
    kin = PlanarKinematics((0.1, 0.11))  # body1 at 0.1 m, the fingertip 0.11 m further
    q0 = np.array([0.3, 1.2])
    x0 = kin.forward_kinematics(q0)
    reference = aa.Circle(center=tuple(x0 - [0.04, 0.0]), radius=0.04, omega=1.5)  # starts at x(q0)
    nets = (make_network(2, 2, 2, nodes=10), make_network(2, 2, 4, nodes=10), make_network(2, 1, 2, nodes=10))
    controller = aa.RBFTaskSpaceController(kin, *nets, K=200.0, Lambda=20.0, Gamma=300.0, Q=300.0, N=1.0,
                                           adapt=adapt)
    try:
        return simulate_sampled(plant, controller, reference, q0=q0, t_final=seconds)
    finally:
        env.close()


def main(seconds: float = 10.0) -> dict:
    out = {}
    for adapt in (False, True):
        res = run(adapt, seconds)
        m = tracking_metrics(res, [(0.0, seconds / 2), (seconds / 2, seconds)])
        out["adaptive" if adapt else "adaptation_off"] = {
            "status": res.status, "rms_error": m["rms_error"], "rms_error_second_half": m[f"rms_error_{seconds / 2:g}_{seconds:g}".replace(".", "p")],
            "max_torque": max(m["max_torque"]), "saturated_samples": res.info["saturated_samples"],
            "control_dt": res.info["control_dt"], "backend": res.info["backend"]}
    return out


if __name__ == "__main__":
    try:
        r = main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
    except aa.AdaptarmError as exc:
        print(f"gym_reacher: error: {exc}", file=sys.stderr)
        sys.exit(2)
    for name, m in r.items():
        print(f"{name:>15}: rms error {m['rms_error'] * 1e3:.2f} mm (second half {m['rms_error_second_half'] * 1e3:.2f} mm),"
              f" max |τ| {m['max_torque']:.2f} N·m, {m['saturated_samples']} saturated samples,"
              f" {1 / m['control_dt']:.0f} Hz, {m['backend']} [{m['status']}]")
