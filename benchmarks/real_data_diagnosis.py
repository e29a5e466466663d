"""What is wrong with the motion model of the course's real 03?

Prints, for the real file and for a simulated drive with injected faults, a table of
candidate motion models: the fitted parameters (± 1σ from a block bootstrap over steps),
the median frame-to-frame stereo reprojection error they give (all pairs, as CONTRIBUTING.md §7
measures it, and without the repeated frames), and the dead-reckoned altitude range (raw,
and after removing the best-fit plane, i.e. a constant tilt of the world frame).

Usage (from the project root)::

    python benchmarks/real_data_diagnosis.py [PATH/03.npz] [--bootstrap N] [--no-sim]

The default path is ``../shared/data/03.npz`` relative to the project root.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from vislam_lib.core.metrics import altitude_ranges
from vislam_lib.data import DataError, load
from vislam_lib.experiments import diagnose as dg

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "data" / "03.npz"
ALL = ("gyro_bias", "omega_rotation", "velocity_scale", "time_offset", "extrinsic_rotation")
SHORT = {"gyro_bias": "b", "omega_rotation": "r", "velocity_scale": "s", "time_offset": "dt",
         "extrinsic_rotation": "e"}


def _fmt(fit) -> str:
    """'b=(-0.0090±0.0011, ...) s=0.997±0.006' from a ModelFit."""
    out = []
    for name in fit.free:
        labs = [lab for lab in fit.labels if lab.split("[")[0] == name]
        vals = [fit.value(lab) for lab in labs]
        digits = 3 if name == "velocity_scale" else 4
        txt = ", ".join(f"{v:+.{digits}f}±{s:.{digits}f}" for v, s in vals)
        out.append(f"{SHORT[name]}=({txt})" if len(vals) > 1 else f"{SHORT[name]}={txt}")
    return " ".join(out) if out else "-"


def _altitudes(ds, model, still=None):
    """(raw, plane-removed) altitude range of the model's dead reckoning."""
    return altitude_ranges(dg.dead_reckon(ds, model, still))


def _row(label, ds_raw, pairs_raw, keep, model, text):
    e = dg.reprojection_errors(pairs_raw, ds_raw, dg.relative_poses(ds_raw, model))
    alt, flat = _altitudes(ds_raw, model)
    print(f"  {label:<34s} {np.median(e):6.2f} {np.median(e[keep]):6.2f} {alt:7.1f} {flat:6.1f}"
          f"   {text}")


def _header():
    print(f"  {'model':<34s} {'f2f':>6s} {'f2f*':>6s} {'alt':>7s} {'flat':>6s}   fitted values")
    print(f"  {'':<34s} {'px':>6s} {'px':>6s} {'m':>7s} {'m':>6s}")


