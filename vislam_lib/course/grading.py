"""Shipped verbatim as tests/grading.py of the student version: stdlib, nbformat, nbclient only.

Runs a lesson's graded test cells and explains each failure to a student. The student
version of the series (``vislam release``) checks a student's work with ``pytest``:
every nbgrader test cell (``metadata.nbgrader.grade``) of every lesson is one test. A
notebook is executed once, top to bottom, with errors allowed (as nbgrader's autograder
does), and each test cell then passes or fails with a message that names the exercise,
its points, the cell to complete, and the first earlier error that explains it (for
example a library function of an earlier lesson that is still a stub, whose
``NotImplementedError`` names the exercise, the file and what to implement). It imports
nothing of ``vislam_lib``: the tests must run whatever state the student's library is in.

>>> import nbformat
>>> nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x = 1")])
>>> nb.cells[0].metadata["nbgrader"] = {"grade": True, "grade_id": "t1", "points": 2,
...     "solution": False, "locked": True, "schema_version": 3}
>>> [(c.index, c.grade_id, c.points) for c in grade_cells(nb)]
[(0, 't1', 2)]
"""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "GradeCell",
    "SolutionCell",
    "CellError",
    "NotebookRun",
    "grade_cells",
    "solution_cells",
    "run_notebook",
    "execute_cells",
    "exercise_title",
    "without_widgets",
    "bound_message_waits",
    "WIDGET_STUB",
    "POLL_INTERVAL",
]

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
# a cell that builds a live widget: ipywidgets' interact family, or a lesson's *_explorer(...)
_WIDGET_CALL = re.compile(r"\b(interact|interactive|interact_manual|interactive_output)\s*\(|"
                          r"\w+_explorer\s*\(")
WIDGET_STUB = "# a widget: not run when grading (run the lesson in JupyterLab to use it)"
#: s per cell when a lesson is run for grading: its slowest cells take about a minute on a
#: slow 2-core machine under load; a stalled cell still fails, naming the cell
CELL_TIMEOUT = 300
_HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*$", re.M)


def _nbgrader(cell) -> dict:
    meta = cell.get("metadata", {}).get("nbgrader")
    return meta if isinstance(meta, dict) else {}


def _first_line(source: str, width: int = 70) -> str:
    for line in source.splitlines():
        line = line.strip()
        if line:
            return line if len(line) <= width else line[: width - 1] + "…"
    return ""


@dataclass(frozen=True)
class GradeCell:
    """One nbgrader test cell: ``index`` (0-based cell index), ``grade_id``, ``points``;
    ``manual`` for a Markdown answer that the instructor grades by hand."""

    index: int
    grade_id: str
    points: float
    source: str
    manual: bool = False


@dataclass(frozen=True)
class SolutionCell:
    """One nbgrader solution cell (where the student writes): index, grade_id, cell type."""

    index: int
    grade_id: str
    cell_type: str
    source: str


@dataclass(frozen=True)
class CellError:
    """The error a cell raised when executed: exception name, message, traceback text."""

    ename: str
    evalue: str
    traceback: str


def _marked(nb, flag: str):
    """(index, grade_id, cell, nbgrader metadata) of the cells whose ``flag`` is true."""
    for i, cell in enumerate(nb["cells"]):
        meta = _nbgrader(cell)
        if meta.get(flag):
            yield i, str(meta.get("grade_id", f"cell-{i + 1}")), cell, meta


def grade_cells(nb) -> list[GradeCell]:
    """The test cells of notebook ``nb`` (``metadata.nbgrader.grade`` true), in order."""
    return [GradeCell(i, gid, meta.get("points", 0), cell["source"], cell["cell_type"] != "code")
            for i, gid, cell, meta in _marked(nb, "grade")]


def solution_cells(nb) -> list[SolutionCell]:
    """The solution cells of notebook ``nb`` (``metadata.nbgrader.solution`` true), in order."""
    return [SolutionCell(i, gid, cell["cell_type"], cell["source"])
            for i, gid, cell, _ in _marked(nb, "solution")]


