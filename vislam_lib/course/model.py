"""What the lesson series contains, as the course tooling sees it: exercises, test cells,
lesson notebooks, and the error every check raises.

The release and grading conventions are described in ``CONTRIBUTING.md`` §9.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "ReleaseError",
    "LibraryExercise",
    "NotebookExercise",
    "GradeTest",
    "LessonNotebook",
]

# folders of the source tree the release reads
_NOTEBOOKS, _LIBRARY, _DATA = "notebooks", "vislam_lib", "data"
# folders never read nor copied
_SKIP_PARTS = {"__pycache__", ".ipynb_checkpoints", ".pytest_cache", ".ruff_cache"}


class ReleaseError(ValueError):
    """The source cannot be released: a marker or nbgrader metadata is wrong. The message
    names the file, the cell or line, what was expected and what was found."""


@dataclass(frozen=True)
class LibraryExercise:
    """A solution region in a library function: ``ident`` "02.1", ``lesson`` 2, ``path``
    (relative, posix), qualified ``function`` name, ``hint``, 1-based BEGIN ``line``."""

    ident: str
    lesson: int
    path: str
    function: str
    hint: str
    line: int
    end_line: int
    indent: str


@dataclass(frozen=True)
class NotebookExercise:
    """A solution cell: its ``grade_id``, notebook (relative path), 0-based cell index,
    cell type and a one-line title taken from the Markdown cell before it."""

    ident: str
    lesson: int | None
    notebook: str
    cell: int
    cell_type: str
    title: str
    graded: bool  # the solution cell is itself a grade cell (manually graded answer)
    source: str = ""


@dataclass(frozen=True)
class GradeTest:
    """A test cell: ``grade_id``, ``points``, notebook, 0-based cell index, and the
    ``grade_id`` of the solution cell before it (``None`` if there is none)."""

    ident: str
    points: float
    notebook: str
    cell: int
    exercise: str | None
    source: str


@dataclass
class LessonNotebook:
    """One lesson notebook: number (from its name), title, exercises and tests."""

    number: int | None
    notebook: str
    title: str
    exercises: list[NotebookExercise] = field(default_factory=list)
    tests: list[GradeTest] = field(default_factory=list)
    library: list[LibraryExercise] = field(default_factory=list)

    @property
    def points(self) -> float:
        return sum(t.points for t in self.tests)


def _lesson_number(name: str) -> int | None:
    m = re.match(r"(\d+)", Path(name).name)
    return int(m.group(1)) if m else None


def _fmt_points(p) -> str:
    return f"{p:g}"


def _md_cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell (``|`` escaped, one line)."""
    return " ".join(text.split()).replace("|", "\\|")
