"""The solution markers: nbgrader's regions in notebook cells, and the exercise regions of
library functions, which a release replaces with stubs (``CONTRIBUTING.md`` §9).

Markers are nbgrader's, so that ``nbgrader generate_assignment`` gives the same notebooks:

- Notebook solution cells (``metadata.nbgrader.solution``): the lines between
  ``### BEGIN SOLUTION`` and ``### END SOLUTION`` become ``# YOUR CODE HERE`` /
  ``raise NotImplementedError()`` (``YOUR ANSWER HERE`` in Markdown), indented as the
  BEGIN marker; a solution cell without markers is replaced whole. Test cells
  (``metadata.nbgrader.grade``) lose their ``### BEGIN HIDDEN TESTS`` ...
  ``### END HIDDEN TESTS`` regions, task cells their ``BEGIN MARK SCHEME`` regions
  (see :func:`vislam_lib.course.notebooks.student_notebook`).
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
"""

from __future__ import annotations

import ast
import io
import re
import textwrap
import tokenize
from collections.abc import Callable
from pathlib import Path

from .model import _SKIP_PARTS, LibraryExercise, ReleaseError

__all__ = [
    "CODE_STUB",
    "TEXT_STUB",
    "SOLUTION",
    "HIDDEN_TESTS",
    "MARK_SCHEME",
    "REGIONS",
    "library_exercises",
    "exercise_message",
    "stub_module",
    "stub_library_dir",
]

CODE_STUB = "# YOUR CODE HERE\nraise NotImplementedError()"
TEXT_STUB = "YOUR ANSWER HERE"
# nbgrader's (begin, end) marker pairs of the regions a release removes
SOLUTION = ("BEGIN SOLUTION", "END SOLUTION")
HIDDEN_TESTS = ("BEGIN HIDDEN TESTS", "END HIDDEN TESTS")
MARK_SCHEME = ("BEGIN MARK SCHEME", "END MARK SCHEME")
REGIONS = (SOLUTION, HIDDEN_TESTS, MARK_SCHEME)
_LIB_BEGIN = re.compile(r"^###\s*BEGIN SOLUTION\b(?P<attrs>.*)$")
_LIB_END = re.compile(r"^###\s*END SOLUTION\b")
_ATTR = re.compile(r'\s*(?P<key>\w+)\s*=\s*(?:"(?P<q>[^"]*)"|(?P<bare>[^\s"]+))')
_EXERCISE_ID = re.compile(r"^(?P<lesson>\d+)\.[0-9A-Za-z_]+$")


# ---------------------------------------------------------------------------------------
# notebook cells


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
    if not any(m in text for m in SOLUTION):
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
