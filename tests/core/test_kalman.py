"""vislam_lib.core.kalman (lesson 00): the Kalman update against its textbook forms, the 1-D
filter against the Riccati solution, every Jacobian against finite differences, the Monte
Carlo NEES of the linear filter inside its χ² band, and planar SLAM against dead reckoning
on the simulated drive (vislam_lib.data.planar_sim)."""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from vislam_lib.core import kalman, metrics
from vislam_lib.core.errors import FilterHealthError, InputError
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.data.planar_sim import simulate_planar_drive, simulate_track


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.5 * np.eye(n)


# ------------------------------------------------------------------ the linear update
@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (4, 2), (6, 3)])
def test_update_equals_the_textbook_gain_and_the_joseph_form(n, m):
    rng = np.random.default_rng(10 * n + m)
    for _ in range(5):
        P, R = _spd(rng, n), _spd(rng, m)
        H, x, z = rng.normal(size=(m, n)), rng.normal(size=n), rng.normal(size=m)
        x1, P1, nis = kalman.kf_update(x, P, z, H, R)
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        IKH = np.eye(n) - K @ H
        r = z - H @ x
        assert np.allclose(x1, x + K @ r, atol=1e-12)
        assert np.allclose(P1, IKH @ P, atol=1e-12)
        assert np.allclose(P1, IKH @ P @ IKH.T + K @ R @ K.T, atol=1e-12)
        assert np.isclose(nis, r @ np.linalg.solve(S, r), rtol=1e-12)
        assert np.abs(P1 - P1.T).max() < 1e-14 * np.abs(P).max() * n
        assert np.all(np.linalg.eigvalsh(P1) > 0)


def test_update_batches_independent_runs():
    rng = np.random.default_rng(3)
    P = np.stack([_spd(rng, 3) for _ in range(4)])
    x, z = rng.normal(size=(4, 3)), rng.normal(size=(4, 2))
    H, R = rng.normal(size=(2, 3)), _spd(rng, 2)
    xb, Pb, nisb = kalman.kf_update(x, P, z, H, R)
    for i in range(4):
        xi, Pi, nisi = kalman.kf_update(x[i], P[i], z[i], H, R)
        assert np.allclose(xb[i], xi) and np.allclose(Pb[i], Pi) and np.isclose(nisb[i], nisi)


def test_update_refuses_an_indefinite_innovation_covariance():
    with pytest.raises(FilterHealthError, match="not positive definite"):
        kalman.kf_update(np.zeros(1), -np.eye(1), np.ones(1), np.eye(1), np.zeros((1, 1)))


def test_predict_is_f_p_ft_plus_q():
    rng = np.random.default_rng(4)
    F, Q = kalman.constant_velocity_model(0.3, 2.0)
    P, x = _spd(rng, 2), rng.normal(size=2)
    x1, P1 = kalman.kf_predict(x, P, F, Q)
    assert np.allclose(x1, F @ x) and np.allclose(P1, F @ P @ F.T + Q)
    # Q is the exact discretisation of white-noise acceleration: two half steps = one step
    Fh, Qh = kalman.constant_velocity_model(0.15, 2.0)
    assert np.allclose(Fh @ Qh @ Fh.T + Qh, Q) and np.allclose(Fh @ Fh, F)


# ------------------------------------------------------------------ one dimension
def test_gaussian_product_is_bayes_rule_on_a_grid():
    x = np.linspace(-20, 30, 200001)
    mean, var, z, r = 3.0, 4.0, 7.0, 2.5
    d = np.exp(-0.5 * (x - mean) ** 2 / var - 0.5 * (x - z) ** 2 / r)
    d /= d.sum()
    m_post, v_post = kalman.gaussian_multiply(mean, var, z, r)
    assert np.isclose(np.sum(x * d), m_post, atol=1e-9)
    assert np.isclose(np.sum((x - m_post) ** 2 * d), v_post, atol=1e-7)
    assert kalman.gaussian_add(1.0, 2.0, 3.0, 4.0) == (4.0, 6.0)


@pytest.mark.parametrize("q,r", [(1.0, 1.0), (0.01, 4.0), (3.0, 0.2), (0.01, 100.0)])
def test_1d_steady_state_gain_matches_the_riccati_solution(q, r):
    M = solve_discrete_are(np.eye(1), np.eye(1), q * np.eye(1), r * np.eye(1))[0, 0]  # prior var
    K_riccati = M / (M + r)
    _, P, K = kalman.kf_1d(np.zeros(5000), q, r)
    assert np.isclose(K[-1], K_riccati, rtol=1e-10)
    assert np.isclose(P[-1], (1 - K_riccati) * M, rtol=1e-10)
    assert np.isclose(K[-1] ** 2 / (1 - K[-1]), q / r, rtol=1e-8)  # K²/(1-K) = Q/R


