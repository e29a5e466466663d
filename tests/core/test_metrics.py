"""ATE, RPE, KITTI segments, association, NEES/NIS and the χ² bands (cross-checked with evo);
the truncated χ² density, the map RMSE, the real-data figures, and the package's exports."""

import copy
import json

import numpy as np
import pytest

from vislam_lib.cli import main
from vislam_lib.core import metrics as M
from vislam_lib.core.lie import exp_se3, exp_so3, make_pose
from vislam_lib.data.trajio import write_kitti, write_tum


# ---------------------------------------------------------------- trajectories
def drive(rng, T=400, speed=1.0):
    """A smooth random drive: body twists integrated with exp, world_T_body (T, 4, 4)."""
    k = np.arange(T - 1)
    u = np.zeros((T - 1, 6))
    u[:, 0] = speed * (1.0 + 0.3 * np.sin(k / 20 + rng.uniform(0, 6)))
    u[:, 5] = 0.06 * np.sin(k / 37 + rng.uniform(0, 6))
    u[:, 3:5] = 0.005 * rng.standard_normal((T - 1, 2))
    steps = exp_se3(u)
    poses = [np.eye(4)]
    for S in steps:
        poses.append(poses[-1] @ S)
    return np.array(poses)


def noisy(rng, gt, sp=0.05, sr=0.01, drift=0.002):
    """gt with per-pose noise and a slow rotational drift of the odometry."""
    T = len(gt)
    est = gt @ exp_se3(np.concatenate([sp * rng.standard_normal((T, 3)),
                                       sr * rng.standard_normal((T, 3))], axis=1))
    yaw = exp_so3(np.outer(np.arange(T) * drift / T, [0, 0, 1.0]))
    est[:, :3, :3] = yaw @ est[:, :3, :3]
    est[:, :3, 3] = np.einsum("tij,tj->ti", yaw, est[:, :3, 3])
    return est


def random_pose(rng, scale=10.0):
    return make_pose(exp_so3(rng.standard_normal(3)), scale * rng.standard_normal(3))


def transform(G, poses, s=1.0):
    """``s``-scaled rigid motion of a trajectory: rotations G R, positions s R_G p + t_G."""
    out = G @ poses
    out[:, :3, 3] = s * poses[:, :3, 3] @ G[:3, :3].T + G[:3, 3]
    return out


# ---------------------------------------------------------------- Umeyama and ATE
@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_recovers_known_similarity(rng, with_scale):
    src = rng.standard_normal((50, 3)) * 10
    R = exp_so3(rng.standard_normal(3))
    t, s = rng.standard_normal(3) * 5, (2.7 if with_scale else 1.0)
    dst = s * src @ R.T + t
    R_hat, t_hat, s_hat = M.umeyama(src, dst, with_scale=with_scale)
    np.testing.assert_allclose(R_hat, R, atol=1e-12)
    np.testing.assert_allclose(t_hat, t, atol=1e-11)
    assert s_hat == pytest.approx(s, abs=1e-12)
    assert np.linalg.det(R_hat) == pytest.approx(1.0)


def test_umeyama_degenerate_and_shapes(rng):
    line = np.outer(np.arange(10.0), [1, 2, 3])
    with pytest.raises(M.MetricsError, match="degenerate"):
        M.umeyama(line, line + 1)
    with pytest.raises(M.MetricsError, match=r"two \(N, 3\) arrays"):
        M.umeyama(np.zeros((5, 3)), np.zeros((4, 3)))


def test_ate_is_zero_after_rigid_and_similarity_motion(rng):
    gt = drive(rng)
    rigid = transform(random_pose(rng), gt)
    r = M.ate(rigid, gt, "se3")
    assert r.rmse < 1e-9 and r.max < 1e-9 and r.errors.shape == (len(gt),)
    assert M.ate(rigid, gt, "none").rmse > 1.0  # unaligned, the motion shows
    sim = transform(random_pose(rng), gt, s=0.37)
    assert M.ate(sim, gt, "se3").rmse > 1.0  # a rigid alignment cannot undo a scale
    r = M.ate(sim, gt, "sim3")
    assert r.rmse < 1e-9 and r.s == pytest.approx(1 / 0.37)
    np.testing.assert_allclose(M.align_trajectory(sim, gt, "sim3")[0], gt, atol=1e-9)


