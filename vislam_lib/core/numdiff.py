"""Numerical differentiation: the one home of finite differences for lessons and tests.

``fd_jacobian`` differentiates a function between vector spaces; ``manifold_jacobian``
differentiates between Lie groups (or any manifolds) through a perturbation of the input
(``plus``) and a difference of outputs (``minus``). With the right perturbation
``X ⊕ δ = X exp(δ^)`` and ``Y ⊖ Y₀ = log(Y₀⁻¹ Y)^∨`` it gives the Jacobian the filters use,
``f(X exp(δ^)) ≈ f(X) exp((J δ)^)``.

>>> import numpy as np
>>> from vislam_lib.core.lie import exp_so3, log_so3, right_jacobian_so3
>>> w = np.array([0.1, -0.4, 0.3])
>>> J = manifold_jacobian(exp_so3, w, minus=lambda R, R0: log_so3(R0.T @ R))
>>> bool(np.allclose(J, right_jacobian_so3(w), atol=1e-8))
True
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["fd_jacobian", "manifold_jacobian"]


def fd_jacobian(f, x, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``f: R^n -> R^m`` (arrays of any shape are
    flattened) at ``x`` (n,): returns (m, n) with ``J[:, i] = (f(x+ε e_i) - f(x-ε e_i)) / 2ε``.

    The error is O(ε²) from truncation plus O(machine ε / ε) from rounding; ε = 1e-6
    gives about 1e-9 on well-scaled functions.

    >>> np.round(fd_jacobian(lambda x: x**2, np.array([1.0, 2.0])), 6)
    array([[2., 0.],
           [0., 4.]])
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"fd_jacobian: expected x of shape (n,), got shape {x.shape}")
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        diff = np.asarray(f(x + d), dtype=float) - np.asarray(f(x - d), dtype=float)
        cols.append(diff.ravel() / (2 * eps))
    return np.stack(cols, axis=-1)


def manifold_jacobian(f, X, plus: Callable | None = None, minus: Callable | None = None,
                      n: int | None = None, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``f: M -> N`` at ``X`` on manifolds: returns (m, n),
    the ``fd_jacobian`` at δ = 0 of ``δ ↦ minus(f(plus(X, δ)), f(X))``.

    - ``plus(X, δ)`` perturbs the input by δ (n,), e.g. ``X @ exp_se3(δ)`` (right) or
      ``exp_se3(δ) @ X`` (left); ``None`` means ``X + δ`` (X a vector of shape (n,));
    - ``minus(Y, Y0)`` is the tangent vector (m,) from ``Y0`` to ``Y``, e.g.
      ``log_se3(inv_se3(Y0) @ Y)`` (right) or ``log_se3(Y @ inv_se3(Y0))`` (left);
      ``None`` means ``Y - Y0`` flattened;
    - ``n`` is the input's tangent dimension; it may be left out only when ``plus`` is.

    So with right ``plus`` and ``minus``, ``J`` satisfies ``f(X exp(δ^)) ≈ f(X) exp((J δ)^)``.
    """
    if plus is None:
        X = np.asarray(X, dtype=float)
        if X.ndim != 1:
            raise ValueError(f"manifold_jacobian: without plus, expected X of shape (n,), "
                             f"got shape {X.shape}")
        n = X.size if n is None else n

        def plus(X, d):
            return X + d
    elif n is None:
        raise ValueError("manifold_jacobian: give n, the input's tangent dimension, with plus")
    if minus is None:
        def minus(Y, Y0):
            return np.asarray(Y, dtype=float) - np.asarray(Y0, dtype=float)
    Y0 = f(X)
    return fd_jacobian(lambda d: minus(f(plus(X, d)), Y0), np.zeros(n), eps)
