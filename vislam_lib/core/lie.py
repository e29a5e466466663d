"""Lie groups SO(3) and SE(3), vectorized over leading axes.

Conventions (CONTRIBUTING.md §1):
- a twist is ``u = [v; ω]`` (linear first), shape (..., 6);
- ``hat`` maps R^3 -> so(3) (3x3 skew) and R^6 -> se(3) (4x4);
- perturbations act on the right, ``T = μ exp(δ^)``.
- Jacobians: ``exp((x + δ)^) ≈ exp((J_l(x) δ)^) exp(x^) ≈ exp(x^) exp((J_r(x) δ)^)``.

Every function accepts any number of leading batch axes: ``exp_se3`` of an
(N, 6) array returns an (N, 4, 4) array.

>>> import numpy as np
>>> np.round(exp_se3(np.array([1.0, 0, 0, 0, 0, np.pi / 2])), 3)[:3]
array([[ 0.   , -1.   ,  0.   ,  0.637],
       [ 1.   ,  0.   ,  0.   ,  0.637],
       [ 0.   ,  0.   ,  1.   ,  0.   ]])
"""

from __future__ import annotations

import math

import numpy as np

from .errors import LieShapeError

__all__ = [
    "LieShapeError",
    "hat",
    "vee",
    "rodrigues_coefficients",
    "curly_hat",
    "odot",
    "exp_so3",
    "log_so3",
    "exp_se3",
    "log_se3",
    "inv_se3",
    "adjoint",
    "left_jacobian_so3",
    "inv_left_jacobian_so3",
    "right_jacobian_so3",
    "left_jacobian_se3",
    "right_jacobian_se3",
    "make_pose",
    "as_poses",
    "as_batch",
    "SMALL_ANGLE",
]

#: below this angle (rad) the series expansions are used (error < 1e-17)
SMALL_ANGLE = 1e-2



def as_batch(x, trailing: tuple, name: str) -> np.ndarray:
    """x as a float array of shape (..., *trailing), any leading axes; a
    :class:`LieShapeError` naming the function ``name`` otherwise."""
    x = np.asarray(x, dtype=float)
    n = len(trailing)
    if x.ndim < n or x.shape[x.ndim - n:] != trailing:
        raise LieShapeError(
            f"{name}: expected an array of shape (..., {', '.join(map(str, trailing))}), "
            f"got shape {x.shape}"
        )
    return x


# ---------------------------------------------------------------- hat and vee
def hat(x) -> np.ndarray:
    """Hat map. (..., 3) -> (..., 3, 3) skew matrix ``ω^``;
    (..., 6) twist ``[v; ω]`` -> (..., 4, 4) ``u^ = [[ω^, v], [0, 0]]``."""
    x = np.asarray(x, dtype=float)
    if x.ndim >= 1 and x.shape[-1] == 3:
        W = np.zeros(x.shape[:-1] + (3, 3))
        W[..., 0, 1], W[..., 0, 2] = -x[..., 2], x[..., 1]
        W[..., 1, 0], W[..., 1, 2] = x[..., 2], -x[..., 0]
        W[..., 2, 0], W[..., 2, 1] = -x[..., 1], x[..., 0]
        return W
    if x.ndim >= 1 and x.shape[-1] == 6:
        U = np.zeros(x.shape[:-1] + (4, 4))
        U[..., :3, :3] = hat(x[..., 3:])
        U[..., :3, 3] = x[..., :3]
        return U
    raise LieShapeError(f"hat: expected shape (..., 3) or (..., 6), got {x.shape}")


def vee(X) -> np.ndarray:
    """Inverse of ``hat``: (..., 3, 3) -> (..., 3); (..., 4, 4) -> (..., 6) as ``[v; ω]``."""
    X = np.asarray(X, dtype=float)
    if X.ndim >= 2 and X.shape[-2:] == (3, 3):
        return np.stack([X[..., 2, 1], X[..., 0, 2], X[..., 1, 0]], axis=-1)
    if X.ndim >= 2 and X.shape[-2:] == (4, 4):
        return np.concatenate([X[..., :3, 3], vee(X[..., :3, :3])], axis=-1)
    raise LieShapeError(f"vee: expected shape (..., 3, 3) or (..., 4, 4), got {X.shape}")


def curly_hat(u) -> np.ndarray:
    """Curly hat (ad) of a twist: (..., 6) -> (..., 6, 6) ``[[ω^, v^], [0, ω^]]``."""
    u = as_batch(u, (6,), "curly_hat")
    A = np.zeros(u.shape[:-1] + (6, 6))
    w_hat = hat(u[..., 3:])
    A[..., :3, :3] = w_hat
    A[..., 3:, 3:] = w_hat
    A[..., :3, 3:] = hat(u[..., :3])
    return A


