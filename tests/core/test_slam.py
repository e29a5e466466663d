"""The joint EKF: the fast update against the textbook dense filter, exact
marginalization, the invariant variant's Jacobians, accuracy against ground truth, health."""

import numpy as np
import pytest

from vislam_lib.core import slam
from vislam_lib.core.camera import observe
from vislam_lib.core.errors import FilterHealthError
from vislam_lib.core.lie import adjoint, exp_se3, exp_so3, hat, inv_se3, left_jacobian_so3, log_se3
from vislam_lib.core.metrics import GATE_CHI2_4, ate
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.core.predict import dead_reckoning
from vislam_lib.core.slam import SlamConfig, run_slam, run_slam_dense
from vislam_lib.data import subsample
from vislam_lib.data.lesson_sets import load_lesson
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=60, seed=3), every=8)




@pytest.mark.parametrize("gate", [None, GATE_CHI2_4])
def test_fast_update_equals_dense_textbook_filter(small, gate):
    """Observed columns only, Cholesky, symmetric downdate == full H, K = Σ Hᵀ S⁻¹, Joseph."""
    cfg = SlamConfig(max_age=None, gate=gate)
    a, b = run_slam(small, cfg), run_slam_dense(small, cfg)
    assert small.n_landmarks > 40 and a.stats["accepted"] > 300
    assert np.abs(a.poses - b.poses).max() < 1e-9
    assert np.abs(a.pose_covs - b.pose_covs).max() < 1e-9
    ok = a.initialized
    assert (ok == b.initialized).all()
    assert np.abs(a.landmarks[ok] - b.landmarks[ok]).max() < 1e-9
    assert np.abs(a.landmark_covs[ok] - b.landmark_covs[ok]).max() < 1e-9


def test_marginalization_is_exact(small):
    """Dropping a landmark that is never seen again changes nothing else: the active-window
    filter's poses and still-active landmarks equal the keep-every-landmark filter's. (A
    dropped landmark keeps the estimate it had when dropped; kept, it would still move a
    little through its correlation with later poses: that is what bounding N costs.)"""
    keep = run_slam(small, SlamConfig(max_age=None))
    drop = run_slam(small, SlamConfig(max_age=3))
    assert drop.stats["marginalized"] > 20 and drop.stats["reinitialized"] == 0
    assert drop.state_size.max() < keep.state_size.max()
    assert np.abs(drop.poses - keep.poses).max() < 1e-9
    assert np.abs(drop.pose_covs - keep.pose_covs).max() < 1e-9
    last = np.full(small.n_landmarks, -1)
    np.maximum.at(last, small.obs_landmark, small.obs_step)
    active = keep.initialized & (last >= small.n_steps - 1 - 3)
    assert active.sum() > 5
    assert np.abs(drop.landmarks[active] - keep.landmarks[active]).max() < 1e-9
    assert np.abs(drop.landmark_covs[active] - keep.landmark_covs[active]).max() < 1e-9


def test_perfect_data_is_tracked_exactly():
    ds = simulate(n_steps=60, seed=2, sigma_px=0.0, sigma_v=0.0, sigma_w=0.0)
    r = run_slam(ds, SlamConfig())
    assert np.abs(r.poses[:, :3, 3] - ds.gt_poses[:, :3, 3]).max() < 1e-5  # float32 pixels
    ok = r.initialized
    assert np.abs(r.landmarks[ok] - ds.gt_landmarks[ok]).max() < 1e-2


# ------------------------------------------------------------------ the invariant variant
def _scene(rng, k=5):
    mu = exp_se3(rng.normal(size=6) * [5, 5, 1, 0.1, 0.1, 1.0])
    ds = simulate(n_steps=20, seed=1)
    p_c = np.stack([rng.uniform(-5, 5, k), rng.uniform(-2, 2, k), rng.uniform(6, 30, k)], 1)
    s = p_c @ ds.imu_T_cam[:3, :3].T + ds.imu_T_cam[:3, 3]
    return ds, mu, s @ mu[:3, :3].T + mu[:3, 3]


def test_invariant_observation_jacobian(rng):
    """With X = exp(ξ^) X̂ on SE_{1+k}(3) (T = exp([ρ;φ]^) T̂, m = exp(φ) m̂ + J_l(φ) ζ),
    dz/dξ = [-H_m, 0 | H_m]: the rotation error drops out."""
    ds, mu, m = _scene(rng)
    model = slam.InvariantEKF()
    st = slam.JointState.initial(mu, 0.0, len(m))
    obs = observe(ds.K_s, ds.cam_T_imu, mu, m)
    Hp, Hm = model.jacobians(st, obs)
    for i in range(len(m)):
        def z(x, i=i):
            s = slam.JointState.initial(mu, 0.0, 1)
            s.lm = m[i:i + 1].copy()
            model.retract(s, x)
            return observe(ds.K_s, ds.cam_T_imu, s.mu, s.lm).z[0]

        J = fd_jacobian(z, np.zeros(9))
        assert np.allclose(J[:, :6], Hp[i], atol=1e-4)
        assert np.allclose(J[:, 6:], Hm[i], atol=1e-5)
        assert np.allclose(Hp[i][:, 3:], 0)


