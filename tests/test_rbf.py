"""Gaussian RBF bases (eq. 3.2–3.3) and centre layouts."""

import numpy as np
import pytest

from adaptarm.errors import ShapeError
from adaptarm.rbf import (
    ElementwiseRBF,
    GaussianRBF,
    kmeans_centres,
    lattice_centres,
    lhs_centres,
    make_network,
    paper_centres,
    random_centres,
)


def test_values_match_eq_3_2(rng):
    c = rng.normal(size=(7, 3))
    s2 = rng.uniform(0.5, 3.0, size=7)
    net = GaussianRBF(c, s2, bias=True)
    y = rng.normal(size=3)
    a = net(y)
    assert a.shape == (8,)
    for i in range(7):
        assert a[i] == pytest.approx(np.exp(-np.sum((y - c[i]) ** 2) / s2[i]), rel=1e-14)
    assert a[-1] == 1.0
    W = rng.normal(size=(8, 2))
    np.testing.assert_allclose(net.output(W, y), W.T @ a)  # (3.3)


def test_basis_bounded_and_peaks_at_centre(rng):
    net = GaussianRBF(rng.normal(size=(5, 2)), 2.0)
    assert net(net.centres[2])[2] == 1.0
    vals = np.array([net(rng.normal(size=2) * 5) for _ in range(50)])
    assert np.all((vals > 0) & (vals <= 1))


def test_paper_layout_is_all_zero():
    c = paper_centres(100, 4)
    assert c.shape == (100, 4) and not c.any()


def test_lattice_layout():
    c = lattice_centres([[0, 1], [-1, 1]], [3, 5])
    assert c.shape == (15, 2)
    assert set(np.round(c[:, 0], 12)) == {0.0, 0.5, 1.0}
    assert set(np.round(c[:, 1], 12)) == {-1.0, -0.5, 0.0, 0.5, 1.0}


def test_random_and_lhs_seeded_and_in_range():
    r = [[-1, 2], [0, 0.5], [3, 4]]
    a, b = random_centres(40, r, seed=3), random_centres(40, r, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, random_centres(40, r, seed=4))
    lo, hi = np.array(r).T
    for c in (a, lhs_centres(40, r, seed=1)):
        assert c.shape == (40, 3) and np.all(c >= lo) and np.all(c <= hi)
    # Latin hypercube: every one of the 40 strata of every axis holds exactly one point
    c = lhs_centres(40, r, seed=1)
    strata = np.floor((c - lo) / (hi - lo) * 40).astype(int)
    for d in range(3):
        assert sorted(strata[:, d]) == list(range(40))


