"""The leak check covers the whole release: a library exercise's solution, compared as code
without whitespace, is refused in another function, a docstring, a hint (the README), a
data file or a stored notebook output; idioms shorter than a solution are not leaks."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from vislam_lib.course import ReleaseError, SourceTree, find_leaks, release
from vislam_lib.course.leaks import _code_fragments, solution_fragments

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "release" / "tree"
GEO = '''"""Plane geometry, with one library exercise (lesson 01)."""

import numpy as np


def rotate_x(theta, a, b):
    """The x coordinate of (a, b) rotated by theta."""
    ### BEGIN SOLUTION exercise="01.3" hint="rotate the point"
    return a * np.cos(theta) - b * np.sin(theta)
    ### END SOLUTION
'''
SOLUTION = "a*np.cos(theta)-b*np.sin(theta)"


@pytest.fixture
def geo_tree(tmp_path):
    root = tmp_path / "src"
    shutil.copytree(FIXTURE, root)
    (root / "vislam_lib" / "geo.py").write_text(GEO)
    return root


def test_fragments_are_statements_and_expressions_not_idioms():
    frags = _code_fragments("F = adjoint(exp_se3(-tau * u))\nL = np.linalg.cholesky(S)\n"
                            "return mu @ exp_se3(tau * u), F @ Sigma @ F.T + W")
    assert "adjoint(exp_se3(-tau*u))" in frags and "F=adjoint(exp_se3(-tau*u))" in frags
    assert "returnmu@exp_se3(tau*u),F@Sigma@F.T+W" in frags  # as written, no parentheses
    assert not any("cholesky" in f for f in frags)  # one call: an idiom


def test_the_clean_fixture_release_has_no_leak(geo_tree, tmp_path):
    assert SOLUTION in solution_fragments(SourceTree.scan(geo_tree))
    summary = release(tmp_path / "out", geo_tree)
    assert "vislam_lib/geo.py" in summary.files
    assert "np.cos" not in (tmp_path / "out" / "vislam_lib" / "geo.py").read_text()


@pytest.mark.parametrize("where, path, old, new", [
    ("another function", "vislam_lib/lin.py", "    return 2 * x\n",
     "    return 2 * x\n\n\ndef turn(t, a, b):\n    return (a*np.cos(t),\n"
     "            a  *  np.cos(theta)  -  b*np.sin(theta) + 1)\n"),
    ("a docstring", "vislam_lib/lin.py", '"""2x, no exercise here."""',
     '"""2x; compare ``a * np.cos(theta) - b * np.sin(theta)``."""'),
    ("a hint, in the README", "vislam_lib/geo.py", 'hint="rotate the point"',
     'hint="a * np.cos(theta) - b * np.sin(theta)"'),
    ("a data file", "data/README.md", "", "\nx = a * np.cos(theta) - b * np.sin(theta)\n"),
])
def test_a_solution_pasted_anywhere_is_refused(geo_tree, tmp_path, where, path, old, new):
    f = geo_tree / path
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new, 1) if old else text + new)
    with pytest.raises(ReleaseError, match=r"(?s)would leak.*holds 'a\*np\.cos\(theta\)"
                       r"-b\*np\.sin\(theta\)' \(the solution of exercise 01\.3"):
        release(tmp_path / "out", geo_tree)
    assert not (tmp_path / "out").exists()


def test_a_stored_notebook_output_holding_a_solution_is_found(geo_tree, tmp_path):
    out = tmp_path / "out"
    release(out, geo_tree)
    nb_path = out / "notebooks" / "01_basics.ipynb"
    nb = json.loads(nb_path.read_text())
    cell = next(c for c in nb["cells"] if c["cell_type"] == "code")
    cell["outputs"] = [{"output_type": "stream", "name": "stdout",
                        "text": ["the answer is\n", "a * np.cos(theta) - b * np.sin(theta)\n"]}]
    nb_path.write_text(json.dumps(nb))
    leaks = find_leaks(SourceTree.scan(geo_tree), out)
    assert len(leaks) == 1 and leaks[0].startswith("notebooks/01_basics.ipynb cell ")
    assert "output: holds" in leaks[0] and "exercise 01.3" in leaks[0]
