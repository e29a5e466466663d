"""The motion-model diagnosis of the real data: recovery of injected faults, the filter Jacobians of
a gyro-bias state, and the key findings on the course's real 03 (skipped without the file)."""

from dataclasses import replace

import numpy as np
import pytest

from vislam_lib.core.errors import InputError
from vislam_lib.core.lie import adjoint, exp_se3, exp_so3, hat, log_se3
from vislam_lib.core.metrics import altitude_ranges
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.core.predict import gyro_bias_jacobian, gyro_bias_transition
from vislam_lib.data import load, sim
from vislam_lib.experiments import diagnose as dg
from vislam_lib.experiments.diagnose.motion import (
    _labels,
    _model_from_vector,
    _u_dot,
    _vector_from_model,
    corrected_twists_jacobian,
)
from vislam_lib.experiments.diagnose.odometry import (
    _inverse_depth_points,
    _residuals,
    _TwoViewProblem,
)

ALL = ("gyro_bias", "omega_rotation", "velocity_scale", "time_offset", "extrinsic_rotation")
FAULTS = sim.Faults(gyro_bias=(-0.01, -0.01, 0.002), omega_rotation=(0.05, -0.04, 0.0),
                    velocity_scale=1.03)
#: noise like the real 03's (its stereo residuals ~0.35 px, gyro ~0.014 rad/s per step)
NOISE = {"sigma_px": 0.5, "sigma_v": 0.3, "sigma_w": 0.015}


def _truth_vector(faults: sim.Faults, free, time_offset=0.0):
    """The value of every fitted component when ``faults`` were injected."""
    m = dg.MotionModel(gyro_bias=faults.gyro_bias, omega_rotation=faults.omega_rotation,
                       velocity_scale=faults.velocity_scale, time_offset=time_offset)
    return _vector_from_model(m, free)


def _sigma(fit):
    """The larger of the Jacobian and the bootstrap 1σ (both are estimates)."""
    sb = np.where(np.isfinite(fit.sigma_boot), fit.sigma_boot, 0.0) if fit.sigma_boot.size \
        else np.zeros_like(fit.sigma)
    return np.maximum(fit.sigma, sb)


@pytest.fixture(scope="module")
def faulty():
    ds = sim.simulate(n_steps=500, seed=4, faults=FAULTS, **NOISE)
    pairs = dg.frame_pairs(ds)
    return ds, pairs, dg.visual_odometry(ds, pairs)


# ---------------------------------------------------------------- conventions
def test_corrected_twists_invert_the_simulated_faults():
    """Without noise, the true model applied to the faulty velocities gives the true twists."""
    ds = sim.simulate(n_steps=60, seed=1, sigma_v=0.0, sigma_w=0.0, faults=FAULTS)  # exact
    truth = log_se3(np.linalg.inv(ds.gt_poses[:-1]) @ ds.gt_poses[1:]) / ds.tau[:, None]
    model = dg.MotionModel(gyro_bias=FAULTS.gyro_bias, omega_rotation=FAULTS.omega_rotation,
                           velocity_scale=FAULTS.velocity_scale)
    np.testing.assert_allclose(dg.corrected_twists(ds, model), truth, atol=1e-9)
    # the report's model is off by about the injected faults
    err = dg.corrected_twists(ds) - truth
    assert np.abs(np.median(err[:, 3:5], axis=0) - [-0.01, -0.01]).max() < 3e-3


@pytest.mark.parametrize("time_offset", [0.0, 0.03])
@pytest.mark.parametrize("free", [ALL, ("extrinsic_rotation", "time_offset", "gyro_bias")])
def test_corrected_twists_jacobian_by_finite_differences(time_offset, free):
    """The analytic du/dθ equals central differences of corrected_twists, column by column in
    the order of the labels, every parameter nonzero (also the components not fitted), at
    shifts clamped at either end or not."""
    ds = sim.simulate(n_steps=60, seed=3, **NOISE)
    u_dot = _u_dot(ds)
    for shift in (-2, 0, 1):
        model = dg.MotionModel(gyro_bias=(0.01, -0.02, 0.005), omega_rotation=(0.05, -0.04, 0.03),
                               velocity_scale=1.04, time_offset=time_offset,
                               extrinsic_rotation=(0.02, 0.03, -0.01), sample_shift=shift)
        theta = _vector_from_model(model, free)
        J = corrected_twists_jacobian(ds, model, free, u_dot if shift else None)
        assert J.shape == (ds.n_steps - 1, 6, len(_labels(free)))
        fd = fd_jacobian(lambda th, m=model: dg.corrected_twists(
            ds, _model_from_vector(th, free, m), u_dot), theta)
        np.testing.assert_allclose(J.reshape(-1, len(theta)), fd, rtol=0, atol=1e-7)


