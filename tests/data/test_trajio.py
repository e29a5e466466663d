"""TUM and KITTI trajectory files: round trips, format detection, malformed files."""

import numpy as np
import pytest

from vislam_lib.core.lie import exp_se3
from vislam_lib.data.trajio import (
    TrajectoryFileError,
    detect_format,
    read_kitti,
    read_trajectory,
    read_tum,
    write_kitti,
    write_trajectory,
    write_tum,
)


def _poses(rng, n=20):
    xi = rng.standard_normal((n, 6)) * [5, 5, 5, 1, 1, 1]
    return exp_se3(xi)


def test_tum_round_trip(tmp_path, rng):
    poses, times = _poses(rng), 1.6e9 + np.cumsum(rng.uniform(0.05, 0.15, 20))
    path = tmp_path / "a.tum"
    write_tum(path, times, poses)
    t, T = read_tum(path)
    np.testing.assert_array_equal(t, times)  # 17 significant digits: exact
    np.testing.assert_allclose(T, poses, atol=1e-14)
    first = path.read_text().splitlines()[0].split()
    assert len(first) == 8  # no trailing delimiter, evo's reader needs that


def test_kitti_round_trip_and_times(tmp_path, rng):
    poses = _poses(rng)
    path = tmp_path / "a.kitti"
    write_kitti(path, poses)
    t, T = read_kitti(path)
    np.testing.assert_array_equal(T, poses)
    np.testing.assert_array_equal(t, np.arange(20.0))
    given = np.linspace(0, 1.9, 20)
    np.testing.assert_array_equal(read_kitti(path, times=given).times, given)
    with pytest.raises(TrajectoryFileError, match="expected 20 time stamps"):
        read_kitti(path, times=given[:5])


def test_format_detection_and_override(tmp_path, rng):
    assert detect_format("x.tum") == "tum" and detect_format("x.TXT") == "tum"
    assert detect_format("x.kitti") == "kitti" and detect_format("x.tum", fmt="KITTI") == "kitti"
    with pytest.raises(TrajectoryFileError, match=r"'\.csv'.*fmt="):
        detect_format("x.csv")
    with pytest.raises(TrajectoryFileError, match="'tum' or 'kitti'"):
        detect_format("x.tum", fmt="euroc")
    poses = _poses(rng, 5)
    path = tmp_path / "poses.dat"
    write_trajectory(path, None, poses, fmt="kitti")
    np.testing.assert_array_equal(read_trajectory(path, fmt="kitti").poses, poses)
    path2 = tmp_path / "b.txt"
    write_trajectory(path2, np.arange(5.0), poses)
    assert read_trajectory(path2).times.tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(FileNotFoundError, match="no such trajectory file"):
        read_trajectory(tmp_path / "missing.tum")


