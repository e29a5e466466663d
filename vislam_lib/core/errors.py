"""The library's errors, in one place: each message says what was expected and what was found.

Every error of the user's input is an :class:`InputError` (a ``ValueError``), so a caller
(the command line, a lesson) can catch them all at once; the subclasses say which room
refused the input. A filter that cannot go on raises :class:`FilterHealthError`.

>>> issubclass(DataFileNotFound, InputError) and issubclass(DataFileNotFound, FileNotFoundError)
True
"""

__all__ = ["InputError", "LieShapeError", "MetricsError", "DataError", "DataFileNotFound",
           "TrajectoryFileError", "FilterHealthError"]


class InputError(ValueError):
    """An argument handed to the library is malformed (shape, sign, non-finite value)."""


class LieShapeError(InputError):
    """An array handed to a Lie-group function has the wrong shape, or is no rigid transform."""


class MetricsError(InputError):
    """Input to a metric is malformed (shapes, lengths, degenerate data, Σ not PD)."""


class DataError(InputError):
    """A data file or array is malformed. The message names the file, the key,
    what was expected and what was found."""


class DataFileNotFound(DataError, FileNotFoundError):
    """The data file does not exist (both a :class:`DataError` and a ``FileNotFoundError``)."""


class TrajectoryFileError(InputError):
    """A trajectory file is malformed. The message names the file, the line, what was
    expected and what was found."""


class FilterHealthError(ArithmeticError):
    """A filter met a matrix it cannot use (not symmetric, not positive definite,
    non-finite). The message names the step and the check that failed."""
