"""Tests that grade what the student wrote: while a lesson's test cell runs, the library
functions an exercise re-implements refuse to work for the student's answer
(``CONTRIBUTING.md`` §9, "Exercises").

A test cell wraps its asserts in

    with implement_yourself("ex_rodrigues", rodrigues, lie.exp_so3):
        assert np.allclose(rodrigues(w), lie.exp_so3(w))

Inside the block ``lie.exp_so3`` called by ``rodrigues`` (directly, or through a helper
or another library function) raises ``AssertionError: exercise ex_rodrigues asks you to
implement exp_so3 yourself (vislam_lib.core.lie.exp_so3 is switched off inside your
rodrigues)``; called by the test itself, for a reference value, it works as usual. The
function's code object is swapped, not a module attribute, so every name it was
imported under is covered; leaving the block restores it, also after an error. Stdlib
only: the student tree, nbgrader's autograde and the instructor's nbval all import it
from the ``vislam_lib`` next to the notebook.

>>> def double(x):
...     return 2 * x
>>> def answer(x):
...     return double(x)
>>> with implement_yourself("ex_demo", answer, double):
...     double(1)
...     answer(1)
Traceback (most recent call last):
AssertionError: exercise ex_demo asks you to implement double yourself (...)
>>> answer(1)
2
"""

from __future__ import annotations

import types
from contextlib import contextmanager

__all__ = ["implement_yourself", "switched_off_message"]

_HOOK = "__vislam_own_work__"  # the name the swapped code finds in the function's globals


def switched_off_message(exercise: str, function, answer) -> str:
    """The message a switched-off ``function`` raises inside the student's ``answer``."""
    return (f"exercise {exercise} asks you to implement {function.__name__} yourself "
            f"({function.__module__}.{function.__qualname__} is switched off inside your "
            f"{answer.__name__})")


def _guard_code(function, key: int, message: str) -> types.CodeType:
    """Code for ``function`` that raises ``AssertionError(message)`` when a frame of the
    student's answer is on the call stack, and else calls the original. It has no free
    variables (so it can replace ``function.__code__``) and names only builtins and the
    hook it finds in ``function``'s globals."""
    namespace: dict = {}
    exec(f"def {function.__name__}(*args, **kwargs):\n"
         "    import sys\n"
         f"    hook = {_HOOK}\n"
         "    frame = sys._getframe(1)\n"
         "    while frame is not None:\n"
         "        if frame.f_code in hook['answers']:\n"
         f"            raise AssertionError({message!r})\n"
         "        frame = frame.f_back\n"
         f"    return hook['originals'][{key}](*args, **kwargs)\n", {}, namespace)
    return namespace[function.__name__].__code__


def _check(exercise: str, f, what: str) -> None:
    if not isinstance(f, types.FunctionType):
        raise TypeError(f"implement_yourself({exercise!r}): {what} {f!r} is not a Python "
                        "function")
    if f.__code__.co_freevars:
        raise TypeError(f"implement_yourself({exercise!r}): {f.__qualname__} is a closure; "
                        "list the module-level function it wraps")


@contextmanager
def implement_yourself(exercise: str, answer, *functions):
    """Switch off the library ``functions`` (plain Python functions) for the student's
    ``answer`` (a function) while the block runs: called with a frame of ``answer`` on the
    stack, each raises an AssertionError naming ``exercise``, itself and ``answer``."""
    _check(exercise, answer, "the answer")
    for f in functions:
        _check(exercise, f, "the library function")
    saved = []  # (function, its code, its module's globals, the hook they held before)
    try:
        for key, f in enumerate(functions):
            original = types.FunctionType(f.__code__, f.__globals__, f.__name__,
                                          f.__defaults__, f.__closure__)
            original.__kwdefaults__ = f.__kwdefaults__
            hook = f.__globals__.get(_HOOK)
            saved.append((f, f.__code__, f.__globals__, hook))
            if hook is None or hook.get("exercise") is not saved:
                f.__globals__[_HOOK] = {"exercise": saved, "answers": {answer.__code__},
                                        "originals": {}}
            f.__globals__[_HOOK]["originals"][key] = original
            f.__code__ = _guard_code(f, key, switched_off_message(exercise, f, answer))
        yield
    finally:
        for f, code, namespace, hook in reversed(saved):
            f.__code__ = code
            if hook is None:
                namespace.pop(_HOOK, None)
            else:
                namespace[_HOOK] = hook
