"""The autograder: every graded test cell of every lesson is one test.

Run `pytest` in this folder (or `pytest -k 02` for one lesson: only that lesson runs).
The lessons graded are those the release listed in tests/lessons.json (by id and name): a
stray copy of a notebook is not graded, and a listed lesson that is missing fails.
Each lesson notebook is executed once, top to bottom, errors allowed, each cell within
VISLAM_CELL_TIMEOUT seconds (300), widget cells left out; a test fails when its test cell
raised, and the message names the exercise by its id and section, its points, what to
complete and the first earlier error (for example a library function you have not
implemented yet). The instructor grades these test cells with nbgrader, from the
instructor's own copy, with any hidden tests the lessons hold.
"""

import json
import os
from pathlib import Path

import nbformat
import pytest

from grading import grade_cells, run_notebook  # tests/grading.py

ROOT = Path(__file__).resolve().parents[1]
LESSONS = json.loads((ROOT / "tests" / "lessons.json").read_text(encoding="utf-8"))["lessons"]
NOTEBOOKS = [ROOT / lesson["notebook"] for lesson in LESSONS]
MISSING = [lesson for lesson in LESSONS if not (ROOT / lesson["notebook"]).is_file()]
TIMEOUT = min(300, int(os.environ.get("VISLAM_CELL_TIMEOUT", "300")))
CASES = [(nb, cell) for nb in NOTEBOOKS if nb.is_file()
         for cell in grade_cells(nbformat.read(nb, 4))]


@pytest.fixture(scope="session")
def runs():
    return {}


@pytest.mark.parametrize(
    "notebook, cell", CASES, ids=[f"{nb.stem}::{cell.grade_id}" for nb, cell in CASES]
)
def test_exercise(notebook, cell, runs):
    if cell.manual:
        pytest.skip(f"`{cell.grade_id}` ({cell.points:g} points) is a written answer: "
                    "your instructor grades it by hand")
    if notebook not in runs:
        runs[notebook] = run_notebook(notebook, root=ROOT, timeout=TIMEOUT)
    failure = runs[notebook].failure(cell)
    if failure:
        pytest.fail(failure, pytrace=False)


if MISSING:  # (no test at all when every lesson is there)
    @pytest.mark.parametrize("lesson", MISSING, ids=[f"{ls['name']}::missing" for ls in MISSING])
    def test_every_lesson_is_there(lesson):
        pytest.fail(f"lesson {lesson['id']} ({lesson['title']}) is missing: expected "
                    f"{lesson['notebook']}; restore it from your copy of the release",
                    pytrace=False)
