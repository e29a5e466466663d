"""``vislam run`` and ``vislam simulate`` write whole files, as one set, and never lose an
earlier result (issue "Nothing lost, nothing half-written": measured cases 1, 2 and 3's OS
errors)."""

import errno
import json
import os

import numpy as np
import pytest
from cli_helpers import call, one_line, snapshot

from vislam_lib.cli import outputs, run_job
from vislam_lib.cli.outputs import MANIFEST, RunOutputs, nulls_for_undefined, strict_json
from vislam_lib.data import npz_writer

GROUND_TRUTH = ["ground_truth.tum", "ground_truth.kitti"]  # the small file has ground truth
RESULTS = {"trajectory.tum", "trajectory.kitti", *GROUND_TRUTH, "map.npz", "slam.png",
           "summary.json"}


def no_temporaries(folder) -> bool:
    return not [p for p in os.listdir(folder) if p.startswith(".") or ".tmp" in p
                or p.endswith(".part")]


def strict_load(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


# ---------------------------------------------------------------- a run's set of files
def test_a_run_writes_its_files_and_the_manifest_last(earlier, small_file):
    assert set(os.listdir(earlier)) == RESULTS | {MANIFEST} and no_temporaries(earlier)
    manifest = strict_load((earlier / MANIFEST).read_text())
    assert manifest["written_by"] == "vislam run"
    assert manifest["files"] == ["trajectory.tum", "trajectory.kitti", *GROUND_TRUTH, "map.npz",
                                 "slam.png", "summary.json"]
    assert manifest["command"][:3] == ["vislam", "run", str(small_file)]
    mtimes = {name: os.stat(earlier / name).st_mtime_ns for name in os.listdir(earlier)}
    assert mtimes[MANIFEST] >= max(mtimes.values())
    summary = strict_load((earlier / "summary.json").read_text())
    # a good run's summary.json is what json.dumps always wrote (no figure is undefined)
    assert (earlier / "summary.json").read_text() == json.dumps(summary, indent=2) + "\n"
    assert not any(k.endswith("_reason") for k in summary)
    assert oct(os.stat(earlier / "summary.json").st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_dead_reckoning_after_slam_leaves_no_stale_map_and_keeps_other_files(earlier,
                                                                               small_file):
    (earlier / "notes.txt").write_text("mine")
    code, out, err = call(["run", small_file, "--out", earlier, "--mode", "dead-reckoning"])
    assert code == 0, err
    assert set(os.listdir(earlier)) == {"trajectory.tum", "trajectory.kitti", *GROUND_TRUTH,
                                        "trajectory.png", "summary.json", MANIFEST, "notes.txt"}
    assert (earlier / "notes.txt").read_text() == "mine"
    assert strict_load((earlier / MANIFEST).read_text())["files"] == [
        "trajectory.tum", "trajectory.kitti", *GROUND_TRUTH, "trajectory.png", "summary.json"]


def test_only_run_files_named_by_the_manifest_are_ever_removed(earlier, small_file):
    """A hand-edited manifest cannot make a run delete anything but its own kinds of file."""
    (earlier / "notes.txt").write_text("mine")
    (earlier.parent / "outside.txt").write_text("mine too")
    (earlier / MANIFEST).write_text(json.dumps({"files": ["notes.txt", "../outside.txt",
                                                          "map.npz", "slam.png"]}))
    code, _, err = call(["run", small_file, "--out", earlier, "--mode", "dead-reckoning"])
    assert code == 0, err
    assert (earlier / "notes.txt").is_file() and (earlier.parent / "outside.txt").is_file()
    assert not (earlier / "map.npz").exists() and not (earlier / "slam.png").exists()
    (earlier / MANIFEST).write_text("{not json")  # a damaged manifest lists nothing
    code, _, err = call(["run", small_file, "--out", earlier, "--mode", "slam", "--no-progress"])
    assert code == 0, err
    assert {"notes.txt", "trajectory.png", "slam.png", "map.npz"} <= set(os.listdir(earlier))


# ---------------------------------------------------------------- interrupts and OS errors
@pytest.mark.parametrize("broken", ["write_kitti", "savez", "figure"])
def test_interrupt_while_writing_keeps_the_earlier_results(earlier, small_file, monkeypatch,
                                                           broken):
    before = snapshot(earlier)

    def interrupt(path, *args, **kwargs):
        with open(path, "wb") as f:  # half a file, then Ctrl-C
            f.write(b"half")
        raise KeyboardInterrupt

    if broken == "write_kitti":
        monkeypatch.setattr(run_job, "write_kitti", interrupt)
    elif broken == "savez":
        monkeypatch.setattr(run_job.np, "savez", interrupt)
    else:
        import vislam_lib.lessons.figures as figures

        monkeypatch.setattr(figures, "save_run_figure", interrupt)
    code, out, err = call(["run", small_file, "--out", earlier, "--no-progress",
                           "--extrinsic", "raw"])
    assert code == 130 and out == ""
    assert "interrupted" in one_line(err)
    assert snapshot(earlier) == before and no_temporaries(earlier)


def test_interrupt_during_the_renames_is_held_back(earlier, small_file, monkeypatch):
    """SIGINT during the renames: the new set is put in place whole, then exit 130."""
    import signal

    real = outputs.publish
    calls = []

    def publish(tmp, path, **kw):
        calls.append(path)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # handled by the held-back handler
        real(tmp, path, **kw)

    monkeypatch.setattr(outputs, "publish", publish)
    code, _, err = call(["run", small_file, "--out", earlier, "--mode", "dead-reckoning",
                         "--extrinsic", "raw"])
    assert code == 130 and "interrupted" in one_line(err)
    assert set(os.listdir(earlier)) == {"trajectory.tum", "trajectory.kitti", *GROUND_TRUTH,
                                        "trajectory.png", "summary.json", MANIFEST}


def test_disk_full_while_writing_is_exit_4_and_keeps_the_earlier_results(earlier, small_file,
                                                                         monkeypatch):
    before = snapshot(earlier)

    def full(path, *a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(run_job, "write_tum", full)
    code, _, err = call(["run", small_file, "--out", earlier, "--no-progress",
                         "--extrinsic", "raw"])
    line = one_line(err)
    assert code == 4 and "output error" in line and "trajectory.tum" in line
    assert "No space left" in line
    assert snapshot(earlier) == before and no_temporaries(earlier)


@pytest.fixture
def no_computation(monkeypatch):
    """Fail the test if a run's computation starts."""
    def started(*a, **kw):
        raise AssertionError("the computation started")

    monkeypatch.setattr(run_job, "run_slam", started)
    monkeypatch.setattr(run_job, "run_msckf", started)
    monkeypatch.setattr(run_job, "dead_reckoning", started)


def test_out_naming_a_file_is_found_before_the_computation(tmp_path, small_file,
                                                           no_computation):
    target = tmp_path / "a_file"
    target.write_text("x")
    code, _, err = call(["run", small_file, "--out", target, "--extrinsic", "raw"])
    assert code == 4 and f"--out {target}: exists and is not a folder" in one_line(err)
    assert target.read_text() == "x"
    code, _, err = call(["run", small_file, "--out", target / "sub", "--extrinsic", "raw"])
    assert code == 4 and "is not a folder" in one_line(err)


def test_summary_json_being_a_folder_is_found_before_the_computation(earlier, small_file,
                                                                      no_computation):
    (earlier / "summary.json").unlink()
    (earlier / "summary.json").mkdir()
    before = snapshot(earlier)
    code, _, err = call(["run", small_file, "--out", earlier, "--extrinsic", "raw"])
    assert code == 4 and "summary.json there is a folder" in one_line(err)
    assert snapshot(earlier) == before and no_temporaries(earlier)


def test_unwritable_out_is_found_before_the_computation(earlier, small_file, no_computation,
                                                        monkeypatch):
    before = snapshot(earlier)
    if os.geteuid() != 0:  # root writes anywhere: there the refusal is simulated only
        earlier.chmod(0o555)
        try:
            code, _, err = call(["run", small_file, "--out", earlier, "--extrinsic", "raw"])
        finally:
            earlier.chmod(0o755)
        assert code == 4 and "cannot write into this folder" in one_line(err)

    def refuse(*a, **kw):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(outputs, "new_temp", refuse)
    code, _, err = call(["run", small_file, "--out", earlier, "--extrinsic", "raw"])
    line = one_line(err)
    assert code == 4 and "cannot write into this folder (Permission denied)" in line
    assert snapshot(earlier) == before


def test_a_failed_run_leaves_no_new_folder(tmp_path, small_file, monkeypatch):
    def interrupt(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_job, "run_slam", interrupt)
    monkeypatch.setattr(run_job, "run_msckf", interrupt)
    out = tmp_path / "new" / "deeper"
    code, _, err = call(["run", small_file, "--out", out, "--no-progress", "--extrinsic", "raw"])
    assert code == 130 and "interrupted" in one_line(err)
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------- vislam simulate
def test_interrupted_simulate_leaves_the_earlier_file_and_no_part(tmp_path, monkeypatch):
    target = tmp_path / "x.npz"
    code, _, err = call(["simulate", "--steps", "20", "--out", target])
    assert code == 0, err
    before = target.read_bytes()
    calls = []
    real = npz_writer._write_array

    def interrupt(zf, key, a):
        calls.append(key)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(zf, key, a)

    monkeypatch.setattr(npz_writer, "_write_array", interrupt)
    code, out, err = call(["simulate", "--steps", "20", "--seed", "4", "--out", target])
    assert code == 130 and out == "" and "interrupted" in one_line(err)
    assert target.read_bytes() == before and os.listdir(tmp_path) == ["x.npz"]


def test_simulate_checks_its_out_before_simulating(tmp_path, monkeypatch):
    from vislam_lib.data import sim

    def started(*a, **kw):
        raise AssertionError("the simulation started")

    monkeypatch.setattr(sim, "simulate", started)
    code, _, err = call(["simulate", "--out", tmp_path / "absent" / "x.npz"])
    assert code == 4 and "does not exist" in one_line(err)
    (tmp_path / "d.npz").mkdir()
    code, _, err = call(["simulate", "--out", tmp_path / "d.npz"])
    assert code == 4 and "is a folder" in one_line(err)


# ---------------------------------------------------------------- the pieces
def test_run_outputs_abort_removes_only_its_temporaries(tmp_path):
    (tmp_path / "keep.txt").write_text("k")
    outs = RunOutputs(tmp_path / "o")
    outs.prepare(["a.txt"])
    outs.stage("a.txt", lambda p: p.write_text("new"))
    assert any(".tmp" in p for p in os.listdir(tmp_path / "o"))
    outs.abort()
    assert sorted(os.listdir(tmp_path)) == ["keep.txt"]


def test_strict_json_nulls_undefined_figures_with_a_reason():
    d = {"mean_nis": float("nan"), "ok": 1.5, "rate": float("inf"),
         "nested": {"x": float("-inf"), "y": 2}, "lst": [1.0, float("nan")], "k": None}
    out = nulls_for_undefined(d, {"mean_nis": "no observation was accepted",
                                  "k": "never defined"})
    assert out["mean_nis"] is None and out["mean_nis_reason"] == "no observation was accepted"
    assert out["rate"] is None and "inf" in out["rate_reason"]
    assert out["nested"] == {"x": None, "x_reason": out["nested"]["x_reason"], "y": 2}
    assert out["lst"] == [1.0, None] and "NaN" in out["lst_reason"]
    assert out["k"] is None and out["k_reason"] == "never defined"
    strict_load(strict_json(out))
    with pytest.raises(ValueError):
        strict_json({"x": float("nan")})


def test_undefined_summary_figures_are_null_with_a_reason(tmp_path, small_ds):
    """A joint-EKF run whose gate accepts nothing: mean NIS and reprojection are undefined."""
    from vislam_lib.core.slam import SlamConfig

    summary = run_job.run(small_ds, "slam", tmp_path, config=SlamConfig(gate=1e-30),
                          figure=False, filter="ekf")
    assert summary["mean_nis"] is None
    assert summary["mean_nis_reason"] == "no observation was accepted"
    assert summary["median_reprojection_px"] is None
    on_disk = strict_load((tmp_path / "summary.json").read_text())
    assert on_disk == summary and np.isfinite(on_disk["ate_m"])
