"""The diagnosis of a file (experiments.diagnose.report) and its measured model
(experiments.corrections.measured_model), checked against the simulator's injected faults:
each fault alone and all together is found within 3σ and called significant, a clean drive
gives nothing significant and its noise levels within 15 % of the truth."""

import json

import numpy as np
import pytest

from vislam_lib.core.lie import log_se3
from vislam_lib.core.metrics import ate
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data import sim
from vislam_lib.experiments import corrections
from vislam_lib.experiments.diagnose import Diagnosis, diagnose

#: noise of the order of the real data's (pixels ~0.2-0.5 px, twists per step)
NOISE = {"sigma_px": 0.5, "sigma_v": 0.3, "sigma_w": 0.015}
N_STEPS = 400
REPEATED = tuple(range(20, N_STEPS, 13))  # 30 repeated frames
BIAS = (-0.008, 0.006, -0.01)

#: fault -> (Faults, {quantity: its true value as the diagnosis measures it})
CASES = {
    "gyro bias": (sim.Faults(gyro_bias=BIAS), {"gyro_bias": BIAS}),
    "omega rotation": (sim.Faults(omega_rotation=(0.05, -0.04, 0.0)),
                       {"omega_rotation": (0.05, -0.04)}),
    "velocity scale": (sim.Faults(velocity_scale=1.03), {"velocity_scale": (1.03,)}),
    # the velocities sampled at t + a: the model's δt is -a
    "time offset": (sim.Faults(time_offset=0.05), {"time_offset": (-0.05,)}),
    "sample shift": (sim.Faults(time_offset=0.1), {"sample_shift": (-1,)}),
    "disparity offset": (sim.Faults(disparity_offset=0.3), {"disparity_offset": (0.3,)}),
    "repeated frames": (sim.Faults(repeated_frames=REPEATED),
                        {"repeated_frames": (len(REPEATED),)}),
}
ALL = sim.Faults(gyro_bias=BIAS, velocity_scale=1.03, time_offset=0.1, disparity_offset=0.3,
                 repeated_frames=REPEATED)
ALL_TRUTH = {"gyro_bias": BIAS, "velocity_scale": (1.03,), "sample_shift": (-1,),
             "disparity_offset": (0.3,), "repeated_frames": (len(REPEATED),)}


def _drive(faults=None, seed=11):
    return sim.simulate(n_steps=N_STEPS, seed=seed, faults=faults, **NOISE)


@pytest.fixture(scope="module")
def clean():
    ds = _drive()
    return ds, diagnose(ds)


@pytest.fixture(scope="module")
def faulty():
    ds = _drive(ALL)
    return ds, diagnose(ds)


def _check_found(d: Diagnosis, truth: dict):
    for name, value in truth.items():
        q = d.quantities()[name]
        assert q.significant, (name, q)
        err = np.abs(np.array(q.value) - value)
        if name in ("sample_shift", "repeated_frames"):  # integers: exact
            assert np.all(err == 0), (name, q.value, value)
        else:
            assert np.all(err <= 3 * np.array(q.sigma)), (name, q.value, q.sigma, value)


@pytest.mark.parametrize("fault", list(CASES))
def test_each_fault_alone_is_found_and_nothing_else(fault):
    faults, truth = CASES[fault]
    d = diagnose(_drive(faults))
    _check_found(d, truth)
    assert set(d.significant()) == set(truth), d.significant()


def test_a_residual_extrinsic_rotation_is_found():
    """The stored extrinsic rotated on the IMU side by exp(e^): the camera's motion is rotated
    from the velocities' by e, found as the model's R_e = exp(-e^) (pitch and yaw)."""
    from vislam_lib.core.lie import exp_so3, make_pose

    ds = _drive()
    e = np.array([0.0, 0.02, -0.03])
    ds.imu_T_cam = make_pose(exp_so3(e), np.zeros(3)) @ ds.imu_T_cam
    d = diagnose(ds)
    _check_found(d, {"extrinsic_rotation": -e[1:]})
    assert d.significant() == ["extrinsic_rotation"]


def test_a_flipped_extrinsic_is_read_flipped_and_leaves_nothing(tmp_path):
    """Faults(flip_extrinsic) as the real 03 stores it: the loader's check reads it flipped,
    and the diagnosis then finds nothing left."""
    from vislam_lib.data import load, save

    path = save(tmp_path / "flip.npz", sim.simulate(n_steps=N_STEPS, seed=11,
                                                    flip_extrinsic=True, **NOISE))
    d = diagnose(load(path, quiet=True))
    assert d.extrinsic["choice"] == "flip" and d.significant() == []


