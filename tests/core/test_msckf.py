"""The invariant MSCKF: its track Jacobians against finite differences on the manifold, its
null-space update against the textbook update with the point in the state under a flat
prior, its triangulation against the truth, its consistency over Monte Carlo runs and its
accuracy against the joint EKF on the simulator's ground truth."""

from dataclasses import replace
from functools import partial

import numpy as np
import pytest
from scipy import stats

from vislam_lib.core.camera import dpi_dq, pi, stereo_matrix
from vislam_lib.core.errors import FilterHealthError, InputError
from vislam_lib.core.lie import exp_se3, hat
from vislam_lib.core.metrics import ate, nees_band, nis_gate
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.core.slam import SlamConfig, msckf, run_msckf, run_slam
from vislam_lib.core.slam.landmark_health import GATED, UNUSED, UPDATE, outlier_figures
from vislam_lib.core.slam.msckf import (
    SIGHTING_ALPHA,
    _halves,
    _information,
    _Model,
    _rows_form_is_cheaper,
    _spd_solve,
    _stacked_rows,
    _Step,
    _support,
    _track_covariances,
    _tracks_information,
    _triangulate_robustly,
    _update,
    _update_rows,
    _Window,
    gated_nis_per_dof,
    project_out_feature,
    track_jacobians,
    triangulate_tracks,
)
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.montecarlo import run_monte_carlo
from vislam_lib.experiments.slam_nees import slam_nees_run

K = np.array([[550.0, 0, 600], [0, 540.0, 180], [0, 0, 1]])
B = 0.6
K_S = stereo_matrix(K, B)
CAM_T_IMU = np.array([[0, -1, 0, 0.1], [0, 0, -1, 0.2], [1, 0, 0, 0.3], [0, 0, 0, 1.0]])


def _drive(n, rng):
    """n poses moving forward along the IMU x axis (the camera's optical axis), a point ahead."""
    poses = np.array([exp_se3(np.r_[1.0 * k, 0.1 * rng.standard_normal(2),
                                    0.02 * rng.standard_normal(3)]) for k in range(n)])
    f = np.array([n + 15.0, 2.0, 1.0]) + rng.standard_normal(3)
    return poses, f


def test_track_jacobians_match_finite_differences():
    rng = np.random.default_rng(0)
    poses, f = _drive(4, rng)
    z, Hp, Hf, _ = track_jacobians(K_S, CAM_T_IMU, poses, f)
    num_f = fd_jacobian(lambda x: track_jacobians(K_S, CAM_T_IMU, poses, x)[0], f)
    assert np.allclose(Hf.reshape(-1, 3), num_f, rtol=1e-6, atol=1e-7)
    for c in range(len(poses)):  # the invariant (left, world-frame) error of each pose
        def z_of(xi, c=c):
            P = poses.copy()
            P[c] = exp_se3(xi) @ poses[c]
            return track_jacobians(K_S, CAM_T_IMU, P, f)[0][c]
        assert np.allclose(Hp[c], fd_jacobian(z_of, np.zeros(6)), rtol=1e-6, atol=1e-6)
    # a global rigid motion changes no pixel: H_pose g + H_f (ρ + φ × f) = 0
    g = rng.standard_normal(6)
    assert np.allclose(Hp @ g + Hf @ (g[:3] + hat(g[3:]) @ f), 0, atol=1e-9)
    # the same with the poses' optical_T_world given (the filter computes it once a step)
    C = CAM_T_IMU @ np.linalg.inv(poses)
    for a, b in zip(track_jacobians(K_S, CAM_T_IMU, None, f, C=C), (z, Hp, Hf), strict=False):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-9)
    # the written-out H_f is the textbook chain K_s π'(q) C₃ (lesson 03)
    q = np.einsum("nij,j->ni", C[:, :, :3], f) + C[:, :, 3]
    assert np.allclose(z, pi(q) @ K_S.T, rtol=1e-12)
    assert np.allclose(Hf, K_S @ dpi_dq(q)[..., :3] @ C[:, :3, :3], rtol=1e-12, atol=1e-12)


