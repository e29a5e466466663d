"""Trajectory accuracy against ground truth (CONTRIBUTING.md §4), poses (T, 4, 4) world_T_body.

- :func:`umeyama` and :func:`align_trajectory`: the SE(3) / Sim(3) least-squares alignment of evo
  (``evo_ape -a`` / ``-as``);
- :func:`ate`: absolute trajectory error, the position error after alignment
  (``evo_ape tum gt est -a``, translation part);
- :func:`rpe`: relative pose error ``E = (gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`` over a frame gap or a
  travelled distance, with evo's pair selection (``evo_rpe --delta N --delta_unit f|m``);
- :func:`kitti_segment_errors`: translational % and rotational deg/m over 100..800 m, as the
  KITTI odometry devkit computes them;
- :func:`associate`: time-stamp association, as evo's ``--t_max_diff`` (nearest time);
- :func:`evaluate`: all of them at once, as ``vislam evaluate EST GT`` prints them.

All errors of the user's input raise :class:`MetricsError` (a ValueError).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..lie import inv_se3, log_so3
from .checks import MetricsError, check_pose_pair, check_poses

__all__ = [
    "KITTI_LENGTHS",
    "ErrorStats",
    "ATEResult",
    "RPEResult",
    "KittiResult",
    "umeyama",
    "align_trajectory",
    "ate",
    "rpe_pairs",
    "rpe",
    "kitti_segment_errors",
    "associate",
    "Evaluation",
    "evaluate",
    "rpe_unit",
]

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


# ---------------------------------------------------------------- statistics
@dataclass(frozen=True)
class ErrorStats:
    """Summary of a (n,) array of non-negative errors, as evo's statistics."""

    errors: np.ndarray = field(repr=False)
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float

    @classmethod
    def of(cls, errors) -> ErrorStats:
        e = np.asarray(errors, dtype=float)
        if e.size == 0:
            nan = float("nan")
            return cls(e, nan, nan, nan, nan, nan, nan)
        return cls(e, float(np.sqrt(np.mean(e * e))), float(np.mean(e)), float(np.median(e)),
                   float(np.std(e)), float(np.min(e)), float(np.max(e)))

    def as_dict(self) -> dict:
        """The summary numbers (no arrays; NaN as None), e.g. for JSON."""
        return {k: _num(getattr(self, k))
                for k in ("rmse", "mean", "median", "std", "min", "max")} | {
            "n": int(self.errors.size)}


def _num(x: float):
    """A float for JSON: NaN becomes None."""
    return None if np.isnan(x) else float(x)


# ---------------------------------------------------------------- alignment
def umeyama(src, dst, with_scale: bool = False):
    """Least-squares similarity (Umeyama 1991) from (N, 3) ``src`` to (N, 3) ``dst``.

    Returns (R (3, 3), t (3,), s) minimizing ``Σ |dst_i - (s R src_i + t)|²``; ``s = 1``
    unless ``with_scale``. Same algorithm and degeneracy test as evo's
    ``umeyama_alignment``, except that the rank test (at least 2) is relative to the
    largest singular value, so that points on a line are refused."""
    src, dst = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise MetricsError(f"umeyama: expected two (N, 3) arrays, got {src.shape} and {dst.shape}")
    n = len(src)
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    var_s = np.sum(xs * xs) / n
    cov = xd.T @ xs / n  # (3, 3) = (1/n) Σ (dst_i - μ_d)(src_i - μ_s)ᵀ
    U, d, Vt = np.linalg.svd(cov)
    if not d[1] > 1e-12 * d[0]:  # evo tests d > eps (absolute); relative catches a line
        raise MetricsError(f"umeyama: degenerate point sets (cross-covariance singular values "
                           f"{d}); the points must not all lie on a line or a point")
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    s = float(np.trace(np.diag(d) @ S) / var_s) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return R, t, s


def _check_align(kind: str) -> str:
    k = str(kind).lower()
    if k not in ("se3", "sim3", "none"):
        raise MetricsError(f"align: expected 'se3', 'sim3' or 'none', got {kind!r}")
    return k


def align_trajectory(est, gt, kind: str = "se3"):
    """Align (T, 4, 4) ``est`` to ``gt`` by Umeyama on the positions.

    Returns (aligned (T, 4, 4), R, t, s): rotations ``R R_i``, positions ``s R p_i + t``
    (for Sim(3) the scale acts on positions only, as evo's ``-as``)."""
    kind = _check_align(kind)
    est, gt = check_pose_pair(est, gt)
    if kind == "none":
        return est.copy(), np.eye(3), np.zeros(3), 1.0
    R, t, s = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=(kind == "sim3"))
    out = est.copy()
    out[:, :3, :3] = R @ est[:, :3, :3]
    out[:, :3, 3] = s * est[:, :3, 3] @ R.T + t
    return out, R, t, s


