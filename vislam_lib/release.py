"""The student version of the lesson series, and its nbgrader ``source/`` layout.

Markers (nbgrader's, so that ``nbgrader generate_assignment`` gives the same notebooks):

- Notebook solution cells (``metadata.nbgrader.solution``): the lines between
  ``### BEGIN SOLUTION`` and ``### END SOLUTION`` become ``# YOUR CODE HERE`` /
  ``raise NotImplementedError()`` (``YOUR ANSWER HERE`` in Markdown), indented as the
  BEGIN marker; a solution cell without markers is replaced whole. Test cells
  (``metadata.nbgrader.grade``) lose their ``### BEGIN HIDDEN TESTS`` ...
  ``### END HIDDEN TESTS`` regions, task cells their ``BEGIN MARK SCHEME`` regions.
  Outputs, execution counts, ``metadata.widgets`` and cell timing metadata are cleared;
  everything else (``metadata.nbgrader``, tags, cell ids) is kept.
- Library exercises (``vislam_lib/**/*.py``): comment lines inside a function body::

      def dpi_dq(q):
          \"\"\"...\"\"\"
          ### BEGIN SOLUTION exercise="02.1" hint="the 4x4 Jacobian dπ/dq; mind the 1/q₃"
          ...
          ### END SOLUTION

  ``exercise`` is required, ``NN.K`` with ``NN`` the lesson number; ``hint`` says what
  to implement (defaults to "implement <function>"). Comment lines starting with ``###``
  right after the BEGIN line continue its attributes (to stay within the line length).
  The region becomes ``# YOUR CODE HERE`` and ``raise NotImplementedError("exercise
  02.1 (lesson 02, 02_camera.ipynb): implement dpi_dq in vislam_lib/camera.py: <hint>.
  Code that calls dpi_dq stops here until you do.")``. This is the "clear message"
  fallback: a later lesson that calls an unfinished library exercise stops at the call
  with a message that says which exercise to do; no reference result is shipped.

Everything is deterministic: sorted traversal, fixed JSON formatting, no timestamps.
"""

from __future__ import annotations

import ast
import io
import json
import re
import shutil
import subprocess
import textwrap
import tokenize
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "ReleaseError",
    "CODE_STUB",
    "TEXT_STUB",
    "LibraryExercise",
    "NotebookExercise",
    "GradeTest",
    "Lesson",
    "SourceTree",
    "metadata_problems",
    "check_nbgrader_metadata",
    "student_notebook",
    "library_exercises",
    "stub_module",
    "stub_library_dir",
    "release",
    "nbgrader_source",
    "secret_lines",
    "find_leaks",
    "read_notebook",
    "notebook_text",
    "lesson_of",
    "exercise_message",
    "ReleaseSummary",
]

CODE_STUB = "# YOUR CODE HERE\nraise NotImplementedError()"
TEXT_STUB = "YOUR ANSWER HERE"
_BEGIN_SOLUTION, _END_SOLUTION = "BEGIN SOLUTION", "END SOLUTION"
_BEGIN_HIDDEN, _END_HIDDEN = "BEGIN HIDDEN TESTS", "END HIDDEN TESTS"
_BEGIN_MARK, _END_MARK = "BEGIN MARK SCHEME", "END MARK SCHEME"
_LIB_BEGIN = re.compile(r"^###\s*BEGIN SOLUTION\b(?P<attrs>.*)$")
_LIB_END = re.compile(r"^###\s*END SOLUTION\b")
_ATTR = re.compile(r'\s*(?P<key>\w+)\s*=\s*(?:"(?P<q>[^"]*)"|(?P<bare>[^\s"]+))')
_EXERCISE_ID = re.compile(r"^(?P<lesson>\d+)\.[0-9A-Za-z_]+$")
_RELEASE_MARK = ".vislam-release"
_CONFIG_HEADER = '"""nbgrader configuration for the vislam lesson series'
# folders of the source tree the release reads
_NOTEBOOKS, _LIBRARY, _DATA = "notebooks", "vislam_lib", "data"
_SKIP_PARTS = {"__pycache__", ".ipynb_checkpoints", ".pytest_cache", ".ruff_cache"}


class ReleaseError(ValueError):
    """The source cannot be released: a marker or nbgrader metadata is wrong. The message
    names the file, the cell or line, what was expected and what was found."""


# ---------------------------------------------------------------------------------------
# what the series contains


@dataclass(frozen=True)
class LibraryExercise:
    """A solution region in a library function: ``ident`` "02.1", ``lesson`` 2, ``path``
    (relative, posix), qualified ``function`` name, ``hint``, 1-based BEGIN ``line``."""

    ident: str
    lesson: int
    path: str
    function: str
    hint: str
    line: int
    end_line: int
    indent: str


