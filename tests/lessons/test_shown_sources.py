"""Every source a lesson shows (``show_source(...)``) calls only public names of the library: a
student can look up whatever the shown code uses. The shown objects are found in each lesson's
code cells and resolved with the lesson's own imports (nothing else of it is run)."""

import ast
import inspect
import json
import re
import textwrap
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("[0-9][0-9]_*.ipynb"))
PRIVATE = re.compile(r"(?<![\w.])_[A-Za-z]\w*")


def _code_cells(path: Path) -> list[str]:
    cells = json.loads(path.read_text())["cells"]
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]


def _shown(path: Path) -> list:
    """The objects the lesson passes to ``show_source``, resolved by its top-level imports."""
    ns: dict = {}
    exprs = []
    for src in _code_cells(path):
        try:
            tree = ast.parse(src)
        except SyntaxError:  # IPython magics: a lesson's imports never use them
            continue
        for node in tree.body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                exec(compile(ast.Module([node], []), str(path), "exec"), ns)  # noqa: S102
        exprs += [arg for node in ast.walk(tree) if isinstance(node, ast.Call)
                  and getattr(node.func, "id", None) == "show_source" for arg in node.args]
    return [eval(compile(ast.Expression(e), str(path), "eval"), ns) for e in exprs]  # noqa: S307


def _private_names(obj) -> set[str]:
    """The private names the code of ``obj`` uses or its docstrings cite (in double
    backquotes or a :func: / :class: role)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(obj)))
    docs = [ast.get_docstring(n) or "" for n in ast.walk(tree)
            if isinstance(n, ast.FunctionDef | ast.ClassDef)]
    names = set(re.findall(r"(?:``|:func:`~?|:class:`~?)\.?(_[A-Za-z]\w*)", "\n".join(docs)))
    names |= {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
              and not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"))}
    return {n for n in names if PRIVATE.fullmatch(n) and not n.startswith("__")}


def test_every_lesson_shows_some_source():
    assert len(NOTEBOOKS) >= 8
    assert sum(bool(_shown(p)) for p in NOTEBOOKS) >= 7


def test_a_private_helper_is_found():
    def shown():  # a stand-in for a shown function that calls a private helper
        return _private_names(shown)

    def documented():
        """Like ``_shown`` and :func:`_code_cells`."""
    assert _private_names(shown) == {"_private_names"}
    assert _private_names(documented) == {"_shown", "_code_cells"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem[:2])
def test_shown_sources_use_only_public_names(path):
    bad = {getattr(o, "__qualname__", str(o)): sorted(_private_names(o)) for o in _shown(path)}
    assert not {k: v for k, v in bad.items() if v}, f"{path.name} shows private names"
