"""Landmark mapping with known poses: the per-landmark update against the dense textbook
form, the map against ground truth, gating against injected outliers, and the record
callback that reports every step."""

import numpy as np
import pytest
from scipy.stats import chi2

from vislam_lib.core.camera import observe
from vislam_lib.core.errors import InputError
from vislam_lib.core.mapping import (
    OUTCOMES,
    MapStep,
    dense_update,
    map_landmarks,
    map_landmarks_dense,
    update_landmarks,
)
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=80, seed=5), every=6)


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=300, seed=7)


def test_vectorized_update_equals_dense(small):
    """With the poses known the landmarks are independent: the O(k) per-landmark update
    equals the report's dense update over the whole 3M state (Joseph form)."""
    fast = map_landmarks(small, small.gt_poses, gate=None)
    means, Sigma = map_landmarks_dense(small, small.gt_poses)
    ok = fast.initialized
    assert ok.sum() > 20
    assert np.allclose(fast.means[ok], means[ok], atol=1e-10, rtol=0)
    idx = 3 * np.flatnonzero(ok)[:, None] + np.arange(3)
    blocks = Sigma[idx[:, :, None], idx[:, None, :]]
    assert np.allclose(fast.covs[ok], blocks, atol=1e-10, rtol=0)
    # and the dense covariance stays block-diagonal: no cross terms between landmarks
    off = Sigma.copy()
    for i in idx:
        off[np.ix_(i, i)] = 0
    assert np.abs(off[np.ix_(idx.ravel(), idx.ravel())]).max() < 1e-12


def test_single_step_dense_and_vectorized(rng, small):
    t = 30
    ids, z = small.observations_at(t)
    k = len(ids)
    m = small.gt_landmarks[ids] + rng.normal(size=(k, 3)) * 0.3
    A = rng.normal(size=(k, 3, 3)) * 0.2
    P = A @ np.swapaxes(A, 1, 2) + 0.05 * np.eye(3)
    V = np.eye(4)
    m1, P1, ok, _, _ = update_landmarks(m, P, z, small.gt_poses[t], small.K_s, small.cam_T_imu,
                                        V, gate=None)
    Sig = np.zeros((3 * k, 3 * k))
    for i in range(k):
        Sig[3 * i:3 * i + 3, 3 * i:3 * i + 3] = P[i]
    mu2, Sig2 = dense_update(m.reshape(-1), Sig, np.arange(k), z, small.gt_poses[t], small.K_s,
                             small.cam_T_imu, V)
    assert ok.all()
    assert np.allclose(m1.reshape(-1), mu2, atol=1e-10)
    assert np.allclose(P1, np.stack([Sig2[3 * i:3 * i + 3, 3 * i:3 * i + 3] for i in range(k)]),
                       atol=1e-10)


def test_map_error_with_true_poses_within_stereo_bound(drive):
    """Derivation of the bound: one stereo pair measures depth z = f b / d with disparity
    noise σ_d = √2 σ_px (two independent pixels), so σ_z = z² σ_d / (f b), and the lateral
    error is smaller by z/f·... (≪ σ_z for our depths). Averaging n independent observations
    gives at best σ_z/√n, but the depth error of one landmark is dominated by its first,
    farthest sightings, so we bound it with the *closest* depth z_min and n observations:
    E|e|² ≲ (z_min² σ_d / (f b))² · 3/n  (3: all three axes taken as bad as depth).
    The map RMSE must stay below twice the RMS of that per-landmark bound."""
    ds = drive
    res = map_landmarks(ds, ds.gt_poses)
    ok = res.initialized
    err = np.linalg.norm(res.means[ok] - ds.gt_landmarks[ok], axis=1)
    rmse = np.sqrt(np.mean(err**2))
    # per landmark: closest true depth and number of observations
    depth = observe_depths(ds)
    z_min = np.full(ds.n_landmarks, np.inf)
    np.minimum.at(z_min, ds.obs_landmark, depth)
    n = np.bincount(ds.obs_landmark, minlength=ds.n_landmarks)
    sigma = ds.meta["sigma_px"]
    f, b = ds.K[0, 0], ds.b
    bound_j2 = (z_min**2 * np.sqrt(2) * sigma / (f * b)) ** 2 * 3 / n
    bound = 2 * np.sqrt(np.mean(bound_j2[ok]))
    assert rmse < bound, f"map RMSE {rmse:.3f} m above the stereo bound {bound:.3f} m"
    assert np.median(err) < 0.5