def test_kf_1d_equals_the_multivariate_filter_with_n_1():
    rng = np.random.default_rng(5)
    z = np.cumsum(rng.normal(size=50)) + rng.normal(size=50)
    x1, p1, _ = kalman.kf_1d(z, 0.5, 2.0, x0=0.0, p0=10.0)
    xs, Ps, _ = kalman.run_kf(z[:, None], [0.0], [[10.0]], np.eye(1), 0.5 * np.eye(1),
                              np.eye(1), 2.0 * np.eye(1))
    assert np.allclose(x1, xs[:, 0]) and np.allclose(p1, Ps[:, 0, 0])


def test_gh_filter_with_the_kalman_steady_state_gains_equals_the_kalman_filter():
    """The g-h filter is the steady-state Kalman filter of the constant-velocity model
    (with g = k₁, h = k₂ Δt) when the filter starts in its steady state."""
    dt, q, R = 0.5, 0.2, 1.5
    F, Q = kalman.constant_velocity_model(dt, q)
    H = np.array([[1.0, 0.0]])
    M = solve_discrete_are(F.T, H.T, Q, R * np.eye(1))
    k = (M @ H.T / (H @ M @ H.T + R))[:, 0]
    _, z = simulate_track(200, dt, q, np.sqrt(R), seed=6)
    P_post = (np.eye(2) - np.outer(k, H[0])) @ M  # steady state after an update
    xs, Ps, _ = kalman.run_kf(z, [z[0, 0], 0.0], P_post, F, Q, H, R * np.eye(1))
    x_gh, dx_gh = kalman.gh_filter(z[:, 0], z[0, 0], 0.0, g=k[0], h=k[1] * dt, dt=dt)
    assert np.allclose(x_gh, xs[:, 0], atol=1e-9) and np.allclose(dx_gh, xs[:, 1], atol=1e-9)


# ------------------------------------------------------------------ consistency
def test_monte_carlo_nees_of_the_linear_filter_inside_its_band():
    N, T, dt, q, s = 40, 80, 1.0, 0.05, 1.5
    truth, z = simulate_track(T, dt, q, s, runs=N, seed=7)
    band = metrics.nees_band(2, N)
    out = {}
    for scale in (1.0, 0.1):
        F, Q = kalman.constant_velocity_model(dt, scale * q)
        xs, Ps, nis = kalman.run_kf(z, [0.0, 1.0], np.zeros((2, 2)), F, Q,
                                    np.array([[1.0, 0.0]]), s**2 * np.eye(1))
        e = xs - truth
        out[scale] = np.einsum("...i,...i->...", e, np.linalg.solve(Ps, e[..., None])[..., 0])
    matched = out[1.0].mean(axis=1)
    assert np.mean((matched > band[0]) & (matched < band[1])) >= 0.85
    assert band[0] < matched.mean() < band[1]
    assert out[0.1].mean(axis=1)[10:].min() > band[1]  # Q/10: overconfident


# ------------------------------------------------------------------ Jacobians
@pytest.mark.parametrize("seed", range(5))
def test_every_jacobian_against_finite_differences(seed):
    rng = np.random.default_rng(seed)
    x = np.append(rng.normal(size=2) * 3, rng.uniform(-3, 3))
    u, dt = np.array([rng.uniform(0.1, 2), rng.normal()]), 0.2
    m = x[:2] + rng.uniform(0.5, 10) * np.array([np.cos(a := rng.uniform(-3, 3)), np.sin(a)])
    F, G = kalman.unicycle_jacobians(x, u, dt)
    assert np.abs(F - fd_jacobian(lambda s: kalman.unicycle_motion(s, u, dt), x)).max() < 1e-8
    assert np.abs(G - fd_jacobian(lambda s: kalman.unicycle_motion(x, s, dt), u)).max() < 1e-8
    Hx, Hm = kalman.range_bearing_jacobians(x, m)
    assert np.abs(Hx - fd_jacobian(lambda s: kalman.range_bearing(s, m), x)).max() < 1e-8
    assert np.abs(Hm - fd_jacobian(lambda s: kalman.range_bearing(x, s), m)).max() < 1e-8
    z = kalman.range_bearing(x, m)
    m0, Jx, Jz = kalman.init_landmark(x, z)
    assert np.allclose(m0, m, atol=1e-12)  # the inverse observation
    assert np.abs(Jx - fd_jacobian(lambda s: kalman.init_landmark(s, z)[0], x)).max() < 1e-8
    assert np.abs(Jz - fd_jacobian(lambda s: kalman.init_landmark(x, s)[0], z)).max() < 1e-8


