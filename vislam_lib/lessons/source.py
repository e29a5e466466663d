"""Show library code in a lesson. (Finite differences live in :mod:`vislam_lib.core.numdiff`.)

>>> src = show_source(max)  # a builtin has no Python source  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
vislam_lib.lessons.source.SourceError: show_source: cannot read the source of max (a builtin...)
"""

from __future__ import annotations

import inspect
import textwrap

__all__ = ["SourceError", "Source", "show_source"]


class SourceError(ValueError):
    """``show_source`` was handed something whose Python source cannot be read."""


class Source:
    """Python source of one or more library objects, shown as a code block.

    In a notebook it renders as Markdown (a ``python`` code block under the object's
    qualified name); its plain-text form is the code itself, so consoles and nbval
    see the code the lesson runs.
    """

    def __init__(self, parts: list[tuple[str, str]]):
        self.parts = parts  # [(qualified name, source), ...]

    def __repr__(self) -> str:
        return "\n\n".join(code.rstrip("\n") for _, code in self.parts)

    def _repr_markdown_(self) -> str:
        blocks = [f"`{name}`\n```python\n{code.rstrip()}\n```" for name, code in self.parts]
        return "\n\n".join(blocks)


def _qualified_name(obj) -> str:
    module = getattr(obj, "__module__", None) or ""
    name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", repr(obj))
    return f"{module}.{name}" if module else name


def show_source(*objs) -> Source:
    """Source of functions/classes/modules ``objs``, for display in a lesson.

    Returns a :class:`Source` (the notebook shows it as a code block). Raises
    :class:`SourceError` when an object has no readable Python source.
    """
    if not objs:
        raise SourceError("show_source: expected at least one function, class or module")
    parts = []
    for obj in objs:
        try:
            code = inspect.getsource(obj)
        except (TypeError, OSError) as err:
            raise SourceError(
                f"show_source: cannot read the source of {getattr(obj, '__name__', obj)!s} "
                "(a builtin or C function?)"
            ) from err
        parts.append((_qualified_name(obj), textwrap.dedent(code)))
    return Source(parts)
