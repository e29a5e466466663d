"""The gyro-bias state: its Jacobian by finite differences, and recovery of an
injected bias within the filter's reported uncertainty."""

import numpy as np

from vislam_lib.core import slam
from vislam_lib.core.lie import exp_se3, inv_se3, log_se3
from vislam_lib.core.metrics import ate
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.core.predict import gyro_bias_transition
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data.sim import Faults, simulate


def test_bias_jacobian_first_order(rng):
    """T⁺ = T exp(τ(u - [0; b])^) with T = μ exp(δ^), b = b̂ + δb: the error after the step is
    ``[F, F_pb] [δ; δb]`` with F = Ad(exp(-τ û^)) and F_pb = -τ J_r(τ û)[:, ω]."""
    mu = exp_se3(rng.normal(size=6))
    u, tau = rng.normal(size=6) * [10, 1, 1, 0.3, 0.3, 1], 0.1
    b = rng.normal(size=3) * 0.05
    model = slam.GyroBiasEKF(bias_std=0.0)
    st = slam.JointState.initial(mu, 0.0, 0, bias_std=0.0)
    st.bias = b.copy()
    st.Sigma = np.zeros((9, 9))
    W = np.zeros((6, 6))
    model.propagate(st, u, tau, W, Qb=0.0)
    mu1 = st.mu

    def err(x):  # x = [δ (6), δb (3)]
        T = mu @ exp_se3(x[:6]) @ exp_se3(tau * (u - np.r_[0, 0, 0, b + x[6:]]))
        return log_se3(inv_se3(mu1) @ T)

    J = fd_jacobian(err, np.zeros(9))
    # the filter's transition is the library's one Jacobian
    assert np.allclose(J, gyro_bias_transition(u - np.r_[0, 0, 0, b], tau)[:6], atol=1e-6)
    # propagate a covariance through the filter and compare with J Σ Jᵀ
    A = rng.normal(size=(9, 9))
    Sig = A @ A.T
    st2 = slam.JointState.initial(mu, 0.0, 0, bias_std=0.0)
    st2.bias, st2.Sigma = b.copy(), Sig.copy()
    model.propagate(st2, u, tau, W, Qb=0.0)
    full = np.eye(9)
    full[:6] = J
    assert np.allclose(st2.Sigma, full @ Sig @ full.T, rtol=1e-5, atol=1e-6)


def test_injected_bias_is_recovered_within_its_uncertainty():
    b = np.array([-0.01, -0.01, 0.002])
    ds = simulate(n_steps=600, seed=4, sigma_v=0.1, sigma_w=0.01, faults=Faults(gyro_bias=b))
    plain = run_slam(ds, SlamConfig(prior_std=0.0))
    r = run_slam(ds, SlamConfig(prior_std=0.0, gyro_bias=True))
    est, sd = r.gyro_bias[-1], r.gyro_bias_std[-1]
    assert np.all(np.abs(est - b) < 3 * sd), f"{est} ± {sd} vs {b}"
    assert np.all(sd < 2e-3)
    assert ate(r.poses, ds.gt_poses).rmse < ate(plain.poses, ds.gt_poses).rmse
    assert r.stats["accepted"] > plain.stats["accepted"]


def test_no_bias_means_zero_estimate():
    ds = simulate(n_steps=300, seed=5, sigma_v=0.1, sigma_w=0.01)
    r = run_slam(ds, SlamConfig(prior_std=0.0, gyro_bias=True))
    assert np.all(np.abs(r.gyro_bias[-1]) < 3 * r.gyro_bias_std[-1])
