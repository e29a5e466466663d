"""The data room's one-line errors: every message names the file, the key, what was expected
and what was found (CONTRIBUTING.md §2). The error classes live with the library's others in
``core.errors``."""

from __future__ import annotations

from typing import NoReturn

from ..core.errors import DataError, DataFileNotFound

__all__ = ["DataError", "DataFileNotFound", "fail"]


def fail(path, key, expected, found) -> NoReturn:
    """Raise the one-line :class:`DataError` ``"{path}: key '{key}': expected ..., found ..."``
    (without the key part when ``key`` is None)."""
    where = f"{path}: key '{key}'" if key else f"{path}"
    raise DataError(f"{where}: expected {expected}, found {found}")
