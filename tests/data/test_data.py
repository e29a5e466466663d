"""The course .npz loader: round trips, every malformed input, old key names, the
extrinsic check, subsampling, and the ``vislam check`` command."""

import zipfile

import numpy as np
import pytest

from vislam_lib import cli, data
from vislam_lib.core.camera import observe
from vislam_lib.core.lie import inv_se3
from vislam_lib.data import FLIP, DataError, DataFileNotFound, check_extrinsic, load, save
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="module")
def sim_ds():
    return simulate(n_steps=150, seed=7, outlier_rate=0.05)


@pytest.fixture(scope="module")
def good_file(tmp_path_factory, sim_ds):
    return save(tmp_path_factory.mktemp("good") / "sim.npz", sim_ds)


def course_arrays(ds):
    """The plain course keys of a dataset, as a student's file would hold them."""
    return {"time_stamps": ds.time_stamps[None, :], "features": ds.features,
            "linear_velocity": ds.linear_velocity.T, "angular_velocity": ds.angular_velocity.T,
            "K": ds.K, "b": np.array(ds.b), "imu_T_cam": ds.imu_T_cam}


def write(path, **arrays):
    np.savez(path, **arrays)
    return path


# ---------------------------------------------------------------- round trip
def test_round_trip_keeps_everything(sim_ds, good_file):
    ds = load(good_file, extrinsic="raw")
    for key in ("time_stamps", "obs_step", "obs_landmark", "obs_z", "linear_velocity",
                "angular_velocity", "K", "imu_T_cam", "gt_poses", "gt_landmarks", "gt_outlier"):
        np.testing.assert_array_equal(getattr(ds, key), getattr(sim_ds, key), err_msg=key)
    assert ds.n_landmarks == sim_ds.n_landmarks and ds.b == sim_ds.b
    assert ds.gt_outlier.sum() > 0
    meta = {k: v for k, v in ds.meta.items() if k != "extrinsic_check"}
    assert meta == sim_ds.meta
    assert ds.meta["extrinsic_check"] == {"choice": "raw", "forced": True}
    assert ds.name == "sim"


def test_sparse_matches_dense(sim_ds, good_file):
    dense = np.load(good_file)["features"]
    assert dense.dtype == np.float32 and dense.shape == (4, sim_ds.n_landmarks, 150)
    np.testing.assert_array_equal(load(good_file, extrinsic="raw").features, dense)
    # observations sorted by step, then landmark
    key = sim_ds.obs_step * sim_ds.n_landmarks + sim_ds.obs_landmark
    assert (np.diff(key) > 0).all()


def test_save_is_bit_for_bit_reproducible(tmp_path, sim_ds):
    a, b = save(tmp_path / "a.npz", sim_ds), save(tmp_path / "b.npz", sim_ds)
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_DEFLATED}


def test_float64_features_round_trip_exactly(tmp_path, sim_ds):
    ds = simulate(n_steps=20, seed=1)
    ds.obs_z = ds.obs_z + 1e-9  # not representable in float32
    out = load(save(tmp_path / "f64.npz", ds, features_dtype="float64"), extrinsic="raw")
    np.testing.assert_array_equal(out.obs_z, ds.obs_z)


def test_course_file_without_ground_truth(tmp_path, sim_ds):
    ds = load(write(tmp_path / "course.npz", **course_arrays(sim_ds)), extrinsic="raw")
    assert ds.gt_poses is None and ds.gt_landmarks is None and ds.gt_outlier is None
    np.testing.assert_array_equal(ds.obs_z, sim_ds.obs_z)
    assert ds.meta == {"extrinsic_check": {"choice": "raw", "forced": True}}


def test_older_key_names(tmp_path, sim_ds):
    arr = course_arrays(sim_ds)
    arr["rotational_velocity"] = arr.pop("angular_velocity")
    arr["cam_T_imu"] = inv_se3(arr.pop("imu_T_cam"))
    ds = load(write(tmp_path / "old.npz", **arr), extrinsic="raw")
    np.testing.assert_allclose(ds.imu_T_cam, sim_ds.imu_T_cam, atol=1e-12)
    np.testing.assert_array_equal(ds.angular_velocity, sim_ds.angular_velocity)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fortran_order_and_any_float_dtype(tmp_path, sim_ds, dtype):
    arr = course_arrays(sim_ds)
    arr["features"] = np.asfortranarray(arr["features"].astype(dtype))
    ds = load(write(tmp_path / "fortran.npz", **arr), extrinsic="raw")
    np.testing.assert_array_equal(ds.obs_z, sim_ds.obs_z)
    np.testing.assert_array_equal(ds.obs_step, sim_ds.obs_step)
    np.testing.assert_array_equal(ds.obs_landmark, sim_ds.obs_landmark)


