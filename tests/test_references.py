"""Reference kinds: splines through waypoints, recorded files, sums of sines and orientation paths.

Tolerances: continuity at a knot is compared between the two polynomials meeting there (1e-9 of
the path's scale: both are exact polynomials, only rounding differs); derivatives against central
differences with h = 1e-5 s (error h²·max|x'''|/6 ≈ 1e-9 for these paths, so 1e-6 is generous);
the compiled reference against the numpy one to 1e-12 (the same sums in the same order).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, parse_config
from adaptarm.references import (
    PiecewisePolynomial,
    ReferenceContext,
    Sines,
    build_reference,
    quintic_path,
    right_jacobian,
)


def _cfg_ref(d: dict):
    """A validated reference table (through the whole scenario schema)."""
    base = {"name": "r", "robot": {"model": "ge1997_two_link"}, "initial": {"x": [1.0, 1.0]}, "reference": d}
    return parse_config(base).reference


def _ctx(m=2, pd=None, x0=None, kin=None):
    return ReferenceContext(task_dim=m, x0=np.zeros(m) if x0 is None else np.asarray(x0, float),
                            position_dims=m if pd is None else pd, kinematics=kin)


def _fd(ref, t, h=1e-5):
    xp, vp, _ = ref.evaluate(t + h)
    xm, vm, _ = ref.evaluate(t - h)
    return (xp - xm) / (2 * h), (vp - vm) / (2 * h)


def _poly(ci, s):
    """Value, first and second derivative of one interval's polynomial (power basis, highest first)."""
    order = ci.shape[0]
    pw = lambda j, d: s ** (order - 1 - j - d) if order - 1 - j - d >= 0 else 0.0
    fall = lambda j, d: np.prod([order - 1 - j - i for i in range(d)])
    return np.array([sum(fall(j, d) * ci[j] * pw(j, d) for j in range(order - d)) for d in range(3)])


def _left_right(ref, t):
    """x, ẋ, ẍ of the two polynomials that meet at the knot ``t``, each from the table itself."""
    k, c = ref.knots, ref.coef
    i = int(np.searchsorted(k, t))
    return _poly(c[i - 1], k[i] - k[i - 1]), _poly(c[i], 0.0)


def test_spline_passes_through_waypoints_and_is_c2_at_every_knot():
    pts = [[0.0, 0.0, 0.1], [0.1, 0.05, 0.1], [0.15, 0.1, 0.2], [0.05, 0.2, 0.15], [0.0, 0.1, 0.1]]
    times = [0.0, 0.7, 1.5, 2.6, 3.2]
    k, c = quintic_path(times, pts, hold=[0, 0.3, 0, 0.2, 0])
    ref = PiecewisePolynomial(k, c)
    for t, p in zip(times, pts):
        assert np.allclose(ref.evaluate(t)[0], p, atol=1e-12)
    for t in k[1:-1]:
        left, right = _left_right(ref, t)
        assert np.allclose(left, right, atol=1e-9 * max(1.0, np.abs(left).max())), t
    # at rest, with zero acceleration, at both ends and during the holds
    for t in (0.0, 0.8, 0.95, 2.7, 3.2, 5.0):
        _, v, a = ref.evaluate(t)
        assert np.allclose(v, 0, atol=1e-12) and np.allclose(a, 0, atol=1e-10), t


@pytest.mark.parametrize("kind", ["spline", "periodic", "sines", "file"])
def test_derivatives_match_finite_differences(kind, tmp_path):
    if kind == "sines":
        ref = Sines((0.5, 0.2), ((0, 0.1, 3.0, 0.2), (1, 0.05, 7.1, 1.0), (0, 0.02, 1.3, 0.0)))
    elif kind == "file":
        t = np.sort(np.random.default_rng(1).uniform(0, 2, 80))
        x = np.column_stack([np.sin(2 * t), np.cos(3 * t)])
        f = tmp_path / "traj.csv"
        np.savetxt(f, np.column_stack([t, x]), delimiter=",", header="t,x,y", comments="")
        ref = build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx())
    else:
        periodic = kind == "periodic"
        pts = [[0, 0], [0.2, 0.1], [0.3, -0.1], [0.1, -0.2]] + ([[0, 0]] if periodic else [])
        k, c = quintic_path(np.arange(len(pts)) * 0.8, pts, periodic=periodic)
        ref = PiecewisePolynomial(k, c, periodic=periodic)
    for t in np.linspace(0.05, 1.9, 23):
        v_fd, a_fd = _fd(ref, float(t))
        _, v, a = ref.evaluate(float(t))
        assert np.allclose(v, v_fd, atol=1e-6) and np.allclose(a, a_fd, atol=1e-5), t


