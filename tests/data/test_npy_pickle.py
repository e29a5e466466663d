"""The newest course year's .npy format (data.npy_pickle): the same drive written as .npz and
as .npy loads to the same Dataset, in either camera frame (chosen by the extrinsic check);
a pickle that asks for anything but numpy's array pieces is refused without running it; a
malformed file is a one-line DataError naming the key."""

import io
import os
import pickle

import numpy as np
import pytest

from vislam_lib import cli
from vislam_lib.data import DataError, load, save, sim
from vislam_lib.data.npy_pickle import SAFE_GLOBALS, load_npy
from vislam_lib.data.npz_writer import npy_extrinsics, save_npy

#: another year's camera: other intrinsics and baseline than the default
K_OTHER = np.array([[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def drive():
    return sim.simulate(n_steps=60, seed=5, K=K_OTHER, baseline=0.537, sigma_px=0.5)


@pytest.fixture(scope="module")
def as_npz(drive, tmp_path_factory):
    path = tmp_path_factory.mktemp("npz") / "drive.npz"
    save(path, drive)
    return load(path, quiet=True)


def _same(a, b):
    for key in ("time_stamps", "obs_step", "obs_landmark", "obs_z", "linear_velocity",
                "angular_velocity", "K"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_allclose(a.imu_T_cam, b.imu_T_cam, atol=1e-12)
    assert a.b == pytest.approx(b.b, abs=1e-12) and a.n_landmarks == b.n_landmarks
    np.testing.assert_allclose(a.K_s, b.K_s, atol=1e-9)


@pytest.mark.parametrize("frame, choice", [("body", "optical"), ("optical", "raw")])
def test_round_trip_against_the_npz_of_the_same_drive(drive, as_npz, tmp_path, frame, choice):
    path = save_npy(tmp_path / "03.npy", drive, camera_frame=frame)
    ds = load(path, quiet=True)  # dispatched by the suffix
    assert ds.meta["extrinsic_check"]["choice"] == choice
    assert ds.meta["baseline_axis"] == ("-y" if frame == "body" else "+x")
    _same(ds, as_npz)


def test_a_right_principal_point_is_moved_into_the_right_pixels(drive, as_npz, tmp_path):
    path = save_npy(tmp_path / "cu.npy", drive, right_cu_shift=4.25)
    ds = load(path, quiet=True)
    assert ds.meta["right_cu_shift_px"] == -4.25
    _same(ds, as_npz)


def test_a_forced_reading_skips_the_check(drive, tmp_path):
    path = save_npy(tmp_path / "f.npy", drive)
    ds = load_npy(path, extrinsic="raw", quiet=True)
    assert ds.meta["extrinsic_check"] == {"choice": "raw", "forced": True}
    with pytest.raises(ValueError, match="extrinsic"):
        load_npy(path, extrinsic="flip_camera")


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _write_pickle(path, obj, protocol=3):
    """An object .npy as np.save writes it, with the pickle of ``obj`` inside."""
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(
            fh, {"descr": "|O", "fortran_order": False, "shape": ()})
        pickle.dump(obj, fh, protocol=protocol)


def test_a_malicious_pickle_is_refused_without_running(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.npy"
    _write_pickle(path, {"timestamps": _Evil(marker)})
    with pytest.raises(DataError) as err:
        load(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    assert "system" in msg and "refused unrun" in msg
    assert not marker.exists()


def test_what_the_unpickler_admits_is_numpys_array_pieces_only(drive, tmp_path):
    """A protocol-5 pickle of the same dict loads too (numpy's own buffer reader), and the
    admitted globals are exactly numpy's array reconstruction, ndarray, dtype and scalar."""
    d = np.load(save_npy(tmp_path / "a.npy", drive), allow_pickle=True).item()
    path = tmp_path / "p5.npy"
    _write_pickle(path, np.array(d, dtype=object), protocol=5)
    assert load(path, quiet=True).n_observations == drive.n_observations
    names = {n for _, n in SAFE_GLOBALS}
    assert names == {"_reconstruct", "scalar", "_frombuffer", "ndarray", "dtype"}


def _variant(drive, tmp_path, **change):
    d = np.load(save_npy(tmp_path / "a.npy", drive), allow_pickle=True).item()
    for k, v in change.items():
        if v is None:
            del d[k]
        else:
            d[k] = v(d[k]) if callable(v) else v
    path = tmp_path / "bad.npy"
    np.save(path, np.array(d, dtype=object), allow_pickle=True)
    return path


@pytest.mark.parametrize("change, key, found", [
    ({"w_t": None}, "w_t", "only"),
    ({"v_t": lambda a: a.T.copy()}, "v_t", "shape (3, 60)"),
    ({"K_r": lambda K: K * [[1.1], [1], [1]]}, "K_r", "fsu"),
    ({"extR_T_imu": lambda E: E @ np.diag([1.0, -1.0, -1.0, 1.0])}, "extR_T_imu", "rotated"),
    ({"features": lambda F: F[:, :, :-1]}, "features", "shape"),
    ({"features": lambda F: F.astype(str)}, "features", "a numeric array"),
    ({"timestamps": lambda t: t[::-1].copy()}, "timestamps", "do not increase"),
])
def test_a_malformed_file_names_the_key(drive, tmp_path, change, key, found):
    path = _variant(drive, tmp_path, **change)
    with pytest.raises(DataError) as err:
        load(path, quiet=True)
    msg = str(err.value)
    assert "\n" not in msg and f"key '{key}'" in msg and found in msg, msg


def test_features_stored_as_float32_load_as_the_float64_ones(drive, as_npz, tmp_path):
    _same(load(_variant(drive, tmp_path, features=lambda F: F.astype(np.float32)), quiet=True),
          as_npz)


def test_not_a_pickled_dict(tmp_path):
    plain = tmp_path / "plain.npy"
    np.save(plain, np.zeros(3))
    with pytest.raises(DataError, match="plain array"):
        load(plain)
    junk = tmp_path / "junk.npy"
    junk.write_bytes(b"hello")
    with pytest.raises(DataError, match="not a .npy file"):
        load(junk)
    damaged = tmp_path / "damaged.npy"
    _write_pickle(damaged, {"a": 1})
    damaged.write_bytes(damaged.read_bytes()[:-3])
    with pytest.raises(DataError, match="damaged pickle"):
        load(damaged)


def test_the_extrinsics_are_the_left_moved_along_the_baseline(drive):
    L, R = npy_extrinsics(drive.imu_T_cam, drive.b, "optical")
    left_T_right = L @ np.linalg.inv(R)
    np.testing.assert_allclose(left_T_right[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(left_T_right[:3, 3], [drive.b, 0, 0], atol=1e-12)


def test_the_commands_read_the_npy(drive, tmp_path, capsys):
    path = save_npy(tmp_path / "cmd.npy", drive)
    assert cli.main(["check", str(path)]) == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  optical")]
    assert len(row) == 1 and row[0].endswith("<- chosen")
    assert cli.main(["diagnose", str(path)]) == 0
    assert "extrinsic: 'optical'" in capsys.readouterr().out


def test_bytes_in_memory_are_not_needed():
    """The unpickler reads from a file object (numpy's own pickles, nothing else)."""
    buf = io.BytesIO()
    pickle.dump(np.arange(3), buf, protocol=3)
    buf.seek(0)
    from vislam_lib.data.npy_pickle import SafeUnpickler

    np.testing.assert_array_equal(SafeUnpickler(buf, "mem").load(), np.arange(3))


def test_the_command_line_takes_the_optical_reading(drive, tmp_path):
    """``vislam run FILE.npy --extrinsic optical`` forces the reading the check would choose
    for a body-frame camera (the same trajectory), and a reading the format has not is a
    one-line error naming the flag."""
    import json
    from contextlib import redirect_stderr, redirect_stdout

    def call(argv):
        err = io.StringIO()
        with redirect_stdout(io.StringIO()), redirect_stderr(err):
            code = cli.main([str(a) for a in argv])
        return code, None, err.getvalue()

    path = save_npy(tmp_path / "b.npy", drive, camera_frame="body")
    runs = {}
    for how in ("auto", "optical"):
        code, _, err = call(["run", path, "--out", tmp_path / how, "--no-progress",
                             "--extrinsic", how, "--model", "report"])
        assert code == 0, err
        runs[how] = (tmp_path / how / "trajectory.tum").read_text()
    assert runs["auto"] == runs["optical"]
    summary = json.loads((tmp_path / "optical" / "summary.json").read_text())
    assert summary["extrinsic"] == {"reading": "optical", "forced": True}
    code, _, err = call(["run", path, "--out", tmp_path / "fc", "--no-progress",
                         "--extrinsic", "flip_camera"])
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "extrinsic" in lines[0], err
