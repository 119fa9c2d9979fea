"""Rerun recordings, read back with Rerun's own reader (``rerun.chunk.RrdReader``): the entities, one row per
recorded sample on the ``t`` timeline, and values equal to the result's — not only that a file exists."""

import subprocess
import sys

import numpy as np
import pytest

from adaptarm.animate import joint_positions, link_lengths
from adaptarm.errors import AdaptarmError, MissingExtraError
from adaptarm.experiments import build_scenario, ge1997_config, run_scenario

pytest.importorskip("rerun")

from rerun.chunk import RrdReader  # noqa: E402

from adaptarm.recording import write_recording  # noqa: E402


@pytest.fixture(scope="module")
def case2():
    """The paper's Case 2 over 4.5 s: the payload event at 4 s inside it."""
    return run_scenario(build_scenario(ge1997_config(2, t_final=4.5)))


def read_back(path) -> dict:
    """entity path → (times in s, its data column — scalars, strips, positions or text — as a list), the chunks
    of one entity joined in order."""
    out = {}
    for ch in RrdReader(path).stream():
        if ch.is_empty or ch.entity_path == "/__properties":
            continue
        rb = ch.to_record_batch().to_pydict()
        data = [k for k in rb if k.endswith((":scalars", ":strips", ":positions", ":text"))]
        assert len(data) == 1, (ch.entity_path, list(rb))
        t = [v.total_seconds() for v in rb["t"]] if "t" in rb else [None] * ch.num_rows
        old = out.get(ch.entity_path, ([], []))
        out[ch.entity_path] = (old[0] + t, old[1] + rb[data[0]])
    return out


def test_a_recording_holds_the_arm_the_path_and_every_signal(case2, tmp_path):
    """Every recorded signal with numbers is a scalar entity with one row per sample at the result's times, equal
    to the result's values (float64 written, float64 read: exact); the arm's strip is the planar drawing's joint
    positions (z = 0) at every sample; the reference and the trace are static; the payload event is a text entry
    at 4 s."""
    res = case2
    path = write_recording(res, tmp_path / "run.rrd")
    got = read_back(path)
    n = res.t.size
    t, tau0 = got["/signals/tau/0"]
    np.testing.assert_allclose(t, res.t, rtol=0, atol=1.5e-9)  # durations are whole nanoseconds
    np.testing.assert_array_equal(np.array(tau0)[:, 0], res.tau[:, 0])
    for name in ("e/1", "r/0", "weight_norm", "Gx_hat_norm", "q/1", "error_norm"):
        values = np.array(got[f"/signals/{name}"][1])[:, 0]
        ref = res.error_norm if name == "error_norm" else (
            res.signals[name.split("/")[0]][:, int(name.split("/")[1])] if "/" in name else res.signals[name])
        assert values.shape == (n,)
        np.testing.assert_array_equal(values, ref)
    assert "/signals/V" not in got  # all NaN without ideal weights: not written
    arm = got["/world/arm"][1]
    assert len(arm) == n
    pts = joint_positions(res.q, link_lengths(res))
    for i in (0, n // 2, n - 1):
        strip = np.array(arm[i][0])
        np.testing.assert_allclose(strip[:, :2], pts[i], atol=1e-6)  # Rerun stores points as float32
        assert np.all(strip[:, 2] == 0.0)
    tip = np.array(got["/world/tip"][1])
    np.testing.assert_allclose(tip[:, 0, :2], res.x, atol=1e-6)  # one point per row
    assert got["/world/reference"][0] == [None] and got["/world/trace"][0] == [None]  # static
    times, texts = got["/events"]
    assert times == [4.0] and texts == [["payload 0.5 kg"]]


def test_the_cli_writes_recordings_and_refuses_bad_paths(case2, tmp_path):
    """`adaptarm view RESULT --out F.rrd` and `simulate … --rerun F.rrd`: exit 0 and a readable recording; a path
    that is not .rrd or cannot be written is one line, exit 2 — for simulate before the run starts."""
    res_path = case2.save(tmp_path / "r.npz")
    run = lambda *a: subprocess.run([sys.executable, "-m", "adaptarm", *a], capture_output=True, text=True, timeout=600)
    r = run("view", str(res_path), "--out", str(tmp_path / "v" / "r.rrd"))
    assert r.returncode == 0, r.stderr
    assert len(read_back(tmp_path / "v" / "r.rrd")["/signals/tau/1"][0]) == case2.t.size
    for bad, needle in ((tmp_path / "r.txt", "--out: r.txt: a Rerun recording is written as .rrd"),
                        (res_path / "x.rrd", "--out:")):
        r = run("view", str(res_path), "--out", str(bad))
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("adaptarm:")]
        assert r.returncode == 2 and len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr
    cfg = tmp_path / "c.toml"
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cfg.write_text((root / "configs" / "ge1997_case2.toml").read_text().replace("t_final = 10.0", "t_final = 0.2"))
    r = run("simulate", str(cfg), "--out", str(tmp_path / "s"), "--quiet", "--no-figures", "--rerun",
            str(tmp_path / "s" / "run.rrd"))
    assert r.returncode == 0, r.stderr
    assert len(read_back(tmp_path / "s" / "run.rrd")["/world/arm"][1]) == 201
    r = run("simulate", str(cfg), "--out", str(tmp_path / "s2"), "--quiet", "--rerun", str(tmp_path / "run.rr"))
    assert r.returncode == 2 and "--rerun: run.rr: a Rerun recording is written as .rrd" in r.stderr
    assert not (tmp_path / "s2" / "result.npz").exists()  # refused before the run


def test_a_spatial_arm_is_posed_from_its_robot_model(tmp_path):
    """A URDF arm's strip is its robot model's skeleton(q) at every sample (the tip within 1e-6 m of the recorded
    x: the skeleton ends at the task frame)."""
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from adaptarm.experiments import load_config, replace_fields
    from adaptarm.experiments.scenario import build_robot

    root = Path(__file__).resolve().parents[1]
    cfg = replace_fields(load_config(root / "configs" / "ur5_circle.toml"), {"solver.plant": "internal",
                                                                             "solver.t_final": 0.05})
    res = run_scenario(build_scenario(cfg))
    robot = build_robot(cfg.robot, cfg.solver)
    got = read_back(write_recording(res, tmp_path / "ur5.rrd", robot.skeleton))
    arm = got["/world/arm"][1]
    assert len(arm) == res.t.size
    for i in (0, res.t.size - 1):
        strip = np.array(arm[i][0])
        np.testing.assert_allclose(strip, robot.skeleton(res.q[i]), atol=1e-6)
        np.testing.assert_allclose(strip[-1], res.x[i, :3], atol=1e-6)


def test_recording_refusals(case2, tmp_path, monkeypatch):
    with pytest.raises(AdaptarmError, match="a Rerun recording is written as .rrd"):
        write_recording(case2, tmp_path / "a.rerun")
    import adaptarm.recording as rec

    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'adaptarm\[rerun\]'"):
        rec._rr()
    assert not list(tmp_path.iterdir())
