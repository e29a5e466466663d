"""The Monte Carlo runner: same numbers serial and parallel, in the order of the seeds."""

import functools
import sys

import numpy as np
import pytest

from vislam_lib.core.metrics import anees
from vislam_lib.experiments.montecarlo import (
    MonteCarloError,
    choose_start_method,
    gaussian_demo,
    run_monte_carlo,
    stack_results,
)


def test_serial_equals_fork_and_spawn():
    seeds = [5, 1, 9, 3, 7]
    serial = run_monte_carlo(gaussian_demo, seeds, processes=1)
    assert serial.shape == (5, 4)
    np.testing.assert_array_equal(serial[1], np.random.default_rng(1).standard_normal(4))
    for method in (["fork"] if sys.platform.startswith("linux") else []) + ["spawn"]:
        parallel = run_monte_carlo(gaussian_demo, seeds, processes=2, start_method=method)
        np.testing.assert_array_equal(parallel, serial)  # bit for bit, in seed order
    np.testing.assert_array_equal(run_monte_carlo(gaussian_demo, seeds[::-1]), serial[::-1])


def test_structures_and_partial():
    fn = functools.partial(gaussian_demo, n=3)
    out = run_monte_carlo(fn, 4, processes=2)  # an int R: seeds 0..R-1
    assert out.shape == (4, 3)
    np.testing.assert_array_equal(out[2], gaussian_demo(2, n=3))
    stacked = stack_results([{"nees": np.full(3, k), "pair": (k, [k, k])} for k in range(4)])
    assert stacked["nees"].shape == (4, 3) and stacked["pair"][0].tolist() == [0, 1, 2, 3]
    assert stacked["pair"][1].shape == (4, 2)
    assert anees(stacked["nees"]).tolist() == [1.5, 1.5, 1.5]


def test_errors_name_the_seed_and_the_problem():
    bad = functools.partial(gaussian_demo, n=-1)  # numpy refuses a negative size
    for processes in (1, 2):  # the first failing seed in seed order, however runs finish
        with pytest.raises(MonteCarloError, match="seed 3 failed: ValueError"):
            run_monte_carlo(bad, [3, 1, 2, 0], processes=processes)
    with pytest.raises(MonteCarloError, match="must be picklable"):
        run_monte_carlo(lambda s: s, [0, 1], processes=2, start_method="spawn")
    with pytest.raises(MonteCarloError, match=r"run 1 returned shape \(2,\), run 0 shape \(3,\)"):
        stack_results([np.zeros(3), np.zeros(2)])
    with pytest.raises(MonteCarloError, match="keys"):
        stack_results([{"a": 1}, {"b": 1}])
    with pytest.raises(MonteCarloError, match="at least one seed"):
        run_monte_carlo(gaussian_demo, [])
    with pytest.raises(MonteCarloError, match="processes must be >= 1"):
        run_monte_carlo(gaussian_demo, [1], processes=0)


def test_start_method_choice():
    method = choose_start_method()
    assert method in ("fork", "spawn")
    if not sys.platform.startswith("linux"):
        assert method == "spawn"
