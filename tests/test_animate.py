"""The animation draws the arm the simulator moved: its tip is the recorded x."""

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from adaptarm.animate import animate, joint_positions, link_lengths
from adaptarm.errors import AdaptarmError
from adaptarm.experiments import build_scenario, ge1997_config, run_scenario


@pytest.fixture(scope="module")
def two_link():
    return run_scenario(build_scenario(ge1997_config(2, t_final=1.0)))


def test_drawn_tip_is_the_recorded_task_position(two_link):
    pts = joint_positions(two_link.q, link_lengths(two_link))
    # forward kinematics of the drawing against the plant's own x(q): exact up to rounding
    np.testing.assert_allclose(pts[:, -1, :], two_link.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 1, :], axis=1), 1.0, atol=1e-12)  # l1 = 1 m


def test_planar_three_link_tip_and_link_lengths(planar3_pose_run):
    res = planar3_pose_run
    pts = joint_positions(res.q, link_lengths(res))
    np.testing.assert_allclose(pts[:, -1, :], res.x[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=1), axis=2), [[0.5, 0.4, 0.3]] * len(res.t), atol=1e-12)


def test_gif_has_one_frame_per_frame_time(two_link, tmp_path):
    path = animate(two_link, tmp_path / "a.gif", fps=10, speed=0.5, dpi=40)
    im = Image.open(path)
    assert im.n_frames == 21  # 1 s of simulation at 0.5 s per second of video, 10 fps: 20 intervals
    assert im.size == (200, 200)


def test_refuses_what_it_cannot_draw(two_link, tmp_path):
    with pytest.raises(AdaptarmError, match="planar arms"):  # a URDF arm is drawn by animate_3d instead
        link_lengths(SimpleNamespace(config={"robot": {"model": "urdf", "name": "ur5"}}))
    with pytest.raises(AdaptarmError, match=".gif or .mp4"):
        animate(two_link, tmp_path / "a.png")
    with pytest.raises(AdaptarmError, match="--fps"):
        animate(two_link, tmp_path / "a.gif", fps=0)
    with pytest.raises(AdaptarmError, match="frames"):
        animate(two_link, tmp_path / "a.gif", fps=1e6)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_a_gif_too_big_for_memory_is_refused_before_a_frame_is_drawn(two_link, tmp_path, monkeypatch):
    """The GIF writers hold every frame until the file is written: 1,001 frames of 3000x3000 px (dpi 600) would be
    ~45 GB. Refused up front in one line with the estimate; the same frames as an .mp4 (streamed) pass the check."""
    from pathlib import Path

    import adaptarm.animate as an

    with pytest.raises(AdaptarmError) as e:
        animate(two_link, tmp_path / "a.gif", fps=1000, dpi=600)
    msg = str(e.value)
    assert "1001 frames of 3000x3000 px" in msg and "~45.0 GB" in msg and "--dpi" in msg and "\n" not in msg
    assert not list(tmp_path.iterdir())
    an.check_memory(1001, 3000, 3000, Path("a.mp4"))  # streamed: no estimate applies
    # the allowance is the smaller of the fixed cap and half the free memory
    monkeypatch.setattr(an.os, "sysconf", lambda k: 4096 if k == "SC_PAGE_SIZE" else 1000)
    assert an._memory_cap() == 2048000
    with pytest.raises(AdaptarmError, match="more than the 0.0 GB"):
        an.check_memory(21, 200, 200, Path("a.gif"))


def test_recorded_link_lengths_are_checked(two_link):
    """A result handed over with its planar ``lengths`` as text (or too few, or negative) is a one-line error,
    not a numpy traceback inside the animation."""
    for bad in (["a", "b"], [1.0], [1.0, -1.0], "1 1", [1.0, float("inf")]):
        res = SimpleNamespace(config={"robot": {"model": "planar", "lengths": bad}}, signals=two_link.signals)
        with pytest.raises(AdaptarmError, match="robot.lengths is .*, not 2 finite positive lengths"):
            link_lengths(res)
    res = SimpleNamespace(config={"robot": {"model": "ge1997_two_link", "l1": "1"}}, signals=two_link.signals)
    with pytest.raises(AdaptarmError, match="robot.l1/l2"):
        link_lengths(res)
    np.testing.assert_array_equal(link_lengths(two_link), [1.0, 1.0])


