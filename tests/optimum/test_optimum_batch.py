"""The batch optimum: its factors are our model (convention, whitening, compression), it
solves the same least-squares problem as scipy, and it beats the filter on a drive."""

import dataclasses

import gtsam
import numpy as np
import pytest
from scipy.optimize import least_squares

from vislam_lib.core.camera import observe
from vislam_lib.core.errors import FilterHealthError, InputError
from vislam_lib.core.lie import exp_se3, inv_se3, log_se3
from vislam_lib.core.metrics import ate, nees
from vislam_lib.core.slam import SlamConfig, compress_stereo, run_slam, step_noises
from vislam_lib.data.dataset import subsample
from vislam_lib.data.sim import simulate
from vislam_lib.optimum import PERM, DriveGraph, batch_optimum, build_batch_graph, to_gtsam_cov
from vislam_lib.optimum.graph import L, X


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=120, seed=1)


def _random_pose(rng, scale=1.0):
    return exp_se3(scale * rng.standard_normal(6))


def test_between_factor_error_is_our_right_perturbation(drive, rng):
    """X_{t+1} = X_t exp(τu^) exp(δ^): GTSAM's error is δ in its (ω, v) order, and the
    whitened cost is ½ δᵀ W⁻¹ δ with the filter's W."""
    builder = DriveGraph(drive, SlamConfig())
    t = 7
    f = builder.between(t)
    Xt = _random_pose(rng)
    delta = 1e-2 * rng.standard_normal(6)
    step = exp_se3(drive.tau[t] * drive.twists[t])
    Xn = Xt @ step @ exp_se3(delta)
    v = gtsam.Values()
    v.insert(X(t), gtsam.Pose3(Xt))
    v.insert(X(t + 1), gtsam.Pose3(Xn))
    np.testing.assert_allclose(f.unwhitenedError(v), delta[PERM], atol=1e-12)
    W = step_noises(drive, SlamConfig(), drive.tau)[t]
    np.testing.assert_allclose(f.error(v), 0.5 * delta @ np.linalg.solve(W, delta), rtol=1e-9)
    np.testing.assert_allclose(to_gtsam_cov(W)[:3, :3], W[3:, 3:])


def test_stereo_factor_is_the_filters_compressed_residual(drive):
    """GTSAM's stereo error is predicted minus measured on (uL, uR, v), and its whitened
    cost equals the filter's 4 -> 3 compressed residual over the compressed noise."""
    cfg = SlamConfig(sigma_px=1.5)
    builder = DriveGraph(drive, cfg)
    ids, z = drive.observations_at(10)
    T, m = drive.gt_poses[10], drive.gt_landmarks[ids[:5]] + 0.3
    obs = observe(drive.K_s, drive.cam_T_imu, T, m)
    r = z[:5] - obs.z
    V = cfg.sigma_px**2 * np.eye(4)
    _, _, rc, Vd = compress_stereo(obs.H_pose, obs.H_map, r, V)
    for k in range(5):
        f = builder.stereo(10, int(ids[k]), z[k])
        v = gtsam.Values()
        v.insert(X(10), gtsam.Pose3(T))
        v.insert(L(int(ids[k])), gtsam.Point3(m[k]))
        np.testing.assert_allclose(f.unwhitenedError(v), -rc[k], atol=1e-8)
        np.testing.assert_allclose(f.error(v), 0.5 * np.sum(rc[k] ** 2 / Vd), rtol=1e-9)


def _scipy_problem(ds, cfg):
    """The batch problem with our own lie/camera functions: poses X_t = X̂_t exp(ξ_t^)
    around GTSAM's initial values, landmarks additive; residuals whitened by the same
    noise (prior, between with W_t, stereo compressed 4 -> 3)."""
    graph, values, builder = build_batch_graph(ds, cfg)
    T, known = ds.n_steps, np.flatnonzero(builder.known)
    X0 = np.stack([values.atPose3(X(t)).matrix() for t in range(T)])
    m0 = np.stack([values.atPoint3(L(int(j))) for j in known])
    slot = {int(j): k for k, j in enumerate(known)}
    W = step_noises(ds, cfg, ds.tau)
    Lw = [np.linalg.cholesky(np.linalg.inv(Wt)) for Wt in W]  # Lw Lwᵀ = W⁻¹
    steps = exp_se3(ds.tau[:, None] * ds.twists[:-1])
    V = cfg.sigma_px**2 * np.eye(4)
    rows = [k for k in range(ds.n_observations) if builder.known[ds.obs_landmark[k]]
            and ds.obs_step[k] >= builder.first_seen[ds.obs_landmark[k]]]
    T0 = ds.gt_poses[0]

    def unpack(x):
        P = X0 @ exp_se3(x[:6 * T].reshape(T, 6))
        return P, m0 + x[6 * T:].reshape(-1, 3)

    def residuals(x):
        P, m = unpack(x)
        res = [log_se3(inv_se3(T0) @ P[0]) / cfg.prior_std]
        for t in range(T - 1):
            e = log_se3(inv_se3(steps[t]) @ inv_se3(P[t]) @ P[t + 1])
            res.append(Lw[t].T @ e)
        for k in rows:
            t, j = ds.obs_step[k], ds.obs_landmark[k]
            o = observe(ds.K_s, ds.cam_T_imu, P[t], m[slot[int(j)]][None])
            _, _, rc, Vd = compress_stereo(o.H_pose, o.H_map, ds.obs_z[k][None] - o.z, V)
            res.append(rc[0] / np.sqrt(Vd))
        return np.concatenate(res)

    return residuals, unpack, 6 * T + 3 * len(known), known, len(rows)


