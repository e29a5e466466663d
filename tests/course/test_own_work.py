"""implement_yourself: during a test, the library functions an exercise re-implements refuse
to work for the student's answer (and only for it), under any name, and come back after."""

from __future__ import annotations

import numpy as np
import pytest

from vislam_lib.core import lie
from vislam_lib.core.lie import exp_so3 as imported_exp_so3
from vislam_lib.course.own_work import implement_yourself


def cheat(w):
    return imported_exp_so3(w)  # the library under another name


def through_a_helper(w):
    return lie.exp_se3(np.r_[np.zeros(3), w])[:3, :3]


def honest(w):
    W = lie.hat(w)
    t = np.linalg.norm(w)
    return np.eye(3) + np.sin(t) / t * W + (1 - np.cos(t)) / t**2 * W @ W


W0 = np.array([0.3, -0.2, 0.5])


def test_an_answer_that_calls_the_library_fails_with_the_exercise_named():
    with pytest.raises(AssertionError, match=r"^exercise ex_rodrigues asks you to implement "
                       r"exp_so3 yourself \(vislam_lib\.core\.lie\.exp_so3 is switched off "
                       r"inside your cheat\)$"):
        with implement_yourself("ex_rodrigues", cheat, lie.exp_so3):
            cheat(W0)


def test_the_library_still_works_for_the_test_and_comes_back_after_an_error():
    reference = lie.exp_so3(W0)
    with pytest.raises(AssertionError, match="switched off"):
        with implement_yourself("ex_rodrigues", cheat, lie.exp_so3):
            assert np.allclose(lie.exp_so3(W0), reference)  # the test's own reference
            cheat(W0)
    assert np.allclose(cheat(W0), reference) and np.allclose(imported_exp_so3(W0), reference)
    assert "__vislam_own_work__" not in vars(lie)


def test_an_honest_answer_passes_and_a_detour_through_another_function_fails():
    with implement_yourself("ex_rodrigues", honest, lie.exp_so3, lie.exp_se3):
        assert np.allclose(honest(W0), lie.exp_so3(W0))
    with pytest.raises(AssertionError, match="implement exp_se3 yourself"):
        with implement_yourself("ex_rodrigues", through_a_helper, lie.exp_so3, lie.exp_se3):
            through_a_helper(W0)
    assert np.allclose(through_a_helper(W0), lie.exp_so3(W0))


def test_only_plain_functions_can_be_switched_off():
    with pytest.raises(TypeError, match="is not a Python function"):
        with implement_yourself("ex_x", honest, np.linalg.norm.__call__):
            pass
    with pytest.raises(TypeError, match="the answer"):
        with implement_yourself("ex_x", 3, lie.exp_so3):
            pass