# ---------------------------------------------------------------- malformed input
BAD = {
    "missing time_stamps": (lambda a: a.pop("time_stamps"), "time_stamps"),
    "missing features": (lambda a: a.pop("features"), "features"),
    "missing angular": (lambda a: a.pop("angular_velocity"), "rotational_velocity"),
    "missing extrinsic": (lambda a: a.pop("imu_T_cam"), "cam_T_imu"),
    "missing b": (lambda a: a.pop("b"), "'b'"),
    "velocity shape": (lambda a: a.update(linear_velocity=a["linear_velocity"][:, :-1]),
                       "shape (3, 150)"),
    "features shape": (lambda a: a.update(features=a["features"][:3]), "shape (4, M, T)"),
    "features T": (lambda a: a.update(features=a["features"][:, :, :-1]), "(4, M, 150)"),
    "K shape": (lambda a: a.update(K=a["K"][:2]), "shape (3, 3)"),
    "extrinsic shape": (lambda a: a.update(imu_T_cam=a["imu_T_cam"][:3]), "shape (4, 4)"),
    "extrinsic not rigid": (lambda a: a.update(imu_T_cam=2 * a["imu_T_cam"]), "rigid"),
    "nan velocity": (lambda a: a["angular_velocity"].__setitem__((1, 7), np.nan),
                     "finite values"),
    "inf feature": (lambda a: a["features"].__setitem__((0, 0, a["features"][0, 0].argmax()),
                                                        np.inf), "finite"),
    "time not increasing": (lambda a: a["time_stamps"].__setitem__((0, 5), a["time_stamps"][0, 4]),
                            "strictly increasing"),
    "partly -1": (lambda a: a["features"].__setitem__((2, 3, a["features"][2, 3].argmax()), -1),
                  "only uR = -1"),
    "zero baseline": (lambda a: a.update(b=np.array(0.0)), "positive stereo baseline"),
    "negative baseline": (lambda a: a.update(b=np.array(-0.6)), "b = -0.6"),
    "string K": (lambda a: a.update(K=np.array([["a"] * 3] * 3)), "a float array"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_each_bad_input_gets_its_error(tmp_path, sim_ds, case):
    arr = {k: np.array(v, copy=True) for k, v in course_arrays(sim_ds).items()}
    change, expected = BAD[case]
    change(arr)
    path = write(tmp_path / "bad.npz", **arr)
    with pytest.raises(DataError) as err:
        load(path)
    msg = str(err.value)
    assert str(path) in msg and "expected" in msg and "found" in msg, msg
    assert expected in msg, msg
    assert "\n" not in msg


def test_partial_column_names_landmark_and_step(tmp_path, sim_ds):
    arr = course_arrays(sim_ds)
    F = arr["features"].copy()
    t = int(np.nonzero(F[0, 5] != -1)[0][0])
    F[1, 5, t] = -1
    arr["features"] = F
    with pytest.raises(DataError, match=rf"landmark 5 at step {t} with only vL = -1"):
        load(write(tmp_path / "partial.npz", **arr))


def test_not_an_npz(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(DataError, match="expected an .npz archive.*not a zip archive"):
        load(text)
    npy = tmp_path / "single.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(DataError, match="found a .npy file"):
        load(npy)
    with pytest.raises(DataError, match="directory"):
        load(tmp_path)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(DataFileNotFound, match="no such file") as err:
        load(tmp_path / "absent.npz")
    assert isinstance(err.value, FileNotFoundError) and isinstance(err.value, DataError)


@pytest.mark.parametrize("key", ["features", "b", "gt_landmarks"])
def test_object_arrays_are_refused(tmp_path, sim_ds, key):
    arr = course_arrays(sim_ds)
    arr[key] = np.array([None, {"x": 1}], dtype=object)
    if key != "features":  # the features are streamed: its header is checked first
        arr["features"] = course_arrays(sim_ds)["features"]
    path = tmp_path / "obj.npz"
    np.savez(path, **arr)  # np.savez pickles object arrays
    with pytest.raises(DataError, match="object array"):
        load(path)


def test_bad_extrinsic_argument(good_file):
    with pytest.raises(ValueError, match="extrinsic must be"):
        load(good_file, extrinsic="guess")


# ---------------------------------------------------------------- extrinsic check
@pytest.fixture(scope="module")
def sims_300():
    # a sensor as good as the real 03's (σ_ω = 0.01 rad/s): the check compares frame-to-frame
    # motions, so its margin shrinks as the gyro noise grows (the lesson sets use 0.05)
    kw = dict(n_steps=300, seed=2, sigma_v=0.1, sigma_w=0.01)
    return simulate(**kw), simulate(**kw, flip_extrinsic=True)


def test_check_picks_raw_on_consistent_data(sims_300):
    res = check_extrinsic(sims_300[0])
    assert res["choice"] == "raw"
    med = res["medians"]
    assert med["raw"] < 0.8 * med["flip"] and med["raw"] < 0.3 * med["flip_camera"]
    assert 2.0 < med["raw"] < 4.5  # ~ 4-D pixel noise of σ = 1 px through triangulation


def test_check_picks_flip_on_flipped_data(sims_300):
    plain, flipped = sims_300
    np.testing.assert_allclose(flipped.imu_T_cam, FLIP @ plain.imu_T_cam)
    res = check_extrinsic(flipped)
    assert res["choice"] == "flip"
    assert res["medians"]["flip"] == pytest.approx(check_extrinsic(plain)["medians"]["raw"])


def test_auto_load_applies_the_winner_and_says_so(tmp_path, sims_300, capsys):
    plain, flipped = sims_300
    path = save(tmp_path / "flipped.npz", flipped)
    capsys.readouterr()
    ds = load(path)  # extrinsic="auto"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'flip'" in err and "raw" in err and "px" in err
    np.testing.assert_allclose(ds.imu_T_cam, plain.imu_T_cam, atol=1e-12)
    assert ds.meta["extrinsic_check"]["choice"] == "flip"
    forced = load(path, extrinsic="raw")
    assert capsys.readouterr().err == ""
    np.testing.assert_array_equal(forced.imu_T_cam, flipped.imu_T_cam)
    np.testing.assert_allclose(load(path, extrinsic="flip").imu_T_cam, plain.imu_T_cam,
                               atol=1e-12)


def test_check_on_real_03(real_03_path, capsys):
    ds = load(real_03_path, extrinsic="raw")
    assert (ds.n_steps, ds.n_landmarks) == (1010, 5105)
    res = check_extrinsic(ds)
    med = res["medians"]
    assert res["choice"] == "flip"
    assert med["flip"] == pytest.approx(3.07, abs=0.1)
    assert med["raw"] == pytest.approx(8.75, abs=0.3)
    assert med["flip_camera"] == pytest.approx(12.7, abs=0.5)
    ds = load(real_03_path)
    assert "extrinsic 'flip'" in capsys.readouterr().err
    np.testing.assert_allclose(ds.imu_T_cam[:3, 3], [1.5752681, -0.00439141, 0.65], atol=1e-6)


# ---------------------------------------------------------------- subsample
def test_subsample_keeps_ground_truth_aligned(sim_ds):
    for kw in ({"every": 3}, {"most_observed": 40}, {"first": 60}, {"every": 2, "first": 80}):
        sub = data.subsample(sim_ds, **kw)
        assert sub.n_landmarks == len(sub.gt_landmarks) and sub.n_steps == len(sub.gt_poses)
        assert sub.obs_landmark.max() < sub.n_landmarks
        clean = ~sub.gt_outlier
        t, lm, z = sub.obs_step[clean], sub.obs_landmark[clean], sub.obs_z[clean]
        pred = np.concatenate([observe(sub.K_s, sub.cam_T_imu, sub.gt_poses[s],
                                       sub.gt_landmarks[lm[t == s]]).z
                               for s in np.unique(t)])
        assert np.abs(pred - z).max() < 8.0  # σ = 1 px: no landmark mixed up
    sub = data.subsample(sim_ds, most_observed=40)
    counts = np.bincount(sim_ds.obs_landmark, minlength=sim_ds.n_landmarks)
    assert sub.n_observations == np.sort(counts)[::-1][:40].sum()
    assert data.subsample(sim_ds, every=3).n_landmarks == len(range(0, sim_ds.n_landmarks, 3))
    assert data.subsample(sim_ds, first=60).obs_step.max() == 59
    with pytest.raises(ValueError, match="at most one"):
        data.subsample(sim_ds, every=2, most_observed=3)
    with pytest.raises(ValueError, match="first must be"):
        data.subsample(sim_ds, first=1)


# ---------------------------------------------------------------- vislam check
def test_cli_check_exit_codes(good_file, tmp_path, capsys):
    assert cli.main(["check", str(good_file)]) == 0
    out = capsys.readouterr().out
    assert "raw" in out and "<- chosen" in out
    assert cli.main(["check", str(good_file), "--json"]) == 0
    import json

    res = json.loads(capsys.readouterr().out)
    assert res["choice"] == "raw" and set(res["medians"]) == {"raw", "flip", "flip_camera"}
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert cli.main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vislam check: error:") and err.count("\n") == 1
    assert cli.main(["check", str(tmp_path / "absent.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
