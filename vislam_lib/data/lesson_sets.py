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
Their sha256 is recorded in :data:`LESSONS` so a test can check that regenerating them gives
the same bytes (on the same numpy and zlib; another platform may round a last bit
differently, see ``data/README.md``).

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
           "sha256"]


@dataclass(frozen=True)
class Lesson:
    """How a lesson dataset is made: ``simulate(scenario, n_steps, seed)`` with the defaults."""

    name: str
    scenario: str
    seed: int
    n_steps: int
    sha256: str
    about: str

    @property
    def command(self) -> str:
        return (f"vislam simulate --scenario {self.scenario} --seed {self.seed} "
                f"--steps {self.n_steps} --out data/{self.name}.npz")


LESSONS = {
    "short": Lesson("short", "urban", 1, 1000,
                    "0585f17add62076603d5e2e1ffc5d4ef8f08d11f08cb553882c5c4a470757903",
                    "about 1000 steps and several thousand landmarks, like the course's 03"),
    "long": Lesson("long", "urban", 10, 3000,
                   "748e2cc13b2904597c52649df13c4defbba97cbc22decb5f3da17450921a3ebd",
                   "about 3000 steps and more than 10000 landmarks, like the course's 10"),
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
        note = "" if digest == lesson.sha256 else (
            f" (its sha256 {digest[:12]}... differs from the recorded {lesson.sha256[:12]}...: "
            "another numpy/zlib version; the data are equivalent up to rounding)")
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
