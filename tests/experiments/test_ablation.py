"""Lesson 06's ablation (experiments.ablation): the drives it builds (frames repeated while
the car stands still, an older year's file, the bias truth), one change per row, and the
rows against the simulator's truth on a short faulty drive."""

from dataclasses import fields

import numpy as np
import pytest

from vislam_lib.core.lie import inv_se3
from vislam_lib.data import load
from vislam_lib.data.sim import Faults, simulate
from vislam_lib.experiments import ablation as ab
from vislam_lib.experiments import corrections
from vislam_lib.experiments.diagnose import diagnose


@pytest.fixture(scope="module")
def faulty():
    ds = simulate(n_steps=200, seed=4, sigma_px=0.5, sigma_v=0.3, sigma_w=0.015,
                  faults=Faults(gyro_bias=(-0.01, -0.008, -0.012), disparity_offset=0.4))
    return ab.stand_still_repeats(ds, share=0.1, seed=1)


@pytest.fixture(scope="module")
def diag(faulty):
    return diagnose(faulty)


def test_stand_still_repeats_copy_the_frame_and_hold_the_truth(faulty):
    rep = np.array(faulty.meta["stand_still_repeats"])
    assert len(rep) > 10
    for t in rep[:5]:
        a, b = faulty.observations_at(t - 1), faulty.observations_at(t)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])  # the whole frame
        assert np.array_equal(faulty.gt_poses[t], faulty.gt_poses[t - 1])  # the car stood
        assert np.linalg.norm(faulty.linear_velocity[t - 1]) > 5            # the IMU says not
    assert np.all(np.diff(faulty.time_stamps) > 0)
    assert np.array_equal(np.flatnonzero(corrections.repeated_steps(faulty)), rep)


def test_bias_truth_is_computed_from_the_poses():
    b = np.array([0.004, -0.007, 0.011])
    ds = simulate(n_steps=300, seed=2, sigma_w=0.01, faults=Faults(gyro_bias=tuple(b)))
    # the mean of 299 noise draws of 0.01 rad/s: within 4σ = 0.0023
    assert np.abs(ab.bias_truth(ds) - b).max() < 4 * 0.01 / np.sqrt(299)
    assert np.abs(ab.bias_truth(simulate(n_steps=300, seed=2, sigma_w=0.0))).max() < 1e-9


def test_an_older_years_file_loads_with_its_own_key_names(tmp_path):
    K = np.array([[500.0, 0.0, 640.0], [0.0, 500.0, 230.0], [0.0, 0.0, 1.0]])
    ds = simulate(n_steps=40, seed=3, K=K, baseline=0.54)
    path = ab.save_older_year(tmp_path / "old.npz", ds)
    with np.load(path) as f:
        assert {"cam_T_imu", "rotational_velocity"} <= set(f.files)
        assert not {"imu_T_cam", "angular_velocity"} & set(f.files)
        assert np.allclose(f["cam_T_imu"], inv_se3(ds.imu_T_cam))
    back = load(path, extrinsic="raw", quiet=True)
    assert np.allclose(back.K, K) and back.b == 0.54
    assert np.allclose(back.imu_T_cam, ds.imu_T_cam, atol=1e-12)
    assert np.allclose(back.angular_velocity, ds.angular_velocity)
    assert np.abs(back.obs_z - np.maximum(ds.obs_z, 0.0)).max() < 1e-3  # clipped at 0
    assert "sigma_px" not in back.meta and np.allclose(back.gt_poses, ds.gt_poses)


def _changes(a, b) -> set:
    """The fields in which two filters differ."""
    return {f.name for f in fields(a) if not np.array_equal(getattr(a, f.name),
                                                             getattr(b, f.name))}


def test_one_change_per_row(diag):
    steps = ab.ablation_steps(diag)
    labels = [s.label for s in steps]
    assert labels[0] == "raw data, report's filter" and not steps[0].corrections.any
    only = [s for s in steps if s.label.startswith("only: ")]
    assert {s.label for s in only} >= {"only: gyro bias off ω", "only: repeated frames held",
                                      "only: disparity offset"}
    for s in only:  # one fix, the report's filter
        assert len(s.corrections.applied) == 1 and s.config == steps[0].config
    i = labels.index("all data fixes")
    assert steps[i].config == steps[0].config
    tail = steps[i:]
    expected = [{"sigma_px", "sigma_v", "sigma_w"},
                {"gyro_bias", "bias_prior_std", "bias_walk"}, {"robust", "sigma_px"}, {"drop_p"}]
    for a, b, want in zip(tail[:-1], tail[1:], expected, strict=True):  # the pixel model is one
        assert a.corrections is b.corrections and _changes(a.config, b.config) <= want
    # the Student-t row with a fitted pixel model changes the pixel model only
    fitted = ab.ablation_steps(diag, student_t=(0.7, 3.0))
    t = [s for s in fitted if s.config.robust]
    assert _changes(fitted[labels.index("+ bias state")].config, t[0].config) == {
        "robust", "robust_dof", "sigma_px"} and t[0].config.robust_dof == 3.0


def test_rows_against_the_truth(faulty, diag):
    steps = {s.label: s for s in ab.ablation_steps(diag)}
    truth = ab.bias_truth(faulty)
    rows = {k: ab.run_row(faulty, steps[k], truth, faulty.gt_poses)
            for k in ("raw data, report's filter", "only: repeated frames held",
                      "only: gyro bias off ω", "all data fixes", "+ measured noise")}
    raw = rows["raw data, report's filter"]
    assert np.allclose(raw.bias_error, -truth)  # nothing estimated: the error is the bias
    assert np.linalg.norm(rows["only: gyro bias off ω"].bias_error) < 0.2 * np.linalg.norm(truth)
    assert rows["only: repeated frames held"].ate < 0.5 * raw.ate
    assert rows["all data fixes"].ate < raw.ate
    # the report's 2 px pixel noise leaves the NIS far below χ²₄'s; the measured one near it
    assert rows["all data fixes"].mean_nis < 0.6 * rows["all data fixes"].expected_nis
    assert abs(rows["+ measured noise"].mean_nis / rows["+ measured noise"].expected_nis - 1) < 0.1
    text = ab.table(list(rows.values()))
    assert len(text.splitlines()) == 6 and "ATE m" in text


def test_the_student_t_rows_use_the_pixel_model_measured_on_the_drive():
    """On Student-t pixels (ν = 3) the fit finds a heavy tail, and the Student-t row uses
    >= 90 % of the observations with a mean NIS within 5 % of its model's, where the
    Gaussian filter's is far from χ²₄'s."""
    ds = simulate(n_steps=200, seed=5, sigma_px=0.5, pixel_dof=3.0,
                  faults=Faults(gyro_bias=(0.006, -0.004, 0.009)))
    rows = {r.label: r for r in ab.ablation(ds, diagnose(ds))}
    t, g = rows["+ Student-t update"], rows["+ bias state"]
    assert t.accepted >= 0.9, t.accepted
    assert abs(t.mean_nis / t.expected_nis - 1) < 0.05, (t.mean_nis, t.expected_nis)
    # the Gaussian filter misses one of the two: >= 90 % used, or the NIS its law expects
    assert g.accepted < 0.9 or abs(g.mean_nis / g.expected_nis - 1) > 0.15, g
    assert t.expected_nis > 1.1 * g.expected_nis  # the fitted law is heavier than χ²₄
