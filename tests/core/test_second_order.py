"""The second-order observation noise: its Hessians against finite differences, its
covariance against sampling, the per-observation 4 -> 3 compression against the 4-row
update, the fast filter against the dense one with it, and its effect on accuracy."""

import numpy as np
import pytest

from vislam_lib.core.camera import dpi_dq, observe, stereo_matrix
from vislam_lib.core.lie import exp_se3
from vislam_lib.core.metrics import ate, nees
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.core.slam import SlamConfig, run_slam, run_slam_dense
from vislam_lib.core.slam.models import StandardEKF
from vislam_lib.core.slam.second_order import (
    point_jacobians,
    projection_hessians,
    second_order_noise,
    second_order_shift,
)
from vislam_lib.core.slam.state import JointState
from vislam_lib.core.slam.update import compress_stereo, joint_update
from vislam_lib.data.dataset import subsample
from vislam_lib.data.sim import simulate

K = np.array([[550.0, 0, 600], [0, 540.0, 180], [0, 0, 1]])
K_S = stereo_matrix(K, 0.6)
CAM_T_IMU = np.array([[0, -1, 0, 0.1], [0, 0, -1, 0.2], [1, 0, 0, 0.3], [0, 0, 0, 1.0]])
POSE = exp_se3(np.array([1.0, -2.0, 0.5, 0.1, -0.05, 0.3]))


def _points(rng, k=5):
    """World points 5..40 m in front of the camera at POSE."""
    q = np.c_[rng.uniform(-5, 5, (k, 2)), rng.uniform(5, 40, k), np.ones(k)]
    s = np.linalg.solve(CAM_T_IMU, q.T).T  # IMU frame
    return (s @ POSE.T)[:, :3]


def test_hessians_match_finite_differences():
    rng = np.random.default_rng(0)
    m = _points(rng)
    q = observe(K_S, CAM_T_IMU, POSE, m).q
    H = projection_hessians(K_S, CAM_T_IMU, POSE, q)
    for i in range(len(m)):
        def grad(mi, i=i):
            return observe(K_S, CAM_T_IMU, POSE, mi[None]).H_map[0]  # (4, 3)
        num = fd_jacobian(lambda x: grad(x).ravel(), m[i]).reshape(4, 3, 3)
        assert np.allclose(H[i], num, rtol=1e-5, atol=1e-9), i
        assert np.allclose(H[i], np.swapaxes(H[i], 1, 2))


def test_noise_is_the_covariance_of_the_quadratic_term():
    """For e ~ N(0, Σ), Cov(½ eᵀ Hₐ e, ½ eᵀ Hᵦ e) = ½ tr(Hₐ Σ Hᵦ Σ) exactly, and the mean
    is ½ tr(Hₐ Σ)."""
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, 3))
    Sigma = A @ A.T + np.eye(3)
    Hs = rng.standard_normal((4, 3, 3))
    Hs = Hs + np.swapaxes(Hs, 1, 2)
    dV = second_order_noise(Hs[None], Sigma[None])[0]
    e = rng.multivariate_normal(np.zeros(3), Sigma, size=400_000)
    quad = 0.5 * np.einsum("ni,aij,nj->na", e, Hs, e)
    assert np.allclose(dV, np.cov(quad.T), rtol=0.03, atol=0.03 * np.abs(dV).max())
    assert np.linalg.eigvalsh(dV).min() > -1e-12
    shift = second_order_shift(Hs[None], Sigma[None])[0]  # E[½ eᵀ Hₐ e] = ½ tr(Hₐ Σ)
    assert np.allclose(shift, quad.mean(axis=0), rtol=0.02, atol=0.02 * np.abs(shift).max())


def test_far_uncertain_landmark_gets_more_noise_than_near_one():
    q = np.array([[1.0, 0.5, 8.0, 1.0], [1.0, 0.5, 40.0, 1.0]])
    H = projection_hessians(K_S, CAM_T_IMU, POSE, q)
    depth_var = np.array([(8.0**2 * 1.4 / 330) ** 2, (40.0**2 * 1.4 / 330) ** 2])
    R = POSE[:3, :3] @ CAM_T_IMU[:3, :3].T  # optical axis in the world
    Sm = np.array([v * np.outer(R[:, 2], R[:, 2]) + 1e-4 * np.eye(3) for v in depth_var])
    dV = second_order_noise(H, Sm)
    assert np.trace(dV[1]) > 10 * np.trace(dV[0])
    # the disparity row uL - uR = f b / q₃ curves most: its extra variance is the largest part
    d = np.array([1.0, 0, -1.0, 0])
    assert d @ dV[1] @ d > 0.1 * np.trace(dV[1])