def odot(p) -> np.ndarray:
    """The ⊙ operator: homogeneous point ``[s; λ]`` (..., 4) -> (..., 4, 6)
    ``[[λ I, -s^], [0, 0]]``, so that ``ξ^ p = p^⊙ ξ``. A (..., 3) input is taken
    as ``[s; 1]``."""
    p = np.asarray(p, dtype=float)
    if p.ndim >= 1 and p.shape[-1] == 3:
        p = np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)
    p = as_batch(p, (4,), "odot")
    O = np.zeros(p.shape[:-1] + (4, 6))
    O[..., :3, :3] = p[..., 3, None, None] * np.eye(3)
    O[..., :3, 3:] = -hat(p[..., :3])
    return O


# ---------------------------------------------------------------- SO(3)
def rodrigues_coefficients(theta: np.ndarray):
    """A = sinθ/θ, B = (1-cosθ)/θ², C = (θ-sinθ)/θ³, accurate for every θ >= 0."""
    if np.ndim(theta) == 0:  # one angle: plain floats are ~20x faster than the array path
        t = float(theta)
        t2 = t * t
        if t < SMALL_ANGLE:
            return (1 - t2 / 6 + t2 * t2 / 120 - t2**3 / 5040,
                    0.5 - t2 / 24 + t2 * t2 / 720 - t2**3 / 40320,
                    1 / 6 - t2 / 120 + t2 * t2 / 5040 - t2**3 / 362880)
        h = math.sin(t / 2) / t
        return math.sin(t) / t, 2 * h * h, (t - math.sin(t)) / t**3
    t2 = theta * theta
    small = theta < SMALL_ANGLE
    ts = np.where(small, 1.0, theta)  # safe divisor
    A = np.where(small, 1 - t2 / 6 + t2 * t2 / 120 - t2**3 / 5040, np.sin(ts) / ts)
    half = np.sin(ts / 2) / ts
    B = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720 - t2**3 / 40320, 2 * half * half)
    C = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040 - t2**3 / 362880,
                 (ts - np.sin(ts)) / ts**3)
    return A, B, C


def exp_so3(w) -> np.ndarray:
    """Rodrigues: (..., 3) rotation vector -> (..., 3, 3) rotation matrix."""
    w = as_batch(w, (3,), "exp_so3")
    theta = np.linalg.norm(w, axis=-1)
    A, B, _ = rodrigues_coefficients(theta)
    W = hat(w)
    return np.eye(3) + np.expand_dims(A, (-1, -2)) * W + np.expand_dims(B, (-1, -2)) * (W @ W)


def log_so3(R) -> np.ndarray:
    """(..., 3, 3) rotation matrix -> (..., 3) rotation vector with angle in [0, π].

    Uses ``θ = atan2(|vee(R - Rᵀ)|/2, (tr R - 1)/2)``, accurate at 0 and at π; near π
    the axis comes from the symmetric part ``(R + Rᵀ)/2 - cosθ I = (1 - cosθ) a aᵀ``."""
    R = as_batch(R, (3, 3), "log_so3")
    s_vec = 0.5 * vee(R - np.swapaxes(R, -1, -2))  # sinθ · a
    s = np.linalg.norm(s_vec, axis=-1)
    c = np.clip(0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, c)
    A, _, _ = rodrigues_coefficients(theta)
    w = s_vec / np.expand_dims(A, -1)
    near_pi = c < -0.9
    if np.any(near_pi):
        Rp, thp, sp = R[near_pi], theta[near_pi], s_vec[near_pi]
        cp = c[near_pi]
        S = 0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - cp[:, None, None] * np.eye(3)
        S /= (1.0 - cp)[:, None, None]  # = a aᵀ
        i = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        rows = np.arange(len(i))
        a = S[rows, :, i] / np.sqrt(np.maximum(S[rows, i, i], 1e-300))[:, None]
        sign = np.where(np.einsum("ni,ni->n", a, sp) < 0, -1.0, 1.0)
        w = w.copy()
        w[near_pi] = (sign * thp)[:, None] * a
    return w


def left_jacobian_so3(w) -> np.ndarray:
    """Left Jacobian of SO(3): (..., 3) -> (..., 3, 3), ``J = I + B ω^ + C ω^²``,
    so that ``exp((w + dw)^) ≈ exp((J dw)^) exp(w^)``."""
    w = as_batch(w, (3,), "left_jacobian_so3")
    theta = np.linalg.norm(w, axis=-1)
    _, B, C = rodrigues_coefficients(theta)
    W = hat(w)
    return np.eye(3) + np.expand_dims(B, (-1, -2)) * W + np.expand_dims(C, (-1, -2)) * (W @ W)


