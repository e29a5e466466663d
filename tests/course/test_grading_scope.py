"""The student grader grades the release's lessons only (tests/lessons.json, by id and name):
a stray copy of a notebook is not graded, a missing lesson fails naming it, and
`pytest -k <lesson>` executes only that lesson."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from vislam_lib.course import release

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "release" / "tree"


@pytest.fixture
def student(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(FIXTURE, src)
    out = tmp_path / "student"
    release(out, src)
    return out


def student_pytest(root, *args):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    env.pop("PYTEST_ADDOPTS", None)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:randomly", *args],
                          cwd=root, capture_output=True, text=True, env=env, timeout=600)


def test_the_release_lists_its_lessons_by_id_and_name(student):
    lessons = json.loads((student / "tests" / "lessons.json").read_text())["lessons"]
    assert [(ls["id"], ls["name"], ls["notebook"]) for ls in lessons] == [
        ("01", "01_basics", "notebooks/01_basics.ipynb"),
        ("02", "02_uses", "notebooks/02_uses.ipynb")]
    assert all(ls["title"] for ls in lessons)


def test_a_stray_copy_is_not_graded_and_a_missing_lesson_fails(student):
    shutil.copy(student / "notebooks" / "01_basics.ipynb",
                student / "notebooks" / "01_basics-Copy1.ipynb")
    res = student_pytest(student, "--collect-only")
    assert "01_basics::test_square" in res.stdout and "Copy1" not in res.stdout, res.stdout
    (student / "notebooks" / "02_uses.ipynb").unlink()
    res = student_pytest(student, "-k", "02_uses")
    assert res.returncode == 1
    assert "lesson 02 (" in res.stdout and "is missing: expected notebooks/02_uses.ipynb" \
        in res.stdout, res.stdout


def test_pytest_k_runs_only_the_lesson_asked_for(student):
    path = student / "notebooks" / "02_uses.ipynb"
    nb = nbformat.read(path, 4)
    nb.cells.insert(0, nbformat.v4.new_code_cell("open('lesson-02-ran', 'w').close()"))
    nbformat.write(nb, path)
    res = student_pytest(student, "-k", "01_basics")
    assert "2 failed" in res.stdout and "02_uses" not in res.stdout.split("short test")[-1]
    assert not (student / "notebooks" / "lesson-02-ran").exists()
    student_pytest(student, "-k", "02_uses")
    assert (student / "notebooks" / "lesson-02-ran").exists()  # the probe works
