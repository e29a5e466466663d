"""Shared fixtures of the command-line tests: small data files, an earlier run's folder and
a snapshot of a folder (to check that nothing of it was lost or half-written)."""

import shutil
import signal

import pytest
from cli_helpers import call

from vislam_lib.data import save
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="session")
def small_ds():
    return simulate(n_steps=40, seed=3)


@pytest.fixture(scope="session")
def small_file(tmp_path_factory, small_ds):
    return save(tmp_path_factory.mktemp("data") / "small.npz", small_ds)


@pytest.fixture(scope="session")
def earlier_template(tmp_path_factory, small_file):
    """A folder holding a finished SLAM run of ``small_file`` (made once)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    code, _, err = call(["run", small_file, "--out", out, "--no-progress"])
    assert code == 0, err
    return out


@pytest.fixture
def earlier(tmp_path, earlier_template):
    """A fresh copy of the earlier run's folder."""
    out = tmp_path / "out"
    shutil.copytree(earlier_template, out)
    return out


@pytest.fixture(autouse=True)
def sigint_raises():
    """Ctrl-C raises KeyboardInterrupt in every test, as in a terminal, even when the test
    run inherited SIGINT ignored (a shell's background job starts that way: the CLI then never
    sees an interrupt, which is right for it but not what the tests check)."""
    before = signal.getsignal(signal.SIGINT)
    if before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)