def inv_left_jacobian_so3(w) -> np.ndarray:
    """Inverse of ``left_jacobian_so3``: ``I - ω^/2 + (1/θ² - cot(θ/2)/(2θ)) ω^²``."""
    w = as_batch(w, (3,), "inv_left_jacobian_so3")
    theta = np.linalg.norm(w, axis=-1)
    small = theta < SMALL_ANGLE
    ts = np.where(small, 1.0, theta)
    t2 = theta * theta
    D = np.where(small, 1 / 12 + t2 / 720 + t2 * t2 / 30240,
                 1 / ts**2 - np.cos(ts / 2) / (2 * ts * np.sin(ts / 2)))
    W = hat(w)
    return np.eye(3) - 0.5 * W + D[..., None, None] * (W @ W)


def right_jacobian_so3(w) -> np.ndarray:
    """Right Jacobian of SO(3): (..., 3) -> (..., 3, 3), ``J_r(w) = J_l(-w) = J_l(w)ᵀ``,
    so that ``exp((w + dw)^) ≈ exp(w^) exp((J_r dw)^)``."""
    w = as_batch(w, (3,), "right_jacobian_so3")
    return left_jacobian_so3(-w)


# ---------------------------------------------------------------- SE(3)
def make_pose(R, p) -> np.ndarray:
    """Stack (..., 3, 3) rotations and (..., 3) translations into (..., 4, 4) poses."""
    R = as_batch(R, (3, 3), "make_pose")
    p = as_batch(p, (3,), "make_pose")
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def exp_se3(xi) -> np.ndarray:
    """(..., 6) twist ``[ρ; φ]`` -> (..., 4, 4) pose ``[[exp(φ^), J_l(φ) ρ], [0, 1]]``."""
    xi = as_batch(xi, (6,), "exp_se3")
    if xi.ndim == 1:  # one twist (the filters' hot path): no batch machinery
        w = xi[3:]
        A, B, C = rodrigues_coefficients(math.sqrt(w @ w))
        W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        W2 = W @ W
        T = np.eye(4)
        T[:3, :3] += A * W + B * W2
        T[:3, 3] = xi[:3] + (B * W + C * W2) @ xi[:3]
        return T
    w, rho = xi[..., 3:], xi[..., :3]  # the same formulas, vectorized over leading axes
    A, B, C = (np.expand_dims(c, (-1, -2))
               for c in rodrigues_coefficients(np.linalg.norm(w, axis=-1)))
    W = hat(w)
    W2 = W @ W
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = np.eye(3) + A * W + B * W2  # exp(φ^)
    T[..., :3, 3] = rho + np.einsum("...ij,...j->...i", B * W + C * W2, rho)  # J_l(φ) ρ
    T[..., 3, 3] = 1.0
    return T


def log_se3(T) -> np.ndarray:
    """(..., 4, 4) pose -> (..., 6) twist ``[J_l(φ)⁻¹ p; φ]``, ``φ = log(R)``."""
    T = as_batch(T, (4, 4), "log_se3")
    phi = log_so3(T[..., :3, :3])
    rho = np.einsum("...ij,...j->...i", inv_left_jacobian_so3(phi), T[..., :3, 3])
    return np.concatenate([rho, phi], axis=-1)


def inv_se3(T) -> np.ndarray:
    """Closed-form inverse of (..., 4, 4) poses: ``[[Rᵀ, -Rᵀ p], [0, 1]]``."""
    T = as_batch(T, (4, 4), "inv_se3")
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def adjoint(T) -> np.ndarray:
    """Adjoint of (..., 4, 4) poses: (..., 6, 6) ``[[R, p^ R], [0, R]]`` for ``[v; ω]``,
    so that ``Ad(T) ξ = (T ξ^ T⁻¹)^∨``. Note ``exp(-τ u⋏) = Ad(exp(-τ u^))``."""
    T = as_batch(T, (4, 4), "adjoint")
    R = T[..., :3, :3]
    A = np.zeros(T.shape[:-2] + (6, 6))
    A[..., :3, :3] = R
    A[..., 3:, 3:] = R
    A[..., :3, 3:] = hat(T[..., :3, 3]) @ R
    return A


