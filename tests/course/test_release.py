"""The student release (``vislam release``) and the nbgrader layout (``vislam nbgrader-source``).

Checked on a miniature fixture tree (tests/course/fixtures/release/tree: two lessons, two library
exercises, a hidden test, a Markdown answer) and on every real lesson notebook present
(parametrized, so later lessons are included automatically): no solution line leaks, each
exercise's tests fail on its stub and pass on its solution, each student notebook runs up
to its first exercise, releases are byte-identical, bad metadata is refused, the student
tree's pytest fails only on the unfinished exercises and passes with the solutions pasted
back, and nbgrader accepts and grades the layout (skipped when nbgrader is absent).
"""

from __future__ import annotations

import copy
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

import vislam_lib.course
from vislam_lib.cli import main
from vislam_lib.course import (
    CODE_STUB,
    TEXT_STUB,
    ReleaseError,
    SourceTree,
    check_nbgrader_metadata,
    find_leaks,
    grade_cells,
    library_exercises,
    metadata_problems,
    nbgrader_source,
    notebook_text,
    read_notebook,
    release,
    run_notebook,
    solution_cells,
    stub_module,
    student_notebook,
)

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = Path(__file__).resolve().parent / "fixtures" / "release" / "tree"
REAL_NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
REAL = [pytest.param(p, id=p.stem) for p in REAL_NOTEBOOKS] or [
    pytest.param(None, marks=pytest.mark.skip(reason="no lesson notebook yet"), id="none")]
HAS_NBGRADER = importlib.util.find_spec("nbgrader") is not None
needs_nbgrader = pytest.mark.skipif(not HAS_NBGRADER, reason="nbgrader is not installed")


def sol_meta(gid):
    return {"nbgrader": {"solution": True, "grade": False, "grade_id": gid, "locked": False,
                         "schema_version": 3, "task": False}}


def grade_meta(gid, points=1):
    return {"nbgrader": {"solution": False, "grade": True, "grade_id": gid, "points": points,
                         "locked": True, "schema_version": 3, "task": False}}



def nb_of(*cells):
    return new_notebook(cells=list(cells))


# ------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="session")
def fx_tree(tmp_path_factory):
    """A copy of the fixture tree (not a git work tree), with a generated .npz in data/."""
    root = tmp_path_factory.mktemp("fx") / "tree"
    shutil.copytree(FIXTURE, root)
    (root / "data" / "cache.npz").write_bytes(b"generated on first use")
    return root


@pytest.fixture(scope="session")
def fx_release(fx_tree, tmp_path_factory):
    out = tmp_path_factory.mktemp("fx_release") / "student"
    release(out, fx_tree)
    return out


@pytest.fixture(scope="session")
def real_release(tmp_path_factory):
    if not REAL_NOTEBOOKS:
        pytest.skip("no lesson notebook yet")
    out = tmp_path_factory.mktemp("real_release") / "student"
    release(out, ROOT)
    return out


def cell_errors(run):
    """grade_id -> error name of every code test cell that failed, in a NotebookRun."""
    return {c.grade_id: run.errors[c.index].ename for c in grade_cells(run.nb)
            if not c.manual and c.index in run.errors}


def code_tests(path):
    return [c.grade_id for c in grade_cells(nbformat.read(path, 4)) if not c.manual]


def first_exercise(nb) -> int:
    marks = [c.index for c in solution_cells(nb)] + [c.index for c in grade_cells(nb)]
    return min(marks, default=len(nb.cells))


# ------------------------------------------------------------------------ notebook cells


def test_code_region_becomes_the_stub_indented_as_the_marker():
    nb = nb_of(new_code_cell("def f(x):\n    y = 1\n    ### BEGIN SOLUTION\n    return x + y\n"
                             "    ### END SOLUTION\n\nprint(f)", metadata=sol_meta("ex")),
               new_code_cell("assert f(1) == 2", metadata=grade_meta("t")))
    out = student_notebook(nb)
    assert out.cells[0].source == ("def f(x):\n    y = 1\n    # YOUR CODE HERE\n"
                                   "    raise NotImplementedError()\n\nprint(f)")
    assert nb.cells[0].source.count("return x + y") == 1  # the input is not modified


def test_markdown_answers_and_whole_cell_solutions():
    answer = {"nbgrader": dict(sol_meta("a")["nbgrader"], grade=True, points=2)}
    nb = nb_of(new_markdown_cell("Intro\n### BEGIN SOLUTION\nsecret words\n### END SOLUTION\nend",
                                 metadata=answer),
               new_markdown_cell("whole answer", metadata={"nbgrader": dict(
                   answer["nbgrader"], grade_id="b")}),
               new_code_cell("x = 42", metadata=sol_meta("c")),
               new_code_cell("assert x == 42", metadata=grade_meta("t")))
    out = student_notebook(nb)
    assert out.cells[0].source == f"Intro\n{TEXT_STUB}\nend"
    assert out.cells[1].source == TEXT_STUB
    assert out.cells[2].source == CODE_STUB


