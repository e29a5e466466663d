"""How fast does each lesson's widget redraw?

A slider redraws its figure on release, so a redraw must feel immediate: the target is 1 s
per redraw (the figure made and drawn on the Agg canvas, as the notebook's inline backend
does it). The inputs a widget draws from are made first and not timed (the lessons precompute
them too). For each widget it prints the first draw (fonts and lazy imports included) and the
least of ``--repeat`` redraws at the slowest setting its tests use.

Usage (from the project root)::

    python benchmarks/widgets.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from vislam_lib.core import kalman  # noqa: E402
from vislam_lib.core.camera import stereo_matrix  # noqa: E402
from vislam_lib.data import subsample  # noqa: E402
from vislam_lib.data.planar_sim import simulate_planar_drive  # noqa: E402
from vislam_lib.data.sim import simulate  # noqa: E402
from vislam_lib.experiments import filter_vs_batch, pixel_noise  # noqa: E402
from vislam_lib.experiments.marginalization import max_age_sweep, miss_observations  # noqa: E402
from vislam_lib.lessons import widgets  # noqa: E402

TARGET_S = 1.0


def _inputs() -> dict:
    """name -> a redraw (no arguments) returning its Figure, with its inputs made here."""
    rng = np.random.default_rng(0)
    truth = np.cumsum(rng.normal(0.0, 1.0, 80))
    z = truth + rng.normal(0.0, 3.0, 80)
    drive = simulate_planar_drive(n_steps=200, n_landmarks=8, sigma_r=0.3, sigma_b=0.05,
                                  max_range=4.0, lap_steps=150, seed=1)
    planar = kalman.run_planar_slam(drive.controls, drive.dt, drive.M, drive.R,
                                    drive.gt_poses[0], obs_step=drive.obs_step,
                                    obs_id=drive.obs_id, obs_z=drive.obs_z,
                                    n_landmarks=len(drive.landmarks), gate=chi2.ppf(0.99, 2))
    K_s = stereo_matrix(np.array([[550.0, 0, 600], [0, 540.0, 180], [0, 0, 1]]), 0.6)
    gappy = miss_observations(subsample(simulate(n_steps=80, seed=3), every=4), 0.3, seed=1)
    ages = max_age_sweep(gappy, ages=(1, 3, None))
    small = subsample(simulate(n_steps=60, seed=3, sigma_px=0.5), every=3)
    heavy = pixel_noise.heavy_tailed_pixels(small, share=0.2, sigma_tail=3.0, seed=1)
    noise = pixel_noise.sigma_px_sweep(heavy, sigmas=(0.5, 2.0), prior_std=0.0)
    lags = filter_vs_batch.lag_sweep(simulate(n_steps=40, seed=7), lags=(1.0, 2.0))
    return {
        "00 draw_gain": lambda: widgets.draw_gain(z, truth, ratio=1000.0),
        "00 draw_planar_map": lambda: widgets.draw_planar_map(drive, planar, 200),
        "01 draw_perturbation": lambda: widgets.draw_perturbation(-135.0, -1.0, -0.5),
        "02 draw_growth": lambda: widgets.draw_growth(0.05, 10.0, 1000.0),
        "03 draw_jacobian_depth": lambda: widgets.draw_jacobian_depth(K_s, depth=12.0, y=1.5),
        "04 draw_max_age": lambda: widgets.draw_max_age(ages, 3),
        "05 draw_anees_band": lambda: widgets.draw_anees_band(runs=25, bad_mean=12.0,
                                                              n_draws=2000, seed=5),
        "06 draw_pixel_noise": lambda: widgets.draw_pixel_noise(noise, sigma_px=2.0),
        "07 draw_lag": lambda: widgets.draw_lag(lags, 2.0),
    }


def _time(draw) -> float:
    t0 = time.perf_counter()
    fig = draw()
    fig.canvas.draw()
    seconds = time.perf_counter() - t0
    plt.close(fig)
    return seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="redraws timed; the least counts")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat: expected a whole number >= 1")
    print(f"redraw of each lesson's widget (target <= {TARGET_S:.0f} s; first draw, then the "
          f"least of {args.repeat} redraws)")
    draws = _inputs()
    missed = 0
    for name, draw in draws.items():
        first = _time(draw)
        best = min(_time(draw) for _ in range(args.repeat))
        ok = best <= TARGET_S
        missed += not ok
        print(f"  {name:<24} first {first:6.3f} s   redraw {best:6.3f} s   "
              f"{'met' if ok else 'NOT met'}")
    print(f"{len(draws) - missed} of {len(draws)} within the target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
