"""The robust update (core.slam.robust): its weights, the NIS laws and gates it assumes, the
fast weighted update against the dense textbook filter with the same weights, and the
goal on simulated heavy-tailed pixels (accepted NIS as the model says, >= 90 % used)."""

import numpy as np
import pytest
from scipy import stats

from vislam_lib.core.errors import InputError
from vislam_lib.core.metrics import GATE_CHI2_4
from vislam_lib.core.slam import SlamConfig, robust, run_slam, run_slam_dense
from vislam_lib.core.slam.models import error_model
from vislam_lib.core.slam.state import JointState
from vislam_lib.core.slam.update import add_landmarks, update
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=60, seed=3, sigma_px=0.5, pixel_dof=3.0), every=8)


def test_weights_follow_the_formulas():
    nis = np.array([0.0, 1.0, 4.0, 9.0, 100.0])
    assert np.allclose(robust.weights(nis, "student-t", 5.0), 9.0 / (5.0 + nis))
    assert np.allclose(robust.weights(nis, "huber", 2.0), [1, 1, 1, 2 / 3, 0.2])
    with pytest.raises(ValueError, match="unknown model"):
        robust.weights(nis, "cauchy", 1.0)
    assert robust.weight_function(SlamConfig()) is None


def test_student_t_weight_is_the_posterior_mean_of_the_precision_scale():
    """e ~ N(0, σ²I/λ), λ ~ Γ(ν/2, rate ν/2): E[λ | e] = (ν + 4)/(ν + |e|²/σ²)."""
    rng = np.random.default_rng(0)
    nu, n = 3.0, 400_000
    lam = rng.gamma(nu / 2, 2 / nu, n)
    nis = (rng.standard_normal((n, 4)) ** 2).sum(1) / lam
    bins = np.quantile(nis, np.linspace(0, 1, 11))
    which = np.digitize(nis, bins[1:-1])
    for b in range(10):
        sel = which == b
        pred = robust.weights(nis[sel], "student-t", nu).mean()
        assert abs(lam[sel].mean() - pred) < 0.03 * pred, (b, lam[sel].mean(), pred)


def test_nis_laws_match_samples_and_limits():
    rng = np.random.default_rng(1)
    nu = 4.0
    lam = rng.gamma(nu / 2, 2 / nu, 20000)
    nis = (rng.standard_normal((20000, 4)) ** 2).sum(1) / lam
    assert stats.kstest(nis, robust.nis_distribution("student-t", nu).cdf).pvalue > 0.01
    x = np.array([1.0, 3.36, 9.488])
    # Huber with a threshold far out is Gaussian; with a small one, heavier-tailed
    assert np.allclose(robust.nis_distribution("huber", 50.0).cdf(x), stats.chi2.cdf(x, 4),
                       atol=1e-4)
    assert robust.nis_distribution("huber", 1.0).sf(9.488) > 0.1
    assert robust.nis_distribution(None).mean() == 4.0
    g = robust.gate_threshold(SlamConfig(robust="student-t", robust_dof=nu))
    assert robust.nis_distribution("student-t", nu).cdf(g) == pytest.approx(0.95)
    assert robust.gate_threshold(SlamConfig()) == GATE_CHI2_4
    # the truncated mean of χ²₄ below its 95 % gate
    chi = stats.chi2(4)
    ref = chi.expect(lambda v: v, lb=0, ub=GATE_CHI2_4, conditional=True)
    assert robust.truncated_mean(chi, GATE_CHI2_4) == pytest.approx(ref, rel=1e-4)
    q, s = robust.nis_quantiles(nis[:500], chi, GATE_CHI2_4)
    assert q.max() < GATE_CHI2_4 and np.all(np.diff(s) >= 0)


@pytest.mark.parametrize("kind", ["student-t", "huber"])
def test_weighted_fast_update_equals_weighted_dense_filter(small, kind):
    """√w-scaled rows through the fast update == K = Σ Hᵀ S⁻¹ with V/w, Joseph form."""
    cfg = SlamConfig(max_age=None, sigma_px=0.5, robust=kind, robust_dof=3.0, huber_k=1.5)
    a, b = run_slam(small, cfg), run_slam_dense(small, cfg)
    plain = run_slam(small, SlamConfig(max_age=None, sigma_px=0.5))
    assert a.stats["accepted"] > 300
    assert np.abs(a.poses - b.poses).max() < 1e-9
    assert np.abs(a.pose_covs - b.pose_covs).max() < 1e-9
    ok = a.initialized
    assert np.abs(a.landmarks[ok] - b.landmarks[ok]).max() < 1e-9
    assert np.abs(a.landmark_covs[ok] - b.landmark_covs[ok]).max() < 1e-9
    assert np.abs(a.poses - plain.poses).max() > 1e-4  # the weights do change the estimate


