"""Every failure path of the command line is one line and a documented exit status: 2 bad
input, 3 a filter that broke down, 4 an output error, 130 an interrupt; ``--debug`` shows the
traceback (issue "Nothing lost, nothing half-written": measured cases 3, 5, 6 and 9)."""

import json
import os
import signal
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from cli_helpers import call, course_arrays, default_sigint, one_line, snapshot

from vislam_lib import cli
from vislam_lib.core.errors import FilterHealthError
from vislam_lib.core.lie import inv_se3
from vislam_lib.data import save
from vislam_lib.data.trajio import write_tum


def strict_load(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def write(path, **arrays):
    np.savez(path, **arrays)
    return path


def variant(small_ds, tmp_path, name, **changes):
    """``small_ds`` saved with some of its fields changed."""
    import dataclasses

    ds = dataclasses.replace(small_ds, **changes)
    return save(tmp_path / name, ds)


# ---------------------------------------------------------------- exit 3: the filter
def test_filter_health_error_is_exit_3_naming_the_step_with_a_hint(tmp_path, small_ds,
                                                                  earlier):
    far = variant(small_ds, tmp_path, "far.npz", gt_poses=None,
                  time_stamps=1.5e9 + 1e6 * np.arange(small_ds.n_steps))
    before = snapshot(earlier)
    code, out, err = call(["run", far, "--out", earlier, "--no-progress", "--extrinsic", "raw"])
    line = one_line(err)
    assert code == 3 and out == ""
    assert line.startswith("vislam run: the filter broke down: step ")
    assert "hint: check the noise levels" in line and "--sigma-px" in line
    assert "the largest is 1e+06 s" in line
    assert snapshot(earlier) == before


def test_debug_shows_the_traceback(tmp_path, small_ds):
    far = variant(small_ds, tmp_path, "far.npz", gt_poses=None,
                  time_stamps=1.5e9 + 1e6 * np.arange(small_ds.n_steps))
    for argv in (["--debug", "run", far], ["run", far, "--debug"]):
        with pytest.raises(FilterHealthError, match="step"):
            cli.main([str(a) for a in argv] + ["--out", str(tmp_path / "o"), "--no-progress",
                                               "--extrinsic", "raw"])
    with pytest.raises(ValueError, match="the path is empty"):
        cli.main(["--debug", "check", ""])


def test_zero_pixel_noise_from_the_file_is_exit_2_naming_the_key(tmp_path, small_ds, earlier):
    path = variant(small_ds, tmp_path, "meta0.npz", meta=dict(small_ds.meta, sigma_px=0.0))
    code, _, err = call(["run", path, "--out", earlier])
    line = one_line(err)
    assert code == 2 and str(path) in line and "meta_json" in line and "--sigma-px" in line
    code, _, err = call(["run", path, "--out", earlier, "--sigma-px", "0"])
    assert code == 2 and "argument --sigma-px" in one_line(err)


# ---------------------------------------------------------------- corrupt zip members
def _rewrite(src, dst, change):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, change(info.filename, zin.read(info.filename)))
    return dst


def test_a_member_that_is_not_npy_is_one_line_naming_file_and_member(tmp_path, small_file):
    bad = _rewrite(small_file, tmp_path / "notnpy.npz",
                   lambda name, data: b"hello, not an array" if name == "K.npy" else data)
    code, _, err = call(["check", bad])
    line = one_line(err)
    assert code == 2 and str(bad) in line and "'K.npy'" in line and "not a .npy file" in line


def _damage(src, dst, member, at_data, new):
    """Copy ``src`` with the bytes of zip ``member`` (its compressed data) changed."""
    raw = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as zf:
        info = zf.getinfo(member)
    name_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    raw[start + at_data:start + at_data + len(new)] = new
    dst.write_bytes(bytes(raw))
    return dst


def _bad_crc(src, dst, member):
    """Copy ``src`` with the CRC-32 of ``member`` in the central directory changed (what
    flipped bytes in its data look like to a reader)."""
    raw = bytearray(src.read_bytes())
    pos = raw.find(b"PK\x01\x02")
    while pos >= 0:
        n = int.from_bytes(raw[pos + 28:pos + 30], "little")
        if raw[pos + 46:pos + 46 + n] == member.encode():
            raw[pos + 16:pos + 20] = bytes(b ^ 0xFF for b in raw[pos + 16:pos + 20])
            break
        pos = raw.find(b"PK\x01\x02", pos + 4)
    dst.write_bytes(bytes(raw))
    return dst


