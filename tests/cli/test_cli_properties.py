"""Property-based tests (Hypothesis) of the command line's refusals: malformed data files,
malformed TUM/KITTI files and bad parameter values each give exit status 2, exactly one line
on stderr naming the file or the flag, and leave an earlier output folder unchanged
(issue "Nothing lost, nothing half-written", deliverable 9).

Kept small for CI (well under a minute): tiny arrays, no filter run. In CI (``CI`` set) the
examples are derandomized, so a run is reproducible; locally each run explores new ones.
"""

import itertools
import json
import os
import zipfile

import numpy as np
import pytest
from cli_helpers import call, course_arrays, snapshot
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vislam_lib.core.lie import inv_se3
from vislam_lib.data import subsample
from vislam_lib.data.trajio import write_kitti, write_tum

SETTINGS = dict(deadline=None, database=None, derandomize=bool(os.environ.get("CI")),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

REQUIRED = ("time_stamps", "features", "linear_velocity", "angular_velocity", "K", "b",
            "imu_T_cam")


@pytest.fixture(scope="module")
def base(small_ds):
    """The course keys of a tiny valid drive: 8 steps, 6 landmarks."""
    tiny = subsample(small_ds, first=8, most_observed=6)
    return {k: np.array(v, copy=True) for k, v in course_arrays(tiny).items()}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("hypothesis")


_names = itertools.count()


def fresh(workdir, suffix):
    return workdir / f"case{next(_names)}{suffix}"


def one_line_naming(code, err, *names):
    assert code == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, f"expected one line, got {err!r}"
    assert any(n in err for n in names), f"{err!r} names none of {names}"


# ---------------------------------------------------------------- malformed .npz files
def _acceptable_shape(key, shape, T):
    """Shapes the loader takes for ``key`` (with the other keys as they are)."""
    if key == "time_stamps":
        return shape in ((1, T), (T,))
    if key == "features":
        return len(shape) == 3 and shape[0] == 4 and shape[2] == T
    if key in ("linear_velocity", "angular_velocity"):
        return shape == (3, T)
    if key == "K":
        return shape == (3, 3)
    if key == "b":
        return int(np.prod(shape)) == 1
    return shape == (4, 4)


def _filled(key, shape):
    if key == "time_stamps":
        return 1.5e9 + 0.1 * np.arange(int(np.prod(shape))).reshape(shape)
    return np.full(shape, 0.5)


NON_FINITE = st.sampled_from([np.nan, np.inf, -np.inf])
NEGATIVE_MARKER = st.one_of(st.integers(-10**6, -2).map(float),
                            st.floats(-1e9, -10.01, allow_nan=False))
BAD_META = st.one_of(st.text(max_size=5), st.none(), st.booleans(), st.lists(st.integers(),
                     max_size=2), st.floats(max_value=-1e-9, allow_nan=False),
                     st.sampled_from([float("nan"), float("inf")]))


@st.composite
def malformed(draw, base):
    """(arrays, a description): the tiny drive with one thing wrong that the loader must
    refuse."""
    a = {k: np.array(v, copy=True) for k, v in base.items()}
    T = a["time_stamps"].shape[1]
    kind = draw(st.sampled_from(["missing", "shape", "non-finite", "non-positive",
                                 "negative feature", "dtype", "time order", "duplicate",
                                 "meta", "K form", "not rigid"]))
    if kind == "missing":
        a.pop(draw(st.sampled_from(REQUIRED)))
    elif kind == "shape":
        key = draw(st.sampled_from(REQUIRED))
        shape = draw(hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=9).filter(
            lambda s: not _acceptable_shape(key, s, T)))
        a[key] = _filled(key, shape)
    elif kind == "non-finite":
        key = draw(st.sampled_from(REQUIRED))
        arr = a[key].astype(float)
        idx = tuple(draw(st.integers(0, n - 1)) for n in arr.shape)
        arr[idx] = draw(NON_FINITE)
        a[key] = arr
    elif kind == "non-positive":
        if draw(st.booleans()):
            a["b"] = np.array(draw(st.floats(max_value=0.0, allow_nan=False)))
        else:
            i = draw(st.sampled_from([0, 1]))
            a["K"][i, i] = draw(st.floats(max_value=0.0, allow_nan=False))
    elif kind == "negative feature":
        F = a["features"]
        seen = np.argwhere(F[0] != -1)
        m, t = seen[draw(st.integers(0, len(seen) - 1))]
        F[draw(st.integers(0, 3)), m, t] = draw(NEGATIVE_MARKER)
    elif kind == "dtype":
        key = draw(st.sampled_from(REQUIRED))
        a[key] = draw(st.sampled_from([
            lambda x: x.astype(bool), lambda x: x.astype(complex), lambda x: x.astype(str)]))(
            a[key])
    elif kind == "time order":
        k = draw(st.integers(0, T - 2))
        a["time_stamps"][0, k + 1] = a["time_stamps"][0, k] - draw(st.floats(0, 10))
    elif kind == "duplicate":
        if draw(st.booleans()):
            E = a["imu_T_cam"].copy()
            E[draw(st.integers(0, 2)), 3] += draw(st.floats(1e-3, 10)) * draw(
                st.sampled_from([-1, 1]))
            a["cam_T_imu"] = inv_se3(E)
        else:
            w = a["angular_velocity"].copy()
            w[draw(st.integers(0, 2)), draw(st.integers(0, T - 1))] += draw(st.floats(1e-3, 1))
            a["rotational_velocity"] = w
    elif kind == "meta":
        key = draw(st.sampled_from(["sigma_px", "sigma_v", "sigma_w"]))
        a["meta_json"] = np.array(json.dumps({key: draw(BAD_META)}))
    elif kind == "K form":
        a["K"][2, draw(st.integers(0, 2))] += draw(st.floats(0.01, 100))
    else:
        E = a["imu_T_cam"]
        E[draw(st.integers(0, 2)), draw(st.integers(0, 2))] += draw(st.floats(0.01, 2))
    return a, kind


