"""The lesson notebooks: their shape (CONTRIBUTING.md §5, nbgrader exercises), that re-executing
them with the shipped command changes no stored output, and that their exercise tests
fail on the student version (solutions replaced by ``raise NotImplementedError()``).

The structural test runs over every ``notebooks/*.ipynb``; the two tests that execute a
kernel run over ``REEXECUTED`` (lessons quick enough to run twice more in the suite).
"""

import base64
import json
import platform
import re
import shutil
import struct
import zlib
from pathlib import Path

import matplotlib
import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
REEXECUTED = ["00_kalman_filter.ipynb", "01_lie_algebra.ipynb"]
CELL_TIMEOUT = 120  # s; these lessons take seconds, so a stuck kernel fails fast

WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
# a cell that builds a widget: ipywidgets' interact family, or a lesson's *_explorer(...)
WIDGET_CALL = re.compile(r"\b(interact|interactive|interact_manual|interactive_output)\s*\(|"
                         r"\w+_explorer\s*\(")
BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
SOLUTION = re.compile(r"^([ \t]*)### BEGIN SOLUTION[^\n]*\n.*?^[ \t]*### END SOLUTION[^\n]*$",
                      re.M | re.S)


def _read(path):
    return nbformat.read(path, as_version=4)


def _code_cells(nb):
    return [c for c in nb.cells if c.cell_type == "code"]


def _nbgrader(cell):
    return cell.get("metadata", {}).get("nbgrader", {})


def _tags(cell):
    return cell.get("metadata", {}).get("tags", [])


# ------------------------------------------------------------------ structure, every lesson
def test_there_are_lessons():
    assert NOTEBOOKS, "no notebooks/*.ipynb found"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_lesson_structure(path):
    nb = _read(path)
    nbformat.validate(nb)
    name = path.name

    first = nb.cells[0]
    assert first.cell_type == "markdown" and "What you will learn" in first.source, \
        f"{name}: must open with a 'What you will learn' markdown cell"
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3", \
        f"{name}: kernelspec must be the standard python3 kernel"

    code = _code_cells(nb)
    counts = [c.execution_count for c in code]
    assert counts == list(range(1, len(code) + 1)), \
        f"{name}: every code cell must be stored executed, in order, by one clean run " \
        f"(`vislam execute notebooks/{name}`); execution counts are {counts}"
    for i, cell in enumerate(nb.cells):
        for out in cell.get("outputs", []):
            assert out.output_type != "error", \
                f"{name} cell {i}: stored error output {out.get('ename')}: {out.get('evalue')}"
            assert "image/svg+xml" not in out.get("data", {}), \
                f"{name} cell {i}: SVG output (nbval compares it; keep figures PNG)"
        is_widget = (WIDGET_CALL.search(cell.source) and cell.cell_type == "code") or any(
            WIDGET_VIEW in out.get("data", {}) for out in cell.get("outputs", []))
        if is_widget:
            assert "nbval-ignore-output" in _tags(cell), \
                f"{name} cell {i}: widget cells must be tagged nbval-ignore-output"
    assert "image/svg+xml" not in json.dumps(nb.metadata.get("widgets", {})), \
        f"{name}: SVG inside the stored widget state"

    # nbgrader: >= 2 solution cells, each followed by a locked grade cell with points
    grade_ids = [_nbgrader(c)["grade_id"] for c in nb.cells if "grade_id" in _nbgrader(c)]
    assert len(grade_ids) == len(set(grade_ids)), f"{name}: duplicate nbgrader grade_id"
    solutions = [i for i, c in enumerate(nb.cells) if _nbgrader(c).get("solution")]
    assert len(solutions) >= 2, f"{name}: needs at least two nbgrader solution cells"
    for i in solutions:
        cell, meta = nb.cells[i], _nbgrader(nb.cells[i])
        assert meta == {"solution": True, "grade": False, "grade_id": meta["grade_id"],
                        "locked": False, "schema_version": 3, "task": False}, \
            f"{name} cell {i}: nbgrader metadata of a solution cell is {meta}"
        assert cell.cell_type == "code" and SOLUTION.search(cell.source), \
            f"{name} cell {i}: solution code must sit between {BEGIN!r} and {END!r}"
        assert i + 1 < len(nb.cells), f"{name}: solution cell {i} is the last cell"
        test, tmeta = nb.cells[i + 1], _nbgrader(nb.cells[i + 1])
        assert test.cell_type == "code" and tmeta.get("grade") is True \
            and tmeta.get("locked") is True and tmeta.get("solution") is False \
            and tmeta.get("schema_version") == 3, \
            f"{name} cell {i + 1}: a solution must be followed by a locked grade cell, " \
            f"found metadata {tmeta}"
        assert isinstance(tmeta.get("points"), (int, float)) and tmeta["points"] > 0, \
            f"{name} cell {i + 1}: the grade cell needs points > 0"
        assert "assert" in test.source, f"{name} cell {i + 1}: the grade cell asserts nothing"