@pytest.mark.parametrize("member, damage, kind", [
    ("K.npy", "deflate", "zlib.error"),                 # an invalid deflate block type
    ("features.npy", "deflate", "zlib.error"),          # the streamed member too
    ("linear_velocity.npy", "crc", "zipfile.BadZipFile: Bad CRC-32"),
    ("time_stamps.npy", "crc", "zipfile.BadZipFile: Bad CRC-32"),
    ("features.npy", "crc", "zipfile.BadZipFile: Bad CRC-32"),
])
def test_damaged_members_are_one_line_naming_file_and_member(tmp_path, small_file, member,
                                                             damage, kind):
    bad = tmp_path / "damaged.npz"
    if damage == "deflate":
        _damage(small_file, bad, member, 0, b"\xff\xff\xff")
    else:
        _bad_crc(small_file, bad, member)
    code, _, err = call(["check", bad])
    line = one_line(err)
    assert code == 2, line
    assert str(bad) in line and f"'{member}'" in line and "damaged" in line and kind in line


# ---------------------------------------------------------------- strict JSON
def test_check_json_is_strict_when_nothing_pairs_up(tmp_path, small_ds):
    arr = course_arrays(small_ds)
    arr["features"] = np.full_like(arr["features"], -1.0)
    path = write(tmp_path / "empty.npz", **arr)
    code, out, err = call(["check", path, "--json"])
    assert code == 0, err
    res = strict_load(out)
    assert res["medians"] == {"raw": None, "flip": None, "flip_camera": None}
    assert "no frame-to-frame pairs" in res["medians_reason"]
    code, out, _ = call(["check", path])
    assert code == 0 and "n/a px" in out and "no frame-to-frame pairs" in out


def test_evaluate_json_is_strict_when_positions_overflow(tmp_path, earlier):
    from vislam_lib.data.trajio import read_tum

    gt = read_tum(earlier / "trajectory.tum")
    poses = gt.poses.copy()
    poses[:, :3, 3] *= 1e300
    write_tum(tmp_path / "huge.tum", gt.times, poses)
    with np.errstate(all="ignore"):
        code, out, err = call(["evaluate", tmp_path / "huge.tum", earlier / "trajectory.tum",
                               "--json", "--align", "none"])
    assert code == 0, err
    res = strict_load(out)
    assert res["ate_m"]["rmse"] is None and "not finite" in res["ate_m"]["rmse_reason"]
    assert res["kitti"]["t_err_pct"] is None and "100..800 m" in res["kitti"]["t_err_pct_reason"]


# ---------------------------------------------------------------- degenerate input
def _course_file(tmp_path, small_ds, name, change):
    arr = {k: np.array(v, copy=True) for k, v in course_arrays(small_ds).items()}
    change(arr)
    return write(tmp_path / name, **arr)


def _observed(F):
    return F != -1


DEGENERATE = {
    "every feature -1": (lambda a: a["features"].fill(-1.0), "found none (every entry is -1"),
    "every feature 1e12": (lambda a: a["features"].__setitem__(_observed(a["features"]), 1e12),
                           "with a disparity uL - uR below 1 px"),
    "K entries 1e300": (lambda a: a["K"].__setitem__((slice(0, 2), slice(0, 2)),
                                                     np.diag([1e300, 1e300])),
                        "farther than 60 m"),
    "b = 1e-12": (lambda a: a.update(b=np.array(1e-12)), "nearer than 1 m"),
}


@pytest.mark.filterwarnings("error::RuntimeWarning")  # the one line only, no numpy warning
@pytest.mark.parametrize("case", list(DEGENERATE))
def test_nothing_to_triangulate_is_exit_2_saying_why(tmp_path, small_ds, earlier, case):
    change, why = DEGENERATE[case]
    path = _course_file(tmp_path, small_ds, "degenerate.npz", change)
    before = snapshot(earlier)
    for mode in ("slam", "mapping"):
        code, out, err = call(["run", path, "--out", earlier, "--mode", mode])
        line = one_line(err)
        assert code == 2 and out == "", line
        assert str(path) in line and why in line, line
    assert snapshot(earlier) == before


def test_negative_feature_values_other_than_minus_one_are_refused(tmp_path, small_ds):
    def minus_two(a):
        F = a["features"]
        m, t = np.argwhere(_observed(F[0]))[0]
        F[2, m, t] = -2.0

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "m2.npz", minus_two)])
    line = one_line(err)
    assert code == 2 and "uR = -2 at landmark" in line and "-1 (all four)" in line

    def far_below(a):
        F = a["features"]
        m, t = np.argwhere(_observed(F[0]))[3]
        F[1, m, t] = -55.5

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "m55.npz", far_below)])
    assert code == 2 and "vL = -55.5" in one_line(err)


def test_simulated_border_noise_below_zero_is_still_accepted(tmp_path, small_ds):
    """The simulator's pixel noise puts a few observations slightly below 0 at the image's
    border (the lesson datasets hold some, down to about -3 px): they stay valid."""
    def border(a):
        F = a["features"]
        m, t = np.argwhere(_observed(F[0]))[5]
        F[1, m, t] = -2.71
        F[3, m, t] = -2.69

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "border.npz", border)])
    assert code == 0, err