def test_hidden_tests_and_mark_schemes_are_removed():
    task = {"nbgrader": {"solution": False, "grade": False, "grade_id": "task1", "points": 1,
                         "locked": True, "schema_version": 3, "task": True}}
    nb = nb_of(new_code_cell("x = 1", metadata=sol_meta("ex")),
               new_code_cell("assert x == 1\n### BEGIN HIDDEN TESTS\nassert x != 2\n"
                             "### END HIDDEN TESTS\nprint('ok')", metadata=grade_meta("t")),
               new_markdown_cell("Describe x.\n=== BEGIN MARK SCHEME ===\nfull marks if 1\n"
                                 "=== END MARK SCHEME ===", metadata=task))
    out = student_notebook(nb)
    assert out.cells[1].source == "assert x == 1\nprint('ok')"
    assert out.cells[2].source == "Describe x."


@pytest.mark.parametrize("source, expect", [
    ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION", "nested"),
    ("### BEGIN SOLUTION\nx = 1", "never closed"),
    ("x = 1\n### END SOLUTION", "without a"),
])
def test_broken_regions_are_refused(source, expect):
    nb = nb_of(new_code_cell(source, metadata=sol_meta("ex")),
               new_code_cell("pass", metadata=grade_meta("t")))
    with pytest.raises(ReleaseError, match=expect):
        student_notebook(nb, "lesson.ipynb")


def test_outputs_counts_widgets_cleared_and_metadata_kept(fx_tree, fx_release):
    src = read_notebook(fx_tree / "notebooks" / "01_basics.ipynb")
    out = read_notebook(fx_release / "notebooks" / "01_basics.ipynb")
    assert src.cells[1].outputs and src.cells[1].execution_count == 1  # the fixture has them
    assert "widgets" in src.metadata and "widgets" not in out.metadata
    assert out.metadata.kernelspec == src.metadata.kernelspec
    for a, b in zip(src.cells, out.cells, strict=True):
        assert a.id == b.id and a.cell_type == b.cell_type
        assert b.metadata.get("nbgrader") == a.metadata.get("nbgrader")
        assert "execution" not in b.metadata
        if b.cell_type == "code":
            assert b.outputs == [] and b.execution_count is None


# ------------------------------------------------------------------------ nbgrader metadata


def good_nb():
    return nb_of(new_markdown_cell("# 09 — x"),
                 new_code_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n"
                               "    ### END SOLUTION", metadata=sol_meta("ex_f")),
                 new_code_cell("assert f() == 1", metadata=grade_meta("test_f", 2)))


def _drop(cell, key):
    del cell.metadata["nbgrader"][key]


@pytest.mark.parametrize("mutate, expect", [
    (lambda nb: nb.cells[1].metadata.pop("nbgrader"), "has a solution region but no metadata"),
    (lambda nb: _drop(nb.cells[2], "points"), "lacks points"),
    (lambda nb: _drop(nb.cells[1], "grade_id"), "lacks grade_id"),
    (lambda nb: _drop(nb.cells[1], "locked"), "lacks locked"),
    (lambda nb: _drop(nb.cells[2], "schema_version"), "lacks schema_version"),
    (lambda nb: nb.cells[2].metadata["nbgrader"].update(schema_version=2), "must be 3"),
    (lambda nb: nb.cells[2].metadata["nbgrader"].update(grade_id="ex_f"), "already used"),
    (lambda nb: nb.cells[1].metadata["nbgrader"].update(solution=False),
     "solution region but metadata.nbgrader.solution is not true"),
    (lambda nb: nb.cells[2].metadata["nbgrader"].update(points="two"), "points must be"),
    (lambda nb: nb.cells.pop(2), "has no test cell"),
    (lambda nb: nb.cells.append(new_code_cell("### BEGIN HIDDEN TESTS\n### END HIDDEN TESTS")),
     "hidden-test region but no metadata"),
])
def test_metadata_problems_are_found(mutate, expect):
    nb = good_nb()
    assert metadata_problems(nb) == []
    mutate(nb)
    problems = metadata_problems(nb)
    assert any(expect in p for p in problems), problems
    with pytest.raises(ReleaseError, match="nbgrader metadata"):
        check_nbgrader_metadata(nb, "09_x.ipynb")


