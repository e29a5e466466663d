"""nbgrader on a real lesson (01, the quickest): `generate_assignment` removes its hidden tests
and rubrics, and `autograde` runs them: a finished lesson gets full points, the stubs none,
an answer that only calls the library loses its exercise, and an answer that passes the
visible test but is wrong near θ = π loses it to the hidden test. The other lessons are
generated and autograded in .ci/student."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from test_release import nbgrader, needs_nbgrader, paste_solutions

from vislam_lib.course import nbgrader_source, read_notebook

ROOT = Path(__file__).resolve().parents[2]
LESSON = "01_lie_algebra"
CHEAT = "def log_rotation(R):\n    return lie.log_so3(R)\n"
NOT_NEAR_PI = '''def log_rotation(R):
    s = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    theta = np.arctan2(np.linalg.norm(s), 0.5 * (np.trace(R) - 1))
    return (1 + theta**2 / 6 if theta < 1e-4 else theta / np.sin(theta)) * s
'''  # right near 0 and in between; near π the skew part has lost the axis


def submit(course, student, answers=None):
    """Hand in the released lesson as ``student``: the solutions pasted back, then the
    cells named in ``answers`` (grade id -> source) replaced."""
    dest = course / "submitted" / student / LESSON
    shutil.copytree(course / "release" / LESSON, dest)
    if answers is None:
        return
    (dest / "notebooks").mkdir()
    shutil.move(dest / f"{LESSON}.ipynb", dest / "notebooks" / f"{LESSON}.ipynb")
    paste_solutions(ROOT, dest)
    shutil.move(dest / "notebooks" / f"{LESSON}.ipynb", dest / f"{LESSON}.ipynb")
    (dest / "notebooks").rmdir()
    path = dest / f"{LESSON}.ipynb"
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        gid = cell["metadata"].get("nbgrader", {}).get("grade_id")
        if gid in answers:
            cell["source"] = answers[gid]
    path.write_text(json.dumps(nb))


@needs_nbgrader
def test_autograde_runs_the_hidden_tests_of_a_real_lesson(tmp_path):
    from nbgrader.api import Gradebook

    course = tmp_path / "course"
    nbgrader_source(course, ROOT, assignment=LESSON)
    res = nbgrader(course, "generate_assignment", LESSON)
    assert res.returncode == 0, res.stdout + res.stderr
    released = "\n".join(c.source for c in read_notebook(course / "release" / LESSON /
                                                         f"{LESSON}.ipynb").cells)
    assert "HIDDEN TESTS" not in released and "# rubric:" not in released
    assert "def log_rotation(R):\n    # YOUR CODE HERE" in released
    submit(course, "stub")
    submit(course, "done", {})
    submit(course, "cheat", {"ex_log_rotation": CHEAT})
    submit(course, "not_near_pi", {"ex_log_rotation": NOT_NEAR_PI})
    res = nbgrader(course, "autograde", LESSON)
    assert res.returncode == 0, res.stdout + res.stderr
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        scores = {s: {g.name: g.auto_score
                      for g in gb.find_submission(LESSON, s).notebooks[0].grades
                      if g.name.startswith("test_")}
                  for s in ("stub", "done", "cheat", "not_near_pi")}
    full = {"test_compose_jacobians": 2, "test_inverse_jacobian": 1, "test_point_jacobian": 2,
            "test_log_rotation": 3}
    assert scores["done"] == full
    assert scores["stub"] == dict.fromkeys(full, 0)
    assert scores["cheat"] == {**full, "test_log_rotation": 0}
    assert scores["not_near_pi"] == {**full, "test_log_rotation": 0}  # only the hidden test fails


def test_the_answer_wrong_near_pi_passes_the_visible_test(tmp_path):
    """So the hidden test is what catches it: the visible test cell alone passes."""
    import numpy as np

    nb = read_notebook(ROOT / "notebooks" / f"{LESSON}.ipynb")
    test = next(c.source for c in nb.cells
                if c.metadata.get("nbgrader", {}).get("grade_id") == "test_log_rotation")
    visible = test.split("### BEGIN HIDDEN TESTS")[0]
    import scipy.linalg

    from vislam_lib.core import lie
    env = {"np": np, "lie": lie, "scipy": scipy}
    exec(NOT_NEAR_PI, env)
    exec(visible, env)
    with pytest.raises(AssertionError):
        exec(test, env)
