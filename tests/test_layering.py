"""The library's import rules, checked on the source with ``ast`` (nothing is imported).

vislam_lib is split into rooms; a room may import only the rooms below it:

    core  <-  data  <-  optimum  <-  experiments  <-  lessons  <-  cli (anything)
    course (on its own: imports no other room)

The package's own ``__init__.py`` and ``__main__.py`` are the top, which may import
anything and which anyone may import. Third-party rules: core imports nothing outside
the standard library, numpy, scipy and threadpoolctl; matplotlib, ipywidgets and IPython
are imported only in lessons (cli reaches them only through lessons); gtsam only in
optimum. Every import counts, also those inside functions or ``if TYPE_CHECKING:`` blocks.
"""

from __future__ import annotations

import ast
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "vislam_lib"
SRC = Path(__file__).resolve().parents[1] / PACKAGE
TOP = "top"
ALLOWED_ROOMS = {  # room -> the other rooms it may import
    "core": set(),
    "data": {"core"},
    "optimum": {"core", "data"},
    "experiments": {"core", "data", "optimum"},
    "lessons": {"core", "data", "optimum", "experiments"},
    "course": set(),
    "cli": {"core", "data", "optimum", "experiments", "lessons", "course"},
}
ROOMS = set(ALLOWED_ROOMS)
CORE_THIRD_PARTY = {"numpy", "scipy", "threadpoolctl"}
LESSONS_ONLY = {"matplotlib", "ipywidgets", "IPython"}
OPTIMUM_ONLY = {"gtsam", "gtsam_unstable"}


@dataclass(frozen=True)
class Import:
    """One imported module, as written at ``path:line``; ``target`` is absolute."""

    path: str  # relative to the repository, e.g. vislam_lib/core/lie.py
    line: int
    room: str  # the importing file's room
    target: str  # e.g. vislam_lib.core.lie, numpy.linalg, os

    @property
    def target_room(self) -> str | None:
        """The room of a vislam_lib target (TOP for the package itself), else None."""
        parts = self.target.split(".")
        if parts[0] != PACKAGE:
            return None
        if len(parts) == 1 or parts[1] in ("__init__", "__main__"):
            return TOP
        return parts[1]  # a name that is no room is reported as such

    def where(self) -> str:
        return f"{self.path}:{self.line}"


def room_of(rel: Path) -> str:
    """``vislam_lib/<room>/...`` -> room; the package's own top-level files -> TOP."""
    return rel.parts[1] if len(rel.parts) > 2 else TOP