def test_ate_stats_and_errors(rng):
    gt = drive(rng, T=50)
    est = gt.copy()
    est[:, 0, 3] += np.where(np.arange(50) % 2, 1.0, -1.0)  # ±1 m in x, zero mean
    r = M.ate(est, gt, "none")
    assert [r.rmse, r.mean, r.median, r.max, r.min] == pytest.approx([1.0] * 5, abs=1e-12)
    with pytest.raises(M.MetricsError, match="same number of poses"):
        M.ate(est[:10], gt)
    with pytest.raises(M.MetricsError, match="'se3', 'sim3' or 'none'"):
        M.ate(est, gt, "affine")


# ---------------------------------------------------------------- RPE
def test_rpe_pairs_as_evo():
    line = make_pose(np.eye(3), np.outer(np.arange(11.0), [1, 0, 0]))  # 1 m per frame
    assert M.rpe_pairs(line, 3, "frames").tolist() == [[0, 3], [3, 6], [6, 9]]
    assert M.rpe_pairs(line, 2.5, "meters").tolist() == [[0, 3], [3, 6], [6, 9]]
    assert M.rpe_pairs(line, 2.0, "m").tolist() == [[0, 2], [2, 4], [4, 6], [6, 8], [8, 10]]
    with pytest.raises(M.MetricsError, match="positive integer"):
        M.rpe_pairs(line, 1.5, "frames")
    with pytest.raises(M.MetricsError, match="no pair"):
        M.rpe(line, line, 50.0, "meters")


@pytest.mark.parametrize("delta, unit", [(1, "frames"), (10, "frames"), (20.0, "meters")])
def test_rpe_invariant_to_global_rigid_motion(rng, delta, unit):
    gt = drive(rng)
    est = noisy(rng, gt)
    r0 = M.rpe(est, gt, delta, unit)
    r1 = M.rpe(transform(random_pose(rng), est), gt, delta, unit)
    r2 = M.rpe(est, transform(random_pose(rng), gt), delta, unit, pairs_from="gt")
    assert r0.trans.rmse > 0.01 and r0.rot.rmse > 0.1
    np.testing.assert_array_equal(r1.pairs, r0.pairs)
    np.testing.assert_allclose(r1.trans.errors, r0.trans.errors, atol=1e-10)
    np.testing.assert_allclose(r1.rot.errors, r0.rot.errors, atol=1e-8)
    assert r2.trans.rmse == pytest.approx(M.rpe(est, gt, delta, unit, pairs_from="gt").trans.rmse)
    assert M.rpe(gt, gt, delta, unit).trans.max < 1e-12


def test_rpe_sim3_removes_scale(rng):
    gt = drive(rng)
    scaled = transform(np.eye(4), gt, s=2.0)
    assert M.rpe(scaled, gt, 10).trans.rmse > 1.0
    assert M.rpe(scaled, gt, 10, align="sim3").trans.rmse < 1e-9


