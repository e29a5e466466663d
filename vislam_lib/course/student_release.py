"""The student release: :func:`release` writes the student version of the series.

The student tree holds the lesson notebooks without solutions, hidden tests and outputs;
the library with its exercise functions stubbed (:mod:`vislam_lib.course.markers`); the
data; a README listing the exercises and an autograder under ``tests/``
(:mod:`vislam_lib.course.student_files`). Everything is deterministic: sorted traversal,
fixed JSON formatting, no timestamps (``CONTRIBUTING.md`` §9).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .leaks import find_leaks
from .markers import stub_module
from .model import _DATA, _LIBRARY, _NOTEBOOKS, LessonNotebook, LibraryExercise, ReleaseError
from .notebooks import notebook_text, student_notebook
from .student_files import _student_pyproject, _student_readme, student_tests
from .tree import SourceTree

__all__ = ["ReleaseSummary", "release"]

_RELEASE_MARK = ".vislam-release"


@dataclass
class ReleaseSummary:
    """What :func:`release` wrote: the tree, its lessons and library exercises."""

    out: Path
    lessons: list[LessonNotebook]
    library: list[LibraryExercise]
    files: list[str]

    @property
    def points(self) -> float:
        return sum(ls.points for ls in self.lessons)


def _check_out(tree: SourceTree, out: Path) -> None:
    for name in ("", _NOTEBOOKS, _LIBRARY, _DATA, "tests"):
        base = (tree.root / name).resolve()
        if name == "":
            if out == base or base.is_relative_to(out):
                raise ReleaseError(f"--out {out}: would overwrite the source tree {base}")
        elif out == base or out.is_relative_to(base):
            raise ReleaseError(f"--out {out}: must not be inside the source's {name}/ folder")


def _prepare_out(out: Path, force: bool, marker: str) -> None:
    if out.exists() and not out.is_dir():
        raise ReleaseError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ReleaseError(f"--out {out}: folder is not empty (use --force to replace a "
                               "previous release)")
        if not (out / marker).is_file():
            raise ReleaseError(f"--out {out}: not empty and not a previous release (no "
                               f"{marker} file); refusing to delete it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def release(out, source=None, *, force: bool = False,
            solved: Callable[[str], bool] | None = None) -> ReleaseSummary:
    """Write the student version of the series to folder ``out``.

    ``source``: the project root (default: the repository this package lives in).
    ``force``: replace ``out`` if it holds a previous release. ``solved(exercise_id)``
    (notebook grade_id or library exercise id) keeps that exercise's solution: for
    tests that need a student who has done some exercises. Raises :class:`ReleaseError`
    (nothing written) if any notebook's nbgrader metadata or any marker is wrong, and
    after writing if a solution line leaked (it cannot, unless this code is wrong).
    """
    tree = SourceTree.scan(source)
    out = Path(out).resolve()
    _check_out(tree, out)
    nbs, lessons, lib = tree.read()
    files = _manifest(tree, nbs, lessons, lib, solved)
    _prepare_out(out, force, _RELEASE_MARK)
    for rel in sorted(files):
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(files[rel])
    if solved is None:
        leaks = find_leaks(tree, out)
        if leaks:
            shutil.rmtree(out)
            raise ReleaseError("solution lines would leak into the release (nothing kept):\n"
                               + "\n".join(f"  - {x}" for x in leaks[:20]))
    return ReleaseSummary(out, lessons, lib, sorted(files))


def _manifest(tree: SourceTree, nbs: dict, lessons: list[LessonNotebook],
              lib: list[LibraryExercise],
              solved: Callable[[str], bool] | None) -> dict[str, bytes]:
    """Every file of the student tree: relative path (posix) -> content."""
    notebooks = tree.lesson_notebooks()
    files: dict[str, bytes] = {}
    for rel, nb in nbs.items():
        files[rel] = notebook_text(student_notebook(nb, rel, solved)).encode("utf-8")
    for p in tree.library:
        rel = tree.rel(p)
        if p.suffix == ".py":
            text = stub_module(p.read_text(encoding="utf-8"), rel, notebooks, solved)
            files[rel] = text.encode("utf-8")
        else:
            files[rel] = p.read_bytes()
    for p in tree.data + tree.other_notebook_files:
        files[tree.rel(p)] = p.read_bytes()
    for p in sorted(tree.root.glob("LICENSE*")):
        if p.is_file():
            files[p.name] = p.read_bytes()
    files["README.md"] = _student_readme(lessons, lib, notebooks,
                                         (tree.root / _DATA / "README.md").is_file()
                                         ).encode("utf-8")
    files["pyproject.toml"] = _student_pyproject(tree.root).encode("utf-8")
    for rel, text in student_tests().items():
        files[rel] = text.encode("utf-8")
    files[_RELEASE_MARK] = b"student release of the vislam lesson series (vislam release)\n"
    return files
