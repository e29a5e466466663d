"""``vislam run``'s filter: the invariant MSCKF by default; the joint EKF variants by flag
(invariant or standard, second or first order), each recorded in summary.json and named in
the table's first line."""

import json

import pytest
from cli_helpers import call


def test_default_is_the_msckf(tmp_path, small_file):
    out = tmp_path / "out"
    code, stdout, err = call(["run", small_file, "--out", out, "--no-progress", "--window", "9"])
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["filter"] == "msckf" and summary["window"] == 9
    assert 0 < summary["nis_per_dof"] < 3
    assert "(invariant MSCKF, 9 clones)" in stdout.splitlines()[0]


@pytest.mark.parametrize("flags, invariant, second_order, name", [
    (["--filter", "invariant"], True, True, "(invariant EKF, second order)"),
    (["--filter", "invariant", "--first-order"], True, False, "(invariant EKF, first order)"),
    (["--filter", "standard"], False, True, "(standard EKF, second order)"),
    (["--filter", "standard", "--first-order"], False, False, "(standard EKF, first order)"),
])
def test_ekf_flags(tmp_path, small_file, flags, invariant, second_order, name):
    out = tmp_path / "out"
    code, stdout, err = call(["run", small_file, "--out", out, "--no-progress", *flags])
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["filter"] == "ekf"
    assert summary["invariant"] is invariant and summary["second_order"] is second_order
    assert name in stdout.splitlines()[0]


def test_window_below_two_is_one_line(tmp_path, small_file):
    code, _, err = call(["run", small_file, "--out", tmp_path / "o", "--window", "1"])
    assert code == 2 and err.count("\n") == 1 and "--window" in err


def test_unknown_filter_is_one_line(tmp_path, small_file):
    code, _, err = call(["run", small_file, "--out", tmp_path / "o", "--filter", "ukf"])
    assert code == 2 and err.count("\n") == 1 and "--filter" in err
