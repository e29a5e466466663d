"""Trajectory files in the TUM and KITTI formats (CONTRIBUTING.md §4), the two that evo reads.

- TUM: one pose per line, ``t x y z qx qy qz qw`` (quaternion scalar-last, world_T_body),
  ``#`` starts a comment line; columns separated by white space.
- KITTI: one pose per line, 12 numbers: the first three rows of world_T_body, row-major.
  The format has no time stamps: the reader uses the line index (0, 1, 2, ...) or a
  ``times`` array handed to it.

Poses are (T, 4, 4) arrays of world_T_body, time stamps (T,) arrays in seconds.

>>> import numpy as np, tempfile, os
>>> path = os.path.join(tempfile.mkdtemp(), "a.tum")
>>> write_trajectory(path, np.array([0.0, 0.1]), np.stack([np.eye(4)] * 2))
>>> read_trajectory(path).poses.shape
(2, 4, 4)
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ..core.errors import TrajectoryFileError
from ..core.lie import LieShapeError, as_poses
from .atomic import atomic_open

__all__ = [
    "Trajectory",
    "TrajectoryFileError",
    "detect_format",
    "read_tum",
    "write_tum",
    "read_kitti",
    "write_kitti",
    "read_trajectory",
    "write_trajectory",
]

#: largest tolerated |RᵀR - I| entry (KITTI) or |‖q‖ - 1| (TUM): a sanity check against
#: shifted columns or garbage, loose enough for files written with 6 significant digits.
ROT_TOL = 1e-3

_EXTENSIONS = {".tum": "tum", ".txt": "tum", ".kitti": "kitti"}



class Trajectory(NamedTuple):
    """times: (T,) s; poses: (T, 4, 4) world_T_body."""

    times: np.ndarray
    poses: np.ndarray


# ---------------------------------------------------------------- helpers
def detect_format(path, fmt: str | None = None) -> str:
    """'tum' or 'kitti': ``fmt`` if given, else from the extension (.tum/.txt -> TUM,
    .kitti -> KITTI)."""
    _check_not_empty(path)
    if fmt is not None:
        f = str(fmt).lower()
        if f not in ("tum", "kitti"):
            raise TrajectoryFileError(f"{path}: expected format 'tum' or 'kitti', got {fmt!r}")
        return f
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in _EXTENSIONS:
        raise TrajectoryFileError(
            f"{path}: cannot tell the trajectory format from the extension {ext!r} "
            "(expected .tum, .txt or .kitti); name the format: --format tum or --format kitti "
            "on the command line (fmt='tum' or fmt='kitti' in Python)"
        )
    return _EXTENSIONS[ext]


def _check_not_empty(path) -> None:
    if isinstance(path, str) and not path.strip():
        raise TrajectoryFileError(f"the path is empty ({path!r}): expected the path of a "
                                  "TUM or KITTI trajectory file")


def _read_rows(path, n_cols: int, what: str) -> tuple[np.ndarray, list[int]]:
    """Parse a white-space separated numeric file: (n, n_cols) floats and the 1-based
    line number of each row. Blank lines and lines starting with '#' are skipped."""
    try:
        return _parse_rows(path, n_cols, what)
    except UnicodeDecodeError as err:
        raise TrajectoryFileError(
            f"{path}: not a text file (expected {what}, one pose a line, as UTF-8 text; found "
            f"a byte {err.object[err.start:err.start + 1]!r} at offset {err.start} that is not "
            "text)") from None
    except IsADirectoryError:
        raise TrajectoryFileError(f"{path}: expected a trajectory file, found a directory"
                                  ) from None
    except PermissionError as err:
        raise TrajectoryFileError(f"{path}: expected a readable trajectory file, found one that "
                                  f"cannot be read ({err.strerror})") from None


def _parse_rows(path, n_cols: int, what: str) -> tuple[np.ndarray, list[int]]:
    rows, line_numbers = [], []
    with open(path, encoding="utf-8-sig") as f:  # utf-8-sig drops a byte-order mark
        for number, line in enumerate(f, start=1):
            if "\x00" in line:
                raise TrajectoryFileError(
                    f"{path}, line {number}: not a text file (expected {what}, one pose a "
                    "line; found a NUL byte)")
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            fields = s.split()
            if len(fields) != n_cols:
                raise TrajectoryFileError(
                    f"{path}, line {number}: expected {n_cols} numbers ({what}), "
                    f"found {len(fields)}: {s[:80]!r}"
                )
            try:
                values = [float(x) for x in fields]
            except ValueError:
                bad = next(x for x in fields if not _is_float(x))
                raise TrajectoryFileError(
                    f"{path}, line {number}: expected a number, found {bad!r}"
                ) from None
            if not all(np.isfinite(values)):
                bad = next(x for x in fields if not np.isfinite(float(x)))
                raise TrajectoryFileError(
                    f"{path}, line {number}: expected finite numbers, found {bad!r}"
                )
            rows.append(values)
            line_numbers.append(number)
    if not rows:
        raise TrajectoryFileError(f"{path}: expected at least one pose ({what}), found none")
    return np.array(rows, dtype=float), line_numbers


def _is_float(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True


def _check_poses(poses, where: str, rot_tol: float | None = ROT_TOL, lines=None) -> np.ndarray:
    """:func:`vislam_lib.core.lie.as_poses` with this module's error: (T, 4, 4), finite, last
    rows [0 0 0 1], rotations within ``rot_tol`` (None: not checked); a bad pose is named by
    its line of the file when ``lines`` is given."""
    labels = None if lines is None else [f"line {n}" for n in lines]
    try:
        return as_poses(poses, where, rot_tol=rot_tol, labels=labels)
    except LieShapeError as err:
        raise TrajectoryFileError(str(err)) from None


def _check_times(times, n: int, where: str) -> np.ndarray:
    times = np.asarray(times, dtype=float)
    if times.shape != (n,):
        raise TrajectoryFileError(f"{where}: expected {n} time stamps, got shape {times.shape}")
    if not np.all(np.isfinite(times)):
        raise TrajectoryFileError(f"{where}: expected finite time stamps")
    return times


def _fmt(precision: int) -> str:
    return f"%.{int(precision)}g"


# ---------------------------------------------------------------- TUM
def read_tum(path, rot_tol: float = ROT_TOL) -> Trajectory:
    """Read a TUM file ``t x y z qx qy qz qw`` -> Trajectory((T,), (T, 4, 4)).

    Time stamps must increase strictly; quaternions must have unit norm within
    ``rot_tol`` (they are normalized, as evo does)."""
    from scipy.spatial.transform import Rotation

    mat, lines = _read_rows(path, 8, "t x y z qx qy qz qw")
    q = mat[:, 4:]
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > rot_tol)
    if bad.size:
        i = bad[0]
        raise TrajectoryFileError(
            f"{path}, line {lines[i]}: expected a unit quaternion qx qy qz qw, "
            f"found norm {norm[i]:.6g}"
        )
    times = mat[:, 0]
    back = np.flatnonzero(np.diff(times) <= 0)
    if back.size:
        i = back[0] + 1
        raise TrajectoryFileError(
            f"{path}, line {lines[i]}: expected time stamps that increase, "
            f"found {float(times[i])!r} after {float(times[i - 1])!r}"
        )
    poses = np.zeros((len(mat), 4, 4))
    poses[:, :3, :3] = Rotation.from_quat(q).as_matrix()  # scalar-last
    poses[:, :3, 3] = mat[:, 1:4]
    poses[:, 3, 3] = 1.0
    return Trajectory(times, poses)


def write_tum(path, times, poses, precision: int = 17) -> None:
    """Write (T,) time stamps and (T, 4, 4) world_T_body poses as a TUM file.
    ``precision`` significant digits (17: an exact round trip of every float)."""
    from scipy.spatial.transform import Rotation

    poses = _check_poses(poses, str(path))
    times = _check_times(times, len(poses), str(path))
    q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()  # [qx, qy, qz, qw]
    mat = np.column_stack([times, poses[:, :3, 3], q])
    _savetxt(path, mat, precision)


def _savetxt(path, mat, precision: int) -> None:
    """``np.savetxt`` into ``path`` atomically (a temporary file, then a rename: an interrupt
    leaves the old file or the whole new one, see :mod:`.atomic`)."""
    with atomic_open(path, "wb") as fh:
        np.savetxt(fh, mat, fmt=_fmt(precision), delimiter=" ")


# ---------------------------------------------------------------- KITTI
def read_kitti(path, times=None, rot_tol: float = ROT_TOL) -> Trajectory:
    """Read a KITTI pose file (12 numbers a line, row-major 3x4 world_T_body).

    times: optional (T,) time stamps; by default the line index 0, 1, 2, ...
    Rotations must be orthonormal within ``rot_tol`` (kept as read, as evo does)."""
    mat, lines = _read_rows(path, 12, "the 3x4 pose, row-major")
    poses = np.zeros((len(mat), 4, 4))
    poses[:, :3, :] = mat.reshape(-1, 3, 4)
    poses[:, 3, 3] = 1.0
    poses = _check_poses(poses, str(path), rot_tol, lines)
    if times is None:
        times = np.arange(len(poses), dtype=float)
    times = _check_times(times, len(poses), str(path))
    return Trajectory(times, poses)


def write_kitti(path, poses, precision: int = 17) -> None:
    """Write (T, 4, 4) world_T_body poses as a KITTI file (the time stamps are lost)."""
    poses = _check_poses(poses, str(path), rot_tol=None)
    _savetxt(path, poses[:, :3, :].reshape(-1, 12), precision)


# ---------------------------------------------------------------- either
def read_trajectory(path, fmt: str | None = None, times=None) -> Trajectory:
    """Read a TUM or KITTI file (format from the extension unless ``fmt`` is given).
    ``times`` is used for KITTI only."""
    f = detect_format(path, fmt)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such trajectory file")
    if f == "tum":
        if times is not None:
            raise TrajectoryFileError(f"{path}: a TUM file has its own time stamps; "
                                      "times= is for KITTI files only")
        return read_tum(path)
    return read_kitti(path, times=times)


def write_trajectory(path, times, poses, fmt: str | None = None, precision: int = 17) -> None:
    """Write a TUM or KITTI file (format from the extension unless ``fmt`` is given);
    KITTI drops ``times`` (pass None)."""
    if detect_format(path, fmt) == "tum":
        if times is None:
            raise TrajectoryFileError(f"{path}: a TUM file needs time stamps, got times=None")
        write_tum(path, times, poses, precision)
    else:
        write_kitti(path, poses, precision)
