"""``vislam run`` teaches (issue 17, item 3): it ends with a table of the figures of merit
and a line on what each means, names every file it wrote, writes the ground truth so that
``vislam evaluate`` can compare the two files, and draws a figure with its figures of merit."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import call, course_arrays, one_line

from vislam_lib.cli.outputs import MANIFEST
from vislam_lib.cli.run_job import report
from vislam_lib.core.metrics import nees_band
from vislam_lib.data import load
from vislam_lib.data.trajio import read_kitti, read_tum
from vislam_lib.lessons.figures import draw_run_figure

COLUMNS = ["ATE (m)", "drift (m)", "altitude range (m)", "accepted", "NEES (6 expected)"]
NUMBER = r"(n/a|-?[\d.]+(?:e[-+]\d+)?(?: %)?)"


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A short simulated drive with ground truth (vislam simulate --steps 150)."""
    folder = tmp_path_factory.mktemp("teach")
    code, _, err = call(["simulate", "--steps", 150, "--seed", 1, "--out", folder / "d.npz"])
    assert code == 0, err
    return folder / "d.npz"


@pytest.fixture(scope="module")
def no_gt_drive(tmp_path_factory, drive):
    """The same drive as a student's course file: no ground truth, no meta_json."""
    path = tmp_path_factory.mktemp("real") / "course.npz"
    np.savez(path, **course_arrays(load(drive, quiet=True)))
    return path


def run(data, out, *more):
    code, stdout, err = call(["run", data, "--out", out, "--no-progress", *more])
    assert code == 0, err
    return stdout


@pytest.fixture(scope="module")
def slam_run(tmp_path_factory, drive):
    out = tmp_path_factory.mktemp("slam") / "out"
    return out, run(drive, out)


def table(stdout: str) -> dict:
    """{row label: [the five cells]} of the printed table; checks the header."""
    lines = stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if "ATE (m)" in line)
    header = lines[head]
    positions = [header.index(c) for c in COLUMNS]
    assert positions == sorted(positions), header
    assert set(lines[head + 1]) == {"-"}
    rows = {}
    for line in lines[head + 2:]:
        m = re.fullmatch(rf"(\S.*?)\s+{NUMBER}\s+{NUMBER}\s+{NUMBER}\s+{NUMBER}\s+{NUMBER}",
                         line)
        if not m:
            break
        rows[m.group(1)] = list(m.groups()[1:])
    return rows


def listed_files(stdout: str) -> list[str]:
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("wrote into "))
    files = []
    for line in lines[start + 1:]:
        if not line.startswith("  "):
            break
        files.append(line.split()[0])
    return files


