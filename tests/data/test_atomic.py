"""Files are written whole or not at all (``data.atomic``): ``save``, the trajectory writers
and the lesson datasets, also when interrupted or written by several processes at once."""

import os

import numpy as np
import pytest

from vislam_lib.data import atomic, npz_writer, save, trajio
from vislam_lib.data.sim import simulate
from vislam_lib.data.trajio import read_tum, write_kitti, write_tum


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_atomic_open_keeps_the_old_file_on_any_exception(tmp_path, error):
    path = tmp_path / "a.txt"
    path.write_text("old")
    with pytest.raises(error), atomic.atomic_open(path, "w") as f:
        f.write("new, but only half")
        raise error
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]
    with atomic.atomic_open(path, "w") as f:
        f.write("new")
    assert path.read_text() == "new" and os.listdir(tmp_path) == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's private 0600
    with pytest.raises(ValueError, match="writing mode"), atomic.atomic_open(path, "r"):
        pass


def test_temporary_names_are_unique_and_beside_the_target(tmp_path):
    names = {atomic.new_temp(tmp_path / "x.npz") for _ in range(20)}
    assert len(names) == 20
    for p in names:
        assert p.parent == tmp_path and p.name.startswith(".x.npz.") and p.suffix == ".npz"
        atomic.discard(p)
    atomic.discard(tmp_path / "gone")  # no error
    assert os.listdir(tmp_path) == []


@pytest.fixture(scope="module")
def tiny():
    return simulate(n_steps=15, seed=2)


def test_save_leaves_no_part_file_and_keeps_the_old_one_when_interrupted(tmp_path, tiny,
                                                                          monkeypatch):
    path = save(tmp_path / "d.npz", tiny)
    before = path.read_bytes()
    assert os.listdir(tmp_path) == ["d.npz"]

    def interrupt(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(npz_writer, "_write_features", interrupt)
    with pytest.raises(KeyboardInterrupt):
        save(path, simulate(n_steps=15, seed=3))
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["d.npz"]


def test_trajectory_writers_are_atomic(tmp_path, tiny, monkeypatch):
    tum, kitti = tmp_path / "t.tum", tmp_path / "t.kitti"
    write_tum(tum, tiny.time_stamps, tiny.gt_poses)
    write_kitti(kitti, tiny.gt_poses)
    before = tum.read_bytes(), kitti.read_bytes()
    real = np.savetxt

    def half(fh, mat, **kw):
        real(fh, mat[:3], **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(trajio.np, "savetxt", half)
    for write in (lambda: write_tum(tum, tiny.time_stamps, tiny.gt_poses),
                  lambda: write_kitti(kitti, tiny.gt_poses)):
        with pytest.raises(KeyboardInterrupt):
            write()
    assert (tum.read_bytes(), kitti.read_bytes()) == before
    assert sorted(os.listdir(tmp_path)) == ["t.kitti", "t.tum"]
    monkeypatch.undo()
    np.testing.assert_array_equal(read_tum(tum).times, tiny.time_stamps)