# ---------------------------------------------------------------- ATE
@dataclass(frozen=True)
class ATEResult(ErrorStats):
    """ATE statistics (m) plus the alignment used: ``gt ≈ s R est + t``."""

    R: np.ndarray = field(default_factory=lambda: np.eye(3), repr=False)
    t: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    s: float = 1.0
    align: str = "se3"


def ate(est, gt, align: str = "se3") -> ATEResult:
    """Absolute trajectory error of (T, 4, 4) ``est`` against ``gt`` (same time stamps).

    Per-pose error ``|p_est,i' - p_gt,i|`` after SE(3) (``"se3"``), Sim(3) (``"sim3"``) or
    no (``"none"``) alignment; equals ``evo_ape tum gt est [-a|-as]`` (translation part)."""
    kind = _check_align(align)
    aligned, R, t, s = align_trajectory(est, gt, kind)
    e = np.linalg.norm(aligned[:, :3, 3] - np.asarray(gt, dtype=float)[:, :3, 3], axis=1)
    st = ErrorStats.of(e)
    return ATEResult(st.errors, st.rmse, st.mean, st.median, st.std, st.min, st.max,
                     R=R, t=t, s=s, align=kind)


# ---------------------------------------------------------------- RPE
def rpe_unit(unit: str) -> str:
    """The RPE's unit of ``delta``, ``'frames'`` or ``'meters'`` (also ``f``, ``m``,
    ``metres``), or a MetricsError."""
    u = {"frames": "frames", "f": "frames", "meters": "meters", "m": "meters",
         "metres": "meters"}.get(str(unit).lower())
    if u is None:
        raise MetricsError(f"rpe: expected unit 'frames' or 'meters', got {unit!r}")
    return u


def rpe_pairs(poses, delta, unit: str = "frames") -> np.ndarray:
    """Index pairs (n, 2) of consecutive, non-overlapping segments, as evo (all_pairs off).

    frames: ``(0, δ), (δ, 2δ), ...``; meters: from pose ``i`` the next pose ``j`` at which the
    path length summed step by step from ``i`` first reaches ``δ`` (``>=``), then from ``j``,
    the running sum restarting at 0 (evo's ``filter_pairs_by_path``)."""
    poses = check_poses(poses, "poses")
    unit = rpe_unit(unit)
    n = len(poses)
    if unit == "frames":
        if float(delta) != int(delta) or int(delta) < 1:
            raise MetricsError(f"rpe: a frame delta must be a positive integer, got {delta!r}")
        ids = np.arange(0, n, int(delta))
        return np.stack([ids[:-1], ids[1:]], axis=1)
    delta = float(delta)
    if not delta > 0:
        raise MetricsError(f"rpe: a distance delta must be positive, got {delta!r}")
    d = np.diff(poses[:, :3, 3], axis=0)
    steps = np.sqrt(np.einsum("ij,ij->i", d, d))  # steps[k] = |p[k+1] - p[k]|
    ids = [0]
    start, w = 0, 64
    while start < len(steps):
        # add.accumulate sums left to right from 0, exactly evo's running float sum
        acc = np.add.accumulate(steps[start:start + w])
        hit = np.flatnonzero(acc >= delta)
        if hit.size:
            start = start + int(hit[0]) + 1
            ids.append(start)
        elif start + w >= len(steps):
            break
        else:
            w *= 2
    ids = np.asarray(ids)
    return np.stack([ids[:-1], ids[1:]], axis=1)


@dataclass(frozen=True)
class RPEResult:
    """Relative pose errors: translation (m) and rotation angle (deg) of each pair."""

    trans: ErrorStats
    rot: ErrorStats
    pairs: np.ndarray = field(repr=False)
    delta: float
    unit: str

    def as_dict(self) -> dict:
        return {"delta": self.delta, "unit": self.unit, "trans_m": self.trans.as_dict(),
                "rot_deg": self.rot.as_dict()}