# ------------------------------------------------------------------ re-execution is a no-op
def _png_chunks(png: bytes):
    pos = 8
    while pos + 8 <= len(png):
        (length,) = struct.unpack(">I", png[pos:pos + 4])
        kind = png[pos + 4:pos + 8]
        yield kind, png[pos + 8:pos + 8 + length]
        pos += 12 + length


def _pngs(node):
    """Every base64 'image/png' value in a notebook (outputs and widget state)."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "image/png" and isinstance(value, str):
                yield value
            else:
                yield from _pngs(value)
    elif isinstance(node, list):
        for value in node:
            yield from _pngs(value)


def _matplotlib_versions(nb) -> set:
    """Matplotlib versions that wrote the notebook's PNGs (their 'Software' text chunk)."""
    found = set()
    for b64 in _pngs(nb):
        for kind, data in _png_chunks(base64.b64decode(b64)):
            if kind in (b"tEXt", b"zTXt") and data.startswith(b"Software\0"):
                text = data if kind == b"tEXt" else zlib.decompress(data[10:])
                m = re.search(rb"Matplotlib version([^,\s]+)", text)
                if m:
                    found.add(m.group(1).decode())
    return found


def _widget_traits(nb) -> list:
    """The widget models' names and trait names, whatever their ids: differs when the
    ipywidgets version does."""
    state = nb.metadata.get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    return sorted((m["model_name"], sorted(m["state"])) for m in state.values())


def _text_outputs(nb) -> list:
    """Per code cell: its source, execution count and every non-image output, streams
    joined as nbval joins them. Outputs of nbval-ignore-output cells are reduced to their
    output and mime types."""
    cells = []
    for c in _code_cells(nb):
        outs = []
        for o in c.outputs:
            if "nbval-ignore-output" in _tags(c):
                outs.append((o.output_type, sorted(o.get("data", {}))))
            elif o.output_type == "stream":
                if outs and outs[-1][:2] == ("stream", o.name):
                    outs[-1] = ("stream", o.name, outs[-1][2] + o.text)
                else:
                    outs.append((o.output_type, o.name, o.text))
            else:
                data = {k: v for k, v in o.get("data", {}).items() if not k.startswith("image/")}
                outs.append((o.output_type, data, o.get("ename"), o.get("evalue")))
        cells.append((c.source, c.execution_count, outs))
    return cells


@pytest.mark.parametrize("name", REEXECUTED)
def test_reexecution_changes_no_stored_output(name, tmp_path):
    """`vislam execute` on the stored lesson must reproduce it byte for byte.

    PNG bytes depend on the matplotlib (and freetype) version and the widget state on the
    ipywidgets version; language_info on the Python version. Where this environment
    differs from the one that wrote the notebook, only the text outputs are compared
    (that is what nbval checks) and the mismatch is named in the failure message."""
    from vislam_lib.course.execute import execute_notebook

    stored_path = ROOT / "notebooks" / name
    copy = tmp_path / name
    shutil.copy(stored_path, copy)
    execute_notebook(copy, timeout=CELL_TIMEOUT)
    stored_bytes, new_bytes = stored_path.read_bytes(), copy.read_bytes()
    if stored_bytes == new_bytes:
        return
    stored, new = _read(stored_path), _read(copy)

    differences = []
    if _text_outputs(stored) != _text_outputs(new):
        for i, (a, b) in enumerate(zip(_text_outputs(stored), _text_outputs(new), strict=True)):
            if a != b:
                differences.append(f"code cell {i + 1} (execution count {a[1]}): "
                                   f"stored {a[2]!r:.300} != new {b[2]!r:.300}")
    assert not differences, f"{name}: re-executing changed text outputs " \
        f"(run `vislam execute notebooks/{name}`):\n" + "\n".join(differences[:5])

    same_python = stored.metadata.get("language_info", {}).get("version") \
        == platform.python_version()
    same_mpl = _matplotlib_versions(stored) <= {matplotlib.__version__}
    same_widgets = _widget_traits(stored) == _widget_traits(new)
    if same_python and same_mpl and same_widgets:
        # same environment: anything else that differs is non-determinism
        parts = []
        if stored.metadata != new.metadata:
            parts.append("notebook metadata (widget state?)")
        for i, (a, b) in enumerate(zip(stored.cells, new.cells, strict=True)):
            if a != b:
                parts.append(f"cell {i} ({a.cell_type}, execution count "
                             f"{a.get('execution_count')})")
        pytest.fail(f"{name}: re-executing in the same environment changed the stored "
                    f"notebook's bytes; differing parts: {parts or ['formatting only']}")
    else:
        env = {"python": (stored.metadata.get("language_info", {}).get("version"),
                          platform.python_version()),
               "matplotlib": (sorted(_matplotlib_versions(stored)), matplotlib.__version__),
               "ipywidgets state schema equal": same_widgets}
        print(f"{name}: text outputs reproduced; images/widget state not compared, as this "
              f"environment differs from the one that wrote the lesson: {env}")


