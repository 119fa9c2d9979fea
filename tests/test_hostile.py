"""Hostile and mistaken input: each case a one-line error (or a null), never a hang, a traceback or
a silent coercion. Each test fails on the code before its fix."""

from __future__ import annotations

import io
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from adaptarm.errors import ConfigError, ResultFileError
from adaptarm.experiments import ge1997_config, parse_config
from adaptarm.results import SimulationResult, load_result, tracking_metrics
from adaptarm.robots.registry import default_frame, urdf_tree

ROOT = Path(__file__).resolve().parents[1]

LINK = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
JOINT = ('<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><axis xyz="0 0 1"/>'
         '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def urdf(links, joints):
    return "<robot name='r'>" + "".join(LINK.format(x) for x in links) + "".join(
        JOINT.format(*j) for j in joints) + "</robot>"


def test_a_urdf_whose_joints_form_a_cycle_is_refused_not_walked_forever():
    cyclic = urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "b", "c"), ("j3", "c", "a")])
    with pytest.raises(ConfigError, match="cycle"):
        default_frame(cyclic)
    two_parents = urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "a", "c"), ("j3", "b", "c")])
    with pytest.raises(ConfigError, match="child of two joints"):
        urdf_tree(two_parents)
    detached = urdf(["base", "a", "b"], [("j0", "base", "a"), ("j1", "a", "b")] + [("j2", "b", "a")])
    with pytest.raises(ConfigError, match="two joints|cycle"):
        urdf_tree(detached)
    # a tree is still a tree
    root, children = urdf_tree(urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "b", "c")]))
    assert root == "a" and default_frame(urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "b", "c")])) == "c"


