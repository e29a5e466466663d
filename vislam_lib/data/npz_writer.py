"""Writing a :class:`Dataset` as a course .npz file, bit-for-bit reproducibly
(CONTRIBUTING.md §2: the keys, and the ground truth a simulated file carries), or in the
newest course year's pickled .npy format (:func:`save_npy`, for tests and simulations)."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from ..core.lie import inv_se3
from .atomic import atomic_open
from .dataset import Dataset
from .extrinsic import OPTICAL
from .npz_features import CHUNK_BYTES

__all__ = ["save", "save_npy", "npy_extrinsics"]

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def save(path, dataset: Dataset, *, features_dtype="float32") -> Path:
    """Write ``dataset`` as a course .npz file, bit-for-bit reproducibly.

    Keys: the course's (``imu_T_cam`` as used by the dataset), plus ``gt_poses``,
    ``gt_landmarks``, ``gt_outlier`` ((n, 2) int (step, landmark) pairs) and ``meta_json``
    when present. ``features`` is stored as ``features_dtype`` (float32 halves the size;
    the error is below 1e-4 px for images of KITTI size). The zip is written with a fixed
    date (1980-01-01) and a fixed entry order, so equal datasets give equal bytes. The file
    is written atomically (:mod:`.atomic`: a temporary name unique to the process, then a
    rename), so an interrupt or a parallel writer never leaves a part of it."""
    path = Path(path)
    entries = _course_entries(dataset) + _ground_truth_entries(dataset)
    with atomic_open(path, "w+b") as fh, \
            zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        _write_features(zf, dataset, features_dtype)
        for key, a in entries:
            _write_array(zf, key, a)
    return path


def _course_entries(ds: Dataset) -> list:
    """(key, array) of the course's keys but ``features``, in the course's layout."""
    return [
        ("time_stamps", np.asarray(ds.time_stamps, np.float64).reshape(1, -1)),
        ("linear_velocity", np.asarray(ds.linear_velocity, np.float64).T),
        ("angular_velocity", np.asarray(ds.angular_velocity, np.float64).T),
        ("K", np.asarray(ds.K, np.float64)),
        ("b", np.array(float(ds.b))),
        ("imu_T_cam", np.asarray(ds.imu_T_cam, np.float64)),
    ]


def _ground_truth_entries(ds: Dataset) -> list:
    """(key, array) of the ground truth and the simulator's parameters, where present."""
    entries = []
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
    return entries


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
    mb = max(1, CHUNK_BYTES // max(T * dtype.itemsize, 1))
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


# ---------------------------------------------------------------- the newest year's .npy
def npy_extrinsics(imu_T_cam, b, camera_frame: str = "body"):
    """(extL_T_imu, extR_T_imu) of a left optical extrinsic ``imu_T_cam`` (4, 4) and a
    baseline b (m): IMU -> left and right camera, the right one the left moved by b along the
    optical x, in ``camera_frame`` "optical" or "body" (x forward, y left, z up: a reader
    then needs the camera-to-optical rotation)."""
    left = inv_se3(np.asarray(imu_T_cam, float))  # IMU -> left optical
    shift = np.eye(4)
    shift[0, 3] = -float(b)
    right = shift @ left
    if camera_frame == "optical":
        return left, right
    if camera_frame != "body":
        raise ValueError(f"camera_frame must be 'optical' or 'body', got {camera_frame!r}")
    return OPTICAL.T @ left, OPTICAL.T @ right


def save_npy(path, dataset: Dataset, *, camera_frame: str = "body",
             right_cu_shift: float = 0.0) -> Path:
    """Write ``dataset`` in the newest course year's format: one .npy holding a pickled dict
    (:mod:`vislam_lib.data.npy_pickle` lists the keys), as ``np.save(allow_pickle=True)``
    writes it; no ground truth. ``camera_frame``: see :func:`npy_extrinsics`;
    ``right_cu_shift`` (px): the right intrinsics' cu is the left's plus this, and the right
    pixels move with it. Written atomically."""
    ds = dataset
    L, R = npy_extrinsics(ds.imu_T_cam, ds.b, camera_frame)
    K_r = np.array(ds.K, float)
    K_r[0, 2] += right_cu_shift
    F = ds.features
    seen = F[2] != -1
    F[2][seen] += right_cu_shift
    d = {"timestamps": np.asarray(ds.time_stamps, np.float64), "features": F,
         "v_t": np.asarray(ds.linear_velocity, np.float64),
         "w_t": np.asarray(ds.angular_velocity, np.float64), "K_l": np.asarray(ds.K, float),
         "K_r": K_r, "extL_T_imu": L, "extR_T_imu": R}
    path = Path(path)
    with atomic_open(path, "w+b") as fh:
        np.save(fh, np.array(d, dtype=object), allow_pickle=True)
    return path
