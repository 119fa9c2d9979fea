"""Property-based tests (hypothesis, bounded example counts so the suite stays fast): the loaders
meet random and mutated input with a one-line project error or a valid result — never another
exception — and the GL product keeps its identities.

Example counts: 60–120 per property (derandomized, so a failure reproduces); each example is
small. The loaders' contract is the one the command line relies on: an AdaptarmError's message is
what it prints, on one line.
"""

import io
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from adaptarm.errors import AdaptarmError, ConfigError  # noqa: E402
from adaptarm.experiments import parse_config  # noqa: E402
from adaptarm.gl import GLLayout, GLMatrix, flat_gl_product, gl_product, gl_row_product  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = [p for p in sorted((ROOT / "configs").glob("*.toml"))
             if not p.name.startswith(("sweep", "compare"))]
FAST = settings(max_examples=80, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _one_line_or_valid(doc):
    try:
        parse_config(doc)
    except ConfigError as exc:
        assert "\n" not in str(exc), str(exc)
        assert exc.field, str(exc)


@FAST
@given(st.dictionaries(st.sampled_from(["name", "robot", "initial", "reference", "controller", "solver", "events",
                                        "metrics", "faults", "nosuch"]), values, max_size=6))
def test_random_documents_are_one_line_errors_or_valid(doc):
    _one_line_or_valid(doc)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


@FAST
@given(st.sampled_from(SCENARIOS), st.data())
def test_mutated_shipped_configs_are_one_line_errors_or_valid(path, data):
    """Every shipped scenario, with one key replaced by a random value, deleted, or a new key added."""
    doc = tomllib.loads(path.read_text())
    keys = list(_paths(doc))
    where = data.draw(st.sampled_from(keys))
    parent = doc
    for k in where[:-1]:
        parent = parent[k]
    action = data.draw(st.sampled_from(["replace", "delete", "add"]))
    if action == "replace":
        parent[where[-1]] = data.draw(values)
    elif action == "delete":
        del parent[where[-1]]
    else:
        parent[data.draw(st.text(min_size=1, max_size=10))] = data.draw(values)
    _one_line_or_valid(doc)


# ------------------------------------------------------------------ URDF loader

def _urdf(n_links, edges, types, comment, broken):
    parts = ['<robot name="r">']
    if comment:
        parts.append("<!-- <joint name='ghost' type='revolute'><parent link='l0'/><child link='l1'/></joint> -->")
    for i in range(n_links):
        parts.append(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1"'
                     ' ixy="0" ixz="0" iyz="0"/></inertial></link>')
    for k, ((a, b), t) in enumerate(zip(edges, types)):
        parts.append(f'<joint name="j{k}" type="{t}"><parent link="l{a}"/><child link="l{b}"/>'
                     '<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
                     '<limit lower="-3" upper="3" effort="10" velocity="10"/></joint>')
    parts.append("</robot>")
    text = "\n".join(parts)
    if broken:
        text = text[: len(text) * 2 // 3]
    return text


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 7), st.data(), st.booleans(), st.booleans())
def test_random_urdf_trees_cycles_comments_and_broken_tags(n_links, data, comment, broken):
    """Random link graphs (trees, cycles, dangling links), a joint hidden in a comment, a truncated
    text: the registry's tree walk and the Pinocchio loader give a frame or a one-line error."""
    pytest.importorskip("pinocchio")
    from adaptarm.robots.kinematics import urdf_kinematics
    from adaptarm.robots.registry import default_frame

    edges = data.draw(st.lists(st.tuples(st.integers(0, n_links - 1), st.integers(0, n_links - 1)), max_size=7))
    types = data.draw(st.lists(st.sampled_from(["revolute", "prismatic", "fixed", "continuous", "floating"]),
                               min_size=len(edges), max_size=len(edges)))
    text = _urdf(n_links, edges, types, comment, broken)
    for call in (lambda: default_frame(text), lambda: urdf_kinematics(text)):
        try:
            call()
        except AdaptarmError as exc:
            assert "\n" not in str(exc), str(exc)