def test_relative_poses_dead_reckon_and_still_steps():
    ds = sim.simulate(n_steps=30, seed=2, **NOISE)
    D = dg.relative_poses(ds)
    np.testing.assert_allclose(D, exp_se3(ds.tau[:, None] * ds.twists[:-1]), atol=1e-12)
    still = np.zeros(ds.n_steps - 1, bool)
    still[5] = True
    np.testing.assert_allclose(dg.relative_poses(ds, still=still)[5], np.eye(4), atol=1e-15)
    P = dg.dead_reckon(ds)
    np.testing.assert_allclose(P[10], np.linalg.multi_dot(D[:10]), atol=1e-9)
    assert altitude_ranges(P)[0] == pytest.approx(np.ptp(P[:, 2, 3]))
    # a shift of one sample uses u_{k+1}; the last step keeps the last sample
    u1 = dg.corrected_twists(ds, dg.MotionModel(sample_shift=1))
    np.testing.assert_allclose(u1, ds.twists[np.r_[1:ds.n_steps]], atol=0)


def test_pairs_over_several_steps(faulty):
    """frame_pairs(gap=3) relates steps k and k+3; the visual poses match the ground truth."""
    ds, _, _ = faulty
    D = dg.relative_poses(ds)
    C = dg.compose_steps(D, 3)
    np.testing.assert_allclose(C[7], D[7] @ D[8] @ D[9], atol=1e-12)
    np.testing.assert_array_equal(C[-2:], np.broadcast_to(np.eye(4), (2, 4, 4)))
    p3 = dg.frame_pairs(ds, gap=3)
    vo3 = dg.visual_odometry(ds, p3)
    gt = np.linalg.inv(ds.gt_poses[:-1]) @ ds.gt_poses[1:]
    tr, rot = dg.span_errors(vo3, gt, 3)
    assert np.nanmedian(tr) < 0.1 and np.nanmedian(rot) < 2e-3
    tr_r, _ = dg.span_errors(vo3, D, 3)
    assert np.nanmedian(tr_r) > np.nanmedian(tr)
    with pytest.raises(InputError, match="gap"):
        dg.frame_pairs(ds, gap=0)


def test_unknown_parameter_is_refused(faulty):
    ds, _, vo = faulty
    with pytest.raises(InputError, match="unknown model parameter"):
        dg.fit_motion_model(ds, vo, ("gyro_bais",))


# ---------------------------------------------------------------- recovery on simulated data
def test_visual_odometry_matches_ground_truth(faulty):
    ds, pairs, vo = faulty
    truth = log_se3(np.linalg.inv(ds.gt_poses[:-1]) @ ds.gt_poses[1:]) / ds.tau[:, None]
    err = vo.twist[vo.valid] - truth[vo.valid]
    assert vo.valid.mean() > 0.98 and not vo.repeated.any()
    # unbiased (the two-view adjustment has no disparity-noise bias) and precise
    assert np.abs(np.mean(err[:, 3:], axis=0)).max() < 1e-3  # rad/s
    slope = np.sum(vo.twist[vo.valid, 0] * truth[vo.valid, 0]) / np.sum(truth[vo.valid, 0] ** 2)
    assert abs(slope - 1) < 3e-3
    assert np.median(np.abs(err[:, 5])) < 0.01
    # stereo alone reprojects far better than the faulty velocities
    e_vo = np.median(dg.reprojection_errors(pairs, ds, vo.D))
    e_report = np.median(dg.reprojection_errors(pairs, ds, dg.relative_poses(ds)))
    assert e_vo < 0.7 * e_report


