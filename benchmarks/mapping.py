"""How fast is landmark mapping with known poses?

Prints three figures:

1. the whole long lesson dataset (3000 steps, every landmark, ground-truth poses);
2. the course's real 03 (all 5105 features; dead-reckoned poses, since it has no ground
   truth), skipped with a message when the file is absent;
3. the report's dense textbook update (``mapping.map_landmarks_dense``, a 3M x 3M
   covariance) against the per-landmark update on the same subsample: the 500 landmarks
   seen most often in the first ``--dense-steps`` steps of the long dataset.

Times are wall-clock seconds of the mapping call alone (loading, dead reckoning and the
first-use generation of the lesson dataset are not counted); the per-landmark runs are
the best of ``--repeat``. Run it on a quiet machine; ``--blas-threads`` pins the BLAS
thread count (the dense update is one big matrix product per step and uses them all).

Usage (from the project root)::

    python benchmarks/mapping.py [PATH/03.npz] [--dense-steps 200] [--repeat 3]
        [--real-sigma-px 2] [--blas-threads N] [--no-dense]

The default path is ``../shared/data/03.npz`` relative to the project root.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from vislam_lib import data
from vislam_lib.core import mapping, predict
from vislam_lib.core.errors import FilterHealthError
from vislam_lib.data.lesson_sets import load_lesson

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "data" / "03.npz"


def _best_of(fn, repeat: int):
    """(result of the last call, best wall time in s) of ``fn()`` run ``repeat`` times."""
    best, out = np.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def _map_line(ds, res, seconds: float) -> str:
    return (f"{seconds:8.3f} s total, {ds.n_steps / seconds:8.0f} steps/s, "
            f"{ds.n_observations / seconds / 1e3:6.0f}k observations/s")


def _counts(res) -> str:
    tested = res.used + res.rejected_gate
    share = res.rejected_gate / tested if tested else float("nan")
    return (f"{res.n_initialized} landmarks initialized; updates used {res.used}, gated "
            f"{res.rejected_gate} ({share:.1%}), unusable {res.rejected_geometry}")


def bench_long(repeat: int):
    ds = load_lesson("long", quiet=True)
    sigma = float(ds.meta.get("sigma_px", 1.0))
    print(f"\n[1] long lesson dataset, ground-truth poses, σ = {sigma:g} px")
    print(f"    {ds.summary()}")
    res, secs = _best_of(lambda: mapping.map_landmarks(ds, ds.gt_poses, sigma_px=sigma), repeat)
    ok = res.initialized
    err = np.linalg.norm(res.means[ok] - ds.gt_landmarks[ok], axis=1)
    print(f"    map every landmark: {_map_line(ds, res, secs)} (best of {repeat})")
    print(f"    {_counts(res)}")
    print(f"    map error: RMSE {np.sqrt(np.mean(err**2)):.3f} m, median {np.median(err):.3f} m")
    return ds


def bench_real(path: Path, sigma: float, repeat: int):
    print(f"\n[2] real data {path}, dead-reckoned poses, σ = {sigma:g} px")
    if not path.is_file():
        print(f"    SKIPPED: {path} is absent (the course's file is not part of the project; "
              "pass its path as the first argument)")
        return
    ds = data.load(path, quiet=True)
    choice = ds.meta.get("extrinsic_check", {}).get("choice")
    print(f"    {ds.summary()}; extrinsic '{choice}'")
    poses, _ = predict.dead_reckoning(ds.twists, ds.tau)
    t0 = time.perf_counter()
    try:
        res, secs = _best_of(lambda: mapping.map_landmarks(ds, poses, sigma_px=sigma), repeat)
    except FilterHealthError as err:
        print(f"    FAILED after {time.perf_counter() - t0:.3f} s: FilterHealthError: {err}")
        print("    (a landmark estimate driven through the camera plane makes H huge and its "
              "covariance collapse; try another --real-sigma-px)")
        return
    print(f"    map all {ds.n_landmarks} features: {_map_line(ds, res, secs)} (best of {repeat})")
    print(f"    {_counts(res)}; mean accepted NIS {res.nis.mean():.2f} (4 if consistent)")


def bench_dense(ds, n_landmarks: int, steps: int, repeat: int):
    steps = min(steps, ds.n_steps)
    sub = data.subsample(ds, most_observed=n_landmarks, first=steps)
    n = 3 * sub.n_landmarks
    print(f"\n[3] dense textbook update against per-landmark update: the {sub.n_landmarks} "
          f"landmarks seen most often in the first {steps} steps of the long dataset "
          f"({sub.n_observations} observations; dense Σ {n} x {n}), no gate")
    fast, t_fast = _best_of(lambda: mapping.map_landmarks(sub, sub.gt_poses, gate=None), repeat)
    t0 = time.perf_counter()
    means, Sigma = mapping.map_landmarks_dense(sub, sub.gt_poses)
    t_dense = time.perf_counter() - t0
    ok = fast.initialized
    dm = np.abs(fast.means[ok] - means[ok]).max()
    print(f"    dense textbook update: {t_dense:10.3f} s total, "
          f"{1e3 * t_dense / steps:9.3f} ms/step")
    print(f"    per-landmark update:   {t_fast:10.3f} s total, {1e3 * t_fast / steps:9.3f} ms/step"
          f"   ({t_dense / t_fast:.0f}x faster; best of {repeat})")
    print(f"    same map: max |Δm| = {dm:.1e} m over {int(ok.sum())} landmarks")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("real", nargs="?", default=str(DEFAULT),
                    help="the course's real 03.npz (default: ../shared/data/03.npz)")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the fast runs")
    ap.add_argument("--real-sigma-px", type=float, default=2.0,
                    help="pixel noise for the real data (default 2, as `vislam run`)")
    ap.add_argument("--dense-landmarks", type=int, default=500)
    ap.add_argument("--dense-steps", type=int, default=200,
                    help="steps of the dense comparison (about 0.5-1 s each for 500 landmarks)")
    ap.add_argument("--no-dense", action="store_true", help="skip the dense comparison")
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="pin the BLAS threads (threadpoolctl); default: as configured")
    args = ap.parse_args(argv)

    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(args.blas_threads) if args.blas_threads else nullcontext():
        blas = [f"{i.get('internal_api')} x{i.get('num_threads')}" for i in threadpool_info()
                if i.get("user_api") == "blas"]
        print(f"vislam mapping benchmark: python {platform.python_version()}, numpy "
              f"{np.__version__}, BLAS {', '.join(blas) or '?'}, {platform.machine()}")
        t_all = time.perf_counter()
        long_ds = bench_long(args.repeat)
        bench_real(Path(args.real), args.real_sigma_px, args.repeat)
        if not args.no_dense:
            bench_dense(long_ds, args.dense_landmarks, args.dense_steps, args.repeat)
        print(f"\nbenchmark wall time {time.perf_counter() - t_all:.1f} s")
    return 0

if __name__ == "__main__":
    sys.exit(main())
