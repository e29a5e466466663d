"""The ``vislam`` command line (also ``python -m vislam_lib``).

Each subcommand is one ``_cmd_*`` function and one ``_add_*`` parser builder; errors in
the user's input are printed as one line and exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _add_execute(sub) -> None:
    p = sub.add_parser("execute", help="re-execute lesson notebooks and store their outputs")
    p.add_argument("notebooks", nargs="+", help="paths of .ipynb files, executed in place")
    p.add_argument("--timeout", type=int, default=900, help="per-cell timeout in seconds")
    p.set_defaults(func=_cmd_execute)


def _cmd_execute(args) -> int:
    from .nbexec import execute_notebook

    for nb in args.notebooks:
        print(f"executing {nb}", flush=True)
        execute_notebook(nb, timeout=args.timeout)
    return 0


_BUILDERS = [_add_execute]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vislam", description="Visual-inertial SLAM with an EKF on SE(3): lessons and tools."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for add in _BUILDERS:
        add(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as err:  # DataError, LieShapeError, ...: the user's input is wrong
        print(f"vislam {args.command}: error: {err}", file=sys.stderr)
        return 2
    except FileNotFoundError as err:
        print(f"vislam {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
