"""What ``vislam run`` does on real course files of any year, measured per file.

For each file it runs the command a student runs, ``vislam run FILE`` (on a file without
ground truth: the file's own measured model, CONTRIBUTING.md §7), and prints the figures that
judge SLAM without ground truth: the altitude range of the estimate (raw, and with the
best-fit plane removed: the first IMU frame is not level), the share of observations the gate
accepts, the mean NIS of the accepted residuals against its expectation behind the gate, and
the time per file (the whole command: loading, diagnosis, filter, outputs; and the diagnosis
and the filter alone, from its summary.json). With
the MSCKF (``vislam run``'s default filter) the NIS is that of whole tracks per degree of
freedom (against its mean behind each track's gate, ``msckf.gated_nis_per_dof``), with the
joint EKF that of each accepted observation (its mean behind
the gate expected). The files:

1. the course's real 03, when its path is given (or found at ``../shared/data/03.npz``);
2. simulated files of other years' formats, without ground truth, with faults and noise
   unlike 03's: older key names (``cam_T_imu``, ``rotational_velocity``) and the newest
   year's pickled ``.npy`` (``v_t``, ``w_t``, two cameras), each with another K and baseline,
   another noise, gyro bias, velocity offset, disparity offset and repeated frames.

Then the stripped-metadata figure: clean simulated drives with their ground truth and noise
metadata removed, the default ``vislam run`` (which measures the noise itself) against the
run that knows the simulator's true noise levels (the same file with its metadata), ATE
against the removed ground truth. Goal: within 10 %.

Usage (from the project root)::

    python benchmarks/real_data.py [PATH/03.npz ...] [--json OUT.json] [--seeds N] [--steps N]
        [--repeat N] [--figure docs/real_data_other_year.png]

A path given and absent is exit status 2. Run times depend on the machine's load: each
file's command is timed ``--repeat`` times (3) and the least counts.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from vislam_lib import cli
from vislam_lib.core.metrics import altitude_ranges, ate
from vislam_lib.core.slam import SlamConfig, robust
from vislam_lib.data import load, save, sim
from vislam_lib.data.npz_writer import save_npy
from vislam_lib.data.trajio import read_trajectory

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "data" / "03.npz"

#: the figures to meet per file (and the stripped-metadata ATE ratio)
GOAL = {"altitude_range_flat_m": 8.0, "altitude_range_m": 30.0, "gate_accept_share": 0.90,
        "nis_rel": 0.10, "runtime_s": 5.0, "ate_ratio": 1.10}

#: the other years' simulated files: camera, noise and faults unlike the real 03's
OTHER_YEARS = {
    "older keys (.npz)": dict(
        K=np.array([[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]]), baseline=0.537,
        sigma_px=0.8, sigma_v=0.15, sigma_w=0.02, seed=31,
        faults=sim.Faults(gyro_bias=(0.004, -0.006, 0.003), time_offset=0.1,
                          disparity_offset=-0.25, repeated_frames=tuple(range(57, 1000, 41)))),
    "newest year (.npy)": dict(
        K=np.array([[610.0, 0.0, 700.0], [0.0, 610.0, 190.0], [0.0, 0.0, 1.0]]), baseline=0.75,
        sigma_px=0.4, sigma_v=0.25, sigma_w=0.01, seed=32,
        faults=sim.Faults(gyro_bias=(-0.003, 0.005, -0.004), velocity_scale=0.98,
                          disparity_offset=0.2)),
}


def expected_nis(config: SlamConfig | None = None) -> float:
    """E[NIS | NIS < gate] of an accepted residual under the filter's own pixel model."""
    config = config or SlamConfig()
    law = robust.nis_distribution(config.robust, robust._param(config))
    return float(robust.truncated_mean(law, robust.gate_threshold(config)))


