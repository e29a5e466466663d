"""nbgrader configuration for the vislam lesson series (written by `vislam nbgrader-source`).

Run nbgrader from this folder:
    nbgrader generate_assignment ASSIGNMENT     # source/ -> release/ (student version)
    nbgrader autograde ASSIGNMENT               # submitted/ -> autograded/ (hidden tests)

Library exercises live in vislam_lib/ next to each notebook. After generate_assignment,
the post-convert hook below replaces their solution regions in release/*/vislam_lib with
stubs (as `vislam release` does); if it cannot, it deletes release/*/vislam_lib so that
no solution is handed out. At autograde time the student's own copies of the modules
that hold exercises are kept (Autograde.exclude_overwriting); all other files are
restored from source/.

The assignments, the lesson notebooks and the modules that hold exercises are read from
nbgrader_lessons.json next to this file, written by the same command.
"""

import glob
import json
import os
import shutil
import sys

c = get_config()  # noqa: F821 (nbgrader provides it)

_ROOT = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(_ROOT, "nbgrader_lessons.json"), encoding="utf-8") as _file:
    _VISLAM = json.load(_file)
_ASSIGNMENTS = _VISLAM["assignments"]  # every folder under source/
_LESSONS = {int(k): v for k, v in _VISLAM["lesson_notebooks"].items()}  # number -> notebook
_FIRST = _ASSIGNMENTS[0] if _ASSIGNMENTS else ""

c.CourseDirectory.root = _ROOT
c.CourseDirectory.course_id = "vislam"
c.Execute.timeout = 300  # s per cell: a lesson's slowest cells take about a minute on a slow
# 2-core machine under load; a stalled cell fails within five minutes, naming the cell
c.Autograde.exclude_overwriting = {a: list(_VISLAM["exercise_modules"]) for a in _ASSIGNMENTS}


def _vislam_stub_release_library(**_):
    """generate_assignment post-convert hook: stub the library exercises in release/."""
    libs = sorted(glob.glob(os.path.join(_ROOT, "release", "*", "vislam_lib")))
    try:
        try:
            from vislam_lib.course import stub_library_dir
        except ImportError:
            sys.path.insert(0, os.path.join(_ROOT, "source", _FIRST))
            from vislam_lib.course import stub_library_dir
        for lib in libs:
            stub_library_dir(lib, _LESSONS)
    except Exception as err:
        for lib in libs:
            shutil.rmtree(lib, ignore_errors=True)
        print(f"vislam: could not stub the library exercises ({err}); removed "
              + ", ".join(libs) + " so that no solution is released", file=sys.stderr)
        raise


c.GenerateAssignment.post_convert_hook = _vislam_stub_release_library


def _vislam_bound_message_waits(**_):
    """Execute's on_notebook_start hook: every wait for a kernel message polls at most 1 s at
    a time (vislam_lib.course.grading.bound_message_waits), so a missed wake-up (widgets,
    jupyter/nbclient#312) cannot idle a cell for its whole timeout."""
    try:
        from vislam_lib.course.grading import bound_message_waits
    except ImportError:
        sys.path.insert(0, os.path.join(_ROOT, "source", _FIRST))
        from vislam_lib.course.grading import bound_message_waits
    bound_message_waits()


c.Execute.on_notebook_start = _vislam_bound_message_waits
