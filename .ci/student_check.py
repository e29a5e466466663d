"""Judge a run of the student version's pytest (called by .ci/student).

usage: student_check.py stubs|solved STATUS OUTPUT_FILE STUDENT_DIR
       student_check.py nbgrader 0 GRADEBOOK COURSE_DIR

stubs:  pytest failed (status 1), every graded test failed, and every failure is either the
        stub of its own exercise or names the library exercise / earlier exercise it needs;
        no other kind of error (a crash, a missing module, a timeout) is allowed.
solved: pytest passed (status 0) with every graded test passing.
nbgrader: nbgrader autograde of the finished lessons gave every test (hidden ones
        included) its full points.
"""

import re
import sys
from pathlib import Path

mode, status, output, student = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
if mode == "nbgrader":  # output is the gradebook: every autograded test at full points
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{output}") as gb:
        short = [f"{a.name}::{g.name} {g.auto_score}/{g.max_score}"
                 for a in gb.assignments
                 for nb in gb.find_submission(a.name, "done").notebooks
                 for g in nb.grades if g.auto_score is not None and g.auto_score < g.max_score]
        n = sum(1 for a in gb.assignments for nb in gb.find_submission(a.name, "done").notebooks
                for g in nb.grades if g.auto_score is not None)
    if short or not n:
        print("student check (nbgrader): tests below full points with the solutions:\n  "
              + "\n  ".join(short or ["(no autograded test at all)"]), file=sys.stderr)
        sys.exit(1)
    print(f"student check (nbgrader): {n} autograded tests (hidden ones included) at full points")
    sys.exit(0)
text = output.read_text(encoding="utf-8", errors="replace")
summary = text.strip().splitlines()[-1] if text.strip() else ""


def fail(msg: str) -> None:
    print(f"student check ({mode}): {msg}\n--- last lines of the run ---", file=sys.stderr)
    print("\n".join(text.splitlines()[-40:]), file=sys.stderr)
    sys.exit(1)


passed = int(m.group(1)) if (m := re.search(r"(\d+) passed", summary)) else 0
failed = int(m.group(1)) if (m := re.search(r"(\d+) failed", summary)) else 0
errors = int(m.group(1)) if (m := re.search(r"(\d+) error", summary)) else 0
if errors:
    fail(f"{errors} collection or setup errors")
if mode == "stubs":
    if status != 1 or failed == 0 or passed != 0:
        fail(f"expected every graded test to fail on the stubs, got status {status}: {summary}")
    heads = re.findall(r"^test `[^`]+` \([^)]*\) in \S+\.ipynb.*$", text, re.M)
    if len(heads) != failed:
        fail(f"{failed} failures but {len(heads)} name their test and lesson")
    bad = [h for h in heads if not re.search(r"NotImplementedError|NameError", h)]
    if bad:
        fail("failures of another kind than an unfinished exercise:\n" + "\n".join(bad))
    print(f"student check (stubs): {failed} graded tests fail, each naming its exercise")
else:
    if status != 0 or failed or not passed:
        fail(f"expected every graded test to pass with the solutions, got status {status}: "
             f"{summary}")
    print(f"student check (solved): {passed} graded tests pass")
