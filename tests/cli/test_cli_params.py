"""Parameters are validated at the command line and in the library's config objects, each
with a one-line error naming the flag or the field (issue "Nothing lost, nothing
half-written": measured case 4)."""

import numpy as np
import pytest
from cli_helpers import call, one_line, snapshot

from vislam_lib.core.errors import InputError
from vislam_lib.core.slam import SlamConfig
from vislam_lib.data.sim import simulate

RUN_BAD = [("--sigma-px", "-1"), ("--sigma-px", "0"), ("--sigma-px", "nan"),
           ("--sigma-px", "inf"), ("--sigma-px", "abc"), ("--sigma-v", "-0.1"),
           ("--sigma-w", "0"), ("--max-age", "-1"), ("--max-age", "2.5")]


@pytest.mark.parametrize("flag, value", RUN_BAD)
def test_run_refuses_bad_parameters_before_anything(earlier, small_file, flag, value):
    before = snapshot(earlier)
    code, out, err = call(["run", small_file, "--out", earlier, f"{flag}={value}"])
    line = one_line(err)
    assert code == 2 and out == "" and f"argument {flag}:" in line, line
    assert snapshot(earlier) == before


SIMULATE_BAD = [("--sigma-px", "nan"), ("--sigma-px", "-1"), ("--sigma-v", "inf"),
                ("--sigma-w", "-0.5"), ("--steps", "1"), ("--steps", "1.5"), ("--seed", "-3"),
                ("--outlier-rate", "1"), ("--dt", "0"), ("--velocity-scale", "nan")]


@pytest.mark.parametrize("flag, value", SIMULATE_BAD)
def test_simulate_refuses_bad_parameters_and_writes_nothing(tmp_path, flag, value):
    code, out, err = call(["simulate", "--out", tmp_path / "x.npz", f"{flag}={value}"])
    assert code == 2 and out == "" and f"argument {flag}:" in one_line(err)
    assert not list(tmp_path.iterdir())


def test_simulate_keeps_zero_noise_for_perfect_data(tmp_path):
    code, _, err = call(["simulate", "--steps", "20", "--sigma-px", "0", "--sigma-v", "0",
                         "--sigma-w", "0", "--out", tmp_path / "perfect.npz"])
    assert code == 0, err
    code, _, err = call(["check", tmp_path / "perfect.npz"])
    assert code == 0, err


@pytest.mark.parametrize("name, value", [("sigma_px", np.nan), ("sigma_px", -1.0),
                                         ("sigma_v", np.inf), ("sigma_w", -1e-3),
                                         ("sigma_px", "1")])
def test_simulate_checks_its_noise_levels(name, value):
    with pytest.raises(ValueError, match=f"simulate: {name} must be a finite number >= 0"):
        simulate(n_steps=10, **{name: value})


def test_simulate_checks_its_steps():
    for n in (1, 2.5, None, np.inf, True):
        with pytest.raises(ValueError, match="n_steps must be a whole number >= 2"):
            simulate(n_steps=n)


CONFIG_BAD = [("sigma_px", -1.0), ("sigma_px", np.nan), ("sigma_px", np.inf),
              ("sigma_px", None), ("sigma_px", True), ("sigma_v", -0.1), ("sigma_w", np.nan),
              ("prior_std", -1e-3), ("prior_std", np.nan), ("max_age", -1), ("max_age", 2.5),
              ("max_age", True), ("gate", 0.0), ("gate", -9.0), ("gate", np.nan),
              ("bias_prior_std", -0.1), ("bias_walk", np.inf), ("health_every", -1),
              ("blas_threads", 0), ("W", np.full((6, 6), np.nan)), ("W", np.eye(3)),
              ("limits", None)]


@pytest.mark.parametrize("field, value", CONFIG_BAD)
def test_slam_config_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(InputError, match=rf"^SlamConfig\.{field} must be ") as err:
        SlamConfig(**{field: value})
    assert "\n" not in str(err.value) and "np.float64" not in str(err.value)


def test_slam_config_keeps_the_degenerate_values_tests_and_lessons_use():
    SlamConfig(sigma_px=0.0, sigma_v=0.0, sigma_w=0.0, prior_std=0.0)  # the filter reports it
    SlamConfig(max_age=None, gate=None, health_every=None, blas_threads=None)
    SlamConfig(max_age=0, sigma_px=np.float64(2.0))
    SlamConfig(max_age=np.int64(3), sigma_px=np.float32(0.5), prior_std=0, bias_walk=0.0)