def left_jacobian_se3(xi) -> np.ndarray:
    """Left Jacobian of SE(3): (..., 6) -> (..., 6, 6) ``[[J, Q], [0, J]]`` (Barfoot),
    so that ``exp((ξ + dξ)^) ≈ exp((J dξ)^) exp(ξ^)``."""
    xi = as_batch(xi, (6,), "left_jacobian_se3")
    rho, phi = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(phi, axis=-1)
    # c2 and c3 cancel badly for small θ: use their series below 0.1 (error < 1e-14)
    small = theta < 0.1
    ts = np.where(small, 1.0, theta)
    t2 = theta * theta
    sn, cs = np.sin(ts), np.cos(ts)
    c1 = np.where(small, 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880,
                  (ts - sn) / ts**3)
    c2 = np.where(small, 1 / 24 - t2 / 720 + t2**2 / 40320 - t2**3 / 3628800,
                  (t2 + 2 * cs - 2) / (2 * ts**4))
    c3 = np.where(small, 1 / 120 - t2 / 2520 + t2**2 / 120960 - t2**3 / 9979200,
                  (2 * ts - 3 * sn + ts * cs) / (2 * ts**5))
    P, F = hat(rho), hat(phi)
    PF, FP = P @ F, F @ P
    FPF = F @ PF
    Q = (0.5 * P
         + c1[..., None, None] * (FP + PF + FPF)
         + c2[..., None, None] * (F @ FP + PF @ F - 3 * FPF)
         + c3[..., None, None] * (FPF @ F + F @ FPF))
    J = left_jacobian_so3(phi)
    out = np.zeros(xi.shape[:-1] + (6, 6))
    out[..., :3, :3] = J
    out[..., 3:, 3:] = J
    out[..., :3, 3:] = Q
    return out


def right_jacobian_se3(xi) -> np.ndarray:
    """Right Jacobian of SE(3): (..., 6) -> (..., 6, 6), ``J_r(ξ) = J_l(-ξ)``,
    so that ``exp((ξ + dξ)^) ≈ exp(ξ^) exp((J_r dξ)^)``."""
    xi = as_batch(xi, (6,), "right_jacobian_se3")
    return left_jacobian_se3(-xi)


# ---------------------------------------------------------------- checked pose arrays
def as_poses(x, name: str = "poses", n: int | None = None, *, rot_tol: float | None = 1e-3,
             labels=None) -> np.ndarray:
    """``x`` as a float (T, 4, 4) array of rigid transforms, checked; the one home of the
    check "poses are (T, 4, 4), finite, rigid" (callers wrap it in their own error type).

    Checks, in this order: shape (T, 4, 4), or (n, 4, 4) when ``n`` is given; finite values;
    last rows ``[0 0 0 1]`` (within 1e-9); rotations with ``max|RᵀR - I| <= rot_tol`` and
    ``det R > 0`` (``rot_tol=None`` skips this; the default 1e-3 accepts poses written with 6
    significant digits, as KITTI's ground-truth files are). A failure raises
    :class:`LieShapeError` (a ValueError) with a one-line message naming ``name``, what was
    expected and what was found, and for a bad pose its index (``"pose i"``, or ``labels[i]``,
    e.g. the line of a file it was read from).

    >>> as_poses(np.eye(4)[None]).shape
    (1, 4, 4)
    >>> as_poses(np.eye(4), "est")  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    LieShapeError: est: expected poses of shape (T, 4, 4), found shape (4, 4)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 3 or x.shape[1:] != (4, 4) or (n is not None and len(x) != n):
        raise LieShapeError(f"{name}: expected poses of shape ({'T' if n is None else n}, 4, 4), "
                            f"found shape {x.shape}")

    def at(i) -> str:
        return f"pose {i}" if labels is None else str(labels[i])

    bad = np.flatnonzero(~np.isfinite(x).all(axis=(1, 2)))
    if bad.size:
        raise LieShapeError(f"{name}, {at(bad[0])}: expected finite poses, found NaN or inf")
    bad = np.flatnonzero(~np.isclose(x[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-9).all(axis=1))
    if bad.size:
        raise LieShapeError(f"{name}, {at(bad[0])}: expected the last row of every pose to be "
                            f"[0 0 0 1], found {x[bad[0], 3].tolist()}")
    if rot_tol is not None:
        R = x[:, :3, :3]
        dev = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2), initial=0.0)
        det = np.linalg.det(R)
        bad = np.flatnonzero((dev > rot_tol) | (det <= 0))
        if bad.size:
            i = bad[0]
            raise LieShapeError(f"{name}, {at(i)}: expected a rotation matrix (RᵀR = I, "
                                f"det R = +1), found max|RᵀR - I| = {dev[i]:.3g}, "
                                f"det R = {det[i]:.6g}")
    return x
