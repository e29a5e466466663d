"""The files of the student tree that the release writes rather than copies: the README
(the exercises by lesson, with their points), pyproject.toml, and the autograder under
``tests/`` (real files in ``templates/`` and :mod:`vislam_lib.course.grading`, shipped
verbatim; see ``CONTRIBUTING.md`` §9).
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

from .markers import HIDDEN_TESTS
from .model import (
    LessonNotebook,
    LibraryExercise,
    NotebookExercise,
    ReleaseError,
    _fmt_points,
    _md_cell,
)

__all__ = ["template_text", "student_tests"]

_PACKAGE = __package__  # vislam_lib.course


def template_text(name: str) -> str:
    """The text of ``templates/<name>`` of this package (not of the tree being released)."""
    return (resources.files(_PACKAGE) / "templates" / name).read_text(encoding="utf-8")


def _runner_text() -> str:
    """The autograder runner shipped as the student tree's tests/grading.py: the source
    of :mod:`vislam_lib.course.grading` of this package (not of the tree being released)."""
    return (resources.files(_PACKAGE) / "grading.py").read_text(encoding="utf-8")


LESSON_LIST = "tests/lessons.json"  # the lessons the student tests grade, written by a release


def student_tests(lessons: list[LessonNotebook] | None = None) -> dict[str, str]:
    """The student tree's ``tests/`` folder: relative path -> text; with ``lessons``, also
    :data:`LESSON_LIST`, the lessons of the release by id, name, notebook and title (the
    grader grades these and nothing else: a stray copy of a notebook is no lesson)."""
    files = {
        "tests/conftest.py": template_text("student_conftest.py"),
        "tests/test_exercises.py": template_text("student_tests.py"),
        "tests/grading.py": _runner_text(),
    }
    if lessons is not None:
        files[LESSON_LIST] = lesson_list(lessons)
    return files


def lesson_list(lessons: list[LessonNotebook]) -> str:
    """The JSON of :data:`LESSON_LIST`: ``{"lessons": [{"id", "name", "notebook", "title"}]}``,
    in lesson order; ``id`` is the two-digit lesson number (the notebook's name if none)."""
    rows = [{"id": f"{ls.number:02d}" if ls.number is not None else Path(ls.notebook).stem,
             "name": Path(ls.notebook).stem, "notebook": ls.notebook, "title": ls.title}
            for ls in lessons]
    return json.dumps({"lessons": rows}, indent=1, ensure_ascii=False) + "\n"


_DEFAULT_DEPS = ["numpy", "scipy", "matplotlib", "ipywidgets", "jupyterlab", "ipykernel",
                 "nbformat", "nbclient", "tqdm"]


def _source_project(root: Path) -> dict:
    path = root / "pyproject.toml"
    if not path.is_file():
        return {}
    try:
        import tomllib
    except ImportError:  # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            return {}
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")).get("project", {})
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ReleaseError(f"{path}: cannot read it ({err})") from err


def _student_pyproject(root: Path) -> str:
    project = _source_project(root)
    deps = list(project.get("dependencies") or _DEFAULT_DEPS)
    names = {re.split(r"[<>=!~;\[ ]", d, maxsplit=1)[0].lower() for d in deps}
    for extra in ("nbformat", "nbclient", "ipykernel", "pytest>=7.4"):
        if re.split(r"[<>=]", extra)[0] not in names:
            deps.append(extra)
    dep_lines = "".join(f"    {json.dumps(d)},\n" for d in deps)
    requires = json.dumps(project.get("requires-python", ">=3.10"))
    version = json.dumps(project.get("version", "0.1.0"))
    return (
        '[build-system]\nrequires = ["setuptools>=64"]\nbuild-backend = "setuptools.build_meta"\n\n'
        '[project]\nname = "vislam-student"\n'
        f"version = {version}\n"
        'description = "Student version of the vislam lesson series (exercises to do)"\n'
        f"requires-python = {requires}\n"
        f"dependencies = [\n{dep_lines}]\n\n"
        '[project.scripts]\nvislam = "vislam_lib.cli:main"\n\n'
        '[tool.setuptools.packages.find]\ninclude = ["vislam_lib*"]\n\n'
        '[tool.setuptools.package-data]\n"vislam_lib.course" = ["templates/*.py"]\n\n'
        "[tool.pytest.ini_options]\n"
        'testpaths = ["tests"]\n'
        'addopts = "-p no:cacheprovider -rf"\n'
        'filterwarnings = ["ignore::DeprecationWarning:jupyter_client.*"]\n'
    )


def _student_readme(lessons: list[LessonNotebook], lib: list[LibraryExercise],
                    notebooks: dict[int, str], has_data_readme: bool) -> str:
    total = sum(ls.points for ls in lessons)
    n_ex = sum(len(ls.exercises) for ls in lessons) + len(lib)
    hidden = any(HIDDEN_TESTS[0] in test.source for ls in lessons for test in ls.tests)
    out = [
        "# vislam — student version",
        "",
        "Visual-inertial SLAM with an EKF on SE(3), as a series of Jupyter lessons. In this",
        "version the solutions are removed: each exercise says `# YOUR CODE HERE` (or",
        "`YOUR ANSWER HERE`), and some library functions in `vislam_lib/` are stubs that you",
        "implement. The tests that grade your work are the lessons' test cells.",
        "",
        "## Set up",
        "",
        "```bash",
        "python3 -m venv .venv && . .venv/bin/activate && pip install -e .",
        "jupyter lab notebooks/",
        "```",
        "",
        "## What to implement, in order",
        "",
        f"{n_ex} exercises, {_fmt_points(total)} points. Work through the lessons in order; in",
        "each lesson, implement its library functions first (later cells and lessons call",
        "them), then fill the notebook's exercise cells from top to bottom.",
        "",
        "A library function you have not implemented raises `NotImplementedError` with a",
        "message that names the exercise, the file and what to implement. A lesson that calls",
        "it (this one or a later one) stops at that call with that message: finish the",
        "exercise and run the lesson again.",
        "",
    ]
    orphans = [ex for ex in lib if ex.lesson not in {ls.number for ls in lessons}]
    for ls in lessons:
        if not ls.exercises and not ls.tests and not ls.library:
            continue
        out += [f"### {ls.title} — `{ls.notebook}` ({_fmt_points(ls.points)} points)", ""]
        if ls.library:
            out += ["Library functions to implement:", "",
                    "| exercise | function | what to implement | tested by |",
                    "|---|---|---|---|"]
            for ex in sorted(ls.library, key=lambda e: _natural(e.ident)):
                short = ex.function.split(".")[-1]
                tests = [t for t in ls.tests if re.search(rf"\b{re.escape(short)}\b", t.source)]
                tested = ", ".join(f"`{t.ident}` ({_fmt_points(t.points)})" for t in tests)
                out.append(f"| {ex.ident} | `{ex.path}`: `{ex.function}` | "
                           f"{_md_cell(ex.hint)} | {tested or '—'} |")
            out.append("")
        if ls.exercises:
            out += ["Notebook exercises (by the id of their cell and the heading above it):", "",
                    "| exercise | what to do | kind | tested by (points) |", "|---|---|---|---|"]
            lib_names = [ex.function.split(".")[-1] for ex in ls.library]
            for ex in ls.exercises:
                defined = _defined_names(ls, ex)
                tests = [t for t in ls.tests if t.exercise == ex.ident and t.cell != ex.cell
                         and (_mentions(t.source, defined) or not _mentions(t.source, lib_names))]
                if ex.graded:
                    tests = [t for t in ls.tests if t.cell == ex.cell] + tests
                here = "graded by hand" if ex.cell_type == "markdown" else "this cell"
                tested = ", ".join(
                    (here if t.cell == ex.cell else f"`{t.ident}`")
                    + f" ({_fmt_points(t.points)})" for t in tests)
                kind = "answer" if ex.cell_type == "markdown" else "code"
                out.append(f"| `{ex.ident}` | {ex.title or '—'} | {kind} | {tested or '—'} |")
            out.append("")
    if orphans:
        out += ["### Library exercises of lessons without a notebook here", "",
                "| exercise | function | what to implement |", "|---|---|---|"]
        for ex in sorted(orphans, key=lambda e: _natural(e.ident)):
            out.append(f"| {ex.ident} | `{ex.path}`: `{ex.function}` | {_md_cell(ex.hint)} |")
        out.append("")
    out += [
        "## Check your work",
        "",
        "```bash",
        "pytest                        # every lesson's test cells, one test each",
        "pytest -k 01                  # one lesson (any part of its name): only it is run",
        "```",
        "",
        "Each test is one graded test cell, named `<notebook>::<grade_id>`; the lessons graded",
        "are those listed in `tests/lessons.json` (a copy of a notebook is not graded). Before",
        "you start, every test fails; a failure message names the test, its points, the",
        "exercise (its id and the heading above it) or library function to complete, and the",
        "first earlier error in the notebook. A test switches off the library functions its",
        "exercise re-implements, for your answer only: an answer that calls them fails with a",
        "message saying so. Each cell has at most 300 s. When all your exercises are done,",
        "`pytest` passes. " + (
            "Your instructor grades with more (hidden) tests, so also check your results "
            "against the lesson's text." if hidden else
            "Your instructor grades with these same test cells (nbgrader autograde, from the "
            "instructor's copy of them); also check your results against the lesson's text."),
        "",
        "## Layout",
        "",
        "| path | what |",
        "|---|---|",
        "| `notebooks/` | the lessons (no outputs: run them) |",
        "| `vislam_lib/` | the library; the exercise functions are stubs |",
        "| `tests/test_exercises.py` | the autograder (runs the lessons' test cells with "
        "`tests/grading.py`) |",
        "| `data/` | the lesson datasets" + (" (see `data/README.md`)" if has_data_readme else "")
        + "; generated files are made on first use |",
        "",
    ]
    return "\n".join(out)


def _mentions(source: str, names) -> bool:
    return any(re.search(rf"\b{re.escape(n)}\b", source) for n in names)


def _defined_names(lesson: LessonNotebook, ex: NotebookExercise) -> list[str]:
    """Names a solution cell defines (``def f``, ``class C``, ``x =`` at its top level)."""
    found = re.findall(r"^(?:def|class)\s+(\w+)|^(\w+)\s*=", ex.source, flags=re.M)
    return [a or b for a, b in found]


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]
