"""``vislam diagnose FILE [--json]`` and the model ``vislam run`` takes (``--model``).

:func:`add_diagnose` builds the subcommand: it loads a course file (its extrinsic chosen by
the check) and prints the table of :meth:`Diagnosis.table` (one line per quantity: value ±
1σ, threshold, verdict), or with ``--json`` the diagnosis that ``vislam run --model D.json``
takes back. :func:`add_model_argument` and :func:`choose_model` give ``vislam run`` its
model: a file without ground truth runs its own measured model by default (diagnose, apply
what is significant, the measured noise, a gyro-bias prior); ``--model report`` the report's
plain model; ``--model measured`` asks for the measured model on a file with ground truth;
``--model DIAG.json`` takes a saved diagnosis.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

__all__ = ["add_diagnose", "add_model_argument", "choose_model", "MODEL_HELP"]

MODEL_HELP = (
    "the motion and noise model: 'measured' (the default on a file without ground truth: "
    "diagnose the file, apply only the corrections found significant, the measured noise "
    "levels and a gyro-bias prior from the measurement), 'report' (the report's plain model; "
    "the default on a file with ground truth or with no file), or DIAG.json (a diagnosis "
    "saved by 'vislam diagnose FILE --json')")


def add_diagnose(sub) -> None:
    p = sub.add_parser(
        "diagnose", help="measure what the report's model misses on a data file",
        description="Measure on a course file (any year's format) what the report's model "
        "misses: repeated frames, the velocity sample offset and time offset, the gyro bias "
        "and its drift, an ω rotation, a velocity scale, a residual extrinsic rotation, the "
        "disparity offset, and the noise levels of v, ω and the pixels, each with its 1σ and a "
        "verdict (significant when |x| > 3σ and larger than a threshold derived from the "
        "file's own noise). --json prints the diagnosis that vislam run --model takes.")
    p.add_argument("file", help="the data file (.npz, or the newest year's .npy)")
    p.add_argument("--json", action="store_true", help="print the diagnosis as JSON")
    add_extrinsic_argument(p)
    p.set_defaults(func=_cmd_diagnose)


def add_extrinsic_argument(p) -> None:
    """``--extrinsic``: which reading of the file's stored extrinsic to use."""
    from ..data.extrinsic import EXTRINSIC_READINGS

    p.add_argument("--extrinsic", choices=["auto", *EXTRINSIC_READINGS], default="auto",
                   help="the stored imu_T_cam as is (raw), flipped on the IMU side (flip) or the "
                   "camera side (flip_camera), its camera frame turned into the optical one "
                   "(optical: the newest year's convention), or whichever makes the file "
                   "self-consistent (auto, the default)")


def _cmd_diagnose(args) -> int:
    from ..data import load
    from ..experiments.corrections import measured_model
    from ..experiments.diagnose import diagnose

    d = diagnose(load(args.file, extrinsic=args.extrinsic, quiet=True))
    if args.json:
        print(d.to_json(indent=2))
        return 0
    for line in d.table():
        print(line)
    corr, cfg = measured_model(d)
    print("vislam run would apply:" if corr.any else "vislam run would apply no correction")
    for line in [*corr.applied, _noise_line(cfg)]:
        print(f"  {line}")
    return 0


def add_model_argument(p) -> None:
    """``--model measured|report|DIAG.json`` on the ``run`` parser."""
    p.add_argument("--model", default=None, metavar="measured|report|DIAG.json",
                   help=MODEL_HELP)


