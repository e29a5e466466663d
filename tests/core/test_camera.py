"""Stereo camera model: every Jacobian against finite differences on the manifold."""

import numpy as np
import pytest

from vislam_lib.core.camera import (
    TriangulationLimits,
    dpi_dq,
    landmark_from_stereo,
    observe,
    pi,
    pixels,
    pixels_jacobian,
    stereo_depth_std,
    stereo_matrix,
    triangulate,
)
from vislam_lib.core.lie import exp_se3, inv_se3, make_pose
from vislam_lib.core.numdiff import fd_jacobian

K = np.array([[552.554261, 0, 682.049453], [0, 552.554261, 238.769549], [0, 0, 1]])
B = 0.6
# a KITTI-360-like extrinsic: optical z along IMU x, optical x = -IMU y, optical y = -IMU z
R_IC = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])
IMU_T_CAM = make_pose(R_IC, np.array([1.5, 0.0, 0.65]))
CAM_T_IMU = inv_se3(IMU_T_CAM)


def scene(rng, k=8):
    mu = exp_se3(rng.normal(size=6) * [5, 5, 1, 0.05, 0.05, 1.0])
    # points 5-40 m in front of the camera, inside the image
    p_c = np.stack([rng.uniform(-8, 8, k), rng.uniform(-2, 2, k), rng.uniform(5, 40, k)], axis=1)
    s = p_c @ R_IC.T + IMU_T_CAM[:3, 3]
    m = s @ mu[:3, :3].T + mu[:3, 3]
    return mu, m, p_c


def test_stereo_matrix_is_the_reports():
    Ks = stereo_matrix(K, B)
    assert np.allclose(Ks[2], [552.554261, 0, 682.049453, -552.554261 * 0.6])
    assert np.isclose(Ks[2, 3], -331.53, atol=0.01)  # the report's printed value
    with pytest.raises(ValueError, match="baseline"):
        stereo_matrix(K, 0.0)


def test_dpi_dq_against_finite_differences(rng):
    for _ in range(5):
        q = np.append(rng.normal(size=3) + [0, 0, 5], 1.0)
        assert np.allclose(dpi_dq(q), fd_jacobian(pi, q), atol=1e-8)


def test_pixels_jacobian_is_the_chain_through_dpi_dq(rng):
    """The closed form (K A - z e₃ᵀA) / q₃ equals K dpi_dq(q) A, for the stereo K_s and for
    rows of it, over a batch of points and any A, and against finite differences."""
    Ks = stereo_matrix(K, 0.6)
    q = np.concatenate([rng.normal(size=(7, 3)) + [0, 0, 6], np.ones((7, 1))], axis=1)
    A = rng.normal(size=(7, 4, 5))
    for Kr in (Ks, Ks[[0, 2, 1]]):
        z = pi(q) @ Kr.T
        J = pixels_jacobian(Kr @ A, z, A[:, 2], q[:, 2])
        assert J.shape == (7, len(Kr), 5)
        assert np.allclose(J, Kr @ dpi_dq(q) @ A, atol=1e-12)
    x0 = rng.normal(size=5)
    num = fd_jacobian(lambda x: pi(q[0] + A[0] @ (x - x0)) @ Ks.T, x0)
    assert np.allclose(pixels_jacobian(Ks @ A[0], pi(q[0]) @ Ks.T, A[0, 2], q[0, 2]), num,
                       atol=1e-6)
    wrong = (Ks @ A[0] - (pi(q[0]) @ Ks.T)[:, None] * A[0, 3]) / q[0, 2]  # e₄ for e₃: fails
    assert not np.allclose(wrong, num, atol=1e-6)


def test_dpi_dq_erratum():
    """The last row is (1/q₃)[0, 0, -q₄/q₃, 1] — not the report's -q₄/q₂ — and the
    whole matrix carries the leading 1/q₃."""
    q = np.array([1.0, 2.0, 4.0, 1.0])
    J = dpi_dq(q)
    assert np.isclose(J[3, 2], -q[3] / q[2] ** 2)
    assert np.isclose(J[0, 0], 1 / q[2])
    assert not np.isclose(J[3, 2], -q[3] / q[1] / q[2])