def test_cli_animate(two_link, tmp_path):
    two_link.save(tmp_path / "r.npz")
    run = lambda *a: subprocess.run([sys.executable, "-m", "adaptarm", *a], capture_output=True, text=True)
    r = run("animate", str(tmp_path / "r.npz"), "--out", str(tmp_path / "anim" / "r.gif"), "--fps", "5", "--dpi", "30")
    assert r.returncode == 0, r.stderr
    assert Image.open(tmp_path / "anim" / "r.gif").n_frames == 6
    r = run("animate", str(tmp_path / "r.npz"), "--out", str(tmp_path / "r.webm"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and ".gif or .mp4" in r.stderr


def _spatial_run(config, **changes):
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from adaptarm.experiments import load_config, replace_fields

    root = Path(__file__).resolve().parents[1]
    cfg = replace_fields(load_config(root / "configs" / config), {"solver.t_final": 0.3, **changes})
    return run_scenario(build_scenario(cfg))


@pytest.mark.parametrize("config,changes", [("ur5_circle.toml", {}),  # 6-D pose, MuJoCo plant
                                            ("panda_circle.toml", {"solver.plant": "internal"})])  # 7 joints, redundant
def test_3d_animation_draws_the_recorded_tip(tmp_path, config, changes):
    """Any URDF arm in 3-D: the skeleton's last point (the drawn tip) is the recorded task position
    at every frame (1e-9 m: the same forward kinematics); frames and progress as many as frame times."""
    from adaptarm.animate import animate_3d
    from adaptarm.experiments import parse_config
    from adaptarm.experiments.scenario import build_robot

    res = _spatial_run(config, **changes)
    cfg = parse_config(res.config)
    robot = build_robot(cfg.robot, cfg.solver)
    seen = []
    path, tips = animate_3d(res, tmp_path / "a.gif", robot.skeleton, fps=10, speed=0.1, dpi=30,
                            progress=lambda i, n: seen.append((i, n)))
    frames = Image.open(path).n_frames
    nf = int(np.floor((res.t[-1] - res.t[0]) / 0.1 * 10)) + 1  # the frame times of 0.3 s at 0.1 s per second, 10 fps
    assert frames == tips.shape[0] == nf >= 30 and seen[-1] == (nf, nf)
    idx = np.minimum(np.searchsorted(res.t, res.t[0] + np.arange(nf) * 0.01 - 1e-12), res.t.size - 1)
    np.testing.assert_allclose(tips, res.x[idx, :3], atol=1e-9)


def test_3d_animation_of_an_mjcf_arm_and_the_cli(tmp_path):
    pytest.importorskip("mujoco")
    from pathlib import Path

    from adaptarm.animate import animate_3d
    from adaptarm.robots.mjcf import MujocoArm

    root = Path(__file__).resolve().parents[1]
    xml = root / "tests" / "data" / "arm3.xml"
    cfg = {"name": "arm3", "robot": {"model": "mjcf", "path": str(xml), "frame": "tip",
                                      "joints": ["yaw", "shoulder", "elbow"], "hold": {"wrist": 0.3}},
           "initial": {"q": [0.2, -0.6, 1.2]},
           "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 3.14159},
           "controller": {"K": 100.0, "networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
           "solver": {"plant": "mujoco", "t_final": 0.3}}
    from adaptarm.experiments import parse_config

    res = run_scenario(build_scenario(parse_config(cfg)))
    arm = MujocoArm.from_file(xml, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.3})
    _, tips = animate_3d(res, tmp_path / "m.gif", arm.skeleton, fps=10, speed=0.1, dpi=30)
    idx = np.minimum(np.searchsorted(res.t, res.t[0] + np.arange(tips.shape[0]) * 0.01 - 1e-12), res.t.size - 1)
    np.testing.assert_allclose(tips, res.x[idx, :3], atol=1e-9)
    res.save(tmp_path / "m.npz")
    r = subprocess.run([sys.executable, "-m", "adaptarm", "animate", str(tmp_path / "m.npz"), "--out",
                        str(tmp_path / "cli.gif"), "--fps", "5", "--dpi", "30", "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert Image.open(tmp_path / "cli.gif").n_frames == 2


def _gl():
    pytest.importorskip("mujoco")
    from adaptarm.animate import gl_backend_problem

    problem = gl_backend_problem()
    if problem:
        pytest.skip(f"no GL backend for MuJoCo's renderer here: {problem}")


@pytest.mark.parametrize("config,changes", [("ur5_circle.toml", {}),  # 6-D pose, MuJoCo plant
                                            ("panda_circle.toml", {"solver.plant": "internal"})])  # 7 joints, redundant
def test_mujoco_render_of_a_urdf_arm(tmp_path, config, changes):
    """MuJoCo's offscreen renderer: the task frame of the render model (its own kinematics, from the URDF)
    is the recorded task position at every frame (1e-9 m); every frame shows the arm (pixels off the
    sky's two colours), and the arm moves between the first frame and the last."""
    _gl()
    from adaptarm.animate import animate_mujoco
    from adaptarm.experiments import parse_config
    from adaptarm.experiments.scenario import build_robot

    res = _spatial_run(config, **changes)
    cfg = parse_config(res.config)
    robot = build_robot(cfg.robot, cfg.solver)
    seen = []
    path, tips = animate_mujoco(res, tmp_path / "r.gif", robot, fps=10, speed=0.1, dpi=30,
                                progress=lambda i, n: seen.append((i, n)))
    nf = int(np.floor((res.t[-1] - res.t[0]) / 0.1 * 10)) + 1
    idx = np.minimum(np.searchsorted(res.t, res.t[0] + np.arange(nf) * 0.01 - 1e-12), res.t.size - 1)
    assert tips.shape[0] == nf and seen[-1] == (nf, nf)
    np.testing.assert_allclose(tips, res.x[idx, :3], atol=1e-9)
    gif = Image.open(path)
    assert gif.n_frames == nf
    frames = []
    for k in (0, nf - 1):
        gif.seek(k)
        frames.append(np.asarray(gif.convert("RGB"), dtype=float))
    for f in frames:
        sky = np.median(f[-3:, :, :].reshape(-1, 3), axis=0)  # the bottom rows: the floor
        drawn = np.abs(f - sky).sum(axis=2) > 60
        assert drawn.mean() > 0.01, drawn.mean()
    assert np.abs(frames[0] - frames[1]).sum(axis=2).max() > 60
    # the tip's trace is drawn in its own orange, distinct from the arm, the floor and the reference
    last = frames[1]
    orange = (last[..., 0] > 180) & (last[..., 1] > 50) & (last[..., 1] < 170) & (last[..., 2] < 70)
    first = frames[0]
    orange0 = (first[..., 0] > 180) & (first[..., 1] > 50) & (first[..., 1] < 170) & (first[..., 2] < 70)
    assert orange.sum() > 20 and orange.sum() > 3 * orange0.sum(), (orange.sum(), orange0.sum())


def test_mujoco_render_of_an_mjcf_arm_through_the_cli_and_the_fallback(tmp_path):
    """``--renderer mujoco`` on an MJCF arm without geoms (capsules added); with no GL backend the CLI
    says so in one line and draws the skeleton (exit 0)."""
    _gl()
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cfg = {"name": "arm3", "robot": {"model": "mjcf", "path": str(root / "tests" / "data" / "arm3.xml"), "frame": "tip",
                                      "joints": ["yaw", "shoulder", "elbow"], "hold": {"wrist": 0.3}},
           "initial": {"q": [0.2, -0.6, 1.2]},
           "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 3.14159},
           "controller": {"K": 100.0, "networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
           "solver": {"plant": "mujoco", "t_final": 0.3}}
    from adaptarm.experiments import parse_config

    res = run_scenario(build_scenario(parse_config(cfg)))
    res.save(tmp_path / "m.npz")
    import os

    base = [sys.executable, "-m", "adaptarm", "animate", str(tmp_path / "m.npz"), "--fps", "5", "--dpi", "30", "--quiet"]
    r = subprocess.run(base + ["--out", str(tmp_path / "mj.gif"), "--renderer", "mujoco"], capture_output=True, text=True,
                       env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0 and "note" not in r.stderr, r.stderr
    assert Image.open(tmp_path / "mj.gif").n_frames == 2
    r = subprocess.run(base + ["--out", str(tmp_path / "fb.gif")], capture_output=True, text=True,
                       env={**os.environ, "MUJOCO_GL": "glx", "DISPLAY": ""})
    assert r.returncode == 0, r.stderr
    note = [line for line in r.stderr.splitlines() if line.startswith("note:")]
    assert len(note) == 1 and "drawing the skeleton" in note[0]
    assert Image.open(tmp_path / "fb.gif").n_frames == 2


def test_scale_bar_lengths_and_camera_framing():
    """The scale bar is a round length near a quarter of the path (1, 2 or 5 × 10ᵏ m); the "path" camera looks at
    the centre of the task path from 3× its extent (at least 0.25 m), the "arm" camera at everything."""
    from adaptarm.animate import framing, nice_length

    assert [nice_length(e) for e in (0.1, 0.2, 0.04, 1.0, 3.0, 0.009)] == [0.02, 0.05, 0.01, 0.2, 0.5, 0.002]
    theta = np.linspace(0, 2 * np.pi, 50)
    circle = np.c_[0.5 + 0.1 * np.cos(theta), 0.1 + 0.1 * np.sin(theta), np.full(50, 0.25)]
    arm = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.9], [0.5, 0.1, 0.25]])
    look, dist, extent = framing("path", circle, arm)
    np.testing.assert_allclose(look, [0.5, 0.1, 0.25], atol=2e-3)
    assert extent == pytest.approx(0.2, rel=1e-2) and dist == pytest.approx(0.6, rel=1e-2)
    look, dist, _ = framing("arm", circle, arm)
    np.testing.assert_allclose(look, [0.3, 0.1, 0.45], atol=2e-3) and dist == pytest.approx(2.0 * 0.9 + 0.2)
    with pytest.raises(AdaptarmError, match="--camera: expected one of path, arm"):
        framing("top", circle, arm)