def test_periodic_spline_wraps_with_every_derivative_continuous():
    pts = [[0, 0], [0.2, 0.1], [0.3, -0.1], [0, 0]]
    k, c = quintic_path([0, 1, 2, 3.0], pts, periodic=True)
    ref = PiecewisePolynomial(k, c, periodic=True)
    a0 = np.array(ref.evaluate(0.0))
    a1 = np.array(ref.evaluate(3.0 - 1e-9))
    assert np.allclose(a0, a1, atol=1e-6)
    assert np.allclose(np.array(ref.evaluate(7.3)), np.array(ref.evaluate(1.3)), atol=1e-12)


def test_compiled_reference_equals_numpy_for_every_kind(tmp_path):
    from numba import njit

    from adaptarm.compiled.loop import ref_eval

    @njit
    def run(ts, ref, out):
        for i in range(ts.size):
            ref_eval(ts[i], ref, out[0, i], out[1, i], out[2, i])

    t = np.linspace(0, 1, 40)
    f = tmp_path / "t.csv"
    np.savetxt(f, np.column_stack([t + 0.5, np.sin(t), t ** 2]), delimiter=",")
    refs = [
        build_reference(_cfg_ref({"type": "circle", "center": [1, 1], "radius": 0.2, "omega": 3.1}), _ctx()),
        build_reference(_cfg_ref({"type": "setpoint", "target": [1, 1]}), _ctx()),
        Sines((0.5, 0.2), ((0, 0.1, 3.0, 0.2), (1, 0.05, 7.1, 1.0))),
        PiecewisePolynomial(*quintic_path([0.2, 1, 2, 2.5], [[0, 0], [1, 0], [1, 1], [0, 1]], hold=[0.1, 0.2, 0, 0])),
        PiecewisePolynomial(*quintic_path([0, 1, 2, 3], [[0, 0], [1, 0], [1, 1], [0, 0]], periodic=True), periodic=True),
        build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx()),
    ]
    ts = np.linspace(-0.5, 7.5, 801)
    for ref in refs:
        out = np.zeros((3, ts.size, ref.dim))
        run(ts, ref.compiled_form(), out)
        want = np.array([ref.evaluate(float(t)) for t in ts]).transpose(1, 0, 2)
        assert np.max(np.abs(out - want)) <= 1e-12, type(ref).__name__


def test_a_reference_at_many_times_is_each_time_alone(tmp_path):
    """``evaluate_many`` (the margins read the path this way) equals ``evaluate`` time by time, bit for bit:
    a spline's stacked Horner (held before and after it, at its knots, a periodic one wrapped), a file, and
    the kinds that loop over ``evaluate``; an empty list of times gives empty rows."""
    t = np.linspace(0, 1, 40)
    f = tmp_path / "t.csv"
    np.savetxt(f, np.column_stack([t + 0.5, np.sin(t), t ** 2]), delimiter=",")
    knots = [0.2, 1, 2, 2.5]
    refs = [
        build_reference(_cfg_ref({"type": "circle", "center": [1, 1], "radius": 0.2, "omega": 3.1}), _ctx()),
        Sines((0.5, 0.2), ((0, 0.1, 3.0, 0.2), (1, 0.05, 7.1, 1.0))),
        PiecewisePolynomial(*quintic_path(knots, [[0, 0], [1, 0], [1, 1], [0, 1]], hold=[0.1, 0.2, 0, 0])),
        PiecewisePolynomial(*quintic_path([0, 1, 2, 3], [[0, 0], [1, 0], [1, 1], [0, 0]], periodic=True), periodic=True),
        build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx()),
    ]
    ts = np.concatenate([np.linspace(-0.5, 7.5, 801), knots, [3.0, 2.5 - 1e-12]])
    for ref in refs:
        many = ref.evaluate_many(ts)
        want = np.array([ref.evaluate(float(x)) for x in ts]).transpose(1, 0, 2)
        assert np.array_equal(np.array(many), want), type(ref).__name__
        assert all(a.shape == (0, ref.dim) for a in ref.evaluate_many([]))


