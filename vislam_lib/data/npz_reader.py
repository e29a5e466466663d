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
import math
import sys
import zipfile
import zlib
from pathlib import Path
from tokenize import TokenError

import numpy as np

from ..core.lie import LieShapeError, as_poses, inv_se3
from .dataset import Dataset
from .errors import DataError, DataFileNotFound, fail
from .extrinsic import EXTRINSIC_READINGS, check_extrinsic, extrinsic_candidates
from .npz_features import dense_to_sparse

__all__ = ["load", "extrinsic_note", "CORRUPT_ZIP"]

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
    (``allow_pickle=False``). A path ending in ``.npy`` is read as the newest course year's
    format (:func:`vislam_lib.data.npy_pickle.load_npy`, without running pickled code)."""
    if extrinsic not in ("auto", *EXTRINSIC_READINGS):
        raise ValueError(f"load: extrinsic must be 'auto' or one of "
                         f"{list(EXTRINSIC_READINGS)}, got {extrinsic!r}")
    if isinstance(path, str) and not path.strip():
        raise DataError(f"the path is empty ({path!r}): expected the path of a course .npz "
                        "data file")
    path = Path(path)
    if path.suffix.lower() == ".npy":
        from .npy_pickle import load_npy

        return load_npy(path, extrinsic, quiet=quiet, name=name)
    with _open_zip(path) as zf:
        members = _member_names(zf)
        try:
            npz = np.load(path, allow_pickle=False)
        except (ValueError, OSError, *CORRUPT_ZIP) as err:  # pragma: no cover - zip opened
            fail(path, None, "an .npz archive", f"an unreadable file ({err})")
        with npz:
            try:
                return _load_npz(path, zf, members, npz, extrinsic, quiet, name)
            except CORRUPT_ZIP as err:  # a member whose header or index is damaged
                fail(path, None, "an intact .npz archive", f"a damaged zip archive ({err})")


#: what :mod:`zipfile` and :mod:`zlib` raise on a damaged archive or member (flipped bytes,
#: a truncated member, an unknown compression method)
CORRUPT_ZIP = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError)


def corrupt_member(path, key, member, err):
    """The one-line DataError of a zip member that cannot be read: names the file, the key
    and the member."""
    kind = type(err).__name__ if type(err).__module__ == "builtins" else \
        f"{type(err).__module__}.{type(err).__name__}"
    fail(path, key, "an intact zip member", f"a damaged member '{member}' ({kind}: {err})")


def _open_zip(path: Path) -> zipfile.ZipFile:
    """The file as a zip archive, or a DataError saying what the file is instead."""
    if not path.exists():
        raise DataFileNotFound(f"{path}: no such file (expected a course .npz data file)")
    if path.is_dir():
        fail(path, None, "an .npz file", "a directory")
    try:
        return zipfile.ZipFile(path)
    except OSError as err:  # no permission to read it, a device, ...
        fail(path, None, "a readable .npz file", f"a file that cannot be read "
             f"({err.strerror or err})")
    except (*CORRUPT_ZIP, ValueError):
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
    _check_duplicates(npz, path, keys, T, imu_T_cam)
    meta = _read_meta(npz, path) if "meta_json" in keys else {}
    try:
        obs_step, obs_landmark, obs_z, M, T_f = dense_to_sparse(zf, members["features"], path)
    except CORRUPT_ZIP as err:
        corrupt_member(path, "features", members["features"], err)
    if T_f != T:
        fail(path, "features", f"shape (4, M, {T}) (T from time_stamps)", f"T = {T_f}")
    _check_pixels(obs_step, obs_landmark, obs_z, path, meta)
    gt_poses, gt_landmarks = _read_ground_truth(npz, path, keys, T, M)
    gt_outlier = (_read_outliers(npz, path, obs_step, obs_landmark, M)
                  if "gt_outlier" in keys else None)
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
        fail(path, key, "a readable .npy array", f"an unreadable entry ({_one_line(err)})")
    except (*CORRUPT_ZIP, OSError) as err:
        corrupt_member(path, key, f"{key}.npy", err)
    except (SyntaxError, TokenError, TypeError, KeyError) as err:  # a damaged .npy header
        fail(path, key, "a readable .npy array", f"an unreadable entry ({type(err).__name__}: "
             f"{_one_line(err)})")
    if not isinstance(a, np.ndarray):  # np.load hands back the raw bytes of a non-.npy member
        fail(path, key, "a .npy array", f"a member '{key}.npy' that is not a .npy file (it "
             "does not start with the .npy magic bytes)")
    if a.dtype.hasobject:
        fail(path, key, "a numeric array (object arrays are refused)", "an object array")
    return a


def _one_line(err) -> str:
    return " ".join(str(err).split())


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


#: largest |imu_T_cam @ cam_T_imu - I| entry of a file that stores both (they must be inverses)
DUPLICATE_TOL = 1e-6


def _check_duplicates(npz, path, keys, T, imu_T_cam) -> None:
    """A file that stores a key under both its names must store the same thing: both
    ``angular_velocity`` and ``rotational_velocity`` equal, ``cam_T_imu`` the inverse of
    ``imu_T_cam`` (within :data:`DUPLICATE_TOL`)."""
    if {"imu_T_cam", "cam_T_imu"} <= keys:
        other = _read_extrinsic(npz, path, "cam_T_imu")  # already inverted: an imu_T_cam
        gap = float(np.max(np.abs(imu_T_cam - other)))
        if not gap <= DUPLICATE_TOL:
            fail(path, "cam_T_imu", f"the inverse of the file's imu_T_cam (it has both keys; "
                 f"they must agree within {DUPLICATE_TOL:g})",
                 f"a transform that differs by up to {gap:.3g} from it")
    if {"angular_velocity", "rotational_velocity"} <= keys:
        a = _read_velocity(npz, path, "angular_velocity", T)
        b = _read_velocity(npz, path, "rotational_velocity", T)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-12):
            gap = float(np.max(np.abs(a - b)))
            fail(path, "rotational_velocity", "the same values as angular_velocity (the file "
                 "has both names of the key)", f"values that differ by up to {gap:.3g}")


#: negative pixel values down to this (px) are taken as noise of an observation at the image
#: border (the simulator's files hold a few, down to about -3 px with σ = 1 px); the margin
#: grows to 8 σ with the file's ``meta_json`` sigma_px
NEGATIVE_MARGIN_PX = 10.0


def _check_pixels(obs_step, obs_landmark, obs_z, path, meta) -> None:
    """Observed pixels are >= 0, up to noise at the image border: a value below zero (other
    than the -1 of an unobserved entry) is refused when it is a whole number (-2, -999: another
    marker for "unobserved") or lies below the margin (:data:`NEGATIVE_MARGIN_PX`)."""
    neg = obs_z < 0
    if not neg.any():
        return
    margin = max(NEGATIVE_MARGIN_PX, 8.0 * float(meta.get("sigma_px", 0.0)))
    z = obs_z
    bad = neg & ((z < -margin) | (z == np.round(z)))
    if bad.any():
        i, c = np.argwhere(bad)[0]
        fail(path, "features", f"pixel values >= 0, or -1 (all four) where unobserved (values "
             f"down to -{margin:g} px are taken as noise at the image border)",
             f"{_CHANNEL_NAMES[c]} = {float(z[i, c]):g} at landmark {int(obs_landmark[i])}, "
             f"step {int(obs_step[i])} ({int(bad.sum())} such values)")


_CHANNEL_NAMES = ("uL", "vL", "uR", "vR")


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
    for k in NUMERIC_META:
        if k in meta:
            x = meta[k]
            ok = isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            if not (ok and x >= 0):
                fail(path, "meta_json", f"{k} to be a finite number >= 0 (a noise std the "
                     "filters use)", f"{k} = {json.dumps(x)}")
    return meta


#: the ``meta_json`` entries the library reads as numbers (the simulator's noise levels)
NUMERIC_META = ("sigma_px", "sigma_v", "sigma_w")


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
                  f"{EXTRINSIC_READINGS[choice]}; {_medians_text(result)}",
                  file=sys.stderr)
    else:
        result = {"choice": extrinsic, "forced": True}
        choice = extrinsic
    ds.imu_T_cam = extrinsic_candidates(stored, EXTRINSIC_READINGS)[choice]
    ds.meta = dict(meta, extrinsic_check=result)
    return ds


def extrinsic_note(path, ds: Dataset) -> str:
    """The line ``load(..., extrinsic="auto")`` prints to stderr: the chosen extrinsic and the
    medians of the check (for a caller that loaded quietly and reports it later); "" when
    the extrinsic was forced (``load`` prints nothing then)."""
    result = ds.meta.get("extrinsic_check", {})
    choice = result.get("choice", "raw")
    if result.get("forced") or choice not in EXTRINSIC_READINGS:
        return ""
    return (f"vislam: {Path(path).name}: extrinsic '{choice}' = "
            f"{EXTRINSIC_READINGS[choice]}; {_medians_text(result)}")


def _medians_text(result) -> str:
    if not result.get("n_pairs"):
        return "no frame-to-frame pairs to check (kept as stored)"
    med = result["medians"]
    parts = ", ".join(f"{k} {v:.1f} px" for k, v in med.items())
    return f"median frame-to-frame reprojection error {parts} ({result['n_pairs']} pairs)"
