"""Batched symmetric 3 x 3 inverses and solves: by the adjugate, one vectorized expression for
many small systems (a point's normal equations, a sighting's innovation), or one LAPACK call
per matrix when there are few.

>>> A = np.array([[[4.0, 1, 0], [1, 3, 1], [0, 1, 2]]])
>>> bool(np.allclose(inv_sym3(A)[0] @ A[0], np.eye(3)))
True
"""

from __future__ import annotations

import numpy as np

__all__ = ["inv_sym3", "solve_sym3", "SMALL_BATCH"]


def _adjugate(A):
    """(g, 6): the entries 00, 01, 02, 11, 12, 22 of the adjugate of symmetric A (g, 3, 3),
    and det (g,)."""
    a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    d, e, f = A[:, 1, 1], A[:, 1, 2], A[:, 2, 2]
    adj = np.stack([d * f - e * e, c * e - b * f, b * e - c * d,
                    a * f - c * c, b * c - a * e, a * d - b * b], axis=-1)
    return adj, a * adj[:, 0] + b * adj[:, 1] + c * adj[:, 2]


#: below this many matrices one LAPACK call each is cheaper than the vectorized expression's
#: fixed cost (measured: 10 solves 6 µs against 24 µs; 500 solves 74 µs against 39 µs)
SMALL_BATCH = 128


def inv_sym3(A) -> np.ndarray:
    """Inverses (g, 3, 3) of the symmetric 3 x 3 matrices A (g, 3, 3)."""
    A = np.asarray(A, dtype=float)
    if len(A) < SMALL_BATCH // 2:
        try:
            return np.linalg.inv(A)
        except np.linalg.LinAlgError:  # a singular one: the adjugate's inf/NaN, as below
            pass
    adj, det = _adjugate(A)
    return adj[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3) / det[:, None, None]


def solve_sym3(A, b) -> np.ndarray:
    """Solutions x (g, 3) of the symmetric 3 x 3 systems A (g, 3, 3) x = b (g, 3)."""
    A = np.asarray(A, dtype=float)
    if len(A) < SMALL_BATCH:
        try:
            return np.linalg.solve(A, np.asarray(b, dtype=float)[..., None])[..., 0]
        except np.linalg.LinAlgError:
            pass
    adj, det = _adjugate(A)
    x0 = adj[:, 0] * b[:, 0] + adj[:, 1] * b[:, 1] + adj[:, 2] * b[:, 2]
    x1 = adj[:, 1] * b[:, 0] + adj[:, 3] * b[:, 1] + adj[:, 4] * b[:, 2]
    x2 = adj[:, 2] * b[:, 0] + adj[:, 4] * b[:, 1] + adj[:, 5] * b[:, 2]
    return np.stack([x0, x1, x2], axis=-1) / det[:, None]
