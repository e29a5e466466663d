"""Reading a course .npz file (any year's key names) into a sparse :class:`Dataset`
(CONTRIBUTING.md §2), with optional ground truth.

Keys of a course file (older names in brackets):

=========================================  ==========  =======================================
key                                        shape       meaning
=========================================  ==========  =======================================
``time_stamps``                            1 x T       UNIX time (s), strictly increasing
``features``                               4 x M x T   ``[uL, vL, uR, vR]`` px, -1 unobserved
``linear_velocity``                        3 x T       v, IMU frame (m/s)
``angular_velocity`` (rotational_velocity) 3 x T       ω, IMU frame (rad/s)
``K``                                      3 x 3       left intrinsics
``b``                                      scalar      stereo baseline (m)
``imu_T_cam`` (``cam_T_imu``: the inverse) 4 x 4       left optical frame -> IMU
=========================================  ==========  =======================================

Ground truth written by :mod:`vislam_lib.data.sim` goes into extra keys: ``gt_poses`` (T x 4 x 4
world_T_imu), ``gt_landmarks`` (3 x M), ``gt_outlier`` (n x 2 int, the ``(step, landmark)``
pairs that are wrong associations) and ``meta_json`` (a 0-d string: the simulator's
parameters as JSON).

Each key is read and checked by one small function, in the order of the table; the features
are streamed by :mod:`vislam_lib.data.npz_features`. The extrinsic check
(:func:`vislam_lib.data.check_extrinsic`) then tests which reading of the stored ``imu_T_cam``
makes the file self-consistent; the course's real 03 file needs ``diag(1,-1,-1,1) @ imu_T_cam``.
"""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from ..core.lie import LieShapeError, as_poses, inv_se3
from .dataset import Dataset
from .errors import DataFileNotFound, fail
from .extrinsic import EXTRINSIC_CANDIDATES, check_extrinsic, extrinsic_candidates
from .npz_features import dense_to_sparse

__all__ = ["load"]

_REQUIRED = ("time_stamps", "features", "linear_velocity", "K", "b")
_ALIASES = {"angular_velocity": ("angular_velocity", "rotational_velocity"),
            "imu_T_cam": ("imu_T_cam", "cam_T_imu")}


def load(path, extrinsic: str = "auto", *, quiet: bool = False, name: str | None = None
         ) -> Dataset:
    """Load a course .npz file (any year's key names) into a sparse :class:`Dataset`.

    extrinsic: "auto" runs :func:`check_extrinsic` and applies the winner, printing one line
    to stderr (unless ``quiet``); "raw", "flip" or "flip_camera" force a reading of the
    stored ``imu_T_cam`` without the check. Every malformed input raises :class:`DataError`
    naming the file, the key, what was expected and what was found; object arrays are refused
    (``allow_pickle=False``)."""
    if extrinsic not in ("auto", *EXTRINSIC_CANDIDATES):
        raise ValueError(f"load: extrinsic must be 'auto' or one of "
                         f"{list(EXTRINSIC_CANDIDATES)}, got {extrinsic!r}")
    path = Path(path)
    with _open_zip(path) as zf:
        members = _member_names(zf)
        try:
            npz = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as err:  # pragma: no cover - zip already opened fine
            fail(path, None, "an .npz archive", f"an unreadable file ({err})")
        with npz:
            return _load_npz(path, zf, members, npz, extrinsic, quiet, name)


def _open_zip(path: Path) -> zipfile.ZipFile:
    """The file as a zip archive, or a DataError saying what the file is instead."""
    if not path.exists():
        raise DataFileNotFound(f"{path}: no such file (expected a course .npz data file)")
    if path.is_dir():
        fail(path, None, "an .npz file", "a directory")
    try:
        return zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        with open(path, "rb") as fh:
            head = fh.read(6)
        found = "a .npy file (a single array)" if head == b"\x93NUMPY" else "not a zip archive"
        fail(path, None, "an .npz archive (a zip of .npy arrays, as np.savez writes)", found)


def _member_names(zf):
    return {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}


