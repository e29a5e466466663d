"""The cost of a joint update (vislam_lib.experiments.update_cost): the steps that had an update,
with the state size they ran on, and the syrk reference."""

import numpy as np
import pytest

from vislam_lib.core.slam import run_slam
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.update_cost import syrk_seconds, update_cost


def test_update_cost_takes_the_size_before_the_update():
    size = np.array([6, 30, 42, 42, 36])
    rows = np.array([0, 16, 0, 24, 20])
    secs = np.array([0.0, 1e-3, 0.0, 2e-3, 3e-3])
    N, m, t = update_cost(size, rows, secs)
    assert N.tolist() == [6, 42, 42] and m.tolist() == [16, 24, 20]
    assert np.allclose(t, [1e-3, 2e-3, 3e-3])
    with pytest.raises(ValueError, match=r"three \(T,\) arrays"):
        update_cost(size, rows[:-1], secs)


def test_update_cost_of_a_run():
    res = run_slam(subsample(simulate(n_steps=60, seed=3), every=6))
    N, m, t = update_cost(res.state_size, res.update_rows, res.update_time)
    assert len(N) == (res.update_rows > 0).sum() > 40
    assert (m % 3 == 0).all() and (t > 0).all() and (N >= 6).all()
    assert m.sum() == 3 * res.stats["accepted"]  # 3k rows: isotropic V is compressed exactly


def test_syrk_seconds_runs_the_product():
    assert 0 < syrk_seconds(200, 40, repeats=3) < 5
