"""SO(3) and SE(3) on one footing.

The group-generic properties (exp/log and hat/vee round trips, adjoints, left and right
Jacobians against finite differences on the manifold, inverse, batching, the action on
points) are each one test body parametrised over a small description of the group, the
way manif tests every group with one test class. The group-specific identities (⊙, the
twist layout, the filters' perturbation identities), scipy as an independent reference,
the fast path and the shape errors follow.
"""

import inspect
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from vislam_lib.core import lie
from vislam_lib.core.lie import (
    LieShapeError,
    adjoint,
    curly_hat,
    exp_se3,
    exp_so3,
    hat,
    inv_left_jacobian_so3,
    inv_se3,
    left_jacobian_se3,
    left_jacobian_so3,
    log_se3,
    log_so3,
    odot,
    right_jacobian_se3,
    right_jacobian_so3,
    vee,
)
from vislam_lib.core.numdiff import fd_jacobian, manifold_jacobian

FD_ATOL = 1e-6  # central differences with ε = 1e-6 are good to ~1e-9; compare to 1e-6


def _apply(A, x):
    return np.einsum("...ij,...j->...i", A, x)


@dataclass(frozen=True)
class Group:
    """A matrix Lie group as the tests see it. Tangent vectors have shape (..., dim),
    the rotation part last (``ω`` for SO(3), ``[v; ω]`` for SE(3)); elements are
    (..., size, size) matrices; ``act`` moves (..., 3) points."""

    name: str
    dim: int
    size: int
    exp: Callable
    log: Callable
    hat: Callable
    vee: Callable
    adjoint: Callable  # Ad_X: (..., dim, dim), (X ξ^ X⁻¹)^∨ = Ad_X ξ
    ad: Callable  # ad_u: (..., dim, dim), (ad_u ξ)^ = [u^, ξ^]
    left_jacobian: Callable
    right_jacobian: Callable
    inverse: Callable
    act: Callable
    compose: Callable = np.matmul

    def __str__(self) -> str:
        return self.name

    def tangent(self, rng, n, theta=None, scale=1.0):
        """(n, dim) random tangent vectors; with ``theta`` every rotation part has angle
        θ (random axes) and the translation parts are ~N(0, 3²)."""
        x = rng.normal(size=(n, self.dim)) * scale
        if theta is not None:
            x[:, :-3] *= 3
            x[:, -3:] *= theta / np.linalg.norm(x[:, -3:], axis=1, keepdims=True)
        return x

    def rplus(self, X, d):
        """Right perturbation ``X exp(δ^)``."""
        return self.compose(X, self.exp(d))

    def rminus(self, Y, X):
        """``log(X⁻¹ Y)^∨``: the δ with ``Y = X exp(δ^)``."""
        return self.log(self.compose(self.inverse(X), Y))

    def lminus(self, Y, X):
        """``log(Y X⁻¹)^∨``: the δ with ``Y = exp(δ^) X``."""
        return self.log(self.compose(Y, self.inverse(X)))


SO3 = Group(
    "SO3", dim=3, size=3, exp=exp_so3, log=log_so3, hat=hat, vee=vee,
    adjoint=lambda R: np.asarray(R, dtype=float), ad=hat,
    left_jacobian=left_jacobian_so3, right_jacobian=right_jacobian_so3,
    inverse=lambda R: np.swapaxes(R, -1, -2), act=_apply,
)
SE3 = Group(
    "SE3", dim=6, size=4, exp=exp_se3, log=log_se3, hat=hat, vee=vee,
    adjoint=adjoint, ad=curly_hat,
    left_jacobian=left_jacobian_se3, right_jacobian=right_jacobian_se3,
    inverse=inv_se3, act=lambda T, p: _apply(T[..., :3, :3], p) + T[..., :3, 3],
)
each_group = pytest.mark.parametrize("G", [SO3, SE3], ids=str)


# ================================================================== every group
@each_group
@pytest.mark.parametrize(
    "theta", [0.0, 1e-8, 1e-4, 0.05, 0.5, 1.0, 2.0, np.pi - 1e-6, np.pi])
