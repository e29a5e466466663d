"""The cost of a joint EKF update, measured (lesson 04, ``benchmarks/slam.py``, CONTRIBUTING.md §3).

- :func:`update_cost`: the steps of a SLAM run that had a joint update, as ``(N, m, seconds)``;
- :func:`syrk_seconds`: the wall time of one BLAS ``syrk`` of the same size, the physical
  limit of one update on this machine.

>>> N, m, t = update_cost([6, 30, 42], [0, 16, 24], [0.0, 1e-3, 2e-3])
>>> N.tolist(), m.tolist()
([6, 30], [16, 24])
"""

from __future__ import annotations

import numpy as np

__all__ = ["update_cost", "syrk_seconds"]


def update_cost(state_size, update_rows, update_time):
    """The steps of a SLAM run that had a joint update, as ``(N, m, seconds)`` arrays.

    Inputs are (T,) per step, as in ``SlamResult.state_size``, ``update_rows``,
    ``update_time``. ``N`` is the state dimension the update ran on: the size after the
    previous step (new landmarks enter, and old ones leave, after the update); ``m`` the
    rows of its H (3k for k stereo observations after the exact 4 -> 3 compression)."""
    size = np.asarray(state_size)
    rows = np.asarray(update_rows)
    secs = np.asarray(update_time, dtype=float)
    if not size.shape == rows.shape == secs.shape or size.ndim != 1:
        raise ValueError(f"update_cost: expected three (T,) arrays, got shapes {size.shape}, "
                         f"{rows.shape}, {secs.shape}")
    before = np.r_[size[:1], size[:-1]]
    had = rows > 0
    return before[had].astype(int), rows[had].astype(int), secs[had]


def syrk_seconds(N: int, m: int, repeats: int = 5, seed: int = 0) -> float:
    """Median wall time (s) of one BLAS ``dsyrk`` forming ``B Bᵀ`` (N x N, one triangle)
    from a random (N, m) Fortran-ordered B: the ``N² m`` multiply-adds of the symmetric
    downdate, the physical limit of one joint update (CONTRIBUTING.md §3). It runs on the
    threads BLAS has now: wrap it in ``threadpoolctl.threadpool_limits`` to match the filter."""
    import time

    from scipy.linalg.blas import dsyrk

    B = np.asfortranarray(np.random.default_rng(seed).standard_normal((int(N), int(m))))
    times = []
    for _ in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        dsyrk(1.0, B)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))