def test_triangulation_recovers_the_point():
    rng = np.random.default_rng(1)
    poses, f = _drive(6, rng)
    z = track_jacobians(K_S, CAM_T_IMU, poses, f)[0] + 0.3 * rng.standard_normal((6, 4))
    z[:, 3] = z[:, 1]
    est, ok = triangulate_tracks(K_S, CAM_T_IMU, K, B, poses[None], z[None])
    assert ok[0] and np.linalg.norm(est[0] - f) < 0.05 * np.linalg.norm(f - poses[0, :3, 3])
    # a far point (150 m, beyond a first stereo sighting's depth limit) is fitted too
    far = f + np.r_[150.0, 0.0, 0.0]
    zf = track_jacobians(K_S, CAM_T_IMU, poses, far)[0] + 0.3 * rng.standard_normal((6, 4))
    zf[:, 3] = zf[:, 1]
    est_far, ok_far = triangulate_tracks(K_S, CAM_T_IMU, K, B, poses[None], zf[None])
    assert ok_far[0] and abs(est_far[0, 0] - far[0]) < 0.5 * (far[0] - poses[-1, 0, 3])
    behind = z.copy()
    behind[:, 2] = behind[:, 0] + 5.0  # negative disparity: nothing to start from
    assert not triangulate_tracks(K_S, CAM_T_IMU, K, B, poses[None], behind[None])[1][0]


def _window_along(poses, rng, q: float, twist: float = 0.0):
    """A window whose clones are ``poses`` (c, 4, 4) each perturbed by 0.01, propagated with
    the noise q I between them (and a random twist of size ``twist``, when nonzero)."""
    win = _Window(poses[0], 0.01)
    for t in range(len(poses)):
        win.mu = poses[t] @ exp_se3(0.01 * rng.standard_normal(6))
        win.propagate(twist * rng.standard_normal(6) if twist else np.zeros(6), 0.1,
                      q * np.eye(6))
        win.clone(t)
    return win


def _camera_step(win, config: SlamConfig | None = None):
    """A step at ``win`` with this file's camera and ``config`` (by default σ_px 1, so V = I,
    and no gate)."""
    class Data:
        K_s, cam_T_imu = K_S, CAM_T_IMU
    Data.K, Data.b = K, B
    return _Step(win, _Model(Data, config or SlamConfig(sigma_px=1.0, gate=None)), t=0)