def test_exp_log_round_trip_edge_cases(G, rng, theta):
    x = G.tangent(rng, 20, theta)
    X = G.exp(x)
    R = X[:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(X[:, 3:, :], np.eye(G.size)[3:])  # SE(3): last row [0 0 0 1]
    y = G.log(X)
    if theta < np.pi - 1e-3:
        assert np.allclose(y, x, atol=1e-10)
    else:  # at π the axis sign is ambiguous: compare elements, and the angle
        assert np.allclose(np.linalg.norm(y[:, -3:], axis=1), theta, atol=1e-9)
        if theta < np.pi:
            assert np.allclose(y, x, atol=1e-7)
    assert np.allclose(G.exp(y), X, atol=1e-12)


@each_group
def test_hat_vee_round_trip(G, rng):
    x = G.tangent(rng, 5)
    X = G.hat(x)
    assert X.shape == (5, G.size, G.size)
    assert np.allclose(G.vee(X), x)
    assert np.allclose(X[:, :3, :3], -np.swapaxes(X[:, :3, :3], -1, -2))  # skew rotation part
    assert np.allclose(X[:, 3:, :], 0)  # SE(3): last row zero


@each_group
def test_adjoint_conjugation(G, rng):
    """Ad(X) ξ = (X ξ^ X⁻¹)^∨, X exp(ξ^) X⁻¹ = exp((Ad(X) ξ)^), and Ad is a homomorphism."""
    X, Y = G.exp(G.tangent(rng, 10)), G.exp(G.tangent(rng, 10))
    xi = G.tangent(rng, 10)
    Ad = G.adjoint(X)
    assert np.allclose(_apply(Ad, xi), G.vee(X @ G.hat(xi) @ G.inverse(X)))
    small = 0.3 * xi
    assert np.allclose(X @ G.exp(small) @ G.inverse(X), G.exp(_apply(Ad, small)))
    assert np.allclose(X @ G.exp(small), G.exp(_apply(Ad, small)) @ X)  # moves ξ across
    assert np.allclose(G.adjoint(X @ Y), Ad @ G.adjoint(Y), atol=1e-12)
    assert np.allclose(G.adjoint(G.inverse(X)), np.linalg.inv(Ad), atol=1e-12)


@each_group
def test_ad_is_commutator_and_generates_adjoint(G, rng):
    """(ad_u ξ)^ = u^ ξ^ - ξ^ u^ (the adjoint action of the algebra on itself), and
    exp(-τ ad_u) = Ad(exp(-τ u^)): the prediction Jacobian F needs no matrix exponential."""
    u, xi = G.tangent(rng, 2)
    assert np.allclose(G.hat(G.ad(u) @ xi), G.hat(u) @ G.hat(xi) - G.hat(xi) @ G.hat(u))
    tau = 0.1
    for u in G.tangent(rng, 10):
        assert np.allclose(scipy.linalg.expm(-tau * G.ad(u)), G.adjoint(G.exp(-tau * u)),
                           atol=1e-12)


@each_group
@pytest.mark.parametrize("scale", [0.0, 1e-3, 0.05, 0.5, 2.5, 3.0])
def test_jacobians_against_finite_differences(G, rng, scale):
    """exp((x + δ)^) ≈ exp((J_l(x) δ)^) exp(x^) ≈ exp(x^) exp((J_r(x) δ)^), on both sides
    of the coefficients' series thresholds (0.01 and 0.1) and up to near π."""
    x = G.tangent(rng, 1)[0]
    x[-3:] *= scale / np.linalg.norm(x[-3:])
    J_l = manifold_jacobian(G.exp, x, minus=G.lminus)
    J_r = manifold_jacobian(G.exp, x, minus=G.rminus)
    assert J_l.shape == J_r.shape == (G.dim, G.dim)
    assert np.allclose(J_l, G.left_jacobian(x), atol=FD_ATOL)
    assert np.allclose(J_r, G.right_jacobian(x), atol=FD_ATOL)


@each_group
def test_left_and_right_jacobians_agree(G, rng):
    """J_r(x) = J_l(-x) and J_l(x) = Ad(exp(x^)) J_r(x)."""
    x = G.tangent(rng, 10, scale=1.5)
    J_r = G.right_jacobian(x)
    assert np.allclose(J_r, G.left_jacobian(-x), atol=1e-15, rtol=0)
    assert np.allclose(G.left_jacobian(x), G.adjoint(G.exp(x)) @ J_r, atol=1e-12)


@each_group
def test_inverse(G, rng):
    x = G.tangent(rng, 10)
    X = G.exp(x)
    assert np.allclose(X @ G.inverse(X), np.eye(G.size), atol=1e-12)
    assert np.allclose(G.inverse(X) @ X, np.eye(G.size), atol=1e-12)
    assert np.allclose(G.inverse(X), G.exp(-x), atol=1e-12)


@each_group
def test_batch_shapes(G, rng):
    """Every function takes any leading axes, and batching changes no result."""
    x = G.tangent(rng, 24).reshape(2, 3, 4, G.dim)
    X = G.exp(x)
    d, s = G.dim, G.size
    assert X.shape == G.hat(x).shape == G.inverse(X).shape == (2, 3, 4, s, s)
    assert G.log(X).shape == G.vee(G.hat(x)).shape == (2, 3, 4, d)
    for f, arg in [(G.adjoint, X), (G.ad, x), (G.left_jacobian, x), (G.right_jacobian, x)]:
        assert f(arg).shape == (2, 3, 4, d, d)
    assert np.allclose(X @ G.inverse(X), np.eye(s), atol=1e-12)
    for f in (G.exp, G.left_jacobian, G.right_jacobian, G.ad):
        assert np.allclose(f(x)[1, 2, 3], f(x[1, 2, 3]), atol=1e-15, rtol=0)


@each_group
def test_action_on_points(G, rng):
    """(X Y)·p = X·(Y·p), X⁻¹·(X·p) = p, and d/dδ exp(δ^)·p at 0 has columns (e_i^ p̲)."""
    X, Y = G.exp(G.tangent(rng, 2))
    p = rng.normal(size=3) * 5
    assert np.allclose(G.act(X @ Y, p), G.act(X, G.act(Y, p)))
    assert np.allclose(G.act(G.inverse(X), G.act(X, p)), p)
    p_h = np.append(p, 1.0)[:G.size]  # homogeneous for SE(3), the point itself for SO(3)
    expected = (G.hat(np.eye(G.dim)) @ p_h)[:, :3].T
    assert np.allclose(fd_jacobian(lambda d: G.act(G.exp(d), p), np.zeros(G.dim)), expected,
                       atol=FD_ATOL)


# ================================================================== SO(3)
def test_hat_is_cross_product(rng):
    w, x = rng.normal(size=(2, 4, 3))
    assert np.allclose(np.einsum("nij,nj->ni", hat(w), x), np.cross(w, x))


@pytest.mark.parametrize("scale", [0.0, 1e-3, 0.5, 2.5])
def test_inv_left_jacobian_so3(rng, scale):
    w = rng.normal(size=3)
    w *= scale / np.linalg.norm(w)
    assert np.allclose(inv_left_jacobian_so3(w) @ left_jacobian_so3(w), np.eye(3), atol=1e-12)
    assert np.allclose(right_jacobian_so3(w), left_jacobian_so3(w).T, atol=1e-15, rtol=0)


def test_log_of_random_rotations_matches_scipy():
    Rs = Rotation.random(200, random_state=1)
    assert np.allclose(log_so3(Rs.as_matrix()), Rs.as_rotvec(), atol=1e-9)


# ================================================================== SE(3)
def test_twist_hat_layout():
    u = np.array([1.0, 2, 3, 4, 5, 6])
    U = hat(u)
    assert np.allclose(U[:3, 3], [1, 2, 3])  # linear first
    assert np.allclose(vee(U[:3, :3]), [4, 5, 6])
    assert np.allclose(U[3], 0)


def test_odot_identity(rng):
    """ξ^ p̲ = p̲^⊙ ξ for homogeneous points, including a scale λ ≠ 1."""
    xi = SE3.tangent(rng, 6)
    p = np.concatenate([rng.normal(size=(6, 3)), rng.uniform(0.5, 2, size=(6, 1))], axis=1)
    assert np.allclose(np.einsum("nij,nj->ni", hat(xi), p), np.einsum("nij,nj->ni", odot(p), xi))
    assert odot(p[0, :3]).shape == (4, 6)


def test_exp_acting_on_point_first_order(rng):
    """exp(ξ^) p̲ ≈ p̲ + p̲^⊙ ξ: the derivative of exp(ξ^) p̲ at ξ = 0 is p̲^⊙."""
    p = np.append(rng.normal(size=3) * 5, 1.0)
    J = fd_jacobian(lambda xi: exp_se3(xi) @ p, np.zeros(6))
    assert np.allclose(J, odot(p), atol=1e-6)


def test_right_perturbation_of_inverse_action(rng):
    """d/dδ (μ exp(δ^))⁻¹ m̲ at δ = 0 equals -(μ⁻¹ m̲)^⊙ (the camera's pose Jacobian core)."""
    mu = exp_se3(SE3.tangent(rng, 1)[0])
    m = np.append(rng.normal(size=3) * 10, 1.0)
    J = manifold_jacobian(lambda T: inv_se3(T) @ m, mu, plus=SE3.rplus, n=6)
    assert np.allclose(J, -odot(inv_se3(mu) @ m), atol=1e-6)


def test_perturbation_propagates_through_motion(rng):
    """μ exp(δ^) exp(τ u^) = μ exp(τ u^) exp((F δ)^) with F = exp(-τ u⋏) = Ad(exp(-τ u^))."""
    mu = exp_se3(SE3.tangent(rng, 1)[0])
    u, tau = SE3.tangent(rng, 1)[0], 0.1
    step = exp_se3(tau * u)
    J = manifold_jacobian(lambda T: T @ step, mu, plus=SE3.rplus, minus=SE3.rminus, n=6)
    assert np.allclose(J, adjoint(exp_se3(-tau * u)), atol=1e-6)


def test_single_twist_fast_path_equals_batch(rng):
    xi = np.concatenate([rng.normal(size=(50, 6)), [[1, 2, 3, 0, 0, 0], [1, 0, 0, 1e-9, 0, 0],
                                                    [0, 1, 0, np.pi, 0, 0]]])
    batch = exp_se3(xi)
    for x, T in zip(xi, batch, strict=True):
        assert np.allclose(exp_se3(x), T, atol=1e-15, rtol=0)


# ================================================================== against scipy
def test_exp_matches_scipy_expm(rng):
    for xi in SE3.tangent(rng, 20, scale=2.0):
        assert np.allclose(exp_se3(xi), scipy.linalg.expm(hat(xi)), atol=1e-10)
        assert np.allclose(exp_so3(xi[3:]), scipy.linalg.expm(hat(xi[3:])), atol=1e-12)
        assert np.allclose(exp_so3(xi[3:]), Rotation.from_rotvec(xi[3:]).as_matrix(),
                           atol=1e-12)


def test_small_angle_exp_is_accurate():
    """The series branch must agree with expm just below and above its threshold."""
    for t in [1e-12, 1e-6, 0.0099, 0.0101, 0.099, 0.101]:
        xi = np.array([0.3, -0.2, 0.5, t, -0.5 * t, 0.25 * t])
        assert np.allclose(exp_se3(xi), scipy.linalg.expm(hat(xi)), atol=1e-14, rtol=0)


def test_no_matrix_exponential_in_library_path():
    assert "expm" not in inspect.getsource(lie).replace("`scipy.linalg.expm`", "")


# ================================================================== shapes
@pytest.mark.parametrize(
    "fn, bad",
    [(exp_se3, np.zeros(5)), (exp_so3, np.zeros((2, 4))), (log_se3, np.eye(3)),
     (log_so3, np.eye(4)), (inv_se3, np.zeros((4, 3))), (adjoint, np.eye(3)),
     (curly_hat, np.zeros(3)), (hat, np.zeros(4)), (vee, np.zeros((2, 3))),
     (odot, np.zeros(5)), (left_jacobian_so3, np.zeros(6)), (right_jacobian_so3, np.zeros(6)),
     (left_jacobian_se3, np.zeros(3)), (right_jacobian_se3, np.zeros(3))],
)
def test_wrong_shapes_raise_clear_error(fn, bad):
    with pytest.raises(LieShapeError, match=r"expected .*shape"):
        fn(bad)
