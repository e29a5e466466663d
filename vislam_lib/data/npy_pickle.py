"""Reading the newest course year's ``XX.npy`` files, without ever running pickled code.

Such a file is one .npy array of dtype object holding a pickled dict (CONTRIBUTING.md §2):

==============  ==========  ===========================================================
key             shape       meaning
==============  ==========  ===========================================================
``timestamps``  T (or 1xT)  UNIX time (s), strictly increasing
``features``    4 x M x T   ``[uL, vL, uR, vR]`` px, -1 unobserved
``v_t``         T x 3       v, IMU frame (m/s) (transposed against the older files)
``w_t``         T x 3       ω, IMU frame (rad/s)
``K_l``         3 x 3       left intrinsics
``K_r``         3 x 3       right intrinsics (rectified: the same fsu, fsv, cv)
``extL_T_imu``  4 x 4       IMU -> left camera
``extR_T_imu``  4 x 4       IMU -> right camera
==============  ==========  ===========================================================

The public starter code reads it with ``np.load(..., allow_pickle=True).item()``, which runs
whatever the pickle names. :func:`load_npy` unpickles with :class:`SafeUnpickler`, whose
``find_class`` admits only what numpy's own pickles of arrays reference (the array
reconstructor, ``ndarray``, ``dtype``, the scalar constructor, the buffer reader of
protocol 5); anything else is a one-line :class:`DataError` naming the file and the refused
class, and nothing of it runs. The dict then becomes a :class:`Dataset`: the baseline from
the two extrinsics (the right camera must be the left one moved along one axis, rectified
stereo), ``K_s`` from the left intrinsics (a different right ``cu`` is moved into the right
pixels), and the camera frame (optical, or x forward, y left, z up with the starter code's
camera-to-optical rotation) chosen by the extrinsic check (:data:`NPY_READINGS`).
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from ..core.lie import inv_se3, log_so3
from .dataset import Dataset
from .errors import DataError, DataFileNotFound, fail
from .extrinsic import NPY_READINGS
from .npz_features import _check_columns, _collect, _merge_blocks, _observations

__all__ = ["SafeUnpickler", "load_npy", "NPY_KEYS", "SAFE_GLOBALS"]

NPY_KEYS = ("timestamps", "features", "v_t", "w_t", "K_l", "K_r", "extL_T_imu", "extR_T_imu")

#: the (module, name) pairs numpy's pickles of arrays reference, numpy 1.x and 2.x
SAFE_GLOBALS = frozenset(
    (mod, name)
    for pkg in ("numpy.core", "numpy._core")
    for mod, name in ((f"{pkg}.multiarray", "_reconstruct"), (f"{pkg}.multiarray", "scalar"),
                      (f"{pkg}.numeric", "_frombuffer"))
) | {("numpy", "ndarray"), ("numpy", "dtype")}

#: rectified stereo: the right camera's rotation from the left (rad) and its offset off the
#: baseline's axis (a share of the baseline) may be at most these
RECTIFIED_ROTATION = 1e-3
RECTIFIED_OFFSET = 1e-3


class SafeUnpickler(pickle.Unpickler):
    """An unpickler that builds numpy arrays, dtypes and plain containers only: every other
    global is refused before it is looked up, so no pickled code runs."""

    def __init__(self, fp, path):
        super().__init__(fp)
        self.path = path

    def find_class(self, module, name):
        if (module, name) in SAFE_GLOBALS:
            return super().find_class(module, name)
        fail(self.path, None, "a pickle of numpy arrays and plain containers only (the course's "
             ".npy format)", f"a pickle that asks for '{module}.{name}', refused unrun")


def load_npy(path, extrinsic: str = "auto", *, quiet: bool = False, name: str | None = None
             ) -> Dataset:
    """Load a newest-year ``XX.npy`` course file into a sparse :class:`Dataset` (the module
    docstring gives the keys). ``extrinsic``: "auto" tests the readings :data:`NPY_READINGS`
    (the camera frame as stored, or "optical": the starter code's camera-to-optical rotation)
    and applies the winner; any reading's name forces it."""
    from .npz_reader import _apply_extrinsic, _check_pixels

    path = Path(path)
    d = _read_dict(path)
    t = _vector(d, path, "timestamps")
    T = len(t)
    if T < 2 or not np.all(np.diff(t) > 0):
        fail(path, "timestamps", "at least 2 strictly increasing time stamps",
             f"{T} stamps" if T < 2 else "stamps that do not increase")
    v = _array(d, path, "v_t", (T, 3))
    w = _array(d, path, "w_t", (T, 3))
    K_l, K_r = _intrinsics(d, path, "K_l"), _intrinsics(d, path, "K_r")
    _check_rectified_intrinsics(path, K_l, K_r)
    L, R = _rigid(d, path, "extL_T_imu"), _rigid(d, path, "extR_T_imu")
    b, axis = _baseline(path, L, R)
    F = d["features"]
    if not isinstance(F, np.ndarray) or F.ndim != 3 or F.shape[0] != 4 or F.shape[2] != T:
        fail(path, "features", f"an array of shape (4, M, {T})",
             f"{type(F).__name__} of shape {getattr(F, 'shape', None)}")
    obs_step, obs_landmark, obs_z, M = _sparse(_numeric(F, path, "features"), path)
    obs_z[:, 2] += K_l[0, 2] - K_r[0, 2]  # one cu for both images
    _check_pixels(obs_step, obs_landmark, obs_z, path, {})
    meta = {"format": "npy-pickle", "extrinsic_readings": list(NPY_READINGS),
            "baseline_axis": axis, "right_cu_shift_px": float(K_l[0, 2] - K_r[0, 2])}
    ds = Dataset(time_stamps=t, obs_step=obs_step, obs_landmark=obs_landmark, obs_z=obs_z,
                 n_landmarks=int(M), linear_velocity=v, angular_velocity=w, K=K_l, b=b,
                 imu_T_cam=inv_se3(L), meta=meta, name=name or path.stem)
    if extrinsic not in ("auto", *NPY_READINGS):
        raise ValueError(f"load: extrinsic of a .npy course file must be 'auto' or one of "
                         f"{list(NPY_READINGS)}, got {extrinsic!r}")
    return _apply_extrinsic(ds, path, extrinsic, quiet)


# ---------------------------------------------------------------- the pickle
def _read_dict(path: Path) -> dict:
    """The dict of the file, unpickled by :class:`SafeUnpickler`, every key present."""
    if not path.exists():
        raise DataFileNotFound(f"{path}: no such file (expected a course .npy data file)")
    if path.is_dir():
        fail(path, None, "a .npy file", "a directory")
    try:
        raw = path.read_bytes()
    except OSError as err:
        fail(path, None, "a readable .npy file", f"a file that cannot be read "
             f"({err.strerror or err})")
    fp = io.BytesIO(raw)
    try:
        version = np.lib.format.read_magic(fp)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, _, dtype = read_header(fp)
    except ValueError as err:
        fail(path, None, "a .npy file (it starts with the .npy magic bytes)",
             f"not a .npy file ({' '.join(str(err).split())})")
    if dtype.hasobject:
        try:
            obj = SafeUnpickler(fp, path).load()
        except DataError:
            raise
        except Exception as err:  # a damaged pickle: any error of the unpickler
            fail(path, None, "an intact pickled dict", f"a damaged pickle ({type(err).__name__}: "
                 f"{' '.join(str(err).split())})")
    else:
        fail(path, None, "a pickled dict of arrays (the newest course format)",
             f"a .npy file holding a plain array of dtype {dtype} and shape {shape}")
    if isinstance(obj, np.ndarray) and obj.shape == () and obj.dtype.hasobject:
        obj = obj.item()
    if not isinstance(obj, dict):
        fail(path, None, "a pickled dict of arrays", f"a pickled {type(obj).__name__}")
    missing = [k for k in NPY_KEYS if k not in obj]
    if missing:
        fail(path, missing[0], f"this key (the keys: {', '.join(NPY_KEYS)})",
             f"only {sorted(map(str, obj))}")
    return obj


# ---------------------------------------------------------------- the arrays
def _numeric(a, path, key) -> np.ndarray:
    """``a`` itself, refused unless it is an array of numbers (read as stored: no copy, as the
    dense features array is large)."""
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
        fail(path, key, "a numeric array", f"{type(a).__name__}"
             + (f" of dtype {a.dtype}" if isinstance(a, np.ndarray) else ""))
    return a


def _numbers(d, path, key) -> np.ndarray:
    a = _numeric(d[key], path, key).astype(np.float64)
    if not np.isfinite(a).all():
        fail(path, key, "finite values", "NaN or infinity")
    return a


def _vector(d, path, key) -> np.ndarray:
    a = _numbers(d, path, key)
    if a.ndim == 2 and 1 in a.shape:
        a = a.reshape(-1)
    if a.ndim != 1:
        fail(path, key, "shape (T,) or (1, T)", f"shape {a.shape}")
    return a


def _array(d, path, key, shape) -> np.ndarray:
    a = _numbers(d, path, key)
    if a.shape != shape:
        fail(path, key, f"shape {shape} (T x 3: transposed against the older files)",
             f"shape {a.shape}")
    return np.ascontiguousarray(a)


def _intrinsics(d, path, key) -> np.ndarray:
    K = _array(d, path, key, (3, 3))
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])):
        fail(path, key, "intrinsics [[fsu,0,cu],[0,fsv,cv],[0,0,1]] with fsu, fsv > 0",
             np.array2string(K, separator=",").replace("\n", ""))
    return K


