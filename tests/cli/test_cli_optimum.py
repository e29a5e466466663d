"""``vislam run --mode batch`` and ``--mode smoother``: the same outputs as the other modes,
figures that agree with the files, and a bad ``--lag`` refused in one line."""

import json

import numpy as np
import pytest
from cli_helpers import call, one_line

from vislam_lib.core.metrics import ate
from vislam_lib.data.trajio import read_trajectory


@pytest.mark.parametrize("mode, extra, figure", [("batch", [], "batch.png"),
                                                 ("smoother", ["--lag", "0.5"], "smoother.png")])
def test_optimum_modes_write_every_output(tmp_path, small_file, small_ds, mode, extra, figure):
    out = tmp_path / "out"
    code, stdout, err = call(["run", small_file, "--mode", mode, *extra, "--out", out,
                              "--no-progress"])
    assert code == 0, err
    files = json.loads((out / "vislam-run.json").read_text())["files"]
    assert set(files) == {"trajectory.tum", "trajectory.kitti", "ground_truth.tum",
                          "ground_truth.kitti", "map.npz", figure, "summary.json"}
    for name in files:
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == mode and summary["steps"] == small_ds.n_steps
    est = read_trajectory(out / "trajectory.tum", "tum").poses
    np.testing.assert_allclose(ate(est, small_ds.gt_poses).rmse, summary["ate_m"], atol=1e-4)
    assert summary["ate_m"] < summary["ate_dead_reckoning_m"]
    assert summary["mean_nees"] is not None and np.isfinite(summary["mean_nees"])
    with np.load(out / "map.npz") as m:
        assert m["initialized"].sum() == summary["landmarks"] > 0
    label = {"batch": "batch optimum", "smoother": "smoother"}[mode]
    assert any(line.startswith(label) for line in stdout.splitlines())
    if mode == "smoother":
        assert summary["lag_s"] == 0.5
    else:
        assert 0.5 < summary["cost_ratio"] < 2 and summary["iterations"] >= 1
        assert summary["init"] == "msckf" and summary["behind_camera"] == 0


@pytest.mark.parametrize("argv, message", [
    (["--mode", "smoother", "--lag", "-1"], "argument --lag: expected a finite number > 0, "
                                            "found '-1'"),
    (["--mode", "smoother", "--lag", "nan"], "argument --lag: expected a finite number, "
                                             "found 'nan'"),
    (["--mode", "smoother", "--lag", "x"], "argument --lag: expected a number, found 'x'"),
    (["--mode", "slam", "--lag", "1"], "--lag applies to --mode smoother only, not --mode slam"),
])
def test_bad_lag_is_one_line_and_exit_2(tmp_path, small_file, argv, message):
    out = tmp_path / "out"
    code, _, err = call(["run", small_file, *argv, "--out", out, "--no-progress"])
    assert code == 2
    assert message in one_line(err)
    assert not out.exists()