FX_NOTEBOOKS = sorted((FIXTURE / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", FX_NOTEBOOKS + REAL_NOTEBOOKS, ids=lambda p: p.stem)
def test_every_lesson_has_complete_nbgrader_metadata(path):
    nb = read_notebook(path)
    check_nbgrader_metadata(nb, path.name)
    if path.parent.parent == ROOT:
        assert grade_cells(nb), f"{path.name}: no graded test cell"


def test_release_refuses_an_exercise_without_metadata(fx_tree, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(fx_tree, src)
    path = src / "notebooks" / "01_basics.ipynb"
    nb = read_notebook(path)
    del nb.cells[3].metadata["nbgrader"]
    path.write_text(notebook_text(nb))
    out = tmp_path / "out"
    assert main(["release", "--out", str(out), "--source", str(src)]) == 2
    err = capsys.readouterr().err
    assert "vislam release: error" in err
    assert "notebooks/01_basics.ipynb" in err and "cell 4" in err
    assert "has a solution region but no metadata.nbgrader" in err
    assert not out.exists()  # nothing written


# ------------------------------------------------------------------------ library exercises


def load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_library_stub_names_exercise_file_function_and_what_to_do(fx_release):
    text = (fx_release / "vislam_lib" / "lin.py").read_text()
    assert "        # YOUR CODE HERE\n        raise NotImplementedError(\n" in text  # method
    assert "    # YOUR CODE HERE\n    raise NotImplementedError(\n" in text
    mod = load_module(fx_release / "vislam_lib" / "lin.py", "stubbed_lin")
    assert mod.double(3) == 6  # functions without markers are unchanged
    with pytest.raises(NotImplementedError) as info:
        mod.axpy(2, 3, 1)
    msg = str(info.value)
    for part in ("exercise 01.2", "lesson 01", "01_basics.ipynb", "axpy", "vislam_lib/lin.py",
                 "return a·x + y", "stops here until you do"):
        assert part in msg
    with pytest.raises(NotImplementedError, match=r"exercise 02\.1 .*Scaler\.norm2.*"
                       r"squared norm of x, scaled by self\.k"):
        mod.Scaler(2).norm2([1])


def test_solved_library_exercises_keep_their_code_without_markers(fx_tree, tmp_path):
    text = (fx_tree / "vislam_lib" / "lin.py").read_text()
    out = stub_module(text, "vislam_lib/lin.py", solved=lambda ident: ident == "02.1")
    assert "BEGIN SOLUTION" not in out and "hint=" not in out
    assert "for xi in x:" in out and "ax = a * x" not in out
    (tmp_path / "lin.py").write_text(out)
    mod = load_module(tmp_path / "lin.py", "half_solved_lin")
    assert mod.Scaler(2).norm2([3, 4]) == 50
    with pytest.raises(NotImplementedError, match="01.2"):
        mod.axpy(1, 1, 1)


def test_markers_in_strings_and_docstrings_are_not_regions():
    text = ('"""Docs:\n\n    ### BEGIN SOLUTION exercise="01.1"\n    ### END SOLUTION\n"""\n'
            'MARK = "### BEGIN SOLUTION"\n')
    assert library_exercises(text, "vislam_lib/doc.py") == []
    assert stub_module(text, "vislam_lib/doc.py") == text


BODY = "def f(x):\n    {begin}\n    return x\n    ### END SOLUTION\n"


@pytest.mark.parametrize("text, expect", [
    (BODY.format(begin="### BEGIN SOLUTION"), "needs an exercise id"),
    (BODY.format(begin='### BEGIN SOLUTION exercise="two"'), "must look like"),
    (BODY.format(begin='### BEGIN SOLUTION exercise="02.1" hnit="x"'), "unknown marker attribute"),
    (BODY.format(begin='### BEGIN SOLUTION exercise="02.1" hint=x"'), "cannot read the marker"),
    ('### BEGIN SOLUTION exercise="02.1"\nX = 1\n### END SOLUTION\n', "inside a function"),
    ('def f():\n    ### BEGIN SOLUTION exercise="02.1"\n    return 1\n', "never closed"),
    ('def f():\n    return 1\n    ### END SOLUTION\n', "without a BEGIN"),
    ('def f():\n    ### BEGIN SOLUTION exercise="02.1"\n    ### BEGIN SOLUTION exercise="02.2"\n'
     "    return 1\n    ### END SOLUTION\n", "nested"),
    ('def f():\n    """Doc."""\n    ### BEGIN SOLUTION exercise="02.1"\n    ### END SOLUTION\n',
     "empty"),
])
def test_broken_library_markers_are_refused(text, expect):
    with pytest.raises(ReleaseError, match=expect):
        stub_module(text, "vislam_lib/bad.py")


def test_a_hint_may_continue_over_comment_lines():
    text = ('def f(x):\n    ### BEGIN SOLUTION exercise="05.3" hint="first part,\n'
            '    ###   second   part."\n    return x\n    ### END SOLUTION\n')
    (ex,) = library_exercises(text, "vislam_lib/f.py")
    assert (ex.ident, ex.lesson, ex.hint) == ("05.3", 5, "first part, second part")
    assert 'implement f in vislam_lib/f.py: first part, second part. ' in \
        stub_module(text, "vislam_lib/f.py").replace('"\n        "', "")


def test_library_exercises_are_found_with_lesson_function_and_hint(fx_tree):
    exs = library_exercises((fx_tree / "vislam_lib" / "lin.py").read_text(), "vislam_lib/lin.py")
    assert [(e.ident, e.lesson, e.function, e.hint) for e in exs] == [
        ("01.2", 1, "axpy", "return a·x + y"),
        ("02.1", 2, "Scaler.norm2", "the squared norm of x, scaled by self.k")]


# ------------------------------------------------------------------------ the release tree


def test_release_tree_layout_and_data(fx_release):
    files = sorted(p.relative_to(fx_release).as_posix() for p in fx_release.rglob("*")
                   if p.is_file())
    assert files == [".vislam-release", "README.md", "data/README.md", "data/points.csv",
                     "notebooks/01_basics.ipynb", "notebooks/02_uses.ipynb", "pyproject.toml",
                     "tests/conftest.py", "tests/grading.py", "tests/lessons.json",
                     "tests/test_exercises.py",
                     "vislam_lib/__init__.py", "vislam_lib/lin.py"]  # no generated .npz
    assert (fx_release / "data" / "points.csv").read_bytes() == \
        (FIXTURE / "data" / "points.csv").read_bytes()
    pyproject = (fx_release / "pyproject.toml").read_text()
    assert '"numpy>=1.24"' in pyproject and '"pytest>=7.4"' in pyproject
    assert 'testpaths = ["tests"]' in pyproject
    shipped = Path(vislam_lib.course.__file__).parent  # the tests/ files are shipped verbatim
    for rel, src in [("tests/conftest.py", "templates/student_conftest.py"),
                     ("tests/test_exercises.py", "templates/student_tests.py"),
                     ("tests/grading.py", "grading.py")]:
        assert (fx_release / rel).read_bytes() == (shipped / src).read_bytes(), rel


def test_the_default_source_is_this_repository():
    assert SourceTree.scan().root == ROOT


def test_student_readme_lists_exercises_by_lesson_with_points(fx_release):
    readme = (fx_release / "README.md").read_text()
    assert "5 exercises, 7 points" in readme
    assert "### 01 — Basics — `notebooks/01_basics.ipynb` (4 points)" in readme
    assert "| 01.2 | `vislam_lib/lin.py`: `axpy` | return a·x + y | `test_axpy` (1) |" in readme
    assert "| `ex_square` | Exercise 1 — square (2 points) | code | `test_square` (2) |" in readme
    assert not re.search(r"\bcell \d|\| \d+ \| `ex_", readme)  # exercises by id, never a cell index
    assert "graded by hand (1)" in readme
    assert "| 02.1 | `vislam_lib/lin.py`: `Scaler.norm2` |" in readme
    assert readme.index("01 — Basics") < readme.index("02 — Uses the library")
    assert "pytest" in readme


def known_fixture_secrets():
    return ["y = x * x", "return y", "assert square(-7) == 49", "ax = a * x", "return ax + y",
            "for xi in x:", "total += xi * xi", "Because a product of two equal signs is positive.",
            "return x ** 3"]


def all_lines(root):
    lines = set()
    for p in root.rglob("*"):
        if not p.is_file():
            continue
        text = p.read_text(encoding="utf-8", errors="replace")
        if p.suffix == ".ipynb":
            nb = json.loads(text)
            text = "\n".join("".join(c["source"]) if isinstance(c["source"], list) else
                             c["source"] for c in nb["cells"])
        lines |= {ln.strip() for ln in text.split("\n")}
    return lines


def test_no_solution_line_is_released(fx_tree, fx_release):
    lines = all_lines(fx_release)
    for secret in known_fixture_secrets():
        assert secret not in lines, secret
    assert find_leaks(SourceTree.scan(fx_tree), fx_release) == []


def test_the_leak_check_finds_a_pasted_solution_line(fx_tree, fx_release, tmp_path):
    leaky = tmp_path / "leaky"
    shutil.copytree(fx_release, leaky)
    with open(leaky / "vislam_lib" / "lin.py", "a") as f:
        f.write("\n# total += xi * xi\n    total += xi * xi\n")
    leaks = find_leaks(SourceTree.scan(fx_tree), leaky)
    assert len(leaks) == 1 and "total += xi * xi" in leaks[0] and "vislam_lib/lin.py" in leaks[0]


def test_a_lesson_quoting_a_library_solution_is_refused(fx_tree, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(fx_tree, src)
    lin = src / "vislam_lib" / "lin.py"
    lin.write_text(lin.read_text().replace("ax = a * x", "ax = a * x  # scale x by the factor a"))
    path = src / "notebooks" / "02_uses.ipynb"
    nb = read_notebook(path)
    nb.cells[0].source += "\n\n```python\nax = a * x  # scale x by the factor a\n```"
    path.write_text(notebook_text(nb))
    with pytest.raises(ReleaseError, match=r"(?s)would leak.*02_uses.ipynb cell 1.*"
                       r"a solution line of vislam_lib/lin.py, line 14"):
        release(tmp_path / "out", src)
    assert not (tmp_path / "out").exists()
    # over an earlier release with --force, a refused release removes its own files only
    out = tmp_path / "again"
    release(out, fx_tree)
    (out / "my_answers.txt").write_text("total += xi * xi\n")  # a solution line, the user's
    assert release(out, fx_tree, force=True).kept == ["my_answers.txt"]  # not a leak
    with pytest.raises(ReleaseError, match="would leak"):
        release(out, src, force=True)
    assert [p.name for p in out.iterdir()] == ["my_answers.txt"]


def test_no_solution_line_of_the_real_series_is_released(real_release):
    tree = SourceTree.scan(ROOT)
    assert find_leaks(tree, real_release) == []
    # independently of secret_lines for the notebooks (nbgrader's substring rule): every
    # line inside a region, line by line, unless the same line is also public (outside
    # every region) somewhere in the source. Library regions are comments (tokenize), so
    # the course tooling's own marker strings are no regions: those use the library parser.
    inside, public = set(), set()
    for p in tree.library:
        if p.suffix == ".py":
            lines = p.read_text().split("\n")
            rows = {r for e in library_exercises(p.read_text(), tree.rel(p))
                    for r in range(e.line + 1, e.end_line)}
            for r, ln in enumerate(lines, 1):
                if ln.strip():
                    (inside if r in rows else public).add(ln.strip())
    for text in (c.source for p in tree.notebooks for c in read_notebook(p).cells):
        state = False
        for ln in text.split("\n"):
            if "BEGIN SOLUTION" in ln or "BEGIN HIDDEN TESTS" in ln:
                state = True
            elif "END SOLUTION" in ln or "END HIDDEN TESTS" in ln:
                state = False
            elif ln.strip():
                (inside if state else public).add(ln.strip())
    released = all_lines(real_release)
    leaked = sorted((inside - public) & released)
    assert leaked == []


def tree_bytes(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_release_is_deterministic(fx_tree, fx_release, tmp_path):
    again = tmp_path / "again"
    release(again, fx_tree)
    assert tree_bytes(again) == tree_bytes(fx_release)


def source_stamp(root):
    tree = SourceTree.scan(root)
    return [(p, p.stat().st_mtime_ns) for p in tree.notebooks + tree.library + tree.data]


@pytest.mark.skipif(not REAL_NOTEBOOKS, reason="no lesson notebook yet")
def test_real_release_is_deterministic(tmp_path):
    for attempt in range(3):  # others may be editing the live tree: retry if it changed
        stamp = source_stamp(ROOT)
        a, b = tmp_path / f"a{attempt}", tmp_path / f"b{attempt}"
        release(a, ROOT)
        release(b, ROOT)
        if source_stamp(ROOT) == stamp:
            break
    assert tree_bytes(a) == tree_bytes(b)


def test_release_output_folder_rules(fx_tree, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    with pytest.raises(ReleaseError, match="not empty"):
        release(out, fx_tree)
    with pytest.raises(ReleaseError, match="not a previous release"):
        release(out, fx_tree, force=True)
    assert (out / "mine.txt").read_text() == "keep me"
    fresh = tmp_path / "fresh"
    release(fresh, fx_tree)
    with pytest.raises(ReleaseError, match="inside the source"):
        release(fx_tree / "notebooks" / "student", fx_tree)


def test_release_force_removes_only_what_the_earlier_release_wrote(fx_tree, tmp_path,
                                                                  capsys):
    out = tmp_path / "out"
    first = release(out, fx_tree)
    marker = (out / ".vislam-release").read_text().splitlines()
    assert marker[0] == "student release of the vislam lesson series (vislam release)"
    assert marker[2:] == first.files  # the manifest: every file the release wrote
    (out / "notebooks" / "my_answers.txt").write_text("keep me")
    (out / "stale.txt").write_text("mine too")
    (out / "notebooks" / "01_basics.ipynb").write_text("edited")  # the release's: replaced
    (out / "old_only.txt").write_text("an earlier release's file the new one lacks")
    (out / ".vislam-release").write_text("\n".join(marker + ["old_only.txt", ""]))
    second = release(out, fx_tree, force=True)
    assert (out / "notebooks" / "my_answers.txt").read_text() == "keep me"
    assert (out / "stale.txt").read_text() == "mine too"
    assert not (out / "old_only.txt").exists()
    assert (out / "notebooks" / "01_basics.ipynb").read_text() != "edited"
    assert second.kept == ["notebooks/my_answers.txt", "stale.txt"]
    assert second.files == first.files
    # the command line warns, one line per kept file
    assert main(["release", "--out", str(out), "--source", str(fx_tree), "--force"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["vislam release: warning: kept notebooks/my_answers.txt (not written by an "
                   "earlier release)", "vislam release: warning: kept stale.txt (not written by "
                   "an earlier release)"]


def test_release_force_with_an_older_marker_or_a_clash(fx_tree, tmp_path):
    out = tmp_path / "out"
    release(out, fx_tree)
    (out / "mine.txt").write_text("keep me")
    # an older release's marker lists no files: only what the new release rewrites goes
    (out / ".vislam-release").write_text("student release of the vislam lesson series "
                                         "(vislam release)\n")
    assert release(out, fx_tree, force=True).kept == ["mine.txt"]
    assert (out / "mine.txt").read_text() == "keep me"
    # a file of the user's where the new release would write one: refused, nothing removed
    marker = (out / ".vislam-release").read_text().splitlines()
    (out / ".vislam-release").write_text("\n".join(m for m in marker if m != "README.md"))
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    with pytest.raises(ReleaseError, match="README.md was not written by the earlier release"):
        release(out, fx_tree, force=True)
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before


# ------------------------------------------------------------------------ executing lessons

FX_EXERCISES = {"ex_square": ("01_basics", ["test_square"]),
                "01.2": ("01_basics", ["test_axpy"]),
                "ex_cube": ("02_uses", ["test_cube"]),
                "02.1": ("02_uses", ["test_norm2"])}


def test_fixture_tests_pass_on_the_solution(fx_tree):
    for nb in sorted((fx_tree / "notebooks").glob("*.ipynb")):
        run = run_notebook(nb, root=fx_tree)
        assert not run.errors, {i: e.evalue for i, e in run.errors.items()}


@pytest.mark.parametrize("exercise", sorted(FX_EXERCISES))
def test_each_fixture_exercise_fails_alone_on_its_stub(exercise, fx_tree, tmp_path):
    """Only ``exercise`` is a stub: exactly its tests fail, every other test passes."""
    out = tmp_path / "one_stub"
    release(out, fx_tree, solved=lambda ident: ident != exercise)
    lesson, tests = FX_EXERCISES[exercise]
    run = run_notebook(out / "notebooks" / f"{lesson}.ipynb", root=out)
    assert sorted(cell_errors(run)) == tests


def lessons_before(tree_root, k):
    lib = []
    for p in SourceTree.scan(tree_root).library:
        if p.suffix == ".py":
            lib += library_exercises(p.read_text(), p.relative_to(tree_root).as_posix())
    return {e.ident for e in lib if k is None or e.lesson < k}


def test_fixture_notebooks_run_up_to_their_first_exercise(fx_tree, fx_release, tmp_path):
    # a student who has done lesson 01 (its library exercise) runs lesson 02 up to exercise 1
    done = lessons_before(fx_tree, 2)
    assert done == {"01.2"}
    out = tmp_path / "lesson1_done"
    release(out, fx_tree, solved=done.__contains__)
    for nb_path in sorted((out / "notebooks").glob("*.ipynb")):
        n = first_exercise(nbformat.read(nb_path, 4))
        run = run_notebook(nb_path, root=out, upto=n)
        assert not run.errors, (nb_path.name, {i: e.evalue for i, e in run.errors.items()})
    # a student who has not: lesson 02 stops at its first cell with the clear message
    nb_path = fx_release / "notebooks" / "02_uses.ipynb"
    run = run_notebook(nb_path, root=fx_release, upto=first_exercise(nbformat.read(nb_path, 4)))
    assert [(i, e.ename) for i, e in run.errors.items()] == [(1, "NotImplementedError")]
    assert "exercise 01.2" in run.errors[1].evalue and "axpy" in run.errors[1].evalue


def error_outputs(nb) -> dict:
    """{cell index: ename} of the error outputs stored in a notebook."""
    return {i: o.get("ename") for i, c in enumerate(nb.cells) if c.cell_type == "code"
            for o in c.get("outputs", []) if o.get("output_type") == "error"}


@pytest.mark.parametrize("path", REAL)
def test_real_lesson_passes_on_the_solution_and_fails_on_its_stubs(path, tmp_path):
    """One run of the student version of each lesson, as a student who did the library
    exercises of the earlier lessons: no cell fails before the first exercise (a cell that
    calls one of this lesson's library exercises must come after its prompt), and every
    test cell fails on the stubs. On the instructor's solution the same test cells pass: the
    stored outputs hold no error, and nbval re-executes the lesson and compares them."""
    assert error_outputs(nbformat.read(path, 4)) == {}, "a stored output of the lesson is an error"
    k = int(path.name[:2]) if path.name[:2].isdigit() else None
    out = tmp_path / "student"
    release(out, ROOT, solved=lessons_before(ROOT, k).__contains__)
    nb_path = out / "notebooks" / path.name
    n = first_exercise(nbformat.read(nb_path, 4))
    run = run_notebook(nb_path, root=out)
    assert run.aborted is None, f"{path.name}: the student's run stopped at cell " \
        f"{run.aborted[0] + 1 if run.aborted else '?'}: {run.aborted}"
    early = {f"cell {i + 1}": f"{e.ename}: {e.evalue[:200]}" for i, e in run.errors.items()
             if i < n}
    assert not early, (
        f"{path.name} fails before its first exercise (cell {n + 1}) for a student who did the "
        f"earlier lessons: {early}. A cell that calls one of this lesson's library exercises "
        "must come after the exercise's prompt (ideally after its test cell).")
    passing = sorted(set(code_tests(path)) - set(cell_errors(run)))
    assert passing == [], f"test cells that pass on the stubs (they test nothing): {passing}"


# ------------------------------------------------------------------------ the student's pytest


def student_pytest(root):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    env.pop("PYTEST_ADDOPTS", None)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:randomly"], cwd=root,
                          capture_output=True, text=True, env=env, timeout=600)


def paste_solutions(source_root, student_root):
    """Do what a student who finished does: write each solution where the stub is."""
    done = student_notebook  # the solved student version is the source without markers
    for p in sorted((student_root / "notebooks").glob("*.ipynb")):
        solved = done(read_notebook(source_root / "notebooks" / p.name), solved=lambda _: True)
        mine = read_notebook(p)
        for a, b in zip(solved.cells, mine.cells, strict=True):
            if (a.metadata.get("nbgrader") or {}).get("solution"):
                b.source = a.source
        p.write_text(notebook_text(mine))
    for p in sorted((student_root / "vislam_lib").rglob("*.py")):
        src = source_root / p.relative_to(student_root)
        rel = p.relative_to(student_root).as_posix()
        p.write_text(stub_module(src.read_text(), rel, solved=lambda _: True))


def test_student_pytest_fails_only_on_unfinished_exercises_then_passes(fx_tree, fx_release,
                                                                       tmp_path):
    student = tmp_path / "student"
    shutil.copytree(fx_release, student)
    res = student_pytest(student)
    out = res.stdout
    assert res.returncode == 1, out
    assert "4 failed, 1 skipped" in out, out
    assert ("complete `ex_square` ('def square(x):') under “Exercise 1 — square (2 points)”"
            in out)  # named as the student sees it: grade id and section, never a cell index
    assert not re.search(r"\bcell \d", out), out
    assert ("NotImplementedError: exercise 01.2 (lesson 01, 01_basics.ipynb): implement axpy "
            "in vislam_lib/lin.py: return a·x + y.") in out
    assert "the exercise cell failed first: `ex_cube`" in out
    assert "exercise 02.1 (lesson 02, 02_uses.ipynb): implement Scaler.norm2" in out
    assert "is a written answer" in res.stdout or "1 skipped" in out

    paste_solutions(fx_tree, student)
    assert "YOUR CODE HERE" not in (student / "vislam_lib" / "lin.py").read_text()
    res = student_pytest(student)
    assert res.returncode == 0, res.stdout
    assert "4 passed, 1 skipped" in res.stdout


# ------------------------------------------------------------------------ nbgrader


def test_nbgrader_source_layout(fx_tree, tmp_path):
    course = tmp_path / "course"
    assert nbgrader_source(course, fx_tree) == ["01_basics", "02_uses"]
    for name in ("01_basics", "02_uses"):
        a = course / "source" / name
        assert (a / f"{name}.ipynb").read_bytes() == \
            (fx_tree / "notebooks" / f"{name}.ipynb").read_bytes()
        assert (a / "vislam_lib" / "lin.py").read_text() == \
            (fx_tree / "vislam_lib" / "lin.py").read_text()  # the instructor's library
        assert (a / "data" / "points.csv").is_file() and not (a / "data" / "cache.npz").exists()
    assert (course / "nbgrader_config.py").read_bytes() == (
        Path(vislam_lib.course.__file__).parent / "templates" / "nbgrader_config.py").read_bytes()
    c = nbgrader_config(course)
    assert c.Autograde.exclude_overwriting == {"01_basics": ["vislam_lib/lin.py"],
                                               "02_uses": ["vislam_lib/lin.py"]}
    assert c.CourseDirectory.root == str(course.resolve())
    assert callable(c.GenerateAssignment.post_convert_hook)
    with pytest.raises(ReleaseError, match="exists"):
        nbgrader_source(course, fx_tree, assignment="01_basics")
    assert nbgrader_source(course, fx_tree, assignment="01_basics", force=True) == ["01_basics"]
    with pytest.raises(ReleaseError, match="no such lesson"):
        nbgrader_source(course, fx_tree, assignment="07_nope", force=True)


def nbgrader_config(course):
    """The traitlets Config that ``course/nbgrader_config.py`` builds when nbgrader loads it."""
    from traitlets.config import Config

    c = Config()
    path = course / "nbgrader_config.py"
    exec(compile(path.read_text(), str(path), "exec"),
         {"get_config": lambda: c, "__file__": str(path), "__name__": "nbgrader_config"})
    return c


def nbgrader(course, *args):
    env = dict(os.environ)  # nbgrader runs `alembic` from PATH to create its gradebook
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return subprocess.run([sys.executable, "-m", "nbgrader", *args], cwd=course,
                          capture_output=True, text=True, env=env, timeout=600)


def sources(path):
    return [c.source for c in read_notebook(path).cells]


def generated_course(root, course):
    """nbgrader-source layout of ``root`` in ``course``, then generate_assignment '*'."""
    names = nbgrader_source(course, root)
    res = nbgrader(course, "generate_assignment", "*")
    assert res.returncode == 0, res.stdout + res.stderr
    return names


@pytest.fixture(scope="session")
def fx_course(fx_tree, tmp_path_factory):
    if not HAS_NBGRADER:
        pytest.skip("nbgrader is not installed")
    course = tmp_path_factory.mktemp("fx_course") / "course"
    generated_course(fx_tree, course)
    return course


def check_generated(course, names, root, student):
    for name in names:
        rel = course / "release" / name
        assert (rel / f"{name}.ipynb").is_file(), f"nbgrader did not release {name}"
        assert sources(rel / f"{name}.ipynb") == sources(student / "notebooks" / f"{name}.ipynb")
        for p in sorted((rel / "vislam_lib").rglob("*.py")):  # the hook stubbed the library
            assert p.read_text() == (student / "vislam_lib" / p.relative_to(rel / "vislam_lib")
                                     ).read_text()
        assert find_leaks(SourceTree.scan(root), rel) == []


@needs_nbgrader
def test_nbgrader_generate_assignment_accepts_the_fixture_lessons(fx_course, fx_tree,
                                                                  fx_release):
    check_generated(fx_course, ["01_basics", "02_uses"], fx_tree, fx_release)


@needs_nbgrader
@pytest.mark.skipif(not REAL_NOTEBOOKS, reason="no lesson notebook yet")
def test_nbgrader_generate_assignment_accepts_every_real_lesson(tmp_path):
    student = tmp_path / "student"  # a release made now, of the same library as the layout
    release(student, ROOT)
    course = tmp_path / "course"
    names = generated_course(ROOT, course)
    assert {p.stem for p in REAL_NOTEBOOKS} <= set(names)  # (lessons may appear meanwhile)
    check_generated(course, names, ROOT, student)


@needs_nbgrader
def test_nbgrader_autograde_grades_stub_and_solution(fx_course, fx_tree):
    from nbgrader.api import Gradebook

    for student in ("stub", "done"):
        dest = fx_course / "submitted" / student / "01_basics"
        shutil.copytree(fx_course / "release" / "01_basics", dest)
    done = fx_course / "submitted" / "done" / "01_basics"
    (done / "notebooks").mkdir()  # paste_solutions expects the student tree's layout
    shutil.move(done / "01_basics.ipynb", done / "notebooks" / "01_basics.ipynb")
    paste_solutions(fx_tree, done)
    shutil.move(done / "notebooks" / "01_basics.ipynb", done / "01_basics.ipynb")
    (done / "notebooks").rmdir()
    res = nbgrader(fx_course, "autograde", "01_basics")
    assert res.returncode == 0, res.stdout + res.stderr
    with Gradebook(f"sqlite:///{fx_course / 'gradebook.db'}") as gb:
        scores = {s: {g.name: g.auto_score for g in
                      gb.find_submission("01_basics", s).notebooks[0].grades}
                  for s in ("stub", "done")}
    # the library exercise was graded on the student's own lin.py (not overwritten), the
    # hidden test (square(-7)) ran, the written answer waits for the instructor
    assert scores["stub"] == {"test_square": 0, "test_axpy": 0, "ex_words": 0}
    assert scores["done"] == {"test_square": 2, "test_axpy": 1, "ex_words": None}


def test_grade_cells_and_solution_cells_of_a_notebook():
    nb = copy.deepcopy(good_nb())
    assert [c.grade_id for c in grade_cells(nb)] == ["test_f"]
    assert [c.grade_id for c in solution_cells(nb)] == ["ex_f"]


def test_graded_runs_leave_out_widget_cells():
    """A graded run starts no live widget (their comms can stall a run): such cells become a
    comment, every other cell is kept; the section heading names an exercise."""
    import nbformat

    from vislam_lib.course.grading import WIDGET_STUB, exercise_title, without_widgets

    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("## 2. Try it\n\n### Exercise 3 — the gain (2 points)"),
        nbformat.v4.new_code_cell("box = prediction_explorer(ds)\nbox"),
        nbformat.v4.new_code_cell("interact(f, x=1.0)"),
        nbformat.v4.new_code_cell("x = explore_more + 1  # not a widget call"),
    ])
    assert without_widgets(nb) == 2
    assert [c.source for c in nb.cells[1:3]] == [WIDGET_STUB, WIDGET_STUB]
    assert nb.cells[3].source.startswith("x = explore_more")
    assert exercise_title(nb, 3) == "Exercise 3 — the gain (2 points)"
    assert exercise_title(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("")]), 0) == ""