def test_null_space_update_equals_point_in_state_with_flat_prior():
    """Yang et al. 2017: the projected update is the textbook EKF update with the point
    appended under a flat prior (here 1e10 m²), then marginalized."""
    rng = np.random.default_rng(2)
    n = 5
    poses, f = _drive(n, rng)
    win = _window_along(poses, rng, 1e-4)
    z = track_jacobians(K_S, CAM_T_IMU, poses, f)[0] + rng.standard_normal((n, 4))
    z[:, 3] = z[:, 1]
    mask = np.ones((1, n), dtype=bool)
    fhat, tri = triangulate_tracks(K_S, CAM_T_IMU, K, B, win.clones[None], z[None], mask)
    step = _camera_step(win)  # V = I
    rows, ok, nis, _ = _tracks_information(step, np.arange(n)[None], z[None], mask, fhat,
                                           tri.copy())
    assert ok[0]
    N = win.Sigma.shape[0]
    s = _support([rows])  # every clone's columns; the current pose's 6 carry nothing
    assert np.array_equal(s, np.arange(6, N))
    Lam, eta = _information([rows], s)
    G, rt = _stacked_rows([rows], s)  # the Kalman form's rows carry the same information
    assert G.shape == (3 * n, N - 6) and np.allclose(G.T @ G, Lam, atol=1e-9 * np.abs(Lam).max())
    assert np.allclose(G.T @ rt, eta, atol=1e-9 * np.abs(eta).max())
    # padded with 3 absent sightings (naming clone 0): the same Hᵀ H, Hᵀ r and NIS
    zpad, mpad = np.r_[z, np.zeros((3, 4))][None], np.r_[mask[0], False, False, False][None]
    fp_, trip = triangulate_tracks(K_S, CAM_T_IMU, K, B, win.clones[[0, 1, 2, 3, 4, 0, 0, 0]][None],
                                   zpad, mpad)
    rowsp, okp, nisp, _ = _tracks_information(
        step, np.r_[np.arange(n), 0, 0, 0][None], zpad, mpad, fp_, trip.copy())
    assert okp[0] and np.allclose(fp_, fhat) and np.isclose(nisp[0], nis[0])
    assert np.array_equal(_support([rowsp]), s)
    Lamp, etap = _information([rowsp], s)
    assert np.allclose(Lamp, Lam, atol=1e-9) and np.allclose(etap, eta, atol=1e-9)
    Gp, rtp = _stacked_rows([rowsp], s)
    assert np.allclose(Gp, G, atol=1e-12) and np.allclose(rtp, rt, atol=1e-12)
    S0, mu0, clones0 = win.Sigma.copy(), win.mu.copy(), win.clones.copy()
    # textbook: x = [ξ, δf], whitened full rows (uL, uR, v̄ with v̄'s variance 1/2)
    zp, Hp, Hf, _ = track_jacobians(K_S, CAM_T_IMU, win.clones, fhat[0])
    P = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 0.5, 0, 0.5]]) * np.array([[1], [1], [2**0.5]])
    Ha = np.zeros((3 * n, N + 3))
    for c in range(n):
        Ha[3 * c:3 * c + 3, 6 + 6 * c:12 + 6 * c] = P @ Hp[c]
        Ha[3 * c:3 * c + 3, N:] = P @ Hf[c]
    ra = np.concatenate([P @ (z[c] - zp[c]) for c in range(n)])
    # the Schur-complement information and the NIS are those of the null-space rows Q₂ᵀ
    H2, r2 = project_out_feature(Ha[:, :N], Ha[:, N:], ra)
    assert np.allclose(H2[:, :6], 0)  # the current pose is seen by no clone's row
    assert np.allclose(Lam, H2[:, s].T @ H2[:, s], atol=1e-8 * np.abs(Lam).max())
    assert np.allclose(eta, H2[:, s].T @ r2, atol=1e-8 * np.abs(eta).max())
    nis_q2 = r2 @ np.linalg.solve(H2 @ S0 @ H2.T + np.eye(3 * n - 3), r2) / (3 * n - 3)
    assert np.isclose(nis[0], nis_q2, rtol=1e-8)
    Sa = np.zeros((N + 3, N + 3))
    Sa[:N, :N], Sa[N:, N:] = S0, 1e6 * np.eye(3)
    Kg = np.linalg.solve(Ha @ Sa @ Ha.T + np.eye(3 * n), Ha @ Sa).T
    delta = Kg @ ra
    Sa_post = Sa - Kg @ Ha @ Sa
    for form in (lambda w: _update(w, Lam, eta, s, 0), lambda w: _update_rows(w, G, rt, s, 0)):
        win.Sigma, win.mu, win.clones = S0.copy(), mu0.copy(), clones0.copy()
        form(win)  # the information form and the Kalman form: the same textbook update
        assert np.allclose(win.Sigma, Sa_post[:N, :N], rtol=1e-5, atol=1e-7 * np.abs(S0).max())
        assert np.allclose(win.mu, exp_se3(delta[:6]) @ mu0, atol=1e-7)
        assert np.allclose(win.clones, exp_se3(delta[6:N].reshape(-1, 6)) @ clones0, atol=1e-7)


@pytest.mark.parametrize("seen", [[[1, 2, 4], [0, 2, 3]], [[1, 2, 4], [2, 4, 5]]],
                         ids=["one run of clones", "a gap at clone 3"])