@dataclass(frozen=True)
class NotebookExercise:
    """A solution cell: its ``grade_id``, notebook (relative path), 0-based cell index,
    cell type and a one-line title taken from the Markdown cell before it."""

    ident: str
    lesson: int | None
    notebook: str
    cell: int
    cell_type: str
    title: str
    graded: bool  # the solution cell is itself a grade cell (manually graded answer)
    source: str = ""


@dataclass(frozen=True)
class GradeTest:
    """A test cell: ``grade_id``, ``points``, notebook, 0-based cell index, and the
    ``grade_id`` of the solution cell before it (``None`` if there is none)."""

    ident: str
    points: float
    notebook: str
    cell: int
    exercise: str | None
    source: str


@dataclass
class Lesson:
    """One lesson notebook: number (from its name), title, exercises and tests."""

    number: int | None
    notebook: str
    title: str
    exercises: list[NotebookExercise] = field(default_factory=list)
    tests: list[GradeTest] = field(default_factory=list)
    library: list[LibraryExercise] = field(default_factory=list)

    @property
    def points(self) -> float:
        return sum(t.points for t in self.tests)


def _lesson_number(name: str) -> int | None:
    m = re.match(r"(\d+)", Path(name).name)
    return int(m.group(1)) if m else None


def _fmt_points(p) -> str:
    return f"{p:g}"


# ---------------------------------------------------------------------------------------
# notebooks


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
        has_sol = _has(src, _BEGIN_SOLUTION) or _has(src, _END_SOLUTION)
        has_hidden = _has(src, _BEGIN_HIDDEN) or _has(src, _END_HIDDEN)
        has_mark = _has(src, _BEGIN_MARK) or _has(src, _END_MARK)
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