def test_batch_equals_scipy_least_squares_on_a_tiny_problem():
    ds = subsample(simulate(n_steps=5, seed=4), first=5, most_observed=6)
    cfg = SlamConfig()
    res = batch_optimum(ds, cfg, init="dead-reckoning", covariances=False, max_iterations=200,
                        relative_tol=1e-14, absolute_tol=1e-14)
    residuals, unpack, n, known, n_obs = _scipy_problem(ds, cfg)
    assert res.stats["accepted"] == n_obs and len(known) == 6
    sol = least_squares(residuals, np.zeros(n), method="lm", jac="3-point", xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    P, m = unpack(sol.x)
    assert np.linalg.norm(sol.x) > 1e-3  # the solution moved away from the start
    np.testing.assert_allclose(res.poses, P, atol=1e-6)
    np.testing.assert_allclose(res.landmarks[known], m, atol=1e-6)
    np.testing.assert_allclose(res.stats["final_error"], 0.5 * np.sum(sol.fun**2), rtol=1e-6)


def test_batch_beats_the_filter_and_knows_its_error(drive):
    cfg = SlamConfig(sigma_px=drive.meta["sigma_px"])
    res = batch_optimum(drive, cfg)
    ekf = run_slam(drive, cfg)
    a_batch, a_ekf = ate(res.poses, drive.gt_poses).rmse, ate(ekf.poses, drive.gt_poses).rmse
    assert a_batch < 0.5 * a_ekf, (a_batch, a_ekf)  # measured: 0.117 m against 0.386 m
    assert 0.8 < res.stats["cost_ratio"] < 1.2  # residuals as large as the noise says
    assert res.stats["behind_camera"] == 0 and res.stats["covariance_note"] is None
    mean_nees = np.mean(nees(res.poses[1:], res.pose_covs[1:], drive.gt_poses[1:]))
    assert 2 < mean_nees < 15, mean_nees  # one run, correlated in time: a loose band
    assert res.initialized.sum() == res.stats["initialized"] > 0
    assert np.median(res.reprojection) < 2 * cfg.sigma_px


def test_dead_reckoning_start_and_bad_input(drive):
    with pytest.raises(InputError, match="init must be one of msckf, smoother, dead-reckoning"):
        batch_optimum(drive, init="ekf")
    short = subsample(drive, first=20)
    zero = dataclasses.replace(SlamConfig(), sigma_v=0.0, sigma_w=0.0)
    with pytest.raises(FilterHealthError, match="step 0 -> 1: the noise covariance is not"):
        batch_optimum(short, zero, init="dead-reckoning")


def test_a_failed_smoother_start_tries_a_longer_lag_then_dead_reckoning(monkeypatch):
    import vislam_lib.optimum.batch as batch_module

    real = batch_module.fixed_lag_smoother

    def broken_below(limit):
        def smoother(ds, config, lag, **kw):
            if lag < limit:
                raise FilterHealthError("smoother, step 3: Indeterminate linear system")
            return real(ds, config, lag=lag, **kw)
        return smoother

    ds = simulate(n_steps=30, seed=6)
    monkeypatch.setattr(batch_module, "fixed_lag_smoother", broken_below(2.0))
    res = batch_optimum(ds, covariances=False, init="smoother")
    assert res.stats["init"] == ("smoother (2 s); failed: lag 1 s: smoother, step 3: "
                                 "Indeterminate linear system")
    monkeypatch.setattr(batch_module, "fixed_lag_smoother", broken_below(10.0))
    res = batch_optimum(ds, covariances=False, init="smoother")
    assert res.stats["init"].startswith("dead-reckoning (the smoother failed: lag 1 s: ")
    assert res.stats["init"].count("Indeterminate") == 3
    assert 0.5 < res.stats["cost_ratio"] < 2


def test_msckf_and_smoother_starts_reach_the_same_optimum():
    """LM from the MSCKF's poses and triangulations (the default) and from the fixed-lag
    smoother end at the same cost and poses on a short drive."""
    ds = simulate(n_steps=80, seed=2)
    a = batch_optimum(ds, covariances=False)
    b = batch_optimum(ds, covariances=False, init="smoother")
    assert a.stats["init"] == "msckf"
    assert abs(a.stats["final_error"] - b.stats["final_error"]) < 1e-6 * b.stats["final_error"]
    assert np.abs(a.poses[:, :3, 3] - b.poses[:, :3, 3]).max() < 1e-4