def test_time_scaling_meets_the_limits_tightly():
    r = _cfg_ref({"type": "spline", "points": [[1.0, 1.0], [1.2, 1.1], [1.1, 1.3], [0.9, 1.1]], "max_velocity": 0.3,
                  "max_acceleration": 2.0})
    ref = build_reference(r, _ctx())
    pk = ref.peaks(256)["position"]
    assert pk["velocity"] <= 0.3 and pk["acceleration"] <= 2.0
    # one of them is active (within the 1 % margin and the sampling)
    assert max(pk["velocity"] / 0.3, pk["acceleration"] / 2.0) >= 0.97


@pytest.mark.parametrize("patch,field,needle", [
    ({"times": [0, 1, 1, 2]}, "reference.times", "strictly increasing"),
    ({"times": [0, 1, 2]}, "reference.times", "one time per waypoint"),
    ({"points": [[1.0, 1.0]], "times": [0]}, "reference.points", "at least 2"),
    ({"points": [[1.0, 1.0], [1.0, 1.1, 0.0], [1.1, 1.0], [1.0, 1.0]]}, "reference.points.1", "the task is 2-D"),
    ({"times": None, "duration": 0.5, "max_velocity": 0.1}, "reference.max_velocity", "no time scaling within"),
    ({"max_velocity": 0.01}, "reference.max_velocity", "at the given times needs"),
    ({"hold": [0, 2.0, 0, 0]}, "reference.hold", "does not end before"),
    ({"times": None}, "reference.times", "give the waypoints' times"),
])
def test_spline_bad_input_names_the_field(patch, field, needle):
    d = {"type": "spline", "points": [[1.0, 1.0], [1.1, 1.0], [1.1, 1.1], [1.0, 1.0]], "times": [0, 1, 2, 3]}
    d.update(patch)
    d = {k: v for k, v in d.items() if v is not None}
    with pytest.raises(ConfigError) as exc:
        build_reference(_cfg_ref(d), _ctx())
    assert exc.value.field == field and needle in exc.value.message, str(exc.value)


class _PoseKin:
    """Stands in for a pose task's kinematics: only the orientation reference R0 is read."""

    def __init__(self, R0):
        self.R0 = R0


def test_orientation_waypoints_from_quaternions_and_angular_velocity_on_so3():
    R0 = Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix()
    turns = [Rotation.from_matrix(R0) * Rotation.from_euler("z", a) for a in (0.0, 0.8, 1.6, 1.7)]
    quats = [r.as_quat(scalar_first=True).tolist() for r in turns]
    quats[1] = [1.0004 * v for v in quats[1]]  # within 1e-3 of unit: normalised
    r = _cfg_ref({"type": "spline", "points": [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], "quaternions": quats,
                  "times": [0, 1, 2, 3]})
    ref = build_reference(r, _ctx(m=6, pd=3, kin=_PoseKin(R0)))
    # at each waypoint, R0·exp(φ) is the waypoint's rotation (e = 0 in the task's own coordinates)
    for t, rot in zip([0, 1, 2, 3], turns):
        phi = ref.evaluate(float(t))[0][3:]
        assert np.allclose((Rotation.from_matrix(R0) * Rotation.from_rotvec(phi)).as_matrix(), rot.as_matrix(), atol=1e-9)
    # body angular velocity J_r(φ)φ̇ against log(R(t)ᵀ R(t + h)) / h on SO(3)
    h = 1e-6
    for t in np.linspace(0.1, 2.9, 15):
        Ra = Rotation.from_rotvec(ref.evaluate(float(t) - h)[0][3:])
        Rb = Rotation.from_rotvec(ref.evaluate(float(t) + h)[0][3:])
        w_fd = (Ra.inv() * Rb).as_rotvec() / (2 * h)
        assert np.allclose(ref.angular_velocity(float(t)), w_fd, atol=1e-6), t
    # the hand turns 1.7 rad (97°) about z over the path
    assert np.isclose(np.linalg.norm(ref.evaluate(3.0)[0][3:]), 1.7, atol=1e-9)


def test_right_jacobian_is_the_derivative_of_exp():
    rng = np.random.default_rng(3)
    for _ in range(10):
        phi, dphi = rng.normal(size=3), rng.normal(size=3)
        h = 1e-6
        w = (Rotation.from_rotvec(phi - h * dphi).inv() * Rotation.from_rotvec(phi + h * dphi)).as_rotvec() / (2 * h)
        assert np.allclose(right_jacobian(phi) @ dphi, w, atol=1e-6)