def _replace_regions(source: str, begin: str, end: str, stub: list[str] | None,
                     keep: bool, where: str) -> tuple[str, bool]:
    """nbgrader's region rule: a line containing ``begin`` opens a region, one containing
    ``end`` closes it; the region becomes ``stub`` (indented as the BEGIN line), or its
    content without the markers when ``keep``. Returns (new source, found a region)."""
    out: list[str] = []
    inside = found = False
    for n, line in enumerate(source.split("\n"), 1):
        if begin in line:
            if inside:
                raise ReleaseError(f"{where}, line {n}: nested {begin!r} (the region opened "
                                   "before is not closed)")
            inside = found = True
            if not keep and stub is not None:
                indent = re.match(r"\s*", line).group(0)
                out.extend(indent + s for s in stub)
        elif end in line:
            if not inside:
                raise ReleaseError(f"{where}, line {n}: {end!r} without a {begin!r} before it")
            inside = False
        elif not inside or keep:
            out.append(line)
    if inside:
        raise ReleaseError(f"{where}: {begin!r} is never closed by {end!r}")
    return "\n".join(out), found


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
        cell.source, replaced = _replace_regions(cell.source, _BEGIN_SOLUTION, _END_SOLUTION,
                                                 stub, keep, where)
        if meta.get("solution") and not replaced and not keep:
            cell.source = "\n".join(stub)
        cell.source, _ = _replace_regions(cell.source, _BEGIN_HIDDEN, _END_HIDDEN, None,
                                          False, where)
        cell.source, _ = _replace_regions(cell.source, _BEGIN_MARK, _END_MARK, None,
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


def lesson_of(nb, relpath: str) -> Lesson:
    """Exercises and tests of one notebook (``relpath``: its path in the tree, posix)."""
    lesson = Lesson(_lesson_number(relpath), relpath, _title(nb, Path(relpath).stem))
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


# ---------------------------------------------------------------------------------------
# library modules


def _comment_lines(text: str, where: str) -> dict[int, str]:
    """1-based line -> comment text, for lines that hold nothing but a comment."""
    out: dict[int, str] = {}
    try:
        tokens = list(tokenize.generate_tokens(io.StringIO(text).readline))
    except (tokenize.TokenError, SyntaxError) as err:
        raise ReleaseError(f"{where}: cannot tokenize ({err})") from err
    lines = text.split("\n")
    for tok in tokens:
        if tok.type == tokenize.COMMENT:
            row, col = tok.start
            if not lines[row - 1][:col].strip():
                out[row] = tok.string
    return out


def _parse_attrs(text: str, where: str) -> dict[str, str]:
    attrs: dict[str, str] = {}
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _ATTR.match(text, pos)
        if not m:
            raise ReleaseError(f"{where}: cannot read the marker attributes {text[pos:]!r} "
                               '(expected key="value" pairs: exercise="02.1" hint="...")')
        key = m.group("key")
        if key not in ("exercise", "hint"):
            raise ReleaseError(f"{where}: unknown marker attribute {key!r} "
                               "(known: exercise, hint)")
        attrs[key] = m.group("q") if m.group("q") is not None else m.group("bare")
        pos = m.end()
        while pos < len(text) and text[pos].isspace():
            pos += 1
    return attrs


def _functions(tree) -> list[tuple[int, int, int, str]]:
    """(first line, last line, column, qualified name) of every function in ``tree``."""
    out = []

    def walk(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                out.append((child.lineno, child.end_lineno, child.col_offset, name))
                walk(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(tree, "")
    return out


def library_exercises(text: str, relpath: str) -> list[LibraryExercise]:
    """The exercise regions of one library module (``relpath``: e.g. vislam_lib/camera.py).

    Raises :class:`ReleaseError` for unclosed or nested regions, a region outside a
    function, an empty region, or a missing/ill-formed ``exercise`` id.
    """
    if _BEGIN_SOLUTION not in text and _END_SOLUTION not in text:
        return []  # fast path: tokenizing every module is what a release spends its time on
    comments = _comment_lines(text, relpath)
    marks = []
    for row in sorted(comments):
        c = comments[row]
        if _LIB_BEGIN.match(c):
            marks.append(("begin", row))
        elif _LIB_END.match(c):
            marks.append(("end", row))
    if not marks:
        return []
    try:
        tree = ast.parse(text)
    except SyntaxError as err:
        raise ReleaseError(f"{relpath}, line {err.lineno}: not valid Python ({err.msg})") from err
    funcs = _functions(tree)
    lines = text.split("\n")
    out = []
    open_row = None
    for kind, row in marks:
        where = f"{relpath}, line {row}"
        if kind == "begin":
            if open_row is not None:
                raise ReleaseError(f"{where}: nested '### BEGIN SOLUTION' (the region opened "
                                   f"at line {open_row} is not closed)")
            open_row = row
            continue
        if open_row is None:
            raise ReleaseError(f"{where}: '### END SOLUTION' without a BEGIN before it")
        begin, end = open_row, row
        open_row = None
        header = _LIB_BEGIN.match(comments[begin]).group("attrs")
        r = begin + 1
        while r < end and r in comments and comments[r].startswith("###"):
            header += " " + comments[r].lstrip("#").strip()
            r += 1
        attrs = _parse_attrs(header, f"{relpath}, line {begin}")
        ident = attrs.get("exercise")
        if not ident:
            raise ReleaseError(f"{relpath}, line {begin}: a library solution region needs an "
                               'exercise id: ### BEGIN SOLUTION exercise="02.1" hint="..."')
        m = _EXERCISE_ID.match(ident)
        if not m:
            raise ReleaseError(f"{relpath}, line {begin}: exercise id {ident!r} must look like "
                               '"02.1" (lesson number, a dot, the exercise)')
        code = [k for k in range(begin + 1, end)
                if k not in comments and lines[k - 1].strip()]
        if not code:
            raise ReleaseError(f"{relpath}, lines {begin}-{end}: the solution region is empty")
        inside = [f for f in funcs if f[0] < code[0] <= f[1]]
        if not inside:
            raise ReleaseError(f"{relpath}, line {begin}: a library solution region must be "
                               "inside a function body (a stub at module level would break "
                               "every import of the module)")
        first, last, col, name = max(inside, key=lambda f: f[0])
        indent = re.match(r"\s*", lines[begin - 1]).group(0)
        if code[-1] > last or len(indent) <= col:
            raise ReleaseError(f"{relpath}, lines {begin}-{end}: the region must lie within "
                               f"the body of {name}()")
        hint = " ".join((attrs.get("hint") or f"implement {name.split('.')[-1]}").split())
        hint = hint.rstrip(".")
        out.append(LibraryExercise(ident, int(m.group("lesson")), relpath, name, hint,
                                   begin, end, indent))
    if open_row is not None:
        raise ReleaseError(f"{relpath}, line {open_row}: '### BEGIN SOLUTION' is never closed "
                           "by '### END SOLUTION'")
    return out


def _py_literal(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def exercise_message(ex: LibraryExercise, notebook: str | None = None) -> str:
    """The NotImplementedError message of a stubbed library exercise."""
    short = ex.function.split(".")[-1]
    where = f"lesson {ex.lesson:02d}" + (f", {notebook}" if notebook else "")
    return (f"exercise {ex.ident} ({where}): implement {ex.function} in {ex.path}: "
            f"{ex.hint}. Code that calls {short} stops here until you do.")


def _stub_lines(ex: LibraryExercise, notebook: str | None) -> list[str]:
    msg = exercise_message(ex, notebook)
    chunks = textwrap.wrap(msg, 64, drop_whitespace=False, break_long_words=False,
                           break_on_hyphens=False) or [msg]
    ind = ex.indent
    return ([f"{ind}# YOUR CODE HERE", f"{ind}raise NotImplementedError("]
            + [f"{ind}    {_py_literal(c)}" for c in chunks] + [f"{ind})"])


def stub_module(text: str, relpath: str, notebooks: dict[int, str] | None = None,
                solved: Callable[[str], bool] | None = None) -> str:
    """The student version of one library module's source ``text``.

    ``notebooks`` maps a lesson number to its notebook name (for the message);
    ``solved(exercise_id)`` true keeps that region's code (markers removed).
    """
    exercises = library_exercises(text, relpath)
    if not exercises:
        return text
    lines = text.split("\n")
    out: list[str] = []
    pos = 1
    for ex in exercises:
        out.extend(lines[pos - 1: ex.line - 1])
        if solved is not None and solved(ex.ident):
            comments = _comment_lines(text, relpath)
            body = range(ex.line + 1, ex.end_line)
            skip = set()
            for k in body:  # the attribute continuation lines of the marker
                if k in comments and comments[k].startswith("###"):
                    skip.add(k)
                else:
                    break
            out.extend(lines[k - 1] for k in body if k not in skip)
        else:
            out.extend(_stub_lines(ex, (notebooks or {}).get(ex.lesson)))
        pos = ex.end_line + 1
    out.extend(lines[pos - 1:])
    new = "\n".join(out)
    try:
        ast.parse(new)
    except SyntaxError as err:  # pragma: no cover - guarded by the checks above
        raise ReleaseError(f"{relpath}: the stubbed module is not valid Python at line "
                           f"{err.lineno} ({err.msg})") from err
    return new


def stub_library_dir(lib_dir, notebooks: dict[int, str] | None = None) -> list[str]:
    """Stub, in place, every ``*.py`` under ``lib_dir`` that has exercise regions (the
    nbgrader post-convert hook uses this on ``release/*/vislam_lib``). Idempotent.
    Returns the relative paths changed."""
    lib_dir = Path(lib_dir)
    changed = []
    for path in sorted(lib_dir.rglob("*.py")):
        if _SKIP_PARTS & set(path.relative_to(lib_dir).parts):
            continue
        text = path.read_text(encoding="utf-8")
        rel = f"{lib_dir.name}/{path.relative_to(lib_dir).as_posix()}"
        new = stub_module(text, rel, notebooks)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(rel)
    return changed


# ---------------------------------------------------------------------------------------
# the source tree


def _default_root() -> Path:
    return Path(__file__).resolve().parents[1]


def _walk(base: Path) -> list[Path]:
    """Files under ``base``, sorted, without caches and hidden files."""
    if not base.is_dir():
        return []
    out = []
    for p in sorted(base.rglob("*")):
        rel = p.relative_to(base).parts
        if p.is_file() and not (_SKIP_PARTS & set(rel)) and not any(
                part.startswith(".") for part in rel) and p.suffix != ".pyc":
            out.append(p)
    return out


def _data_files(root: Path) -> list[Path]:
    """data/ files that belong to the series: those git does not ignore (tracked or not
    yet added) when the tree is a git work tree, else all but generated ``*.npz``."""
    base = root / _DATA
    if not base.is_dir():
        return []
    try:
        res = subprocess.run(
            ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others",
             "--exclude-standard", "--", _DATA],
            capture_output=True, text=True, check=True, timeout=60)
        inside = subprocess.run(["git", "-C", str(root), "rev-parse", "--show-prefix"],
                                capture_output=True, text=True, check=True, timeout=60)
        use_git = inside.stdout.strip() == ""  # root is the top of its work tree
    except (OSError, subprocess.SubprocessError):
        use_git = False
    if use_git:
        files = [root / f for f in res.stdout.split("\0") if f]
        return sorted(p for p in files if p.is_file() and not (_SKIP_PARTS & set(p.parts)))
    return [p for p in _walk(base) if p.suffix != ".npz"]


@dataclass
class SourceTree:
    """The instructor's project: lesson notebooks, library, data."""

    root: Path
    notebooks: list[Path]
    library: list[Path]
    data: list[Path]
    other_notebook_files: list[Path]

    @classmethod
    def scan(cls, root=None) -> SourceTree:
        """Scan ``root`` (default: the repository this package lives in)."""
        root = Path(root).resolve() if root is not None else _default_root()
        if not (root / _NOTEBOOKS).is_dir() or not (root / _LIBRARY).is_dir():
            raise ReleaseError(f"{root}: not a vislam source tree (expected folders "
                               f"{_NOTEBOOKS}/ and {_LIBRARY}/; pass --source ROOT)")
        nb_files = _walk(root / _NOTEBOOKS)
        return cls(
            root,
            [p for p in nb_files if p.suffix == ".ipynb"],
            _walk(root / _LIBRARY),
            _data_files(root),
            [p for p in nb_files if p.suffix != ".ipynb"],
        )

    def rel(self, p: Path) -> str:
        return p.relative_to(self.root).as_posix()

    def lesson_notebooks(self) -> dict[int, str]:
        """Lesson number -> notebook file name (the first one, if several share it)."""
        out: dict[int, str] = {}
        for p in self.notebooks:
            n = _lesson_number(p.name)
            if n is not None and n not in out:
                out[n] = p.name
        return out

    def read(self):
        """(notebooks by relpath, lessons, library exercises): checks every marker and
        every notebook's nbgrader metadata, raising one :class:`ReleaseError` listing
        every notebook that fails."""
        nbs, lessons, errors = {}, [], []
        for p in self.notebooks:
            rel = self.rel(p)
            nb = read_notebook(p)
            problems = metadata_problems(nb)
            if problems:
                errors.append(f"{rel}:\n" + "\n".join(f"  - {x}" for x in problems))
                continue
            nbs[rel] = nb
            lessons.append(lesson_of(nb, rel))
        if errors:
            raise ReleaseError("nbgrader metadata is missing or wrong; fix these cells "
                               "(see DESIGN §6 / the instructor README):\n" + "\n".join(errors))
        lib = []
        for p in self.library:
            if p.suffix == ".py":
                lib.extend(library_exercises(p.read_text(encoding="utf-8"), self.rel(p)))
        by_number = {ls.number: ls for ls in lessons if ls.number is not None}
        for ex in lib:
            if ex.lesson in by_number:
                by_number[ex.lesson].library.append(ex)
        return nbs, lessons, lib


# ---------------------------------------------------------------------------------------
# leaks


def _region_split(text: str, begin: str, end: str) -> tuple[list[str], list[str]]:
    inside, outside, state = [], [], False
    for line in text.split("\n"):
        if begin in line:
            state = True
        elif end in line:
            state = False
        elif state:
            inside.append(line)
        else:
            outside.append(line)
    return inside, outside


def _runner_text() -> str:
    """The autograder runner shipped as the student tree's tests/grading.py: the source
    of :mod:`vislam_lib.exercise` of this package (not of the tree being released)."""
    return Path(__file__).with_name("exercise.py").read_text(encoding="utf-8")


def _template_lines() -> set[str]:
    lines = set(CODE_STUB.split("\n")) | set(TEXT_STUB.split("\n"))
    for text in (_STUDENT_TEST, _STUDENT_CONFTEST, _runner_text()):
        lines |= {ln.strip() for ln in text.split("\n")}
    return {ln.strip() for ln in lines}


_QUOTE_MIN = 20  # non-space characters of a library solution line a lesson must not quote


def secret_lines(tree: SourceTree) -> dict[str, str]:
    """Stripped solution lines of the source -> where they are. A release must contain
    none of them.

    A line inside a notebook's solution / hidden-test / mark-scheme region is secret
    unless it also occurs outside every region (in a notebook, the library or the
    release's templates). A line inside a library exercise region is secret unless it
    occurs in library code outside the regions: a lesson that quotes it verbatim (at least
    20 non-space characters) would hand out the solution, and is reported.
    """
    lib_secret: dict[str, str] = {}
    nb_secret: dict[str, str] = {}
    public_lib: set[str] = set(_template_lines())
    public_nb: set[str] = set()
    for p in tree.library:
        if p.suffix != ".py":
            continue
        rel, text = tree.rel(p), p.read_text(encoding="utf-8")
        inside: set[int] = set()
        markers: set[int] = set()
        for ex in library_exercises(text, rel):
            inside |= set(range(ex.line + 1, ex.end_line))
            markers |= {ex.line, ex.end_line}
        for n, ln in enumerate(text.split("\n"), 1):
            if n in inside and ln.strip():
                lib_secret.setdefault(ln.strip(), f"{rel}, line {n}")
            elif n not in markers:
                public_lib.add(ln.strip())
    for p in tree.notebooks:
        for i, cell in enumerate(read_notebook(p).cells):
            rest = cell.source
            for begin, end in ((_BEGIN_SOLUTION, _END_SOLUTION), (_BEGIN_HIDDEN, _END_HIDDEN),
                               (_BEGIN_MARK, _END_MARK)):
                inside_lines, outside = _region_split(rest, begin, end)
                for ln in inside_lines:
                    if ln.strip():
                        nb_secret.setdefault(ln.strip(), f"{tree.rel(p)} cell {i + 1}")
                rest = "\n".join(outside)
            public_nb |= {ln.strip() for ln in rest.split("\n")}
    secret = {k: v for k, v in nb_secret.items() if k not in public_lib and k not in public_nb}
    for k, v in lib_secret.items():
        if k not in public_lib and (k not in public_nb or len("".join(k.split())) >= _QUOTE_MIN):
            secret.setdefault(k, v)
    return secret


def find_leaks(tree: SourceTree, out) -> list[str]:
    """Lines of the release tree at ``out`` that are secret lines of ``tree`` (checked
    line by line in every notebook cell and output, and every text file)."""
    secret = secret_lines(tree)
    leaks = []
    for p in _walk(Path(out)):
        rel = p.relative_to(out).as_posix()
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        if p.suffix == ".ipynb":
            nb = json.loads(text)
            chunks = []
            for i, cell in enumerate(nb.get("cells", [])):
                src = cell.get("source", "")
                chunks.append((f"{rel} cell {i + 1}", "".join(src) if isinstance(src, list)
                               else src))
                for o in cell.get("outputs", []):
                    chunks.append((f"{rel} cell {i + 1} output", json.dumps(o)))
        else:
            chunks = [(rel, text)]
        for where, chunk in chunks:
            for n, ln in enumerate(chunk.split("\n"), 1):
                if ln.strip() in secret:
                    leaks.append(f"{where}, line {n}: {ln.strip()!r} "
                                 f"(a solution line of {secret[ln.strip()]})")
    return leaks


# ---------------------------------------------------------------------------------------
# the student tree


_STUDENT_CONFTEST = '''\
"""Make the tests (and the lesson kernels they start) use this tree's vislam_lib."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
'''

_STUDENT_TEST = '''\
"""The autograder: every graded test cell of every lesson is one test.

Run `pytest` in this folder (or `pytest -k 02` for one lesson). Each lesson notebook is
executed once, top to bottom, errors allowed; a test fails when its test cell raised,
and the message names the exercise, its points, the cell to complete and the first
earlier error (for example a library function you have not implemented yet).
The instructor grades with more (hidden) tests: passing here is necessary, not sufficient.
"""

import os
from pathlib import Path

import nbformat
import pytest

from grading import grade_cells, run_notebook  # tests/grading.py

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
TIMEOUT = int(os.environ.get("VISLAM_CELL_TIMEOUT", "600"))
CASES = [(nb, cell) for nb in NOTEBOOKS for cell in grade_cells(nbformat.read(nb, 4))]


@pytest.fixture(scope="session")
def runs():
    return {}


@pytest.mark.parametrize(
    "notebook, cell", CASES, ids=[f"{nb.stem}::{cell.grade_id}" for nb, cell in CASES]
)
def test_exercise(notebook, cell, runs):
    if cell.manual:
        pytest.skip(f"`{cell.grade_id}` ({cell.points:g} points) is a written answer: "
                    "your instructor grades it by hand")
    if notebook not in runs:
        runs[notebook] = run_notebook(notebook, root=ROOT, timeout=TIMEOUT)
    failure = runs[notebook].failure(cell)
    if failure:
        pytest.fail(failure, pytrace=False)
'''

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
        '[tool.setuptools]\npackages = ["vislam_lib"]\n\n'
        "[tool.pytest.ini_options]\n"
        'testpaths = ["tests"]\n'
        'addopts = "-p no:cacheprovider -rf"\n'
        'filterwarnings = ["ignore::DeprecationWarning:jupyter_client.*"]\n'
    )


def _student_readme(lessons: list[Lesson], lib: list[LibraryExercise],
                    notebooks: dict[int, str], has_data_readme: bool) -> str:
    total = sum(ls.points for ls in lessons)
    n_ex = sum(len(ls.exercises) for ls in lessons) + len(lib)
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
            out += ["Notebook exercises:", "",
                    "| cell | exercise | what to do | tested by (points) |", "|---|---|---|---|"]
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
                out.append(f"| {ex.cell + 1} | `{ex.ident}` ({kind}) | {ex.title or '—'} | "
                           f"{tested or '—'} |")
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
        "pytest -k 01                  # one lesson (any part of the notebook name)",
        "```",
        "",
        "Each test is one graded test cell, named `<notebook>::<grade_id>`. Before you start,",
        "every test fails; a failure message names the test, its points, the exercise cell",
        "or library function to complete, and the first earlier error in the notebook. When",
        "all your exercises are done, `pytest` passes. Your instructor grades with more",
        "(hidden) tests, so also check your results against the lesson's text.",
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


def _md_cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell (``|`` escaped, one line)."""
    return " ".join(text.split()).replace("|", "\\|")


def _mentions(source: str, names) -> bool:
    return any(re.search(rf"\b{re.escape(n)}\b", source) for n in names)


def _defined_names(lesson: Lesson, ex: NotebookExercise) -> list[str]:
    """Names a solution cell defines (``def f``, ``class C``, ``x =`` at its top level)."""
    found = re.findall(r"^(?:def|class)\s+(\w+)|^(\w+)\s*=", ex.source, flags=re.M)
    return [a or b for a, b in found]


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


@dataclass
class ReleaseSummary:
    """What :func:`release` wrote: the tree, its lessons and library exercises."""

    out: Path
    lessons: list[Lesson]
    library: list[LibraryExercise]
    files: list[str]

    @property
    def points(self) -> float:
        return sum(ls.points for ls in self.lessons)


def _check_out(tree: SourceTree, out: Path) -> None:
    for name in ("", _NOTEBOOKS, _LIBRARY, _DATA, "tests"):
        base = (tree.root / name).resolve()
        if name == "":
            if out == base or base.is_relative_to(out):
                raise ReleaseError(f"--out {out}: would overwrite the source tree {base}")
        elif out == base or out.is_relative_to(base):
            raise ReleaseError(f"--out {out}: must not be inside the source's {name}/ folder")


def _prepare_out(out: Path, force: bool, marker: str) -> None:
    if out.exists() and not out.is_dir():
        raise ReleaseError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ReleaseError(f"--out {out}: folder is not empty (use --force to replace a "
                               "previous release)")
        if not (out / marker).is_file():
            raise ReleaseError(f"--out {out}: not empty and not a previous release (no "
                               f"{marker} file); refusing to delete it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def release(out, source=None, *, force: bool = False,
            solved: Callable[[str], bool] | None = None) -> ReleaseSummary:
    """Write the student version of the series to folder ``out``.

    ``source``: the project root (default: the repository this package lives in).
    ``force``: replace ``out`` if it holds a previous release. ``solved(exercise_id)``
    (notebook grade_id or library exercise id) keeps that exercise's solution: for
    tests that need a student who has done some exercises. Raises :class:`ReleaseError`
    (nothing written) if any notebook's nbgrader metadata or any marker is wrong, and
    after writing if a solution line leaked (it cannot, unless this code is wrong).
    """
    tree = SourceTree.scan(source)
    out = Path(out).resolve()
    _check_out(tree, out)
    nbs, lessons, lib = tree.read()
    notebooks = tree.lesson_notebooks()
    files: dict[str, bytes] = {}
    for rel, nb in nbs.items():
        files[rel] = notebook_text(student_notebook(nb, rel, solved)).encode("utf-8")
    for p in tree.library:
        rel = tree.rel(p)
        if p.suffix == ".py":
            text = stub_module(p.read_text(encoding="utf-8"), rel, notebooks, solved)
            files[rel] = text.encode("utf-8")
        else:
            files[rel] = p.read_bytes()
    for p in tree.data + tree.other_notebook_files:
        files[tree.rel(p)] = p.read_bytes()
    for p in sorted(tree.root.glob("LICENSE*")):
        if p.is_file():
            files[p.name] = p.read_bytes()
    files["README.md"] = _student_readme(lessons, lib, notebooks,
                                         (tree.root / _DATA / "README.md").is_file()
                                         ).encode("utf-8")
    files["pyproject.toml"] = _student_pyproject(tree.root).encode("utf-8")
    files["tests/conftest.py"] = _STUDENT_CONFTEST.encode("utf-8")
    files["tests/test_exercises.py"] = _STUDENT_TEST.encode("utf-8")
    files["tests/grading.py"] = _runner_text().encode("utf-8")
    files[_RELEASE_MARK] = b"student release of the vislam lesson series (vislam release)\n"
    _prepare_out(out, force, _RELEASE_MARK)
    for rel in sorted(files):
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(files[rel])
    if solved is None:
        leaks = find_leaks(tree, out)
        if leaks:
            shutil.rmtree(out)
            raise ReleaseError("solution lines would leak into the release (nothing kept):\n"
                               + "\n".join(f"  - {x}" for x in leaks[:20]))
    return ReleaseSummary(out, lessons, lib, sorted(files))


# ---------------------------------------------------------------------------------------
# nbgrader


def _nbgrader_config(assignments: list[str], exclude: list[str],
                     notebooks: dict[int, str]) -> str:
    ex = "".join(f"    {json.dumps(a)}: {json.dumps(exclude)},\n" for a in assignments)
    lessons = ", ".join(f"{k}: {json.dumps(v)}" for k, v in sorted(notebooks.items()))
    first = json.dumps(assignments[0]) if assignments else '""'
    return f'''{_CONFIG_HEADER} (written by `vislam nbgrader-source`).

Run nbgrader from this folder:
    nbgrader generate_assignment ASSIGNMENT     # source/ -> release/ (student version)
    nbgrader autograde ASSIGNMENT               # submitted/ -> autograded/ (hidden tests)

Library exercises live in vislam_lib/ next to each notebook. After generate_assignment,
the post-convert hook below replaces their solution regions in release/*/vislam_lib with
stubs (as `vislam release` does); if it cannot, it deletes release/*/vislam_lib so that
no solution is handed out. At autograde time the student's own copies of the modules
that hold exercises are kept (Autograde.exclude_overwriting); all other files are
restored from source/.
"""

import glob
import os
import shutil
import sys

c = get_config()  # noqa: F821 (nbgrader provides it)

_ROOT = os.path.dirname(os.path.abspath(__file__))
_LESSONS = {{{lessons}}}

c.CourseDirectory.root = _ROOT
c.CourseDirectory.course_id = "vislam"
c.Execute.timeout = 600
c.Autograde.exclude_overwriting = {{
{ex}}}


def _vislam_stub_release_library(**_):
    """generate_assignment post-convert hook: stub the library exercises in release/."""
    libs = sorted(glob.glob(os.path.join(_ROOT, "release", "*", "vislam_lib")))
    try:
        try:
            from vislam_lib.release import stub_library_dir
        except ImportError:
            sys.path.insert(0, os.path.join(_ROOT, "source", {first}))
            from vislam_lib.release import stub_library_dir
        for lib in libs:
            stub_library_dir(lib, _LESSONS)
    except Exception as err:
        for lib in libs:
            shutil.rmtree(lib, ignore_errors=True)
        print(f"vislam: could not stub the library exercises ({{err}}); removed "
              + ", ".join(libs) + " so that no solution is released", file=sys.stderr)
        raise


c.GenerateAssignment.post_convert_hook = _vislam_stub_release_library
'''


def nbgrader_source(out, source=None, *, assignment: str | None = None,
                    force: bool = False) -> list[str]:
    """Lay the source notebooks out in nbgrader's ``source/<assignment>/`` layout under
    ``out``: one assignment per lesson notebook (``source/01_lie_algebra/
    01_lie_algebra.ipynb``), each with the instructor library ``vislam_lib/`` and the
    ``data/`` next to it, plus ``out/nbgrader_config.py``. Returns the assignment names.

    ``assignment``: only that lesson. ``force``: replace existing ``source/<assignment>``
    folders and a config written by this command (gradebook, release/, submitted/ are
    left alone).
    """
    tree = SourceTree.scan(source)
    out = Path(out).resolve()
    _check_out(tree, out)
    nbs, lessons, lib = tree.read()
    names = [Path(rel).stem for rel in nbs]
    if assignment is not None:
        if assignment not in names:
            raise ReleaseError(f"--assignment {assignment!r}: no such lesson (found: "
                               f"{', '.join(names) or 'none'})")
        names = [assignment]
    exclude = sorted({ex.path for ex in lib})
    config = out / "nbgrader_config.py"
    if config.is_file() and not config.read_text(encoding="utf-8").startswith(_CONFIG_HEADER) \
            and not force:
        raise ReleaseError(f"{config}: exists and was not written by vislam (use --force to "
                           "replace it)")
    for name in names:
        dest = out / "source" / name
        if dest.exists():
            if not force:
                raise ReleaseError(f"{dest}: exists (use --force to replace it)")
            shutil.rmtree(dest)
    notebooks = tree.lesson_notebooks()
    by_stem = {Path(rel).stem: rel for rel in nbs}
    for name in names:
        dest = out / "source" / name
        dest.mkdir(parents=True)
        shutil.copyfile(tree.root / by_stem[name], dest / f"{name}.ipynb")
        for p in tree.library + tree.data + tree.other_notebook_files:
            rel = tree.rel(p)
            if rel.startswith(_NOTEBOOKS + "/"):
                rel = rel[len(_NOTEBOOKS) + 1:]
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(p, target)
    all_names = sorted({*names, *(p.name for p in (out / "source").iterdir() if p.is_dir())})
    config.write_text(_nbgrader_config(all_names, exclude, notebooks), encoding="utf-8")
    return names
