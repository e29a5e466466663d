"""The simulator: its model holds exactly (motion, pixel and velocity noise), its datasets
look like the course's (density, track lengths, a flat urban drive), and it is deterministic."""

import numpy as np
import pytest

from vislam_lib import cli
from vislam_lib.core.camera import observe
from vislam_lib.core.lie import exp_se3, exp_so3, inv_se3
from vislam_lib.data import FLIP, load, sim, trajio
from vislam_lib.data.sim import Faults, simulate


@pytest.fixture(scope="module")
def ds():
    return simulate(n_steps=300, seed=4)


@pytest.fixture(scope="module")
def quiet():
    """Same drive as ``ds`` with every noise off."""
    return simulate(n_steps=300, seed=4, sigma_px=0.0, sigma_v=0.0, sigma_w=0.0)


def reprojection_residuals(d):
    res = [d.observations_at(t)[1] - observe(d.K_s, d.cam_T_imu, d.gt_poses[t],
                                             d.gt_landmarks[d.observations_at(t)[0]]).z
           for t in range(d.n_steps)]
    return np.concatenate(res)


def true_twists(d):
    return sim.twists_from_poses(d.gt_poses, d.time_stamps)[:-1]


def test_noise_free_velocities_integrate_to_ground_truth(quiet):
    T = quiet.gt_poses[0]
    worst = 0.0
    for k in range(quiet.n_steps - 1):
        T = T @ exp_se3(quiet.tau[k] * quiet.twists[k])
        worst = max(worst, np.abs(T - quiet.gt_poses[k + 1]).max())
    assert worst < 1e-9


def test_pixel_noise_matches_sigma_px(ds, quiet):
    r = reprojection_residuals(ds)
    assert r.shape == (ds.n_observations, 4)
    np.testing.assert_allclose(r.std(axis=0), ds.meta["sigma_px"], rtol=0.1)
    assert np.abs(r.mean(axis=0)).max() < 0.05
    assert np.abs(reprojection_residuals(quiet)).max() < 1e-3  # float32 storage only
    noisy = simulate(n_steps=150, seed=4, sigma_px=2.5)
    np.testing.assert_allclose(reprojection_residuals(noisy).std(axis=0), 2.5, rtol=0.1)


def test_velocity_noise_matches_sigma_v_and_sigma_w(ds, quiet):
    u = true_twists(ds)
    np.testing.assert_allclose(u, quiet.twists[:-1], atol=1e-6)
    dv = ds.linear_velocity[:-1] - u[:, :3]
    dw = ds.angular_velocity[:-1] - u[:, 3:]
    np.testing.assert_allclose(dv.std(axis=0), sim.DEFAULT_SIGMA_V, rtol=0.15)
    np.testing.assert_allclose(dw.std(axis=0), sim.DEFAULT_SIGMA_W, rtol=0.15)
    tau = 0.1
    np.testing.assert_allclose(ds.meta["W_diag"], [tau**2 * sim.DEFAULT_SIGMA_V**2] * 3
                               + [tau**2 * sim.DEFAULT_SIGMA_W**2] * 3, rtol=0.01)


def test_urban_drive_is_kitti_like(ds):
    sim_long = simulate(n_steps=1000, seed=4, sigma_v=0, sigma_w=0)
    tau = sim_long.tau
    assert np.abs(tau - 0.1).max() <= 0.0021 and sim_long.time_stamps[0] > 1.4e9
    speed = sim_long.linear_velocity[:, 0]
    assert 8.0 < speed.mean() < 12.0 and speed.min() > 3.0
    assert np.abs(sim_long.linear_velocity[:, 1:]).max() < 1e-6  # moves along its x axis
    R = sim_long.gt_poses[:, :3, :3]
    z_axis_tilt = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
    assert z_axis_tilt.max() < 2.0  # nearly flat
    z = sim_long.gt_poses[:, 2, 3]
    assert z.max() - z.min() < 5.0
    heading = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    turn = heading[60:] - heading[:-60]  # over 6 s
    assert turn.max() > 1.2 and turn.min() < -1.2  # left and right turns of ~90°
    wz = sim_long.angular_velocity[:, 2]
    assert np.mean(np.abs(wz) < 0.05) > 0.4  # straight stretches