def diagnose(ds_raw, bootstrap: int, truth: dict | None = None, reprojection: bool = True):
    """Print the diagnosis of one dataset (its extrinsic already applied)."""
    t0 = time.perf_counter()
    pairs_raw = dg.frame_pairs(ds_raw)
    vo0 = dg.visual_odometry(ds_raw, pairs_raw, estimate_disparity_offset=True)
    c, sc = vo0.disparity_offset, vo0.disparity_offset_sigma
    ds = dg.with_disparity_offset(ds_raw, c)
    vo = vo0  # its poses and twists were solved with c applied
    rep = vo.repeated
    keep = ~rep[pairs_raw.step]
    vo_err = dg.reprojection_errors(pairs_raw, ds_raw, vo.D)
    print(f"  steps {ds.n_steps}, frame pairs {len(pairs_raw.step)} correspondences, "
          f"repeated frames {int(rep.sum())} ({100 * rep.mean():.0f}% of steps)")
    print(f"  stereo-only relative poses: median f2f error {np.median(vo_err):.2f} px; "
          f"disparity offset c = {c:+.3f} ± {sc:.3f} px (true disparity = measured + c)")
    S1 = dg.MotionModel(sample_shift=1)
    rows = [
        ("report's model", (), None),
        ("+ gyro bias", ("gyro_bias",), None),
        ("+ time offset", ("time_offset",), None),
        ("+ gyro bias + time offset", ("gyro_bias", "time_offset"), None),
        ("u_{k+1} drives k->k+1 (shift 1)", (), S1),
        ("shift 1 + gyro bias", ("gyro_bias",), S1),
        ("shift 1 + b + time offset", ("gyro_bias", "time_offset"), S1),
        ("shift 1 + b + w-frame rotation", ("gyro_bias", "omega_rotation"), S1),
        ("shift 1 + b + velocity scale", ("gyro_bias", "velocity_scale"), S1),
        ("shift 1 + b + extrinsic rotation", ("gyro_bias", "extrinsic_rotation"), S1),
        ("shift 1 + all", ALL, S1),
        ("no shift, all", ALL, None),
    ]
    print("\n  f2f: median frame-to-frame reprojection error (all pairs / * without repeated "
          "frames); alt: dead-reckoned altitude range; flat: the same after removing a plane")
    _header()
    fits = {}
    for label, free, base in rows:
        fit = dg.fit_motion_model(ds, vo, free, base=base, bootstrap=bootstrap, rng=0)
        fits[label] = fit
        text = _fmt(fit)
        if truth is not None and free:
            text += "   (injected: " + ", ".join(
                f"{k}={v}" for k, v in truth.items() if k in free) + ")"
        _row(label, ds_raw, pairs_raw, keep, fit.model, text)
    # which sample drives step k -> k+1: the data decide (the real 03: k+1; a simulation: k)
    e_of = {lab: np.median(dg.reprojection_errors(pairs_raw, ds_raw, dg.relative_poses(
        ds_raw, fits[lab].model))[keep]) for lab in ("+ gyro bias", "shift 1 + gyro bias")}
    best_label = min(e_of, key=e_of.get)
    best = fits[best_label]
    base_best = dg.MotionModel(sample_shift=best.model.sample_shift)
    print(f"  best simple model: {best_label!r} (median f2f* {e_of[best_label]:.2f} px)")
    if reprojection:
        f = dg.fit_reprojection(ds, pairs_raw if c == 0 else dg.frame_pairs(ds), ("gyro_bias",),
                                base=base_best, sigma_px=0.4, exclude=rep)
        _row("best + b, fit to f2f error (b)", ds_raw, pairs_raw, keep, f.model,
             "b=(" + ", ".join(f"{v:+.4f}" for v in f.theta) + ")")
    lev = dg.fit_level_drift(ds_raw)
    b_lev = (*lev["gyro_bias_xy"], best.model.gyro_bias[2])
    r_lev = (*lev["omega_rotation_xy"], 0.0)
    _row("camera-free level check + b_z", ds_raw, pairs_raw, keep,
         replace(base_best, gyro_bias=b_lev, omega_rotation=r_lev),
         f"b_xy=({b_lev[0]:+.4f}, {b_lev[1]:+.4f}) r_xy=({r_lev[0]:+.4f}, {r_lev[1]:+.4f}); "
         f"roll/pitch left {np.degrees(lev['residual_range'][0]):.1f}/"
         f"{np.degrees(lev['residual_range'][1]):.1f} deg")
    w_mean = ds_raw.angular_velocity[:, :2].mean(axis=0)
    _row("mean w_x, w_y subtracted (CONTRIBUTING.md §7)", ds_raw, pairs_raw, keep,
         dg.MotionModel(gyro_bias=(w_mean[0], w_mean[1], 0.0)),
         f"b=({w_mean[0]:+.4f}, {w_mean[1]:+.4f}, 0)")

    # repeated frames: over spans of 4 steps, does the camera see the motion of a repeated step?
    if rep.any():
        gap = 4
        vo4 = dg.visual_odometry(ds, dg.frame_pairs(ds, gap=gap))
        n_rep = np.array([rep[k:k + gap].sum() for k in range(len(rep))])
        print(f"\n  stereo vs model over spans of {gap} steps (median translation / rotation "
              "error of the model's 4-step pose), by the number of repeated frames in the span:")
        for label, still in (("best model", None), ("best model, still at repeated frames", rep)):
            tr, rot = dg.span_errors(vo4, dg.relative_poses(ds, best.model, still), gap)
            cells = [f"{j}: {np.nanmedian(tr[n_rep == j]):.2f} m "
                     f"{np.nanmedian(rot[n_rep == j]):.4f} rad "
                     f"(n={int(np.sum(np.isfinite(tr[n_rep == j])))})"
                     for j in range(3) if np.any(np.isfinite(tr[n_rep == j]))]
            print(f"    {label:<38s} " + "; ".join(cells))
        e_still = dg.reprojection_errors(pairs_raw, ds_raw,
                                         dg.relative_poses(ds_raw, best.model, rep))
        alt, flat = _altitudes(ds_raw, best.model, rep)
        length = np.sum(np.linalg.norm(np.diff(dg.dead_reckon(ds_raw, best.model, rep)
                                               [:, :3, 3], axis=0), axis=1))
        length0 = np.sum(np.linalg.norm(np.diff(dg.dead_reckon(ds_raw, best.model)[:, :3, 3],
                                                axis=0), axis=1))
        print(f"  best model, still at repeated frames: median f2f {np.median(e_still):.2f} px "
              f"(all pairs), altitude range {alt:.1f} m (flat {flat:.1f} m), drive length "
              f"{length:.0f} m (moving at every step: {length0:.0f} m)")

    # the velocity components a car cannot have, and the residual noise of the best model
    zeroed = replace(ds_raw, linear_velocity=ds_raw.linear_velocity * [1.0, 0.0, 0.0])
    e_nh = dg.reprojection_errors(pairs_raw, zeroed, dg.relative_poses(zeroed, best.model))
    print(f"\n  best model with v_y = v_z = 0 (a car's body velocity): median f2f "
          f"{np.median(e_nh):.2f} / {np.median(e_nh[keep]):.2f} px")
    print("  residual std of the best model (measured - visual), per step: "
          f"v {np.round(best.noise[:3], 3)} m/s, w {np.round(best.noise[3:], 4)} rad/s")
    n = ds.n_steps - 1
    seg = []
    for a in range(0, n, n // 4 + 1):
        sub = replace(vo, valid=vo.valid & (np.arange(n) >= a) & (np.arange(n) < a + n // 4 + 1))
        f = dg.fit_motion_model(ds, sub, ("gyro_bias",), base=base_best, bootstrap=bootstrap,
                                rng=0)
        seg.append("steps %d-%d: (%s)" % (a, min(a + n // 4, n - 1), ", ".join(
            f"{v:+.4f}±{s:.4f}" for v, s in (f.value(lab) for lab in f.labels))))
    print("  gyro bias by quarter of the drive (best model):\n    " + "\n    ".join(seg))
    if ds_raw.has_ground_truth:
        print(f"  ground truth altitude range {altitude_ranges(ds_raw.gt_poses)[0]:.1f} m")
    print(f"  took {time.perf_counter() - t0:.1f} s")
    return fits


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=str(DEFAULT), help="the course's 03.npz")
    ap.add_argument("--bootstrap", type=int, default=30, help="bootstrap resamples per fit")
    ap.add_argument("--no-sim", action="store_true", help="skip the simulated drive")
    args = ap.parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)

    path = Path(args.path)
    if not path.is_file():
        print(f"real_data_diagnosis: the course's data file is absent ({path}); pass its path "
              "as the first argument (it is licensed non-commercial and not in the project)",
              file=sys.stderr)
        return 2
    try:
        ds = load(path, extrinsic="auto", quiet=True)
    except DataError as err:
        print(f"real_data_diagnosis: {err}", file=sys.stderr)
        return 2
    chk = ds.meta["extrinsic_check"]
    print(f"== real data: {path}")
    print("  extrinsic check, median f2f error: " + ", ".join(
        f"{k} {v:.2f} px" for k, v in chk["medians"].items()) + f" -> using {chk['choice']!r}")
    diagnose(ds, args.bootstrap)

    if not args.no_sim:
        from vislam_lib.data import sim

        truth = {"gyro_bias": (-0.01, -0.01, 0.002), "omega_rotation": (0.05, -0.04, 0.0),
                 "velocity_scale": 1.03}
        noise = {"sigma_px": 0.5, "sigma_v": 0.3, "sigma_w": 0.015}  # like the real 03's
        s = sim.simulate(n_steps=600, seed=4, faults=sim.Faults(**truth), **noise)
        print(f"\n== simulated urban drive, 600 steps, {noise}, injected faults "
              f"{truth} (time offset and extrinsic: none)")
        diagnose(s, args.bootstrap, truth=truth, reprojection=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
