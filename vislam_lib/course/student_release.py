"""The student release: :func:`release` writes the student version of the series.

The student tree holds the lesson notebooks without solutions, hidden tests and outputs;
the library with its exercise functions stubbed (:mod:`vislam_lib.course.markers`); the
data; a README listing the exercises and an autograder under ``tests/``
(:mod:`vislam_lib.course.student_files`). Everything is deterministic: sorted traversal,
fixed JSON formatting, no timestamps (``CONTRIBUTING.md`` §9).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from .leaks import find_leaks
from .markers import stub_module
from .model import _DATA, _LIBRARY, _NOTEBOOKS, LessonNotebook, LibraryExercise, ReleaseError
from .notebooks import notebook_text, student_notebook
from .student_files import _student_pyproject, _student_readme, student_tests
from .tree import SourceTree

__all__ = ["ReleaseSummary", "release"]

_RELEASE_MARK = ".vislam-release"
_MARK_TITLE = "student release of the vislam lesson series (vislam release)"
_MARK_FILES = "# the files this release wrote; vislam release --force removes only these:"


@dataclass
class ReleaseSummary:
    """What :func:`release` wrote: the tree, its lessons and library exercises; ``kept``:
    the files of ``out`` that ``force=True`` left alone (not written by an earlier release)."""

    out: Path
    lessons: list[LessonNotebook]
    library: list[LibraryExercise]
    files: list[str]
    kept: list[str] = field(default_factory=list)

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


def _listed_files(mark: Path) -> list[str] | None:
    """The files an earlier release listed in its marker file; None for a marker of an older
    version, which lists none."""
    lines = mark.read_text(encoding="utf-8", errors="replace").splitlines()
    if _MARK_FILES not in lines:
        return None
    return [ln for ln in lines[lines.index(_MARK_FILES) + 1:] if ln.strip()]


def _inside(out: Path, rel: str) -> Path | None:
    """``out / rel`` for a plain relative path inside ``out``, else None."""
    p = PurePosixPath(rel)
    if p.is_absolute() or ".." in p.parts or not p.parts:
        return None
    return out.joinpath(*p.parts)


def _remove_files(out: Path, rels) -> None:
    """Remove the files ``rels`` of ``out`` and then the folders they leave empty."""
    folders = set()
    for rel in rels:
        p = _inside(out, rel)
        if p is not None and (p.is_file() or p.is_symlink()):
            p.unlink()
            folders.update(q for q in p.parents if q != out and out in q.parents)
    for d in sorted(folders, key=lambda q: len(q.parts), reverse=True):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()


def _all_files(out: Path) -> list[str]:
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*")
                  if p.is_file() or p.is_symlink())


def _prepare_out(out: Path, force: bool, marker: str, new_files=()) -> list[str]:
    """Make ``out`` ready for a release: new, empty, or (``force``) a previous release, of
    which only the files its marker lists are removed. Returns the files kept (sorted);
    refuses (nothing removed) when the new release would overwrite one of them."""
    if out.exists() and not out.is_dir():
        raise ReleaseError(f"--out {out}: exists and is not a folder")
    kept: list[str] = []
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ReleaseError(f"--out {out}: folder is not empty (use --force to replace a "
                               "previous release)")
        if not (out / marker).is_file():
            raise ReleaseError(f"--out {out}: not empty and not a previous release (no "
                               f"{marker} file); refusing to delete it")
        listed = _listed_files(out / marker)
        if listed is None:  # an older marker: only what the new release rewrites is ours
            listed = [marker, *new_files]
        ours = set(listed) | {marker}
        kept = [rel for rel in _all_files(out) if rel not in ours]
        clash = sorted(set(kept) & set(new_files))
        if clash:
            raise ReleaseError(f"--out {out}: {clash[0]} was not written by the earlier release "
                               f"and the new one would overwrite it ({len(clash)} such files); "
                               "move it away first")
        _remove_files(out, sorted(ours))
    out.mkdir(parents=True, exist_ok=True)
    return kept


def release(out, source=None, *, force: bool = False,
            solved: Callable[[str], bool] | None = None) -> ReleaseSummary:
    """Write the student version of the series to folder ``out``.

    ``source``: the project root (default: the repository this package lives in).
    ``force``: replace ``out`` if it holds a previous release: only the files that release
    listed in its marker file are removed, any other file is kept (``ReleaseSummary.kept``;
    refused if the new release would overwrite one). ``solved(exercise_id)``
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
    kept = _prepare_out(out, force, _RELEASE_MARK, files)
    for rel in sorted(files):
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(files[rel])
    if solved is None:
        leaks = [x for x in find_leaks(tree, out) if _leak_in(x, files)]
        if leaks:
            _remove_files(out, sorted(files))  # the release's files only; a user's stay
            if not any(out.iterdir()):
                out.rmdir()
            raise ReleaseError("solution lines would leak into the release (nothing of it "
                               "kept):\n" + "\n".join(f"  - {x}" for x in leaks[:20]))
    return ReleaseSummary(out, lessons, lib, sorted(files), kept)


def _leak_in(leak: str, files) -> bool:
    """Whether a :func:`find_leaks` entry (``"<rel> cell n..."``, ``"<rel>, line n..."``,
    ``"<rel>: ..."``)
    is in one of the release's ``files`` (not in a file --force kept)."""
    return any(leak.startswith((f"{rel} cell ", f"{rel}, line ", f"{rel}: ")) for rel in files)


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
    for rel, text in student_tests(lessons).items():
        files[rel] = text.encode("utf-8")
    listing = sorted([*files, _RELEASE_MARK])
    files[_RELEASE_MARK] = "\n".join([_MARK_TITLE, _MARK_FILES, *listing, ""]).encode("utf-8")
    return files
