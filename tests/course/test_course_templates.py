"""The files the course tooling ships as they are: the grading helper (the student tree's
tests/grading.py) and ``vislam_lib/course/templates/`` (the student tests/conftest.py and
tests/test_exercises.py, the course's nbgrader_config.py).

They are valid Python; the ones the student tree runs import nothing of ``vislam_lib``
(the student's library may be half done), and none uses a relative import (they run as
top-level files, outside the package). They are package data, so an installed
``vislam_lib`` can write a release.
"""

from __future__ import annotations

import ast
import fnmatch
from pathlib import Path

import pytest

import vislam_lib.course as course
from vislam_lib.course.nbgrader_layout import _CONFIG_HEADER

ROOT = Path(__file__).resolve().parents[2]
COURSE = Path(course.__file__).resolve().parent
TEMPLATES = sorted((COURSE / "templates").glob("*.py"))
GRADING = COURSE / "grading.py"
SHIPPED = [GRADING, *TEMPLATES]
# run in the student tree (tests/): nothing of vislam_lib, anywhere in the file
STUDENT = [GRADING, COURSE / "templates" / "student_conftest.py",
           COURSE / "templates" / "student_tests.py"]


def ids(paths):
    return [p.relative_to(COURSE).as_posix() for p in paths]


def imports(node):
    """(module name, relative level, line) of every import under ``node``."""
    out = []
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            out += [(a.name, 0, n.lineno) for a in n.names]
        elif isinstance(n, ast.ImportFrom):
            out.append((n.module or "", n.level, n.lineno))
    return out


def is_vislam(name):
    return name == "vislam_lib" or name.startswith("vislam_lib.")


def test_the_templates_are_there():
    assert {p.name for p in TEMPLATES} == {"nbgrader_config.py", "student_conftest.py",
                                           "student_tests.py"}


@pytest.mark.parametrize("path", SHIPPED, ids=ids(SHIPPED))
def test_each_shipped_file_compiles(path):
    compile(path.read_text(encoding="utf-8"), str(path), "exec")


@pytest.mark.parametrize("path", SHIPPED, ids=ids(SHIPPED))
def test_no_shipped_file_imports_vislam_lib_at_module_level_or_relatively(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    relative = [(m, line) for m, level, line in imports(tree) if level]
    assert relative == [], f"{path.name}: relative imports {relative}"
    top = [stmt for stmt in tree.body if not isinstance(stmt, (ast.FunctionDef,
                                                               ast.AsyncFunctionDef))]
    found = [(m, line) for stmt in top for m, _, line in imports(stmt) if is_vislam(m)]
    assert found == [], f"{path.name}: imports vislam_lib at module level: {found}"


@pytest.mark.parametrize("path", STUDENT, ids=ids(STUDENT))
def test_the_student_files_import_nothing_of_vislam_lib(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = [(m, line) for m, _, line in imports(tree) if is_vislam(m)]
    assert found == [], f"{path.name}: imports vislam_lib: {found}"
    mentions = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call)
                and isinstance(n.func, ast.Name) and n.func.id == "__import__"]
    assert mentions == [], f"{path.name}: __import__ at lines {mentions}"


def test_the_nbgrader_config_imports_vislam_lib_only_in_its_hook():
    """The instructor's config stubs release/*/vislam_lib with the instructor library, in
    the post-convert hook, and bounds the message waits of autograde in Execute's
    notebook-start hook: the only vislam_lib imports are there, from the package."""
    path = COURSE / "templates" / "nbgrader_config.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    hooks = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [h.name for h in hooks] == ["_vislam_stub_release_library",
                                       "_vislam_bound_message_waits"]
    assert {m for m, _, _ in imports(hooks[0]) if is_vislam(m)} == {"vislam_lib.course"}
    assert {m for m, _, _ in imports(hooks[1]) if is_vislam(m)} == {"vislam_lib.course.grading"}
    assert callable(course.stub_library_dir)
    text = path.read_text(encoding="utf-8")
    assert "c.Execute.timeout = 300 " in text and \
        "c.Execute.on_notebook_start = _vislam_bound_message_waits" in text
    assert path.read_text(encoding="utf-8").startswith(_CONFIG_HEADER)


def test_the_templates_are_package_data():
    """pyproject.toml ships templates/*.py with the vislam_lib.course package."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = project["tool"]["setuptools"]["package-data"]["vislam_lib.course"]
    for path in TEMPLATES:
        rel = path.relative_to(COURSE).as_posix()
        assert any(fnmatch.fnmatch(rel, pat) for pat in patterns), rel
