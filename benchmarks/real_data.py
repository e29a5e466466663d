"""The joint EKF on the course's real 03, with and without what the diagnosis found.

Runs the filter on the whole drive, every feature kept, and prints the figures that judge
SLAM where there is no ground truth (CONTRIBUTING.md §7) for:

1. the report's model on the raw file (extrinsic flip applied, ``SlamConfig(sigma_px=2.0)``);
2. the corrected data (``corrections.correct_course_data``: repeated frames held still,
   the velocity sample k+1 driving k -> k+1, the disparity offset, v_y = v_z = 0) with the
   filter of ``corrections.real_data_config()`` but no gyro-bias state;
3. the corrected data with the gyro-bias state (``corrections.real_data_config()``);
4. the raw file with the bias state only (the report's data handling, σ_px = 2).

Columns: the altitude range of the estimate (raw, and with the best-fit plane removed: the
world frame is the first IMU frame, not level), the mean NIS of the accepted residuals, the
share of the tested observations the gate accepts, the median post-update reprojection
error, the final bias estimate ± its std, and the run time of the filter. Dead reckoning of
the raw and the corrected data is printed for reference, and the real-data goal is checked
for row 3.

Usage (from the project root)::

    python benchmarks/real_data.py [PATH/03.npz] [--json OUT.json] [--sigma-px S]

The default path is ``../shared/data/03.npz`` relative to the project root; without the
file the script exits with status 2. Run times depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from vislam_lib.core.metrics import altitude_ranges, real_data_figures
from vislam_lib.core.predict import dead_reckoning
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data import DataError, load
from vislam_lib.experiments import corrections

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "data" / "03.npz"

#: the real-data goal on the real 03 (CONTRIBUTING.md §7)
GOAL = {"altitude_range_m": 30.0, "mean_nis": (3.0, 5.0), "gate_accept_share": 0.90,
        "runtime_s": 10.0}


def configurations(sigma_px: float | None = None) -> list[tuple[str, str, SlamConfig]]:
    """(label, data: "raw" | "corrected", config) of the rows of the table."""
    over = {} if sigma_px is None else {"sigma_px": float(sigma_px)}
    bias = corrections.real_data_config()
    return [
        ("report's model, raw file", "raw", SlamConfig(sigma_px=2.0)),
        ("corrected data, no bias state", "corrected",
         corrections.real_data_config(gyro_bias=False, **over)),
        ("corrected data + bias state", "corrected", corrections.real_data_config(**over)),
        ("raw file + bias state", "raw",
         SlamConfig(sigma_px=2.0, gyro_bias=True, bias_prior_std=bias.bias_prior_std,
                    bias_walk=bias.bias_walk)),
    ]


def figures(result) -> dict:
    """The row of one run: metrics.real_data_figures plus the plane-removed altitude range,
    the final bias (± std) and the filter's run time."""
    row = dict(real_data_figures(result))
    row["altitude_range_flat_m"] = altitude_ranges(result.poses)[1]
    row["runtime_s"] = float(result.stats["runtime_s"])
    row["observations"] = int(result.stats["observations"])
    row["accepted"] = int(result.stats["accepted"])
    if result.gyro_bias is not None:
        row["gyro_bias"] = result.gyro_bias[-1].tolist()
        row["gyro_bias_std"] = result.gyro_bias_std[-1].tolist()
    row["finite"] = bool(np.all(np.isfinite(result.poses)))
    return row


def goal_check(row: dict) -> dict:
    """{criterion: (value, met)} for the real-data goal."""
    lo, hi = GOAL["mean_nis"]
    return {
        "altitude range <= 30 m": (row["altitude_range_m"], row["altitude_range_m"] <= 30.0),
        "mean NIS in [3, 5]": (row["mean_nis"], lo <= row["mean_nis"] <= hi),
        "gate accepts >= 90%": (row["gate_accept_share"],
                                row["gate_accept_share"] >= GOAL["gate_accept_share"]),
        "run time <= 10 s": (row["runtime_s"], row["runtime_s"] <= GOAL["runtime_s"]),
    }