@settings(max_examples=150, **SETTINGS)
@given(data=st.data())
def test_malformed_data_files_are_exit_2_one_line_and_nothing_lost(data, base, workdir,
                                                                   earlier_template,
                                                                   small_file):
    arrays, kind = data.draw(malformed(base), label="malformed file")
    path = fresh(workdir, ".npz")
    np.savez(path, **arrays)
    command = data.draw(st.sampled_from(["run", "check"]), label="command")
    before = snapshot(earlier_template)
    argv = ["check", path] if command == "check" else [
        "run", path, "--out", earlier_template, "--no-progress"]
    code, out, err = call(argv)
    one_line_naming(code, err, str(path))
    assert out == ""
    assert snapshot(earlier_template) == before, kind


@settings(max_examples=60, **SETTINGS)
@given(member=st.sampled_from(["features.npy", "K.npy", "time_stamps.npy", "b.npy"]),
       junk=st.binary(min_size=0, max_size=64).filter(lambda b: not b.startswith(b"\x93NUMPY")))
def test_a_member_that_is_not_npy_is_exit_2_naming_the_file(member, junk, base, workdir):
    good = fresh(workdir, ".npz")
    np.savez(good, **base)
    path = fresh(workdir, ".npz")
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(path, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, junk if info.filename == member else zin.read(info.filename))
    code, _, err = call(["check", path])
    one_line_naming(code, err, str(path))


@settings(max_examples=60, **SETTINGS)
@given(flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), min_size=1,
                      max_size=4))
def test_flipped_bytes_are_never_a_traceback(flips, small_file, workdir):
    """Damage anywhere in the file: either it still reads (exit 0) or it is one line naming
    the file (exit 2), never a traceback."""
    raw = bytearray(small_file.read_bytes())
    for pos, x in flips:
        raw[pos % len(raw)] ^= x
    path = fresh(workdir, ".npz")
    path.write_bytes(bytes(raw))
    with np.errstate(all="ignore"):
        code, _, err = call(["check", path])
    assert code in (0, 2), err
    if code == 2:
        one_line_naming(code, err, str(path))


# ---------------------------------------------------------------- malformed TUM / KITTI files
@pytest.fixture(scope="module")
def good_trajectories(small_ds, workdir):
    tum, kitti = workdir / "good.tum", workdir / "good.kitti"
    write_tum(tum, small_ds.time_stamps[:10], small_ds.gt_poses[:10])
    write_kitti(kitti, small_ds.gt_poses[:10])
    return tum, kitti


NOT_A_NUMBER = st.text(alphabet="bcdghjklmopqrsuvwxz#$%,;:!?", min_size=1, max_size=6)