def test_dataset_statistics_like_the_course(ds):
    per_step = ds.observations_per_step
    seen = ds.observations_per_landmark
    assert 60 <= per_step.mean() <= 110 and np.percentile(per_step, 5) >= 50
    assert per_step.max() <= 140
    assert seen.min() >= 5 and 8 <= np.median(seen) <= 15 and np.percentile(seen, 90) <= 30
    # each landmark is one track: seen at consecutive steps, never again
    order = np.lexsort((ds.obs_step, ds.obs_landmark))
    lm, st = ds.obs_landmark[order], ds.obs_step[order]
    same = lm[1:] == lm[:-1]
    assert (np.diff(st)[same] == 1).all()
    # numbered by first observation
    first = np.full(ds.n_landmarks, ds.n_steps)
    np.minimum.at(first, ds.obs_landmark, ds.obs_step)
    assert (np.diff(first) >= 0).all()


def test_observations_are_visible(quiet):
    W, H = sim.IMAGE_SIZE
    z = quiet.obs_z
    assert (z[:, [0, 2]] >= -1e-3).all() and (z[:, [0, 2]] < W + 1e-3).all()
    assert (z[:, [1, 3]] >= -1e-3).all() and (z[:, [1, 3]] < H + 1e-3).all()
    depth = quiet.K[0, 0] * quiet.b / (z[:, 0] - z[:, 2])
    assert depth.min() >= 1.5 - 1e-3 and depth.max() <= 60 + 1e-2
    # landmarks are off the road
    d = np.linalg.norm(quiet.gt_landmarks[:, None, :2] - quiet.gt_poses[None, ::5, :2, 3], axis=2)
    assert d.min() >= 3.0 - 0.5


def test_calibration_is_kitti360_like(ds):
    np.testing.assert_allclose(ds.K, [[552.554261, 0, 682.049453], [0, 552.554261, 238.769549],
                                      [0, 0, 1]])
    assert ds.b == 0.6
    E = ds.imu_T_cam
    np.testing.assert_allclose(E[:3, 3], [1.575, -0.004, 0.65])
    R = E[:3, :3]
    assert R[:, 2] @ [1, 0, 0] > 0.99  # optical axis along IMU x
    assert R[:, 0] @ [0, -1, 0] > 0.99 and R[:, 1] @ [0, 0, -1] > 0.99
    assert 4 < np.degrees(np.arcsin(-R[2, 2])) < 7  # tilted ~5.7° down


def test_outliers_are_recorded_and_gross(ds):
    d = simulate(n_steps=150, seed=4, outlier_rate=0.1)
    assert d.gt_outlier.shape == (d.n_observations,)
    assert 0.08 < d.gt_outlier.mean() < 0.12
    err = np.linalg.norm(reprojection_residuals(d), axis=1)
    assert np.median(err[d.gt_outlier]) > 30 and np.percentile(err[~d.gt_outlier], 99) < 6
    assert (d.obs_z[d.gt_outlier, 0] - d.obs_z[d.gt_outlier, 2] > 0).mean() > 0.99
    assert not ds.gt_outlier.any()


def test_flip_extrinsic_stores_the_flipped_matrix(ds):
    f = simulate(n_steps=300, seed=4, flip_extrinsic=True)
    np.testing.assert_allclose(f.imu_T_cam, FLIP @ ds.imu_T_cam)
    np.testing.assert_allclose(f.meta["true_imu_T_cam"], ds.imu_T_cam, atol=1e-12)
    np.testing.assert_array_equal(f.obs_z, ds.obs_z)
    assert f.meta["flip_extrinsic"] is True