# ------------------------------------------------------------------ result loader

@pytest.fixture(scope="module")
def result_bytes(tmp_path_factory):
    from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario

    cfg = replace_fields(load_config(ROOT / "configs" / "ge1997_case2.toml"), {"solver.t_final": 0.05})
    res = run_scenario(build_scenario(cfg))
    path = tmp_path_factory.mktemp("res") / "r.npz"
    res.save(path)
    return path


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_and_truncated_result_files(result_bytes, tmp_path, data):
    from adaptarm.results import load_result

    result_bytes = result_bytes.read_bytes()
    kind = data.draw(st.sampled_from(["truncate", "flip", "random", "drop_entry"]))
    raw = bytearray(result_bytes)
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
    elif kind == "random":
        raw = bytearray(data.draw(st.binary(max_size=2048)))
    else:
        with zipfile.ZipFile(io.BytesIO(bytes(raw))) as z:
            names = z.namelist()
            drop = data.draw(st.sampled_from(names))
            out = io.BytesIO()
            with zipfile.ZipFile(out, "w") as w:
                for nm in names:
                    if nm != drop:
                        w.writestr(nm, z.read(nm))
            raw = bytearray(out.getvalue())
    p = tmp_path / f"r_{kind}.npz"
    p.write_bytes(bytes(raw))
    try:
        res = load_result(p)
    except AdaptarmError as exc:
        assert "\n" not in str(exc), str(exc)
    else:
        assert res.t.ndim == 1  # whatever loads is a result with a time base


# ------------------------------------------------------------------ GL product

layouts = st.lists(st.lists(st.integers(0, 4), min_size=1, max_size=3), min_size=1, max_size=3).filter(
    lambda rows: len({len(r) for r in rows}) == 1)


@FAST
@given(layouts, st.integers(0, 2**31 - 1))
def test_gl_product_against_the_loop_form(sizes, seed):
    """[{Θ}ᵀ•{Ξ}]_kj = θ_kjᵀ ξ_kj (eq. 2.5) by the flat form against blockwise loops; bilinear;
    Γ_k•{ξ_k} (eq. 2.6) column j = γ_kj ξ_kj, and with Γ_k = I it is the blocks themselves."""
    rng = np.random.default_rng(seed)
    layout = GLLayout(np.array(sizes, dtype=np.int64))
    theta, xi, eta = (rng.normal(size=layout.total) for _ in range(3))
    T, X, E = GLMatrix(layout, theta), GLMatrix(layout, xi), GLMatrix(layout, eta)
    rows, cols = layout.shape
    loop = np.array([[T.block(k, j) @ X.block(k, j) for j in range(cols)] for k in range(rows)])
    np.testing.assert_allclose(gl_product(T, X), loop, rtol=1e-12, atol=1e-12)
    assert gl_product(T, X).shape == (rows, cols)
    np.testing.assert_allclose(flat_gl_product(layout, theta, 2 * xi + 3 * eta),
                               2 * gl_product(T, X) + 3 * gl_product(T, E), rtol=1e-12, atol=1e-12)
    for k in range(rows):
        m = layout.row_length(k)
        G = rng.normal(size=(m, m))
        out = gl_row_product(G, X, k)
        start = 0
        for j in range(cols):
            n_kj = int(layout.sizes[k, j])
            np.testing.assert_allclose(out[:, j], G[:, start:start + n_kj] @ X.block(k, j), rtol=1e-12, atol=1e-12)
            start += n_kj
        I_out = gl_row_product(np.eye(m), X, k)
        start = 0
        for j in range(cols):
            n_kj = int(layout.sizes[k, j])
            col = np.zeros(m)
            col[start:start + n_kj] = X.block(k, j)
            np.testing.assert_allclose(I_out[:, j], col, atol=0)
            start += n_kj