# ------------------------------------------------------------------ exercises can fail
def _student_version(nb):
    """Replace every solution region with nbgrader's stub, as the released notebook has."""
    nb = nbformat.from_dict(json.loads(json.dumps(nb)))
    for cell in nb.cells:
        if _nbgrader(cell).get("solution"):
            cell.source = SOLUTION.sub(
                lambda m: f"{m.group(1)}# YOUR CODE HERE\n{m.group(1)}raise NotImplementedError()",
                cell.source)
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    return nb


@pytest.mark.parametrize("name", REEXECUTED)
def test_grade_cells_fail_on_the_student_version(name, tmp_path):
    from nbclient import NotebookClient

    nb = _student_version(_read(ROOT / "notebooks" / name))
    assert not any(BEGIN in c.source for c in nb.cells)
    NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3", allow_errors=True,
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    graded = [(i, c) for i, c in enumerate(nb.cells) if _nbgrader(c).get("grade")]
    assert len(graded) >= 2
    for i, cell in graded:
        errors = [o for o in cell.outputs if o.output_type == "error"]
        assert errors and errors[0].ename == "NotImplementedError", \
            f"{name} cell {i} ({_nbgrader(cell)['grade_id']}) passes without a solution"
    # and nothing outside the exercises depends on them
    first_solution = min(i for i, c in enumerate(nb.cells) if _nbgrader(c).get("solution"))
    for i, cell in enumerate(nb.cells[:first_solution]):
        assert not [o for o in cell.get("outputs", []) if o.output_type == "error"], \
            f"{name} cell {i} fails in the student version"


# ------------------------------------------------------------------ exercises that teach
# The conventions of CONTRIBUTING.md §9 "Exercises", checked on the lessons that follow them.
# (Lessons 06 and 07 are being written to them: add them here when they do.)
CONVENTIONS = NOTEBOOKS  # every lesson follows CONTRIBUTING.md §9's exercise conventions
HEADING = re.compile(r"^### (?:Library e|E)xercise (?P<n>[0-9.]+) — .+ "
                     r"\((?P<pts>\d+) points?\)\s*$", re.M)
DEFINED = re.compile(r"^def (\w+)\(", re.M)


def _graded_code(nb):
    return [c for c in nb.cells if _nbgrader(c).get("grade") and c.cell_type == "code"]


@pytest.mark.parametrize("path", CONVENTIONS, ids=lambda p: p.name)
def test_exercises_follow_the_conventions(path):
    """At least three exercises, each headed with its points; every graded code cell ends with
    hidden tests that open with a rubric."""
    nb, name = _read(path), path.name
    tests = _graded_code(nb)
    assert len(tests) >= 3, f"{name}: needs at least three graded exercises, found {len(tests)}"
    headings = [m for c in nb.cells if c.cell_type == "markdown"
                for m in HEADING.finditer(c.source)]
    points = sorted(float(m["pts"]) for m in headings)
    assert points == sorted(float(_nbgrader(c)["points"]) for c in tests), \
        f"{name}: the exercise headings' points {points} differ from the test cells' points"
    for c in tests:
        gid = _nbgrader(c)["grade_id"]
        hidden = c.source.split("### BEGIN HIDDEN TESTS\n")
        assert len(hidden) == 2 and "### END HIDDEN TESTS" in hidden[1], \
            f"{name} {gid}: the test cell needs a hidden-test region"
        assert hidden[1].startswith("# rubric: "), \
            f"{name} {gid}: the hidden region must open with '# rubric:' lines"