def _npy_header(shape, descr="<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_a_results_file_declaring_a_negative_shape_is_refused_before_anything_is_read(tmp_path):
    """A negative size placed before an 8 GiB signal used to pass the 4 GiB total (sizes summed)."""
    res = SimulationResult(t=np.zeros(2), signals={}, final_state=np.zeros(1))
    good = tmp_path / "good.npz"
    res.save(good)
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        dst.writestr("aaa.npy", _npy_header((-(2 ** 40),)))
        dst.writestr("signal.q.npy", _npy_header((2 ** 30,)))  # 8 GiB declared
        for info in src.infolist():
            dst.writestr(info, src.read(info))
    with pytest.raises(ResultFileError, match="negative shape"):
        load_result(bad)


def test_control_characters_in_a_path_field_are_one_line_errors(tmp_path):
    from adaptarm.experiments.sweep import load_sweep

    p = tmp_path / "sweep.toml"
    p.write_text('name = "t"\nbase = "ba\\u0000se.toml"\n[[parameters]]\nfield = "controller.K"\nvalues = [1.0]\n')
    with pytest.raises(ConfigError) as e:
        load_sweep(p)
    assert e.value.field == "base" and "control character" in str(e.value)


def test_a_bad_scheduler_address_is_a_one_line_error():
    pytest.importorskip("distributed")
    from adaptarm.experiments.cluster import dask_client

    with pytest.raises(ConfigError) as e:
        dask_client("foo://bar:1", "a sweep")
    assert e.value.field == "--scheduler" and "foo://bar:1" in str(e.value)


def test_every_controllers_networks_have_a_node_limit():
    d = ge1997_config(2).model_dump(mode="json")
    d["controller"] = {"type": "lewis_nn", "nodes": 100_000_000}
    from adaptarm.experiments import build_scenario

    with pytest.raises(ConfigError) as e:
        build_scenario(parse_config(d))  # refused before any centre is allocated
    assert e.value.field == "controller.nodes"


def test_a_misspelt_key_is_named_with_the_closest_valid_one():
    d = ge1997_config(2).model_dump(mode="json")
    d["reference"]["raduis"] = d["reference"].pop("radius")
    with pytest.raises(ConfigError) as e:
        parse_config(d)
    assert e.value.field == "reference.raduis"
    assert "unknown key 'raduis'" in str(e.value) and "did you mean 'radius'" in str(e.value)


def test_a_metrics_window_that_starts_at_the_last_sample_is_null():
    t = np.linspace(0.0, 1.0, 11)
    sig = {"x": np.zeros((11, 2)), "x_d": np.ones((11, 2)), "tau": np.zeros((11, 2)), "Gx_norm": np.ones(11),
           "Gx_hat_norm": np.ones(11), "weight_norm": np.zeros(11)}
    res = SimulationResult(t=t, signals=sig, final_state=np.zeros(1))
    m = tracking_metrics(res, windows=((0.0, 1.0), (1.0, 2.0), (0.5, 1.0)))
    assert m["rms_error_0_1"] == pytest.approx(np.sqrt(2.0))
    assert np.isnan(m["rms_error_1_2"])  # no time of the run inside
    assert m["rms_error_0p5_1"] == pytest.approx(np.sqrt(2.0))


def test_the_gym_example_without_gymnasium_gives_the_missing_extra_line():
    code = ("import sys, runpy; sys.modules['gymnasium'] = None; sys.argv = ['gym_reacher.py', '0.1'];"
            f" runpy.run_path({str(ROOT / 'examples' / 'gym_reacher.py')!r}, run_name='__main__')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr and "pip install 'adaptarm[gym]'" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_the_0_1_0_realtime_step_form_still_works_with_a_deprecation_warning():
    from adaptarm.controllers import RealtimeStepper
    from adaptarm.experiments import build_scenario

    ctl = build_scenario(ge1997_config(2)).controller
    st = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    q, qd = np.array([0.1, 1.4]), np.array([0.2, -0.1])
    ref = (np.array([1.1, 1.0]), np.array([0.0, 0.6]), np.array([-2.0, 0.0]))
    w = ctl.init_state()
    out_old, out_new = np.empty_like(w), np.empty_like(w)
    with pytest.warns(DeprecationWarning, match="0.1.0 form"):
        tau_old = st.step(q, qd, ref[0], ref[1], ref[2], w, out_old)
    tau_new = st.advance(q, qd, ref, w, out_new)
    np.testing.assert_array_equal(tau_old, tau_new)
    np.testing.assert_array_equal(out_old, out_new)
    with pytest.raises(TypeError, match="0.1.0 form"):
        st.step(q, qd, ref[0], ref[1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st.step(q, qd, ref)  # the current form warns nothing


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_real_time_step_converts_or_names_every_input(backend):
    """Found by mutation testing: the fast path's dtype and shape tests could be inverted unseen
    (every test gave float64 vectors). Integers and lists give the same τ as float64 vectors; a
    wrong length is refused naming the argument; the 0.1.0 form's errors and warning are exact."""
    from adaptarm.controllers import RealtimeStepper
    from adaptarm.errors import ShapeError
    from adaptarm.experiments import build_scenario

    ctl = build_scenario(ge1997_config(2)).controller
    q, qd = np.array([0.0, 1.0]), np.array([1.0, -1.0])
    ref = (np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.array([-2.0, 0.0]))
    floats = RealtimeStepper(ctl, dt=1e-3, backend=backend)
    others = RealtimeStepper(ctl, dt=1e-3, backend=backend)
    for _ in range(3):
        want = floats.step(q, qd, ref)
        got = others.step(q.astype(int), qd.tolist(), (ref[0].astype(np.int32), ref[1].tolist(), ref[2].astype(int)))
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(others.weights, floats.weights)
    good = {"q": q, "qd": qd, "x_d": ref[0], "xd_d": ref[1], "xdd_d": ref[2]}
    for name in good:
        args = {**good, name: np.zeros(3)}
        with pytest.raises(ShapeError, match=f"^{name}: "):
            floats.step(args["q"], args["qd"], (args["x_d"], args["xd_d"], args["xdd_d"]))
    with pytest.raises(TypeError, match="but got 5 arguments"):
        floats.step(q, qd, *ref[:2], ref[2])
    w = ctl.init_state()
    with pytest.warns(DeprecationWarning) as caught:
        floats.step(q, qd, *ref, w, np.empty_like(w))
    # the warning points at the caller's line, not into the library (under mutmut, whose wrapper
    # adds a frame, at the wrapper)
    import inspect

    assert caught[0].filename != inspect.getfile(RealtimeStepper)


def test_the_changelog_names_every_break_of_this_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in text and "### Deprecated" in text
    for name in ("compiled.backend", "simulate_sampled", "RealtimeStepper.step", "cond2"):
        assert name in text, name


@pytest.mark.parametrize("field,value,expected", [
    ("controller.K", "10", "valid number"), ("controller.adapt", "yes", "valid boolean"),
    ("controller.adapt", 0, "valid boolean"), ("solver.t_final", "10", "valid number"),
    ("controller.networks.D.nodes", 3.5, "valid integer"),
])
def test_config_types_are_strict(field, value, expected):
    """No string-to-number or number-to-bool coercion (``adapt = 0`` used to turn adaptation off
    quietly); an integer is still a valid float."""
    from adaptarm.experiments import replace_fields

    with pytest.raises(ConfigError) as e:
        replace_fields(ge1997_config(2), {field: value})
    assert e.value.field == field and expected in str(e.value)
    assert replace_fields(ge1997_config(2), {"controller.K": 20}).controller.K == 20.0


def test_a_storage_password_is_never_printed(tmp_path):
    from adaptarm.experiments.tune import _redacted, redact_url

    url = "postgresql://alice:S3cretPW@db.example:5432/studies"
    assert redact_url(url) == "postgresql://alice:***@db.example:5432/studies"
    assert redact_url("sqlite:////tmp/tune.db") == "sqlite:////tmp/tune.db"
    assert "S3cretPW" not in _redacted(f"could not connect to {url} as alice/S3cretPW", url)
    pytest.importorskip("optuna")
    out = subprocess.run([sys.executable, "-m", "adaptarm", "tune", str(ROOT / "configs" / "ur10_circle.toml"),
                          "--trials", "1", "--out", str(tmp_path / "out"),
                          "--storage", "mysql://alice:S3cretPW@127.0.0.1:1/db"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2 and "S3cretPW" not in out.stderr + out.stdout and "alice:***@" in out.stderr, out.stderr
    # the password as a query parameter (libpq's form) is as secret
    out = subprocess.run([sys.executable, "-m", "adaptarm", "tune", str(ROOT / "configs" / "ur10_circle.toml"),
                          "--trials", "1", "--out", str(tmp_path / "out2"),
                          "--storage", "postgresql://alice@127.0.0.1:1/db?password=S3cretPW"], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 2 and "S3cretPW" not in out.stderr + out.stdout and "password=***" in out.stderr, out.stderr


def test_an_unrelated_sqlite_file_in_out_is_not_given_optuna_tables(tmp_path):
    import sqlite3

    pytest.importorskip("optuna")
    db = tmp_path / "tune.db"
    with sqlite3.connect(db) as c:
        c.execute("CREATE TABLE invoices (id INTEGER)")
    out = subprocess.run([sys.executable, "-m", "adaptarm", "tune", str(ROOT / "configs" / "ur10_circle.toml"),
                          "--trials", "1", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "not an Optuna study" in out.stderr, out.stderr
    with sqlite3.connect(db) as c:
        tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert tables == {"invoices"}


def test_outputs_replace_a_symlink_never_write_through_it(tmp_path):
    """Every file a comparison writes (table, JSON, runs, figures) and a run's figures: a symlink
    planted at an output name is replaced by the output; its target is untouched."""
    from adaptarm.experiments import build_scenario, run_scenario
    from adaptarm.experiments.compare import run_comparison
    from adaptarm.plots import scenario_figures

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    names = ["comparison.csv", "comparison.json", "compare_path.png", "compare_error_torque.png", "ge1997.npz",
             "pd.npz"]
    for name in names:
        (out / name).symlink_to(victim)
    base = ge1997_config(2, t_final=0.2).model_dump(mode="json")
    run_comparison("t", base, {"ge1997": {}, "pd": {"type": "pd", "K": 10.0, "Lambda": 5.0}}, out)
    res = run_scenario(build_scenario(ge1997_config(2, t_final=0.2)))
    figs = tmp_path / "figs"
    figs.mkdir()
    first = scenario_figures(res, figs, "t")[0]
    first.unlink()
    first.symlink_to(victim)
    scenario_figures(res, figs, "t")
    assert victim.read_text() == "precious"
    for p in [out / name for name in names] + [first]:
        assert p.is_file() and not p.is_symlink(), p


def test_mjcf_includes_are_under_the_size_cap_too(tmp_path):
    """The 64 MiB cap covers the MJCF and everything it includes, checked before MuJoCo reads any."""
    from adaptarm._io import read_user_file
    from adaptarm.sim.mujoco_plant import MAX_MJCF_BYTES
    from adaptarm.sim.mujoco_plant import check_mjcf_files as _check_mjcf_files

    (tmp_path / "arm.xml").write_text('<mujoco><include file="parts.xml"/><worldbody/></mujoco>')
    (tmp_path / "parts.xml").write_text('<mujoco><include file="huge.xml"/></mujoco>')
    with open(tmp_path / "huge.xml", "wb") as fh:  # sparse: nothing is written
        fh.truncate(MAX_MJCF_BYTES + 1)
    with pytest.raises(ConfigError) as e:
        _check_mjcf_files(tmp_path / "arm.xml", read_user_file)
    assert e.value.field == "solver.mjcf" and "huge.xml" in str(e.value) and "included by arm.xml" in str(e.value)
    (tmp_path / "huge.xml").write_text("<mujoco/>")
    _check_mjcf_files(tmp_path / "arm.xml", read_user_file)  # small includes pass
    (tmp_path / "parts.xml").write_text("<mujoco><include file='/dev/zero'/></mujoco>")
    with pytest.raises(ConfigError, match="not a regular file"):
        _check_mjcf_files(tmp_path / "arm.xml", read_user_file)


def test_mesh_stripping_is_xml_not_a_regex():
    """A ``<visual>`` inside a comment used to delete everything up to the next ``</visual>`` (the
    joints with it); unclosed ``<visual`` tags made the regex quadratic. Now: elements, linear."""
    from adaptarm.robots.urdf import strip_meshes

    text = urdf(["a", "b"], [("j1", "a", "b")]).replace(
        "<link name=\"a\">", "<!-- <visual> old --><link name=\"a\"><visual><geometry><mesh filename=\"x.stl\"/>"
        "</geometry></visual><collision><geometry><box size=\"1 1 1\"/></geometry></collision>")
    out = strip_meshes(text)
    assert "<joint" in out and "j1" in out and "mesh" not in out and "collision" not in out and "<visual" not in out
    with pytest.raises(ConfigError, match="not a valid URDF"):
        strip_meshes("<robot>" + "<visual " * 20000)


def test_the_public_api_is_exactly_what_docs_api_md_lists():
    import re

    import adaptarm

    text = (ROOT / "docs" / "api.md").read_text()
    section = text.split("## The public API", 1)[1]
    documented = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", section))  # every bare name in backticks
    assert documented == set(adaptarm.__all__), documented ^ set(adaptarm.__all__)
    assert all(hasattr(adaptarm, n) for n in adaptarm.__all__)


def test_workers_get_the_storage_url_by_a_channel_that_does_not_print_it(tmp_path):
    """The URL reaches a worker job inside a StorageURL: repr/str of the job (tracebacks, a Dask
    dashboard or task log) show the redacted URL; unpickled in the worker it is the real one, and a
    worker given a StorageURL opens the study with it."""
    import pickle

    pytest.importorskip("optuna")
    from adaptarm.experiments.tune import StorageURL, _worker

    url = "postgresql://alice:S3cretPW@db.example:5432/studies"
    job = ({"name": "x"}, [], {}, 2, 2, (0.0, 1.0), None, StorageURL(url), "study")
    assert "S3cretPW" not in repr(job) and "S3cretPW" not in str(job) and "alice:***@" in repr(job)
    back = pickle.loads(pickle.dumps(job))
    assert back[7].reveal() == url
    import optuna

    sq = f"sqlite:///{tmp_path / 's.db'}"
    optuna.create_study(study_name="study", storage=sq)
    calls = {}

    class Probe(Exception):
        pass

    import adaptarm.experiments.tune as tune

    def fake_storage(optuna_, u):
        calls["url"] = u
        raise Probe

    old = tune._storage
    tune._storage = fake_storage
    try:
        with pytest.raises(Probe):
            _worker(job[:7] + (StorageURL(sq),) + job[8:] + (1, 0))
    finally:
        tune._storage = old
    assert calls["url"] == sq  # the worker opened the real URL


# ------------------------------------------------------------------ found by mutation testing
# URDF trees and output folders: each check below was loose enough that a mutant of
# robots/registry.py or _io.py (docs/mutation.md) passed the suite.


@pytest.mark.parametrize("text,message", [
    ("<robot", "not a valid URDF (XML error:"),
    (urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "a", "c"), ("j3", "b", "c")]),
     "not a valid URDF: link 'c' is the child of two joints ('j2' and 'j3'); the joints must form a tree"),
    (urdf(["a", "b"], [("j1", "a", "b"), ("j2", "b", "a")]),
     "not a valid URDF: its joints form a cycle (every link has a parent)"),
    # a cycle apart from the root, no link with two parents
    (urdf(["base", "a", "b"], [("j1", "a", "b"), ("j2", "b", "a")]),
     "not a valid URDF: its joints form a cycle through link 'b'"),
])
def test_each_urdf_tree_defect_is_a_robot_path_error(text, message):
    with pytest.raises(ConfigError) as info:
        urdf_tree(text)
    assert info.value.field == "robot.path" and info.value.message.startswith(message), info.value.message


def test_urdf_tree_reads_every_joint_and_skips_incomplete_ones():
    """A joint without a <child> (or <parent>) element is skipped, not the end of the list."""
    text = urdf(["a", "b", "c"], [("j1", "a", "b"), ("j2", "b", "c")]).replace(
        "<joint name=\"j1\"", '<joint name="broken" type="fixed"><parent link="a"/></joint><joint name="j1"', 1)
    root, children = urdf_tree(text)
    assert root == "a" and children == {"a": [("j1", "revolute", "b")], "b": [("j2", "revolute", "c")]}
    assert urdf_tree("<robot name='empty'/>") == ("", {})


def test_output_folder_errors_name_the_option_and_the_path(tmp_path):
    from adaptarm._io import OutputError, os_error_message, prepare_output_dir

    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputError) as info:
        prepare_output_dir(tmp_path / "afile", "--out")
    assert str(info.value) == f"--out: {tmp_path / 'afile'} exists and is not a directory"
    with pytest.raises(OutputError) as info:
        prepare_output_dir(tmp_path / "afile" / "sub" / "deeper", "--export")
    assert str(info.value) == (f"--export: cannot create {tmp_path / 'afile' / 'sub' / 'deeper'}: "
                               f"{tmp_path / 'afile'} is a file, not a directory")
    # parents are made, and the probe leaves nothing behind
    out = prepare_output_dir(tmp_path / "a" / "b" / "c")
    assert out.is_dir() and list(out.iterdir()) == []
    assert os_error_message(FileNotFoundError(2, "No such file or directory", "/x/y")) == "/x/y: No such file or directory"
    assert os_error_message(OSError("disk on fire"), "out.png") == "out.png: disk on fire"
    assert os_error_message(OSError()) == "OSError"


FIXED = '<joint name="{0}" type="fixed"><parent link="{1}"/><child link="{2}"/></joint>'


def tree(moving=(), fixed=()):
    """A URDF from (joint, parent, child) triples of revolute and of fixed joints."""
    links = {x for j in (*moving, *fixed) for x in j[1:]}
    return ("<robot name='r'>" + "".join(LINK.format(x) for x in sorted(links))
            + "".join(JOINT.format(*j) for j in moving) + "".join(FIXED.format(*j) for j in fixed) + "</robot>")


def test_default_frame_follows_the_stated_rule_on_small_trees():
    """The rule of robots/registry.py's docstring, case by case (each case a mutant had slipped by:
    Baxter and TIAGo have no joint above their branch, so the two-chain clause was never tested
    alone)."""
    from adaptarm.robots.registry import _walk, branch_frames

    chain = [("j1", "base", "l1"), ("j2", "l1", "l2"), ("j3", "l2", "l3")]
    # a plain chain: its last moving link, or the one rigid chain of fixed links that ends it
    assert default_frame(tree(chain)) == "l3" and _walk(tree(chain))[1:3] == (False, 3)
    assert branch_frames(tree(chain)) == [] and branch_frames(tree(chain, [("f1", "l3", "tool0")])) == []
    assert default_frame(tree(chain, [("f1", "l3", "flange_mount"), ("f2", "flange_mount", "tip_x")])) == "tip_x"
    # several fixed links at the end: the one named like a tool frame
    assert default_frame(tree(chain, [("f1", "l3", "camera"), ("f2", "l3", "tool0")])) == "tool0"
    assert default_frame(tree(chain, [("f1", "l3", "camera"), ("f2", "l3", "lamp")])) == "l3"
    # a gripper: two one-joint fingers below the hand; the frame is the hand
    hand = chain + [("g1", "l3", "finger_a"), ("g2", "l3", "finger_b")]
    assert default_frame(tree(hand)) == "l3" and _walk(tree(hand))[1:3] == (True, 3) and branch_frames(tree(hand)) == []
    # two two-joint arms on a torso that turns (one joint above the branch): ask for the frame
    arms = [("j0", "base", "torso"), ("a1", "torso", "a_1"), ("a2", "a_1", "a_tip"),
            ("b1", "torso", "b_1"), ("b2", "b_1", "b_tip")]
    with pytest.raises(ConfigError, match=r"branches into several chains at 'torso'; name the end-effector frame "
                                          r"\(for example one of a_tip, b_tip\)") as info:
        default_frame(tree(arms))
    assert info.value.field == "robot.frame" and branch_frames(tree(arms)) == ["a_tip", "b_tip"]
    # ... and with ten tool links the message names eight of them
    many = tree(arms, [(f"t{i}", "a_tip" if i < 5 else "b_tip", f"tool{i}") for i in range(10)])
    with pytest.raises(ConfigError) as info:
        default_frame(many)
    assert info.value.message.endswith("(for example one of " + ", ".join(sorted(f"tool{i}" for i in range(10))[:8]) + ")")
    # a fixed base with a one-joint wheel and a two-joint arm (no joint above the branch): its
    # frame would never move, so ask
    mobile = [("w", "base", "wheel"), ("a1", "base", "a_1"), ("a2", "a_1", "a_tip")]
    with pytest.raises(ConfigError, match="branches into several chains at 'base'"):
        default_frame(tree(mobile))
    # the same with a fixed joint between a turning link and the branch: one joint above it, so the
    # branch link is the frame
    turned = [("j0", "base", "l0"), ("w", "torso", "wheel"), ("a1", "torso", "a_1"), ("a2", "a_1", "a_tip")]
    assert default_frame(tree(turned, [("f", "l0", "torso")])) == "torso"
    assert _walk(tree(turned, [("f", "l0", "torso")]))[2] == 1
    # two one-joint children of a fixed base: no long chain, the base is the branch
    assert default_frame(tree([("p", "base", "left"), ("q", "base", "right")])) == "base"


def test_atomic_writes_keep_bytes_and_figures_keep_their_resolution(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from adaptarm._io import atomic_write, write_figure

    raw = bytes(range(256))
    assert atomic_write(tmp_path / "b.bin", raw).read_bytes() == raw
    assert atomic_write(tmp_path / "t.txt", "Ĝ_x ≈ 0.03\n").read_bytes() == "Ĝ_x ≈ 0.03\n".encode()
    fig = plt.figure(figsize=(2.0, 1.0))
    write_figure(fig, tmp_path / "f.png")
    write_figure(fig, tmp_path / "g.png", dpi=50)
    plt.close(fig)
    assert Image.open(tmp_path / "f.png").size == (220, 110)  # the default 110 dpi
    assert Image.open(tmp_path / "g.png").size == (100, 50)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin", "f.png", "g.png", "t.txt"]  # no temporaries


def test_the_writability_probe_is_written_in_the_output_folder(tmp_path, monkeypatch):
    import os as _os

    from adaptarm._io import prepare_output_dir

    where, real = [], _os.write

    def spy(fd, data):
        where.append(Path(_os.readlink(f"/proc/self/fd/{fd}")).parent)
        return real(fd, data)

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to name an open file")
    monkeypatch.setattr(_os, "write", spy)
    out = prepare_output_dir(tmp_path / "o")
    monkeypatch.undo()
    assert where == [out.resolve()] and list(out.iterdir()) == []


def test_read_user_file_refusals_are_exact_and_the_limit_is_inclusive(tmp_path, monkeypatch):
    import os as _os

    from adaptarm import _io
    from adaptarm._io import read_user_file

    def refusal(path, limit=100, what="config"):
        with pytest.raises(ConfigError) as info:
            read_user_file(path, what, limit)
        assert info.value.field == ""
        return str(info.value)

    exact = tmp_path / "exact.toml"
    exact.write_bytes(b"x" * 100)
    assert read_user_file(exact, "config", 100) == b"x" * 100  # at the limit: read whole
    assert refusal(exact, 99) == f"{exact}: 100 bytes, more than the 99 allowed for a config file"
    assert refusal(tmp_path / "none.toml") == f"{tmp_path / 'none.toml'}: no such config file"
    assert refusal(exact / "x", what="URDF") == f"{exact / 'x'}: cannot read URDF (Not a directory)"
    assert refusal(tmp_path) == f"{tmp_path}: cannot read config: it is a directory, not a file"
    fifo = tmp_path / "fifo"
    _os.mkfifo(fifo)
    assert refusal(fifo, what="MJCF") == f"{fifo}: not a regular file (a device, pipe or socket); give a MJCF file"
    # a file whose size the file system does not know (st_size 0) is still read no further than the limit
    if Path("/proc/self/status").is_file() and _os.stat("/proc/self/status").st_size == 0:
        assert refusal("/proc/self/status", 10) == "/proc/self/status: more than the 10 bytes allowed for a config file"

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(_io, "open", denied, raising=False)
    assert refusal(exact) == f"{exact}: cannot read config (Permission denied)"


def test_a_urdf_that_is_not_xml_is_a_robot_path_error():
    from adaptarm.robots.urdf import strip_meshes

    with pytest.raises(ConfigError) as info:
        strip_meshes("<robot><link name='a'>")
    assert info.value.field == "robot.path" and info.value.message.startswith("not a valid URDF (XML error: ")


def test_validation_messages_word_for_word():
    """Found by mutation testing: the unknown-key message was matched by substring (or only through
    the CLI), so its suggestion, its count of other problems and their plural could change unseen."""
    import copy

    cfg = ge1997_config(2).model_dump(mode="json")

    def refusal(change):
        c = copy.deepcopy(cfg)
        change(c)
        with pytest.raises(ConfigError) as info:
            parse_config(c)
        return info.value.field, info.value.message

    def rename(table, old, new):
        return lambda c: c[table].__setitem__(new, c[table].pop(old))

    assert refusal(rename("reference", "radius", "raduis")) == (
        "reference.raduis", "unknown key 'raduis' (did you mean 'radius'?) (and problems in 1 more field)")
    assert refusal(lambda c: (rename("reference", "radius", "raduis")(c), rename("reference", "center", "centre")(c)))[1] \
        == "unknown key 'raduis' (did you mean 'radius'?) (and problems in 3 more fields)"
    assert refusal(lambda c: (rename("reference", "radius", "raduis")(c), c["controller"].__setitem__("K", "ten")))[1] \
        == "unknown key 'raduis' (did you mean 'radius'?) (and problems in 2 more fields)"
    assert refusal(lambda c: c.__setitem__("foo", 1)) == ("foo", "unknown key 'foo'")
    # a key two tables down (an event in a list) is compared with its own siblings
    field, message = refusal(lambda c: c.__setitem__("events", [{"type": "payload", "tt": 4.0, "payload": 0.5}]))
    assert field == "events.0.tt" and message.startswith("unknown key 'tt' (did you mean 't'?)")


def test_a_field_path_names_something_or_a_new_key_of_a_table():
    from adaptarm.experiments.config import check_field_path

    base = ge1997_config(2).model_dump(mode="json")
    base["events"] = [{"type": "payload", "t": 4.0, "payload": 0.5}]
    for ok in ("controller.K", "events.0.t", "controller.new_key", "controller.networks.G.sigma2"):
        assert check_field_path(base, ok, "where") is None
    for bad in ("events.1.t", "controller.K.x", "nothing.here", "events.x"):
        with pytest.raises(ConfigError) as info:
            check_field_path(base, bad, "parameters.0.field")
        assert info.value.field == "parameters.0.field"
        assert info.value.message == f"{bad!r} does not name a field of the base scenario"


def test_storage_urls_are_redacted_in_every_shape():
    from adaptarm.experiments.tune import _redacted, redact_url

    for url, shown in [("postgresql://alice:S3cret@db.example/studies", "postgresql://alice:***@db.example/studies"),
                       ("postgresql://:S3cret@db.example/studies", "postgresql://:***@db.example/studies"),
                       ("postgresql://alice:S3cret@/studies", "postgresql://alice:***@/studies"),
                       ("mysql://bob:pw@h:3306/s", "mysql://bob:***@h:3306/s"),
                       ("sqlite:///tmp/tune.db", "sqlite:///tmp/tune.db"),
                       ("http://[::1", "<unparsable URL>"),
                       ("postgresql://alice@127.0.0.1:1/db?password=S3cretPW",
                        "postgresql://alice@127.0.0.1:1/db?password=***"),
                       ("postgresql://h/db?sslmode=require&sslkey=/k/secret.key&PWD=x%20y",
                        "postgresql://h/db?sslmode=require&sslkey=***&PWD=***"),
                       ("postgresql://a:S3cret@[::1]:5432/d?application_name=tune",
                        "postgresql://a:***@[::1]:5432/d?application_name=tune")]:
        assert redact_url(url) == shown
    assert _redacted("login S3cret failed for S3cret", "postgresql://a:S3cret@h/d") == "login *** failed for ***"
    assert _redacted("no password here", "sqlite:///tmp/tune.db") == "no password here"
    assert _redacted("as typed: http://[::1", "http://[::1") == "as typed: http://[::1"
    # a password in the query string, and a percent-encoded one, are redacted in a driver's message too
    assert _redacted("auth failed (password=S3cretPW)", "postgresql://a@h/d?password=S3cretPW") == \
        "auth failed (password=***)"
    assert _redacted("bad key /k/my key", "postgresql://h/d?sslkey=/k/my%20key") == "bad key ***"


def test_only_another_programs_sqlite_file_is_called_foreign(tmp_path):
    """Found unmeasured by the mutation run (its tests start Optuna studies, too slow there), so
    tested in-process: what makes an existing ``tune.db`` somebody else's, word for word."""
    import pickle
    import sqlite3

    from adaptarm.experiments.tune import StorageURL, _not_optuna_sqlite

    def db(name, tables):
        path = tmp_path / name
        with sqlite3.connect(path) as con:
            for t in tables:
                con.execute(f"CREATE TABLE {t} (x)")
        con.close()
        return path

    assert _not_optuna_sqlite(db("empty.db", [])) == ""
    assert _not_optuna_sqlite(db("optuna.db", ["studies", "notes"])) == ""  # one Optuna table marks a study
    assert _not_optuna_sqlite(db("half.db", ["alembic_version"])) == ""  # a study left half-made by a kill
    assert _not_optuna_sqlite(db("other.db", ["e", "d", "c", "b", "a"])) == "an SQLite file with other tables (a, b, c, d)"
    (tmp_path / "junk.db").write_text("not a database at all, long enough to have a header" * 4)
    assert _not_optuna_sqlite(tmp_path / "junk.db") == ""  # unreadable: Optuna says what is wrong
    url = "postgresql://alice:S3cret@db.example/studies"
    back = pickle.loads(pickle.dumps(StorageURL(url)))
    assert back.reveal() == url and "S3cret" not in repr(back) and str(back) == repr(back)


@pytest.mark.parametrize("sets,needle", [
    (["solver.dt=1e-300", "solver.t_final=1e12"], "solver.dt"),
    (["controller.K=1e308"], "controller.K"),
    (["faults.noise_q=1e-3", "faults.noise_dt=1e-300"], "faults.noise_dt"),
    (["faults.noise_q=1e-3", "faults.noise_dt=1e-9"], "faults.noise_dt"),
])
def test_extreme_numbers_are_refused_in_one_line(sets, needle, tmp_path):
    """Numbers at the float range's edge: each a one-line error naming its field, exit 2 — not an
    OverflowError, a LinAlgError, a ValueError or an out-of-memory noise table."""
    cfg = Path(__file__).parents[1] / "configs" / "ge1997_case2.toml"
    args = [a for kv in sets for a in ("--set", kv)]
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(cfg), "--out", str(tmp_path / "o"), "--quiet",
                        "--no-figures", *args], capture_output=True, text=True, timeout=600)
    errs = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(errs) == 1 and needle in errs[0], r.stderr


def test_a_list_index_one_past_the_end_is_a_config_error_not_an_index_error():
    """``events.1.t`` when the study has one event: the dotted path names nothing (a one-line
    ConfigError), never a bare IndexError from the last index."""
    from adaptarm.experiments import replace_fields

    cfg = ge1997_config(2)
    assert replace_fields(cfg, {"events.0.t": 3.0}).events[0].t == 3.0
    with pytest.raises(ConfigError, match="does not name a field"):
        replace_fields(cfg, {"events.1.t": 2.0})


def test_null_space_takes_pure_damping_or_pure_stiffness():
    """Zero stiffness (pure damping of the self-motion) and zero damping are documented, valid posture
    tasks (values ≥ 0); a negative one is refused naming the field."""
    from adaptarm.controllers import NullSpace

    ns = NullSpace(3, np.zeros(3), stiffness=0.0, damping=2.0)
    assert np.all(ns.stiffness == 0) and np.all(ns.damping == 2.0)
    assert np.all(NullSpace(3, np.zeros(3), stiffness=5.0, damping=0.0).damping == 0)
    with pytest.raises(ConfigError, match="controller.null_space.damping"):
        NullSpace(3, np.zeros(3), damping=-1.0)


@pytest.mark.parametrize("value,words", [
    (-1.0, "controller.K: must be > 0, got -1"),
    ([10.0, 0.0], "controller.K: every diagonal value must be > 0, got 0"),
    ([[1.0, 2.0], [3.0, 1.0]], "controller.K: a full gain matrix must be symmetric"),
    ([[1.0, 2.0], [2.0, 1.0]], "controller.K: a full gain matrix must be positive definite (smallest eigenvalue -1)"),
    ([[1.0], [2.0, 1.0]], "controller.K: a full gain matrix must be square"),
])
def test_replace_fields_refuses_a_gain_that_no_robot_could_take(value, words):
    """docs/api.md: a bad value is a ConfigError from replace_fields itself, not later from build_scenario."""
    from adaptarm.experiments import load_config, replace_fields

    cfg = load_config(ROOT / "configs" / "ge1997_case2.toml")
    with pytest.raises(ConfigError) as info:
        replace_fields(cfg, {"controller.K": value})
    assert str(info.value).startswith(words), str(info.value)
    assert replace_fields(cfg, {"controller.K": [[2.0, 0.1], [0.1, 2.0]]}).controller.K == [[2.0, 0.1], [0.1, 2.0]]


def _nested_replicates(depth, count=10, inner='<body><geom size="0.1"/></body>'):
    return "".join(f'<replicate count="{count}" offset="0.1 0 0">' for _ in range(depth)) + inner + \
        "</replicate>" * depth


def test_what_an_mjcf_expands_to_is_capped_before_mujoco_reads_it(tmp_path):
    """640 bytes of nested ``<replicate>`` made 10⁶ bodies (no answer in 120 s, 2.3 GB). Elements are counted
    with their copies — nested replicates multiply, through an ``<include>`` inside one too, and a
    ``<composite>``/``<flexcomp>`` grid counts its points; a model of modest replicates still loads in MuJoCo."""
    mujoco = pytest.importorskip("mujoco")
    from adaptarm.robots.mjcf import MAX_MJCF_ELEMENTS, check_mjcf_files

    bomb = tmp_path / "bomb.xml"
    bomb.write_text(f"<mujoco><worldbody>{_nested_replicates(6)}</worldbody></mujoco>")
    with pytest.raises(ConfigError) as e:
        check_mjcf_files(bomb)
    assert f"more than {MAX_MJCF_ELEMENTS} elements" in str(e.value) and "bomb.xml" in str(e.value)
    # the copies of an include inside replicates: each file alone is small
    (tmp_path / "part.xml").write_text(f"<mujoco>{_nested_replicates(3)}</mujoco>")
    outer = tmp_path / "outer.xml"
    include = '<include file="part.xml"/>'
    outer.write_text(f"<mujoco><worldbody>{_nested_replicates(3, inner=include)}</worldbody></mujoco>")
    with pytest.raises(ConfigError, match=r"part.xml \(included by outer.xml\): the model expands"):
        check_mjcf_files(outer)
    grid = tmp_path / "grid.xml"
    grid.write_text('<mujoco><worldbody><composite type="particle" count="100 100 100" spacing="0.01">'
                    '<geom size=".001"/></composite></worldbody></mujoco>')
    with pytest.raises(ConfigError, match="grid.xml: a <composite> expands to more than 200000 copies"):
        check_mjcf_files(grid)
    fine = tmp_path / "fine.xml"
    fine.write_text(f"<mujoco><worldbody>{_nested_replicates(2)}</worldbody></mujoco>")
    check_mjcf_files(fine)
    assert mujoco.MjModel.from_xml_path(str(fine)).nbody == 101


def test_mjcf_asset_files_must_be_regular_files(tmp_path):
    """A ``<mesh file>`` (or a cube texture's side) that is a FIFO hung MuJoCo's read: every asset file that
    exists is checked (in the compiler's meshdir / texturedir, as MuJoCo looks) before MuJoCo reads the model;
    one that does not exist is left to MuJoCo's own message."""
    import os as _os

    from adaptarm.robots.mjcf import check_mjcf_files

    (tmp_path / "meshes").mkdir()
    _os.mkfifo(tmp_path / "meshes" / "link.stl")
    arm = tmp_path / "arm.xml"
    arm.write_text('<mujoco><compiler meshdir="meshes"/><asset><mesh name="m" file="link.stl"/></asset>'
                   '<worldbody/></mujoco>')
    with pytest.raises(ConfigError) as e:
        check_mjcf_files(arm, field="robot.path")
    assert e.value.field == "robot.path" and "meshes/link.stl: the <mesh> file is not a regular file" in str(e.value)
    _os.mkfifo(tmp_path / "side.png")
    arm.write_text('<mujoco><asset><texture name="t" type="skybox" fileright="side.png"/></asset><worldbody/></mujoco>')
    with pytest.raises(ConfigError, match="side.png: the <texture> file is not a regular file"):
        check_mjcf_files(arm)
    arm.write_text('<mujoco><asset><mesh name="m" file="gone.stl"/></asset><worldbody/></mujoco>')
    check_mjcf_files(arm)  # MuJoCo names a missing file itself


def test_robot_command_refuses_a_fifo_include_and_a_huge_urdf(tmp_path):
    """``adaptarm robot x.xml`` skipped the MJCF checks (an ``<include>`` FIFO hung it); a 5,000-joint URDF chain
    crashed the process inside Pinocchio's reader (SIGSEGV). Both are one-line errors, exit 2, within seconds."""
    import os as _os

    env = {**_os.environ, "PYTHONUNBUFFERED": "1"}
    run = lambda *a: subprocess.run([sys.executable, "-m", "adaptarm", *a], capture_output=True, text=True,
                                    timeout=120, env=env)
    _os.mkfifo(tmp_path / "inc.xml")
    (tmp_path / "arm.xml").write_text('<mujoco><include file="inc.xml"/><worldbody/></mujoco>')
    r = run("robot", str(tmp_path / "arm.xml"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1].endswith("inc.xml: not a regular file (a device, pipe or socket);"
                                                     " give a MJCF file (included by arm.xml)")
    links = ['<link name="l0"/>'] + [f'<link name="l{i}"/>' for i in range(1, 5001)]
    joints = [f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><axis xyz="0 0 1"/>'
              '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>' for i in range(1, 5001)]
    (tmp_path / "chain.urdf").write_text(f'<robot name="c">{"".join(links + joints)}</robot>')
    r = run("robot", str(tmp_path / "chain.urdf"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr[-500:])
    assert "the URDF has 5000 joints, more than the 1000 allowed" in r.stderr


@pytest.mark.parametrize("kind", ["results", "URDF", "MJCF"])
def test_every_robot_and_result_file_goes_through_the_one_reader(tmp_path, kind):
    """A FIFO given as a result (a warm start, `plot`, `animate`), a URDF or an MJCF is refused as not a
    regular file — it used to read as "no such file" (``Path.is_file`` is False for a FIFO) — and a name
    too long for the file system is a one-line error too."""
    import os as _os

    from adaptarm.robots.mjcf import MujocoArm
    from adaptarm.robots.pinocchio_robot import PinocchioRobot

    fifo = tmp_path / {"results": "r.npz", "URDF": "arm.urdf", "MJCF": "arm.xml"}[kind]
    _os.mkfifo(fifo)
    if kind == "results":
        error, load = ResultFileError, load_result
    elif kind == "URDF":
        pytest.importorskip("pinocchio")
        error, load = ConfigError, lambda p: PinocchioRobot.from_urdf_file(p, "tip")
    else:
        pytest.importorskip("mujoco")
        error, load = ConfigError, MujocoArm.from_file
    with pytest.raises(error) as e:
        load(fifo)
    assert f"{fifo}: not a regular file (a device, pipe or socket); give a {kind} file" in str(e.value)
    with pytest.raises(error, match="cannot read|no such"):
        load(tmp_path / ("x" * 300))


def test_a_reader_that_closes_the_pipe_is_not_reported_as_an_error():
    """``adaptarm schema --markdown | head -1``: the reader goes away before the command has written; the command
    ends quietly (exit 1, nothing on stderr: no "error: Broken pipe", no traceback from the last flush at exit)."""
    proc = subprocess.Popen([sys.executable, "-m", "adaptarm", "schema", "--markdown"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # before the child writes anything: its first write meets a closed pipe
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and err.decode() == "", err.decode()[-500:]
