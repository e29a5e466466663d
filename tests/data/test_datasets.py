"""The lesson datasets regenerate (the recorded sizes and sums on any platform, bit for bit on
one) and are found where the docs say."""

from dataclasses import replace

import numpy as np
import pytest

from vislam_lib.data import lesson_sets
from vislam_lib.data.lesson_sets import LESSONS, data_dir, lesson_path, load_lesson


def test_short_lesson_regenerates_the_recorded_data(tmp_path, monkeypatch, capsys):
    """Generated on first use: the recorded sizes and sums on any platform, the same bytes
    when made again on this one (another CPU's floating-point library may round a last bit
    differently, so the recorded sha256 holds only on the platform that recorded it)."""
    monkeypatch.setenv("VISLAM_DATA", str(tmp_path))
    path = lesson_path("short")  # generated on first use, with a progress message
    err = capsys.readouterr().err
    assert path == tmp_path / "short.npz" and "generating the lesson dataset 'short'" in err
    assert "wrote" in err and "WARNING" not in err
    assert lesson_sets.matches_fingerprint(path, LESSONS["short"].fingerprint)
    again = lesson_sets.generate_lesson("short", tmp_path / "again.npz", progress=False)
    assert lesson_sets.sha256(again) == lesson_sets.sha256(path)
    ds = load_lesson("short", extrinsic="raw")  # found, not generated again
    assert "generating" not in capsys.readouterr().err
    assert ds.name == "short" and ds.n_steps == 1000 and 3000 < ds.n_landmarks < 10000
    per_step = ds.observations_per_step
    assert 60 <= per_step.mean() <= 110 and per_step.max() <= 140
    assert 8 <= np.median(ds.observations_per_landmark) <= 15


def test_lessons_are_documented_commands():
    short, long = LESSONS["short"], LESSONS["long"]
    assert short.command == "vislam simulate --scenario urban --seed 1 --steps 1000 " \
        "--out data/short.npz"
    assert long.n_steps == 3000 and long.seed != short.seed
    for lesson in LESSONS.values():
        assert len(lesson.sha256) == 64 and int(lesson.sha256, 16) >= 0


def test_data_dir_order(tmp_path, monkeypatch):
    monkeypatch.setenv("VISLAM_DATA", str(tmp_path / "x"))
    assert data_dir() == tmp_path / "x"
    monkeypatch.delenv("VISLAM_DATA")
    assert data_dir().name in ("data", "vislam")
    assert lesson_path("long", generate=False).name == "long.npz"
    with pytest.raises(ValueError, match="unknown lesson dataset"):
        lesson_path("medium")


def test_three_processes_making_the_short_dataset_at_once(tmp_path):
    """First use from 3 processes at once (the lessons' kernels, parallel ``vislam run``):
    each writes its own temporary file and renames it into place, so all succeed and the
    file is the recorded one, with no temporary left (no lock needed)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, VISLAM_DATA=str(tmp_path))
    code = "from vislam_lib.data.lesson_sets import lesson_path; print(lesson_path('short'))"
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    try:
        results = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert [p.returncode for p in procs] == [0, 0, 0], [r[1] for r in results]
    assert {r[0].strip() for r in results} == {str(tmp_path / "short.npz")}
    assert os.listdir(tmp_path) == ["short.npz"]
    assert lesson_sets.matches_fingerprint(tmp_path / "short.npz", LESSONS["short"].fingerprint)


def test_a_fingerprint_tells_rounding_from_other_data(tmp_path):
    """A last bit rounded differently keeps a lesson file's fingerprint; one observation
    more or less, or another seed, does not."""
    from vislam_lib.data import save
    from vislam_lib.data.sim import simulate

    ds = simulate(n_steps=60, seed=3)
    recorded = lesson_sets.fingerprint(save(tmp_path / "a.npz", ds))
    nudged = replace(ds, gt_poses=ds.gt_poses * (1 + 1e-15))
    assert lesson_sets.matches_fingerprint(save(tmp_path / "b.npz", nudged), recorded)
    z = ds.obs_z.copy()
    z[0, 0] += 0.5  # half a pixel in one observation
    assert not lesson_sets.matches_fingerprint(save(tmp_path / "c.npz", replace(ds, obs_z=z)),
                                               recorded)
    other = simulate(n_steps=60, seed=4)
    assert not lesson_sets.matches_fingerprint(save(tmp_path / "d.npz", other), recorded)