@pytest.mark.parametrize("quat,needle", [([0, 0, 0, 0], "norm 0"), ([1.1, 0, 0, 0], "norm 1.1"),
                                         ([0, 1, 0, 0], "singular at 180°")])
def test_bad_orientations_are_refused(quat, needle):
    qs = [[1, 0, 0, 0], quat, [1, 0, 0, 0]]
    r = _cfg_ref({"type": "spline", "points": [[0, 0, 0], [0.1, 0, 0], [0, 0, 0]], "quaternions": qs, "times": [0, 1, 2]})
    with pytest.raises(ConfigError) as exc:
        build_reference(r, _ctx(m=6, pd=3, kin=_PoseKin(np.eye(3))))
    assert needle in exc.value.message, exc.value.message


def test_consecutive_half_turn_is_ambiguous():
    qs = [[1, 0, 0, 0], Rotation.from_euler("z", 100, degrees=True).as_quat(scalar_first=True).tolist(),
          Rotation.from_euler("z", -80, degrees=True).as_quat(scalar_first=True).tolist()]
    r = _cfg_ref({"type": "spline", "points": [[0, 0, 0], [0.1, 0, 0], [0, 0, 0]], "quaternions": qs, "times": [0, 1, 2]})
    with pytest.raises(ConfigError) as exc:
        build_reference(r, _ctx(m=6, pd=3, kin=_PoseKin(np.eye(3))))
    assert "waypoints 1 and 2 are 180.0° apart" in exc.value.message


def _noisy_recording(rng, n=400):
    t = np.cumsum(rng.uniform(0.005, 0.02, n))
    t -= t[0]
    x = np.column_stack([0.3 * np.sin(1.5 * t), 0.2 * np.cos(1.1 * t), 0.1 * t])
    return t, x, x + rng.normal(scale=1e-3, size=x.shape)


def test_smoothing_spline_of_a_noisy_recording_has_bounded_acceleration(tmp_path, rng):
    t, x, noisy = _noisy_recording(rng)
    f = tmp_path / "rec.csv"
    np.savetxt(f, np.column_stack([t, noisy]), delimiter=",", header="t,x,y,z", comments="")
    ref = build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx(m=3))
    ts = np.linspace(t[0], t[-1], 2000)
    got = np.array([ref.evaluate(float(s)) for s in ts])
    true_a = np.column_stack([-0.3 * 2.25 * np.sin(1.5 * ts), -0.2 * 1.21 * np.cos(1.1 * ts), 0 * ts])
    inner = (ts > t[-1] * 0.05) & (ts < t[-1] * 0.95)
    # noise 1 mm at ~10 ms spacing: a raw second difference would be ~±20 m/s²; the smoothing spline's
    # ẍ_d stays within 0.5 m/s² of the truth inside the record (ends excluded: a spline's end
    # conditions are the data's least constrained part), and its x within 1 mm
    assert np.max(np.abs(got[inner, 2] - true_a[inner])) < 0.5
    true_x = np.column_stack([0.3 * np.sin(1.5 * ts), 0.2 * np.cos(1.1 * ts), 0.1 * ts])
    assert np.max(np.abs(got[inner, 0] - true_x[inner])) < 1e-3
    assert ref.describe()["samples"] == t.size and ref.describe()["derivatives"] == "smoothing spline"


def test_file_with_derivative_columns_is_matched_exactly_and_npz_reads_the_same(tmp_path):
    t = np.linspace(0, 2, 30) ** 1.3
    x = np.column_stack([np.sin(t), np.cos(2 * t)])
    v = np.column_stack([np.cos(t), -2 * np.sin(2 * t)])
    a = np.column_stack([-np.sin(t), -4 * np.cos(2 * t)])
    f = tmp_path / "d.csv"
    np.savetxt(f, np.column_stack([t, x, v, a]), delimiter=",")
    ref = build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx())
    for i in range(1, t.size - 1):
        got = ref.evaluate(float(t[i]))
        assert np.allclose(got[0], x[i], atol=1e-12) and np.allclose(got[1], v[i], atol=1e-9)
        assert np.allclose(got[2], a[i], atol=1e-7)
    g = tmp_path / "d.npz"
    np.savez(g, t=t, x=x, xd=v, xdd=a)
    ref2 = build_reference(_cfg_ref({"type": "file", "path": str(g)}), _ctx())
    assert np.array_equal(ref.coef, ref2.coef)


