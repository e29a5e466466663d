"""Datasets in the course's .npz format (DESIGN §2), with optional ground truth.

A :class:`Dataset` holds one drive: IMU twists, stereo features and calibration.
Features are kept sparse (one row per observation, sorted by time) because the
course's dense ``4 x M x T`` array is almost all -1.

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

The extrinsic check (:func:`check_extrinsic`) tests which of three readings of the stored
``imu_T_cam`` makes the file self-consistent; the course's real 03 file needs
``diag(1,-1,-1,1) @ imu_T_cam``.
"""

from __future__ import annotations

import io
import json
import sys
import zipfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ..core.camera import TriangulationLimits, pixels, stereo_matrix, triangulate
from ..core.lie import exp_se3, inv_se3

__all__ = [
    "Dataset",
    "DataError",
    "DataFileNotFound",
    "load",
    "save",
    "subsample",
    "check_extrinsic",
    "extrinsic_candidates",
    "frame_to_frame_pairs",
    "frame_to_frame_errors",
    "FLIP",
    "EXTRINSIC_CANDIDATES",
    "CHECK_LIMITS",
]


class DataError(ValueError):
    """A data file or array is malformed. The message names the file, the key,
    what was expected and what was found."""


class DataFileNotFound(DataError, FileNotFoundError):
    """The data file does not exist (both a :class:`DataError` and a ``FileNotFoundError``)."""


FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
"""``diag(1,-1,-1,1)``: a rotation by π about x (y and z negated)."""

EXTRINSIC_CANDIDATES = {
    "raw": "imu_T_cam as stored",
    "flip": "diag(1,-1,-1,1) @ imu_T_cam (IMU-side flip)",
    "flip_camera": "imu_T_cam @ diag(1,-1,-1,1) (camera-side flip)",
}


@dataclass(eq=False)
class Dataset:
    """One drive.

    time_stamps: (T,) s, strictly increasing.
    obs_step, obs_landmark: (n,) int, the step and landmark index of each observation,
        sorted by step (and by landmark within a step); obs_z: (n, 4) pixels ``[uL, vL, uR, vR]``.
    n_landmarks: M, the number of feature tracks (columns of the course array).
    linear_velocity, angular_velocity: (T, 3), IMU frame (m/s, rad/s).
    K: (3, 3) left intrinsics; b: baseline (m);
    imu_T_cam: (4, 4) left optical frame -> IMU, as used (after any extrinsic fix).
    gt_poses: (T, 4, 4) world_T_imu, or None; gt_landmarks: (M, 3) world, or None.
    meta: simulator parameters (``sigma_px``, ``sigma_v``, ``sigma_w``, ...), if any; after
        :func:`load`, ``meta["extrinsic_check"]`` says which extrinsic was applied.
    name: a short label (the file's stem after :func:`load`).
    gt_outlier: (n,) bool aligned with the observation rows, True for a simulated wrong
        association, or None.
    """

    time_stamps: np.ndarray
    obs_step: np.ndarray
    obs_landmark: np.ndarray
    obs_z: np.ndarray
    n_landmarks: int
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    K: np.ndarray
    b: float
    imu_T_cam: np.ndarray
    gt_poses: np.ndarray | None = None
    gt_landmarks: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    name: str = "dataset"
    gt_outlier: np.ndarray | None = None

    # ------------------------------------------------------------ sizes
    @property
    def n_steps(self) -> int:
        return len(self.time_stamps)

    @property
    def n_observations(self) -> int:
        return len(self.obs_step)

    @property
    def duration(self) -> float:
        return float(self.time_stamps[-1] - self.time_stamps[0])

    # ------------------------------------------------------------ derived
    @property
    def tau(self) -> np.ndarray:
        """(T-1,) step durations ``t[k+1] - t[k]`` (s)."""
        return np.diff(self.time_stamps)

    @property
    def twists(self) -> np.ndarray:
        """(T, 6) body twists ``u = [v; ω]``."""
        return np.concatenate([self.linear_velocity, self.angular_velocity], axis=1)

    @property
    def K_s(self) -> np.ndarray:
        return stereo_matrix(self.K, self.b)

    @property
    def cam_T_imu(self) -> np.ndarray:
        """The report's ``oTi = imu_T_cam⁻¹``."""
        return inv_se3(self.imu_T_cam)

    @property
    def has_ground_truth(self) -> bool:
        return self.gt_poses is not None

    @cached_property
    def step_starts(self) -> np.ndarray:
        """(T+1,) offsets: the observations of step t are rows ``starts[t]:starts[t+1]``."""
        return np.searchsorted(self.obs_step, np.arange(self.n_steps + 1))

    def observations_at(self, t: int):
        """Landmark indices (k,) and pixels (k, 4) observed at step t."""
        a, b = self.step_starts[t], self.step_starts[t + 1]
        return self.obs_landmark[a:b], self.obs_z[a:b]

    @property
    def features(self) -> np.ndarray:
        """The course's dense (4, M, T) array, -1 where unobserved (built on demand)."""
        F = np.full((4, self.n_landmarks, self.n_steps), -1.0)
        F[:, self.obs_landmark, self.obs_step] = self.obs_z.T
        return F

    # ------------------------------------------------------------ statistics
    @property
    def observations_per_step(self) -> np.ndarray:
        """(T,) number of landmarks observed at each step."""
        return np.diff(self.step_starts)

    @property
    def observations_per_landmark(self) -> np.ndarray:
        """(M,) number of steps at which each landmark is observed."""
        return np.bincount(self.obs_landmark, minlength=self.n_landmarks)

    def summary(self) -> str:
        """One line: steps, landmarks, observations per step and per landmark."""
        per_step = self.observations_per_step
        seen = self.observations_per_landmark
        seen = seen[seen > 0]
        if not len(seen):
            seen = np.zeros(1)
        return (f"{self.name}: {self.n_steps} steps over {self.duration:.1f} s, "
                f"{self.n_landmarks} landmarks, {self.n_observations} observations "
                f"({per_step.mean():.1f} per step, at most {per_step.max()}; "
                f"a landmark is seen {np.median(seen):.0f} times (median), "
                f"{seen.mean():.1f} (mean))")


