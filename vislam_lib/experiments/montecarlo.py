"""Monte Carlo runs over simulator seeds on both cores (CONTRIBUTING.md §4: NEES over R runs).

``run_monte_carlo(fn, seeds)`` calls ``fn(seed)`` for every seed, in a process pool, and
stacks the results along a new first axis in the order of ``seeds`` (whatever order the
workers finish in). ``fn`` returns an array-like (a number, a list of numbers, an ndarray),
or a tuple, named tuple or dict of them (nested as deep as you like); every run must return
the same structure and shapes.

Rules that make it work in Jupyter:
- ``fn`` must be picklable: a function defined at the top level of an importable module
  (the library, e.g. ``vislam_lib.experiments.montecarlo``), or a ``functools.partial`` of one with
  picklable arguments. A function typed in a notebook cell lives in ``__main__`` and cannot be
  found by a fresh ('spawn') worker; it is refused with a clear error unless 'fork' is used.
- The start method: 'fork' on Linux when the calling process runs a single thread (a plain
  script or pytest): fast, nothing is re-imported. Otherwise 'spawn': a Jupyter kernel runs
  several threads (heartbeat, I/O), and forking a multi-threaded process can deadlock on a lock
  another thread held (Python 3.12+ warns about it). Spawned workers import ``fn``'s module
  afresh (~0.5 s each, once per call) and start with one BLAS thread each, so two workers do
  not fight over two cores. Pass ``start_method=`` to override.
- ``processes=1`` (or a single seed) runs serially in this process: no pool at all.

>>> from vislam_lib.experiments.montecarlo import run_monte_carlo, gaussian_demo
>>> run_monte_carlo(gaussian_demo, [1, 2, 3], processes=1).shape
(3, 4)
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import sys
import threading

import numpy as np

__all__ = ["MonteCarloError", "run_monte_carlo", "stack_results", "choose_start_method",
           "gaussian_demo"]

_BLAS_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class MonteCarloError(ValueError):
    """A Monte Carlo run failed, or ``fn``/its results cannot be used."""


def gaussian_demo(seed: int, n: int = 4) -> np.ndarray:
    """A tiny picklable run for tests and docs: ``n`` standard normal draws of ``seed``."""
    return np.random.default_rng(seed).standard_normal(n)


def choose_start_method() -> str:
    """'fork' on Linux in a single-threaded process, else 'spawn' (see the module notes)."""
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    return "spawn"


class _Run:
    """Picklable wrapper: ``(True, fn(seed))``, or ``(False, message)`` if the run fails, so
    that the parent reports the first failing seed in seed order, whichever finished first."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, seed):
        try:
            return True, self.fn(seed)
        except Exception as err:
            return False, f"run with seed {seed!r} failed: {type(err).__name__}: {err}"


def _unwrap(outcomes: list) -> list:
    for ok, value in outcomes:
        if not ok:
            raise MonteCarloError(value)
    return [value for _, value in outcomes]


def _check_picklable(fn, method: str) -> None:
    try:
        pickle.dumps(fn)
    except Exception as err:
        raise MonteCarloError(
            f"fn must be picklable (a top-level function of an importable module, or a "
            f"functools.partial of one); {fn!r} is not: {err}") from None
    name = getattr(fn, "func", fn)  # functools.partial -> its function
    if method != "fork" and getattr(name, "__module__", None) == "__main__":
        main = sys.modules.get("__main__")
        if getattr(main, "__file__", None) is None or "ipykernel" in sys.modules:
            raise MonteCarloError(
                f"{getattr(name, '__qualname__', fn)!r} is defined in the notebook (__main__); "
                f"'{method}' workers cannot import it. Move it into a module of the library "
                "(e.g. vislam_lib) and import it, or run with processes=1")


def stack_results(results: list):
    """Stack a list of per-run results along a new first axis, keeping the structure:
    tuples (named or not) and dicts are walked, anything else becomes an array."""
    first = results[0]
    if isinstance(first, dict):
        keys = list(first)
        for k, r in enumerate(results):
            if not isinstance(r, dict) or list(r) != keys:
                raise MonteCarloError(f"run {k} returned keys {_keys(r)}, run 0 returned {keys}")
        return {key: stack_results([r[key] for r in results]) for key in keys}
    if isinstance(first, tuple):
        for k, r in enumerate(results):
            if type(r) is not type(first) or len(r) != len(first):
                raise MonteCarloError(f"run {k} returned {type(r).__name__} of length "
                                      f"{_len(r)}, run 0 a {type(first).__name__} of "
                                      f"length {len(first)}")
        out = [stack_results([r[i] for r in results]) for i in range(len(first))]
        return type(first)(*out) if hasattr(first, "_fields") else tuple(out)
    arrays = [np.asarray(r) for r in results]
    for k, a in enumerate(arrays):
        if a.shape != arrays[0].shape:
            raise MonteCarloError(f"run {k} returned shape {a.shape}, run 0 shape "
                                  f"{arrays[0].shape}; every run must return the same shapes")
    return np.stack(arrays)


def _keys(r):
    return list(r) if isinstance(r, dict) else type(r).__name__


def _len(r):
    return len(r) if hasattr(r, "__len__") else "n/a"


def run_monte_carlo(fn, seeds, processes: int = 2, start_method: str | None = None):
    """Map ``fn`` over ``seeds`` (an int R means seeds 0..R-1) and stack the results.

    processes: worker processes (2 = both cores of the course machine); 1 runs serially.
    start_method: 'fork' or 'spawn' (or 'forkserver'); default :func:`choose_start_method`.
    Returns the stacked result (see :func:`stack_results`), in the order of ``seeds``;
    the same numbers whether run serially or in parallel."""
    if isinstance(seeds, (int, np.integer)):
        seeds = range(int(seeds))
    seeds = list(seeds)
    if not seeds:
        raise MonteCarloError("expected at least one seed")
    if not callable(fn):
        raise MonteCarloError(f"fn must be callable, got {fn!r}")
    processes = int(processes)
    if processes < 1:
        raise MonteCarloError(f"processes must be >= 1, got {processes}")
    run = _Run(fn)
    processes = min(processes, len(seeds))
    if processes == 1:
        return stack_results(_unwrap([run(s) for s in seeds]))
    method = start_method or choose_start_method()
    if method not in mp.get_all_start_methods():
        raise MonteCarloError(f"start method {method!r} is not available here "
                              f"(available: {mp.get_all_start_methods()})")
    _check_picklable(fn, method)
    ctx = mp.get_context(method)
    saved = {v: os.environ.get(v) for v in _BLAS_VARS}
    try:
        if method != "fork":  # fresh interpreters read these when numpy loads
            for v in _BLAS_VARS:
                os.environ[v] = "1"
        pool = ctx.Pool(processes)
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old
    with pool:
        outcomes = pool.map(run, seeds, chunksize=1)  # map keeps the order of seeds
    return stack_results(_unwrap(outcomes))