def test_no_exercise_repeats_another():
    """No function is asked for twice in the series (one home per idea)."""
    seen: dict[str, str] = {}
    for path in CONVENTIONS:
        for c in _read(path).cells:
            if _nbgrader(c).get("solution"):
                for fn in DEFINED.findall(c.source):
                    assert fn not in seen, f"{fn} is asked for in {seen[fn]} and in {path.name}"
                    seen[fn] = path.name


# an answer that only calls the library, for exercises whose test needs only the lesson's
# first cell: (lesson, exercise grade id, the cheating answer, the function it names)
CHEATS = [
    ("00_kalman_filter", "ex_steady_gain", "def steady_gain(Q, R):\n"
     "    return kalman.kf_1d(np.zeros((3000, 1)), Q, np.array([R]))[2][-1][0]\n", "kf_1d"),
    ("00_kalman_filter", "ex_fix_jacobian", "def range_bearing_jacobian(x, m):\n"
     "    return kalman.range_bearing_jacobians(x, m)[0]\n", "range_bearing_jacobians"),
    ("01_lie_algebra", "ex_inverse_jacobian", "def inverse_jacobian(T):\n"
     "    return fd_jacobian(lambda d: lie.log_se3(lie.inv_se3(T) @ lie.inv_se3(T @ "
     "lie.exp_se3(d))), np.zeros(6))\n", "fd_jacobian"),
    ("01_lie_algebra", "ex_log_rotation", "def log_rotation(R):\n    return lie.log_so3(R)\n",
     "log_so3"),
    ("02_imu_prediction", "ex_lateral_variance",
     "def lateral_variance(n, v, sigma_v, sigma_w, tau):\n"
     "    u = np.tile([v, 0, 0, 0, 0, 0.0], (n + 1, 1))\n"
     "    W = predict.motion_noise(sigma_v, sigma_w, tau)\n"
     "    return predict.dead_reckoning(u, np.full(n, tau), W=W)[1][-1, 1, 1]\n", "dead_reckoning"),
    ("05_evaluation_and_consistency", "ex_umeyama_se3", "def umeyama_se3(src, dst):\n"
     "    return metrics.umeyama(src, dst)[:2]\n", "umeyama"),
    ("05_evaluation_and_consistency", "ex_anees_band", "def anees_band(dof, runs, p=0.95):\n"
     "    return metrics.nees_band(dof, runs, p)\n", "nees_band"),
    ("05_evaluation_and_consistency", "ex_pose_nees", "def pose_nees(mu, Sigma, T_true):\n"
     "    return float(metrics.nees(mu, Sigma, T_true))\n", "nees"),
]


def _exercise_cells(nb, gid):
    """The lesson's first code cell, then the exercise's own code cells: from its heading to
    its test cell (a given function to debug, the answer, the test)."""
    i = next(k for k, c in enumerate(nb.cells) if _nbgrader(c).get("grade_id") == gid)
    head = max(k for k, c in enumerate(nb.cells[:i])
               if c.cell_type == "markdown" and HEADING.search(c.source))
    end = next(k for k in range(i + 1, len(nb.cells)) if _nbgrader(nb.cells[k]).get("grade"))
    code = [c for c in nb.cells[head + 1:end + 1] if c.cell_type == "code"]
    return _code_cells(nb)[0].source, code, nb.cells[i]


def _run(setup, cells, answer_cell, answer):
    env: dict = {}
    exec(compile(setup, "setup", "exec"), env)
    for c in cells:
        exec(compile(answer if c is answer_cell else c.source, "cell", "exec"), env)


@pytest.mark.parametrize("lesson, gid, cheat, name", CHEATS,
                         ids=[f"{c[0][:2]}-{c[1]}" for c in CHEATS])
def test_an_answer_that_only_calls_the_library_fails(lesson, gid, cheat, name):
    nb = _read(ROOT / "notebooks" / f"{lesson}.ipynb")
    setup, cells, answer_cell = _exercise_cells(nb, gid)
    _run(setup, cells, answer_cell, answer_cell.source)  # the real answer passes
    with pytest.raises(AssertionError, match=rf"^exercise {gid} asks you to implement {name} "
                       r"yourself \(vislam_lib\.[\w.]+ is switched off inside your \w+\)$"):
        _run(setup, cells, answer_cell, cheat)
