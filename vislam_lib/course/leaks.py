"""The leak check: no solution line of the source may appear in a release.

A release (:func:`vislam_lib.course.student_release.release`) runs :func:`find_leaks` on
every tree it writes and keeps nothing if a line leaked (``CONTRIBUTING.md`` §9).
"""

from __future__ import annotations

import ast
import json
import textwrap
from pathlib import Path

from .markers import (
    CODE_STUB,
    REGIONS,
    TEXT_STUB,
    library_exercises,
)
from .notebooks import read_notebook
from .student_files import student_tests
from .tree import SourceTree, _walk

__all__ = ["secret_lines", "solution_fragments", "find_leaks", "normalized"]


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


def _template_lines() -> set[str]:
    """Lines every release holds: the stubs and the files of the student's tests/."""
    lines = set(CODE_STUB.split("\n")) | set(TEXT_STUB.split("\n"))
    for text in student_tests().values():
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
            for begin, end in REGIONS:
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


_FRAGMENT_MIN = 16  # non-space characters of a solution's code fragment worth looking for
_FRAGMENT_OPS = 3  # calls, operators and subscripts in it: fewer is an idiom, not a solution
_OPS = (ast.Call, ast.BinOp, ast.UnaryOp, ast.Subscript, ast.Compare)
_STATEMENTS = (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Return, ast.Expr)


def normalized(text: str) -> str:
    """``text`` without whitespace and with one kind of quote: how code is compared."""
    return "".join(text.split()).replace('"', "'")


def _ops(node) -> int:
    return sum(isinstance(n, _OPS) for n in ast.walk(node))


def _code_fragments(code: str) -> set[str]:
    """The normalized code of a library solution region: each of its statements and each
    expression in them with at least ``_FRAGMENT_OPS`` operations and ``_FRAGMENT_MIN``
    characters. ``F = adjoint(exp_se3(-tau * u))`` gives the statement and
    ``adjoint(exp_se3(-tau*u))``, which another function may hold inside a longer line;
    ``np.linalg.cholesky(S)`` alone is an idiom, not a solution."""
    try:
        body = ast.parse("def _region():\n" + textwrap.indent(textwrap.dedent(code), "    "))
    except SyntaxError:  # pragma: no cover - a region is checked to be valid Python
        return set()
    out = set()
    for node in ast.walk(body):
        keep = isinstance(node, _STATEMENTS) or isinstance(node, (ast.Call, ast.BinOp))
        if keep and _ops(node) >= _FRAGMENT_OPS:
            text = ast.unparse(node)
            value = getattr(node, "value", None)
            if isinstance(value, ast.Tuple) and value.elts:  # `return a, b`, not `(a, b)`
                text = text[:len(text) - len(ast.unparse(value))] + ", ".join(
                    ast.unparse(e) for e in value.elts)
            out.add(normalized(text))
    return {f for f in out if len(f) >= _FRAGMENT_MIN}


def solution_fragments(tree: SourceTree) -> dict[str, str]:
    """Normalized code fragments of every library exercise's solution -> the exercise and
    where it stands. The release must hold none of them anywhere: not in another function,
    a docstring, a notebook cell or output, the README (``CONTRIBUTING.md`` §9)."""
    out: dict[str, str] = {}
    for p in tree.library:
        if p.suffix != ".py":
            continue
        rel, text = tree.rel(p), p.read_text(encoding="utf-8")
        lines = text.split("\n")
        for ex in library_exercises(text, rel):
            code = "\n".join(lines[ex.line:ex.end_line - 1])
            for frag in _code_fragments(code):
                out.setdefault(frag, f"exercise {ex.ident} ({rel}, {ex.function})")
    return out


def _chunks(path: Path, rel: str, text: str) -> list[tuple[str, str]]:
    """(where, text) pieces of one release file: a notebook's cells and outputs apart."""
    if path.suffix != ".ipynb":
        return [(rel, text)]
    nb = json.loads(text)
    chunks = []
    for i, cell in enumerate(nb.get("cells", [])):
        src = cell.get("source", "")
        chunks.append((f"{rel} cell {i + 1}", "".join(src) if isinstance(src, list) else src))
        for o in cell.get("outputs", []):
            chunks.append((f"{rel} cell {i + 1} output", json.dumps(o, ensure_ascii=False)))
    return chunks


def find_leaks(tree: SourceTree, out) -> list[str]:
    """Where the release tree at ``out`` holds a solution of ``tree``: a secret line
    (checked line by line in every notebook cell and output and every text file), or a
    library solution's code fragment (:func:`solution_fragments`, compared without
    whitespace, anywhere in any text file). Each entry starts with ``<file> cell n`` or
    ``<file>``, then ``, line n`` or ``:``."""
    secret = secret_lines(tree)
    fragments = sorted(solution_fragments(tree).items())
    leaks = []
    for p in _walk(Path(out)):
        rel = p.relative_to(out).as_posix()
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for where, chunk in _chunks(p, rel, text):
            for n, ln in enumerate(chunk.split("\n"), 1):
                if ln.strip() in secret:
                    leaks.append(f"{where}, line {n}: {ln.strip()!r} "
                                 f"(a solution line of {secret[ln.strip()]})")
            flat = normalized(chunk.replace("\\n", "\n") if where.endswith("output")
                              else chunk)
            leaks.extend(f"{where}: holds {frag!r} (the solution of {src})"
                         for frag, src in fragments if frag in flat)
    return leaks
