"""Shared fixtures. The library tests draw with Agg; the notebook kernels keep inline."""

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
REAL_03 = Path(os.environ.get("VISLAM_REAL_03", ROOT.parent / "shared" / "data" / "03.npz"))


@pytest.fixture(scope="session")
def real_03_path():
    """Path of the course's real 03.npz; tests that need it skip when it is absent."""
    if not REAL_03.is_file():
        pytest.skip(f"the course's real data file is absent ({REAL_03}); "
                    "set VISLAM_REAL_03 to its path to run this test")
    return REAL_03


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def _close_figures():
    """Every test leaves no open matplotlib figure behind."""
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