def test_robust_update_without_weights_is_the_plain_update(small):
    model = error_model()
    states = []
    for _ in range(2):
        st = JointState.initial(small.gt_poses[0], 1e-3, small.n_landmarks)
        ids, z = small.observations_at(0)
        V = 0.25 * np.eye(4)
        add_landmarks(st, model, ids, z, small.K, small.b, small.imu_T_cam, V,
                      SlamConfig().limits, 0)
        states.append(st)
    ids, z = small.observations_at(1)
    slots = states[0].slot_of[ids]
    k = slots >= 0
    nis, rep, n_gate, n_geom, rows = update(states[0], model, slots[k], z[k], small.K_s,
                                            small.cam_T_imu, V, GATE_CHI2_4, 1)
    out = robust.robust_update(states[1], model, slots[k], z[k], small.K_s, small.cam_T_imu,
                               V, GATE_CHI2_4, None, 1)
    assert np.array_equal(nis, out.nis[out.accepted]) and np.allclose(rep, out.reprojection)
    assert n_gate == (out.tested & ~out.accepted).sum() > 0 and rows == out.rows
    assert np.array_equal(states[0].Sigma, states[1].Sigma)
    assert np.array_equal(states[0].mu, states[1].mu)


def test_config_refuses_bad_robust_settings():
    with pytest.raises(InputError, match="SlamConfig.robust must be"):
        SlamConfig(robust="t")
    with pytest.raises(InputError, match="robust_dof"):
        SlamConfig(robust="student-t", robust_dof=0.0)
    with pytest.raises(InputError, match="huber_k"):
        SlamConfig(huber_k=-1.0)


def test_student_t_update_fits_heavy_tailed_pixels():
    """Student-t pixels (ν = 4): the Gaussian filter told the scale gates 15 %; the
    Student-t update uses >= 90 % and its accepted NIS has the mean its law predicts
    (within 10 %), with a lower ATE."""
    ds = simulate(n_steps=300, seed=5, sigma_px=0.5, pixel_dof=4.0)
    gauss = run_slam(ds, SlamConfig(sigma_px=0.5))
    cfg = SlamConfig(sigma_px=0.5, robust="student-t", robust_dof=4.0)
    rob = run_slam(ds, cfg)

    def used(r):
        return r.stats["accepted"] / (r.stats["accepted"] + r.stats["rejected_gate"])

    law = robust.nis_distribution("student-t", 4.0)
    expected = robust.truncated_mean(law, robust.gate_threshold(cfg))
    assert used(gauss) < 0.9 <= used(rob), (used(gauss), used(rob))
    assert abs(rob.nis.mean() / expected - 1) < 0.10, (rob.nis.mean(), expected)
    # the Gaussian law is far from what the Gaussian filter's accepted NIS shows
    g_mean = robust.truncated_mean(robust.nis_distribution(None), GATE_CHI2_4)
    assert abs(gauss.nis.mean() / g_mean - 1) < 0.10  # ... in the mean, the gate hides it
    from vislam_lib.core.metrics import ate

    assert ate(rob.poses, ds.gt_poses).rmse < ate(gauss.poses, ds.gt_poses).rmse


def test_fit_student_t_recovers_the_scale_and_dof_below_a_gate():
    rng = np.random.default_rng(4)
    for nu, s in [(3.0, 1.0), (6.0, 0.5)]:
        lam = rng.gamma(nu / 2, 2 / nu, 40000)
        nis = (rng.standard_normal((40000, 4)) ** 2).sum(1) / lam * s**2
        s_hat, nu_hat = robust.fit_student_t(nis[nis <= GATE_CHI2_4], GATE_CHI2_4)
        assert abs(s_hat / s - 1) < 0.03 and abs(nu_hat / nu - 1) < 0.15, (s_hat, nu_hat)
    with pytest.raises(ValueError, match="at least 10"):
        robust.fit_student_t(np.ones(3), GATE_CHI2_4)