def module_name(rel: Path) -> list[str]:
    parts = list(rel.with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def imports_in(source: str, rel: Path) -> list[Import]:
    """Every import in ``source`` (the file at ``rel``, relative to the repository),
    relative ones resolved. In ``from vislam_lib import a, b`` a name that is a room
    counts as importing that room (``from .. import lessons``), any other as the top."""
    room = room_of(rel)
    package = module_name(rel)
    if rel.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(ast.parse(source, filename=str(rel))):
        if isinstance(node, ast.Import):
            found += [Import(str(rel), node.lineno, room, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level > len(package):
                    raise AssertionError(f"{rel}:{node.lineno}: relative import beyond "
                                         f"the package ({'.' * node.level}{node.module})")
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if target == PACKAGE:  # from vislam_lib import lessons, __version__
                found += [Import(str(rel), node.lineno, room,
                                 f"{target}.{a.name}" if a.name in ROOMS else target)
                          for a in node.names]
            else:
                found.append(Import(str(rel), node.lineno, room, target))
    return found


def all_imports() -> list[Import]:
    found = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent)
        found += imports_in(path.read_text(encoding="utf-8"), rel)
    return found


IMPORTS = all_imports()


def _report(broken: list[tuple[Import, str]]) -> str:
    return "\n" + "\n".join(f"{imp.where()}: imports {imp.target}: {rule}"
                            for imp, rule in broken)


# ------------------------------------------------------------------ the rules
def room_violations(imports: list[Import]) -> list[tuple[Import, str]]:
    broken = []
    for imp in imports:
        to = imp.target_room
        if to is None or to == imp.room or to == TOP or imp.room == TOP:
            continue
        if to not in ROOMS:
            broken.append((imp, f"vislam_lib has no room {to!r} (rooms: {sorted(ROOMS)})"))
        elif to not in ALLOWED_ROOMS[imp.room]:
            allowed = sorted(ALLOWED_ROOMS[imp.room]) or "no other room"
            broken.append((imp, f"{imp.room} may import {allowed}, not {to}"))
    return broken


def third_party_violations(imports: list[Import]) -> list[tuple[Import, str]]:
    broken = []
    for imp in imports:
        top = imp.target.split(".")[0]
        if top == PACKAGE:
            continue
        if imp.room == "core" and top not in sys.stdlib_module_names | CORE_THIRD_PARTY:
            broken.append((imp, "core may import only the standard library and "
                                f"{sorted(CORE_THIRD_PARTY)}"))
        if top in LESSONS_ONLY and imp.room != "lessons":
            broken.append((imp, f"{top} may be imported only in lessons "
                                "(cli reaches it through lessons)"))
        if top in OPTIMUM_ONLY and imp.room != "optimum":
            broken.append((imp, f"{top} may be imported only in optimum"))
    return broken


@pytest.mark.parametrize("room", sorted(ROOMS | {TOP}))
def test_each_room_imports_only_the_rooms_below_it(room):
    broken = room_violations([imp for imp in IMPORTS if imp.room == room])
    assert not broken, _report(broken)


@pytest.mark.parametrize("room", sorted(ROOMS | {TOP}))
def test_third_party_imports(room):
    broken = third_party_violations([imp for imp in IMPORTS if imp.room == room])
    assert not broken, _report(broken)


def test_every_file_is_in_a_room():
    stray = [str(p.relative_to(SRC.parent)) for p in SRC.rglob("*.py")
             if room_of(p.relative_to(SRC.parent)) not in ROOMS
             and p.name not in ("__init__.py", "__main__.py")]
    assert not stray, f"files outside every room: {stray}"


# ------------------------------------------------------------------ the checker itself
def test_the_scan_sees_the_library():
    """Guards against a vacuous pass: the scan finds the imports we know of, including
    one inside a function (cli/run_job.py imports lessons.figures lazily)."""
    assert {imp.room for imp in IMPORTS} >= ROOMS | {TOP}
    lazy = [imp for imp in IMPORTS if imp.path == f"{PACKAGE}/cli/run_job.py"
            and imp.target == f"{PACKAGE}.lessons.figures"]
    assert lazy, "cli/run_job.py's import of lessons.figures was not found"
    assert any(imp.room == "core" and imp.target == "numpy" for imp in IMPORTS)


RESOLVE_CASES = [  # (file, source, expected targets)
    ("vislam_lib/core/camera.py", "from .lie import hat", ["vislam_lib.core.lie"]),
    ("vislam_lib/core/slam/run.py", "from ..lie import hat\nfrom . import state",
     ["vislam_lib.core.lie", "vislam_lib.core.slam"]),
    ("vislam_lib/core/slam/__init__.py", "from .run import run_slam", ["vislam_lib.core.slam.run"]),
    ("vislam_lib/core/slam/run.py", "from ...lessons import figures", ["vislam_lib.lessons"]),
    ("vislam_lib/core/lie.py", "from .. import lessons, __version__",
     ["vislam_lib.lessons", "vislam_lib"]),
    ("vislam_lib/data/sim.py", "def f():\n    import vislam_lib.experiments.diagnose as d",
     ["vislam_lib.experiments.diagnose"]),
    ("vislam_lib/cli/main.py", "from vislam_lib import course", ["vislam_lib.course"]),
    ("vislam_lib/__main__.py", "from .cli import main", ["vislam_lib.cli"]),
    ("vislam_lib/core/lie.py", "import numpy.linalg as la, os", ["numpy.linalg", "os"]),
]


@pytest.mark.parametrize("path, source, expected", RESOLVE_CASES)
def test_imports_are_resolved(path, source, expected):
    assert [imp.target for imp in imports_in(source, Path(path))] == expected


def test_the_rules_catch_each_kind_of_violation():
    def broken(path, source):
        imps = imports_in(textwrap.dedent(source), Path(path))
        return [f"{imp.where()} {rule}" for imp, rule in
                room_violations(imps) + third_party_violations(imps)]

    assert broken("vislam_lib/core/lie.py", "import numpy\ndef f():\n    from .. import lessons") \
        == ["vislam_lib/core/lie.py:3 core may import no other room, not lessons"]
    assert broken("vislam_lib/data/sim.py", "from ..experiments import diagnose")[0].endswith(
        "data may import ['core'], not experiments")
    assert broken("vislam_lib/course/release.py", "from ..core import lie")
    assert broken("vislam_lib/experiments/diagnose.py", "from ..plot import draw")[0].endswith(
        "vislam_lib has no room 'plot' (rooms: " + str(sorted(ROOMS)) + ")")
    assert broken("vislam_lib/core/lie.py", "import pandas")[0].startswith(
        "vislam_lib/core/lie.py:1 core may import only the standard library")
    assert broken("vislam_lib/cli/main.py", "import matplotlib.pyplot as plt")
    assert broken("vislam_lib/data/sim.py", "from IPython.display import display")
    assert not broken("vislam_lib/lessons/widgets.py",
                      "import ipywidgets\nimport matplotlib\nfrom ..experiments import diagnose")
    assert not broken("vislam_lib/cli/main.py", "from ..lessons import figures\nimport tqdm")
    assert broken("vislam_lib/experiments/x.py", "import gtsam")[0].endswith(
        "gtsam may be imported only in optimum")
    assert broken("vislam_lib/optimum/batch.py", "from ..experiments import montecarlo")
    assert not broken("vislam_lib/optimum/batch.py", "import gtsam\nfrom ..core.slam import run")
    assert not broken("vislam_lib/cli/run_job.py", "from ..optimum import batch_optimum")
    assert not broken("vislam_lib/core/slam/run.py",
                      "from threadpoolctl import threadpool_limits\nfrom scipy.linalg import eigh")