def test_comments_blank_lines_and_bom(tmp_path):
    path = tmp_path / "c.tum"
    path.write_text("\ufeff# t x y z qx qy qz qw\n\n0 1 2 3 0 0 0 1\n# mid comment\n"
                    "1.5 4 5 6 0 0 0.7071067811865476 0.7071067811865476\n", encoding="utf-8")
    t, T = read_tum(path)
    assert t.tolist() == [0.0, 1.5]
    np.testing.assert_allclose(T[1, :3, 3], [4, 5, 6])
    np.testing.assert_allclose(T[1, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


GOOD_KITTI = "1 0 0 0 0 1 0 0 0 0 1 0\n"


@pytest.mark.parametrize("name, text, match", [
    ("a.tum", "0 1 2 3 0 0 0 1\n1 1 2 3 0 0 1\n",
     r"a\.tum, line 2: expected 8 numbers \(t x y z qx qy qz qw\), found 7"),
    ("a.tum", "# header\n0 1 2 3 0 0 0 1\n1 1 2 x 0 0 0 1\n",
     r"line 3: expected a number, found 'x'"),
    ("a.tum", "0 1 2 3 0 0 0 1\n1 1 nan 3 0 0 0 1\n",
     r"line 2: expected finite numbers, found 'nan'"),
    ("a.tum", "0 1 2 3 0 0 0 2\n", r"line 1: expected a unit quaternion .* found norm 2"),
    ("a.tum", "0 1 2 3 0 0 0 1\n0 1 2 3 0 0 0 1\n", r"line 2: expected time stamps that increase"),
    ("a.tum", "# only a comment\n", r"expected at least one pose"),
    ("a.kitti", GOOD_KITTI + "1 0 0 0 0 1 0 0 0 0 1\n",
     r"line 2: expected 12 numbers \(the 3x4 pose, row-major\), found 11"),
    ("a.kitti", GOOD_KITTI + "1 0 0 0 0 1 0 0 0 0 1 0 5\n", r"line 2: .*found 13"),
    ("a.kitti", GOOD_KITTI + "2 0 0 0 0 1 0 0 0 0 1 0\n",
     r"line 2: expected a rotation matrix .* max\|RᵀR - I\| = 3"),
    ("a.kitti", GOOD_KITTI + "-1 0 0 0 0 1 0 0 0 0 1 0\n", r"line 2: .*det R = -1"),
    ("a.kitti", GOOD_KITTI + "1 0 0 inf 0 1 0 0 0 0 1 0\n", r"line 2: expected finite"),
])
def test_malformed_files(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(TrajectoryFileError, match=match) as info:
        read_trajectory(path)
    assert str(path) in str(info.value)  # the message names the file
    assert isinstance(info.value, ValueError)


def test_kitti_six_digit_files_are_accepted(tmp_path, rng):
    poses = _poses(rng, 10)
    path = tmp_path / "six.kitti"
    write_kitti(path, poses, precision=6)  # like the KITTI devkit's ground truth files
    np.testing.assert_allclose(read_kitti(path).poses, poses, atol=1e-4)


def test_write_rejects_bad_poses(tmp_path, rng):
    with pytest.raises(TrajectoryFileError, match=r"shape \(T, 4, 4\)"):
        write_tum(tmp_path / "a.tum", np.zeros(3), np.zeros((3, 3, 4)))
    poses = _poses(rng, 3)
    with pytest.raises(TrajectoryFileError, match="3 time stamps"):
        write_tum(tmp_path / "a.tum", np.zeros(2), poses)
    bad = poses.copy()
    bad[1, :3, :3] *= 2
    with pytest.raises(TrajectoryFileError, match="pose 1: expected a rotation matrix"):
        write_tum(tmp_path / "a.tum", np.arange(3.0), bad)
    with pytest.raises(TrajectoryFileError, match="needs time stamps"):
        write_trajectory(tmp_path / "a.tum", None, poses)


@pytest.mark.parametrize("change, match", [
    (lambda P: P.__setitem__((1, 0, 3), np.nan), r"pose 1: expected finite poses"),
    (lambda P: P.__setitem__((2, 3, 0), 0.1), r"pose 2: expected the last row .* found \[0\.1"),
    (lambda P: P.__setitem__((0, 0, 0), -P[0, 0, 0]), r"pose 0: expected a rotation matrix"),
])
def test_pose_checks_name_the_pose(tmp_path, rng, change, match):
    """The writers check poses with lie.as_poses and name the first bad pose."""
    poses = _poses(rng, 3)
    change(poses)
    with pytest.raises(TrajectoryFileError, match=match) as info:
        write_tum(tmp_path / "a.tum", np.arange(3.0), poses)
    assert str(tmp_path / "a.tum") in str(info.value) and "\n" not in str(info.value)


def test_kitti_writer_checks_shape_and_values_not_rotations(tmp_path, rng):
    with pytest.raises(TrajectoryFileError, match=r"\(T, 4, 4\), found shape \(4, 4\)"):
        write_kitti(tmp_path / "a.kitti", np.eye(4))
    poses = _poses(rng, 3)
    poses[1, :3, :3] *= 1.5  # written as given, as before: the reader refuses it
    write_kitti(tmp_path / "a.kitti", poses)
    with pytest.raises(TrajectoryFileError, match="line 2: expected a rotation matrix"):
        read_kitti(tmp_path / "a.kitti")
