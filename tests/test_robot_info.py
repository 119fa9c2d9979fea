"""`adaptarm robot`: what an arm is, and gains that carry over from one arm to another; the margin
refusal names the task row and a value that passes; the defects met on real arms."""

import re
from pathlib import Path

import numpy as np
import pytest

from adaptarm.cli import main
from adaptarm.errors import ConfigError

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from adaptarm.experiments import build_scenario, parse_config  # noqa: E402
from adaptarm.experiments.robot_info import robot_info  # noqa: E402
from adaptarm.stability import inverse_task_inertias, sampled_margins  # noqa: E402


def test_robot_info_panda():
    info = robot_info("panda", control_dt=1e-3)
    assert info["dof"] == 9 and info["frame"] == "panda_hand"
    j4 = next(j for j in info["joints"] if j["name"] == "panda_joint4")
    assert j4["type"] == "revolute" and j4["upper"] < 0  # the URDF's limits, as loaded
    assert [j["type"] for j in info["joints"]][-2:] == ["prismatic", "prismatic"]
    assert 10 < info["mass"] < 25
    assert "panda_hand_tcp" in info["frames"]
    lo = np.array([j["lower"] for j in info["joints"]])
    hi = np.array([j["upper"] for j in info["joints"]])
    assert np.all((np.array(info["q"]) > lo) & (np.array(info["q"]) < hi))  # the default q respects the limits
    pose = info["tasks"]["pose"]
    assert pose["kind"].startswith("redundant (3") and len(pose["K_rows"]) == 6
    assert pose["K_scalar"] <= min(pose["K_rows"]) * (1 + 1e-9)  # a bound for every row is the smallest


def test_scalar_bound_sits_on_the_margin():
    """K = k·I with k the reported scalar bound gives h·λmax(D_x⁻¹K) = 2 at the worst sampled
    configuration (the margin's own definition), to round-off."""
    from adaptarm.experiments.robot_info import _load, _near

    info = robot_info("ur5", control_dt=2e-3, samples=5)
    arm = _load("ur5", None, "position", None)
    qs = _near(arm, np.array(info["q"]), 5, np.random.default_rng(0))
    k = info["tasks"]["position"]["K_scalar"]
    worst = max(float(np.max(np.linalg.eigvals(Dx_inv * k).real)) for _, Dx_inv in inverse_task_inertias(arm, qs))
    assert worst * 2e-3 == pytest.approx(2.0, rel=1e-9)


def test_robot_command(capsys, tmp_path):
    assert main(["robot", "ur5", "--control-dt", "0.001"]) == 0
    out = capsys.readouterr().out
    assert "shoulder_pan_joint" in out and re.search(r"position\s+3-D, square", out) is None
    assert re.search(r"position\s+3-D, redundant \(3 null-space dimensions\)", out)
    assert re.search(r"pose\s+6-D, square", out)
    assert main(["robot", "ur5", "--json"]) == 0
    assert '"dof": 6' in capsys.readouterr().out
    for argv, field in ((["robot", "nosuch"], "robot.name"), (["robot", "ur5", "--control-dt", "0"], "--control-dt"),
                        (["robot", "ur5", "--q", "0,0"], "--q"), (["robot", "ur5", "--q", "a,b"], "--q"),
                        (["robot", "ur5", "--frame", "nosuch"], "robot.frame"),
                        (["robot", str(tmp_path / "missing.urdf")], "robot.path")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"adaptarm: error: {field}"), (argv, err)


PANDA_POSE = {"name": "pp", "robot": {"model": "urdf", "name": "panda", "task": "pose",
                                       "lock": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}},
              "initial": {"q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]},
              "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 3.14159},
              "controller": {"K": [300.0, 300.0, 300.0, 30.0, 30.0, 30.0],
                             "networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
              "solver": {"mode": "sampled", "t_final": 2.0}}


def test_margin_refusal_names_row_and_a_value_that_passes():
    from adaptarm.experiments import run_scenario

    scn = build_scenario(parse_config(PANDA_POSE))
    with pytest.raises(ConfigError, match=r"controller.K: sampled-data margin gone") as exc:
        run_scenario(scn)
    msg = str(exc.value)
    row, _, bound = re.search(r"task row (\d+): K = ([\d.]+) → below ([\d.]+)", msg).groups()
    K = np.diag([300.0, 300.0, 300.0, 30.0, 30.0, 30.0])
    K[int(row) - 1, int(row) - 1] = 0.98 * float(bound)  # the stated row below the stated value
    other = [float(v) for v in np.diag(K)]
    cfg = dict(PANDA_POSE, controller={**PANDA_POSE["controller"], "K": other})
    scn = build_scenario(parse_config(cfg))
    k_margin = next(m for m in sampled_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, 2.0, 1e-3)
                    if m.field == "controller.K")
    assert k_margin.used < 1.0