def _state(rng, k):
    m = _points(rng, k)
    st = JointState.initial(POSE, 0.05, k, None)
    st.lm, st.ids = m + rng.normal(0, 0.3, m.shape), np.arange(k)
    st.last_seen = np.zeros(k, dtype=int)
    st.slot_of[:] = np.arange(k)
    A = rng.standard_normal((6 + 3 * k, 6 + 3 * k))
    st.Sigma = 0.01 * (A @ A.T) / (6 + 3 * k) + 0.01 * np.eye(6 + 3 * k)
    return st


def test_per_observation_noise_compression_is_exact():
    """The 3-row update with P Vᵢ Pᵀ equals the textbook 4-row update with Vᵢ."""
    rng = np.random.default_rng(2)
    k = 4
    st = _state(rng, k)
    obs = observe(K_S, CAM_T_IMU, st.mu, st.lm)
    z = obs.z + rng.normal(0, 1.0, obs.z.shape)
    z[:, 3] = z[:, 1]  # a rectified pair: vL = vR
    Hz = projection_hessians(K_S, CAM_T_IMU, st.mu, obs.q)
    Vi = np.eye(4) + second_order_noise(Hz, st.Sigma[6:, 6:].reshape(k, 3, k, 3)[
        np.arange(k), :, np.arange(k), :])
    assert compress_stereo(obs.H_pose, obs.H_map, z - obs.z, Vi)[3].shape == (k, 3, 3)
    H = np.zeros((k, 4, st.n))
    H[:, :, :6] = obs.H_pose
    for i in range(k):
        H[i, :, 6 + 3 * i:9 + 3 * i] = obs.H_map[i]
    H = H.reshape(4 * k, st.n)
    R = np.zeros((4 * k, 4 * k))
    for i in range(k):
        R[4 * i:4 * i + 4, 4 * i:4 * i + 4] = Vi[i]
    S0 = st.Sigma.copy()
    Kg = S0 @ H.T @ np.linalg.inv(H @ S0 @ H.T + R)
    delta = Kg @ (z - obs.z).ravel()
    mu0, lm0 = st.mu.copy(), st.lm.copy()
    joint_update(st, StandardEKF(), st.landmark_rows(np.arange(k)), obs.H_pose, obs.H_map,
                 z - obs.z, Vi)
    assert np.allclose(st.Sigma, S0 - Kg @ H @ S0, atol=1e-12)
    assert np.allclose(st.mu, mu0 @ exp_se3(delta[:6]), atol=1e-12)
    assert np.allclose(st.lm, lm0 + delta[6:].reshape(k, 3), atol=1e-12)


@pytest.mark.parametrize("gate", [None, 9.49])
def test_fast_filter_equals_dense_with_second_order(gate):
    small = subsample(simulate(n_steps=60, seed=3), every=8)
    cfg = SlamConfig(max_age=None, gate=gate, second_order=True)
    a, b = run_slam(small, cfg), run_slam_dense(small, cfg)
    assert a.stats["accepted"] > 300
    assert np.abs(a.poses - b.poses).max() < 1e-9
    assert np.abs(a.pose_covs - b.pose_covs).max() < 1e-9
    ok = a.initialized
    assert np.abs(a.landmarks[ok] - b.landmarks[ok]).max() < 1e-9
    # and the term is not a no-op
    c = run_slam(small, SlamConfig(max_age=None, gate=gate))
    assert np.abs(a.poses - c.poses).max() > 1e-6


def test_second_order_noise_makes_the_invariant_filter_more_accurate_and_consistent():
    """On a 300-step default drive (σ_px 1), against the simulator's ground truth."""
    ds = simulate(n_steps=300, seed=4)
    first = run_slam(ds, SlamConfig(invariant=True))
    second = run_slam(ds, SlamConfig(invariant=True, second_order=True))
    a1, a2 = ate(first.poses, ds.gt_poses).rmse, ate(second.poses, ds.gt_poses).rmse
    assert a2 < 0.97 * a1  # measured 0.684 -> 0.641 m
    n1 = nees(first.poses, first.pose_covs, ds.gt_poses).mean()
    n2 = nees(second.poses, second.pose_covs, ds.gt_poses).mean()
    assert n2 < 0.9 * n1  # measured 49.8 -> 40.3 (still far above 6: see lesson 07)


def test_point_jacobians_are_the_observation_jacobians_before_the_projection():
    rng = np.random.default_rng(5)
    m = _points(rng)
    obs = observe(K_S, CAM_T_IMU, POSE, m)
    Qp, Qm = point_jacobians(CAM_T_IMU, POSE, obs.q)
    A = (K_S @ dpi_dq(obs.q))[:, :, :3]  # dz/dq over (x, y, z); q₄ = 1 does not move
    assert np.allclose(A @ Qp, obs.H_pose) and np.allclose(A @ Qm, obs.H_map)
    num = fd_jacobian(lambda x: observe(K_S, CAM_T_IMU, POSE, x[None]).q[0, :3], m[0])
    assert np.allclose(Qm[0], num, atol=1e-7)
