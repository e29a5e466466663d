"""``vislam run``'s filter: the invariant EKF with the second-order observation terms by
default; the earlier variants by flag, each recorded in summary.json and named in the table."""

import json

import pytest
from cli_helpers import call


@pytest.mark.parametrize("flags, invariant, second_order, name", [
    ([], True, True, "(invariant EKF, second order)"),
    (["--first-order"], True, False, "(invariant EKF, first order)"),
    (["--filter", "standard"], False, True, "(standard EKF, second order)"),
    (["--filter", "standard", "--first-order"], False, False, "(standard EKF, first order)"),
])
def test_filter_flags(tmp_path, small_file, flags, invariant, second_order, name):
    out = tmp_path / "out"
    code, stdout, err = call(["run", small_file, "--out", out, "--no-progress", *flags])
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["invariant"] is invariant and summary["second_order"] is second_order
    assert name in stdout.splitlines()[0]


def test_unknown_filter_is_one_line(tmp_path, small_file):
    code, _, err = call(["run", small_file, "--out", tmp_path / "o", "--filter", "ukf"])
    assert code == 2 and err.count("\n") == 1 and "--filter" in err