def observe_depths(ds):
    out = np.empty(ds.n_observations)
    for t in range(ds.n_steps):
        a, b = ds.step_starts[t], ds.step_starts[t + 1]
        if b > a:
            out[a:b] = observe(ds.K_s, ds.cam_T_imu, ds.gt_poses[t],
                               ds.gt_landmarks[ds.obs_landmark[a:b]]).q[:, 2]
    return out


def test_gating_rejects_outliers_keeps_inliers():
    """5% wrong associations (pixels of another landmark). With a 99.9% χ²₄ gate the filter
    must reject ≥ 99% of the outliers it tests and keep ≥ 98% of the inliers."""
    ds = simulate(n_steps=300, seed=11, outlier_rate=0.05)
    gate = chi2.ppf(0.999, 4)
    M = ds.n_landmarks
    means, covs = np.full((M, 3), np.nan), np.zeros((M, 3, 3))
    init = np.zeros(M, bool)
    accepted_out = tested_out = accepted_in = tested_in = 0
    V = np.eye(4) * ds.meta["sigma_px"] ** 2
    from vislam_lib.core.camera import landmark_from_stereo

    for t in range(ds.n_steps):
        a, b = ds.step_starts[t], ds.step_starts[t + 1]
        ids, z, outl = ds.obs_landmark[a:b], ds.obs_z[a:b], ds.gt_outlier[a:b]
        known = init[ids]
        if known.any():
            j = ids[known]
            m, P, ok, _, _ = update_landmarks(means[j], covs[j], z[known], ds.gt_poses[t],
                                              ds.K_s, ds.cam_T_imu, V, gate)
            means[j], covs[j] = m, P
            o = outl[known]
            tested_out += o.sum()
            accepted_out += (ok & o).sum()
            tested_in += (~o).sum()
            accepted_in += (ok & ~o).sum()
        new = ~known & ~outl  # a track starts from an inlier (no prior could test it)
        m0, _, Jz, valid = landmark_from_stereo(z[new], ds.K, ds.b, ds.gt_poses[t], ds.imu_T_cam)
        jv = ids[new][valid]
        means[jv], covs[jv], init[jv] = m0[valid], Jz[valid] @ V @ np.swapaxes(Jz[valid], 1, 2), 1
    assert tested_out > 300
    assert 1 - accepted_out / tested_out >= 0.99, f"rejected {1 - accepted_out / tested_out:.3%}"
    assert accepted_in / tested_in >= 0.98, f"kept {accepted_in / tested_in:.3%} of inliers"


def test_map_landmarks_counts_gate_rejections():
    ds = simulate(n_steps=150, seed=11, outlier_rate=0.05)
    res = map_landmarks(ds, ds.gt_poses)
    assert res.rejected_gate > 0.04 * ds.n_observations
    assert res.used + res.rejected_gate + res.rejected_geometry + res.n_initialized \
        == ds.n_observations
    assert 3.0 < res.nis.mean() < 4.0  # χ²₄ truncated at its 95% gate has mean 3.6


def test_bad_poses(small):
    with pytest.raises(InputError, match="poses of shape"):
        map_landmarks(small, small.gt_poses[:-1])
    bad = small.gt_poses.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(InputError, match="finite"):
        map_landmarks(small, bad)


def test_record_reports_every_step_and_changes_nothing():
    ds = simulate(n_steps=100, seed=11, outlier_rate=0.05)
    steps = []
    res = map_landmarks(ds, ds.gt_poses, record=steps.append)
    ref = map_landmarks(ds, ds.gt_poses)
    assert np.array_equal(res.means, ref.means, equal_nan=True)
    assert np.array_equal(res.covs, ref.covs) and np.array_equal(res.nis, ref.nis)
    assert all(isinstance(s, MapStep) for s in steps)
    seen = [t for t in range(ds.n_steps) if len(ds.observations_at(t)[0])]
    assert [s.step for s in steps] == seen
    assert np.array_equal(np.concatenate([s.ids for s in steps]), ds.obs_landmark)
    outcome = np.concatenate([s.outcome for s in steps])
    counts = np.bincount(outcome, minlength=len(OUTCOMES))
    assert dict(zip(OUTCOMES, counts.tolist(), strict=True)) == {
        "initialized": res.n_initialized, "updated": res.used, "gated": res.rejected_gate,
        "geometry": res.rejected_geometry}
    nis = np.concatenate([s.nis for s in steps])
    assert np.array_equal(nis[outcome == OUTCOMES.index("updated")], res.nis)
    # the state after the last step of each landmark is the final map
    last = steps[-1]
    ok = np.isfinite(last.means[:, 0])
    assert np.array_equal(last.means[ok], res.means[last.ids[ok]])
    assert np.array_equal(last.covs[ok], res.covs[last.ids[ok]])