def _check_rectified_intrinsics(path, K_l, K_r) -> None:
    """Rectified stereo: the right intrinsics share fsu, fsv and cv with the left (cu may
    differ: it is moved into the right pixels)."""
    same = np.allclose(K_r[[0, 1, 1], [0, 1, 2]], K_l[[0, 1, 1], [0, 1, 2]], rtol=1e-6, atol=1e-6)
    if not same:
        fail(path, "K_r", "the left's fsu, fsv and cv (rectified stereo)",
             f"fsu {K_r[0, 0]:g}, fsv {K_r[1, 1]:g}, cv {K_r[1, 2]:g} against the left's "
             f"{K_l[0, 0]:g}, {K_l[1, 1]:g}, {K_l[1, 2]:g}")


def _rigid(d, path, key) -> np.ndarray:
    from .npz_reader import _is_rigid

    E = _array(d, path, key, (4, 4))
    if not _is_rigid(E):
        fail(path, key, "a rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)",
             np.array2string(E, precision=4, separator=",").replace("\n", ""))
    return E


def _baseline(path, L, R) -> tuple[float, str]:
    """The baseline b (m) and the axis of the left camera frame the right camera sits on:
    ``left_T_right = L R⁻¹`` must be a pure translation (rectified stereo) along one axis,
    "+x" (an optical frame) or "-y" (a frame x forward, y left, z up)."""
    left_T_right = L @ inv_se3(R)
    angle = float(np.linalg.norm(log_so3(left_T_right[:3, :3])))
    tr = left_T_right[:3, 3]
    b = float(np.linalg.norm(tr))
    if angle > RECTIFIED_ROTATION or b == 0:
        fail(path, "extR_T_imu", "the left camera moved along its baseline without rotation "
             "(rectified stereo)", f"a right camera rotated by {angle:.3g} rad from the left, "
             f"{b:.3g} m away")
    i = int(np.argmax(np.abs(tr)))
    off = np.delete(tr, i)
    axis = ("+" if tr[i] > 0 else "-") + "xyz"[i]
    if np.linalg.norm(off) > RECTIFIED_OFFSET * b or axis not in ("+x", "-y"):
        fail(path, "extR_T_imu", "the right camera on the left camera's +x axis (optical "
             "frame) or -y axis (x forward, y left, z up)",
             f"it at {np.array2string(tr, precision=4, separator=', ')} m in the left frame")
    return b, axis


def _sparse(F, path):
    """(obs_step, obs_landmark, obs_z, M) of the dense (4, M, T) features."""
    _, M, T = F.shape
    idx, vals = [[] for _ in range(4)], [[] for _ in range(4)]
    for c in range(4):
        _collect(F[c], 0, 0, T, idx[c], vals[c], path, "features")
    idx, vals = _merge_blocks(idx, vals, sort=False)
    _check_columns(idx, T, path, "features")
    obs_step, obs_landmark, obs_z, M, _ = _observations(idx[0], vals, M, T)
    return obs_step, obs_landmark, obs_z, M