def test_kmeans_recovers_clusters(rng):
    true = np.array([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    samples = np.vstack([t + 0.1 * rng.normal(size=(200, 2)) for t in true])
    found = kmeans_centres(samples, 3, seed=0)
    dist = np.linalg.norm(found[:, None, :] - true[None, :, :], axis=2).min(axis=0)
    assert np.all(dist < 0.05)  # 200 points per cluster, sd 0.1: centroid error ~ 0.01


def test_elementwise_shared_and_stacked_agree(rng):
    """A shared basis (evaluated once, tiled) and per-element stacked bases give the same GL data."""
    c = rng.normal(size=(6, 2))
    shared = ElementwiseRBF([[GaussianRBF(c, 1.5, bias=True)] * 2] * 2)
    distinct = ElementwiseRBF([[GaussianRBF(c.copy() + 0.0, 1.5, bias=True) for _ in range(2)] for _ in range(2)])
    assert shared.shared and distinct.shared  # equal centres are detected
    ragged = ElementwiseRBF([[GaussianRBF(c[:3], 1.5), GaussianRBF(c, 1.5, bias=True)],
                             [GaussianRBF(c[:1], 0.5, bias=True), GaussianRBF(c[2:], 2.0)]])
    assert not ragged.shared
    y = rng.normal(size=2)
    np.testing.assert_allclose(shared.evaluate(y), np.tile(GaussianRBF(c, 1.5, bias=True)(y), 4))
    flat = ragged.evaluate(y)
    expected = np.concatenate([b(y) for row in ragged.bases for b in row])
    np.testing.assert_allclose(flat, expected, rtol=1e-14)
    assert ragged.layout.sizes.tolist() == [[3, 7], [2, 4]]


def test_many_inputs_at_once_are_each_input_alone(rng):
    """``evaluate_many`` (the margins' stacked evaluation) row by row equals ``evaluate`` at that input, for a
    shared basis with a bias node and for ragged per-element bases, across its chunk boundary."""
    c = rng.normal(size=(6, 2))
    shared = ElementwiseRBF([[GaussianRBF(c, 1.5, bias=True)] * 2] * 2)
    ragged = ElementwiseRBF([[GaussianRBF(c[:3], 1.5), GaussianRBF(c, 1.5, bias=True)],
                             [GaussianRBF(c[:1], 0.5, bias=True), GaussianRBF(c[2:], 2.0)]])
    ys = rng.normal(size=(9, 2))
    for net in (shared, ragged):
        many = net.evaluate_many(ys)
        assert many.shape == (9, net.layout.total)
        for y, row in zip(ys, many):
            np.testing.assert_allclose(row, net.evaluate(y), rtol=1e-15, atol=0)
    big = np.random.default_rng(3).normal(size=(4000, 500))  # 2 M numbers of centres: chunks of 2 inputs, 2 + 2 + 1
    net = ElementwiseRBF([[GaussianRBF(big, 500.0)]] * 2)
    ys = np.random.default_rng(4).normal(size=(5, 500))
    many = net.evaluate_many(ys)
    np.testing.assert_allclose(many[3], net.evaluate(ys[3]), rtol=1e-13, atol=0)
    np.testing.assert_allclose(many[4], net.evaluate(ys[4]), rtol=1e-13, atol=0)
    with pytest.raises(ShapeError, match=r"ys: expected shape \(samples, 500\), got \(5, 3\)"):
        net.evaluate_many(np.zeros((5, 3)))


def test_make_network_variants(rng):
    net = make_network(2, 2, 4, layout="lhs", nodes=[[5, 6], [7, 8]], ranges=[[-1, 1]] * 4, seed=2, per_element=True)
    assert net.layout.sizes.tolist() == [[5, 6], [7, 8]] and not net.shared
    lat = make_network(2, 1, 2, layout="lattice", ranges=[[-1, 1], [0, 2]], points=4, bias=True)
    assert lat.layout.sizes.tolist() == [[17], [17]] and lat.shared
    with pytest.raises(ShapeError, match="unknown centre layout"):
        make_network(2, 2, 2, layout="spiral")
    with pytest.raises(ShapeError, match="ranges"):
        make_network(2, 2, 2, layout="random", nodes=3)
    with pytest.raises(ShapeError, match="sigma2"):
        GaussianRBF(np.zeros((2, 2)), -1.0)
    with pytest.raises(ShapeError, match="NaN"):
        GaussianRBF(np.full((2, 2), np.nan))


def test_lattice_axis_with_one_point_is_its_midpoint_and_zero_points_are_refused():
    """Found by mutation testing: a one-point axis sits at the middle of its range; no points is an error."""
    c = lattice_centres([[0.0, 1.0], [-1.0, 3.0]], [2, 1])
    np.testing.assert_allclose(c, [[0.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ShapeError, match="at least one lattice point"):
        lattice_centres([[0.0, 1.0]], 0)


def test_kmeans_is_seeded_and_needs_enough_samples(rng):
    """Found by mutation testing: the seed reaches the clustering; fewer samples than nodes is an error."""
    samples = rng.normal(size=(200, 3))
    np.testing.assert_array_equal(kmeans_centres(samples, 5, seed=3), kmeans_centres(samples, 5, seed=3))
    assert not np.allclose(kmeans_centres(samples, 5, seed=3), kmeans_centres(samples, 5, seed=4))
    assert kmeans_centres(samples[:5], 5, seed=0).shape == (5, 3)  # exactly as many samples as nodes is enough
    with pytest.raises(ShapeError, match="N >= nodes"):
        kmeans_centres(samples[:4], 5)
