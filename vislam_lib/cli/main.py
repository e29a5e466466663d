"""The ``vislam`` command line (also ``python -m vislam_lib``).

Each subcommand is one ``_cmd_*`` function and one ``_add_*`` parser builder. Every failure
is one line on stderr and a documented exit status (:data:`EXIT_CODES`), never a traceback
(``vislam --debug ...`` shows it):

====  ===================================================================================
0     success
2     bad input: a malformed file or argument (``InputError``/``ValueError``, ``DataError``,
      a missing file); also a bad command line (argparse)
3     the filter broke down (``FilterHealthError``): the message names the step, with a hint
4     an output or file-system error (``OutputError``, any other ``OSError``)
130   interrupted (SIGINT, Ctrl-C): no partial file is left, earlier results stay whole
====  ===================================================================================
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..core.slam.msckf import DEFAULT_WINDOW
from .diagnose_command import (
    add_diagnose,
    add_extrinsic_argument,
    add_model_argument,
    choose_model,
)

__all__ = ["main", "build_parser", "rpe_name", "EXIT_CODES"]

EXIT_INPUT, EXIT_FILTER, EXIT_OUTPUT, EXIT_INTERRUPT = 2, 3, 4, 130
EXIT_CODES = {0: "success", EXIT_INPUT: "bad input (a malformed file or argument)",
              EXIT_FILTER: "the filter broke down (names the step, with a hint)",
              EXIT_OUTPUT: "an output or file-system error",
              EXIT_INTERRUPT: "interrupted (no partial file is left)"}


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad command line is one line on stderr (and exit status 2)."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ---------------------------------------------------------------- checked argument types
def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, found {text!r}")
    return x


def _positive(text: str) -> float:
    x = _number(text)
    if not x > 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, found {text!r}")
    return x


def _non_negative(text: str) -> float:
    x = _number(text)
    if not x >= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, found {text!r}")
    return x


def _whole(low: int):
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, found "
                                             f"{text!r}") from None
        if n < low:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, found {text!r}")
        return n

    parse.__name__ = f"whole number >= {low}"
    return parse


def _rate(text: str) -> float:
    x = _number(text)
    if not 0 <= x < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), found {text!r}")
    return x


_BUILDERS = []


def _add_run(sub) -> None:
    p = sub.add_parser(
        "run", help="run SLAM (or mapping, or dead reckoning) on a data file: the main job",
        description="Run the joint EKF (default), landmark mapping, dead reckoning, a fixed-lag "
        "smoother or the batch optimum on a course .npz file, or on the short lesson dataset "
        "when no file is given. Writes "
        "summary.json, trajectory.tum, trajectory.kitti, map.npz, a PNG figure and, with ground "
        "truth, ground_truth.tum and ground_truth.kitti into --out, and the manifest "
        "vislam-run.json last; prints a table of the figures of merit and the files written.")
    p.add_argument("data", nargs="?", default=None,
                   help="a course .npz file (default: the short lesson dataset, made on first use)")
    p.add_argument("--mode", choices=["slam", "mapping", "dead-reckoning", "batch", "smoother"],
                   default="slam", help="slam: the joint EKF; batch: the batch optimum (every "
                   "pose and landmark at once, Levenberg-Marquardt); smoother: a fixed-lag "
                   "smoother (--lag)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--poses", choices=["dead-reckoning", "ground-truth"], default="dead-reckoning",
                   help="poses for --mode mapping (ground-truth needs a file with ground truth)")
    add_extrinsic_argument(p)
    p.add_argument("--sigma-px", type=_positive, default=None,
                   help="pixel noise std (default: the file's simulator value, else 2 px on real "
                   "data)")
    p.add_argument("--sigma-v", type=_positive, default=None, help="velocity noise std, m/s")
    p.add_argument("--sigma-w", type=_positive, default=None,
                   help="angular rate noise std, rad/s")
    p.add_argument("--max-age", type=_whole(0), default=5,
                   help="steps without a sighting before a landmark is marginalized (default 5)")
    p.add_argument("--keep-all", action="store_true", help="never marginalize (teaching form)")
    p.add_argument("--filter", choices=["msckf", "invariant", "standard"], default="msckf",
                   help="--mode slam's filter: the invariant MSCKF (default: a window of pose "
                        "clones, each track used once from all its sightings; lesson 07), or "
                        "the joint EKF with landmarks in the state, right-invariant or the "
                        "report's standard one (lessons 04-05)")
    p.add_argument("--window", type=_whole(2), default=DEFAULT_WINDOW,
                   help=f"the MSCKF's pose clones (default {DEFAULT_WINDOW})")
    p.add_argument("--first-order", action="store_true",
                   help="the joint EKF without its second-order observation terms (the "
                        "filter of lessons 04-05)")
    p.add_argument("--lag", type=_positive, default=None,
                   help="--mode smoother: the window in seconds (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_model_argument(p)
    p.set_defaults(func=_cmd_run)


def _cmd_run(args) -> int:
    from ..core.slam import SlamConfig
    from ..data import load
    from ..data.lesson_sets import lesson_path, load_lesson
    from ..data.npz_reader import extrinsic_note
    from .outputs import MANIFEST
    from .run_job import RPE_GAP, report, run

    if args.data is None:
        ds, source = load_lesson("short", quiet=True), lesson_path("short", generate=False)
    else:
        ds = load(args.data, extrinsic=args.extrinsic, quiet=True)
        source = args.data
    sigma_px = args.sigma_px
    if sigma_px is None:
        sigma_px = float(ds.meta.get("sigma_px", 2.0))
        if not sigma_px > 0:
            from ..data.errors import DataError

            raise DataError(f"{source}: key 'meta_json': sigma_px = {sigma_px:g}, the pixel "
                            "noise vislam run takes by default, must be > 0 for the filter "
                            "(pass --sigma-px, e.g. --sigma-px 1)")
    config = SlamConfig(sigma_px=sigma_px, sigma_v=args.sigma_v, sigma_w=args.sigma_w,
                        max_age=None if args.keep_all else args.max_age,
                        invariant=args.filter != "standard",
                        second_order=not args.first_order)
    note = extrinsic_note(source, ds) if args.extrinsic == "auto" else ""
    ds, config, model, model_lines = choose_model(args, ds, config, source)

    def ready():  # what load() says, once the input and --out have passed every check
        if note:
            print(note, file=sys.stderr)

    progress = None
    if not args.no_progress and args.mode in ("slam", "smoother"):
        from functools import partial

        from tqdm import tqdm

        progress = partial(tqdm, desc=f"{args.mode} {ds.name}", unit="step", mininterval=0.5)
    summary = run(ds, args.mode, args.out, config=config, poses=args.poses, progress=progress,
                  command=["vislam", *args.argv], source=source, on_ready=ready, lag=args.lag,
                  filter="msckf" if args.filter == "msckf" else "ekf", window=args.window,
                  model=model)
    for line in [*model_lines, *report(summary)]:
        print(line)
    print(f"wrote into {args.out}:")
    for name in [*_manifest_files(args.out), MANIFEST]:
        what = " (the manifest: these files and the command)" if name == MANIFEST else ""
        print(f"  {Path(args.out) / name}{what}")
    if "ate_m" in summary:
        print(f"compare: vislam evaluate {Path(args.out) / 'trajectory.tum'} "
              f"{Path(args.out) / 'ground_truth.tum'} --delta {RPE_GAP} (gives summary.json's "
              f"ate_m and rpe_{RPE_GAP}frames_m)")
    return 0


def _manifest_files(out) -> list[str]:
    """The files the manifest of folder ``out`` names (written by the run just done)."""
    import json

    from .outputs import MANIFEST

    return json.loads((Path(out) / MANIFEST).read_text(encoding="utf-8"))["files"]


_BUILDERS += [_add_run, add_diagnose]


def _add_evaluate(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="ATE, RPE and KITTI segment errors of a trajectory file against another",
        description="Compare an estimated trajectory with ground truth (TUM or KITTI files). "
        "TUM poses are matched by time stamp (nearest within --t-max-diff, as evo), KITTI "
        "poses by index. RPE and the KITTI segments see the Sim(3) scale with --align sim3.")
    p.add_argument("est", help="estimated trajectory (.tum/.txt: TUM, .kitti: KITTI)")
    p.add_argument("gt", help="ground-truth trajectory, same conventions")
    p.add_argument("--format", choices=["tum", "kitti"], default=None,
                   help="format of both files (default: from the extensions)")
    p.add_argument("--align", choices=["se3", "sim3", "none"], default="se3",
                   help="Umeyama alignment before the ATE (default se3, as evo_ape -a)")
    p.add_argument("--delta", type=_positive, default=1,
                   help="RPE gap (default 1); the RPE is named by it: rpe_1frames, "
                   "rpe_10frames, rpe_100meters (vislam run's summary.json: rpe_10frames_m)")
    p.add_argument("--delta-unit", choices=["frames", "meters"], default="frames",
                   help="unit of --delta (default frames)")
    p.add_argument("--t-max-diff", type=_non_negative, default=0.01,
                   help="largest time difference (s) of two associated TUM poses (default 0.01)")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:
    from ..core.errors import MetricsError
    from ..core.metrics import evaluate
    from ..data.trajio import TrajectoryFileError, detect_format, read_trajectory
    from .outputs import nulls_for_undefined, strict_json

    fmts = [detect_format(path, args.format) for path in (args.est, args.gt)]
    est, gt = read_trajectory(args.est, fmts[0]), read_trajectory(args.gt, fmts[1])
    for path, traj in ((args.est, est), (args.gt, gt)):
        if len(traj.poses) < 2:
            raise TrajectoryFileError(f"{path}: expected at least 2 poses to evaluate, found "
                                      f"{len(traj.poses)}")
    by_time = fmts == ["tum", "tum"]
    delta = int(args.delta) if args.delta_unit == "frames" else args.delta
    if args.delta_unit == "frames" and args.delta != delta:
        raise ValueError(f"--delta must be a whole number of frames, got {args.delta:g}")
    try:
        ev = evaluate(est.poses, gt.poses, est.times if by_time else None,
                      gt.times if by_time else None, align=args.align, delta=delta,
                      delta_unit=args.delta_unit, t_max_diff=args.t_max_diff)
    except MetricsError as err:
        raise MetricsError(f"{args.est} against {args.gt}: {err}") from None
    rpe_key = rpe_name(ev.rpe.delta, ev.rpe.unit)
    if args.json:
        d = ev.as_dict() | {"est": args.est, "gt": args.gt}
        d = {(rpe_key if key == "rpe" else key): value for key, value in d.items()}
        reasons = {(rpe_key if key == "rpe" else key): value
                   for key, value in _EVALUATE_REASONS.items()}
        print(strict_json(nulls_for_undefined(d, reasons), indent=2))
        return 0
    a, r, k = ev.ate, ev.rpe, ev.kitti
    print(f"est {args.est}: {ev.n_est} poses; gt {args.gt}: {ev.n_gt} poses; "
          f"{a.errors.size} matched by {ev.matched_by}")
    print(f"ATE ({a.align}{f', scale {a.s:.6g}' if a.align == 'sim3' else ''}): "
          f"rmse {a.rmse:.6g} m  mean {a.mean:.6g}  median {a.median:.6g}  max {a.max:.6g}")
    unit = "frames" if r.unit == "frames" else "m"
    print(f"RPE {rpe_key} (delta {r.delta:g} {unit}, {r.pairs.shape[0]} pairs): "
          f"trans rmse {r.trans.rmse:.6g} m  mean {r.trans.mean:.6g}  max {r.trans.max:.6g}; "
          f"rot rmse {r.rot.rmse:.6g} deg  mean {r.rot.mean:.6g}  max {r.rot.max:.6g}")
    if k.n_segments:
        print(f"KITTI segments ({k.n_segments} of 100..800 m): t_err {k.t_err_pct:.6g} %  "
              f"r_err {k.r_err_deg_per_m:.6g} deg/m")
    else:
        print("KITTI segments: none (the drive is shorter than 100 m)")
    return 0


def rpe_name(delta, unit: str) -> str:
    """The name of an RPE by its gap: ``rpe_1frames``, ``rpe_10frames``, ``rpe_100meters``.

    >>> rpe_name(10, "frames"), rpe_name(2.5, "meters")
    ('rpe_10frames', 'rpe_2.5meters')
    """
    return f"rpe_{float(delta):g}{unit}"


_NOT_FINITE = "undefined: the errors are not finite (the positions overflow)"
_STATS_REASONS = dict.fromkeys(("rmse", "mean", "median", "std", "min", "max"), _NOT_FINITE)
_EVALUATE_REASONS = {  # why a figure of vislam evaluate --json can be null
    "ate_m": _STATS_REASONS, "rpe": {"trans_m": _STATS_REASONS, "rot_deg": _STATS_REASONS},
    "kitti": dict.fromkeys(("t_err_pct", "r_err_deg_per_m"),
                           "no segment of 100..800 m (the drive is shorter than 100 m)"),
}

_BUILDERS.append(_add_evaluate)


def _add_check(sub) -> None:
    p = sub.add_parser(
        "check", help="which extrinsic makes a data file self-consistent",
        description="Load a course .npz file (any year's key names), validate it, and compare "
        "three readings of its imu_T_cam (as stored; diag(1,-1,-1,1) @ imu_T_cam; "
        "imu_T_cam @ diag(1,-1,-1,1)) by the median frame-to-frame stereo reprojection error "
        "with the IMU twist. A malformed file gives a one-line error and exit status 2.")
    p.add_argument("file", help="the .npz data file")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_check)


def _cmd_check(args) -> int:
    from ..data import EXTRINSIC_READINGS, check_extrinsic, load
    from .outputs import strict_json

    ds = load(args.file, extrinsic="raw", quiet=True)
    res = check_extrinsic(ds)
    undefined = [k for k, v in res["medians"].items() if not math.isfinite(v)]
    if args.json:
        out = dict(res, file=str(args.file), description={
            k: EXTRINSIC_READINGS[k] for k in res["medians"]})
        if undefined:
            out["medians"] = {k: None if k in undefined else v for k, v in res["medians"].items()}
            out["medians_reason"] = _medians_reason(res, undefined)
        print(strict_json(out, indent=2))
        return 0
    print(ds.summary())
    print(f"frame-to-frame stereo reprojection error with the IMU twist "
          f"(median over {res['n_pairs']} pairs):")
    for name in res["medians"]:
        what = EXTRINSIC_READINGS[name]
        mark = "   <- chosen" if name == res["choice"] else ""
        med = res["medians"][name]
        shown = f"{med:8.2f}" if math.isfinite(med) else f"{'n/a':>8s}"
        print(f"  {name:<12s}{shown} px   {what}{mark}")
    if undefined:
        print(f"  ({_medians_reason(res, undefined)})")
    return 0


def _medians_reason(res, undefined) -> str:
    if not res["n_pairs"]:
        return ("no frame-to-frame pairs: no landmark is seen at two consecutive steps with a "
                "disparity of at least 1 px; imu_T_cam is kept as stored")
    return (f"{', '.join(undefined)}: more than half of the pairs reproject behind the camera "
            "or to no finite pixel")


_BUILDERS.append(_add_check)


def _add_simulate(sub) -> None:
    from ..data.sim import DEFAULT_SIGMA_PX, DEFAULT_SIGMA_V, DEFAULT_SIGMA_W, SCENARIOS

    p = sub.add_parser(
        "simulate", help="simulate a stereo-inertial drive with ground truth (.npz)",
        description="Write a course-format .npz with ground truth (gt_poses, gt_landmarks, "
        "gt_outlier, meta_json). The motion is a built-in scenario, or comes from a pose file "
        "(KITTI: 12 numbers a line; TUM: t x y z qx qy qz qw); the same arguments give the "
        "same file, bit for bit.")
    p.add_argument("--scenario", choices=SCENARIOS, default="urban")
    p.add_argument("--seed", type=_whole(0), default=0)
    p.add_argument("--steps", type=_whole(2), default=None,
                   help="number of steps (default 1000; with --trajectory: all poses)")
    p.add_argument("--out", required=True, help="output .npz file")
    p.add_argument("--ground-truth", metavar="FILE.tum|FILE.kitti", default=None,
                   help="also write the true trajectory (world_T_imu) to this file, TUM or "
                   "KITTI by its extension, for vislam evaluate")
    p.add_argument("--trajectory", help="take the ground-truth motion from this pose file")
    p.add_argument("--format", choices=["kitti", "tum"], default=None,
                   help="format of --trajectory (default: from its extension)")
    p.add_argument("--trajectory-frame", choices=["imu", "camera"], default="imu",
                   help="poses of --trajectory are of an IMU-like body (x forward, z up; "
                   "default) or of an optical frame (z forward, y down: KITTI odometry "
                   "poses/XX.txt), re-expressed in the IMU convention")
    p.add_argument("--dt", type=_positive, default=0.1,
                   help="time step (s) for KITTI pose files, which have no time stamps")
    p.add_argument("--sigma-px", type=_non_negative, default=DEFAULT_SIGMA_PX,
                   help="pixel noise std, px (0: perfect pixels)")
    p.add_argument("--sigma-v", type=_non_negative, default=DEFAULT_SIGMA_V, help="m/s")
    p.add_argument("--sigma-w", type=_non_negative, default=DEFAULT_SIGMA_W, help="rad/s")
    p.add_argument("--outlier-rate", type=_rate, default=0.0)
    p.add_argument("--flip-extrinsic", action="store_true",
                   help="store diag(1,-1,-1,1) @ imu_T_cam, as the course's real 03 does")
    p.add_argument("--gyro-bias", type=_number, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("WX", "WY", "WZ"), help="fault: rad/s added to the measured ω")
    p.add_argument("--omega-rotation", type=_number, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("RX", "RY", "RZ"),
                   help="fault: ω reported in a frame rotated by exp(r^) from v's")
    p.add_argument("--velocity-scale", type=_number, default=1.0, help="fault: v_meas = s v")
    p.add_argument("--time-offset", type=_number, default=0.0,
                   help="fault: velocities sampled at t + offset (s)")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args) -> int:
    import time

    from ..data import save
    from ..data.sim import Faults, camera_to_imu_poses, simulate
    from .outputs import OutputError, check_output_file

    check_output_file(args.out)
    if args.ground_truth is not None:
        import os

        from ..data.trajio import TrajectoryFileError

        gt_format = {".tum": "tum", ".txt": "tum", ".kitti": "kitti"}.get(
            os.path.splitext(args.ground_truth)[1].lower())
        if gt_format is None:
            raise TrajectoryFileError(
                f"--ground-truth {args.ground_truth}: expected a file name ending in .tum "
                f"(or .txt) or .kitti, found {os.path.splitext(args.ground_truth)[1] or 'none'}")
        check_output_file(args.ground_truth, "--ground-truth")
    faults = Faults(gyro_bias=tuple(args.gyro_bias), omega_rotation=tuple(args.omega_rotation),
                    velocity_scale=args.velocity_scale, time_offset=args.time_offset)
    trajectory = times = None
    if args.trajectory:
        import numpy as np

        from ..data.trajio import detect_format, read_trajectory

        fmt = detect_format(args.trajectory, args.format)
        traj = read_trajectory(args.trajectory, fmt)
        if len(traj.poses) < 2:
            from ..data.trajio import TrajectoryFileError

            raise TrajectoryFileError(f"{args.trajectory}: expected at least 2 poses to "
                                      f"simulate a drive, found {len(traj.poses)}")
        trajectory = traj.poses
        times = traj.times if fmt == "tum" else 1.5e9 + args.dt * np.arange(len(trajectory))
        if args.trajectory_frame == "camera":
            trajectory = camera_to_imu_poses(trajectory)
    t0 = time.perf_counter()
    ds = simulate(scenario=args.scenario, seed=args.seed,
                  n_steps=args.steps if args.steps or args.trajectory else 1000,
                  sigma_px=args.sigma_px, sigma_v=args.sigma_v, sigma_w=args.sigma_w,
                  outlier_rate=args.outlier_rate, flip_extrinsic=args.flip_extrinsic,
                  faults=faults, trajectory=trajectory, time_stamps=times)
    try:
        save(args.out, ds)
    except OSError as err:
        raise OutputError(f"--out {args.out}: cannot write it ({err.strerror or err})") from None
    if args.ground_truth is not None:
        from ..data.trajio import write_trajectory

        try:
            write_trajectory(args.ground_truth, ds.time_stamps if gt_format == "tum" else None,
                             ds.gt_poses, gt_format)
        except OSError as err:
            raise OutputError(f"--ground-truth {args.ground_truth}: cannot write it "
                              f"({err.strerror or err})") from None
    print(f"{args.out}: {ds.summary()}; took {time.perf_counter() - t0:.1f} s")
    if args.ground_truth is not None:
        print(f"{args.ground_truth}: the true trajectory, {len(ds.gt_poses)} poses "
              f"({gt_format.upper()})")
    return 0


_BUILDERS.append(_add_simulate)



def _course_builders():
    from .course_commands import BUILDERS

    return BUILDERS


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="vislam", description="Visual-inertial SLAM with an EKF on SE(3): lessons and tools.",
        epilog="exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in [*_BUILDERS, *_course_builders()]:
        add(sub)
    for p in sub.choices.values():  # also after the command: vislam run --debug
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the traceback of an error instead of one line")
    return parser


def main(argv=None) -> int:
    """Run one ``vislam`` command; returns its exit status (:data:`EXIT_CODES`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a bad command line (2, one line printed)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    args.argv = argv
    if args.debug:
        return int(args.func(args) or 0)
    from ..core.errors import FilterHealthError
    from .outputs import OutputError

    def say(kind: str, err) -> None:
        print(f"vislam {args.command}: {kind}: {err}", file=sys.stderr)

    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"vislam {args.command}: interrupted; no partial file is left (each result file "
              "is the earlier one or the new one, whole)", file=sys.stderr)
        return EXIT_INTERRUPT
    except FilterHealthError as err:
        say("the filter broke down", err)
        return EXIT_FILTER
    except OutputError as err:
        say("output error", err)
        return EXIT_OUTPUT
    except (ValueError, FileNotFoundError) as err:  # InputError, DataError, ...: the input
        say("error", err)
        return EXIT_INPUT
    except OSError as err:  # the file system (a full disk, no permission)
        say("file-system error", err)
        return EXIT_OUTPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
