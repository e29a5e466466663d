"""Helpers of the command-line tests (imported by them and by conftest.py)."""

import io
import signal
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from vislam_lib import cli


def snapshot(folder) -> dict:
    """Every file under ``folder`` (hidden ones too): relative path -> bytes."""
    folder = Path(folder)
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def call(argv) -> tuple[int, str, str]:
    """``cli.main(argv)`` in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def one_line(err: str) -> str:
    """The one line of ``err`` (fails unless stderr is exactly one line)."""
    assert err.endswith("\n") and err.count("\n") == 1, f"expected one line, got {err!r}"
    return err[:-1]


def course_arrays(ds) -> dict:
    """The plain course keys of a dataset, as a student's file would hold them."""
    return {"time_stamps": ds.time_stamps[None, :], "features": ds.features,
            "linear_velocity": ds.linear_velocity.T, "angular_velocity": ds.angular_velocity.T,
            "K": ds.K, "b": np.array(ds.b), "imu_T_cam": ds.imu_T_cam}


def default_sigint():
    """``preexec_fn`` of a child that must see Ctrl-C: SIGINT back to its default (a child
    inherits an ignored SIGINT from a background test run)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
