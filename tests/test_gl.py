"""GL matrix and product (eq. 2.1–2.6) against explicit loops, with ragged blocks."""

import numpy as np
import pytest

from adaptarm.errors import ShapeError
from adaptarm.gl import GLLayout, GLMatrix, gl_product, gl_row_product

SIZES = np.array([[3, 0, 5], [1, 4, 2], [6, 2, 1]])  # ragged, one empty block


def random_gl(rng, sizes):
    return GLMatrix.from_blocks([[rng.normal(size=s) for s in row] for row in sizes])


def test_gl_product_matches_explicit_loops(rng):
    theta, xi = random_gl(rng, SIZES), random_gl(rng, SIZES)
    expected = np.zeros(SIZES.shape)
    for k in range(3):
        for j in range(3):
            expected[k, j] = sum(theta.block(k, j)[l] * xi.block(k, j)[l] for l in range(SIZES[k, j]))
    np.testing.assert_allclose(gl_product(theta, xi), expected, rtol=1e-13, atol=1e-14)
    assert gl_product(theta, xi)[0, 1] == 0.0  # empty block gives zero


def test_layout_offsets_and_rows():
    lay = GLLayout(SIZES)
    assert lay.total == SIZES.sum()
    assert lay.row_length(1) == 7
    assert lay.block_slice(1, 2) == slice(3 + 0 + 5 + 1 + 4, 3 + 0 + 5 + 1 + 4 + 2)
    assert lay.row_slice(2) == slice(15, 24)


def test_gl_row_product_eq_2_6(rng):
    xi = random_gl(rng, SIZES)
    for k in range(3):
        m = SIZES[k].sum()
        A = rng.normal(size=(m, m))
        gamma = A @ A.T + m * np.eye(m)
        out = gl_row_product(gamma, xi, k)
        assert out.shape == (m, 3)
        start = 0
        for j in range(3):
            n = SIZES[k, j]
            np.testing.assert_allclose(out[:, j], gamma[:, start:start + n] @ xi.block(k, j), rtol=1e-13, atol=1e-13)
            start += n


def test_proof_identity_r_T_gl_product(rng):
    """r^T [{Θ}^T•{Ξ}] v = Σ_k {θ_k}^T•{ξ_k} v r_k — the step from (5.10) to (5.11)."""
    theta, xi = random_gl(rng, SIZES), random_gl(rng, SIZES)
    r, v = rng.normal(size=3), rng.normal(size=3)
    lhs = r @ gl_product(theta, xi) @ v
    rhs = sum(sum(theta.block(k, j) @ xi.block(k, j) * v[j] for j in range(3)) * r[k] for k in range(3))
    assert lhs == pytest.approx(rhs, rel=1e-12)


def test_block_diagonal_gain_reduces_to_5_14(rng):
    """With Γ_k block diagonal (5.13), Γ_k•{ξ_k} ẍ_r r_k has blocks Γ_kj ξ_kj ẍ_rj r_k (5.14)."""
    xi = random_gl(rng, SIZES)
    k = 1
    blocks = []
    for n in SIZES[k]:
        A = rng.normal(size=(n, n))
        blocks.append(A @ A.T + np.eye(n))
    from scipy.linalg import block_diag

    gamma = block_diag(*blocks)
    xr, rk = rng.normal(size=3), 0.7
    full = gl_row_product(gamma, xi, k) @ xr * rk
    per_block = np.concatenate([blocks[j] @ xi.block(k, j) * xr[j] * rk for j in range(3)])
    np.testing.assert_allclose(full, per_block, rtol=1e-12, atol=1e-13)


def test_layout_mismatch_and_bad_sizes(rng):
    a = random_gl(rng, SIZES)
    b = random_gl(rng, SIZES + 1)
    with pytest.raises(ShapeError, match="equal layouts"):
        gl_product(a, b)
    with pytest.raises(ShapeError):
        GLLayout(np.array([[1, -1]]))
    with pytest.raises(ShapeError, match="Gamma_0"):
        gl_row_product(np.eye(2), a, 0)


def test_all_blocks_empty_and_no_rows():
    """Found by mutation testing: a GL matrix whose blocks are all empty has no data, and its products are 0."""
    M = GLMatrix.from_blocks([[[], []], [[], []]])
    assert M.layout.total == 0 and M.data.shape == (0,) and M.data.dtype == float
    B = GLMatrix.from_blocks([[[], []], [[], []]])
    np.testing.assert_array_equal(gl_product(M, B), np.zeros((2, 2)))


def test_flat_product_with_trailing_empty_blocks(rng):
    """Found by mutation testing: the controller's flat GL product keeps trailing empty blocks (zeros)."""
    from adaptarm.gl import flat_gl_product

    M = GLMatrix.from_blocks([[rng.normal(size=3), rng.normal(size=2)], [rng.normal(size=1), []]])
    B = GLMatrix.from_blocks([[rng.normal(size=3), rng.normal(size=2)], [rng.normal(size=1), []]])
    flat = flat_gl_product(M.layout, M.data, B.data)
    np.testing.assert_allclose(flat, gl_product(M, B), rtol=1e-14)
    assert flat.shape == (2, 2) and flat[1, 1] == 0.0
