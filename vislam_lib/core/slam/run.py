"""A whole drive through the joint filter: predict, update, add, marginalize, each step."""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from ..predict import check_motion
from .config import SlamConfig, SlamResult, step_noises
from .landmark_health import GATED, SEED, SEED_DROPPED, UNUSED, UPDATE, LandmarkHealth
from .models import error_model
from .robust import gate_threshold, robust_update, weight_function
from .state import JointState, check_health
from .update import add_landmarks, marginalize

__all__ = ["run_slam"]

_COUNTS = ("observations", "accepted", "rejected_gate", "rejected_geometry", "initialized",
           "marginalized", "reinitialized", "dropped")


def run_slam(ds, config: SlamConfig | None = None, progress=None, T0=None) -> SlamResult:
    """Run the joint EKF over a whole Dataset. ``progress`` wraps the step range
    (e.g. ``tqdm``); ``T0`` is the initial pose (default: ground truth's first, else I)."""
    config = config or SlamConfig()
    if config.blas_threads is None:
        return _run(ds, config, progress, T0)
    with threadpool_limits(limits=config.blas_threads, user_api="blas"):
        return _run(ds, config, progress, T0)


class _Record:
    """What a run keeps of each step."""

    def __init__(self, T: int, M: int, n_obs: int):
        self.landmarks, self.landmark_covs = np.full((M, 3), np.nan), np.zeros((M, 3, 3))
        self.poses, self.pose_covs = np.empty((T, 4, 4)), np.empty((T, 6, 6))
        self.sizes = np.empty(T, dtype=np.intp)
        self.update_time, self.update_rows = np.zeros(T), np.zeros(T, dtype=np.intp)
        self.bias, self.bias_std = np.zeros((T, 3)), np.zeros((T, 3))
        self.nis, self.reprojection = [], []
        self.status = np.full(n_obs, UNUSED, dtype=np.int8)
        self.lost_lm, self.lost_cov = np.full((M, 3), np.nan), np.zeros((M, 3, 3))
        self.counts = dict.fromkeys(_COUNTS, 0)

    def step(self, st: JointState, model, t: int) -> None:
        self.poses[t] = st.mu
        self.pose_covs[t] = model.pose_covariance(st)
        if len(st.bias):
            self.bias[t] = st.bias
            self.bias_std[t] = np.sqrt(np.diagonal(st.Sigma)[st.bias_rows])
        self.sizes[t] = st.n


def _run(ds, config: SlamConfig, progress, T0) -> SlamResult:
    twists, tau = check_motion(ds.twists, ds.tau)
    Ws = step_noises(ds, config, tau)
    V = config.sigma_px**2 * np.eye(4)
    if T0 is None:
        T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
    model = error_model(config.invariant, config.gyro_bias, config.bias_prior_std)
    st = JointState.initial(T0, config.prior_std, ds.n_landmarks, model.bias_std)
    Qb = config.bias_walk**2 * tau
    gate, weigh = gate_threshold(config), weight_function(config)
    health = LandmarkHealth.of(config, ds.n_landmarks, gate)
    rec = _Record(ds.n_steps, ds.n_landmarks, len(ds.obs_step))
    c = rec.counts
    steps = range(ds.n_steps) if progress is None else progress(range(ds.n_steps))
    start = time.perf_counter()
    for t in steps:
        if t > 0:
            model.propagate(st, twists[t - 1], tau[t - 1], Ws[t - 1], Qb[t - 1])
        ids, z = ds.observations_at(t)
        row = ds.step_starts[t] + np.arange(len(ids))
        status = rec.status[row[0]:row[0] + len(ids)] if len(ids) else rec.status[:0]
        c["observations"] += len(ids)
        slots = st.slot_of[ids]
        known = slots >= 0
        if known.any():
            t0 = time.perf_counter()
            out = robust_update(st, model, slots[known], z[known], ds.K_s, ds.cam_T_imu, V,
                                gate, weigh, t, config.limits.min_depth,
                                config.second_order)
            rec.update_time[t] = time.perf_counter() - t0
            rec.update_rows[t] = out.rows
            st.last_seen[slots[known]] = t
            rec.nis.append(out.nis[out.accepted])
            rec.reprojection.append(out.reprojection)
            status[known] = np.where(out.accepted, UPDATE, np.where(out.tested, GATED, UNUSED))
            c["accepted"] += int(out.accepted.sum())
            c["rejected_gate"] += int((out.tested & ~out.accepted).sum())
            c["rejected_geometry"] += int((~out.tested).sum())
            if health is not None:
                bad = health.failing(ids[known], out.tested, out.tested & ~out.accepted)
                c["dropped"] += _drop(st, model, bad, health, rec)
        new = ~known  # a landmark dropped now is seeded again at its next sighting
        if new.any():
            c["reinitialized"] += int(np.isfinite(rec.landmarks[ids[new], 0]).sum())
            n_init = add_landmarks(st, model, ids[new], z[new], ds.K, ds.b, ds.imu_T_cam, V,
                                   config.limits, t)
            seeded = new & (st.slot_of[ids] >= 0)
            status[seeded] = SEED
            if health is not None:
                health.seeded(ids[seeded], row[seeded])
            c["initialized"] += n_init
            c["rejected_geometry"] += int(new.sum()) - n_init
        if config.max_age is not None:
            c["marginalized"] += marginalize(st, model, t - st.last_seen > config.max_age,
                                             rec.landmarks, rec.landmark_covs)
        check_health(st, t, full=bool(config.health_every) and t % config.health_every == 0)
        rec.step(st, model, t)
    runtime = time.perf_counter() - start
    marginalize(st, model, np.ones(len(st.ids), dtype=bool), rec.landmarks, rec.landmark_covs)
    c.update(runtime_s=runtime, update_s=float(rec.update_time.sum()), steps=ds.n_steps,
             max_state=int(rec.sizes.max()))
    with_bias = model.bias_std is not None
    return SlamResult(
        poses=rec.poses, pose_covs=rec.pose_covs, landmarks=rec.landmarks,
        landmark_covs=rec.landmark_covs, initialized=np.isfinite(rec.landmarks[:, 0]),
        nis=np.concatenate(rec.nis) if rec.nis else np.zeros(0),
        reprojection=np.concatenate(rec.reprojection) if rec.reprojection else np.zeros(0),
        state_size=rec.sizes, stats=c, update_time=rec.update_time,
        update_rows=rec.update_rows, gyro_bias=rec.bias if with_bias else None,
        gyro_bias_std=rec.bias_std if with_bias else None, obs_status=rec.status,
    )


def _drop(st: JointState, model, bad, health: LandmarkHealth, rec: _Record) -> int:
    """Take the failing landmarks ``bad`` (ids) out of the state, their (wrong) means kept
    out of the map; their seeds' status becomes SEED_DROPPED. Returns how many."""
    if not len(bad):
        return 0
    drop = np.zeros(len(st.ids), dtype=bool)
    drop[st.slot_of[bad]] = True
    rec.status[health.seed_row[bad]] = SEED_DROPPED
    return marginalize(st, model, drop, rec.lost_lm, rec.lost_cov)
