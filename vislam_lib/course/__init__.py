"""Course tooling: the student release, the nbgrader layout, the autograder, re-execution.

Modules (the conventions they implement are in ``CONTRIBUTING.md`` §9):

- :mod:`~vislam_lib.course.model`: exercises, test cells, lesson notebooks, ReleaseError.
- :mod:`~vislam_lib.course.markers`: solution / hidden-test regions, library exercise
  markers, stubbing a module or a library folder.
- :mod:`~vislam_lib.course.notebooks`: reading notebooks, nbgrader metadata checks, the
  student version of a notebook.
- :mod:`~vislam_lib.course.tree`: SourceTree, which files are lessons, library and data.
- :mod:`~vislam_lib.course.leaks`: the solution lines a release must not contain.
- :mod:`~vislam_lib.course.student_files`: the student README, pyproject.toml, ``tests/``.
- :mod:`~vislam_lib.course.student_release`: :func:`release` writes the student tree.
- :mod:`~vislam_lib.course.nbgrader_layout`: :func:`nbgrader_source` writes the nbgrader
  course folder (``source/<lesson>/``, ``nbgrader_config.py``).
- :mod:`~vislam_lib.course.grading`: the autograder helper, shipped verbatim as the
  student tree's ``tests/grading.py``.
- :mod:`~vislam_lib.course.own_work`: ``implement_yourself``, the library functions an
  exercise re-implements switched off for the student's answer during its test.
- :mod:`~vislam_lib.course.execute`: re-execute lessons with nbclient (``vislam execute``).
- ``templates/``: files shipped as they are: the student ``tests/conftest.py`` and
  ``tests/test_exercises.py``, and the course's ``nbgrader_config.py``.

The names below are re-exported here: ``from vislam_lib.course import release``.
"""

from .execute import execute_notebook
from .grading import grade_cells, run_notebook, solution_cells
from .leaks import find_leaks, secret_lines
from .markers import (
    CODE_STUB,
    TEXT_STUB,
    exercise_message,
    library_exercises,
    stub_library_dir,
    stub_module,
)
from .model import GradeTest, LessonNotebook, LibraryExercise, NotebookExercise, ReleaseError
from .nbgrader_layout import nbgrader_source
from .notebooks import (
    check_nbgrader_metadata,
    lesson_of,
    metadata_problems,
    notebook_text,
    read_notebook,
    student_notebook,
)
from .student_release import ReleaseSummary, release
from .tree import SourceTree

__all__ = [
    "CODE_STUB",
    "TEXT_STUB",
    "GradeTest",
    "LessonNotebook",
    "LibraryExercise",
    "NotebookExercise",
    "ReleaseError",
    "ReleaseSummary",
    "SourceTree",
    "check_nbgrader_metadata",
    "execute_notebook",
    "exercise_message",
    "find_leaks",
    "grade_cells",
    "lesson_of",
    "library_exercises",
    "metadata_problems",
    "nbgrader_source",
    "notebook_text",
    "read_notebook",
    "release",
    "run_notebook",
    "secret_lines",
    "solution_cells",
    "student_notebook",
    "stub_library_dir",
    "stub_module",
]