# ====================================================================== loading
_REQUIRED = ("time_stamps", "features", "linear_velocity", "K", "b")
_ALIASES = {"angular_velocity": ("angular_velocity", "rotational_velocity"),
            "imu_T_cam": ("imu_T_cam", "cam_T_imu")}
_CHUNK_BYTES = 1 << 24  # the features array is read and written in pieces of 16 MB


def _fail(path, key, expected, found):
    where = f"{path}: key '{key}'" if key else f"{path}"
    raise DataError(f"{where}: expected {expected}, found {found}")


def _read_header(fp, path, key):
    """Read an .npy header from a file object: (shape, fortran_order, dtype)."""
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            return np.lib.format.read_array_header_1_0(fp)
        if version == (2, 0):
            return np.lib.format.read_array_header_2_0(fp)
        # version 3.0 (utf8 field names): same layout as 2.0
        return np.lib.format.read_array_header_2_0(fp)
    except ValueError as err:
        _fail(path, key, "a .npy array", f"an unreadable entry ({err})")


def _read_exact(fp, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        c = fp.read(n - got)
        if not c:
            break
        chunks.append(c)
        got += len(c)
    return b"".join(chunks)


def _dense_to_sparse(zf: zipfile.ZipFile, member: str, path, key="features"):
    """Stream the dense (4, M, T) features entry into sparse form without holding it.

    Returns (obs_step, obs_landmark, obs_z (n, 4) float64, M, T), sorted by (step, landmark).
    Checks: shape, float dtype, finite values, columns all -1 or none -1."""
    with zf.open(member) as fp:
        shape, fortran, dtype = _read_header(fp, path, key)
        if dtype.hasobject:
            _fail(path, key, "a numeric array (object arrays are refused: they can run code)",
                  f"dtype {dtype}")
        if dtype.kind not in "fiu":
            _fail(path, key, "a float array", f"dtype {dtype}")
        if len(shape) != 3 or shape[0] != 4:
            _fail(path, key, "shape (4, M, T)", f"shape {shape}")
        _, M, T = shape
        item = dtype.itemsize
        idx_parts = [[] for _ in range(4)]  # flat index m*T + t of observed entries
        val_parts = [[] for _ in range(4)]
        if fortran:  # memory order t, m, c: read blocks of whole time steps
            per_t = 4 * M
            tb = max(1, _CHUNK_BYTES // max(per_t * item, 1))
            for t0 in range(0, T, tb):
                nt = min(tb, T - t0)
                buf = _read_exact(fp, per_t * nt * item)
                if len(buf) != per_t * nt * item:
                    _fail(path, key, f"{4 * M * T} values", "a truncated array")
                blk = np.frombuffer(buf, dtype=dtype).reshape((4, M, nt), order="F")
                for c in range(4):
                    _collect(blk[c], 0, t0, T, idx_parts[c], val_parts[c], path, key)
        else:  # memory order c, m, t: read blocks of whole landmark rows
            mb = max(1, _CHUNK_BYTES // max(T * item, 1))
            for c in range(4):
                for m0 in range(0, M, mb):
                    nm = min(mb, M - m0)
                    buf = _read_exact(fp, nm * T * item)
                    if len(buf) != nm * T * item:
                        _fail(path, key, f"{4 * M * T} values", "a truncated array")
                    blk = np.frombuffer(buf, dtype=dtype).reshape(nm, T)
                    _collect(blk, m0, 0, T, idx_parts[c], val_parts[c], path, key)
    idx, vals = [], []
    for c in range(4):
        i = np.concatenate(idx_parts[c]) if idx_parts[c] else np.zeros(0, np.int64)
        v = np.concatenate(val_parts[c]) if val_parts[c] else np.zeros(0)
        if fortran:
            o = np.argsort(i, kind="stable")
            i, v = i[o], v[o]
        idx.append(i)
        vals.append(v)
    if not all(len(idx[c]) == len(idx[0]) and np.array_equal(idx[c], idx[0]) for c in range(4)):
        every = np.concatenate(idx)
        u, counts = np.unique(every, return_counts=True)
        bad = u[counts < 4][0]
        m, t = divmod(int(bad), T)
        missing = [name for c, name in enumerate(["uL", "vL", "uR", "vR"])
                   if not np.isin(bad, idx[c])]
        _fail(path, key, "each column (one landmark at one step) either all four -1 "
              "(unobserved) or none -1",
              f"landmark {m} at step {t} with only {', '.join(missing)} = -1 "
              f"({int(np.sum(counts < 4))} such columns)")
    flat = idx[0]
    m, t = np.divmod(flat, T)
    z = np.stack(vals, axis=1)
    order = np.lexsort((m, t))  # by step, then landmark
    return t[order].astype(np.int64), m[order].astype(np.int64), z[order], M, T


def _collect(blk, m0, t0, T, idx_out, val_out, path, key):
    if not np.isfinite(blk).all():
        bad = np.argwhere(~np.isfinite(blk))[0]
        _fail(path, key, "finite values (or -1 where unobserved)",
              f"{blk[tuple(bad)]} at landmark {m0 + bad[0]}, step {t0 + bad[1]}")
    obs = blk != -1
    mm, tt = np.nonzero(obs)
    idx_out.append((mm + m0).astype(np.int64) * T + (tt + t0))
    val_out.append(blk[mm, tt].astype(np.float64))


def _member_names(zf):
    return {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}


def _get(npz, path, key):
    try:
        a = npz[key]
    except ValueError as err:
        if "allow_pickle" in str(err) or "Object arrays" in str(err):
            _fail(path, key, "a numeric array (object arrays are refused: they can run code)",
                  "an object array")
        _fail(path, key, "a readable .npy array", f"an unreadable entry ({err})")
    if a.dtype.hasobject:
        _fail(path, key, "a numeric array (object arrays are refused)", "an object array")
    return a


def _numeric(a, path, key, shape_text, ok):
    if a.dtype.kind not in "fiu":
        _fail(path, key, f"a float array of shape {shape_text}", f"dtype {a.dtype}")
    if not ok(a.shape):
        _fail(path, key, f"shape {shape_text}", f"shape {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        _fail(path, key, "finite values", f"{a[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return a


def _check_pose(P, path, key):
    R = P[:3, :3]
    err_R = np.abs(R.T @ R - np.eye(3)).max()
    if not np.allclose(P[3], [0, 0, 0, 1], atol=1e-9) or err_R > 1e-3 or np.linalg.det(R) < 0:
        _fail(path, key, "a rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)",
              f"{np.array2string(P, precision=4, separator=',').replace(chr(10), '')}")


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
    if not path.exists():
        raise DataFileNotFound(f"{path}: no such file (expected a course .npz data file)")
    if path.is_dir():
        _fail(path, None, "an .npz file", "a directory")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        with open(path, "rb") as fh:
            head = fh.read(6)
        found = "a .npy file (a single array)" if head == b"\x93NUMPY" else "not a zip archive"
        _fail(path, None, "an .npz archive (a zip of .npy arrays, as np.savez writes)", found)
    with zf:
        members = _member_names(zf)
        try:
            npz = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as err:  # pragma: no cover - zip already opened fine
            _fail(path, None, "an .npz archive", f"an unreadable file ({err})")
        with npz:
            return _load_npz(path, zf, members, npz, extrinsic, quiet, name)


def _load_npz(path, zf, members, npz, extrinsic, quiet, name):
    keys = set(members)
    for key in _REQUIRED:
        if key not in keys:
            _fail(path, key, "this key (course keys: time_stamps, features, linear_velocity, "
                  "angular_velocity, K, b, imu_T_cam)", f"only {sorted(keys)}")
    resolved = {}
    for key, names in _ALIASES.items():
        have = [n for n in names if n in keys]
        if not have:
            _fail(path, key, f"one of the keys {list(names)}", f"only {sorted(keys)}")
        resolved[key] = have[0]

    t = _numeric(_get(npz, path, "time_stamps"), path, "time_stamps", "(1, T)",
                 lambda s: len(s) == 2 and s[0] == 1 or len(s) == 1).reshape(-1)
    T = len(t)
    if T < 2:
        _fail(path, "time_stamps", "at least 2 time steps", f"{T}")
    dt = np.diff(t)
    if not (dt > 0).all():
        k = int(np.argmax(~(dt > 0)))
        _fail(path, "time_stamps", "strictly increasing time stamps",
              f"t[{k + 1}] = {float(t[k + 1]):.6f} after t[{k}] = {float(t[k]):.6f}")

    def vel(key):
        a = _numeric(_get(npz, path, key), path, key, f"(3, {T})", lambda s: s == (3, T))
        return np.ascontiguousarray(a.T)

    v = vel("linear_velocity")
    w = vel(resolved["angular_velocity"])
    K = _numeric(_get(npz, path, "K"), path, "K", "(3, 3)", lambda s: s == (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])):
        _fail(path, "K", "intrinsics [[fsu,0,cu],[0,fsv,cv],[0,0,1]] with fsu, fsv > 0",
              np.array2string(K, separator=",").replace("\n", ""))
    b = _numeric(_get(npz, path, "b"), path, "b", "a scalar", lambda s: int(np.prod(s)) == 1)
    b = float(b.reshape(()))
    if not b > 0:
        _fail(path, "b", "a positive stereo baseline (m)", f"b = {b}")
    ekey = resolved["imu_T_cam"]
    E = _numeric(_get(npz, path, ekey), path, ekey, "(4, 4)", lambda s: s == (4, 4))
    _check_pose(E, path, ekey)
    imu_T_cam = E if ekey == "imu_T_cam" else inv_se3(E)

    member = members["features"]
    obs_step, obs_landmark, obs_z, M, T_f = _dense_to_sparse(zf, member, path)
    if T_f != T:
        _fail(path, "features", f"shape (4, M, {T}) (T from time_stamps)", f"T = {T_f}")

    gt_poses = gt_landmarks = gt_outlier = None
    meta = {}
    if "gt_poses" in keys:
        gt_poses = _numeric(_get(npz, path, "gt_poses"), path, "gt_poses", f"({T}, 4, 4)",
                            lambda s: s == (T, 4, 4))
    if "gt_landmarks" in keys:
        gt_landmarks = _numeric(_get(npz, path, "gt_landmarks"), path, "gt_landmarks",
                                f"(3, {M})", lambda s: s == (3, M)).T.copy()
    if "gt_outlier" in keys:
        pairs = _get(npz, path, "gt_outlier")
        if pairs.dtype.kind not in "iu" or pairs.ndim != 2 or pairs.shape[1] != 2:
            _fail(path, "gt_outlier", "an int array of (step, landmark) pairs, shape (n, 2)",
                  f"dtype {pairs.dtype}, shape {pairs.shape}")
        key_obs = obs_step * M + obs_landmark  # sorted (by step, then landmark)
        key_out = pairs[:, 0].astype(np.int64) * M + pairs[:, 1]
        pos = np.searchsorted(key_obs, key_out)
        ok = (pos < len(key_obs)) & (key_obs[np.minimum(pos, len(key_obs) - 1)] == key_out)
        if not ok.all():
            s, m = pairs[~ok][0]
            _fail(path, "gt_outlier", "(step, landmark) pairs of observed features",
                  f"({s}, {m}), which is not observed")
        gt_outlier = np.zeros(len(obs_step), bool)
        gt_outlier[pos] = True
    if "meta_json" in keys:
        mj = _get(npz, path, "meta_json")
        if mj.dtype.kind != "U" or mj.shape != ():
            _fail(path, "meta_json", "a 0-d string array", f"dtype {mj.dtype}, shape {mj.shape}")
        try:
            meta = json.loads(str(mj))
        except json.JSONDecodeError as err:
            _fail(path, "meta_json", "a JSON object", f"invalid JSON ({err})")
        if not isinstance(meta, dict):
            _fail(path, "meta_json", "a JSON object", type(meta).__name__)

    ds = Dataset(time_stamps=t, obs_step=obs_step, obs_landmark=obs_landmark, obs_z=obs_z,
                 n_landmarks=int(M), linear_velocity=v, angular_velocity=w, K=K, b=b,
                 imu_T_cam=imu_T_cam, gt_poses=gt_poses, gt_landmarks=gt_landmarks, meta=meta,
                 name=name or path.stem, gt_outlier=gt_outlier)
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
    ds.imu_T_cam = extrinsic_candidates(imu_T_cam)[choice]
    ds.meta = dict(meta, extrinsic_check=result)
    return ds


def _medians_text(result) -> str:
    if not result.get("n_pairs"):
        return "no frame-to-frame pairs to check (kept as stored)"
    med = result["medians"]
    parts = ", ".join(f"{k} {med[k]:.1f} px" for k in EXTRINSIC_CANDIDATES)
    return f"median frame-to-frame reprojection error {parts} ({result['n_pairs']} pairs)"


# ====================================================================== saving
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _zinfo(name: str, size: int) -> zipfile.ZipInfo:
    zi = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    zi.compress_type = zipfile.ZIP_DEFLATED
    zi.create_system = 3
    zi.external_attr = 0o644 << 16
    zi.file_size = size  # lets zipfile decide on zip64 deterministically
    return zi


def _write_array(zf: zipfile.ZipFile, key: str, a: np.ndarray) -> None:
    buf = io.BytesIO()
    a = np.asarray(a)
    np.lib.format.write_array(buf, a if a.flags.c_contiguous else a.copy(order="C"),
                              allow_pickle=False)
    data = buf.getvalue()
    with zf.open(_zinfo(key + ".npy", len(data)), "w") as fp:
        fp.write(data)


def _write_features(zf: zipfile.ZipFile, ds: Dataset, dtype) -> None:
    """Write the dense (4, M, T) array in C order, piece by piece, never holding all of it."""
    M, T = ds.n_landmarks, ds.n_steps
    dtype = np.dtype(dtype)
    header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
              "shape": (4, M, T)}
    hbuf = io.BytesIO()
    np.lib.format.write_array_header_1_0(hbuf, header)
    size = len(hbuf.getvalue()) + 4 * M * T * dtype.itemsize
    order = np.argsort(ds.obs_landmark, kind="stable")
    lm, st, z = ds.obs_landmark[order], ds.obs_step[order], ds.obs_z[order].astype(dtype)
    mb = max(1, _CHUNK_BYTES // max(T * dtype.itemsize, 1))
    bounds = np.searchsorted(lm, np.arange(0, M + mb, mb))
    with zf.open(_zinfo("features.npy", size), "w") as fp:
        fp.write(hbuf.getvalue())
        for c in range(4):
            for j, m0 in enumerate(range(0, M, mb)):
                nm = min(mb, M - m0)
                blk = np.full((nm, T), -1, dtype=dtype)
                a, b = bounds[j], bounds[j + 1]
                blk[lm[a:b] - m0, st[a:b]] = z[a:b, c]
                fp.write(blk.tobytes())


def save(path, dataset: Dataset, *, features_dtype="float32") -> Path:
    """Write ``dataset`` as a course .npz file, bit-for-bit reproducibly.

    Keys: the course's (``imu_T_cam`` as used by the dataset), plus ``gt_poses``,
    ``gt_landmarks``, ``gt_outlier`` ((n, 2) int (step, landmark) pairs) and ``meta_json``
    when present. ``features`` is stored as ``features_dtype`` (float32 halves the size;
    the error is below 1e-4 px for images of KITTI size). The zip is written with a fixed
    date (1980-01-01) and a fixed entry order, so equal datasets give equal bytes."""
    path = Path(path)
    ds = dataset
    entries = [
        ("time_stamps", np.asarray(ds.time_stamps, np.float64).reshape(1, -1)),
        ("linear_velocity", np.asarray(ds.linear_velocity, np.float64).T),
        ("angular_velocity", np.asarray(ds.angular_velocity, np.float64).T),
        ("K", np.asarray(ds.K, np.float64)),
        ("b", np.array(float(ds.b))),
        ("imu_T_cam", np.asarray(ds.imu_T_cam, np.float64)),
    ]
    if ds.gt_poses is not None:
        entries.append(("gt_poses", np.asarray(ds.gt_poses, np.float64)))
    if ds.gt_landmarks is not None:
        entries.append(("gt_landmarks", np.asarray(ds.gt_landmarks, np.float64).T))
    if ds.gt_outlier is not None:
        sel = np.asarray(ds.gt_outlier, bool)
        entries.append(("gt_outlier", np.stack([ds.obs_step[sel], ds.obs_landmark[sel]],
                                               axis=1).astype(np.int64)))
    meta = {k: v for k, v in ds.meta.items() if k != "extrinsic_check"}
    if meta:
        entries.append(("meta_json", np.array(json.dumps(meta, sort_keys=True))))
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        _write_features(zf, ds, features_dtype)
        for key, a in entries:
            _write_array(zf, key, a)
    tmp.replace(path)
    return path


# ====================================================================== subsampling
def subsample(ds: Dataset, every: int | None = None, most_observed: int | None = None,
              first: int | None = None) -> Dataset:
    """A smaller dataset: the first ``first`` steps; then every ``every``-th landmark, or the
    ``most_observed`` landmarks seen most often (in those steps). Landmarks are renumbered in
    their original order; ``gt_landmarks`` and ``gt_outlier`` stay aligned."""
    if sum(x is not None for x in (every, most_observed)) > 1:
        raise ValueError("subsample: give at most one of every= and most_observed=")
    T = ds.n_steps if first is None else int(first)
    if not 2 <= T <= ds.n_steps:
        raise ValueError(f"subsample: first must be in [2, {ds.n_steps}], got {first}")
    rows = ds.obs_step < T
    M = ds.n_landmarks
    keep = np.ones(M, bool)
    if every is not None:
        if int(every) < 1:
            raise ValueError(f"subsample: every must be >= 1, got {every}")
        keep = np.arange(M) % int(every) == 0
    elif most_observed is not None:
        if int(most_observed) < 0:
            raise ValueError(f"subsample: most_observed must be >= 0, got {most_observed}")
        counts = np.bincount(ds.obs_landmark[rows], minlength=M)
        top = np.argsort(-counts, kind="stable")[: int(most_observed)]
        keep = np.zeros(M, bool)
        keep[top] = True
    new_id = np.cumsum(keep) - 1
    rows &= keep[ds.obs_landmark]
    meta = dict(ds.meta, subsample={"every": every, "most_observed": most_observed, "first": T})
    return Dataset(
        time_stamps=ds.time_stamps[:T].copy(), obs_step=ds.obs_step[rows].copy(),
        obs_landmark=new_id[ds.obs_landmark[rows]], obs_z=ds.obs_z[rows].copy(),
        n_landmarks=int(keep.sum()), linear_velocity=ds.linear_velocity[:T].copy(),
        angular_velocity=ds.angular_velocity[:T].copy(), K=ds.K.copy(), b=ds.b,
        imu_T_cam=ds.imu_T_cam.copy(),
        gt_poses=None if ds.gt_poses is None else ds.gt_poses[:T].copy(),
        gt_landmarks=None if ds.gt_landmarks is None else ds.gt_landmarks[keep].copy(),
        meta=meta, name=ds.name,
        gt_outlier=None if ds.gt_outlier is None else ds.gt_outlier[rows].copy())


# ====================================================================== extrinsic check
def extrinsic_candidates(imu_T_cam) -> dict:
    """The three readings of a stored extrinsic: raw, IMU-side flip, camera-side flip."""
    E = np.asarray(imu_T_cam, dtype=float)
    return {"raw": E, "flip": FLIP @ E, "flip_camera": E @ FLIP}


def frame_to_frame_pairs(ds: Dataset):
    """Row indices (i, j) of the observations of one landmark at consecutive steps t, t+1."""
    M = max(ds.n_landmarks, 1)
    key = ds.obs_step.astype(np.int64) * M + ds.obs_landmark  # sorted
    nxt = key + M
    j = np.searchsorted(key, nxt)
    j_c = np.minimum(j, len(key) - 1)
    ok = (j < len(key)) & (key[j_c] == nxt)
    i = np.nonzero(ok)[0]
    return i, j_c[ok]


CHECK_LIMITS = TriangulationLimits(min_disparity=1.0, min_depth=1.0, max_depth=np.inf)
"""Pairs used by the extrinsic check: every disparity above 1 px. Far points are kept on
purpose: their pixels move with the rotation only, which is what a wrong extrinsic gets wrong."""


def frame_to_frame_errors(ds: Dataset, imu_T_cam, limits: TriangulationLimits = CHECK_LIMITS
                          ) -> np.ndarray:
    """Pixel error norms of each frame-to-frame pair under one extrinsic.

    The landmark is triangulated at step t (valid disparity and depth), moved into the
    IMU frame of step t+1 with the measured twist, ``T_{t+1} = T_t exp(τ_t u_t^)``, so
    ``s_{t+1} = exp(τ_t u_t^)⁻¹ s_t``, and projected; returns (n_pairs,) ``|z_pred - z|``."""
    i, j = frame_to_frame_pairs(ds)
    p_cam, _, valid = triangulate(ds.obs_z[i], ds.K, ds.b, limits)
    i, j, p_cam = i[valid], j[valid], p_cam[valid]
    if len(i) == 0:
        return np.zeros(0)
    steps = ds.obs_step[i]
    rel_inv = inv_se3(exp_se3(ds.tau[:, None] * ds.twists[:-1]))  # (T-1, 4, 4)
    E = np.asarray(imu_T_cam, dtype=float)
    A = rel_inv @ E  # camera(t) -> IMU(t+1), per step
    full = inv_se3(E) @ A  # camera(t) -> camera(t+1)
    G = full[steps]
    q = np.einsum("nij,nj->ni", G[:, :3, :3], p_cam) + G[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        z_pred = pixels(ds.K_s, q)
        err = np.linalg.norm(z_pred - ds.obs_z[j], axis=1)
    err[~np.isfinite(err) | (q[:, 2] <= 0)] = np.inf
    return err


def check_extrinsic(ds: Dataset, limits: TriangulationLimits = CHECK_LIMITS) -> dict:
    """Which reading of ``ds.imu_T_cam`` makes the file self-consistent.

    For each candidate ("raw", "flip" = ``diag(1,-1,-1,1) @ imu_T_cam``, "flip_camera" =
    ``imu_T_cam @ diag(1,-1,-1,1)``) the median frame-to-frame stereo reprojection error
    (:func:`frame_to_frame_errors`) over all pairs with a disparity above
    ``limits.min_disparity``; the smallest median wins. On the course's real 03:
    flip 3.1 px, raw 8.8 px, flip_camera 12.7 px (with points up to 60 m only: 3.9, 11.4, 25.1).
    Returns ``{"medians": {name: px}, "choice": name, "n_pairs": n}`` (JSON-ready)."""
    cands = extrinsic_candidates(ds.imu_T_cam)
    medians, n = {}, 0
    for name_, E in cands.items():
        err = frame_to_frame_errors(ds, E, limits)
        n = len(err)
        medians[name_] = float(np.median(err)) if n else float("nan")
    choice = min(medians, key=lambda k: medians[k]) if n else "raw"
    return {"medians": medians, "choice": choice, "n_pairs": int(n)}