def _load_npz(path, zf, members, npz, extrinsic, quiet, name):
    """Read and check every key (in the order of the table above), then the extrinsic."""
    keys = set(members)
    resolved = _resolve_keys(path, keys)
    t = _read_time_stamps(npz, path)
    T = len(t)
    v = _read_velocity(npz, path, "linear_velocity", T)
    w = _read_velocity(npz, path, resolved["angular_velocity"], T)
    K = _read_intrinsics(npz, path)
    b = _read_baseline(npz, path)
    imu_T_cam = _read_extrinsic(npz, path, resolved["imu_T_cam"])
    obs_step, obs_landmark, obs_z, M, T_f = dense_to_sparse(zf, members["features"], path)
    if T_f != T:
        fail(path, "features", f"shape (4, M, {T}) (T from time_stamps)", f"T = {T_f}")
    gt_poses, gt_landmarks = _read_ground_truth(npz, path, keys, T, M)
    gt_outlier = (_read_outliers(npz, path, obs_step, obs_landmark, M)
                  if "gt_outlier" in keys else None)
    meta = _read_meta(npz, path) if "meta_json" in keys else {}
    ds = Dataset(time_stamps=t, obs_step=obs_step, obs_landmark=obs_landmark, obs_z=obs_z,
                 n_landmarks=int(M), linear_velocity=v, angular_velocity=w, K=K, b=b,
                 imu_T_cam=imu_T_cam, gt_poses=gt_poses, gt_landmarks=gt_landmarks, meta=meta,
                 name=name or path.stem, gt_outlier=gt_outlier)
    return _apply_extrinsic(ds, path, extrinsic, quiet)


# ---------------------------------------------------------------- one array, checked
def _get(npz, path, key):
    try:
        a = npz[key]
    except ValueError as err:
        if "allow_pickle" in str(err) or "Object arrays" in str(err):
            fail(path, key, "a numeric array (object arrays are refused: they can run code)",
                 "an object array")
        fail(path, key, "a readable .npy array", f"an unreadable entry ({err})")
    if a.dtype.hasobject:
        fail(path, key, "a numeric array (object arrays are refused)", "an object array")
    return a


