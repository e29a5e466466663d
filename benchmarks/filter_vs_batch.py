"""The filters against the batch optimum on simulated drives (issue figures of lesson 07).

    python benchmarks/filter_vs_batch.py [--seeds 10] [--steps 1000] [--mc 25] [--mc-steps 500]
        [--only "invariant MSCKF" ...] [--skip-accuracy]

Part 1, accuracy: on ``--seeds`` default drives (``vislam simulate --seed N``: σ_px 1,
σ_v 0.3 m/s, σ_ω 0.05 rad/s), every estimator with the true noise levels: the standard EKF,
each with and without the second-order observation terms (``SlamConfig(second_order=True)``),
the invariant MSCKF (``vislam run``'s default), and the batch optimum (GTSAM
Levenberg–Marquardt); ATE (m, SE(3)-aligned) per seed, its ratio to the batch (mean and
worst) and the CPU times; then the same with a similarity alignment (``align="sim3"``: a
global scale error freed too), with each estimator's range of fitted scales.
Part 2, consistency: ``--mc`` Monte Carlo runs of ``--mc-steps`` steps per filter, from an
initial pose drawn from the filter's prior: the ANEES of the 6-dof pose error against the
95 % band of χ²₆ averaged over the runs.
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np

from vislam_lib.core.metrics import ate, nees_band
from vislam_lib.core.slam import SlamConfig, run_msckf, run_slam
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.montecarlo import run_monte_carlo
from vislam_lib.experiments.slam_nees import slam_nees_run

FILTERS = {
    "standard EKF": dict(),
    "standard + 2nd order": dict(second_order=True),
    "invariant EKF": dict(invariant=True),
    "invariant + 2nd order": dict(invariant=True, second_order=True),
    "invariant MSCKF": dict(msckf=True),
}


def run_filter(ds, kw):
    """One filter on one drive with the true noise levels (σ_px 1)."""
    kw = dict(kw)
    if kw.pop("msckf", False):
        return run_msckf(ds, SlamConfig(sigma_px=1.0))
    return run_slam(ds, SlamConfig(sigma_px=1.0, **kw))


def accuracy(seeds, steps, filters=FILTERS):
    from vislam_lib.optimum import batch_optimum

    rows = {name: [] for name in [*filters, "batch optimum"]}
    times = {name: [] for name in rows}
    sim3 = {name: [] for name in rows}  # (ATE, scale) with a similarity alignment
    for seed in seeds:
        ds = simulate(n_steps=steps, seed=seed)
        for name, kw in filters.items():
            t = time.process_time()
            r = run_filter(ds, kw)
            times[name].append(time.process_time() - t)
            rows[name].append(ate(r.poses, ds.gt_poses).rmse)
            sim3[name].append(_sim3(r.poses, ds.gt_poses))
        t = time.process_time()
        r = batch_optimum(ds, SlamConfig(sigma_px=1.0))
        times["batch optimum"].append(time.process_time() - t)
        rows["batch optimum"].append(ate(r.poses, ds.gt_poses).rmse)
        sim3["batch optimum"].append(_sim3(r.poses, ds.gt_poses))
        print(f"seed {seed}: " + ", ".join(f"{n} {v[-1]:.3f} m" for n, v in rows.items()),
              flush=True)
    b = np.array(rows["batch optimum"])
    print(f"\nATE over {len(seeds)} seeds x {steps} steps (m); ratio = ATE / batch ATE")
    print(f"{'estimator':24s} {'mean ATE':>9s} {'mean ratio':>11s} {'worst ratio':>12s} "
          f"{'CPU s/run':>9s}")
    for name, v in rows.items():
        ratio = np.array(v) / b
        print(f"{name:24s} {np.mean(v):9.3f} {ratio.mean():11.2f} {ratio.max():12.2f} "
              f"{np.mean(times[name]):8.1f}s")
    b3 = np.array([a for a, _ in sim3["batch optimum"]])
    print("\nthe same with a similarity alignment (a global scale error freed too)")
    print(f"{'estimator':24s} {'mean ATE':>9s} {'mean ratio':>11s} {'worst ratio':>12s} "
          f"{'scales (min, max)':>18s}")
    for name, v in sim3.items():
        a, s = np.array(v).T
        print(f"{name:24s} {a.mean():9.3f} {(a / b3).mean():11.2f} {(a / b3).max():12.2f} "
              f"  {s.min():.5f}, {s.max():.5f}")


def _sim3(est, gt) -> tuple[float, float]:
    r = ate(est, gt, align="sim3")
    return r.rmse, float(r.s)


def consistency(runs, steps, filters=FILTERS):
    lo, hi = nees_band(6, runs)
    print(f"\nMonte Carlo: {runs} runs x {steps} steps; 95 % band of the 6-dof ANEES: "
          f"[{lo:.2f}, {hi:.2f}]")
    for name, kw in filters.items():
        fn = functools.partial(slam_nees_run, n_steps=steps, **kw)
        t = time.perf_counter()
        out = run_monte_carlo(fn, list(range(100, 100 + runs)))
        anees = out["nees"].mean(axis=0)  # (T-1,) over runs
        print(f"{name:24s} mean ANEES {anees.mean():9.2f}, steps inside the band "
              f"{np.mean((anees >= lo) & (anees <= hi)):6.1%}, ATE {out['ate'].mean():.3f} m "
              f"({time.perf_counter() - t:.0f} s)", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--mc", type=int, default=25, help="Monte Carlo runs (0: none)")
    p.add_argument("--mc-steps", type=int, default=500)
    p.add_argument("--skip-accuracy", action="store_true")
    p.add_argument("--only", nargs="+", choices=list(FILTERS), metavar="FILTER",
                   help=f"run only these filters (of {', '.join(FILTERS)}); the batch always")
    a = p.parse_args()
    filters = {k: FILTERS[k] for k in a.only} if a.only else FILTERS
    if not a.skip_accuracy:
        accuracy(range(a.seeds), a.steps, filters)
    if a.mc > 0:
        consistency(a.mc, a.mc_steps, filters)


if __name__ == "__main__":
    main()
