"""The data room's errors: every message names the file, the key, what was expected and what
was found (CONTRIBUTING.md §2)."""

from __future__ import annotations

from typing import NoReturn

__all__ = ["DataError", "DataFileNotFound", "fail"]


class DataError(ValueError):
    """A data file or array is malformed. The message names the file, the key,
    what was expected and what was found."""


class DataFileNotFound(DataError, FileNotFoundError):
    """The data file does not exist (both a :class:`DataError` and a ``FileNotFoundError``)."""


def fail(path, key, expected, found) -> NoReturn:
    """Raise the one-line :class:`DataError` ``"{path}: key '{key}': expected ..., found ..."``
    (without the key part when ``key`` is None)."""
    where = f"{path}: key '{key}'" if key else f"{path}"
    raise DataError(f"{where}: expected {expected}, found {found}")