def test_update_over_part_of_the_window_equals_the_textbook_update(seen):
    """Two tracks seen by 3 of 6 clones each: both update forms, restricted to the columns the
    tracks touch (one run, or with a gap), are the Kalman update with the full null-space
    rows."""
    rng = np.random.default_rng(4)
    n = 6
    poses, _ = _drive(n, rng)
    win = _window_along(poses, rng, 1e-3, twist=0.1)
    seen = np.array(seen)
    pts = np.array([[n + 14.0, 2.0, 1.0], [n + 20.0, -3.0, 0.5]])
    z = np.stack([track_jacobians(K_S, CAM_T_IMU, poses[c], f)[0]
                  for c, f in zip(seen, pts, strict=True)])
    z = z + rng.standard_normal(z.shape)
    z[..., 3] = z[..., 1]
    mask = np.ones(seen.shape, dtype=bool)
    fhat, tri = triangulate_tracks(K_S, CAM_T_IMU, K, B, win.clones[seen], z, mask)
    step = _camera_step(win)
    rows, ok, _, _ = _tracks_information(step, seen, z, mask, fhat, tri.copy())
    assert ok.all()
    S0, mu0, clones0 = win.Sigma.copy(), win.mu.copy(), win.clones.copy()
    N = len(S0)
    s = _support([rows])  # the seen clones' columns; never the current pose's
    assert np.array_equal(s, (6 + 6 * np.unique(seen)[:, None] + np.arange(6)).ravel())
    # textbook: each track's whitened full rows over all N columns, its point projected out
    P = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 0.5, 0, 0.5]]) * np.array([[1], [1], [2**0.5]])
    H, r = [], []
    for c, f, zt in zip(seen, fhat, z, strict=True):
        zp, Hp, Hf, _ = track_jacobians(K_S, CAM_T_IMU, win.clones[c], f)
        Hx = np.zeros((9, N))
        for i, ci in enumerate(c):
            Hx[3 * i:3 * i + 3, 6 + 6 * ci:12 + 6 * ci] = P @ Hp[i]
        rz = np.concatenate([P @ (a - b) for a, b in zip(zt, zp, strict=True)])
        H2, r2 = project_out_feature(Hx, np.concatenate([P @ h for h in Hf]), rz)
        H.append(H2)
        r.append(r2)
    H, r = np.concatenate(H), np.concatenate(r)
    Kg = np.linalg.solve(H @ S0 @ H.T + np.eye(len(r)), H @ S0).T
    S_post, delta = S0 - Kg @ H @ S0, Kg @ r
    assert np.abs(S_post - S0).max() > 1e-3 * np.abs(S0).max()  # the update is not a no-op
    Lam, eta = _information([rows], s)
    each = _information([tuple(x[i:i + 1] for x in rows) for i in range(2)], s)  # two parts
    assert np.allclose(each[0], Lam, atol=1e-12) and np.allclose(each[1], eta, atol=1e-12)
    G, rt = _stacked_rows([rows], s)
    assert G.shape == (18, len(s))
    for form in (lambda w: _update(w, Lam, eta, s, 0), lambda w: _update_rows(w, G, rt, s, 0)):
        win.Sigma, win.mu, win.clones = S0.copy(), mu0.copy(), clones0.copy()
        form(win)
        assert np.allclose(win.Sigma, S_post, rtol=1e-7, atol=1e-10 * np.abs(S0).max())
        assert np.allclose(win.mu, exp_se3(delta[:6]) @ mu0, atol=1e-9)
        assert np.allclose(win.clones, exp_se3(delta[6:].reshape(-1, 6)) @ clones0, atol=1e-9)
    # the flop model: few rows favour the Kalman form, many rows over a full window the other
    assert _rows_form_is_cheaper(18, 30, 42) and not _rows_form_is_cheaper(900, 150, 162)


def test_track_covariances_equal_the_entrywise_gather():
    """The strided blocks of contiguous tracks (one padded past the window's end) and the
    entry-by-entry gather of a track with a gap agree with Σ[cols, cols] at every sighting
    that exists; padded sightings may read other finite entries."""
    rng = np.random.default_rng(7)
    c = 6
    N = 6 + 6 * c
    X = rng.standard_normal((N, N))
    Sigma = X @ X.T
    n = 4
    for slot, mask in [
        ([[0, 1, 2, 3], [2, 3, 4, 5], [4, 5, 5, 5]], [[1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 0, 0]]),
        ([[0, 1, 3, 4], [1, 2, 3, 3]], [[1, 1, 1, 1], [1, 1, 1, 0]]),  # a gap at clone 2
    ]:
        slot, mask = np.array(slot), np.array(mask, dtype=bool)
        cols = (6 + 6 * slot[:, :, None] + np.arange(6)).reshape(len(slot), 6 * n)
        Sc = _track_covariances(Sigma, slot, mask, cols)
        want = Sigma[cols[:, :, None], cols[:, None, :]]
        seen = np.repeat(mask, 6, axis=1)
        pair = seen[:, :, None] & seen[:, None, :]
        assert Sc.shape == want.shape and np.isfinite(Sc).all()
        assert np.array_equal(Sc[pair], want[pair])


def test_spd_solve_matches_solve_and_names_a_matrix_that_is_not_positive_definite():
    rng = np.random.default_rng(8)
    X = rng.standard_normal((3, 5, 5))
    S = X @ np.swapaxes(X, 1, 2) + np.eye(5)
    B = rng.standard_normal((3, 5, 4))
    assert np.allclose(_spd_solve(S.copy(), B, "S"), np.linalg.solve(S, B))
    S[1] = -S[1]
    with pytest.raises(FilterHealthError, match=r"step 3: a track's S \(5x5\) is not positive "
                       "definite"):
        _spd_solve(S, B, "step 3: a track's S")


