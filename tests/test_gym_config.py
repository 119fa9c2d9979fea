"""A Gymnasium MuJoCo environment as the plant from a config (solver.plant = "gym"): the robot model is
the environment's own MJCF, the joints the task does not use are held, bad ids are one line."""

import copy
from pathlib import Path

import numpy as np
import pytest

from adaptarm.cli import main
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, load_config, parse_config, replace_fields, run_scenario

pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
PUSHER = ROOT / "configs" / "pusher_circle.toml"


def test_pusher_circle_adaptive_beats_adaptation_off():
    """configs/pusher_circle.toml, all 7 joints (measured over 10 s: 0.66 mm against 3.58 mm rms in
    5–10 s); over 6 s the last 3 s of the adaptive run must be below half of adaptation off."""
    cfg = replace_fields(load_config(PUSHER), {"solver.t_final": 6.0})
    on = run_scenario(build_scenario(cfg))
    off = run_scenario(build_scenario(replace_fields(cfg, {"controller.adapt": False})))
    late = on.t > 3.0
    rms = lambda r: float(np.sqrt(np.mean(np.sum(r.e[late] ** 2, axis=1))))
    assert on.ok and off.ok and on.info["control_dt"] == pytest.approx(0.01)
    assert on.info["consistency"]["frame"] == "tips_arm" and on.info["consistency"]["gap_x"] < 1e-12
    assert rms(on) < 0.5 * rms(off), (rms(on), rms(off))
    assert np.abs(on.tau).max() <= 2.0 + 1e-9  # the environment's own actuator limits


def test_joints_the_task_does_not_use_are_held():
    cfg = replace_fields(load_config(PUSHER), {
        "robot.joints": ["r_shoulder_pan_joint", "r_shoulder_lift_joint", "r_elbow_flex_joint"],
        "initial.q": [0.0, 0.3, -1.2], "solver.t_final": 2.0})
    scn = build_scenario(cfg)
    from adaptarm.experiments.scenario import gym_plant

    res = run_scenario(scn)
    assert res.ok and res.info["held_joints"] == ["r_upper_arm_roll_joint", "r_forearm_roll_joint",
                                                   "r_wrist_flex_joint", "r_wrist_roll_joint"]
    # replay: the same plant, the recorded torques; the held joints stay where the reset left them
    plant = gym_plant(scn)
    try:
        plant.reset(scn.q0, scn.qd0)
        held = plant._hold_qadr
        start = plant.data.qpos[held].copy()
        for tau in res.tau[:-1]:
            plant.advance(tau, plant.control_dt)
        assert np.abs(plant.data.qpos[held] - start).max() < 1e-3  # rad, after 2 s of a moving arm
    finally:
        plant.env.close()


def test_gym_bad_input(capsys, tmp_path):
    base = load_config(PUSHER).model_dump(mode="json")
    cases = (({"solver.env": "Nope-v9"}, "solver.env: no Gymnasium environment 'Nope-v9' is installed"),
             ({"solver.env": "CartPole-v1", "solver.env_kwargs": {}}, "solver.env: CartPole-v1 .* has no MuJoCo model"),
             ({"robot.joints": ["r_shoulder_pan_joint", "nosuch"]}, "robot.joints: the MuJoCo model has no joint 'nosuch'"),
             ({"robot.frame": "nosuch"}, "robot.frame: the MJCF has no site or body 'nosuch'"))
    for changes, match in cases:
        d = copy.deepcopy(base)
        for key, value in changes.items():
            table, _, field = key.partition(".")
            d[table][field] = value
        with pytest.raises(ConfigError, match=match):
            run_scenario(build_scenario(parse_config(d)))
    d = copy.deepcopy(base)
    d["solver"]["env"] = None
    with pytest.raises(ConfigError, match="solver.env"):
        parse_config(d)
    d = copy.deepcopy(base)
    d["solver"]["plant"] = "internal"
    with pytest.raises(ConfigError, match="robot.path|solver.env"):
        parse_config(d)
    assert main(["simulate", str(PUSHER), "--set", "solver.env=Nope-v9", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "solver.env" in err[0]


@pytest.mark.parametrize("kwargs,needle", [
    ({"render_mode": "human"}, "render_mode: a run is headless"),
    ({"width": 4096}, "width: a run is headless"),
    ({"xml_file": "./fifo.xml"}, "xml_file: give the model as robot.path"),
    ({"frame_skip": 0}, "frame_skip: must be a whole number from 1 to 1000"),
    ({"frame_skip": 10**9}, "frame_skip: must be a whole number from 1 to 1000"),
    ({"reset_noise_scale": float("inf")}, "reset_noise_scale: must be finite"),
    ({"anything": "text"}, "a headless run takes numbers and true/false"),
])
def test_env_kwargs_a_headless_run_cannot_take_are_refused_before_gymnasium_sees_them(kwargs, needle):
    """render_mode = "human" aborted the process in GLFW and xml_file let Gymnasium open any path (a FIFO
    hung it): both refused by the config, before gymnasium.make, in one line naming the key."""
    d = load_config(PUSHER).model_dump(mode="json")
    d["solver"]["env_kwargs"] = kwargs
    with pytest.raises(ConfigError) as exc:
        parse_config(d)
    assert exc.value.field == "solver.env_kwargs" and needle in str(exc.value)
    d["solver"]["env_kwargs"] = {"frame_skip": 2, "reset_noise_scale": 0.0}
    assert parse_config(d).solver.env_kwargs == {"frame_skip": 2, "reset_noise_scale": 0.0}


def test_export_takes_the_period_the_environment_runs_the_controller_at(tmp_path, capsys):
    """Pusher's env steps every 0.01 s (frame_skip 5 × 2 ms): the exported step is 0.01 s, not solver.control_dt,
    and a --dt that differs is refused in one line (the weights would integrate 10× too slowly)."""
    from adaptarm.cli import main

    assert main(["export", str(PUSHER), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "step 0.01 s" in out, out
    header = next((tmp_path / "c").glob("*.h")).read_text()
    assert "ADAPTARM_DT 0.01" in header
    assert main(["export", str(PUSHER), "--out", str(tmp_path / "d"), "--dt", "0.001"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["adaptarm: error: --dt: 0.001 s, but the scenario's controller runs every 0.01 s (the gym plant's own"
                   " period): its weights would integrate at the wrong rate; omit --dt"], err


def test_the_applied_torque_of_a_geared_environment_is_the_joint_torque():
    """Reacher's motors have gear 200: the torque the plant reports is the joint's (actuator force × gear), the
    commanded one within the control range (float32 actions: 1e-6), not the actuator force 200× smaller."""
    import gymnasium as gym

    from adaptarm.sim.gym_plant import GymPlant

    env = gym.make("Reacher-v5")
    try:
        plant = GymPlant(env, joints=["joint0", "joint1"])
        assert np.all(plant.gear == 200.0)
        plant.reset(np.array([0.1, 0.2]), np.zeros(2))
        tau = np.array([20.0, -10.0])
        plant.advance(tau, plant.control_dt)
        np.testing.assert_allclose(plant.applied_torque, tau, rtol=1e-6)
        plant.advance(np.array([500.0, 0.0]), plant.control_dt)  # past the control range: clipped at gear × 1
        np.testing.assert_allclose(plant.applied_torque, [200.0, 0.0], rtol=1e-6, atol=1e-6)
    finally:
        env.close()