def rpe(est, gt, delta=1, unit: str = "frames", align: str = "none",
        pairs_from: str = "est") -> RPEResult:
    """Relative pose error of (T, 4, 4) ``est`` against ``gt`` (same time stamps).

    ``E = (gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`` for the pairs of :func:`rpe_pairs`;
    ``trans`` holds ``|t(E)|``, ``rot`` the angle of ``R(E)`` in degrees. Pairs come from the
    estimate's path (evo's default; ``pairs_from="gt"`` is ``--pairs_from_reference``).
    ``align`` is applied first (``evo_rpe -a``/``-as``); a rigid alignment leaves RPE unchanged,
    Sim(3) rescales it. Matches ``evo_rpe tum gt est --delta δ --delta_unit f|m``."""
    est, gt = check_pose_pair(est, gt)
    if align != "none":
        est = align_trajectory(est, gt, align)[0]
    if pairs_from not in ("est", "gt"):
        raise MetricsError(f"rpe: pairs_from must be 'est' or 'gt', got {pairs_from!r}")
    unit = rpe_unit(unit)
    pairs = rpe_pairs(est if pairs_from == "est" else gt, delta, unit)
    if len(pairs) == 0:
        raise MetricsError(f"rpe: delta = {delta} ({unit}) gives no pair on a trajectory of "
                           f"{len(est)} poses; use a smaller delta")
    i, j = pairs[:, 0], pairs[:, 1]
    gt_rel = inv_se3(gt[i]) @ gt[j]
    est_rel = inv_se3(est[i]) @ est[j]
    E = inv_se3(gt_rel) @ est_rel
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.degrees(np.linalg.norm(log_so3(E[:, :3, :3]), axis=1))
    return RPEResult(ErrorStats.of(trans), ErrorStats.of(rot), pairs,
                     float(delta) if unit == "meters" else int(delta), unit)


# ---------------------------------------------------------------- KITTI
@dataclass(frozen=True)
class KittiResult:
    """KITTI odometry errors: mean over all segments of ``t_err/len`` (as %) and
    ``r_err/len`` (deg/m), and the same per segment length (``per_length``:
    length -> (t %, r deg/m, count)). ``segments`` rows: first, last, length,
    t_err/len (1), r_err/len (rad/m)."""

    t_err_pct: float
    r_err_deg_per_m: float
    n_segments: int
    per_length: dict
    segments: np.ndarray = field(repr=False)

    def as_dict(self) -> dict:
        return {"t_err_pct": _num(self.t_err_pct), "r_err_deg_per_m": _num(self.r_err_deg_per_m),
                "n_segments": self.n_segments,
                "per_length": {str(int(k) if float(k).is_integer() else k):
                               {"t_err_pct": v[0], "r_err_deg_per_m": v[1], "n": v[2]}
                               for k, v in self.per_length.items()}}


def kitti_segment_errors(est, gt, lengths=KITTI_LENGTHS, step_size: int = 10) -> KittiResult:
    """KITTI devkit (``evaluate_odometry.cpp``, ``calcSequenceErrors``) segment errors.

    For every ``step_size``-th first frame and each length L: the last frame is the first
    whose ground-truth path distance exceeds the first's by more than L (``>``); the error
    is ``E = (est_f⁻¹ est_l)⁻¹ (gt_f⁻¹ gt_l)``, ``t_err = |t(E)|/L``,
    ``r_err = acos(clip((tr R(E) - 1)/2))/L``. Averages are over all segments of all lengths
    (the devkit's per-sequence number). In float64 where the devkit uses float32; NaN when
    the drive is shorter than every length."""
    est, gt = check_pose_pair(est, gt)
    lengths = np.asarray(lengths, dtype=float).ravel()
    if lengths.size == 0 or np.any(lengths <= 0):
        raise MetricsError(f"kitti_segment_errors: expected positive lengths, got {lengths}")
    step = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(step)])
    first = np.arange(0, len(gt), int(step_size))
    F, L = np.meshgrid(first, lengths, indexing="ij")  # first-frame major, as the devkit
    F, L = F.ravel(), L.ravel()
    last = np.searchsorted(dist, dist[F] + L, side="right")  # first i with dist[i] > d_f + L
    ok = last < len(gt)
    F, L, last = F[ok], L[ok], last[ok]
    d_gt = inv_se3(gt[F]) @ gt[last]
    d_est = inv_se3(est[F]) @ est[last]
    E = inv_se3(d_est) @ d_gt
    t_err = np.linalg.norm(E[:, :3, 3], axis=1) / L
    c = 0.5 * (np.trace(E[:, :3, :3], axis1=1, axis2=2) - 1.0)
    r_err = np.arccos(np.clip(c, -1.0, 1.0)) / L
    segments = np.column_stack([F, last, L, t_err, r_err])
    per_length = {}
    for length in lengths:
        m = L == length
        if m.any():
            per_length[float(length)] = (float(100 * t_err[m].mean()),
                                         float(np.degrees(r_err[m].mean())), int(m.sum()))
    n = len(F)
    t_pct = float(100 * t_err.mean()) if n else float("nan")
    r_dpm = float(np.degrees(r_err.mean())) if n else float("nan")
    return KittiResult(t_pct, r_dpm, n, per_length, segments)