def test_projection_removes_the_point_and_keeps_unit_noise():
    rng = np.random.default_rng(3)
    Hf, Hx, r = rng.standard_normal((12, 3)), rng.standard_normal((12, 7)), rng.standard_normal(12)
    H2, r2 = project_out_feature(Hx, Hf, r)
    Q2t = project_out_feature(np.eye(12), Hf, np.zeros(12))[0]
    assert H2.shape == (9, 7) and np.allclose(Q2t @ Hf, 0) and np.allclose(Q2t @ Q2t.T, np.eye(9))
    assert np.allclose(r2, Q2t @ r)


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=400, seed=5)


def test_msckf_beats_the_joint_ekf_against_ground_truth(drive):
    cfg = SlamConfig(sigma_px=1.0)
    ms, ekf = run_msckf(drive, cfg), run_slam(drive, SlamConfig(sigma_px=1.0, invariant=True))
    a_ms, a_ekf = ate(ms.poses, drive.gt_poses).rmse, ate(ekf.poses, drive.gt_poses).rmse
    assert a_ms < 0.6 * a_ekf
    assert ms.stats["accepted"] > 0.85 * ms.stats["observations"]
    # the accepted tracks' NIS per dof is its χ² mean behind their gates (measured: 1.005)
    assert abs(ms.stats["nis_per_dof"] / ms.stats["nis_per_dof_expected"] - 1) < 0.05
    assert ms.initialized.sum() > 0.8 * drive.n_landmarks
    err = np.linalg.norm(ms.landmarks - drive.gt_landmarks, axis=1)[ms.initialized]
    sd = np.sqrt(np.trace(ms.landmark_covs[ms.initialized], axis1=1, axis2=2))
    # far points are fitted too (measured: median 1.00 m over all, 0.84 m where σ < 1 m)
    assert np.median(err[sd < 1.0]) < 1.0 and np.median(err) < 1.5


def test_msckf_is_consistent_over_monte_carlo_runs():
    """8 runs x 120 steps from initial poses drawn from the prior: the ANEES of the 6-dof pose
    error stays inside the 95 % band of χ²₆ / 8 at most steps (measured: 98 % of the steps
    of 10 runs x 150 steps, mean 6.2)."""
    runs = 8
    out = run_monte_carlo(partial(slam_nees_run, n_steps=120, msckf=True), list(range(runs)))
    anees = out["nees"].mean(axis=0)
    lo, hi = nees_band(6, runs)
    assert lo < anees.mean() < hi
    assert np.mean((anees >= lo) & (anees <= hi)) > 0.8


def test_window_must_be_two_or_more(drive):
    with pytest.raises(InputError, match="window"):
        run_msckf(drive, window=1)


def test_student_t_weights_keep_heavy_tailed_tracks():
    """Student-t pixels (ν = 3): the χ² gate of a whole track rejects most tracks (one wild
    sighting is enough; testing the failed ones again in halves saves some); weighing each
    sighting by its own residual keeps them, more accurate (measured: 71 % -> 99.7 %
    accepted, ATE 0.147 -> 0.124 m, NIS per dof 0.98; without the halves 31 % -> 99.1 %,
    0.274 -> 0.126 m)."""
    ds = simulate(n_steps=300, seed=6, pixel_dof=3.0)
    plain = run_msckf(ds, SlamConfig(sigma_px=1.0))
    robust = run_msckf(ds, SlamConfig(sigma_px=1.0, robust="student-t"))

    def share(r):
        return r.stats["accepted"] / (r.stats["accepted"] + r.stats["rejected_gate"])
    assert share(plain) < 0.8 and share(robust) > 0.95
    assert ate(robust.poses, ds.gt_poses).rmse < 0.9 * ate(plain.poses, ds.gt_poses).rmse
    assert 0.85 < robust.stats["nis_per_dof"] < 1.1