class _FK:
    n_joints = 2

    def forward_kinematics(self, q):
        return np.array([np.cos(q[0]) + np.cos(q[0] + q[1]), np.sin(q[0]) + np.sin(q[0] + q[1])])


def test_joint_space_file_goes_through_the_forward_kinematics(tmp_path):
    t = np.linspace(0, 1, 50)
    q = np.column_stack([0.1 * t, np.pi / 2 + 0.2 * t])
    f = tmp_path / "q.csv"
    np.savetxt(f, np.column_stack([t, q]), delimiter=",")
    ref = build_reference(_cfg_ref({"type": "file", "path": str(f), "space": "joint", "smoothing": 0.0}),
                          _ctx(kin=_FK()))
    for i in (0, 17, 49):
        assert np.allclose(ref.evaluate(float(t[i]))[0], _FK().forward_kinematics(q[i]), atol=1e-12)


@pytest.mark.parametrize("content,needle", [
    ("t,x,y\n0,1,1\n0.1,1,nan\n", "line 3, column 3: 'nan' is not a finite number"),
    ("t,x,y\n0,1,1\n0.1,1,abc\n", "line 3, column 3: 'abc' is not a number"),
    ("0,1,1,0\n0.1,1,1,0\n0.2,1,1,0\n0.3,1,1,0\n0.4,1,1,0\n", "3 columns after t, the task is 2-D"),
    ("0,1,1\n0.1,1,1\n0.1,1,1\n0.3,1,1\n0.4,1,1\n", "line 3: times must be strictly increasing"),
    ("0,1,1\n0.1,1,1\n", "2 samples; a trajectory needs at least 5"),
    ("0,1,1\n0.1,1\n", "line 2: 2 columns, the first row has 3"),
    ("t,x,y\n", "no numeric rows"),
])
def test_bad_trajectory_files_are_refused_naming_line_and_column(tmp_path, content, needle):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    with pytest.raises(ConfigError) as exc:
        build_reference(_cfg_ref({"type": "file", "path": str(f)}), _ctx())
    assert exc.value.field == "reference.path" and needle in exc.value.message, exc.value.message


def test_trajectory_file_missing_too_large_or_not_a_file(tmp_path, monkeypatch):
    import adaptarm.references.file as rf

    with pytest.raises(ConfigError, match="no such trajectory file"):
        build_reference(_cfg_ref({"type": "file", "path": str(tmp_path / "nope.csv")}), _ctx())
    big = tmp_path / "big.csv"
    big.write_text("0,1,1\n" * 100)
    monkeypatch.setattr(rf, "MAX_TRAJECTORY_BYTES", 200)
    with pytest.raises(ConfigError, match="more than the 200 allowed for a trajectory file"):
        build_reference(_cfg_ref({"type": "file", "path": str(big)}), _ctx())
    with pytest.raises(ConfigError, match="a directory"):
        build_reference(_cfg_ref({"type": "file", "path": str(tmp_path)}), _ctx())


def _two_link(reference, **solver):
    d = {"name": "r", "robot": {"model": "ge1997_two_link"}, "initial": {"x": [1.0, 1.0]}, "reference": reference,
         "controller": {"networks": {"D": {"nodes": 5}, "C": {"nodes": 5}, "G": {"nodes": 5}}},
         "solver": {"t_final": 1.0, **solver}}
    return parse_config(d)


def test_waypoint_outside_the_workspace_is_named():
    cfg = _two_link({"type": "spline", "points": [[1.0, 1.0], [1.5, 1.2], [2.5, 0.5], [1.0, 1.0]],
                     "times": [0, 0.3, 0.6, 0.9]})
    with pytest.raises(ConfigError) as exc:
        build_scenario(cfg)
    assert exc.value.field == "reference" and "waypoint 2" in exc.value.message, exc.value.message


