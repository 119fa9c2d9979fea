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
    with pytest.raises(AdaptarmError, match="planar arms"):
        link_lengths(SimpleNamespace(config={"robot": {"model": "urdf", "name": "ur5"}}))
    with pytest.raises(AdaptarmError, match=".gif or .mp4"):
        animate(two_link, tmp_path / "a.png")
    with pytest.raises(AdaptarmError, match="--fps"):
        animate(two_link, tmp_path / "a.gif", fps=0)
    with pytest.raises(AdaptarmError, match="frames"):
        animate(two_link, tmp_path / "a.gif", fps=1e6)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_cli_animate(two_link, tmp_path):
    two_link.save(tmp_path / "r.npz")
    run = lambda *a: subprocess.run([sys.executable, "-m", "adaptarm", *a], capture_output=True, text=True)
    r = run("animate", str(tmp_path / "r.npz"), "--out", str(tmp_path / "anim" / "r.gif"), "--fps", "5", "--dpi", "30")
    assert r.returncode == 0, r.stderr
    assert Image.open(tmp_path / "anim" / "r.gif").n_frames == 6
    r = run("animate", str(tmp_path / "r.npz"), "--out", str(tmp_path / "r.webm"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and ".gif or .mp4" in r.stderr
