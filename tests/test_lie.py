"""SO(3)/SE(3): identities by first-order perturbation on the manifold, round trips at
the edge cases, and agreement with scipy as an independent reference."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from vislam_lib import lie
from vislam_lib.lie import (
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
    vee,
)

EPS = 1e-6  # finite-difference step; first-order error is O(EPS), so compare to ~1e-5


def random_twists(rng, n, scale=1.0):
    return rng.normal(size=(n, 6)) * scale


def fd_jacobian(f, x, eps=EPS):
    """Central differences of a vector function f: R^n -> R^m at x, (m, n)."""
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


# ------------------------------------------------------------------ hats
def test_hat_vee_round_trip(rng):
    w = rng.normal(size=(5, 3))
    u = rng.normal(size=(5, 6))
    assert np.allclose(vee(hat(w)), w)
    assert np.allclose(vee(hat(u)), u)
    assert np.allclose(hat(w), -np.swapaxes(hat(w), -1, -2))


def test_hat_is_cross_product(rng):
    w, x = rng.normal(size=(2, 4, 3))
    assert np.allclose(np.einsum("nij,nj->ni", hat(w), x), np.cross(w, x))


def test_twist_hat_layout():
    u = np.array([1.0, 2, 3, 4, 5, 6])
    U = hat(u)
    assert np.allclose(U[:3, 3], [1, 2, 3])  # linear first
    assert np.allclose(vee(U[:3, :3]), [4, 5, 6])
    assert np.allclose(U[3], 0)


def test_curly_hat_is_commutator(rng):
    """(u⋏ ξ)^ = u^ ξ^ - ξ^ u^ (the adjoint action of se(3) on itself)."""
    u, xi = random_twists(rng, 2)
    assert np.allclose(hat(curly_hat(u) @ xi), hat(u) @ hat(xi) - hat(xi) @ hat(u))


def test_odot_identity(rng):
    """ξ^ p̲ = p̲^⊙ ξ for homogeneous points, including a scale λ ≠ 1."""
    xi = random_twists(rng, 6)
    p = np.concatenate([rng.normal(size=(6, 3)), rng.uniform(0.5, 2, size=(6, 1))], axis=1)
    assert np.allclose(np.einsum("nij,nj->ni", hat(xi), p), np.einsum("nij,nj->ni", odot(p), xi))
    assert odot(p[0, :3]).shape == (4, 6)


# ------------------------------------------------------------------ exp / log
@pytest.mark.parametrize("theta", [0.0, 1e-8, 1e-4, 0.5, 2.0, np.pi - 1e-6, np.pi])
def test_so3_round_trip_edge_cases(rng, theta):
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    w = theta * axes
    R = exp_so3(w)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-14)
    w2 = log_so3(R)
    if theta < np.pi - 1e-3:
        assert np.allclose(w2, w, atol=1e-10)
    else:  # at π the axis sign is ambiguous: compare rotations, and the angle
        assert np.allclose(np.linalg.norm(w2, axis=1), theta, atol=1e-9)
        if theta < np.pi:
            assert np.allclose(w2, w, atol=1e-7)
    assert np.allclose(exp_so3(w2), R, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-8, 1e-4, 0.05, 1.0, np.pi - 1e-6, np.pi])
def test_se3_round_trip_edge_cases(rng, theta):
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    xi = np.concatenate([rng.normal(size=(20, 3)) * 3, theta * axes], axis=1)
    T = exp_se3(xi)
    assert np.allclose(exp_se3(log_se3(T)), T, atol=1e-9)
    if theta < np.pi - 1e-3:
        assert np.allclose(log_se3(T), xi, atol=1e-9)


def test_log_of_random_rotations_matches_scipy(rng):
    Rs = Rotation.random(200, random_state=1)
    assert np.allclose(log_so3(Rs.as_matrix()), Rs.as_rotvec(), atol=1e-9)


def test_exp_matches_scipy_expm(rng):
    for xi in random_twists(rng, 20, scale=2.0):
        assert np.allclose(exp_se3(xi), scipy.linalg.expm(hat(xi)), atol=1e-10)
        assert np.allclose(exp_so3(xi[3:]), scipy.linalg.expm(hat(xi[3:])), atol=1e-12)
        assert np.allclose(exp_so3(xi[3:]), Rotation.from_rotvec(xi[3:]).as_matrix(),
                           atol=1e-12)


def test_small_angle_exp_is_accurate():
    """The series branch must agree with expm just below and above its threshold."""
    for t in [1e-12, 1e-6, 0.0099, 0.0101, 0.099, 0.101]:
        xi = np.array([0.3, -0.2, 0.5, t, -0.5 * t, 0.25 * t])
        assert np.allclose(exp_se3(xi), scipy.linalg.expm(hat(xi)), atol=1e-14, rtol=0)


def test_inverse_and_batch_shapes(rng):
    xi = random_twists(rng, 24).reshape(2, 3, 4, 6)
    T = exp_se3(xi)
    assert T.shape == (2, 3, 4, 4, 4)
    assert np.allclose(T @ inv_se3(T), np.eye(4), atol=1e-12)
    assert log_se3(T).shape == (2, 3, 4, 6)
    assert adjoint(T).shape == (2, 3, 4, 6, 6)
    assert curly_hat(xi).shape == (2, 3, 4, 6, 6)
    assert left_jacobian_se3(xi).shape == (2, 3, 4, 6, 6)


@pytest.mark.parametrize(
    "fn, bad",
    [(exp_se3, np.zeros(5)), (exp_so3, np.zeros((2, 4))), (log_se3, np.eye(3)),
     (log_so3, np.eye(4)), (inv_se3, np.zeros((4, 3))), (adjoint, np.eye(3)),
     (curly_hat, np.zeros(3)), (hat, np.zeros(4)), (vee, np.zeros((2, 3))),
     (odot, np.zeros(5))],
)
def test_wrong_shapes_raise_clear_error(fn, bad):
    with pytest.raises(LieShapeError, match=r"expected .*shape"):
        fn(bad)


# ------------------------------------------------------------------ adjoint
def test_adjoint_conjugation(rng):
    """Ad(T) ξ = (T ξ^ T⁻¹)^∨."""
    T = exp_se3(random_twists(rng, 10))
    xi = random_twists(rng, 10)
    lhs = np.einsum("nij,nj->ni", adjoint(T), xi)
    rhs = vee(T @ hat(xi) @ inv_se3(T))
    assert np.allclose(lhs, rhs)


def test_exp_of_curly_hat_is_adjoint_of_exp(rng):
    """exp(-τ u⋏) = Ad(exp(-τ u^)): the prediction Jacobian F needs no matrix exponential."""
    for u in random_twists(rng, 10):
        tau = 0.1
        assert np.allclose(scipy.linalg.expm(-tau * curly_hat(u)), adjoint(exp_se3(-tau * u)),
                           atol=1e-12)


def test_adjoint_moves_perturbation_across(rng):
    """T exp(ξ^) = exp((Ad(T) ξ)^) T."""
    T = exp_se3(random_twists(rng, 1)[0])
    xi = random_twists(rng, 1, 0.3)[0]
    assert np.allclose(T @ exp_se3(xi), exp_se3(adjoint(T) @ xi) @ T)


# ------------------------------------------------------------------ first-order identities
def test_exp_acting_on_point_first_order(rng):
    """exp(ξ^) p̲ ≈ p̲ + p̲^⊙ ξ: the derivative of exp(ξ^) p̲ at ξ = 0 is p̲^⊙."""
    p = np.append(rng.normal(size=3) * 5, 1.0)
    J = fd_jacobian(lambda xi: exp_se3(xi) @ p, np.zeros(6))
    assert np.allclose(J, odot(p), atol=1e-6)


def test_right_perturbation_of_inverse_action(rng):
    """d/dδ (μ exp(δ^))⁻¹ m̲ at δ = 0 equals -(μ⁻¹ m̲)^⊙ (the camera's pose Jacobian core)."""
    mu = exp_se3(random_twists(rng, 1)[0])
    m = np.append(rng.normal(size=3) * 10, 1.0)
    J = fd_jacobian(lambda d: inv_se3(mu @ exp_se3(d)) @ m, np.zeros(6))
    assert np.allclose(J, -odot(inv_se3(mu) @ m), atol=1e-6)


def test_perturbation_propagates_through_motion(rng):
    """μ exp(δ^) exp(τ u^) = μ exp(τ u^) exp((F δ)^) with F = exp(-τ u⋏) = Ad(exp(-τ u^))."""
    mu = exp_se3(random_twists(rng, 1)[0])
    u, tau = random_twists(rng, 1)[0], 0.1
    step = exp_se3(tau * u)
    base = mu @ step

    def f(d):
        return log_se3(inv_se3(base) @ mu @ exp_se3(d) @ step)

    J = fd_jacobian(f, np.zeros(6))
    assert np.allclose(J, adjoint(exp_se3(-tau * u)), atol=1e-6)


@pytest.mark.parametrize("scale", [1e-3, 0.5, 2.5])
def test_left_jacobian_so3_first_order(rng, scale):
    """exp((w + dw)^) ≈ exp((J_l(w) dw)^) exp(w^)."""
    w = rng.normal(size=3)
    w *= scale / np.linalg.norm(w)
    J = fd_jacobian(lambda x: log_so3(exp_so3(x) @ exp_so3(w).T), w)
    assert np.allclose(J, left_jacobian_so3(w), atol=1e-6)
    assert np.allclose(inv_left_jacobian_so3(w) @ left_jacobian_so3(w), np.eye(3), atol=1e-12)


@pytest.mark.parametrize("scale", [1e-3, 0.05, 0.5, 2.5])
def test_left_jacobian_se3_first_order(rng, scale):
    """exp((ξ + dξ)^) ≈ exp((J_l(ξ) dξ)^) exp(ξ^), in both branches of the coefficients."""
    xi = rng.normal(size=6)
    xi[3:] *= scale / np.linalg.norm(xi[3:])
    T = exp_se3(xi)
    J = fd_jacobian(lambda x: log_se3(exp_se3(x) @ inv_se3(T)), xi)
    assert np.allclose(J, left_jacobian_se3(xi), atol=1e-6)


def test_no_matrix_exponential_in_library_path():
    import inspect

    assert "expm" not in inspect.getsource(lie).replace("`scipy.linalg.expm`", "")


def test_single_twist_fast_path_equals_batch(rng):
    xi = np.concatenate([rng.normal(size=(50, 6)), [[1, 2, 3, 0, 0, 0], [1, 0, 0, 1e-9, 0, 0],
                                                    [0, 1, 0, np.pi, 0, 0]]])
    batch = exp_se3(xi)
    for x, T in zip(xi, batch, strict=True):
        assert np.allclose(exp_se3(x), T, atol=1e-15, rtol=0)