def without_widgets(nb) -> int:
    """Replace the source of every cell that builds a live widget by :data:`WIDGET_STUB`, in
    place; returns how many. Graded runs need no widget, and a widget's comm messages can
    leave the kernel and the client waiting for each other (a run that stalls until the cell
    timeout): without them nothing in a graded run waits on a comm."""
    n = 0
    for cell in nb.cells:
        if cell.cell_type == "code" and _WIDGET_CALL.search(cell.source):
            cell.source, n = WIDGET_STUB, n + 1
    return n


POLL_INTERVAL = 1.0  # s: the longest a client waits on one poll of a kernel channel


def bound_message_waits(interval: float = POLL_INTERVAL) -> None:
    """Make every wait of an asyncio kernel client (nbclient, so ``vislam execute``, this
    grader and nbgrader) for one channel message poll at most ``interval`` s at a time,
    retrying until the caller's own deadline. Idempotent; changes no result.

    Why: nbclient waits for a cell's reply with one ``shell_channel.get_msg(timeout=<the
    whole cell timeout>)`` and for its outputs with ``iopub_channel.get_msg(timeout=None)``.
    If a poll misses the wake-up of a message that has arrived (jupyter/nbclient#312, with
    widgets, and jupyter/nbconvert#2029), it returns only when its timeout fires: the run
    sits idle for the whole cell timeout, then goes on without an error. With bounded
    polls, each wait ends within ``interval`` s and the next poll reads a message already
    queued at once (pyzmq checks the socket's events before it waits), so such a missed
    wake-up costs at most ``interval`` s. A kernel that truly never answers still meets
    the cell timeout, and the run fails naming the cell."""
    from queue import Empty
    from time import monotonic

    from jupyter_client.channels import AsyncZMQSocketChannel

    if getattr(AsyncZMQSocketChannel.get_msg, "_vislam_bounded", False):
        return
    unbounded = AsyncZMQSocketChannel.get_msg

    async def get_msg(self, timeout: float | None = None):
        deadline = None if timeout is None else monotonic() + timeout
        while True:
            left = interval if deadline is None else max(0.0, deadline - monotonic())
            try:
                return await unbounded(self, timeout=min(interval, left))
            except Empty:
                if deadline is not None and monotonic() >= deadline:
                    raise

    get_msg._vislam_bounded = True
    get_msg.__doc__ = unbounded.__doc__
    AsyncZMQSocketChannel.get_msg = get_msg


def exercise_title(nb, index: int) -> str:
    """The heading of the Markdown section that cell ``index`` stands in (what JupyterLab's
    table of contents shows), e.g. ``Exercise 2 — the update (3 points)``; "" if none."""
    for cell in reversed(nb.cells[:index + 1]):
        if cell.cell_type == "markdown":
            found = _HEADING.findall(cell.source)
            if found:
                return found[-1].strip("# ")
    return ""