def test_two_view_jacobians_match_finite_differences(faulty):
    """The adjustment's Jacobians of the second view's pixels, in the point's inverse depth
    (a, b, ρ) and in the right perturbation δ of the relative pose (``D exp(δ^)``)."""
    ds, pairs, vo = faulty
    prob = _TwoViewProblem.of(ds, pairs, 1.0, 3.0)
    rng = np.random.default_rng(0)
    p = _inverse_depth_points(ds, pairs.z0)
    res = _residuals(prob, vo.D, p, 0.0)
    for k in rng.choice(len(p), 5, replace=False):
        t = pairs.step[k]

        def r1_of_point(x, k=k):
            q = p.copy()
            q[k] = x
            return _residuals(prob, vo.D, q, 0.0).r1[k]

        def r1_of_pose(xi, k=k, t=t):
            D = vo.D.copy()
            D[t] = D[t] @ exp_se3(xi)
            return _residuals(prob, D, p, 0.0).r1[k]
        # r1 = z1 - h: its Jacobians are those of h with the sign turned
        np.testing.assert_allclose(-fd_jacobian(r1_of_point, p[k]), res.J1p[k],
                                   rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(-fd_jacobian(r1_of_pose, np.zeros(6)), res.J1d[k],
                                   rtol=1e-5, atol=1e-4)


def test_fit_recovers_injected_faults(faulty):
    """Bias, frame rotation and scale injected: each recovered within 3σ; the time offset and
    extrinsic rotation, not injected, come out within 3σ of zero."""
    ds, _, vo = faulty
    fit = dg.fit_motion_model(ds, vo, ALL, bootstrap=20, rng=0)
    truth = _truth_vector(FAULTS, ALL)
    z = (fit.theta - truth) / _sigma(fit)
    assert np.all(np.abs(z) < 3), dict(zip(fit.labels, np.round(z, 2), strict=True))
    # the injected x/y bias and the scale are clearly detected
    for lab in ("gyro_bias[0]", "gyro_bias[1]"):
        v, s = fit.value(lab)
        assert abs(v) > 3 * s
    v, s = fit.value("velocity_scale")
    assert abs(v - 1) > 10 * s
    # the corrected model moves the dead reckoning much closer to the truth
    gt_alt = altitude_ranges(ds.gt_poses)[0]
    assert abs(altitude_ranges(dg.dead_reckon(ds, fit.model))[0] - gt_alt) < \
        0.3 * abs(altitude_ranges(dg.dead_reckon(ds))[0] - gt_alt)


def test_fit_reports_zero_without_faults():
    ds = sim.simulate(n_steps=300, seed=14, **NOISE)
    vo = dg.visual_odometry(ds)
    fit = dg.fit_motion_model(ds, vo, ALL, bootstrap=15, rng=1)
    null = _truth_vector(sim.Faults(), ALL)
    z = (fit.theta - null) / _sigma(fit)
    assert np.all(np.abs(z) < 3), dict(zip(fit.labels, np.round(z, 2), strict=True))


def test_time_offset_sign_and_size():
    """``Faults(time_offset=a)`` samples the velocities at t + a: the fit gives δt = -a."""
    a = 0.05
    ds = sim.simulate(n_steps=400, seed=8, sigma_v=0.05, sigma_w=0.005,
                      faults=sim.Faults(time_offset=a, gyro_bias=(0.0, 0.0, 0.01)))
    fit = dg.fit_motion_model(ds, dg.visual_odometry(ds), ("gyro_bias", "time_offset"),
                              bootstrap=15, rng=0)
    dt, s = fit.value("time_offset")
    assert abs(dt + a) < 3 * max(s, fit.sigma[-1]) and dt < -3 * s
    bz, sbz = fit.value("gyro_bias[2]")
    assert abs(bz - 0.01) < 3 * sbz


def test_disparity_offset_is_recovered(faulty):
    ds, _, _ = faulty
    shifted = dg.with_disparity_offset(ds, -0.5)  # measured disparities 0.5 px too small
    vo = dg.visual_odometry(shifted, estimate_disparity_offset=True)
    assert abs(vo.disparity_offset - 0.5) < max(3 * vo.disparity_offset_sigma, 0.03)
    vo0 = dg.visual_odometry(ds, estimate_disparity_offset=True)
    assert abs(vo0.disparity_offset) < max(3 * vo0.disparity_offset_sigma, 0.03)


def test_repeated_frames_are_found_and_left_out(faulty):
    ds, _, vo = faulty
    z = ds.obs_z.copy()
    steps = [40, 41, 200]
    for k in steps:  # every landmark seen at k and k+1 keeps its pixels of step k
        a0, b0 = ds.step_starts[k], ds.step_starts[k + 1]
        a1, b1 = ds.step_starts[k + 1], ds.step_starts[k + 2]
        prev = dict(zip(ds.obs_landmark[a0:b0], z[a0:b0], strict=True))
        for i in range(a1, b1):
            if ds.obs_landmark[i] in prev:
                z[i] = prev[ds.obs_landmark[i]]
    rep_ds = replace(ds, obs_z=z)
    pairs = dg.frame_pairs(rep_ds)
    assert sorted(np.flatnonzero(pairs.repeated())) == steps
    vo_r = dg.visual_odometry(rep_ds, pairs)
    assert np.all(np.abs(vo_r.twist[steps, 0]) < 0.05)  # the camera "stood still"
    fit = dg.fit_motion_model(rep_ds, vo_r, ("gyro_bias",))
    assert not fit.used[steps].any()
    ref = dg.fit_motion_model(ds, vo, ("gyro_bias",))
    np.testing.assert_allclose(fit.theta, ref.theta, atol=1e-3)


def test_reprojection_fit_recovers_the_bias():
    ds = sim.simulate(n_steps=300, seed=5, faults=sim.Faults(gyro_bias=(-0.01, -0.01, 0.005)),
                      **NOISE)
    fit = dg.fit_reprojection(ds, dg.frame_pairs(ds), ("gyro_bias",))
    np.testing.assert_allclose(fit.theta, [-0.01, -0.01, 0.005], atol=2.5e-3)
    e0 = np.median(dg.reprojection_errors(dg.frame_pairs(ds), ds, dg.relative_poses(ds)))
    e1 = np.median(dg.reprojection_errors(dg.frame_pairs(ds), ds,
                                          dg.relative_poses(ds, fit.model)))
    assert e1 < e0


def test_level_drift_check_needs_no_camera():
    ds = sim.simulate(n_steps=400, seed=7, faults=sim.Faults(gyro_bias=(-0.01, 0.008, 0.0)),
                      **NOISE)
    lev = dg.fit_level_drift(ds)
    np.testing.assert_allclose(lev["gyro_bias_xy"], [-0.01, 0.008], atol=2e-3)


# ---------------------------------------------------------------- gyro-bias filter Jacobians
@pytest.mark.parametrize("with_rotation", [False, True])
def test_bias_step_jacobian_by_finite_differences(rng, with_rotation):
    """T = μ exp(ξ^), b = b̂ + δb: the exact prediction T exp(τ u(b)^) equals
    μ⁺ exp((F ξ + G δb)^) up to second order, F = exp(-τ û⋏), G = bias_step_jacobian."""
    tau = 0.1
    w_meas = np.array([0.05, -0.03, 0.4])
    v = np.array([12.0, 0.3, -0.1])
    b_hat = np.array([-0.01, -0.011, -0.009])
    r = np.array([0.02, 0.04, -0.01]) if with_rotation else None
    Rt = np.eye(3) if r is None else exp_so3(r).T

    def u_of(b):
        return np.r_[v, Rt @ (w_meas - b)]

    u_hat = u_of(b_hat)
    mu = exp_se3(rng.normal(size=6))
    F = adjoint(exp_se3(-tau * u_hat))
    G = gyro_bias_jacobian(u_hat, tau, r)
    mu_plus = mu @ exp_se3(tau * u_hat)
    errors = []
    for eps in (1e-3, 1e-4):
        xi = eps * rng.normal(size=6)
        db = eps * rng.normal(size=3)
        T_plus = mu @ exp_se3(xi) @ exp_se3(tau * u_of(b_hat + db))
        exact = log_se3(np.linalg.inv(mu_plus) @ T_plus)
        errors.append(np.linalg.norm(exact - (F @ xi + G @ db)) / eps)
    assert errors[1] < 0.2 * errors[0] and errors[1] < 1e-3  # the residual is O(ε²)
    # the first-order form G ≈ -τ [0; Rᵀ] differs by O(τ² |u|)
    G1 = -tau * np.vstack([np.zeros((3, 3)), Rt])
    assert np.abs(G - G1).max() < 0.5 * tau**2 * np.linalg.norm(u_hat)
    # the rotation rows are -τ J_r(τω) Rᵀ: check against the SO(3) right Jacobian
    Jr = np.eye(3) - 0.5 * hat(tau * u_hat[3:])
    np.testing.assert_allclose(G[3:], -tau * Jr @ Rt, atol=5e-4)


def test_bias_transition_blocks():
    u = np.array([10.0, 0.1, 0.0, 0.01, -0.02, 0.3])
    Phi = gyro_bias_transition(u, 0.1)
    np.testing.assert_allclose(Phi[:6, :6], adjoint(exp_se3(-0.1 * u)))
    np.testing.assert_allclose(Phi[:6, 6:], gyro_bias_jacobian(u, 0.1))
    np.testing.assert_array_equal(Phi[6:, :6], 0)
    np.testing.assert_array_equal(Phi[6:, 6:], np.eye(3))
    with pytest.raises(InputError):
        gyro_bias_jacobian(u[:3], 0.1)


# ---------------------------------------------------------------- the real 03
@pytest.fixture(scope="module")
def real(real_03_path):
    ds = load(real_03_path, extrinsic="auto", quiet=True)
    pairs = dg.frame_pairs(ds)
    vo = dg.visual_odometry(ds, pairs, estimate_disparity_offset=True)
    return ds, pairs, vo, dg.with_disparity_offset(ds, vo.disparity_offset)


def test_real_03_findings(real):
    """The findings on the real 03 (CONTRIBUTING.md §7; the numbers of the bootstrap fits,
    as benchmarks/real_data_diagnosis.py prints them)."""
    ds, pairs, vo, ds_c = real
    assert ds.meta["extrinsic_check"]["choice"] == "flip"
    # 153 steps repeat the previous observations exactly: the camera "stands still"
    assert int(vo.repeated.sum()) == 153
    keep = ~vo.repeated[pairs.step]
    # the right image's u is offset: true disparity = measured + c (its value depends on the
    # robust loss, CONTRIBUTING.md §7: 0.60 px with gross residuals cut, 0.39 px without)
    assert 0.5 < vo.disparity_offset < 0.7

    def med(model, rows=slice(None)):
        return float(np.median(dg.reprojection_errors(pairs, ds, dg.relative_poses(ds, model))
                               [rows]))

    e_report = med(dg.MotionModel())
    assert 3.0 < e_report < 3.15  # the report's model: 3.07 px
    # the velocities of sample k+1 drive step k -> k+1: a free time offset finds ~ one step
    fit_dt = dg.fit_motion_model(ds_c, vo, ("gyro_bias", "time_offset"))
    assert 0.08 < fit_dt.value("time_offset")[0] < 0.13
    S1 = dg.MotionModel(sample_shift=1)
    fit = dg.fit_motion_model(ds_c, vo, ("gyro_bias",), base=S1, bootstrap=20, rng=0)
    for lab in fit.labels:  # about -0.01 rad/s on every axis, > 5σ
        v, s = fit.value(lab)
        assert -0.013 < v < -0.007 and abs(v) > 5 * s
    e_best = med(fit.model)
    assert e_best < e_report - 0.9  # 3.07 -> 2.10 px
    assert e_best < med(S1) - 0.3 and e_best < med(dg.MotionModel(
        gyro_bias=fit.model.gyro_bias)) - 0.5  # both corrections matter
    assert med(fit.model, keep) < 2.0
    # dead-reckoned altitude 264 m -> about 100 m
    assert altitude_ranges(dg.dead_reckon(ds))[0] > 250
    assert altitude_ranges(dg.dead_reckon(ds, fit.model))[0] < 110
    # not supported: a velocity scale or a residual extrinsic rotation beyond ~1%
    full = dg.fit_motion_model(ds_c, vo, ("gyro_bias", "velocity_scale", "extrinsic_rotation"),
                               base=S1)
    assert abs(full.value("velocity_scale")[0] - 1) < 0.015
    assert np.abs(full.theta[-2:]).max() < 0.015
    assert med(full.model) > e_best - 0.05  # they barely lower the error
    # across a repeated frame the camera does not see the motion of that step: over 4-step
    # spans, a model that stands still at repeated frames agrees with stereo, one that moves
    # is off by about one step (1.3 m)
    vo4 = dg.visual_odometry(ds_c, dg.frame_pairs(ds_c, gap=4))
    n_rep = np.array([vo.repeated[k:k + 4].sum() for k in range(len(vo.repeated))])
    tr_move, _ = dg.span_errors(vo4, dg.relative_poses(ds_c, fit.model), 4)
    tr_still, _ = dg.span_errors(vo4, dg.relative_poses(ds_c, fit.model, vo.repeated), 4)
    assert np.nanmedian(tr_move[n_rep == 1]) > 1.0
    assert np.nanmedian(tr_still[n_rep == 1]) < 0.4
    assert np.nanmedian(tr_still[n_rep == 0]) < 0.3
    # the camera-free check agrees with the visual bias on x and y within ~2 mrad/s
    lev = dg.fit_level_drift(ds)
    np.testing.assert_allclose(lev["gyro_bias_xy"], fit.theta[:2], atol=2.5e-3)