def test_a_wrong_sighting_is_dropped_and_its_track_kept():
    """One sighting of a track replaced by another point's pixels (a wrong association): the
    gross-error test drops that sighting alone, and the track's other sightings triangulate
    the point as without it."""
    rng = np.random.default_rng(7)
    n = 8
    poses, f = _drive(n, rng)
    win = _Window(poses[0], 0.01)
    for t in range(n):
        win.mu = poses[t]
        win.propagate(np.zeros(6), 0.1, 1e-8 * np.eye(6))
        win.clone(t)
    z = track_jacobians(K_S, CAM_T_IMU, poses, f)[0] + 0.5 * rng.standard_normal((n, 4))
    z[:, 3] = z[:, 1]
    wrong = z.copy()
    wrong[5] = track_jacobians(K_S, CAM_T_IMU, poses[5:6], f + np.r_[0.0, 6.0, -2.0])[0][0]
    step = _camera_step(win, SlamConfig(sigma_px=0.5))
    assert np.isclose(step.model.gross, stats.chi2.ppf(1 - SIGHTING_ALPHA, 3))  # Gaussian
    steps, mask = np.arange(n)[None], np.ones((1, n), dtype=bool)
    fc, okc, mc = _triangulate_robustly(step, steps, z[None], mask)
    fw, okw, mw = _triangulate_robustly(step, steps, wrong[None], mask)
    assert okc[0] and mc.all()  # nothing dropped from the clean track
    assert okw[0] and mw[0].tolist() == [True] * 5 + [False] + [True] * 2
    clean7 = triangulate_tracks(K_S, CAM_T_IMU, K, B, poses[None], z[None], mw)[0]
    assert np.allclose(fw, clean7, atol=1e-6) and np.linalg.norm(fw[0] - f) < 0.5


def test_wrong_associations_are_rejected_and_every_observation_gets_a_status():
    """2 % wrong associations (``simulate(outlier_rate=0.02)``), the χ² gate at 99.9 %: the
    sightings' gross-error test and the tracks' gate reject the wrong associations and keep
    the correct observations (measured on seeds 1 and 2: 99.8 % rejected, 97.4 % and 97.1 %
    kept, the rest mostly tracks of a single sighting, which no MSCKF can use; without
    testing failed tracks again in halves 97.1 % and 96.6 %)."""
    ds = simulate(n_steps=300, seed=1, outlier_rate=0.02)
    r = run_msckf(ds, SlamConfig(sigma_px=1.0, gate=nis_gate(4, 0.999)))
    s, c = r.obs_status, r.stats
    assert s.shape == (len(ds.obs_step),)
    assert (s == UPDATE).sum() == c["accepted"] and (s == GATED).sum() == c["rejected_gate"]
    assert (s == UNUSED).sum() == c["rejected_geometry"]
    f = outlier_figures(s, ds.gt_outlier)
    assert f["outliers_rejected"] >= 0.99 and f["inliers_kept"] >= 0.97, f


def test_a_track_that_slips_is_used_in_halves(monkeypatch):
    """A tracker that slips onto another point halfway along a track (its last 10 sightings
    4 px off in every image): the whole track fails its gate, but each half is a consistent
    track of its own, and both are used. Without the retry in halves the whole track is
    gated."""
    ds = simulate(n_steps=150, seed=4)
    rows = np.flatnonzero(ds.obs_landmark == 5)  # 20 sightings, steps in a row
    assert len(rows) == 20 and np.all(np.diff(ds.obs_step[rows]) == 1)
    z = ds.obs_z.copy()
    z[rows[10:]] += np.array([4.0, -4.0, 4.0, -4.0])
    slipped = replace(ds, obs_z=z)
    r = run_msckf(slipped, SlamConfig(sigma_px=1.0))
    assert np.all(r.obs_status[rows] == UPDATE)
    monkeypatch.setattr(msckf, "SPLIT_ROUNDS", 0)
    r0 = run_msckf(slipped, SlamConfig(sigma_px=1.0))
    assert np.all(r0.obs_status[rows] == GATED)


def test_halves_split_the_sightings_that_exist():
    mk = np.array([True, False, True, True, True, False])
    sel, masks = _halves([(3, mk), (5, np.array([True, True, True, False, False, False]))])
    assert sel.tolist() == [3, 3]  # a track of 3 sightings is not split
    assert masks.tolist() == [[True, False, True, False, False, False],
                              [False, False, False, True, True, False]]
    assert _halves([])[0].shape == (0,)


def test_gated_nis_mean_matches_sampling():
    rng = np.random.default_rng(11)
    for k in (3, 12, 45):
        x = rng.chisquare(k, 400_000)
        q = stats.chi2.ppf(0.95, k)
        assert np.isclose(gated_nis_per_dof(0.95, k), np.mean(x[x <= q]) / k, rtol=3e-3)
    assert gated_nis_per_dof(None, 7) == 1.0