def execute_cells(nb, cwd, *, root=None, timeout: int = CELL_TIMEOUT,
                  kernel_name: str = "python3"):
    """Execute notebook ``nb`` (a NotebookNode, modified in place) in folder ``cwd``.

    Errors are allowed: every cell runs; ``timeout`` bounds each cell (s). ``root`` (a
    folder) is put first on the kernel's ``PYTHONPATH`` so that ``import vislam_lib`` finds
    the library of that tree, not an installed copy. Returns ``(errors, aborted)``:
    ``errors`` maps a cell index to its :class:`CellError`; ``aborted`` is ``None`` or
    ``(index, message)`` when the run stopped (a cell timed out or the kernel died).
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    bound_message_waits()
    env = dict(os.environ)
    if root is not None:
        parts = [str(Path(root).resolve())]
        if env.get("PYTHONPATH"):
            parts.append(env["PYTHONPATH"])
        env["PYTHONPATH"] = os.pathsep.join(parts)
    client = NotebookClient(
        nb,
        timeout=timeout,
        kernel_name=kernel_name,
        allow_errors=True,
        record_timing=False,
        resources={"metadata": {"path": str(Path(cwd).resolve())}},
    )
    aborted = None
    try:
        # the kernel's own stderr (ipykernel's "running over TCP" warning) is noise here
        client.execute(env=env, stderr=subprocess.DEVNULL)
    except (CellTimeoutError, DeadKernelError, RuntimeError) as err:
        # the cell that was running is the first code cell without outputs after the last ran
        last = max((i for i, c in enumerate(nb.cells)
                    if c.cell_type == "code" and c.get("execution_count")), default=-1)
        nxt = next((i for i, c in enumerate(nb.cells) if i > last and c.cell_type == "code"),
                   last)
        aborted = (nxt, f"{type(err).__name__}: {_first_line(str(err), 200)}")
    errors = {}
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error":
                tb = _ANSI.sub("", "\n".join(out.get("traceback", [])))
                errors[i] = CellError(out.get("ename", "Error"), out.get("evalue", ""), tb)
                break
    return errors, aborted


@dataclass
class NotebookRun:
    """A lesson executed once; :meth:`failure` explains why one of its test cells failed."""

    path: Path
    nb: object
    errors: dict
    aborted: tuple | None

    def _label(self, index: int) -> str:
        """A cell as the student finds it: its grade id and first line, in its section."""
        cell = self.nb.cells[index]
        meta = _nbgrader(cell)
        name = f"`{meta['grade_id']}`" if meta.get("grade_id") else "the cell"
        title = exercise_title(self.nb, index)
        where = f" under “{title}”" if title else ""
        return f"{name} ({_first_line(cell.source)!r}){where}"

    def _exercise_before(self, index: int) -> SolutionCell | None:
        before = [s for s in solution_cells(self.nb) if s.index < index]
        return before[-1] if before else None

    def failure(self, test: GradeCell) -> str | None:
        """``None`` if test cell ``test`` ran without error, else a message for the student."""
        i = test.index
        pts = f"{test.points:g} point{'s' if test.points != 1 else ''}"
        title = exercise_title(self.nb, i)
        head = f"test `{test.grade_id}` ({pts}) in {self.path.name}" + \
            (f", “{title}”," if title else "")
        if self.aborted is not None and self.aborted[0] <= i and i not in self.errors:
            return (f"{head} did not run: the notebook stopped at {self._label(self.aborted[0])}"
                    f" with {self.aborted[1]}")
        err = self.errors.get(i)
        if err is None:
            return None
        lines = [f"{head} failed: {err.ename}: {_first_line(err.evalue, 400) or '(no message)'}"]
        earlier = [j for j in sorted(self.errors) if j < i]
        exercise = self._exercise_before(i)
        stub = err.ename == "NotImplementedError"
        if stub and err.evalue.strip():
            lines.append("  -> it calls a library function that is still a stub: the message "
                         "above says which exercise to do.")
        elif stub and exercise:
            lines.append("  -> the code it tests is still the stub: complete "
                         f"{self._label(exercise.index)} (replace `# YOUR CODE HERE` / "
                         "`raise NotImplementedError()`).")
        elif earlier:
            j = exercise.index if exercise and exercise.index in self.errors else earlier[0]
            first = self.errors[j]
            which = "the exercise cell" if exercise and j == exercise.index else \
                "an earlier cell"
            lines.append(f"  -> {which} failed first: {self._label(j)} raised "
                         f"{first.ename}: {_first_line(first.evalue, 400) or '(no message)'}")
            if first.ename == "NotImplementedError" and not first.evalue.strip():
                lines.append("     complete that cell (replace `# YOUR CODE HERE` / "
                             "`raise NotImplementedError()`), then run the notebook again.")
        elif exercise is not None:
            lines.append(f"  -> check your answer in {self._label(exercise.index)}.")
        if not stub:
            tail = [t for t in err.traceback.splitlines() if t.strip()][-6:]
            if tail:
                lines.append("  traceback (last lines):")
                lines.extend("    " + t for t in tail)
        return "\n".join(lines)


def run_notebook(path, *, root=None, timeout: int = CELL_TIMEOUT, upto: int | None = None,
                 widgets: bool = False) -> NotebookRun:
    """Execute the notebook at ``path`` in its folder (first ``upto`` cells if given), each
    cell within ``timeout`` s; cells that build a live widget are not run unless ``widgets``.

    ``root``: the tree whose ``vislam_lib`` the kernel imports (see :func:`execute_cells`).
    """
    import nbformat

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    if upto is not None:
        nb.cells = nb.cells[:upto]
    if not widgets:
        without_widgets(nb)
    errors, aborted = execute_cells(nb, path.parent, root=root, timeout=timeout)
    return NotebookRun(path, nb, errors, aborted)
