"""The instructor's source tree: which files are lessons, library and data.

A source tree has ``notebooks/`` (the lessons) and ``vislam_lib/`` (the library), and
usually ``data/``; caches and hidden files are never part of it (``CONTRIBUTING.md`` §0).
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

from .markers import library_exercises
from .model import _DATA, _LIBRARY, _NOTEBOOKS, _SKIP_PARTS, ReleaseError, _lesson_number
from .notebooks import lesson_of, metadata_problems, read_notebook

__all__ = ["SourceTree"]


def _default_root() -> Path:
    """The repository this package lives in (``<root>/vislam_lib/course/tree.py``)."""
    return Path(__file__).resolve().parents[2]


def _walk(base: Path) -> list[Path]:
    """Files under ``base``, sorted, without caches and hidden files."""
    if not base.is_dir():
        return []
    out = []
    for p in sorted(base.rglob("*")):
        rel = p.relative_to(base).parts
        if p.is_file() and not (_SKIP_PARTS & set(rel)) and not any(
                part.startswith(".") for part in rel) and p.suffix != ".pyc":
            out.append(p)
    return out


def _data_files(root: Path) -> list[Path]:
    """data/ files that belong to the series: those git does not ignore (tracked or not
    yet added) when the tree is a git work tree, else all but generated ``*.npz``."""
    base = root / _DATA
    if not base.is_dir():
        return []
    try:
        res = subprocess.run(
            ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others",
             "--exclude-standard", "--", _DATA],
            capture_output=True, text=True, check=True, timeout=60)
        inside = subprocess.run(["git", "-C", str(root), "rev-parse", "--show-prefix"],
                                capture_output=True, text=True, check=True, timeout=60)
        use_git = inside.stdout.strip() == ""  # root is the top of its work tree
    except (OSError, subprocess.SubprocessError):
        use_git = False
    if use_git:
        files = [root / f for f in res.stdout.split("\0") if f]
        return sorted(p for p in files if p.is_file() and not (_SKIP_PARTS & set(p.parts)))
    return [p for p in _walk(base) if p.suffix != ".npz"]


@dataclass
class SourceTree:
    """The instructor's project: lesson notebooks, library, data."""

    root: Path
    notebooks: list[Path]
    library: list[Path]
    data: list[Path]
    other_notebook_files: list[Path]

    @classmethod
    def scan(cls, root=None) -> SourceTree:
        """Scan ``root`` (default: the repository this package lives in)."""
        root = Path(root).resolve() if root is not None else _default_root()
        if not (root / _NOTEBOOKS).is_dir() or not (root / _LIBRARY).is_dir():
            raise ReleaseError(f"{root}: not a vislam source tree (expected folders "
                               f"{_NOTEBOOKS}/ and {_LIBRARY}/; pass --source ROOT)")
        nb_files = _walk(root / _NOTEBOOKS)
        return cls(
            root,
            [p for p in nb_files if p.suffix == ".ipynb"],
            _walk(root / _LIBRARY),
            _data_files(root),
            [p for p in nb_files if p.suffix != ".ipynb"],
        )

    def rel(self, p: Path) -> str:
        return p.relative_to(self.root).as_posix()

    def lesson_notebooks(self) -> dict[int, str]:
        """Lesson number -> notebook file name (the first one, if several share it)."""
        out: dict[int, str] = {}
        for p in self.notebooks:
            n = _lesson_number(p.name)
            if n is not None and n not in out:
                out[n] = p.name
        return out

    def read(self):
        """(notebooks by relpath, lessons, library exercises): checks every marker and
        every notebook's nbgrader metadata, raising one :class:`ReleaseError` listing
        every notebook that fails."""
        nbs, lessons, errors = {}, [], []
        for p in self.notebooks:
            rel = self.rel(p)
            nb = read_notebook(p)
            problems = metadata_problems(nb)
            if problems:
                errors.append(f"{rel}:\n" + "\n".join(f"  - {x}" for x in problems))
                continue
            nbs[rel] = nb
            lessons.append(lesson_of(nb, rel))
        if errors:
            raise ReleaseError("nbgrader metadata is missing or wrong; fix these cells "
                               "(see CONTRIBUTING.md §9 / the instructor README):\n"
                               + "\n".join(errors))
        lib = []
        for p in self.library:
            if p.suffix == ".py":
                lib.extend(library_exercises(p.read_text(encoding="utf-8"), self.rel(p)))
        by_number = {ls.number: ls for ls in lessons if ls.number is not None}
        for ex in lib:
            if ex.lesson in by_number:
                by_number[ex.lesson].library.append(ex)
        return nbs, lessons, lib
