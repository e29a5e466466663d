"""The ``vislam`` command line: the commands and the jobs they run (the top room)."""

from .main import build_parser, main

__all__ = ["build_parser", "main"]