def test_jacobians_batch_over_landmarks():
    rng = np.random.default_rng(8)
    x, ms = np.array([0.5, -1.0, 0.4]), rng.normal(size=(6, 2)) * 4
    Hx, Hm = kalman.range_bearing_jacobians(x, ms)
    z = kalman.range_bearing(x, ms)
    assert Hx.shape == (6, 2, 3) and Hm.shape == (6, 2, 2) and z.shape == (6, 2)
    for i in range(6):
        hx, hm = kalman.range_bearing_jacobians(x, ms[i])
        assert np.allclose(Hx[i], hx) and np.allclose(Hm[i], hm)
    m_back, Jx, Jz = kalman.init_landmark(x, z)
    assert np.allclose(m_back, ms) and Jx.shape == (6, 2, 3) and Jz.shape == (6, 2, 2)


def test_wrap_angle():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi, 7.0, -7.0])
    w = kalman.wrap_angle(a)
    assert np.all((w >= -np.pi) & (w < np.pi)) and np.allclose(np.exp(1j * w), np.exp(1j * a))


# ------------------------------------------------------------------ planar SLAM
@pytest.fixture(scope="module")
def drive():
    return simulate_planar_drive(n_steps=400, n_landmarks=10, sigma_r=0.3, sigma_b=0.05,
                                 max_range=4.0, seed=0)


def _rms(poses, gt):
    return float(np.sqrt(np.mean(np.sum((poses[:, :2] - gt[:, :2]) ** 2, axis=1))))


def test_planar_slam_beats_dead_reckoning(drive):
    slam = kalman.run_planar_slam(drive.controls, drive.dt, drive.M, drive.R, drive.gt_poses[0],
                                  obs_step=drive.obs_step, obs_id=drive.obs_id,
                                  obs_z=drive.obs_z, n_landmarks=len(drive.landmarks),
                                  gate=chi2.ppf(0.99, 2))
    dead = kalman.run_planar_slam(drive.controls, drive.dt, drive.M, drive.R, drive.gt_poses[0])
    e_slam, e_dead = _rms(slam.poses, drive.gt_poses), _rms(dead.poses, drive.gt_poses)
    assert e_slam < 0.3 * e_dead and e_dead > 0.5, (e_slam, e_dead)
    assert np.all(np.isfinite(slam.landmarks[-1]))  # every landmark was seen
    err = np.linalg.norm(slam.landmarks[-1] - drive.landmarks, axis=1)
    assert err.max() < 0.5
    assert 1.6 < slam.nis.mean() < 2.4 and slam.n_gated < 0.02 * slam.n_obs
    # the landmark covariance shrinks from its first sighting to the end; P stays symmetric
    std = np.sqrt(np.trace(slam.landmark_covs, axis1=2, axis2=3))
    first = np.argmax(np.isfinite(std), axis=0)
    assert np.all(std[-1] < std[first, np.arange(len(first))])
    # dead reckoning's uncertainty grows without bound; SLAM's stays below it
    tr = np.trace(dead.pose_covs[1:, :2, :2], axis1=1, axis2=2)
    assert tr[-1] > 1000 * tr[0]
    assert np.trace(slam.pose_covs[-1, :2, :2]) < 0.1 * tr[-1]


