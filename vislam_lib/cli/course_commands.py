"""The ``vislam`` commands of the course tooling: ``execute`` (re-run lessons in place),
``release`` (the student version), ``nbgrader-source`` and ``lesson-path``. Each is one
``_cmd_*`` function and one ``_add_*`` parser builder; :mod:`.main` adds them."""

from __future__ import annotations

import sys

from .main import _whole

BUILDERS = []


def _add_execute(sub) -> None:
    p = sub.add_parser("execute", help="re-execute lesson notebooks and store their outputs")
    p.add_argument("notebooks", nargs="+", help="paths of .ipynb files, executed in place")
    p.add_argument("--timeout", type=_whole(1), default=600, help="per-cell timeout in seconds")
    p.set_defaults(func=_cmd_execute)


def _cmd_execute(args) -> int:
    from ..course.execute import ExecutionError, execute_notebook

    for nb in args.notebooks:
        print(f"executing {nb}", flush=True)
        try:
            execute_notebook(nb, timeout=args.timeout)
        except ExecutionError as err:  # a failing or stalled cell: one line, the lesson kept
            print(f"vislam execute: {err}", file=sys.stderr)
            return 1
    return 0


BUILDERS.append(_add_execute)


def _add_release(sub) -> None:
    p = sub.add_parser(
        "release", help="write the student version of the series (solutions removed)",
        description="Write the student version of the whole series to DIR: notebooks with "
        "nbgrader solution regions replaced by '# YOUR CODE HERE' / 'raise "
        "NotImplementedError()', hidden tests removed, outputs cleared; library exercise "
        "functions stubbed with a message naming the exercise; data/, a README listing the "
        "exercises with their points, and a pytest autograder. Refuses a notebook whose "
        "exercise or test cells lack nbgrader metadata.")
    p.add_argument("--out", required=True, help="output folder (new or empty)")
    p.add_argument("--source", default=None,
                   help="project root (default: the repository vislam_lib lives in)")
    p.add_argument("--force", action="store_true", help="replace a previous release in --out")
    p.set_defaults(func=_cmd_release)


def _cmd_release(args) -> int:
    from ..course import release

    s = release(args.out, args.source, force=args.force)
    _warn_kept(args, s.kept)
    n_ex = sum(len(ls.exercises) for ls in s.lessons) + len(s.library)
    print(f"{s.out}: {len(s.lessons)} notebooks, {n_ex} exercises "
          f"({len(s.library)} in the library), {s.points:g} points, {len(s.files)} files")
    return 0


def _warn_kept(args, kept, show: int = 10) -> None:
    """One line on stderr for each file --force kept (not written by an earlier release),
    the first ``show`` of them, then a count."""
    for rel in kept[:show]:
        print(f"vislam {args.command}: warning: kept {rel} (not written by an earlier "
              "release)", file=sys.stderr)
    if len(kept) > show:
        print(f"vislam {args.command}: warning: kept {len(kept) - show} more files not "
              "written by an earlier release", file=sys.stderr)


BUILDERS.append(_add_release)


def _add_nbgrader_source(sub) -> None:
    p = sub.add_parser(
        "nbgrader-source", help="lay the lessons out as nbgrader source/<assignment>/ folders",
        description="Write DIR/source/<lesson>/<lesson>.ipynb for every lesson (one nbgrader "
        "assignment each) with the library and data next to it, and DIR/nbgrader_config.py. "
        "Then, in DIR: nbgrader generate_assignment <lesson>; nbgrader autograde <lesson>.")
    p.add_argument("--out", required=True, help="nbgrader course folder")
    p.add_argument("--assignment", default=None, help="only this lesson (e.g. 01_lie_algebra)")
    p.add_argument("--source", default=None,
                   help="project root (default: the repository vislam_lib lives in)")
    p.add_argument("--force", action="store_true",
                   help="replace existing source/<lesson>/ folders and the vislam config")
    p.set_defaults(func=_cmd_nbgrader_source)


def _cmd_nbgrader_source(args) -> int:
    from ..course import nbgrader_source

    names = nbgrader_source(args.out, args.source, assignment=args.assignment,
                            force=args.force)
    print(f"{args.out}: nbgrader source for {', '.join(names) or 'no lessons'}; next: "
          f"cd {args.out} && nbgrader generate_assignment {names[0] if names else 'LESSON'}")
    return 0


BUILDERS.append(_add_nbgrader_source)


def _add_lesson_path(sub) -> None:
    p = sub.add_parser(
        "lesson-path", help="draw the lesson path: each lesson with one of its figures",
        description="Compose the lessons' stored figures (a code cell tagged 'lesson-path', "
        "else the first PNG) into one picture, in lesson order.")
    p.add_argument("--out", required=True, help="the PNG file to write")
    p.add_argument("--notebooks", default="notebooks", help="folder of the NN_*.ipynb lessons")
    p.set_defaults(func=_cmd_lesson_path)


def _cmd_lesson_path(args) -> int:
    from ..lessons.lesson_path import lesson_path_figure

    fig = lesson_path_figure(args.notebooks, args.out)
    print(f"wrote {args.out} ({len(fig.axes)} lessons)")
    return 0


BUILDERS.append(_add_lesson_path)