@st.composite
def malformed_trajectory(draw, good_trajectories):
    """(bytes, suffix): a TUM or KITTI file with one thing wrong."""
    fmt = draw(st.sampled_from(["tum", "kitti"]))
    text = good_trajectories[0 if fmt == "tum" else 1].read_text()
    rows = [ln.split() for ln in text.splitlines()]
    kind = draw(st.sampled_from(["columns", "not a number", "non-finite", "binary", "empty",
                                 "one pose", "rotation"] + (["time order"] if fmt == "tum"
                                                            else [])))
    i = draw(st.integers(0, len(rows) - 2))
    if kind == "columns":
        if draw(st.booleans()):
            rows[i].pop(draw(st.integers(0, len(rows[i]) - 1)))
        else:
            rows[i].insert(draw(st.integers(0, len(rows[i]))), "1.0")
    elif kind == "not a number":
        rows[i][draw(st.integers(0, len(rows[i]) - 1))] = draw(NOT_A_NUMBER)
    elif kind == "non-finite":
        rows[i][draw(st.integers(0, len(rows[i]) - 1))] = draw(
            st.sampled_from(["nan", "inf", "-inf", "1e999", "NaN"]))
    elif kind == "binary":
        body = "\n".join(" ".join(r) for r in rows).encode()
        junk = draw(st.sampled_from([b"\xff\xfe\x00\x01", b"\x00", b"\x93NUMPY\x01\x00",
                                     b"\xc3\x28"]))
        at = draw(st.integers(0, len(body)))
        return body[:at] + junk + body[at:], fmt
    elif kind == "empty":
        return draw(st.sampled_from([b"", b"\n\n", b"# just a comment\n"])), fmt
    elif kind == "one pose":
        rows = rows[:1]
    elif kind == "time order":
        rows[i + 1][0] = repr(float(rows[i][0]) - draw(st.floats(0, 5)))
    else:  # a rotation that is no rotation: a quaternion far from unit, or RᵀR far from I
        if fmt == "tum":
            s = draw(st.one_of(st.floats(0, 0.95), st.floats(1.05, 100)))
            rows[i][4:8] = [repr(float(x) * s) for x in rows[i][4:8]]
        else:
            j = draw(st.sampled_from([0, 1, 2, 4, 5, 6, 8, 9, 10]))
            rows[i][j] = repr(float(rows[i][j]) + draw(st.floats(0.05, 3)))
    return ("\n".join(" ".join(r) for r in rows) + "\n").encode(), fmt


@settings(max_examples=150, **SETTINGS)
@given(data=st.data())
def test_malformed_trajectory_files_are_exit_2_one_line_naming_the_file(data, workdir,
                                                                         good_trajectories):
    content, fmt = data.draw(malformed_trajectory(good_trajectories), label="file")
    path = fresh(workdir, f".{fmt}")
    path.write_bytes(content)
    good = good_trajectories[0 if fmt == "tum" else 1]
    as_est = data.draw(st.booleans(), label="as the estimate")
    code, out, err = call(["evaluate", path, good] if as_est else ["evaluate", good, path])
    one_line_naming(code, err, str(path))
    assert out == ""


# ---------------------------------------------------------------- bad parameter values
def _is_float(text, ok):
    try:
        x = float(text)
    except ValueError:
        return False
    return bool(np.isfinite(x) and ok(x))


def _is_whole(text, low):
    try:
        return int(text) >= low
    except ValueError:
        return False


POSITIVE = lambda x: x > 0  # noqa: E731
NON_NEGATIVE = lambda x: x >= 0  # noqa: E731
FLAGS = {  # (command, flag) -> what a valid value is
    ("run", "--sigma-px"): lambda v: _is_float(v, POSITIVE),
    ("run", "--sigma-v"): lambda v: _is_float(v, POSITIVE),
    ("run", "--sigma-w"): lambda v: _is_float(v, POSITIVE),
    ("run", "--max-age"): lambda v: _is_whole(v, 0),
    ("simulate", "--sigma-px"): lambda v: _is_float(v, NON_NEGATIVE),
    ("simulate", "--sigma-v"): lambda v: _is_float(v, NON_NEGATIVE),
    ("simulate", "--sigma-w"): lambda v: _is_float(v, NON_NEGATIVE),
    ("simulate", "--steps"): lambda v: _is_whole(v, 2),
    ("simulate", "--seed"): lambda v: _is_whole(v, 0),
    ("simulate", "--outlier-rate"): lambda v: _is_float(v, lambda x: 0 <= x < 1),
    ("simulate", "--dt"): lambda v: _is_float(v, POSITIVE),
    ("evaluate", "--delta"): lambda v: _is_float(v, POSITIVE),
    ("evaluate", "--t-max-diff"): lambda v: _is_float(v, NON_NEGATIVE),
}

VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.floats(-1e3, 1e3).map(lambda x: f"{x:.3f}"),
    st.sampled_from(["nan", "inf", "-inf", "", " ", "1e999", "-0", "0x10", "2.5"]),
    st.text(alphabet=st.characters(blacklist_categories=("Cc", "Cs")), max_size=8),
)


@settings(max_examples=200, **SETTINGS)
@given(flag=st.sampled_from(sorted(FLAGS)), value=VALUES)
def test_bad_parameter_values_are_exit_2_one_line_naming_the_flag(flag, value, small_file,
                                                                  earlier_template,
                                                                  good_trajectories):
    command, name = flag
    assume(not FLAGS[flag](value))
    before = snapshot(earlier_template)
    if command == "run":
        argv = ["run", small_file, "--out", earlier_template, "--no-progress"]
    elif command == "simulate":
        argv = ["simulate", "--steps", "20", "--out", earlier_template / "sim.npz"]
    else:
        argv = ["evaluate", good_trajectories[0], good_trajectories[0]]
    code, out, err = call([*argv, f"{name}={value}"])
    one_line_naming(code, err, name)
    assert out == ""
    assert snapshot(earlier_template) == before
