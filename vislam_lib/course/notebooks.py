"""Lesson notebooks: reading and writing them, checking their nbgrader metadata, the
student version of a notebook, and the exercises and tests a notebook holds.

The nbgrader conventions of the lessons are in ``CONTRIBUTING.md`` §9. Outputs,
execution counts, ``metadata.widgets`` and cell timing metadata are cleared in the
student version; everything else (``metadata.nbgrader``, tags, cell ids) is kept.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

from .markers import (
    CODE_STUB,
    HIDDEN_TESTS,
    MARK_SCHEME,
    SOLUTION,
    TEXT_STUB,
    _replace_regions,
)
from .model import (
    GradeTest,
    LessonNotebook,
    NotebookExercise,
    ReleaseError,
    _lesson_number,
    _md_cell,
)

__all__ = [
    "read_notebook",
    "notebook_text",
    "metadata_problems",
    "check_nbgrader_metadata",
    "student_notebook",
    "lesson_of",
]


def read_notebook(path):
    """Read a notebook (nbformat 4) without validation side effects: no cell ids are
    invented at random (missing ids in a 4.5+ notebook get ids derived from the index)."""
    import nbformat

    text = Path(path).read_text(encoding="utf-8")
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as err:
        raise ReleaseError(f"{path}: not a notebook (invalid JSON: {err})") from err
    if raw.get("nbformat") != 4:
        raise ReleaseError(f"{path}: expected an nbformat 4 notebook, found "
                           f"nbformat {raw.get('nbformat')!r}")
    nb = nbformat.v4.reads(text)
    if nb.get("nbformat_minor", 0) >= 5:
        for i, cell in enumerate(nb.cells):
            cell.setdefault("id", f"cell-{i}")
    return nb


def notebook_text(nb) -> str:
    """The on-disk JSON of ``nb`` (nbformat's layout: indent 1, sorted keys) + newline."""
    import nbformat

    return nbformat.v4.writes(nb) + "\n"


def _nbg(cell) -> dict | None:
    meta = cell.get("metadata", {}).get("nbgrader")
    return meta if isinstance(meta, dict) else None


def _has(source: str, marker: str) -> bool:
    return any(marker in line for line in source.split("\n"))


def _cell_label(i: int, cell) -> str:
    first = next((ln.strip() for ln in cell.source.split("\n") if ln.strip()), "")
    if len(first) > 60:
        first = first[:59] + "…"
    return f"cell {i + 1} ({cell.cell_type}, {first!r})"


def metadata_problems(nb) -> list[str]:
    """Every problem with the nbgrader metadata of notebook ``nb``, one string each.

    Checked (nbgrader schema 3): a cell with a solution or hidden-test region, or marked
    solution/grade, carries ``metadata.nbgrader`` with ``solution``, ``grade``,
    ``grade_id``, ``locked``, ``schema_version`` (= 3) and, on grade cells, ``points``
    (a number >= 0); regions only in cells of the matching kind; Markdown answers are
    both solution and grade cells; grade ids are unique; each code exercise is followed
    by at least one test cell.
    """
    problems: list[str] = []
    seen: dict[str, int] = {}
    pending: list[tuple[int, str]] = []  # code solution cells not yet followed by a test
    for i, cell in enumerate(nb.cells):
        src = cell.get("source", "")
        has_sol = any(_has(src, m) for m in SOLUTION)
        has_hidden = any(_has(src, m) for m in HIDDEN_TESTS)
        has_mark = any(_has(src, m) for m in MARK_SCHEME)
        meta = _nbg(cell)
        where = _cell_label(i, cell)
        if meta is None:
            if "nbgrader" in cell.get("metadata", {}):
                problems.append(f"{where}: metadata.nbgrader must be a dict")
            elif has_sol or has_hidden or has_mark:
                kind = ("a solution region" if has_sol else
                        "a hidden-test region" if has_hidden else "a mark-scheme region")
                problems.append(f"{where}: has {kind} but no metadata.nbgrader (expected e.g. "
                                '{"solution": true, "grade": false, "grade_id": "...", '
                                '"locked": false, "schema_version": 3})')
            continue
        missing = [k for k in ("solution", "grade", "grade_id", "locked", "schema_version")
                   if k not in meta]
        if meta.get("grade") and "points" not in meta:
            missing.append("points")
        if missing:
            problems.append(f"{where}: metadata.nbgrader lacks {', '.join(missing)}")
        for key in ("solution", "grade", "locked", "task"):
            if key in meta and not isinstance(meta[key], bool):
                problems.append(f"{where}: metadata.nbgrader.{key} must be true or false, "
                                f"found {meta[key]!r}")
        if "schema_version" in meta and meta["schema_version"] != 3:
            problems.append(f"{where}: metadata.nbgrader.schema_version must be 3, found "
                            f"{meta['schema_version']!r}")
        gid = meta.get("grade_id")
        if "grade_id" in meta and (not isinstance(gid, str) or not gid or re.search(r"\s", gid)):
            problems.append(f"{where}: metadata.nbgrader.grade_id must be a non-empty string "
                            f"without spaces, found {gid!r}")
        if meta.get("grade") and "points" in meta:
            pts = meta["points"]
            if isinstance(pts, bool) or not isinstance(pts, (int, float)) or not pts >= 0:
                problems.append(f"{where}: metadata.nbgrader.points must be a number >= 0, "
                                f"found {pts!r}")
        solution, grade = bool(meta.get("solution")), bool(meta.get("grade"))
        task = bool(meta.get("task"))
        if has_sol and not solution:
            problems.append(f"{where}: has a solution region but metadata.nbgrader.solution "
                            "is not true")
        if has_hidden and not grade:
            problems.append(f"{where}: has a hidden-test region but metadata.nbgrader.grade "
                            "is not true")
        if has_mark and not task:
            problems.append(f"{where}: has a mark-scheme region but metadata.nbgrader.task "
                            "is not true")
        if task and cell.cell_type != "markdown":
            problems.append(f"{where}: task cells must be Markdown")
        if cell.cell_type == "markdown" and not task and solution != grade:
            problems.append(f"{where}: a Markdown answer cell must be both solution and grade "
                            f"(found solution={solution}, grade={grade})")
        if (solution or grade or meta.get("locked") or task) and isinstance(gid, str) and gid:
            if gid in seen:
                problems.append(f"{where}: grade_id {gid!r} is already used by cell "
                                f"{seen[gid] + 1}")
            else:
                seen[gid] = i
        if grade:
            pending.clear()
        elif solution and cell.cell_type == "code":
            pending.append((i, gid if isinstance(gid, str) else "?"))
    for i, gid in pending:
        problems.append(f"{_cell_label(i, nb.cells[i])}: exercise {gid!r} has no test cell "
                        "(metadata.nbgrader.grade) after it")
    return problems


def check_nbgrader_metadata(nb, name: str = "notebook") -> None:
    """Raise :class:`ReleaseError` listing every problem :func:`metadata_problems` finds
    in notebook ``nb`` (``name`` is used in the message)."""
    problems = metadata_problems(nb)
    if problems:
        lines = "\n".join(f"  - {p}" for p in problems)
        raise ReleaseError(f"{name}: nbgrader metadata is missing or wrong "
                           f"({len(problems)} problem{'s' if len(problems) > 1 else ''}):\n"
                           f"{lines}")


def student_notebook(nb, name: str = "notebook",
                     solved: Callable[[str], bool] | None = None):
    """The student version of notebook ``nb`` (a new NotebookNode; ``nb`` is unchanged).

    ``solved(grade_id)`` true keeps that solution cell's answer (markers removed): used
    to build a tree in which some exercises are done. Raises :class:`ReleaseError` if
    the nbgrader metadata is wrong.
    """
    import copy

    check_nbgrader_metadata(nb, name)
    nb = copy.deepcopy(nb)
    nb.metadata.pop("widgets", None)
    for i, cell in enumerate(nb.cells):
        where = f"{name}: {_cell_label(i, cell)}"
        meta = _nbg(cell) or {}
        keep = bool(meta.get("solution")) and solved is not None and solved(meta["grade_id"])
        stub = CODE_STUB.split("\n") if cell.cell_type == "code" else TEXT_STUB.split("\n")
        cell.source, replaced = _replace_regions(cell.source, *SOLUTION,
                                                 stub, keep, where)
        if meta.get("solution") and not replaced and not keep:
            cell.source = "\n".join(stub)
        cell.source, _ = _replace_regions(cell.source, *HIDDEN_TESTS, None,
                                          False, where)
        cell.source, _ = _replace_regions(cell.source, *MARK_SCHEME, None,
                                          False, where)
        cell.metadata.pop("execution", None)
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    return nb


def _title(nb, default: str) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.split("\n"):
                if line.startswith("#"):
                    return line.lstrip("#").strip()
    return default


def _prompt_before(nb, index: int) -> str:
    """First heading (or line) of the Markdown cell just before cell ``index``."""
    for j in range(index - 1, -1, -1):
        cell = nb.cells[j]
        if cell.cell_type != "markdown":
            if _nbg(cell) and (_nbg(cell).get("grade") or _nbg(cell).get("solution")):
                break
            continue
        lines = [ln.strip() for ln in cell.source.split("\n") if ln.strip()]
        heads = [ln for ln in lines if ln.startswith("#")]
        text = (heads[-1] if heads else lines[0] if lines else "").lstrip("#").strip()
        text = _md_cell(text)
        return text if len(text) <= 90 else text[:89] + "…"
    return ""


def lesson_of(nb, relpath: str) -> LessonNotebook:
    """Exercises and tests of one notebook (``relpath``: its path in the tree, posix)."""
    lesson = LessonNotebook(_lesson_number(relpath), relpath, _title(nb, Path(relpath).stem))
    last: str | None = None
    for i, cell in enumerate(nb.cells):
        meta = _nbg(cell) or {}
        if meta.get("solution"):
            last = meta.get("grade_id")
            lesson.exercises.append(NotebookExercise(
                last, lesson.number, relpath, i, cell.cell_type, _prompt_before(nb, i),
                bool(meta.get("grade")), cell.source))
        if meta.get("grade"):
            lesson.tests.append(GradeTest(meta.get("grade_id"), meta.get("points", 0),
                                          relpath, i, last, cell.source))
    return lesson