def test_disagreeing_duplicate_keys_are_refused(tmp_path, small_ds):
    def both(a):
        a["cam_T_imu"] = inv_se3(a["imu_T_cam"])

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "agree.npz", both)])
    assert code == 0, err  # agreeing duplicates are fine

    def disagree(a):
        E = a["imu_T_cam"].copy()
        E[:3, 3] += [0.0, 0.0, 0.5]
        a["cam_T_imu"] = inv_se3(E)

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "dup.npz", disagree)])
    line = one_line(err)
    assert code == 2 and "key 'cam_T_imu'" in line and "the inverse of the file's imu_T_cam" \
        in line

    def rates(a):
        a["rotational_velocity"] = a["angular_velocity"] + 0.1

    code, _, err = call(["check", _course_file(tmp_path, small_ds, "rates.npz", rates)])
    assert code == 2 and "key 'rotational_velocity'" in one_line(err)


# ---------------------------------------------------------------- messages that help
@pytest.mark.parametrize("value, shown", [("abc", '"abc"'), (None, "null"), (-1, "-1"),
                                          ([1], "[1]")])
def test_a_meta_json_value_that_is_not_a_number_names_file_and_key(tmp_path, small_ds, value,
                                                                   shown):
    path = variant(small_ds, tmp_path, "meta.npz", meta=dict(small_ds.meta, sigma_px=value))
    code, _, err = call(["check", path])
    line = one_line(err)
    assert code == 2 and str(path) in line and "key 'meta_json'" in line
    assert f"sigma_px = {shown}" in line


def test_trajectory_file_messages(tmp_path, earlier):
    good = earlier / "trajectory.tum"
    binary = tmp_path / "binary.tum"
    binary.write_bytes(b"\x93NUMPY\x01\x00\xff\xfe" * 20)
    code, _, err = call(["evaluate", binary, good])
    assert code == 2 and f"{binary}: not a text file" in one_line(err)
    nul = tmp_path / "nul.tum"
    nul.write_bytes(b"0 0 0 0 0 0 0 1\n\x00\x00\n")
    code, _, err = call(["evaluate", nul, good])
    assert code == 2 and "not a text file" in one_line(err)
    back = tmp_path / "back.tum"
    back.write_text("0.5 0 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n")
    code, _, err = call(["evaluate", back, good])
    line = one_line(err)
    assert code == 2 and "found 0.5 after 0.5" in line and "np.float64" not in line
    code, _, err = call(["evaluate", tmp_path / "a.csv", good])
    line = one_line(err)
    assert code == 2 and "--format tum" in line
    one = tmp_path / "one.tum"
    one.write_text("0 0 0 0 0 0 0 1\n")
    code, _, err = call(["evaluate", one, good])
    assert code == 2 and f"{one}: expected at least 2 poses" in one_line(err)
    code, _, err = call(["evaluate", good, one])
    assert code == 2 and f"{one}: expected at least 2 poses" in one_line(err)
    code, _, err = call(["simulate", "--trajectory", one, "--out", tmp_path / "x.npz"])
    assert code == 2 and f"{one}: expected at least 2 poses" in one_line(err)
    assert not (tmp_path / "x.npz").exists()


def test_an_empty_path_says_so(tmp_path):
    for argv in (["check", ""], ["run", "", "--out", tmp_path / "o"], ["evaluate", "", "x.tum"]):
        code, _, err = call(argv)
        assert code == 2 and "the path is empty" in one_line(err), err
    assert not (tmp_path / "o").exists()


def test_a_bad_command_line_is_one_line(tmp_path):
    code, _, err = call(["run", "--mode", "fly"])
    assert code == 2 and "argument --mode" in one_line(err)
    code, _, err = call(["nosuchcommand"])
    assert code == 2 and one_line(err).startswith("vislam: error:")
    code, out, _ = call(["--help"])
    assert code == 0 and "exit status: 0 success; 2 bad input" in " ".join(out.split())


# ---------------------------------------------------------------- SIGINT, for real
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_sigint_during_a_run_keeps_the_earlier_results(tmp_path, earlier):
    """A real Ctrl-C (SIGINT) while the filter runs: one line, exit 130, nothing changed."""
    from vislam_lib.data.sim import simulate

    data = save(tmp_path / "long.npz", simulate(n_steps=600, seed=8))
    before = snapshot(earlier)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "vislam_lib", "run", str(data), "--out",
                          str(earlier), "--no-progress"], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=default_sigint)
    try:
        first = p.stderr.readline()  # the extrinsic line, printed just before the filter runs
        assert "extrinsic" in first, first
        p.send_signal(signal.SIGINT)
        out, rest = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
    assert p.returncode == 130, (out, rest)
    assert out == "" and "interrupted" in one_line(rest) and "Traceback" not in rest
    assert snapshot(earlier) == before
    assert not [n for n in os.listdir(earlier) if n.startswith(".")]