def vislam_run(path: Path, out: Path, *extra, repeat: int = 1) -> dict:
    """``vislam run PATH --out OUT`` in-process, ``repeat`` times: its summary.json, the
    plane-removed altitude range of its trajectory and the wall time of the whole command,
    the least of the runs (``wall_runs_s`` all of them: this machine's speed varies by up to
    2x from one minute to the next)."""
    walls = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = cli.main(["run", str(path), "--out", str(out), "--no-progress", *extra])
        walls.append(time.perf_counter() - t0)
        if code != 0:
            raise RuntimeError(f"vislam run {path} failed with status {code}")
    summary = json.loads((out / "summary.json").read_text())
    poses = read_trajectory(out / "trajectory.tum", "tum").poses
    summary["altitude_range_flat_m"] = altitude_ranges(poses)[1]
    summary["wall_s"] = min(walls)
    summary["wall_runs_s"] = walls
    summary["poses"] = poses
    return summary


def _num(x, width: int, digits: int) -> str:
    """A figure, or n/a where the run left it undefined (summary.json's null)."""
    return f"{'n/a':>{width}s}" if x is None else f"{x:{width}.{digits}f}"


def goal_check(row: dict) -> dict:
    """{criterion: (value, met)} for one file's row (criteria whose figure the row has)."""
    nis_exp = row.get("expected_nis", 4.0)
    checks = {
        "plane-removed altitude <= 8 m": ("altitude_range_flat_m",
                                          lambda x: x <= GOAL["altitude_range_flat_m"]),
        "altitude range <= 30 m": ("altitude_range_m", lambda x: x <= GOAL["altitude_range_m"]),
        "gate accepts >= 90%": ("gate_accept_share", lambda x: x >= GOAL["gate_accept_share"]),
        f"mean NIS within 10% of {nis_exp:.2f}": (
            "mean_nis", lambda x: abs(x / nis_exp - 1) <= GOAL["nis_rel"]),
        # the whole command a student runs (loading, diagnosis, filter, outputs), in-process
        "<= 5 s per file (the command)": ("wall_s", lambda x: x <= GOAL["runtime_s"]),
    }
    return {name: (row[key], bool(ok(row[key]))) for name, (key, ok) in checks.items()
            if key in row and row[key] is not None}


def _within(kw: dict, steps: int) -> dict:
    """The simulator's arguments with the repeated frames inside a drive of ``steps``."""
    f = kw["faults"]
    return {**kw, "faults": replace(f, repeated_frames=tuple(
        t for t in f.repeated_frames if t < steps))}


def other_year_files(folder: Path, steps: int) -> dict:
    """{label: path} of the simulated other-year files, written without ground truth."""
    out = {}
    for label, kw in OTHER_YEARS.items():
        ds = sim.simulate(n_steps=steps, **_within(kw, steps))
        if label.endswith("(.npy)"):
            out[label] = save_npy(folder / "other.npy", ds)
            continue
        a = {"time_stamps": ds.time_stamps[None], "features": ds.features,
             "linear_velocity": ds.linear_velocity.T, "rotational_velocity":
             ds.angular_velocity.T, "K": ds.K, "b": np.array(ds.b),
             "cam_T_imu": np.linalg.inv(ds.imu_T_cam)}
        np.savez(folder / "older.npz", **a)
        out[label] = folder / "older.npz"
    return out


def file_row(path: Path, folder: Path, repeat: int = 1) -> dict:
    """The figures of one file under the default ``vislam run`` (timed ``repeat`` times)."""
    s = vislam_run(path, folder / "run", repeat=repeat)
    cfg = s["model"].get("config", {})
    row = {k: s.get(k) for k in ("altitude_range_m", "altitude_range_flat_m",
                                 "gate_accept_share", "mean_nis", "runtime_s", "wall_s",
                                 "wall_runs_s")}
    row["expected_nis"] = expected_nis(SlamConfig(sigma_px=cfg.get("sigma_px", 1.0)))
    row["diagnosis_s"] = s["model"].get("diagnosis_s")  # None: no diagnosis ran
    row["filter"] = s.get("filter", "ekf")
    if row["mean_nis"] is None and s.get("nis_per_dof") is not None:
        # the MSCKF scores whole tracks: their NIS per degree of freedom against its mean
        # behind the gate (the χ² mean truncated at each track's gate, over the tracks used)
        row["mean_nis"] = s["nis_per_dof"]
        row["expected_nis"] = s.get("nis_per_dof_expected") or 1.0
    row["applied"] = s["model"].get("applied", [])
    row["model"] = s["model"]["kind"]
    return row


