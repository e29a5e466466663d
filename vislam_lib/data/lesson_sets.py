"""The lesson datasets: simulated drives with ground truth, generated on first use.

=========  ==========================================================================  ======
name       command that makes it (bit for bit)                                         like
=========  ==========================================================================  ======
``short``  ``vislam simulate --scenario urban --seed 1 --steps 1000 --out data/short.npz``  03
``long``   ``vislam simulate --scenario urban --seed 10 --steps 3000 --out data/long.npz``  10
=========  ==========================================================================  ======

The files are not committed (``data/*.npz`` is git-ignored): :func:`lesson_path` writes them
into the project's ``data/`` folder the first time they are asked for, or into
``$VISLAM_DATA`` when that is set, or ``~/.cache/vislam`` when ``data/`` is not writable.
Their sha256 is recorded in :data:`LESSONS`: regenerating them on the same platform gives the
same bytes. Another CPU's floating-point library, numpy or zlib may round a last bit
differently (``data/README.md``), so each also has a :func:`fingerprint` (its sizes and the
sums of its arrays) that any platform reproduces to 1e-9.

First use is safe from several processes at once (parallel ``vislam run`` calls, lesson
kernels): each writes its own temporary file beside the target and renames it into place
(:func:`vislam_lib.data.save`, :mod:`.atomic`), so a reader sees no file or the whole one
and no lock is needed; the processes that raced write the same bytes.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .dataset import Dataset
from .npz_reader import load
from .npz_writer import save

__all__ = ["Lesson", "LESSONS", "data_dir", "lesson_path", "load_lesson", "generate_lesson",
           "sha256", "fingerprint", "matches_fingerprint"]


@dataclass(frozen=True)
class Lesson:
    """How a lesson dataset is made: ``simulate(scenario, n_steps, seed)`` with the defaults;
    ``sha256`` the bytes on the platform that recorded it, ``fingerprint`` what every platform
    reproduces (:func:`fingerprint`)."""

    name: str
    scenario: str
    seed: int
    n_steps: int
    sha256: str
    about: str
    fingerprint: tuple = ()

    @property
    def command(self) -> str:
        return (f"vislam simulate --scenario {self.scenario} --seed {self.seed} "
                f"--steps {self.n_steps} --out data/{self.name}.npz")


LESSONS = {
    "short": Lesson("short", "urban", 1, 1000,
                    "5b90bcb3b784657988fe67b430f0d8ba079884fbe39c2a424c965053f7c7e06b",
                    "about 1000 steps and several thousand landmarks, like the course's 03",
                    fingerprint=(
                        ("features", (4, 6414, 1000), 107639792.72132716),
                        ("time_stamps", (1, 1000), 1504896049922.768),
                        ("linear_velocity", (3, 1000), 9774.796479805635),
                        ("angular_velocity", (3, 1000), -38.19082290344257),
                        ("K", (3, 3), 2026.9275239999997),
                        ("b", (), 0.6),
                        ("imu_T_cam", (4, 4), 2.0955200082577057),
                        ("gt_poses", (1000, 4, 4), -69709.14139251385),
                        ("gt_landmarks", (3, 6414), -558354.0350577934),
                        ("gt_outlier", (0, 2), 0.0),
                    )),
    "long": Lesson("long", "urban", 10, 3000,
                   "74ea9bba171f52f56d6c96ba9adec144183fb1d02f321dba476e2d13fd40a9ce",
                   "about 3000 steps and more than 10000 landmarks, like the course's 10",
                   fingerprint=(
                       ("features", (4, 19248, 3000), 139327897.8703057),
                       ("time_stamps", (1, 3000), 4532214449824.522),
                       ("linear_velocity", (3, 3000), 29134.978141314386),
                       ("angular_velocity", (3, 3000), 13.215839686208275),
                       ("K", (3, 3), 2026.9275239999997),
                       ("b", (), 0.6),
                       ("imu_T_cam", (4, 4), 2.0955200082577057),
                       ("gt_poses", (3000, 4, 4), 2891598.789213855),
                       ("gt_landmarks", (3, 19248), 18770034.563846827),
                       ("gt_outlier", (0, 2), 0.0),
                   )),
}


def _writable(d: Path) -> bool:
    return d.is_dir() and os.access(d, os.W_OK)


def data_dir() -> Path:
    """Where lesson datasets live: ``$VISLAM_DATA`` if set, else the project's ``data/``
    (beside the package) if writable, else ``~/.cache/vislam``."""
    env = os.environ.get("VISLAM_DATA")
    if env:
        return Path(env).expanduser()
    project = Path(__file__).resolve().parents[2] / "data"
    if _writable(project):
        return project
    return Path.home() / ".cache" / "vislam"


def _lesson(name: str) -> Lesson:
    if name not in LESSONS:
        raise ValueError(f"unknown lesson dataset {name!r}; expected one of {list(LESSONS)}")
    return LESSONS[name]


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fingerprint(path) -> tuple:
    """What any platform reproduces of a lesson file: ``((key, shape, sum), ...)`` of its
    numeric arrays in file order, each sum in float64 (a last bit rounded differently moves a
    sum by about 1e-12 of itself; one observation more or less, by 1e-6)."""
    import numpy as np

    out = []
    with np.load(path, allow_pickle=False) as z:
        for k in z.files:
            a = z[k]  # each access reads the array from the file again: once
            if a.dtype.kind in "fiub":
                out.append((k, tuple(a.shape), float(np.sum(a, dtype=np.float64))))
    return tuple(out)


def matches_fingerprint(path, recorded, rtol: float = 1e-9) -> bool:
    """Whether the lesson file at ``path`` has the ``recorded`` :func:`fingerprint` (the
    same arrays and shapes, every sum within ``rtol``)."""
    got = fingerprint(path)
    return len(got) == len(recorded) and all(
        k == k0 and tuple(sh) == tuple(sh0) and abs(x - x0) <= rtol * max(abs(x0), 1.0)
        for (k, sh, x), (k0, sh0, x0) in zip(got, recorded, strict=True))


def generate_lesson(name: str, path=None, *, progress: bool = True) -> Path:
    """Simulate lesson dataset ``name`` and write it to ``path`` (default: in
    :func:`data_dir`); prints progress to stderr unless ``progress=False``."""
    from .sim import simulate

    lesson = _lesson(name)
    path = Path(path) if path is not None else data_dir() / f"{name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if progress:
        print(f"vislam: generating the lesson dataset '{name}' ({lesson.scenario}, seed "
              f"{lesson.seed}, {lesson.n_steps} steps) into {path} ...", file=sys.stderr,
              flush=True)
    ds = simulate(scenario=lesson.scenario, n_steps=lesson.n_steps, seed=lesson.seed)
    save(path, ds)
    if progress:
        digest = sha256(path)
        if digest == lesson.sha256:
            note = ""
        elif matches_fingerprint(path, lesson.fingerprint):
            note = (f" (its sha256 {digest[:12]}... differs from the recorded "
                    f"{lesson.sha256[:12]}...: this platform rounds a last bit differently; "
                    "its sizes and sums match the recorded ones)")
        else:
            note = (f" (WARNING: its sha256 {digest[:12]}... and its sums differ from the "
                    "recorded ones: these are not the lessons' data)")
        print(f"vislam: wrote {path} in {time.perf_counter() - t0:.1f} s{note}",
              file=sys.stderr, flush=True)
    return path


def lesson_path(name: str, *, generate: bool = True) -> Path:
    """Path of lesson dataset ``name`` ("short" or "long"), generated on first use."""
    _lesson(name)
    path = data_dir() / f"{name}.npz"
    if not path.is_file() and generate:
        generate_lesson(name, path)
    return path


def load_lesson(name: str, **kwargs) -> Dataset:
    """Load lesson dataset ``name`` (generated on first use); kwargs go to :func:`load`."""
    kwargs.setdefault("name", name)
    return load(lesson_path(name), **kwargs)