def test_all_faults_together_are_found(faulty):
    _, d = faulty
    _check_found(d, ALL_TRUTH)
    assert set(d.significant()) == set(ALL_TRUTH), d.significant()
    assert d.repeated_steps == list(REPEATED)


def test_a_clean_drive_has_nothing_significant_and_its_noise_measured(clean):
    _, d = clean
    assert d.significant() == [], "\n".join(d.table())
    for name, truth in (("sigma_px", NOISE["sigma_px"]), ("sigma_px_gate", NOISE["sigma_px"]),
                        ("sigma_v", NOISE["sigma_v"]),
                        ("sigma_w", NOISE["sigma_w"])):
        value = np.array(d.quantities()[name].value)
        assert np.all(np.abs(value / truth - 1) < 0.15), (name, value, truth)


def test_noise_is_measured_at_other_levels():
    """The noise estimates follow the truth, not a constant: other levels, each within 3σ
    and 15 % of its truth."""
    truth = {"sigma_px": 1.0, "sigma_v": 0.6, "sigma_w": 0.05}
    d = diagnose(sim.simulate(n_steps=N_STEPS, seed=13, **truth))
    assert d.significant() == []
    for name, value in truth.items():
        q = d.quantities()[name]
        err = np.abs(np.array(q.value) - value)
        assert np.all(err < 3 * np.array(q.sigma)), (name, q)
        assert np.all(err < 0.15 * value), (name, q)


def test_heavy_tailed_pixels_get_a_wider_gate_scale():
    """Student-t pixel noise (3 dof, scale 0.3 px): the median scale is the core's, the gate's
    scale is wider, and the Gaussian filter takes the latter, a robust one the former. Wrong
    associations (2 %) count for neither."""
    ds = sim.simulate(n_steps=N_STEPS, seed=11, sigma_px=0.0, sigma_v=0.3, sigma_w=0.015)
    ds.obs_z = ds.obs_z + 0.3 * np.random.default_rng(0).standard_t(3, size=ds.obs_z.shape)
    d = diagnose(ds)
    assert d.sigma_px_gate.value[0] > 1.25 * d.sigma_px.value[0]
    assert corrections.heavy_tailed(d)
    corr, chosen = corrections.measured_model(d)  # heavy tails: a Student-t update, core scale
    assert chosen.robust == "student-t" and chosen.sigma_px == d.sigma_px.value[0]
    assert any("heavy-tailed" in line for line in corr.applied)
    _, cfg = corrections.measured_model(d, robust=None)
    assert cfg.sigma_px == d.sigma_px_gate.value[0] and cfg.robust is None
    d = diagnose(sim.simulate(n_steps=N_STEPS, seed=11, outlier_rate=0.02, **NOISE))
    assert d.significant() == [] and not corrections.heavy_tailed(d)
    assert corrections.measured_model(d)[1].robust is None
    for q in (d.sigma_px, d.sigma_px_gate):
        assert abs(q.value[0] / NOISE["sigma_px"] - 1) < 0.15, q


def test_a_drifting_bias_is_called_drifting():
    """A bias that changes by 0.02 rad/s over the drive (a ramp added to ω_z) is seen to drift;
    the constant bias of the clean and faulty drives is not."""
    ds = _drive()
    ramp = np.linspace(-0.01, 0.01, ds.n_steps)
    ds.angular_velocity[:, 2] += ramp
    d = diagnose(ds)
    assert d.gyro_bias_drift.significant, d.gyro_bias_drift
    assert abs(d.gyro_bias_drift.value[2] - 0.015) < 3 * d.gyro_bias_drift.sigma[2] + 0.005
    _, cfg = corrections.measured_model(d)
    assert cfg.gyro_bias and cfg.bias_walk > 0


def test_json_round_trip(faulty):
    _, d = faulty
    back = Diagnosis.from_json(d.to_json())
    assert back == d
    assert json.loads(back.to_json()) == json.loads(d.to_json())
    with pytest.raises(ValueError, match="gyro_bias"):
        bad = json.loads(d.to_json())
        del bad["gyro_bias"]
        Diagnosis.from_json(json.dumps(bad))