def test_planar_slam_step_new_landmark_covariance_and_prediction_blocks():
    """A landmark added from one observation has J_x P J_xᵀ + J_z R J_zᵀ and J_x P_x·;
    a prediction touches only the pose rows and columns of the joint covariance."""
    rng = np.random.default_rng(9)
    P0 = _spd(rng, 3) * 0.01
    st = kalman.PlanarSlamState(np.array([0.0, 0.0, 0.2]), P0.copy(), np.zeros(0, int))
    R, M, u, dt = np.diag([0.04, 0.001]), np.diag([0.01, 0.002]), np.array([1.0, 0.3]), 0.1
    z = np.array([[3.0, 0.5], [2.0, -1.0]])
    x_pred = kalman.unicycle_motion(st.x, u, dt)
    F, G = kalman.unicycle_jacobians(st.x, u, dt)
    P_pred = F @ P0 @ F.T + G @ M @ G.T
    kalman.planar_slam_step(st, u, dt, M, np.array([4, 7]), z, R)
    m, Jx, Jz = kalman.init_landmark(x_pred, z)
    assert np.allclose(st.x, np.concatenate([x_pred, m.ravel()])) and list(st.ids) == [4, 7]
    for k in range(2):
        rk = slice(3 + 2 * k, 5 + 2 * k)
        assert np.allclose(st.P[rk, rk], Jx[k] @ P_pred @ Jx[k].T + Jz[k] @ R @ Jz[k].T)
        assert np.allclose(st.P[rk, :3], Jx[k] @ P_pred)
    assert np.allclose(st.P[3:5, 5:7], Jx[0] @ P_pred @ Jx[1].T)
    # a step without observations
    P_before = st.P.copy()
    kalman.planar_slam_step(st, u, dt, M, np.zeros(0, int), np.zeros((0, 2)), R)
    F, G = kalman.unicycle_jacobians(st.x[:3] * 0 + x_pred, u, dt)
    assert np.allclose(st.P[3:, 3:], P_before[3:, 3:])
    assert np.allclose(st.P[:3, 3:], F @ P_before[:3, 3:])
    assert np.allclose(st.P[:3, :3], F @ P_before[:3, :3] @ F.T + G @ M @ G.T)


def test_planar_slam_joint_update_equals_the_dense_textbook_update():
    """The stacked update of known landmarks equals x + K r, (I - K H) P with the dense H."""
    rng = np.random.default_rng(11)
    n = 3 + 2 * 3
    x = np.concatenate([[0.3, -0.2, 0.1], rng.normal(size=6) * 3])
    P = _spd(rng, n) * 0.01
    st = kalman.PlanarSlamState(x.copy(), P.copy(), np.array([0, 1, 2]))
    R, M, u, dt = np.diag([0.04, 0.001]), np.zeros((2, 2)), np.zeros(2), 0.1
    ms = x[3:].reshape(3, 2)
    z = kalman.range_bearing(x[:3], ms[[0, 2]]) + np.array([[0.05, 0.01], [-0.03, 0.02]])
    nis, gated = kalman.planar_slam_step(st, u, dt, M, np.array([0, 2]), z, R)
    H = np.zeros((4, n))
    for row, j in enumerate([0, 2]):
        Hx, Hm = kalman.range_bearing_jacobians(x[:3], ms[j])
        H[2 * row:2 * row + 2, :3] = Hx
        H[2 * row:2 * row + 2, 3 + 2 * j:5 + 2 * j] = Hm
    r = (z - kalman.range_bearing(x[:3], ms[[0, 2]])).ravel()
    S = H @ P @ H.T + np.kron(np.eye(2), R)
    K = P @ H.T @ np.linalg.inv(S)
    assert np.allclose(st.x, x + K @ r) and np.allclose(st.P, (np.eye(n) - K @ H) @ P)
    assert gated == 0 and nis.shape == (2,)


def test_run_planar_slam_refuses_bad_controls():
    with pytest.raises(InputError, match="controls of shape"):
        kalman.run_planar_slam(np.zeros((5, 3)), 0.1, np.eye(2), np.eye(2), np.zeros(3))


def test_simulators_are_seeded():
    a, b = simulate_planar_drive(n_steps=60, seed=3), simulate_planar_drive(n_steps=60, seed=3)
    assert np.array_equal(a.obs_z, b.obs_z) and np.array_equal(a.controls, b.controls)
    assert not np.array_equal(a.obs_z, simulate_planar_drive(n_steps=60, seed=4).obs_z)
    z = kalman.range_bearing(a.gt_poses[a.obs_step], a.landmarks[a.obs_id])
    res = a.obs_z - z
    res[:, 1] = kalman.wrap_angle(res[:, 1])
    assert np.all(z[:, 0] <= a.max_range) and np.abs(res).max() < 6 * max(a.sigma_r, a.sigma_b)
    t1, z1 = simulate_track(30, runs=4, seed=1)
    assert t1.shape == (30, 4, 2) and z1.shape == (30, 4, 1)
    assert np.array_equal(z1, simulate_track(30, runs=4, seed=1)[1])