# ---------------------------------------------------------------- association
def associate(t_gt, t_est, max_diff: float = 0.01):
    """Match time stamps as evo's ``associate_trajectories`` (nearest time, no offset).

    Starting from the trajectory with fewer poses (``t_est`` on a tie), each of its stamps is
    matched to the nearest stamp of the other within ``max_diff`` s; unmatched ones are
    dropped. Returns index arrays (i_gt, i_est) of equal length."""
    t_gt = np.asarray(t_gt, dtype=float).ravel()
    t_est = np.asarray(t_est, dtype=float).ravel()
    if t_gt.size == 0 or t_est.size == 0:
        raise MetricsError("associate: expected non-empty time stamp arrays")
    second_longer = t_est.size > t_gt.size
    short, long_ = (t_gt, t_est) if second_longer else (t_est, t_gt)
    if np.all(np.diff(long_) >= 0):
        outside = (short < long_[0] - max_diff) | (short > long_[-1] + max_diff)
        idx = np.minimum(np.searchsorted(long_, short, side="right"), long_.size - 1)
        diff_ub = long_[idx] - short
        diff_lb = np.where(idx > 0, short - long_[np.maximum(idx - 1, 0)], np.inf)
        ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
        lb = ~ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
        keep = ~outside & (ub | lb)
        i_short = np.flatnonzero(keep)
        i_long = np.where(ub, idx, idx - 1)[keep]
    else:  # evo's linear search for unsorted stamps
        diffs = np.abs(long_[None, :] - short[:, None])
        best = np.argmin(diffs, axis=1)
        keep = diffs[np.arange(short.size), best] <= max_diff
        i_short, i_long = np.flatnonzero(keep), best[keep]
    if i_short.size == 0:
        raise MetricsError(f"associate: no time stamps match within {max_diff} s "
                           f"(gt {t_gt[0]:.6f}..{t_gt[-1]:.6f} s, "
                           f"est {t_est[0]:.6f}..{t_est[-1]:.6f} s)")
    return (i_short, i_long) if second_longer else (i_long, i_short)


# ---------------------------------------------------------------- all at once
@dataclass(frozen=True)
class Evaluation:
    """ATE, RPE and KITTI segment errors of one estimate against ground truth.
    ``i_est``/``i_gt``: the associated indices; ``matched_by``: 'time' or 'index'."""

    ate: ATEResult
    rpe: RPEResult
    kitti: KittiResult
    i_est: np.ndarray = field(repr=False)
    i_gt: np.ndarray = field(repr=False)
    n_est: int
    n_gt: int
    matched_by: str

    def as_dict(self) -> dict:
        return {"n_est": self.n_est, "n_gt": self.n_gt, "n_matched": int(self.i_est.size),
                "matched_by": self.matched_by,
                "ate_m": self.ate.as_dict() | {"align": self.ate.align, "scale": self.ate.s},
                "rpe": self.rpe.as_dict(), "kitti": self.kitti.as_dict()}


def evaluate(est, gt, t_est=None, t_gt=None, align: str = "se3", delta=1,
             delta_unit: str = "frames", t_max_diff: float = 0.01,
             lengths=KITTI_LENGTHS) -> Evaluation:
    """ATE (``align``), RPE (``delta``, ``delta_unit``) and KITTI segment errors.

    With both time stamp arrays the poses are associated as :func:`associate`
    (``evo_ape --t_max_diff``); without, by index (equal lengths required). RPE and the KITTI
    segments see the Sim(3) scale when ``align="sim3"`` (as ``evo_rpe -as``); a rigid alignment
    does not change them."""
    est, gt = check_poses(est, "est"), check_poses(gt, "gt")
    kind = _check_align(align)
    if t_est is not None and t_gt is not None:
        i_gt, i_est = associate(t_gt, t_est, t_max_diff)
        by = "time"
    else:
        if len(est) != len(gt):
            raise MetricsError(f"without time stamps the poses are matched by index, so est and "
                               f"gt need the same length; got {len(est)} and {len(gt)}")
        i_est = i_gt = np.arange(len(est))
        by = "index"
    e, g = est[i_est], gt[i_gt]
    result_ate = ate(e, g, kind)
    scaled = align_trajectory(e, g, kind)[0] if kind == "sim3" else e
    result_rpe = rpe(scaled, g, delta, delta_unit)
    result_kitti = kitti_segment_errors(scaled, g, lengths)
    return Evaluation(result_ate, result_rpe, result_kitti, i_est, i_gt, len(est), len(gt), by)
