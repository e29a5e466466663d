"""``vislam diagnose`` and the model ``vislam run`` takes (``--model``): a file without ground
truth runs its own measured model by default, prints what it applied and records it in
summary.json; ``--model report`` and ``--model DIAG.json``; bad values are one line, exit 2."""

import json

import numpy as np
import pytest
from cli_helpers import call, course_arrays, one_line

from vislam_lib.data import sim
from vislam_lib.experiments.diagnose import Diagnosis

FAULTS = sim.Faults(gyro_bias=(-0.01, 0.008, -0.012), disparity_offset=0.3,
                    repeated_frames=(40, 41, 90, 150))
NOISE = {"sigma_px": 0.5, "sigma_v": 0.3, "sigma_w": 0.015}


@pytest.fixture(scope="module")
def faulty_ds():
    return sim.simulate(n_steps=200, seed=8, faults=FAULTS, **NOISE)


@pytest.fixture(scope="module")
def no_truth(tmp_path_factory, faulty_ds):
    """The faulty drive as a student's file: the course keys only."""
    path = tmp_path_factory.mktemp("data") / "real.npz"
    np.savez(path, **course_arrays(faulty_ds))
    return path


@pytest.fixture(scope="module")
def diagnosis_file(tmp_path_factory, no_truth):
    code, out, err = call(["diagnose", no_truth, "--json"])
    assert code == 0, err
    path = tmp_path_factory.mktemp("diag") / "d.json"
    path.write_text(out)
    return path


def test_diagnose_prints_one_line_per_quantity(no_truth):
    code, out, err = call(["diagnose", no_truth])
    assert code == 0, err
    lines = out.splitlines()
    for name in (*Diagnosis.FAULTS, *Diagnosis.NOISE):
        row = [ln for ln in lines if ln.startswith(name + " ")]
        assert len(row) == 1, (name, out)
        assert " ± " in row[0] or "n/a" in row[0]
    verdicts = {ln.split()[0]: ln for ln in lines}
    for name in ("gyro_bias", "disparity_offset", "repeated_frames"):
        assert verdicts[name].endswith(" significant") and "not significant" not in \
            verdicts[name], verdicts[name]
    assert "not significant" in verdicts["velocity_scale"]
    assert "vislam run would apply:" in out


def test_diagnose_json_round_trips(diagnosis_file):
    d = Diagnosis.from_json(diagnosis_file.read_text())
    assert set(d.significant()) == {"gyro_bias", "disparity_offset", "repeated_frames"}
    assert d.repeated_steps == [40, 41, 90, 150]


def test_run_without_ground_truth_uses_the_measured_model(no_truth, tmp_path):
    out = tmp_path / "out"
    code, text, err = call(["run", no_truth, "--out", out, "--no-progress"])
    assert code == 0, err
    assert "the file's measured model" in text
    applied = [ln for ln in text.splitlines() if ln.startswith("  applied: ")]
    assert len(applied) == 3, text  # bias, repeated frames, disparity offset
    summary = json.loads((out / "summary.json").read_text())
    model = summary["model"]
    assert model["kind"] == "measured" and len(model["applied"]) == 3
    assert model["diagnosis_s"] > 0  # its wall time, recorded
    # the default filter is the invariant EKF, which has no bias state: the bias mean is
    # taken off ω in the data all the same
    assert model["config"]["gyro_bias"] is False and "no bias state" in text
    assert model["corrections"]["repeated"] == "drop"  # stale images: dropped
    assert Diagnosis.FAULTS[0] in model["diagnosis"]


def test_run_with_a_saved_diagnosis_applies_the_same(no_truth, diagnosis_file, tmp_path):
    code, text, err = call(["run", no_truth, "--out", tmp_path / "a", "--no-progress",
                            "--model", diagnosis_file, "--filter", "standard"])
    assert code == 0, err
    model = json.loads((tmp_path / "a" / "summary.json").read_text())["model"]
    assert model["kind"] == "diagnosis-file" and len(model["applied"]) == 3
    assert model["diagnosis_s"] is None  # read, not measured
    assert model["config"]["gyro_bias"] is True  # the standard EKF takes the bias prior
    assert model["config"]["bias_prior_std"] < 0.005


def test_a_noise_flag_wins_over_the_measured_noise(no_truth, diagnosis_file, tmp_path):
    code, text, err = call(["run", no_truth, "--out", tmp_path / "s", "--no-progress",
                            "--model", diagnosis_file, "--sigma-px", "1.7"])
    assert code == 0, err
    model = json.loads((tmp_path / "s" / "summary.json").read_text())["model"]
    assert model["config"]["sigma_px"] == 1.7 and "σ_px 1.7 px" in text
    assert model["config"]["sigma_v"] == pytest.approx(
        Diagnosis.from_json(diagnosis_file.read_text()).sigma_v.value[0], rel=0.5)


def test_run_report_model_applies_nothing(no_truth, tmp_path):
    code, text, err = call(["run", no_truth, "--out", tmp_path / "r", "--no-progress",
                            "--model", "report"])
    assert code == 0, err
    assert "measured model" not in text
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["model"]["kind"] == \
        "report"


def test_run_with_ground_truth_keeps_the_reports_model(small_file, tmp_path):
    code, text, err = call(["run", small_file, "--out", tmp_path / "g", "--no-progress"])
    assert code == 0, err
    assert "measured model" not in text
    summary = json.loads((tmp_path / "g" / "summary.json").read_text())
    assert summary["model"]["kind"] == "report"


@pytest.mark.parametrize("content, found", [
    (None, "no such file"),
    ("not json", "expected a diagnosis"),
    ('{"name": "x"}', "needs the keys"),
    ("[1, 2]", "JSON object"),
])
def test_bad_model_is_one_line_exit_2(no_truth, tmp_path, content, found):
    path = tmp_path / "bad.json"
    if content is not None:
        path.write_text(content)
    code, _, err = call(["run", no_truth, "--out", tmp_path / "o", "--no-progress",
                         "--model", path])
    assert code == 2
    assert found in one_line(err) and "--model" in err


def test_a_diagnosis_of_another_file_is_refused(small_file, diagnosis_file, tmp_path):
    code, _, err = call(["run", small_file, "--out", tmp_path / "o", "--no-progress",
                         "--model", diagnosis_file])
    assert code == 2 and "diagnose this file" in one_line(err)


def test_help_says_what_the_default_model_is(capsys):
    code, out, _ = call(["run", "--help"])
    assert code == 0
    flat = " ".join(out.split())
    assert "--model" in flat and "without ground truth" in flat and "report" in flat