def test_faults(quiet):
    u = true_twists(quiet)
    bias = (0.01, -0.02, 0.003)
    f = simulate(n_steps=300, seed=4, sigma_px=0.0, sigma_v=0.0, sigma_w=0.0,
                 faults=Faults(gyro_bias=bias, velocity_scale=1.05))
    np.testing.assert_allclose(f.angular_velocity[:-1] - u[:, 3:], np.broadcast_to(bias, u[:, 3:]
                                                                                   .shape),
                               atol=1e-6)
    np.testing.assert_allclose(f.linear_velocity[:-1], 1.05 * u[:, :3], atol=1e-5)
    r = np.array([0.0, 0.02, 0.0])
    g = simulate(n_steps=300, seed=4, sigma_px=0.0, sigma_v=0.0, sigma_w=0.0,
                 faults=Faults(omega_rotation=tuple(r)))
    np.testing.assert_allclose(g.angular_velocity[:-1], u[:, 3:] @ exp_so3(r).T, atol=1e-6)
    h = simulate(n_steps=300, seed=4, sigma_px=0.0, sigma_v=0.0, sigma_w=0.0,
                 faults=Faults(time_offset=0.05))
    np.testing.assert_allclose(h.linear_velocity[1:-2, 0],
                               0.5 * (quiet.twists[1:-2, 0] + quiet.twists[2:-1, 0]), atol=0.05)
    assert g.meta["faults"]["omega_rotation"] == [0.0, 0.02, 0.0]
    assert f.meta["faults"]["gyro_bias"] == list(bias)
    np.testing.assert_array_equal(f.gt_poses, quiet.gt_poses)


def test_deterministic_for_a_seed(ds):
    again = simulate(n_steps=300, seed=4)
    for key in ("obs_step", "obs_landmark", "obs_z", "linear_velocity", "angular_velocity",
                "gt_poses", "gt_landmarks", "time_stamps"):
        np.testing.assert_array_equal(getattr(again, key), getattr(ds, key))
    other = simulate(n_steps=300, seed=5)
    assert not np.array_equal(other.gt_poses[-1], ds.gt_poses[-1])


def test_trajectory_input_tum_and_kitti(tmp_path, quiet):
    poses, stamps = quiet.gt_poses[:120], quiet.time_stamps[:120]
    tum = tmp_path / "gt.tum"
    trajio.write_trajectory(tum, stamps, poses)
    out = tmp_path / "from_tum.npz"
    assert cli.main(["simulate", "--trajectory", str(tum), "--seed", "1", "--out", str(out),
                     "--sigma-v", "0", "--sigma-w", "0"]) == 0
    d = load(out, extrinsic="raw")
    assert d.n_steps == 120 and d.meta["scenario"] == "trajectory"
    np.testing.assert_allclose(d.time_stamps, stamps, atol=1e-6)
    np.testing.assert_allclose(d.gt_poses, poses, atol=1e-6)
    np.testing.assert_allclose(d.twists[:-1], quiet.twists[:119], atol=1e-5)
    # KITTI odometry poses are of the optical frame: re-expressed in the IMU convention
    C = np.eye(4)
    C[:3, :3] = [[0.0, -1, 0], [0, 0, -1], [1, 0, 0]]  # cam_T_imu: camera axes of IMU ones
    cam_poses = C @ poses @ inv_se3(C)
    kit = tmp_path / "gt.kitti"
    trajio.write_trajectory(kit, None, cam_poses)
    out2 = tmp_path / "from_kitti.npz"
    assert cli.main(["simulate", "--trajectory", str(kit), "--format", "kitti",
                     "--trajectory-frame", "camera", "--out", str(out2)]) == 0
    d2 = load(out2, extrinsic="raw")
    np.testing.assert_allclose(d2.gt_poses, poses, atol=1e-6)
    assert d2.n_observations > 60 * 120
    with pytest.raises(ValueError, match="trajectory must be"):
        simulate(trajectory=np.eye(4))


def test_cli_simulate_is_reproducible(tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for out in (a, b):
        assert cli.main(["simulate", "--scenario", "urban", "--seed", "9", "--steps", "80",
                         "--out", str(out), "--flip-extrinsic", "--outlier-rate", "0.02",
                         "--gyro-bias", "0", "0", "0.001"]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert "80 steps" in capsys.readouterr().out
    d = load(a, extrinsic="raw")
    assert d.meta["seed"] == 9 and d.meta["flip_extrinsic"] and d.gt_outlier.any()
    assert d.meta["faults"]["gyro_bias"] == [0.0, 0.0, 0.001]
    assert cli.main(["simulate", "--scenario", "urban", "--steps", "1", "--out",
                     str(tmp_path / "c.npz")]) == 2


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown scenario"):
        simulate(scenario="moon", n_steps=10)
    with pytest.raises(ValueError, match="outlier_rate"):
        simulate(n_steps=10, outlier_rate=1.5)


def test_too_short_a_drive_gives_a_clear_error():
    with pytest.raises(ValueError, match="no landmark is tracked in 2 steps"):
        simulate(n_steps=2, seed=1)
