"""The nbgrader course layout: :func:`nbgrader_source` writes ``source/<lesson>/`` folders
and the course's ``nbgrader_config.py`` (``CONTRIBUTING.md`` §9).

The config is ``templates/nbgrader_config.py``, copied verbatim; the values it needs (the
assignments, the lesson notebooks by number, the library modules that hold exercises)
are written beside it to ``nbgrader_lessons.json``, which it reads when nbgrader runs.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from .model import _NOTEBOOKS, ReleaseError
from .student_files import template_text
from .student_release import _check_out
from .tree import SourceTree

__all__ = ["nbgrader_source"]

_CONFIG = "nbgrader_config.py"
_CONFIG_VALUES = "nbgrader_lessons.json"
# the first line of templates/nbgrader_config.py: a config that starts so is ours (--force)
_CONFIG_HEADER = '"""nbgrader configuration for the vislam lesson series'


def _config_values(assignments: list[str], exclude: list[str],
                   notebooks: dict[int, str]) -> str:
    """The JSON that ``templates/nbgrader_config.py`` reads: every assignment, the library
    modules that hold exercises (autograde keeps the student's copies), and lesson
    number -> notebook file name (for the stubs' messages)."""
    values = {
        "assignments": assignments,
        "exercise_modules": exclude,
        "lesson_notebooks": {str(k): v for k, v in sorted(notebooks.items())},
    }
    return json.dumps(values, indent=2, ensure_ascii=False) + "\n"


def nbgrader_source(out, source=None, *, assignment: str | None = None,
                    force: bool = False) -> list[str]:
    """Lay the source notebooks out in nbgrader's ``source/<assignment>/`` layout under
    ``out``: one assignment per lesson notebook (``source/01_lie_algebra/
    01_lie_algebra.ipynb``), each with the instructor library ``vislam_lib/`` and the
    ``data/`` next to it, plus ``out/nbgrader_config.py`` and the values it reads,
    ``out/nbgrader_lessons.json``. Returns the assignment names.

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
    config = out / _CONFIG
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
    (out / _CONFIG_VALUES).write_text(_config_values(all_names, exclude, notebooks),
                                      encoding="utf-8")
    config.write_text(template_text(_CONFIG), encoding="utf-8")
    return names
