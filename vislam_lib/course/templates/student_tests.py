"""The autograder: every graded test cell of every lesson is one test.

Run `pytest` in this folder (or `pytest -k 02` for one lesson: only that lesson runs).
Each lesson notebook is executed once, top to bottom, errors allowed, each cell within
VISLAM_CELL_TIMEOUT seconds (60), widget cells left out; a test fails when its test cell
raised, and the message names the exercise by its id and section, its points, what to
complete and the first earlier error (for example a library function you have not
implemented yet). The instructor grades these test cells with nbgrader, from the
instructor's own copy, with any hidden tests the lessons hold.
"""

import os
from pathlib import Path

import nbformat
import pytest

from grading import grade_cells, run_notebook  # tests/grading.py

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
TIMEOUT = int(os.environ.get("VISLAM_CELL_TIMEOUT", "60"))
CASES = [(nb, cell) for nb in NOTEBOOKS for cell in grade_cells(nbformat.read(nb, 4))]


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