def _bias_text(row) -> str:
    if "gyro_bias" not in row:
        return "-"
    return "(" + ", ".join(f"{b * 1e3:+.1f}±{s * 1e3:.1f}"
                           for b, s in zip(row["gyro_bias"], row["gyro_bias_std"],
                                           strict=True)) + ") mrad/s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=str(DEFAULT), help="the course's 03.npz")
    ap.add_argument("--json", metavar="OUT", help="also write the rows as JSON to OUT")
    ap.add_argument("--sigma-px", type=float, default=None,
                    help="pixel noise of rows 2-3 (default: real_data_config's, 1 px)")
    args = ap.parse_args(argv)

    path = Path(args.path)
    if not path.is_file():
        print(f"real_data: the course's data file is absent ({path}); pass its path as the "
              "first argument (it is licensed non-commercial and not in the project)",
              file=sys.stderr)
        return 2
    try:
        raw = load(path, extrinsic="auto", quiet=True)
    except DataError as err:
        print(f"real_data: {err}", file=sys.stderr)
        return 2
    fixed = corrections.correct_course_data(raw)
    cor = fixed.meta["corrections"]
    print(f"== {path}: {raw.n_steps} steps, {raw.n_landmarks} landmarks, {len(raw.obs_step)} "
          f"observations; extrinsic {raw.meta['extrinsic_check']['choice']!r}")
    print(f"   corrections: {cor['repeated_steps']} repeated frames held still, velocity "
          f"sample k+{cor['sample_shift']} drives k -> k+1, disparity offset "
          f"{cor['disparity_offset']:+.3f} px, v_y = v_z = 0: {cor['zero_lateral']}")
    for label, ds in (("raw", raw), ("corrected", fixed)):
        dr, _ = dead_reckoning(ds.twists, ds.tau)
        alt, flat = altitude_ranges(dr)
        print(f"   dead reckoning, {label} data: altitude range {alt:.1f} m (plane removed "
              f"{flat:.1f} m)")

    rows = {}
    data = {"raw": raw, "corrected": fixed}
    for label, which, cfg in configurations(args.sigma_px):
        rows[label] = {"data": which, "sigma_px": cfg.sigma_px, "gyro_bias_state": cfg.gyro_bias,
                       **figures(run_slam(data[which], cfg))}

    print()
    head = (f"  {'filter':<32s} {'alt':>6s} {'flat':>6s} {'NIS':>5s} {'accept':>6s} "
            f"{'reproj':>6s} {'time':>5s}   final gyro bias")
    print(head)
    print(f"  {'':<32s} {'m':>6s} {'m':>6s} {'':>5s} {'':>6s} {'px':>6s} {'s':>5s}")
    for label, r in rows.items():
        print(f"  {label:<32s} {r['altitude_range_m']:6.1f} {r['altitude_range_flat_m']:6.1f} "
              f"{r['mean_nis']:5.2f} {r['gate_accept_share']:6.3f} "
              f"{r['median_reprojection_px']:6.2f} {r['runtime_s']:5.1f}   {_bias_text(r)}")
    best = rows["corrected data + bias state"]
    print("\n  the real-data goal, corrected data + bias state:")
    for name, (value, met) in goal_check(best).items():
        print(f"    {name:<24s} {value:8.3f}  {'met' if met else 'NOT met'}")
    base = rows["report's model, raw file"]
    print(f"  against the report's model: altitude range / "
          f"{base['altitude_range_m'] / best['altitude_range_m']:.1f}, gate acceptance "
          f"{base['gate_accept_share']:.3f} -> {best['gate_accept_share']:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"path": str(path), "corrections": cor,
                                               "rows": rows}, indent=2) + "\n")
        print(f"  wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