def _numeric(a, path, key, shape_text, ok):
    if a.dtype.kind not in "fiu":
        fail(path, key, f"a float array of shape {shape_text}", f"dtype {a.dtype}")
    if not ok(a.shape):
        fail(path, key, f"shape {shape_text}", f"shape {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        fail(path, key, "finite values", f"{a[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return a


# ---------------------------------------------------------------- the course's keys
def _resolve_keys(path, keys) -> dict:
    """Check that the required keys are there; the name each aliased key has in this file."""
    for key in _REQUIRED:
        if key not in keys:
            fail(path, key, "this key (course keys: time_stamps, features, linear_velocity, "
                 "angular_velocity, K, b, imu_T_cam)", f"only {sorted(keys)}")
    resolved = {}
    for key, names in _ALIASES.items():
        have = [n for n in names if n in keys]
        if not have:
            fail(path, key, f"one of the keys {list(names)}", f"only {sorted(keys)}")
        resolved[key] = have[0]
    return resolved


def _read_time_stamps(npz, path) -> np.ndarray:
    """(T,) time stamps, T >= 2, strictly increasing."""
    t = _numeric(_get(npz, path, "time_stamps"), path, "time_stamps", "(1, T)",
                 lambda s: len(s) == 2 and s[0] == 1 or len(s) == 1).reshape(-1)
    T = len(t)
    if T < 2:
        fail(path, "time_stamps", "at least 2 time steps", f"{T}")
    dt = np.diff(t)
    if not (dt > 0).all():
        k = int(np.argmax(~(dt > 0)))
        fail(path, "time_stamps", "strictly increasing time stamps",
             f"t[{k + 1}] = {float(t[k + 1]):.6f} after t[{k}] = {float(t[k]):.6f}")
    return t


def _read_velocity(npz, path, key, T) -> np.ndarray:
    """(T, 3) velocities from the stored (3, T)."""
    a = _numeric(_get(npz, path, key), path, key, f"(3, {T})", lambda s: s == (3, T))
    return np.ascontiguousarray(a.T)


def _read_intrinsics(npz, path) -> np.ndarray:
    K = _numeric(_get(npz, path, "K"), path, "K", "(3, 3)", lambda s: s == (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])):
        fail(path, "K", "intrinsics [[fsu,0,cu],[0,fsv,cv],[0,0,1]] with fsu, fsv > 0",
             np.array2string(K, separator=",").replace("\n", ""))
    return K


def _read_baseline(npz, path) -> float:
    b = _numeric(_get(npz, path, "b"), path, "b", "a scalar", lambda s: int(np.prod(s)) == 1)
    b = float(b.reshape(()))
    if not b > 0:
        fail(path, "b", "a positive stereo baseline (m)", f"b = {b}")
    return b


def _read_extrinsic(npz, path, key) -> np.ndarray:
    """imu_T_cam (4, 4), a rigid transform: stored as ``imu_T_cam``, or its inverse as the
    older ``cam_T_imu``."""
    E = _numeric(_get(npz, path, key), path, key, "(4, 4)", lambda s: s == (4, 4))
    if not _is_rigid(E):
        fail(path, key, "a rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)",
             f"{np.array2string(E, precision=4, separator=',').replace(chr(10), '')}")
    return E if key == "imu_T_cam" else inv_se3(E)


def _is_rigid(E) -> bool:
    try:
        as_poses(E[None])
    except LieShapeError:
        return False
    return True


# ---------------------------------------------------------------- ground truth and meta
def _read_ground_truth(npz, path, keys, T, M):
    """gt_poses (T, 4, 4) and gt_landmarks (M, 3) from the stored (3, M), each None when the
    file has no such key."""
    gt_poses = gt_landmarks = None
    if "gt_poses" in keys:
        gt_poses = _numeric(_get(npz, path, "gt_poses"), path, "gt_poses", f"({T}, 4, 4)",
                            lambda s: s == (T, 4, 4))
    if "gt_landmarks" in keys:
        gt_landmarks = _numeric(_get(npz, path, "gt_landmarks"), path, "gt_landmarks",
                                f"(3, {M})", lambda s: s == (3, M)).T.copy()
    return gt_poses, gt_landmarks


def _read_outliers(npz, path, obs_step, obs_landmark, M) -> np.ndarray:
    """(n,) bool aligned with the observation rows, from the stored (step, landmark) pairs."""
    pairs = _get(npz, path, "gt_outlier")
    if pairs.dtype.kind not in "iu" or pairs.ndim != 2 or pairs.shape[1] != 2:
        fail(path, "gt_outlier", "an int array of (step, landmark) pairs, shape (n, 2)",
             f"dtype {pairs.dtype}, shape {pairs.shape}")
    key_obs = obs_step * M + obs_landmark  # sorted (by step, then landmark)
    key_out = pairs[:, 0].astype(np.int64) * M + pairs[:, 1]
    pos = np.searchsorted(key_obs, key_out)
    ok = (pos < len(key_obs)) & (key_obs[np.minimum(pos, len(key_obs) - 1)] == key_out)
    if not ok.all():
        s, m = pairs[~ok][0]
        fail(path, "gt_outlier", "(step, landmark) pairs of observed features",
             f"({s}, {m}), which is not observed")
    gt_outlier = np.zeros(len(obs_step), bool)
    gt_outlier[pos] = True
    return gt_outlier


def _read_meta(npz, path) -> dict:
    mj = _get(npz, path, "meta_json")
    if mj.dtype.kind != "U" or mj.shape != ():
        fail(path, "meta_json", "a 0-d string array", f"dtype {mj.dtype}, shape {mj.shape}")
    try:
        meta = json.loads(str(mj))
    except json.JSONDecodeError as err:
        fail(path, "meta_json", "a JSON object", f"invalid JSON ({err})")
    if not isinstance(meta, dict):
        fail(path, "meta_json", "a JSON object", type(meta).__name__)
    return meta


# ---------------------------------------------------------------- the extrinsic
def _apply_extrinsic(ds: Dataset, path, extrinsic, quiet) -> Dataset:
    """Set ``ds.imu_T_cam`` to the chosen reading of the stored one ("auto": the winner of
    :func:`check_extrinsic`, said in one line on stderr unless ``quiet``) and record the
    choice in ``ds.meta["extrinsic_check"]``."""
    stored, meta = ds.imu_T_cam, ds.meta
    if extrinsic == "auto":
        result = check_extrinsic(ds)
        choice = result["choice"]
        if not quiet:
            print(f"vislam: {path.name}: extrinsic '{choice}' = "
                  f"{EXTRINSIC_CANDIDATES[choice]}; {_medians_text(result)}",
                  file=sys.stderr)
    else:
        result = {"choice": extrinsic, "forced": True}
        choice = extrinsic
    ds.imu_T_cam = extrinsic_candidates(stored)[choice]
    ds.meta = dict(meta, extrinsic_check=result)
    return ds


def _medians_text(result) -> str:
    if not result.get("n_pairs"):
        return "no frame-to-frame pairs to check (kept as stored)"
    med = result["medians"]
    parts = ", ".join(f"{k} {med[k]:.1f} px" for k in EXTRINSIC_CANDIDATES)
    return f"median frame-to-frame reprojection error {parts} ({result['n_pairs']} pairs)"