def test_table_has_one_line_per_quantity(faulty):
    _, d = faulty
    lines = d.table()
    for name, q in d.quantities().items():
        row = [ln for ln in lines if ln.startswith(name + " ")]
        assert len(row) == 1, name
        assert ("not significant" not in row[0]) == q.significant or name in Diagnosis.NOISE


def test_measured_model_applies_only_what_is_significant(clean, faulty):
    _, d0 = clean
    corr0, cfg0 = corrections.measured_model(d0)
    assert not corr0.any and corr0.applied == []
    assert not cfg0.gyro_bias
    assert cfg0.sigma_px == pytest.approx(d0.sigma_px_gate.value[0])
    assert cfg0.sigma_px == pytest.approx(d0.sigma_px.value[0], rel=0.15)

    ds, d = faulty
    corr, cfg = corrections.measured_model(d)
    assert len(corr.applied) == 5, corr.applied  # shift, bias, scale, repeated, disparity
    assert corr.model.sample_shift == -1
    assert corr.repeated == "drop"  # the simulator's repeated frames are stale images
    assert d.repeated_motion.value[0] == pytest.approx(1.0, abs=0.1)
    assert corr.disparity_offset == pytest.approx(d.disparity_offset.value[0])
    assert cfg.gyro_bias and cfg.bias_prior_std == pytest.approx(
        np.sqrt(np.mean(np.square(d.gyro_bias.sigma))))
    # the corrected twists are closer to the truth than the raw ones (away from repeats)
    fixed = corr.apply(ds)
    truth = log_se3(np.linalg.inv(ds.gt_poses[:-1]) @ ds.gt_poses[1:]) / ds.tau[:, None]
    moving = np.ones(ds.n_steps - 1, bool)
    moving[np.array(REPEATED) - 1] = False
    moving[np.array(REPEATED)] = False
    raw_err = np.median(np.abs(ds.twists[:-1] - truth)[moving], axis=0)
    fix_err = np.median(np.abs(fixed.twists[:-1] - truth)[moving], axis=0)
    assert np.all(fix_err[[0, 3, 4, 5]] < raw_err[[0, 3, 4, 5]]), (raw_err, fix_err)


def test_measured_model_beats_the_reports_model_on_a_faulty_drive(faulty):
    ds, d = faulty
    corr, cfg = corrections.measured_model(d)
    best = run_slam(corr.apply(ds), cfg)
    base = run_slam(ds, SlamConfig(sigma_px=NOISE["sigma_px"]))
    assert ate(best.poses, ds.gt_poses).rmse < 0.5 * ate(base.poses, ds.gt_poses).rmse


def test_correct_course_data_takes_explicit_values(clean):
    ds, _ = clean
    with pytest.raises(TypeError):
        corrections.correct_course_data(ds)  # no file's constants as defaults
    same = corrections.correct_course_data(ds, model=corrections.MotionModel(),
                                           disparity_offset=0.0, repeated="keep")
    np.testing.assert_array_equal(same.twists[:-1], ds.twists[:-1])
    np.testing.assert_array_equal(same.obs_z, ds.obs_z)


def test_the_simulator_repeats_frames_exactly():
    ds = _drive(sim.Faults(repeated_frames=(5, 6)))
    rep = corrections.repeated_steps(ds)
    assert np.flatnonzero(rep).tolist() == [5, 6]
    with pytest.raises(ValueError, match="repeated_frames"):
        sim.simulate(n_steps=30, seed=1, faults=sim.Faults(repeated_frames=(0,)))


def test_the_real_03_diagnosis(real_03_path):
    """On the course's real 03 (skipped without it): the findings of CONTRIBUTING.md §7,
    measured by the diagnosis itself."""
    from vislam_lib.data import load

    d = diagnose(load(real_03_path, quiet=True))
    assert d.extrinsic["choice"] == "flip"
    assert 150 <= len(d.repeated_steps) <= 155 and d.repeated_still
    assert d.sample_shift.significant and d.sample_shift.value == [1.0]
    assert d.gyro_bias.significant and all(-0.015 < b < -0.005 for b in d.gyro_bias.value)
    assert d.disparity_offset.significant and 0.3 < d.disparity_offset.value[0] < 0.6
    corr, cfg = corrections.measured_model(d)
    assert corr.hold_repeated and cfg.gyro_bias