def test_pose_and_map_jacobians(rng):
    Ks = stereo_matrix(K, B)
    mu, m, _ = scene(rng)
    obs = observe(Ks, CAM_T_IMU, mu, m)
    for i in range(len(m)):
        def z_of_pose(d, i=i):
            return observe(Ks, CAM_T_IMU, mu @ exp_se3(d), m[i:i + 1]).z[0]

        def z_of_m(x):
            return observe(Ks, CAM_T_IMU, mu, x[None]).z[0]

        assert np.allclose(obs.H_pose[i], fd_jacobian(z_of_pose, np.zeros(6)), rtol=1e-5, atol=1e-4)
        assert np.allclose(obs.H_map[i], fd_jacobian(z_of_m, m[i]), rtol=1e-5, atol=1e-5)


def test_observe_matches_pixels(rng):
    Ks = stereo_matrix(K, B)
    mu, m, p_c = scene(rng)
    assert np.allclose(observe(Ks, CAM_T_IMU, mu, m).z, pixels(Ks, p_c))


def test_triangulation_inverts_projection_and_its_jacobian(rng):
    Ks = stereo_matrix(K, B)
    _, _, p_c = scene(rng)
    z = pixels(Ks, p_c)
    p, J, valid = triangulate(z, K, B)
    assert valid.all()
    assert np.allclose(p, p_c, atol=1e-9)
    for i in range(len(z)):
        num = fd_jacobian(lambda x: triangulate(x, K, B)[0], z[i])
        assert np.allclose(J[i], num, rtol=1e-6, atol=1e-7)


def test_triangulation_rejects_bad_disparity_and_depth():
    z = np.array([[700.0, 240, 700.0, 240],  # d = 0
                  [700.0, 240, 710.0, 240],  # d < 0
                  [700.0, 240, 699.0, 240],  # d = 1 px -> 331 m, too far
                  [700.0, 240, 680.0, 240]])  # d = 20 px -> 16.6 m
    p, J, valid = triangulate(z, K, B)
    assert valid.tolist() == [False, False, False, True]
    assert np.isnan(p[:3]).all() and np.isfinite(p[3]).all()
    _, _, valid = triangulate(z, K, B, TriangulationLimits(max_depth=400.0))
    assert valid.tolist() == [False, False, True, True]


def test_landmark_from_stereo_jacobians(rng):
    Ks = stereo_matrix(K, B)
    mu, m, p_c = scene(rng, k=5)
    z = pixels(Ks, p_c)
    m0, Jx, Jz, valid = landmark_from_stereo(z, K, B, mu, IMU_T_CAM)
    assert valid.all() and np.allclose(m0, m, atol=1e-9)
    for i in range(len(z)):
        def f_pose(d, i=i):
            return landmark_from_stereo(z[i:i + 1], K, B, mu @ exp_se3(d), IMU_T_CAM)[0][0]

        def f_z(x):
            return landmark_from_stereo(x[None], K, B, mu, IMU_T_CAM)[0][0]

        assert np.allclose(Jx[i], fd_jacobian(f_pose, np.zeros(6)), atol=1e-5)
        assert np.allclose(Jz[i], fd_jacobian(f_z, z[i]), rtol=1e-6, atol=1e-6)


def test_stereo_depth_std_is_the_first_order_spread_of_fb_over_d(rng):
    f, b, sigma, z = 552.55, 0.6, 1.0, 10.0  # 33 px of disparity: first order holds
    d = f * b / z + np.sqrt(2) * sigma * rng.standard_normal(200_000)
    assert np.isclose(np.std(f * b / d), stereo_depth_std(z, f, b, sigma), rtol=0.02)