@pytest.mark.parametrize("reference", [
    {"type": "spline", "points": [[0, 0], [0.1, 0.05], [0.05, 0.1], [0, 0]], "times": [0, 0.3, 0.6, 0.9],
     "origin": "start", "hold": [0, 0.1, 0, 0]},
    {"type": "sines", "center": "start", "terms": [{"axis": 0, "amplitude": 0.1, "omega": 3.0},
                                                   {"axis": 1, "amplitude": 0.05, "omega": 5.0, "phase": 0.5}]},
], ids=["spline", "sines"])
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_compiled_run_equals_numpy_run(reference, mode):
    from adaptarm.experiments import replace_fields, run_scenario

    cfg = _two_link(reference, mode=mode)
    fast = run_scenario(build_scenario(cfg))
    slow = run_scenario(build_scenario(replace_fields(cfg, {"solver.backend": "numpy"})))
    assert fast.info.get("backend", "numba") != "numpy"
    for name in ("x_d", "q", "qd", "tau"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(b))), name


_CLI_BASE = '''name = "r"
[robot]
model = "ge1997_two_link"
[initial]
x = [1.0, 1.0]
[controller.networks.D]
nodes = 3
[controller.networks.C]
nodes = 3
[controller.networks.G]
nodes = 3
[solver]
t_final = 0.5
'''


@pytest.mark.parametrize("reference,files,needle", [
    ('type = "spline"\npoints = [[1.0, 1.0], [1.1, 1.0], [1.0, 1.0]]\ntimes = [0.0, 0.2, 0.1]',
     {}, "reference.times: times must be strictly increasing: waypoint 2 at 0.1 s follows waypoint 1 at 0.2 s"),
    ('type = "file"\npath = "rec.csv"', {"rec.csv": "t,x,y\n0,1,1\n0.1,1,oops\n"},
     "reference.path: rec.csv line 3, column 3: 'oops' is not a number"),
    ('type = "file"\npath = "rec.csv"', {"rec.csv": "0,1,1,1\n" * 6},
     "3 columns after t, the task is 2-D"),
    ('type = "file"\npath = "missing.csv"', {}, "no such trajectory file"),
], ids=["times", "csv-text", "csv-columns", "missing"])
def test_cli_bad_reference_is_one_line_exit_2(tmp_path, reference, files, needle):
    import subprocess
    import sys

    for name, text in files.items():
        (tmp_path / name).write_text(text)
    cfg = tmp_path / "c.toml"
    cfg.write_text(_CLI_BASE + "[reference]\n" + reference + "\n")
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(cfg), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=600)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_a_result_keeps_what_a_file_reference_tracked(tmp_path):
    """The recorded x_d is the file's path, and the saved result carries the reference's description:
    deleting the file does not stop the figures being redrawn from the result."""
    from adaptarm.experiments import run_scenario
    from adaptarm.plots import path_figure
    from adaptarm.results import load_result

    t = np.linspace(0, 0.5, 30)
    f = tmp_path / "rec.csv"
    np.savetxt(f, np.column_stack([t, 1.0 + 0.05 * t, 1.0 + 0.02 * np.sin(t)]), delimiter=",")
    cfg = _two_link({"type": "file", "path": str(f), "smoothing": 0.0})
    scn = build_scenario(cfg)
    res = run_scenario(scn)
    res.save(tmp_path / "r.npz")
    f.unlink()
    back = load_result(tmp_path / "r.npz")
    want = np.array([scn.reference.evaluate(float(s))[0] for s in back.t])
    assert np.max(np.abs(back.x_d - want)) < 1e-12
    assert back.info["reference"]["type"] == "file" and back.info["reference"]["samples"] == 30
    path_figure(back)  # draws without the file


def test_a_path_faster_than_the_robot_files_joint_speeds_is_refused_naming_the_joint():
    pytest.importorskip("pinocchio")
    base = {"name": "fast", "robot": {"model": "urdf", "name": "ur5", "frame": "tool0"},
            "initial": {"q": [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]},
            "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
            "solver": {"t_final": 1.0}}
    slow = {"type": "spline", "origin": "start", "points": [[0, 0, 0], [0.1, 0.05, 0.0], [0, 0, 0]],
            "times": [0.0, 0.5, 1.0]}
    build_scenario(parse_config({**base, "reference": slow}))  # 0.2 m/s: well inside the UR5's 3.15 rad/s
    fast = {**slow, "points": [[0, 0, 0], [0.6, 0.3, 0.0], [0, 0, 0]], "times": [0.0, 0.15, 0.3]}
    with pytest.raises(ConfigError) as exc:
        build_scenario(parse_config({**base, "reference": fast}))
    msg = exc.value.message
    assert exc.value.field == "reference" and "above its velocity limit 3.15 rad/s" in msg and "joint" in msg, msg
