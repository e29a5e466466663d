"""The batched symmetric 3 x 3 inverse and solve against numpy's LAPACK ones."""

import numpy as np
import pytest

from vislam_lib.core.sym3 import inv_sym3, solve_sym3


@pytest.mark.parametrize("g", [5, 50, 500])  # LAPACK below SMALL_BATCH, the adjugate above
def test_inverse_and_solve_match_lapack(g):
    rng = np.random.default_rng(g)
    X = rng.standard_normal((g, 3, 5))
    A = X @ np.swapaxes(X, 1, 2) + 1e-3 * np.eye(3)  # symmetric positive definite
    A[0] = np.diag([1e4, 1.0, 1e-4])  # badly scaled
    A[1] = [[2.0, -1, 0], [-1, 2, -1], [0, -1, -3]]  # symmetric indefinite
    b = rng.standard_normal((g, 3))
    assert np.allclose(inv_sym3(A), np.linalg.inv(A), rtol=1e-9, atol=1e-12)
    assert np.allclose(solve_sym3(A, b), np.linalg.solve(A, b[..., None])[..., 0], rtol=1e-9)


def test_a_singular_matrix_gives_no_exception():
    A = np.zeros((3, 3, 3))
    A[:] = np.eye(3)
    A[1] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        x = solve_sym3(A, np.ones((3, 3)))
    assert np.allclose(x[0], 1.0) and not np.isfinite(x[1]).all()
