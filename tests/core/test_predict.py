"""EKF prediction: against scipy's expm, the dense joint form, and Monte Carlo consistency."""

import numpy as np
import pytest
import scipy.linalg
from scipy.stats import chi2

from vislam_lib.core.errors import InputError
from vislam_lib.core.lie import adjoint, curly_hat, exp_se3, hat, inv_se3, log_se3
from vislam_lib.core.predict import dead_reckoning, motion_noise, predict_joint, predict_pose


def drive(rng, T=200):
    v = np.c_[10 + rng.normal(0, 0.5, T), rng.normal(0, 0.2, T), rng.normal(0, 0.05, T)]
    w = np.c_[rng.normal(0, 0.01, T), rng.normal(0, 0.01, T), rng.normal(0, 0.2, T)]
    tau = 0.1 + rng.uniform(-0.002, 0.002, T - 1)
    return np.c_[v, w], tau


def test_dead_reckoning_equals_expm_integration(rng):
    """The report's course code integrates with expm of τ u^: the closed form must agree."""
    u, tau = drive(rng)
    poses, _ = dead_reckoning(u, tau)
    T = np.eye(4)
    for t in range(len(tau)):
        T = T @ scipy.linalg.expm(tau[t] * hat(u[t]))
    assert np.allclose(poses[-1], T, atol=1e-8)


def test_covariance_uses_expm_of_curly_hat(rng):
    u, tau = drive(rng, 30)
    W = motion_noise(0.1, 0.01, 0.1)
    _, covs = dead_reckoning(u, tau, W=W)
    S = np.zeros((6, 6))
    for t in range(len(tau)):
        F = scipy.linalg.expm(-tau[t] * curly_hat(u[t]))
        S = F @ S @ F.T + W
    assert np.allclose(covs[-1], S, rtol=1e-10, atol=1e-14)


def test_joint_propagation_equals_dense_form(rng):
    """Σ_pp ← F Σ_pp Fᵀ + W, Σ_pm ← F Σ_pm equals F_full Σ F_fullᵀ + W_full."""
    N = 6 + 3 * 7
    A = rng.normal(size=(N, N))
    Sigma = A @ A.T
    u, tau, W = rng.normal(size=6), 0.1, motion_noise(0.2, 0.02, 0.1)
    mu = exp_se3(rng.normal(size=6))
    F_full = np.eye(N)
    F_full[:6, :6] = adjoint(exp_se3(-tau * u))
    W_full = np.zeros((N, N))
    W_full[:6, :6] = W
    dense = F_full @ Sigma @ F_full.T + W_full
    S = Sigma.copy()
    mu2 = predict_joint(mu, S, u, tau, W)
    assert np.allclose(S, dense, atol=1e-12)
    assert np.allclose(mu2, mu @ exp_se3(tau * u))
    mu1, S1 = predict_pose(mu, Sigma[:6, :6], u, tau, W)
    assert np.allclose(S1, dense[:6, :6]) and np.allclose(mu1, mu2)


def test_motion_noise_follows_from_sensor():
    W = motion_noise(0.1, 0.01, 0.1)
    assert np.allclose(np.diag(W), [1e-4] * 3 + [1e-6] * 3)
    assert motion_noise(0.1, 0.01, np.full(4, 0.1)).shape == (4, 6, 6)


def test_matched_noise_is_consistent_monte_carlo(rng):
    """Velocities with white noise of std σ_v, σ_ω: the NEES of dead reckoning with the W
    that follows from σ averages 6 over the runs, inside the χ² band."""
    T, R = 100, 40
    u, tau = drive(rng, T)
    sv, sw = 0.2, 0.02
    W = motion_noise(sv, sw, tau)
    gt, covs = dead_reckoning(u, tau, W=W)
    nees = np.zeros((R, T))
    for r in range(R):
        noisy = u + rng.normal(size=u.shape) * np.r_[[sv] * 3, [sw] * 3]
        est, _ = dead_reckoning(noisy, tau)
        e = log_se3(inv_se3(est) @ gt)  # T_true = μ exp(e^)
        nees[r, 1:] = np.einsum("ti,ti->t", e[1:],
                                np.linalg.solve(covs[1:], e[1:, :, None])[..., 0])
    anees = nees[:, 1:].mean(axis=0)  # per step, over runs
    lo, hi = chi2.ppf([0.025, 0.975], 6 * R) / R
    inside = np.mean((anees > lo) & (anees < hi))
    assert inside > 0.85, f"only {inside:.0%} of steps inside the band [{lo:.2f}, {hi:.2f}]"
    assert 5.4 < anees.mean() < 6.6


@pytest.mark.parametrize("bad_tau, match", [(0.0, "positive"), (-0.1, "positive")])
def test_bad_time_steps(rng, bad_tau, match):
    u, tau = drive(rng, 10)
    tau[3] = bad_tau
    with pytest.raises(InputError, match=match):
        dead_reckoning(u, tau)
    with pytest.raises(InputError):
        predict_pose(np.eye(4), np.eye(6), u[0], bad_tau, np.eye(6))


def test_non_finite_velocities(rng):
    u, tau = drive(rng, 10)
    u[4, 2] = np.nan
    with pytest.raises(InputError, match="finite.*step 4"):
        dead_reckoning(u, tau)
    with pytest.raises(InputError, match="finite"):
        predict_pose(np.eye(4), np.eye(6), u[4], 0.1, np.eye(6))


def test_wrong_shapes(rng):
    with pytest.raises(InputError, match=r"\(T, 6\)"):
        dead_reckoning(np.zeros((10, 5)), np.full(9, 0.1))
    with pytest.raises(InputError, match="step lengths"):
        dead_reckoning(np.zeros((10, 6)), np.full(8, 0.1))