def choose_model(args, ds, config, source):
    """(dataset, config, record, lines) of the model ``vislam run`` runs: ``ds`` corrected,
    ``config`` with the measured noise and bias prior (a --sigma-* given on the command line
    still wins), the ``model`` record of summary.json and the lines to print (one per
    correction; ``diagnosis_s`` the diagnosis's wall time). The report's model returns ds and
    config unchanged."""
    kind = args.model
    if kind is None:
        kind = "report" if ds.has_ground_truth or args.data is None else "measured"
    if kind == "report":
        return ds, config, {"kind": "report", "applied": []}, []
    import numpy as np

    from ..core.errors import InputError
    from ..experiments.corrections import measured_model
    from ..experiments.diagnose import diagnose
    from .run_job import check_observations

    if args.mode != "dead-reckoning":
        check_observations(ds, config, source)  # what run() checks first, before diagnosing
    diagnosis_s = None
    if kind == "measured":
        try:
            t0 = time.perf_counter()
            d = diagnose(ds)
            diagnosis_s = time.perf_counter() - t0
        except (InputError, np.linalg.LinAlgError) as err:
            if args.model is not None:  # asked for: the error is the answer
                raise
            return ds, config, {"kind": "report", "applied": [], "reason": str(err)}, [
                f"vislam: {err}; running the report's model"]
    else:
        d = _read_diagnosis(kind)
        if d.n_steps != ds.n_steps:
            raise ValueError(f"--model {kind}: a diagnosis of {d.n_steps} steps ('{d.name}'), "
                             f"but {source} has {ds.n_steps} steps; diagnose this file")
    corr, measured = measured_model(d)
    over = {k: getattr(args, k) for k in ("sigma_px", "sigma_v", "sigma_w")
            if getattr(args, k) is not None}
    bias = {} if config.invariant else dict(gyro_bias=measured.gyro_bias,
                                            bias_prior_std=measured.bias_prior_std,
                                            bias_walk=measured.bias_walk)
    config = replace(config, **{"sigma_px": measured.sigma_px, "sigma_v": measured.sigma_v,
                                "sigma_w": measured.sigma_w, "robust": measured.robust,
                                **bias, **over})
    lines = [f"vislam: {Path(str(source)).name}: the file's measured model"
             + ("" if kind == "measured" else f" (from {kind})") + ":"]
    lines += [f"  applied: {line}" for line in corr.applied] or ["  applied: no correction "
                                                                  "(none is significant)"]
    lines.append(f"  filter: {_noise_line(config)}")
    if measured.gyro_bias and config.invariant:
        lines.append("  (no bias state: the MSCKF and the invariant EKF have none; the bias "
                     "mean is taken off ω all the same)")
    record = {"kind": "measured" if kind == "measured" else "diagnosis-file",
              "source": None if kind == "measured" else str(kind),
              "applied": list(corr.applied), "corrections": corr.as_dict(),
              "config": {k: getattr(config, k) for k in (
                  "sigma_px", "sigma_v", "sigma_w", "gyro_bias", "bias_prior_std",
                  "bias_walk", "robust")},
              "diagnosis": d.to_dict(),
              "diagnosis_s": diagnosis_s}  # its wall time (None: read from a file)
    return corr.apply(ds), config, record, lines


def _noise_line(cfg) -> str:
    line = (f"σ_px {cfg.sigma_px:.3g} px, σ_v {cfg.sigma_v:.3g} m/s, σ_ω {cfg.sigma_w:.3g} "
            "rad/s")
    if cfg.gyro_bias:
        line += (f"; gyro-bias state, prior std {cfg.bias_prior_std:.2g} rad/s, random walk "
                 f"{cfg.bias_walk:.2g} rad/s/√s")
    if cfg.robust:
        line += f"; {cfg.robust} update"
    return line


def _read_diagnosis(path):
    from ..data.errors import DataError, DataFileNotFound
    from ..experiments.diagnose import Diagnosis

    p = Path(path)
    if not p.is_file():
        raise DataFileNotFound(f"--model {path}: no such file (expected 'measured', 'report' "
                               "or a diagnosis saved by 'vislam diagnose FILE --json')")
    try:
        return Diagnosis.from_json(p.read_text(encoding="utf-8"))
    except (ValueError, TypeError, UnicodeDecodeError) as err:
        msg = " ".join(str(err).split())
        raise DataError(f"--model {path}: expected a diagnosis saved by 'vislam diagnose FILE "
                        f"--json', found {msg}") from None