# ---------------------------------------------------------------- KITTI
def _kitti_devkit(est, gt, lengths=M.KITTI_LENGTHS, step_size=10):
    """A line-by-line transliteration of the devkit's calcSequenceErrors (float64)."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + np.linalg.norm(gt[i - 1][:3, 3] - gt[i][:3, 3]))
    t_errs, r_errs = [], []
    for first in range(0, len(gt), step_size):
        for length in lengths:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), -1)
            if last == -1:
                continue
            d_gt = np.linalg.inv(gt[first]) @ gt[last]
            d_res = np.linalg.inv(est[first]) @ est[last]
            E = np.linalg.inv(d_res) @ d_gt
            a, b, c = E[0, 0], E[1, 1], E[2, 2]
            r_errs.append(np.arccos(max(min(0.5 * (a + b + c - 1.0), 1.0), -1.0)) / length)
            t_errs.append(np.linalg.norm(E[:3, 3]) / length)
    return 100 * np.mean(t_errs), np.degrees(np.mean(r_errs)), len(t_errs)


def test_kitti_segments_match_devkit(rng):
    gt = drive(rng, T=1200, speed=1.0)
    est = noisy(rng, gt, drift=0.05)
    k = M.kitti_segment_errors(est, gt)
    t_ref, r_ref, n_ref = _kitti_devkit(est, gt)
    assert k.n_segments == n_ref > 100
    assert k.t_err_pct == pytest.approx(t_ref, rel=1e-12)
    assert k.r_err_deg_per_m == pytest.approx(r_ref, rel=1e-9)
    assert sorted(k.per_length) == [100.0 * i for i in range(1, 9)]
    assert sum(v[2] for v in k.per_length.values()) == k.n_segments
    assert M.kitti_segment_errors(gt, gt).t_err_pct < 1e-12
    short = M.kitti_segment_errors(est[:50], gt[:50])
    assert short.n_segments == 0 and np.isnan(short.t_err_pct)
    assert short.as_dict()["t_err_pct"] is None  # valid JSON, no NaN


# ---------------------------------------------------------------- association
def test_associate_matches_evo_rules():
    t_gt = np.arange(10) * 0.1
    t_est = t_gt[[1, 2, 3, 5, 8]] + [0.004, -0.006, 0.02, 0.0, 0.009]
    i_gt, i_est = M.associate(t_gt, t_est, 0.01)
    assert i_gt.tolist() == [1, 2, 5, 8] and i_est.tolist() == [0, 1, 3, 4]
    with pytest.raises(M.MetricsError, match="no time stamps match"):
        M.associate(t_gt, t_gt + 5.0)


def test_associate_against_evo(rng):
    sync = pytest.importorskip("evo.core.sync", reason="evo is not installed")
    t_gt = np.cumsum(rng.uniform(0.04, 0.06, 300))
    t_est = np.sort(rng.choice(t_gt, 200, replace=False) + rng.uniform(-0.015, 0.015, 200))
    for a, b in ((t_gt, t_est), (t_est, t_gt), (t_gt, t_gt[:300] + 0.003)):
        second_longer = len(b) > len(a)
        short, long_ = (a, b) if second_longer else (b, a)
        m_short, m_long = sync.matching_time_indices(short, long_, 0.01)
        ref = (m_short, m_long) if second_longer else (m_long, m_short)
        ours = M.associate(a, b, 0.01)
        assert [x.tolist() for x in ours] == [list(ref[0]), list(ref[1])]


# ---------------------------------------------------------------- NEES / NIS
def _random_spd(rng, n, size=()):
    A = rng.standard_normal(size + (n, n))
    return A @ np.swapaxes(A, -1, -2) / n + 0.1 * np.eye(n)


def test_nees_of_right_perturbation_samples_is_consistent(rng):
    R, T = 25, 200
    mu = exp_se3(rng.standard_normal((R, T, 6)))
    Sigma = _random_spd(rng, 6, (T,)) * 0.01  # one Σ per step, shared by the runs
    L = np.linalg.cholesky(Sigma)
    delta = np.einsum("tij,rtj->rti", L, rng.standard_normal((R, T, 6)))
    T_true = mu @ exp_se3(delta)  # T = μ exp(δ^), δ ~ N(0, Σ)
    np.testing.assert_allclose(M.pose_error(mu, T_true), delta, atol=1e-9)
    e = M.nees(mu, Sigma, T_true)
    assert e.shape == (R, T)
    direct = np.einsum("rti,tij,rtj->rt", delta, np.linalg.inv(Sigma), delta)
    np.testing.assert_allclose(e, direct, rtol=1e-8)
    per_step = M.anees(e)
    lo, hi = M.nees_band(6, R)
    inside = np.mean((per_step > lo) & (per_step < hi))
    assert 0.9 < inside <= 1.0  # 95% expected
    assert M.anees(e, window=(0, T)) == pytest.approx(6.0, abs=3 * np.sqrt(12 / (R * T)))
    assert M.anees(e, window=slice(10, 20)) == pytest.approx(per_step[10:20].mean())
    # an overconfident filter (Σ four times too small) leaves the band
    assert M.anees(M.nees(mu, Sigma / 4, T_true), window=(0, T)) > hi


def test_nis_and_mahalanobis(rng):
    S = _random_spd(rng, 4, (5000,))
    r = np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.standard_normal((5000, 4)))
    v = M.nis(r, S)
    assert v.mean() == pytest.approx(4.0, abs=3 * np.sqrt(8 / 5000))
    assert np.mean(v > M.nis_gate(4)) == pytest.approx(0.05, abs=0.01)
    # one covariance broadcast over many residuals
    np.testing.assert_allclose(M.mahalanobis_sq(r[:3], S[0]),
                               np.einsum("ni,ij,nj->n", r[:3], np.linalg.inv(S[0]), r[:3]))


def test_covariance_errors(rng):
    S = _random_spd(rng, 6, (3,))
    S[2] = np.diag([1.0, 1, 1, 1, 1, -1e-3])
    with pytest.raises(M.MetricsError, match=r"not positive definite at index \(2,\)"):
        M.mahalanobis_sq(np.ones((3, 6)), S)
    A = np.eye(6)
    A[0, 1] = 0.5
    with pytest.raises(M.MetricsError, match="not symmetric"):
        M.mahalanobis_sq(np.ones(6), A)
    with pytest.raises(M.MetricsError, match=r"\(\.\.\., n, n\)"):
        M.nis(np.ones(4), np.eye(3))


def test_chi2_bands():
    np.testing.assert_allclose(M.nees_band(6, 25), [4.72, 7.43], atol=0.005)
    np.testing.assert_allclose(M.nees_band(6, 1), [1.237, 14.449], atol=0.001)
    assert M.nis_gate(4) == pytest.approx(9.488, abs=5e-4)
    assert M.nis_gate(4, 0.99) == pytest.approx(13.277, abs=5e-4)
    assert M.GATE_CHI2_4 == M.nis_gate(4, 0.95)  # the constant is the 95% gate, to the last bit
    with pytest.raises(M.MetricsError):
        M.nees_band(6, 0)


def test_truncated_chi2_pdf_integrates_to_one():
    from scipy.stats import chi2

    g = M.nis_gate(4)
    x = np.linspace(0, g, 20001)
    y = M.truncated_chi2_pdf(x, 4, g)
    assert np.trapezoid(y, x) == pytest.approx(1.0, abs=1e-6)
    assert M.truncated_chi2_pdf(np.array([g + 1]), 4, g)[0] == 0
    np.testing.assert_allclose(M.truncated_chi2_pdf(x[:5], 4), chi2.pdf(x[:5], 4))


# ---------------------------------------------------------------- maps and real-data figures
def test_map_rmse_over_the_estimated_landmarks():
    gt = np.zeros((4, 3))
    est = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [np.nan] * 3, [1.0, 0.0, 0.0]])
    assert M.map_rmse(est, gt) == pytest.approx(np.sqrt(26.0 / 3))
    assert M.map_rmse(est, gt, mask=np.array([False, True, False, True])) == \
        pytest.approx(np.sqrt(0.5))
    assert np.isnan(M.map_rmse(np.full((2, 3), np.nan), gt[:2]))


def test_real_data_figures_of_a_run():
    from types import SimpleNamespace

    poses = np.broadcast_to(np.eye(4), (5, 4, 4)).copy()
    poses[:, 0, 3] = np.arange(5.0)
    poses[:, 2, 3] = [0.0, 1.0, -2.0, 0.5, 3.0]
    run = SimpleNamespace(stats={"accepted": 90, "rejected_gate": 10}, nis=np.array([3.0, 5.0]),
                          poses=poses, reprojection=np.array([0.1, 0.4, 0.2]))
    got = M.real_data_figures(run)
    assert got == {"mean_nis": 4.0, "gate_accept_share": 0.9, "altitude_range_m": 5.0,
                   "median_reprojection_px": 0.2}
    assert got["altitude_range_m"] == M.altitude_ranges(poses)[0]
    none = SimpleNamespace(stats={"accepted": 0, "rejected_gate": 0}, nis=np.zeros(0),
                           poses=poses, reprojection=np.zeros(0))
    assert all(np.isnan(v) for k, v in M.real_data_figures(none).items()
               if k != "altitude_range_m")


# ---------------------------------------------------------------- the package
def test_every_name_of_the_parts_is_exported():
    from vislam_lib.core.metrics import checks, consistency, maps, trajectory

    for part in (checks, trajectory, consistency, maps):
        for name in part.__all__:
            assert name in M.__all__ and getattr(M, name) is getattr(part, name), name
    assert sorted(M.__all__) == sorted(set().union(*(p.__all__ for p in (
        checks, trajectory, consistency, maps))))
    with pytest.raises(M.MetricsError, match=r"est: expected poses of shape \(T, 4, 4\)"):
        M.check_poses(np.eye(4), "est")
    with pytest.raises(M.MetricsError, match="finite"):
        M.check_poses(np.full((2, 4, 4), np.nan), "gt")


# ---------------------------------------------------------------- cross-check with evo
@pytest.fixture(scope="module")
def evo_files(tmp_path_factory):
    """gt and est TUM files (est at jittered time stamps, a few poses missing) and evo's
    associated trajectories read from them."""
    pytest.importorskip("evo", reason="evo is not installed (pip install evo) - "
                        "the cross-check against evo_ape/evo_rpe is skipped")
    from evo.core import sync
    from evo.tools import file_interface

    rng = np.random.default_rng(7)
    gt = drive(rng, T=600, speed=1.2)
    est = transform(random_pose(rng), noisy(rng, gt, drift=0.05), s=0.9)
    t_gt = 1.6e9 + np.arange(600) * 0.1
    keep = np.sort(rng.choice(600, 560, replace=False))
    t_est = t_gt[keep] + rng.uniform(-0.004, 0.004, keep.size)
    d = tmp_path_factory.mktemp("evo")
    write_tum(d / "gt.tum", t_gt, gt)
    write_tum(d / "est.tum", t_est, est[keep])
    ref = file_interface.read_tum_trajectory_file(str(d / "gt.tum"))
    e = file_interface.read_tum_trajectory_file(str(d / "est.tum"))
    ref, e = sync.associate_trajectories(ref, e, max_diff=0.01)
    return d, ref, e


def _ours(d, **kw):
    from vislam_lib.data.trajio import read_tum

    e, g = read_tum(d / "est.tum"), read_tum(d / "gt.tum")
    return M.evaluate(e.poses, g.poses, e.times, g.times, **kw)


@pytest.mark.parametrize("align", ["se3", "sim3", "none"])
def test_ate_matches_evo_ape(evo_files, align):
    from evo.core import metrics as em

    d, ref, est = evo_files
    est = copy.deepcopy(est)
    if align != "none":
        est.align(ref, correct_scale=(align == "sim3"))
    ape = em.APE(em.PoseRelation.translation_part)
    ape.process_data((ref, est))
    ours = _ours(d, align=align).ate
    assert ours.errors.size == ape.error.size == 560
    np.testing.assert_allclose(ours.errors, ape.error, atol=1e-6, rtol=0)
    for name in ("rmse", "mean", "median", "max"):
        assert getattr(ours, name) == pytest.approx(ape.get_statistic(em.StatisticsType(name)),
                                                    abs=1e-6)


@pytest.mark.parametrize("delta, unit", [(1, "frames"), (10, "frames"), (15.0, "meters")])
def test_rpe_matches_evo_rpe(evo_files, delta, unit):
    from evo.core import metrics as em

    d, ref, est = evo_files
    ours = _ours(d, align="none", delta=delta, delta_unit=unit).rpe
    eu = em.Unit.frames if unit == "frames" else em.Unit.meters
    for relation, mine in ((em.PoseRelation.translation_part, ours.trans),
                           (em.PoseRelation.rotation_angle_deg, ours.rot)):
        r = em.RPE(relation, delta, eu, all_pairs=False)
        r.process_data((ref, est))
        assert ours.pairs[:, 1].tolist() == r.delta_ids  # the same pairs
        np.testing.assert_allclose(mine.errors, r.error, atol=1e-6, rtol=0)
        assert mine.rmse == pytest.approx(r.get_statistic(em.StatisticsType.rmse), abs=1e-6)


def test_kitti_files_match_evo(evo_files, tmp_path, capsys):
    from evo.core import metrics as em
    from evo.tools import file_interface

    _, ref, est = evo_files
    write_kitti(tmp_path / "gt.kitti", np.array(ref.poses_se3))
    write_kitti(tmp_path / "est.kitti", np.array(est.poses_se3))
    r = file_interface.read_kitti_poses_file(str(tmp_path / "gt.kitti"))
    e = file_interface.read_kitti_poses_file(str(tmp_path / "est.kitti"))
    e.align(r, correct_scale=True)
    ape = em.APE(em.PoseRelation.translation_part)
    ape.process_data((r, e))
    assert main(["evaluate", str(tmp_path / "est.kitti"), str(tmp_path / "gt.kitti"),
                 "--align", "sim3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["matched_by"] == "index" and out["n_matched"] == 560
    assert out["ate_m"]["rmse"] == pytest.approx(ape.get_statistic(em.StatisticsType.rmse),
                                                 abs=1e-6)


# ---------------------------------------------------------------- CLI
def test_cli_evaluate_json_and_text(evo_files, capsys):
    d = evo_files[0]
    assert main(["evaluate", str(d / "est.tum"), str(d / "gt.tum"), "--delta", "15",
                 "--delta-unit", "meters", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ours = _ours(d, delta=15.0, delta_unit="meters")
    assert out["n_matched"] == 560 and out["matched_by"] == "time"
    assert out["ate_m"]["rmse"] == pytest.approx(ours.ate.rmse, abs=1e-12)
    assert "rpe" not in out  # the RPE is named by its gap
    assert out["rpe_15meters"]["trans_m"]["rmse"] == pytest.approx(ours.rpe.trans.rmse, abs=1e-12)
    assert out["kitti"]["n_segments"] == ours.kitti.n_segments > 0
    assert main(["evaluate", str(d / "est.tum"), str(d / "gt.tum"), "--align", "sim3"]) == 0
    text = capsys.readouterr().out
    assert "ATE (sim3, scale" in text and "KITTI" in text
    assert "RPE rpe_1frames (delta 1 frames" in text


def test_cli_evaluate_bad_files(tmp_path, capsys):
    good = tmp_path / "gt.tum"
    write_tum(good, np.arange(5.0), np.stack([np.eye(4)] * 5))
    bad = tmp_path / "est.tum"
    bad.write_text("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 1\n")
    assert main(["evaluate", str(bad), str(good)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "est.tum, line 2: expected 8 numbers" in err[0]
    assert main(["evaluate", str(tmp_path / "nope.tum"), str(good)]) == 2
    assert "no such trajectory file" in capsys.readouterr().err
    k1, k2 = tmp_path / "a.kitti", tmp_path / "b.kitti"
    write_kitti(k1, np.stack([np.eye(4)] * 5))
    write_kitti(k2, np.stack([np.eye(4)] * 4))
    assert main(["evaluate", str(k1), str(k2)]) == 2
    assert "same length; got 5 and 4" in capsys.readouterr().err


def test_evaluate_by_index_equals_by_time(rng):
    gt = drive(rng, T=300)
    est = noisy(rng, gt)
    t = np.arange(300) * 0.1
    a = M.evaluate(est, gt, t, t, delta=5)
    b = M.evaluate(est, gt, delta=5)
    assert a.matched_by == "time" and b.matched_by == "index"
    assert a.ate.rmse == b.ate.rmse and a.rpe.trans.rmse == b.rpe.trans.rmse
