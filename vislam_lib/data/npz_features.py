"""The chunked reader of a course file's ``features`` entry.

The dense ``4 x M x T`` array of a course file is almost all -1 and can be larger than the
memory a student's machine has. It is streamed out of the zip in pieces of
:data:`CHUNK_BYTES` and kept sparse: one row ``(step, landmark, [uL, vL, uR, vR])`` per
observation (CONTRIBUTING.md §2).
"""

from __future__ import annotations

import zipfile
from tokenize import TokenError

import numpy as np

from .errors import fail

__all__ = ["CHUNK_BYTES", "dense_to_sparse"]

CHUNK_BYTES = 1 << 24  # the features array is read and written in pieces of 16 MB
_CHANNELS = ("uL", "vL", "uR", "vR")


def _one_line(err) -> str:
    return " ".join(str(err).split())


def dense_to_sparse(zf: zipfile.ZipFile, member: str, path, key="features"):
    """Stream the dense (4, M, T) features entry into sparse form without holding it.

    Returns (obs_step, obs_landmark, obs_z (n, 4) float64, M, T), sorted by (step, landmark).
    Checks: shape, float dtype, finite values, columns all -1 or none -1."""
    with zf.open(member) as fp:
        shape, fortran, dtype = _features_header(fp, path, key)
        _, M, T = shape
        read_blocks = _read_step_blocks if fortran else _read_landmark_blocks
        idx_parts, val_parts = read_blocks(fp, dtype, M, T, path, key)
    idx, vals = _merge_blocks(idx_parts, val_parts, sort=fortran)
    _check_columns(idx, T, path, key)
    return _observations(idx[0], vals, M, T)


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
    except (ValueError, SyntaxError, TokenError, TypeError, KeyError) as err:
        # a damaged header: numpy parses it with ast/tokenize, which raise their own errors
        # (a damaged zip member is the caller's to report: it names the member)
        fail(path, key, "a .npy array", f"an unreadable entry ({type(err).__name__}: "
             f"{_one_line(err)})")


def _features_header(fp, path, key):
    """The header of the features entry, checked: a numeric (4, M, T) array."""
    shape, fortran, dtype = _read_header(fp, path, key)
    if dtype.hasobject:
        fail(path, key, "a numeric array (object arrays are refused: they can run code)",
             f"dtype {dtype}")
    if dtype.kind not in "fiu":
        fail(path, key, "a float array", f"dtype {dtype}")
    if len(shape) != 3 or shape[0] != 4:
        fail(path, key, "shape (4, M, T)", f"shape {shape}")
    return shape, fortran, dtype


def _read_exact(fp, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        c = fp.read(n - got)
        if not c:
            break
        chunks.append(c)
        got += len(c)
    return b"".join(chunks)


def _read_block(fp, n_bytes: int, M: int, T: int, path, key) -> bytes:
    buf = _read_exact(fp, n_bytes)
    if len(buf) != n_bytes:
        fail(path, key, f"{4 * M * T} values", "a truncated array")
    return buf


def _read_step_blocks(fp, dtype, M, T, path, key):
    """Fortran order (memory order t, m, c): read blocks of whole time steps. Returns, per
    channel, the lists of flat indices ``m*T + t`` and values of the observed entries."""
    item = dtype.itemsize
    idx_parts = [[] for _ in range(4)]
    val_parts = [[] for _ in range(4)]
    per_t = 4 * M
    tb = max(1, CHUNK_BYTES // max(per_t * item, 1))
    for t0 in range(0, T, tb):
        nt = min(tb, T - t0)
        buf = _read_block(fp, per_t * nt * item, M, T, path, key)
        blk = np.frombuffer(buf, dtype=dtype).reshape((4, M, nt), order="F")
        for c in range(4):
            _collect(blk[c], 0, t0, T, idx_parts[c], val_parts[c], path, key)
    return idx_parts, val_parts


def _read_landmark_blocks(fp, dtype, M, T, path, key):
    """C order (memory order c, m, t): read blocks of whole landmark rows; returns as
    :func:`_read_step_blocks` does."""
    item = dtype.itemsize
    idx_parts = [[] for _ in range(4)]
    val_parts = [[] for _ in range(4)]
    mb = max(1, CHUNK_BYTES // max(T * item, 1))
    for c in range(4):
        for m0 in range(0, M, mb):
            nm = min(mb, M - m0)
            buf = _read_block(fp, nm * T * item, M, T, path, key)
            blk = np.frombuffer(buf, dtype=dtype).reshape(nm, T)
            _collect(blk, m0, 0, T, idx_parts[c], val_parts[c], path, key)
    return idx_parts, val_parts


def _collect(blk, m0, t0, T, idx_out, val_out, path, key):
    if not np.isfinite(blk).all():
        bad = np.argwhere(~np.isfinite(blk))[0]
        fail(path, key, "finite values (or -1 where unobserved)",
             f"{blk[tuple(bad)]} at landmark {m0 + bad[0]}, step {t0 + bad[1]}")
    obs = blk != -1
    mm, tt = np.nonzero(obs)
    idx_out.append((mm + m0).astype(np.int64) * T + (tt + t0))
    val_out.append(blk[mm, tt].astype(np.float64))


def _merge_blocks(idx_parts, val_parts, sort: bool):
    """Per channel, the flat indices and values of all blocks, in flat-index order (blocks
    of time steps, ``sort``, come out of order)."""
    idx, vals = [], []
    for c in range(4):
        i = np.concatenate(idx_parts[c]) if idx_parts[c] else np.zeros(0, np.int64)
        v = np.concatenate(val_parts[c]) if val_parts[c] else np.zeros(0)
        if sort:
            o = np.argsort(i, kind="stable")
            i, v = i[o], v[o]
        idx.append(i)
        vals.append(v)
    return idx, vals


def _check_columns(idx, T, path, key):
    """Every column (one landmark at one step) is observed in all four channels or none."""
    if all(len(idx[c]) == len(idx[0]) and np.array_equal(idx[c], idx[0]) for c in range(4)):
        return
    every = np.concatenate(idx)
    u, counts = np.unique(every, return_counts=True)
    bad = u[counts < 4][0]
    m, t = divmod(int(bad), T)
    missing = [name for c, name in enumerate(_CHANNELS) if not np.isin(bad, idx[c])]
    fail(path, key, "each column (one landmark at one step) either all four -1 "
         "(unobserved) or none -1",
         f"landmark {m} at step {t} with only {', '.join(missing)} = -1 "
         f"({int(np.sum(counts < 4))} such columns)")


def _observations(flat, vals, M, T):
    """(obs_step, obs_landmark, obs_z, M, T) from flat indices ``m*T + t``, sorted by step,
    then landmark."""
    m, t = np.divmod(flat, T)
    z = np.stack(vals, axis=1)
    order = np.lexsort((m, t))  # by step, then landmark
    return t[order].astype(np.int64), m[order].astype(np.int64), z[order], M, T