def test_continuous_mode_step_size_check():
    """finger_edu at dt = 2 ms with K = 300: RK4's stability interval (2.785) is passed; refused in one
    line naming K and the task row, and run anyway with stability_check = "warn" it diverges."""
    cfg = {"name": "fe", "robot": {"model": "urdf", "name": "finger_edu"}, "initial": {"q": [0.0, 0.6, -1.2]},
           "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 1.0},
           "controller": {"K": 300.0, "networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
           "solver": {"dt": 0.002, "t_final": 0.2}}
    from adaptarm.experiments import run_scenario

    with pytest.raises(ConfigError, match=r"controller.K: RK4 step-size margin gone: dt·λmax\(D_x⁻¹K\) = .* limit 2.785"
                                          r" .*task row \d"):
        run_scenario(build_scenario(parse_config(cfg)))
    cfg["solver"]["stability_check"] = "warn"
    with pytest.warns(UserWarning, match="RK4 step-size margin gone"):
        res = run_scenario(build_scenario(parse_config(cfg)))
    assert res.status == "diverged"
    cfg["solver"].update(dt=0.0002, stability_check="refuse")  # a tenth of the step passes and runs
    assert run_scenario(build_scenario(parse_config(cfg))).status == "success"


def test_registry_defects():
    from adaptarm.robots.kinematics import urdf_kinematics
    from adaptarm.robots.pinocchio_robot import PinocchioRobot
    from adaptarm.robots.registry import example_robots

    ur3, ur5 = PinocchioRobot.from_example("ur3"), PinocchioRobot.from_example("ur5")
    assert example_robots()["ur3"].urdf_path.name == "ur3_robot.urdf" and "UR5" in example_robots()["ur3"].note
    assert ur3.total_mass() < 0.7 * ur5.total_mass()  # the UR3 itself, not the UR5 under its name
    # a <mimic> tag on a fixed joint (TALOS's gripper) no longer blocks locking the joint it names
    talos = PinocchioRobot.from_example("talos_arm", lock={"gripper_left_joint": 0.0})
    assert "gripper_left_joint" not in talos.joint_names
    with pytest.raises(ConfigError, match="robot.path: this text is not a URDF"):
        urdf_kinematics("<foo/>" + "x" * 10000)
    with pytest.raises(ConfigError, match="robot.path"):
        urdf_kinematics("y" * 300)  # a name too long for the file system: one line, no OSError


def test_robot_command_with_locked_joints(capsys):
    """--lock holds joints as robot.lock does: the Panda with its fingers locked has 7 joints, and a
    6-D pose is then redundant by one; a bad --lock is one line."""
    assert main(["robot", "panda", "--lock", "panda_finger_joint1=0", "--lock", "panda_finger_joint2=0",
                 "--q", "0,-0.785,0,-2.356,0,1.571,0.785"]) == 0
    out = capsys.readouterr().out
    assert "7 moving joints" in out and re.search(r"pose\s+6-D, redundant \(1 null-space dimension\)", out)
    for bad, field in (("panda_finger_joint1", "--lock"), ("panda_finger_joint1=x", "--lock"),
                       ("nosuch=0", "robot.lock.nosuch")):
        assert main(["robot", "panda", "--lock", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"adaptarm: error: {field}"), err


def test_the_reported_conditioning_is_the_worst_near_q():
    """cond J in the report is the worst (largest) over the start and its sampled neighbours: at least the start's
    own, computed here independently (a report of the best would hide the singular neighbour)."""
    pytest.importorskip("pinocchio")
    from adaptarm.experiments.robot_info import robot_info
    from adaptarm.robots.pinocchio_robot import PinocchioRobot

    q = [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    info = robot_info("ur5", q=q, samples=12)
    arm = PinocchioRobot.from_example("ur5", frame=info["frame"], task="pose")
    own = float(np.linalg.cond(arm.jacobian(np.asarray(q))))
    reported = info["tasks"]["pose"]["cond_J"]
    assert reported >= own * (1 + 1e-9), (reported, own)  # a neighbour within ±0.2 rad is worse than the start


def test_robot_json_is_strict_json_for_a_joint_without_limits(tmp_path, capsys):
    """An MJCF hinge without a range has no limits: --json writes null there, not Infinity (which strict parsers
    refuse)."""
    import json

    from adaptarm.cli import main

    arm3 = Path(__file__).parent / "data" / "arm3.xml"
    free = tmp_path / "arm3_free_yaw.xml"
    free.write_text(arm3.read_text().replace('axis="0 0 1" range="-3 3" limited="true"', 'axis="0 0 1" limited="false"'))
    assert main(["robot", str(free), "--json", "--frame", "tip"]) == 0

    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")

    info = json.loads(capsys.readouterr().out, parse_constant=refuse)
    yaw = next(j for j in info["joints"] if j["name"] == "yaw")
    assert yaw["lower"] is None and yaw["upper"] is None


def test_robot_says_when_the_registry_entry_is_corrected(capsys):
    """example-robot-data's 'ur3' loads the UR5; adaptarm loads the UR3's own file and the report says so."""
    pytest.importorskip("pinocchio")
    from adaptarm.cli import main

    assert main(["robot", "ur3"]) == 0
    out = capsys.readouterr().out
    assert "note: example-robot-data's 'ur3' entry loads the UR5" in out
    assert main(["robot", "ur5"]) == 0 and "note:" not in capsys.readouterr().out


def test_lock_holds_a_joint_of_an_mjcf_arm(capsys):
    """--lock on an MJCF file holds the joint (as robot.hold does): arm3.xml's wrist locked leaves 3 moving joints;
    a joint it does not have is a one-line error naming the ones it has."""
    from adaptarm.cli import main

    arm3 = str(Path(__file__).parent / "data" / "arm3.xml")
    assert main(["robot", arm3, "--frame", "tip"]) == 0 and "4 moving joints" in capsys.readouterr().out
    assert main(["robot", arm3, "--frame", "tip", "--lock", "wrist=0.3"]) == 0
    out = capsys.readouterr().out
    assert "3 moving joints" in out and "wrist" not in out.split("frames")[0]
    assert main(["robot", arm3, "--frame", "tip", "--lock", "nosuch=0"]) == 2
    assert capsys.readouterr().err.strip() == ("adaptarm: error: --lock: the MJCF has no joint 'nosuch' among its arm's"
                                               " joints (yaw, shoulder, elbow, wrist)")


@pytest.mark.parametrize("xml,dof,frame", [("reacher.xml", 2, "fingertip"), ("pusher_v5.xml", 7, "tips_arm")])
def test_an_environment_mjcf_is_reported_as_its_arm(xml, dof, frame, capsys):
    """Gymnasium's Reacher and Pusher models: the arm is the actuated joints (the goal's and target's unactuated
    slides are not), and the default frame is the tip below the last of them, not the goal body."""
    gymnasium = pytest.importorskip("gymnasium")
    from adaptarm.cli import main

    path = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / xml
    assert main(["robot", str(path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(f"{dof} moving joints, end-effector frame {frame!r}, mass " + first.rsplit("mass ", 1)[1]), first


def test_a_singular_default_is_also_reported_at_a_well_conditioned_configuration(capsys):
    """At q = 0 the UR5's pose Jacobian is singular (wrist and shoulder aligned): the report said only that. It
    now also gives the margins near the best conditioned of 200 seeded configurations within the limits — a
    configuration whose own J, computed here, is well conditioned, and whose K bound is a finite positive number."""
    from adaptarm.robots.pinocchio_robot import PinocchioRobot

    info = robot_info("ur5", samples=4)
    pose = info["tasks"]["pose"]
    assert pose["cond_J"] > 1e8
    w = pose["well_conditioned"]
    arm = PinocchioRobot.from_example("ur5", frame=info["frame"], task="pose")
    q1 = np.asarray(w["q"])
    lo, hi = arm.joint_limits()
    assert np.all((q1 >= np.maximum(lo, -np.pi)) & (q1 <= np.minimum(hi, np.pi)))
    assert np.linalg.cond(arm.jacobian(q1)) < 50 and w["cond_J"] < 1e3
    assert np.isfinite(w["K_scalar"]) and w["K_scalar"] > 0
    assert "well_conditioned" not in info["tasks"]["position"]  # only where the given q is singular
    assert robot_info("ur5", samples=4)["tasks"]["pose"]["well_conditioned"]["q"] == w["q"]  # seeded
    assert main(["robot", "ur5"]) == 0
    out = capsys.readouterr().out
    assert "J is singular near this q" in out and "the best conditioned of 200 seeded draws" in out