def stripped_rows(folder: Path, seeds: int, steps: int) -> list[dict]:
    """Per clean drive: ATE of the default run on the stripped file and of the run that knows
    the true noise (the file with its metadata; its ground truth is what both are scored on)."""
    rows = []
    for seed in range(seeds):
        ds = sim.simulate(n_steps=steps, seed=100 + seed)
        full = save(folder / f"clean{seed}.npz", ds)
        a = dict(np.load(full))
        for key in ("gt_poses", "gt_landmarks", "gt_outlier", "meta_json"):
            a.pop(key, None)
        bare = folder / f"bare{seed}.npz"
        np.savez(bare, **a)
        known = vislam_run(full, folder / "known")
        measured = vislam_run(bare, folder / "measured")
        gt = load(full, quiet=True).gt_poses
        rows.append({"seed": 100 + seed, "ate_known_m": ate(known["poses"], gt).rmse,
                     "ate_measured_m": ate(measured["poses"], gt).rmse,
                     "measured": measured["model"].get("config", {}),
                     "applied": measured["model"].get("applied", [])})
    return rows


def draw_figure(path: Path, gt_poses, folder: Path, out_png: Path, title: str) -> None:
    """Top view and altitude of ``vislam run`` on a simulated file without ground truth: the
    report's model (``--model report``) and the file's measured model (the default), against
    the simulator's true path (which the runs never see)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"report's model (--model report)": vislam_run(path, folder / "rep", "--model",
                                                          "report"),
            "measured model (default)": vislam_run(path, folder / "mea")}
    fig, (top, alt) = plt.subplots(1, 2, figsize=(11, 4.2))
    gt = gt_poses[:, :3, 3] - gt_poses[0, :3, 3]
    top.plot(gt[:, 0], gt[:, 1], "k-", lw=2.5, alpha=0.35, label="true path (not in the file)")
    t = np.arange(len(gt)) * float(np.median(np.diff(read_trajectory(
        folder / "mea" / "trajectory.tum", "tum").times)))
    alt.plot(t, gt[:, 2], "k-", lw=2.5, alpha=0.35, label="true")
    for (label, s), color in zip(runs.items(), ("tab:red", "tab:blue"), strict=True):
        p = s["poses"][:, :3, 3]
        acc = s["gate_accept_share"]
        err = ate(s["poses"], gt_poses).rmse
        top.plot(p[:, 0], p[:, 1], color=color, lw=1.2, label=f"{label}: ATE {err:.2f} m, "
                 f"{100 * acc:.0f} % accepted")
        alt.plot(t, p[:, 2], color=color, lw=1.2,
                 label=f"{label}: range {s['altitude_range_m']:.1f} m")
    top.set(xlabel="x (m)", ylabel="y (m)", title="from above", aspect="equal")
    alt.set(xlabel="time (s)", ylabel="altitude z (m)", title="altitude")
    top.legend(fontsize=7, loc="best")
    alt.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", help="real course files (default: the real 03 if found)")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON to OUT")
    ap.add_argument("--seeds", type=int, default=3, help="clean drives of the stripped figure")
    ap.add_argument("--steps", type=int, default=1000, help="steps of each simulated drive")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each file's command; its "
                    "time is the least (default 3)")
    ap.add_argument("--figure", metavar="PNG", help="also draw the older-keys simulated file's "
                    "runs (report's model, measured model, the true path) into PNG")
    args = ap.parse_args(argv)
    paths = [Path(p) for p in args.paths] or ([DEFAULT] if DEFAULT.is_file() else [])
    for p in paths:
        if not p.is_file():
            print(f"real_data: the course's data file is absent ({p}); pass its path as the "
                  "first argument (it is licensed non-commercial and not in the project)",
                  file=sys.stderr)
            return 2
    rows, result = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = {f"real {p.name}": p for p in paths} | other_year_files(tmp, args.steps)
        for label, path in files.items():
            rows[label] = file_row(path, tmp, args.repeat)
        strip = stripped_rows(tmp, args.seeds, args.steps)
        if args.figure:
            label = "older keys (.npz)"
            kw = _within(OTHER_YEARS[label], args.steps)
            gt = sim.simulate(n_steps=args.steps, **kw).gt_poses
            draw_figure(files[label], gt, tmp, Path(args.figure),
                        "vislam run on a simulated file of another year: older key names; K, "
                        "baseline, noise, gyro bias,\nvelocity offset, disparity offset and "
                        "repeated frames unlike the real 03's")
    print(f"{'file':<22s} {'flat':>6s} {'alt':>6s} {'accept':>7s} {'NIS':>5s} {'exp':>5s} "
          f"{'diag':>5s} {'filter':>7s} {'command':>8s}")
    print(f"{'':<22s} {'m':>6s} {'m':>6s} {'':>7s} {'':>5s} {'':>5s} {'s':>5s} {'s':>7s} "
          f"{'s':>8s}")
    for label, r in rows.items():
        cells = [_num(r[k], w, d) for k, w, d in (
            ("altitude_range_flat_m", 6, 1), ("altitude_range_m", 6, 1),
            ("gate_accept_share", 7, 3), ("mean_nis", 5, 2), ("expected_nis", 5, 2),
            ("diagnosis_s", 5, 1), ("runtime_s", 7, 1), ("wall_s", 8, 1))]
        print(f"{label:<22s} " + " ".join(cells))
    print(f"command: the least of {args.repeat} runs in this process (runs: "
          + "; ".join(f"{label} " + ", ".join(f"{w:.1f}" for w in r["wall_runs_s"])
                      for label, r in rows.items()) + " s)")
    for label, r in rows.items():
        print(f"\n{label}: filter {r['filter']}, model '{r['model']}', applied: "
              + ("; ".join(r["applied"]) or "nothing"))
        for name, (value, met) in goal_check(r).items():
            print(f"    {name:<32s} {value:8.3f}  {'met' if met else 'NOT met'}")
    print("\nstripped metadata (clean drives, ground truth and noise removed): ATE of the default "
          "run against the run that knows the true noise")
    for r in strip:
        ratio = r["ate_measured_m"] / r["ate_known_m"]
        m = r["measured"]
        print(f"  seed {r['seed']}: known {r['ate_known_m']:.2f} m, measured "
              f"{r['ate_measured_m']:.2f} m, ratio {ratio:.3f} "
              f"({'met' if ratio <= GOAL['ate_ratio'] else 'NOT met'}); measured σ_px "
              f"{m.get('sigma_px', float('nan')):.3f}, σ_v {m.get('sigma_v', float('nan')):.3f},"
              f" σ_ω {m.get('sigma_w', float('nan')):.4f}; applied: "
              + ("; ".join(r["applied"]) or "nothing"))
    if strip:
        mean_ratio = np.mean([r["ate_measured_m"] / r["ate_known_m"] for r in strip])
        print(f"  mean ratio {mean_ratio:.3f} (goal <= {GOAL['ate_ratio']:.2f})")
    if args.json:
        result = {"files": rows, "stripped": strip}
        Path(args.json).write_text(json.dumps(result, indent=2, default=float) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