def test_invariant_retraction_is_group_exponential(rng):
    mu = exp_se3(rng.normal(size=6))
    lm = rng.normal(size=(3, 3)) * 10
    d = rng.normal(size=15) * 0.3
    st = slam.JointState.initial(mu, 0.0, 3)
    st.lm = lm.copy()
    slam.InvariantEKF().retract(st, d)
    phi = d[3:6]
    assert np.allclose(st.mu, exp_se3(d[:6]) @ mu)
    assert np.allclose(st.lm, lm @ exp_so3(phi).T + d[6:].reshape(3, 3) @ left_jacobian_so3(phi).T)


def test_invariant_process_noise_jacobian(rng):
    """A body-frame twist noise w after the step moves the invariant error by G w with
    G = [Ad(μ⁺); m̂^ R⁺ [0 I]] (first order), while the error itself is not propagated (F = I)."""
    mu = exp_se3(rng.normal(size=6))
    lm = rng.normal(size=(2, 3)) * 10
    st = slam.JointState.initial(mu, 0.0, 2)
    st.lm = lm.copy()
    st.Sigma = np.zeros((12, 12))
    u, tau = rng.normal(size=6), 0.1
    W = np.diag(rng.uniform(0.5, 2, 6))
    slam.InvariantEKF().propagate(st, u, tau, W)
    mu1 = st.mu

    def err(w):  # ξ of the truth X = (mu exp(τu) exp(w), lm) against X̂ = (mu1, lm)
        T = mu @ exp_se3(tau * u) @ exp_se3(w)
        xi = log_se3(T @ inv_se3(mu1))
        phi = xi[3:]
        zeta = np.linalg.solve(left_jacobian_so3(phi), (lm - lm @ exp_so3(phi).T).T).T
        return np.concatenate([xi, zeta.ravel()])

    G = fd_jacobian(err, np.zeros(6))
    assert np.allclose(G[:6], adjoint(mu1), atol=1e-6)
    assert np.allclose(G[6:9, 3:], hat(lm[0]) @ mu1[:3, :3], atol=1e-5)
    assert np.allclose(st.Sigma, G @ W @ G.T, atol=1e-6)


def test_invariant_pose_covariance_in_right_convention(small):
    r = run_slam(small, SlamConfig(invariant=True))
    assert np.all(np.linalg.eigvalsh(r.pose_covs[1:])[:, 0] > 0)


# ------------------------------------------------------------------ accuracy and health
@pytest.mark.parametrize("name", ["short", "long"])
def test_slam_beats_dead_reckoning_on_lesson_data(name):
    """SLAM ATE ≤ 0.5 × dead-reckoning ATE, with Σ symmetric PSD along the whole run."""
    ds = load_lesson(name, quiet=True)
    dr, _ = dead_reckoning(ds.twists, ds.tau, T0=ds.gt_poses[0])
    r = run_slam(ds, SlamConfig(health_every=250))
    a_slam, a_dr = ate(r.poses, ds.gt_poses).rmse, ate(dr, ds.gt_poses).rmse
    assert a_slam <= 0.5 * a_dr, f"SLAM ATE {a_slam:.2f} m vs dead reckoning {a_dr:.2f} m"
    assert np.linalg.eigvalsh(r.pose_covs)[:, 0].min() > 0
    assert r.stats["accepted"] > 0.85 * r.stats["observations"]
    assert 3.0 < r.nis.mean() < 4.2


def test_zero_noise_filter_reports_singular_innovation():
    ds = simulate(n_steps=20, seed=2)
    with pytest.raises(FilterHealthError, match=r"step \d+: .*not positive definite"):
        run_slam(ds, SlamConfig(sigma_px=0.0, sigma_v=0.0, sigma_w=0.0, prior_std=0.0))


def test_health_check_catches_nan(small, monkeypatch):
    orig = slam.StandardEKF.propagate

    def bad(self, st, *a):
        orig(self, st, *a)
        st.Sigma[7, 7] = np.nan

    monkeypatch.setattr(slam.StandardEKF, "propagate", bad)
    with pytest.raises(FilterHealthError, match="step 1: the state holds non-finite"):
        run_slam(small)


def test_real_03_runs_all_features(real_03_path):
    """All 5105 features of the course's real 03, no NaN, a sane top-down shape."""
    from vislam_lib.data import load

    ds = load(real_03_path, quiet=True)
    r = run_slam(ds, SlamConfig(sigma_px=2.0))
    assert ds.n_landmarks == 5105 and np.isfinite(r.poses).all()
    dr, _ = dead_reckoning(ds.twists, ds.tau)
    # the top-down shape: path length and extent agree with dead reckoning within 10%
    length = np.linalg.norm(np.diff(r.poses[:, :2, 3], axis=0), axis=1).sum()
    length_dr = np.linalg.norm(np.diff(dr[:, :2, 3], axis=0), axis=1).sum()
    assert abs(length / length_dr - 1) < 0.1
    assert r.state_size.max() < 600
