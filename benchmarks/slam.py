"""How fast is the joint EKF? Prints its figures; ``--json`` writes them.

1. The course's real 03, every feature: total time, steps/s, realtime factor (target <= 10 s).
2. The long lesson dataset (3000 steps, 19248 landmarks): the same (target <= 30 s).
3. Per step, the update time against one BLAS ``dsyrk`` of the same size, timed in the same
   process on the same number of BLAS threads as the filter (one, ``SlamConfig.blas_threads``):
   the median ratio over a sample of steps (target within 2x). ``N`` is the state size the
   update ran on and the rows are those of the downdate ``Σ - BᵀB``: 3 per observation, as
   the filter compresses the equal vL/vR rows of rectified stereo (``slam.compress_stereo``);
   the ratio against the textbook 4 rows per observation is printed beside it, and the ratio
   against the update's BLAS floor (Cholesky of S + triangular solve + syrk, same sizes).
4. The speed-up over the textbook dense filter (``slam.run_slam_dense``: dense F, full H,
   Joseph form) on the first 200 steps of the long dataset with its 1000 most observed
   landmarks (``data.subsample(first=200, most_observed=1000)``, N = 3006), both on one BLAS
   thread, and that the two agree (to 1e-9) on the steps the dense filter ran (expect >= 50x).
   The dense filter needs several seconds per step (about 4 N³ flops); ``--dense-steps n``
   runs only its first n steps and estimates the 200 from them (its cost per step is constant:
   its state has all 3006 dimensions from the first step).
5. Peak memory: the process's peak RSS after each part, and the filter's own peak allocation
   (tracemalloc, the dataset excluded) on one run.
6. ``vislam run``'s estimators on the real 03 (with the report's model, σ_px 2, and with the
   file's measured model, ``vislam run``'s default there) and the long set: the default
   invariant MSCKF (targets: real 03 <= 3 s, long <= 15 s), the joint EKF, the fixed-lag
   smoother (1 s lag) and the batch optimum, wall times.

Usage (from the project root; the default path is ``../shared/data/03.npz``)::

    python benchmarks/slam.py [PATH/03.npz] [--json out.json] [--dense-steps 200]
                              [--sample 100] [--skip-real] [--skip-long] [--skip-dense]
                              [--skip-estimators]

Timings depend on the machine and its load: run it on a quiet machine for figures to quote.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from vislam_lib.core import slam
from vislam_lib.core.errors import FilterHealthError
from vislam_lib.data import DataError, load, subsample
from vislam_lib.data.lesson_sets import load_lesson
from vislam_lib.experiments.update_cost import syrk_seconds, update_cost

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_03 = ROOT.parent / "shared" / "data" / "03.npz"
TARGETS = {"real_03": 10.0, "long": 30.0, "msckf_real_03": 3.0, "msckf_long": 15.0}


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB; Linux reports ru_maxrss in KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / 1024 if sys.platform != "darwin" else kib / 2**20


def rows_per_observation(sigma_px: float) -> int:
    """Rows one stereo observation adds to the downdate: 3 when the filter compresses the
    equal vL/vR rows (isotropic V), else 4."""
    V = sigma_px**2 * np.eye(4)
    *_, Vd = slam.compress_stereo(np.zeros((1, 4, 6)), np.zeros((1, 4, 3)), np.zeros((1, 4)), V)
    return 4 if Vd is None else 3


def floor_seconds(N: int, m: int, repeats: int = 5, seed: int = 0) -> float:
    """Median wall time (s) of the BLAS/LAPACK work one update cannot avoid at this size:
    the Cholesky factor of an (m, m) S, the triangular solve ``Bᵀ = (HΣ)ᵀ L⁻ᵀ`` (N x m) and
    the downdate product ``Bᵀ B`` (one syrk). With m comparable to N (the active window:
    most active landmarks are seen at every step) the solve costs about as much as the syrk."""
    from scipy.linalg import cholesky
    from scipy.linalg.blas import dsyrk, dtrsm

    rng = np.random.default_rng(seed)
    A = rng.standard_normal((int(m), int(m)))
    S = A @ A.T + m * np.eye(int(m))
    HS_t = np.asfortranarray(rng.standard_normal((int(N), int(m))))
    times = []
    for _ in range(max(1, int(repeats))):
        X = HS_t.copy(order="F")
        t0 = time.perf_counter()
        L = cholesky(S, lower=True, check_finite=False)
        Bt = dtrsm(1.0, L, X, side=1, lower=1, trans_a=1, overwrite_b=1)
        dsyrk(1.0, Bt)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def syrk_ratio(res, config, sample: int, seed: int = 0) -> dict:
    """Median of (update time / one dsyrk of the same N and rows) over ``sample`` steps."""
    N, rows, secs = update_cost(res.state_size, res.update_rows, res.update_time)
    m4 = rows // rows_per_observation(config.sigma_px) * 4  # the uncompressed 4k rows
    pick = np.unique(np.linspace(0, len(N) - 1, min(sample, len(N))).astype(int))
    with threadpool_limits(limits=config.blas_threads or None, user_api="blas"):
        ref = np.array([syrk_seconds(N[i], rows[i], seed=seed) for i in pick])
        ref4 = np.array([syrk_seconds(N[i], m4[i], seed=seed) for i in pick])
        floor = np.array([floor_seconds(N[i], rows[i], seed=seed) for i in pick])
    ratio, ratio4 = secs[pick] / ref, secs[pick] / ref4
    big = N[pick] >= np.percentile(N[pick], 75)
    return {
        "steps_sampled": int(len(pick)),
        "median_N": float(np.median(N[pick])), "median_rows": float(np.median(rows[pick])),
        "median_update_ms": float(np.median(secs[pick]) * 1e3),
        "median_syrk_ms": float(np.median(ref) * 1e3),
        "median_ratio": float(np.median(ratio)),
        "ratio_p10_p90": [float(np.percentile(ratio, 10)), float(np.percentile(ratio, 90))],
        "median_ratio_vs_4_rows": float(np.median(ratio4)),
        "median_floor_ms": float(np.median(floor) * 1e3),
        "median_ratio_vs_floor": float(np.median(secs[pick] / floor)),
        # the largest states, where the downdate dominates the fixed cost of a step
        "median_ratio_largest_quarter": float(np.median(ratio[big])),
    }


def run_timed(ds, config, label: str, sample: int, target: float | None) -> dict:
    """One filter run on ``ds``: its figures, the syrk ratio, and the peak RSS after it."""
    t0 = time.perf_counter()
    res = slam.run_slam(ds, config)
    wall = time.perf_counter() - t0
    runtime = res.stats["runtime_s"]
    out = {
        "data": label, "steps": ds.n_steps, "landmarks": ds.n_landmarks,
        "observations": int(res.stats["observations"]),
        "accepted": int(res.stats["accepted"]), "max_state": int(res.stats["max_state"]),
        "runtime_s": runtime, "wall_s": wall, "update_s": float(res.stats["update_s"]),
        "steps_per_s": ds.n_steps / runtime, "duration_s": ds.duration,
        "realtime_factor": ds.duration / runtime,
        "finite": bool(np.isfinite(res.poses).all()),
    }
    if target is not None:
        out["target_s"] = target
        out["target_met"] = runtime <= target
    out["syrk"] = syrk_ratio(res, config, sample)
    out["peak_rss_mb"] = peak_rss_mb()
    return out


def filter_peak_alloc_mb(ds, config) -> float:
    """Peak memory the filter allocates during one run (tracemalloc; dataset excluded)."""
    tracemalloc.start()
    try:
        slam.run_slam(ds, config)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def dense_speedup(long_ds, dense_steps: int, first: int = 200, landmarks: int = 1000) -> dict:
    """Fast (keep-all and window) against dense on subsample(first, most_observed=landmarks)."""
    sub = subsample(long_ds, first=first, most_observed=landmarks)
    keep_all = slam.SlamConfig(max_age=None)
    n = max(2, min(int(dense_steps), first))
    out = {"steps": first, "landmarks": sub.n_landmarks, "N": 6 + 3 * sub.n_landmarks,
           "dense_steps_run": n}
    with threadpool_limits(limits=1, user_api="blas"):
        fast_keep = slam.run_slam(sub, keep_all)
        fast_window = slam.run_slam(sub)
        part = sub if n == first else subsample(sub, first=n)
        fast_part = fast_keep if n == first else slam.run_slam(part, keep_all)
        t0 = time.perf_counter()
        dense = slam.run_slam_dense(part, keep_all)
        t_dense = time.perf_counter() - t0
    per_step = t_dense / max(n - 1, 1)  # step 0 has no prediction and no update
    t_dense_all = t_dense if n == first else per_step * (first - 1)
    ok = fast_part.initialized
    out.update({
        "fast_keep_all_s": fast_keep.stats["runtime_s"],
        "fast_window_s": fast_window.stats["runtime_s"],
        "dense_s_measured": t_dense, "dense_s_per_step": per_step,
        "dense_s": t_dense_all, "dense_estimated": n != first,
        "speedup_keep_all": t_dense_all / fast_keep.stats["runtime_s"],
        "speedup_window": t_dense_all / fast_window.stats["runtime_s"],
        "max_pose_diff": float(np.abs(fast_part.poses - dense.poses).max()),
        "max_pose_cov_diff": float(np.abs(fast_part.pose_covs - dense.pose_covs).max()),
        "max_landmark_diff": float(np.abs(fast_part.landmarks[ok] - dense.landmarks[ok]).max())
        if ok.any() else 0.0,
        "peak_rss_mb": peak_rss_mb(),
    })
    out["agree_1e-9"] = max(out["max_pose_diff"], out["max_pose_cov_diff"],
                            out["max_landmark_diff"]) < 1e-9
    return out


def measured_03(ds):
    """``(dataset, config)`` of ``vislam run``'s default on a file without ground truth: the
    file's measured model (its diagnosis's corrections and noise; CONTRIBUTING.md §7), or None
    when the diagnosis fails."""
    from dataclasses import replace

    from vislam_lib.core.errors import InputError
    from vislam_lib.experiments.corrections import measured_model
    from vislam_lib.experiments.diagnose import diagnose

    try:
        corr, m = measured_model(diagnose(ds))
    except (InputError, np.linalg.LinAlgError):
        return None
    cfg = replace(slam.SlamConfig(invariant=True), sigma_px=m.sigma_px, sigma_v=m.sigma_v,
                  sigma_w=m.sigma_w, robust=m.robust)
    return corr.apply(ds), cfg


def estimator_times(ds, cfg, target: float, repeat: int = 3) -> dict:
    """Wall times (s) of the default MSCKF (with its target), the joint EKF, the fixed-lag
    smoother (1 s lag) and the batch optimum on one dataset (the last two with GTSAM); the
    two filters' the least of ``repeat`` runs (this machine's speed varies by up to 2x from
    one minute to the next)."""
    from vislam_lib.optimum import batch_optimum, fixed_lag_smoother

    out = {}
    for name, fn, runs in [("msckf", lambda: slam.run_msckf(ds, cfg), repeat),
                           ("joint EKF", lambda: slam.run_slam(ds, cfg), repeat),
                           ("smoother (1 s lag)", lambda: fixed_lag_smoother(ds, cfg, lag=1.0),
                            1),
                           ("batch", lambda: batch_optimum(ds, cfg), 1)]:
        walls = []
        try:
            for _ in range(max(1, runs)):
                t = time.perf_counter()
                fn()
                walls.append(time.perf_counter() - t)
        except FilterHealthError as err:  # the smoother breaks down on the real 03
            out[name] = f"failed ({str(err)[:60]}...)"
            continue
        out[name] = min(walls)
    out["msckf within target"] = bool(out["msckf"] <= target)
    return out


def _print_run(r: dict) -> None:
    s = r["syrk"]
    target = ""
    if "target_s" in r:
        verdict = "met" if r["target_met"] else f"missed by {r['runtime_s'] - r['target_s']:.1f} s"
        target = f"  (target <= {r['target_s']:.0f} s: {verdict})"
    print(f"  {r['steps']} steps, {r['landmarks']} landmarks, {r['observations']} observations "
          f"({r['accepted']} accepted), largest state N = {r['max_state']}")
    print(f"  filter: {r['runtime_s']:.2f} s{target}; {r['steps_per_s']:.0f} steps/s; "
          f"realtime factor {r['realtime_factor']:.1f} ({r['duration_s']:.0f} s of data); "
          f"joint updates {r['update_s']:.2f} s; no NaN: {r['finite']}")
    print(f"  update vs one syrk, {s['steps_sampled']} steps (median N {s['median_N']:.0f}, rows "
          f"{s['median_rows']:.0f}): update {s['median_update_ms']:.2f} ms, syrk "
          f"{s['median_syrk_ms']:.2f} ms, median ratio {s['median_ratio']:.2f} "
          f"(p10-p90 {s['ratio_p10_p90'][0]:.2f}-{s['ratio_p10_p90'][1]:.2f}; largest quarter of "
          f"N {s['median_ratio_largest_quarter']:.2f}; against 4 rows/observation "
          f"{s['median_ratio_vs_4_rows']:.2f}) (target <= 2)")
    print(f"  update vs its BLAS floor (Cholesky of S + triangular solve + syrk, same sizes): "
          f"floor {s['median_floor_ms']:.2f} ms, median ratio {s['median_ratio_vs_floor']:.2f}")
    print(f"  peak RSS of the process so far: {r['peak_rss_mb']:.0f} MB")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("real", nargs="?", default=str(DEFAULT_03),
                    help=f"the course's real 03.npz (default {DEFAULT_03})")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--dense-steps", type=int, default=200,
                    help="steps of the dense filter to run (default 200, all; fewer: the 200 "
                    "are estimated from these, about 5-10 s per step)")
    ap.add_argument("--sample", type=int, default=100, help="steps sampled for the syrk ratio")
    ap.add_argument("--repeat", type=int, default=3, help="part 6: runs of each filter, the "
                    "least time counts (default 3)")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-long", action="store_true")
    ap.add_argument("--skip-dense", action="store_true")
    ap.add_argument("--skip-estimators", action="store_true",
                    help="skip part 6 (the MSCKF, the smoother and the batch optimum)")
    args = ap.parse_args(argv)

    blas = [{k: i.get(k) for k in ("internal_api", "num_threads", "version")}
            for i in threadpool_info() if i.get("user_api") == "blas"]
    report = {"python": platform.python_version(), "numpy": np.__version__, "blas": blas,
              "machine": platform.machine()}
    print(f"python {report['python']}, numpy {report['numpy']}, BLAS {blas}; the filter runs "
          f"BLAS on {slam.SlamConfig().blas_threads} thread(s)")

    traced_ds = traced_cfg = None
    if not args.skip_real:
        path = Path(args.real)
        print(f"\n1. real data {path}")
        if not path.is_file():
            print(f"  skipped: {path} is absent (the course's data file is not shipped)")
        else:
            try:
                t0 = time.perf_counter()
                real = load(path, quiet=True)
                t_load = time.perf_counter() - t0
            except DataError as err:
                print(f"  skipped: {err}")
            else:
                cfg = slam.SlamConfig(sigma_px=float(real.meta.get("sigma_px", 2.0)))
                r = run_timed(real, cfg, path.name, args.sample, TARGETS["real_03"])
                r["load_s"] = t_load
                r["total_s"] = t_load + r["wall_s"]
                report["real_03"] = r
                print(f"  loading: {t_load:.2f} s; total with loading {r['total_s']:.2f} s")
                _print_run(r)
                traced_ds, traced_cfg = real, cfg

    long_ds = None
    if not (args.skip_long and args.skip_dense):
        t0 = time.perf_counter()
        long_ds = load_lesson("long", quiet=True)
        t_load = time.perf_counter() - t0
    if not args.skip_long:
        print("\n2. the long lesson dataset")
        cfg = slam.SlamConfig()
        r = run_timed(long_ds, cfg, "long", args.sample, TARGETS["long"])
        r["load_s"] = t_load
        r["total_s"] = t_load + r["wall_s"]
        report["long"] = r
        print(f"  loading: {t_load:.2f} s; total with loading {r['total_s']:.2f} s")
        _print_run(r)
        if traced_ds is None:
            traced_ds, traced_cfg = subsample(long_ds, first=1000), cfg

    if not args.skip_dense:
        print("\n4. fast vs dense textbook filter: long, first 200 steps, 1000 most observed "
              "landmarks, 1 BLAS thread")
        d = dense_speedup(long_ds, args.dense_steps)
        report["dense"] = d
        how = (f"estimated from its first {d['dense_steps_run']} steps, "
               f"{d['dense_s_per_step']:.2f} s/step" if d["dense_estimated"] else "measured")
        print(f"  N = {d['N']}; fast keep-all {d['fast_keep_all_s']:.2f} s, fast window "
              f"{d['fast_window_s']:.2f} s, dense {d['dense_s']:.1f} s ({how})")
        print(f"  speed-up: {d['speedup_keep_all']:.0f}x (same math, every landmark kept), "
              f"{d['speedup_window']:.0f}x (default active window) (expect >= 50x)")
        print(f"  agree on the {d['dense_steps_run']} steps run: {d['agree_1e-9']} (max |Δ| "
              f"poses {d['max_pose_diff']:.1e}, pose covariances {d['max_pose_cov_diff']:.1e}, "
              f"landmarks {d['max_landmark_diff']:.1e})")
        print(f"  peak RSS of the process so far: {d['peak_rss_mb']:.0f} MB")

    if not args.skip_estimators:
        print("\n6. vislam run's estimators on the same data: the default invariant MSCKF "
              f"(targets: real 03 <= {TARGETS['msckf_real_03']:.0f} s, long <= "
              f"{TARGETS['msckf_long']:.0f} s), the fixed-lag smoother and the batch optimum")
        sets = []
        if traced_ds is not None and traced_ds.name == Path(args.real).stem:
            sets.append(("real 03", traced_ds, traced_cfg, TARGETS["msckf_real_03"]))
            measured = measured_03(traced_ds)  # what vislam run runs on it by default
            if measured is not None:
                sets.append(("real 03, its measured model", *measured,
                             TARGETS["msckf_real_03"]))
        if long_ds is not None:
            sets.append(("long", long_ds, slam.SlamConfig(), TARGETS["msckf_long"]))
        report["estimators"] = {name: estimator_times(ds, cfg, target, args.repeat)
                                for name, ds, cfg, target in sets}
        for name, times in report["estimators"].items():
            print(f"  {name}: " + ", ".join(f"{k} {v:.2f} s" if isinstance(v, float) else
                                            f"{k} {v}" for k, v in times.items()))

    print("\n5. memory")
    if traced_ds is not None:
        peak = filter_peak_alloc_mb(traced_ds, traced_cfg)
        report["filter_peak_alloc_mb"] = {"data": traced_ds.name, "steps": traced_ds.n_steps,
                                          "mb": peak}
        print(f"  the filter's peak allocation on {traced_ds.name} ({traced_ds.n_steps} steps, "
              f"tracemalloc, dataset excluded): {peak:.1f} MB")
    report["peak_rss_mb"] = peak_rss_mb()
    print(f"  peak RSS of the whole benchmark: {report['peak_rss_mb']:.0f} MB")
    print("  (3. the syrk ratio is printed with each run above)")

    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=float) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
