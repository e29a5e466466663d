"""The project's own errors: each message says what was expected and what was found."""

__all__ = ["InputError", "FilterHealthError"]


class InputError(ValueError):
    """An argument handed to a filter is malformed (shape, sign, non-finite value)."""


class FilterHealthError(ArithmeticError):
    """A filter met a matrix it cannot use (not symmetric, not positive definite,
    non-finite). The message names the step and the check that failed."""