def three_digits(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


# ---------------------------------------------------------------- the table
def test_the_table_has_a_row_per_trajectory_and_the_figures_of_merit(slam_run):
    out, stdout = slam_run
    summary = json.loads((out / "summary.json").read_text())
    rows = table(stdout)
    assert list(rows) == ["dead reckoning", "SLAM", "ground truth"]
    dr, slam, gt = rows["dead reckoning"], rows["SLAM"], rows["ground truth"]
    assert slam[0] == three_digits(summary["ate_m"])
    assert dr[0] == three_digits(summary["ate_dead_reckoning_m"])
    assert slam[1] == three_digits(summary["final_drift_m"])
    assert dr[1] == three_digits(summary["final_drift_dead_reckoning_m"])
    assert slam[3] == f"{100 * summary['gate_accept_share']:.1f} %" and dr[3] == "n/a"
    assert slam[4] == three_digits(summary["mean_nees"])
    assert dr[4] == three_digits(summary["mean_nees_dead_reckoning"])
    assert gt[:2] == ["0", "0"] and gt[3:] == ["n/a", "n/a"]
    # the long line of key-value pairs is gone
    assert "mean_nees" not in stdout and "realtime_factor" not in stdout


def test_the_nees_line_says_what_the_number_means(slam_run):
    out, stdout = slam_run
    summary = json.loads((out / "summary.json").read_text())
    lo, hi = nees_band(6, runs=1)
    m = re.search(r"^SLAM: mean NEES (\S+) against 6 expected \(one-run 95 % band "
                  r"([\d.]+)\.\.([\d.]+)\): (\w+),.*; lesson 05 ", stdout, re.M)
    assert m, stdout
    assert m.group(1) == three_digits(summary["mean_nees"])
    assert (float(m.group(2)), float(m.group(3))) == (round(lo, 2), round(hi, 2))
    value = summary["mean_nees"]
    expected = "overconfident" if value > hi else "pessimistic" if value < lo else "consistent"
    assert m.group(4) == expected
    assert re.search(r"^dead reckoning: mean NEES .*; lesson 02 measures it\.$", stdout, re.M)


@pytest.mark.parametrize("value, verdict, tail", [
    (5046.3, "overconfident", "lesson 05 measures why."),
    (6.2, "consistent", "lesson 05 measures it."),
    (0.4, "pessimistic", "lesson 05 measures it.")])
def test_the_nees_verdict_follows_the_one_run_band(value, verdict, tail):
    summary = {"mode": "slam", "data": "x", "steps": 10, "duration_s": 1.0, "ate_m": 1.0,
               "ate_dead_reckoning_m": 2.0, "final_drift_m": 1.5,
               "final_drift_dead_reckoning_m": 3.0, "mean_nees": value,
               "mean_nees_dead_reckoning": 6.0, "gate_accept_share": 0.9}
    line = next(ln for ln in report(summary) if ln.startswith("SLAM: mean NEES"))
    assert f"mean NEES {three_digits(value)} against 6 expected" in line
    assert f": {verdict}," in line and line.endswith(tail)


@pytest.mark.parametrize("per_dof, words", [
    (0.944, "as large as the filter predicts (+2 %, within 10 %)"),
    (0.836, "smaller than the filter predicts (-10 %)"),
    (1.2, "larger than the filter predicts (+29 %)")])
def test_the_nis_verdict_allows_ten_percent(per_dof, words):
    """A file without ground truth: the tracks' mean NIS per dof against its gated mean is
    'as predicted' within 10 %, else larger or smaller, with the difference in per cent."""
    summary = {"mode": "slam", "data": "x", "steps": 10, "duration_s": 1.0,
               "gate_accept_share": 0.9, "nis_per_dof": per_dof, "nis_per_dof_expected": 0.929}
    line = next(ln for ln in report(summary) if ln.startswith("mean NIS per degree"))
    assert f"the tracks' residuals are {words} (lesson 07)." in line


# ---------------------------------------------------------------- the files
def test_the_files_listed_are_the_manifest(slam_run):
    out, stdout = slam_run
    manifest = json.loads((out / MANIFEST).read_text())
    assert listed_files(stdout) == [str(out / f) for f in [*manifest["files"], MANIFEST]]
    assert {"ground_truth.tum", "ground_truth.kitti"} <= set(manifest["files"])
    assert "wrote into" in stdout and "and the figure" not in stdout


def test_evaluate_on_the_two_files_gives_the_summary_figures(slam_run, drive):
    out, stdout = slam_run
    summary = json.loads((out / "summary.json").read_text())
    assert "rpe_m" not in summary and "rpe_10frames_m" in summary
    est, gt = out / "trajectory.tum", out / "ground_truth.tum"
    assert f"vislam evaluate {est} {gt} --delta 10" in stdout
    code, res, err = call(["evaluate", est, gt, "--json"])
    assert code == 0, err
    res = json.loads(res)
    assert abs(res["ate_m"]["rmse"] - summary["ate_m"]) < 1e-6
    assert "rpe" not in res and res["rpe_1frames"]["delta"] == 1
    code, res, err = call(["evaluate", est, gt, "--json", "--delta", 10])
    assert code == 0, err
    assert abs(json.loads(res)["rpe_10frames"]["trans_m"]["rmse"]
               - summary["rpe_10frames_m"]) < 1e-6
    code, text, err = call(["evaluate", out / "trajectory.kitti", out / "ground_truth.kitti"])
    assert code == 0, err
    assert f"rmse {summary['ate_m']:.4f}"[:-1] in text and "RPE rpe_1frames " in text
    truth = load(drive, quiet=True).gt_poses
    assert np.allclose(read_tum(gt).poses, truth, rtol=0, atol=1e-12)  # quaternions
    assert np.array_equal(read_kitti(out / "ground_truth.kitti").poses, truth)


def test_evaluate_names_its_rpe_by_the_gap_in_meters(slam_run):
    out, _ = slam_run
    code, res, err = call(["evaluate", out / "trajectory.tum", out / "ground_truth.tum",
                           "--json", "--delta", 5, "--delta-unit", "meters"])
    assert code == 0, err
    assert "rpe_5meters" in json.loads(res)


# ---------------------------------------------------------------- the figure
def test_the_figure_shows_the_figures_of_merit_a_top_down_and_a_time_panel(slam_run, drive):
    out, _ = slam_run
    assert (out / "slam.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    ds = load(drive, quiet=True)
    est = read_tum(out / "trajectory.tum").poses
    fig = draw_run_figure(ds, est, dead_reckoning=ds.gt_poses * 1.0, title="d: SLAM",  # a copy
                          label="SLAM", figures=summary)
    title = fig._suptitle.get_text()
    assert title.startswith("d: SLAM\n") and "ATE" in title
    assert f"SLAM {three_digits(summary['ate_m'])} m" in title
    axes = fig.axes
    assert len(axes) >= 2
    assert axes[0].get_xlabel() == "x (m)" and axes[0].get_ylabel() == "y (m)"
    assert axes[1].get_ylabel() == "altitude z (m)" and axes[-1].get_xlabel() == "time (s)"
    assert axes[-1].get_ylabel() == "position error (m)"  # with ground truth
    labels = {line.get_label() for line in axes[0].lines}
    assert {"ground truth", "dead reckoning", "SLAM"} <= labels


def test_the_error_panel_leaves_out_a_start_exact_up_to_rounding(drive):
    """An estimate that starts at the true pose up to rounding (1e-17 m, as the batch optimum
    does) must not stretch the log axis of the error panel down to 1e-17."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    ds = load(drive, quiet=True)
    est = ds.gt_poses.copy()
    est[:, 0, 3] += np.r_[1e-17, np.full(ds.n_steps - 1, 0.05)]
    fig = draw_run_figure(ds, est, label="batch optimum")
    FigureCanvasAgg(fig).draw()
    err = fig.axes[-1]
    assert err.get_ylabel() == "position error (m)" and err.get_yscale() == "log"
    assert err.get_ylim()[0] > 1e-6, err.get_ylim()


def test_far_landmarks_do_not_shrink_the_drive(drive, caplog):
    """A map with points kilometres away (far tracks are fitted): the top-down view stays the
    drive's, with a margin, and the legend says how many points lie beyond that box; the
    equal aspect widens the view without a warning from matplotlib about fixed limits."""
    import logging

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    ds = load(drive, quiet=True)
    p = ds.gt_poses[:, :2, 3]
    extent = float((p.max(axis=0) - p.min(axis=0)).max())
    lm = np.r_[ds.gt_landmarks[:50], [[5e4, -3e4, 2.0], [np.nan, np.nan, np.nan]]]
    fig = draw_run_figure(ds, ds.gt_poses, landmarks=lm, label="SLAM")
    with caplog.at_level(logging.WARNING, logger="matplotlib"):
        FigureCanvasAgg(fig).draw()
    assert not [r for r in caplog.records if "limits" in r.getMessage()]
    top = fig.axes[0]
    assert max(np.ptp(top.get_xlim()), np.ptp(top.get_ylim())) < 3 * extent + 100
    assert any("beyond the drive's box" in line.get_label() for line in top.lines)


# ---------------------------------------------------------------- without ground truth
def test_a_file_without_ground_truth_prints_n_a_and_writes_no_ground_truth(tmp_path,
                                                                         no_gt_drive):
    out = tmp_path / "out"
    stdout = run(no_gt_drive, out)
    rows = table(stdout)
    assert list(rows) == ["dead reckoning", "SLAM"]
    for cells in rows.values():
        assert cells[0] == cells[1] == cells[4] == "n/a"
        assert cells[2] != "n/a"
    assert rows["SLAM"][3].endswith(" %")
    assert "no ground truth in this file" in stdout and "mean NIS" in stdout
    assert "vislam evaluate" not in stdout
    assert not list(out.glob("ground_truth.*"))
    manifest = json.loads((out / MANIFEST).read_text())
    assert listed_files(stdout) == [str(out / f) for f in [*manifest["files"], MANIFEST]]
    summary = json.loads((out / "summary.json").read_text())
    ds = load(no_gt_drive, quiet=True)
    fig = draw_run_figure(ds, read_tum(out / "trajectory.tum").poses, label="SLAM",
                          figures=summary)
    title = fig._suptitle.get_text()
    assert "no ground truth" in title and "altitude range" in title and "mean NIS" in title
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "altitude z (m)"


def test_a_run_without_ground_truth_removes_an_earlier_runs_ground_truth(slam_run,
                                                                        no_gt_drive,
                                                                        tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(slam_run[0], out)
    (out / "notes.txt").write_text("mine")
    run(no_gt_drive, out)
    assert not list(out.glob("ground_truth.*")) and (out / "notes.txt").exists()


@pytest.mark.parametrize("mode, label", [("dead-reckoning", None), ("mapping", "mapping")])
def test_other_modes_have_their_rows(tmp_path, drive, mode, label):
    rows = table(run(drive, tmp_path / "out", "--mode", mode))
    assert list(rows) == ["dead reckoning", *([label] if label else []), "ground truth"]


# ---------------------------------------------------------------- simulate --ground-truth
@pytest.mark.parametrize("name", ["gt.tum", "gt.kitti"])
def test_simulate_writes_the_true_trajectory(tmp_path, name):
    code, stdout, err = call(["simulate", "--steps", 20, "--out", tmp_path / "d.npz",
                              "--ground-truth", tmp_path / name])
    assert code == 0, err
    ds = load(tmp_path / "d.npz", quiet=True)
    traj = (read_tum if name.endswith(".tum") else read_kitti)(tmp_path / name)
    assert np.allclose(traj.poses, ds.gt_poses, rtol=0, atol=1e-12)
    if name.endswith(".tum"):
        assert np.array_equal(traj.times, ds.time_stamps)
    assert str(tmp_path / name) in stdout


def test_simulate_refuses_a_ground_truth_name_it_cannot_tell_and_writes_nothing(tmp_path):
    code, _, err = call(["simulate", "--steps", 20, "--out", tmp_path / "d.npz",
                         "--ground-truth", tmp_path / "gt.csv"])
    assert code == 2 and "--ground-truth" in one_line(err) and ".kitti" in err
    assert list(Path(tmp_path).iterdir()) == []
