"""The simulator's world: where the landmarks are, when the camera sees them, and which of
them become feature tracks (used by :func:`vislam_lib.data.sim.simulate`).

- structure: facades in blocks of constant distance with gaps (side streets), poles, and far
  points, along the driven path, none within a clearance of the road;
- visibility: a point is seen when it is in front of the camera, inside both 1408 x 376
  images (:data:`IMAGE_SIZE`) and at a depth in :data:`DEPTH_RANGE`;
- tracks: a landmark is one feature track, started at a step where it is visible and lost
  with a probability per step after a minimum length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["IMAGE_SIZE", "DEPTH_RANGE", "Scene", "structure", "project", "visible",
           "visibility_runs", "tracks"]

IMAGE_SIZE = (1408, 376)  # width, height (px), KITTI-360 rectified
DEPTH_RANGE = (1.5, 60.0)  # m, visible depths


@dataclass(frozen=True)
class Scene:
    """Where the landmarks of a drive are (per metre of path, both sides together)."""

    facade_density: float = 30.0  # candidate points per m of path
    facade_lateral: tuple = (6.0, 25.0)  # m, facade distance from the path, per block
    facade_block: tuple = (15.0, 60.0)  # m, length of a block of constant facade distance
    facade_gap: float = 0.15  # probability that a block has no facade (a side street)
    facade_height: tuple = (-1.0, 12.0)  # m relative to the IMU
    pole_rate: float = 0.08  # poles per m of path
    pole_lateral: tuple = (3.5, 7.0)
    pole_points: int = 4
    pole_height: tuple = (-1.0, 5.0)
    far_density: float = 6.0  # candidate points per m
    far_lateral: tuple = (25.0, 45.0)
    far_height: tuple = (0.0, 25.0)
    clearance: float = 3.0  # m, no landmark closer than this to the path (horizontally)


def structure(poses, arc, rng, scene: Scene):
    """Candidate landmarks (N, 3) world and their arc positions (N,) along the path."""
    L = arc[-1]
    pts, s_all = [], []

    def place(s, lateral, height):
        k = np.clip(np.searchsorted(arc, s), 0, len(arc) - 1)
        P = poses[k]
        fwd = P[:, :3, 0]
        fwd = fwd / np.linalg.norm(fwd, axis=1, keepdims=True)
        left = np.stack([-fwd[:, 1], fwd[:, 0], np.zeros(len(s))], axis=1)
        left /= np.linalg.norm(left, axis=1, keepdims=True)
        up = np.array([0.0, 0.0, 1.0])
        p = P[:, :3, 3] + (s - arc[k])[:, None] * fwd + lateral[:, None] * left \
            + height[:, None] * up
        pts.append(p)
        s_all.append(s)

    for side in (-1.0, 1.0):  # facades: blocks of constant distance, with gaps
        edges = [-20.0]
        while edges[-1] < L + 80:
            edges.append(edges[-1] + rng.uniform(*scene.facade_block))
        edges = np.array(edges)
        dist = rng.uniform(*scene.facade_lateral, len(edges) - 1)
        gap = rng.random(len(edges) - 1) < scene.facade_gap
        n = rng.poisson(scene.facade_density / 2 * (edges[-1] - edges[0]))
        s = rng.uniform(edges[0], edges[-1], n)
        b = np.searchsorted(edges, s, side="right") - 1
        keep = ~gap[b]
        s, b = s[keep], b[keep]
        lateral = side * (dist[b] + rng.normal(0.0, 0.4, len(s)))
        place(s, lateral, rng.uniform(*scene.facade_height, len(s)))
    n_poles = rng.poisson(scene.pole_rate * (L + 100))
    s_pole = rng.uniform(-20, L + 80, n_poles)
    lat_pole = rng.choice([-1.0, 1.0], n_poles) * rng.uniform(*scene.pole_lateral, n_poles)
    k = scene.pole_points
    place(np.repeat(s_pole, k), np.repeat(lat_pole, k),
          rng.uniform(*scene.pole_height, n_poles * k))
    n_far = rng.poisson(scene.far_density * (L + 100))
    s_far = rng.uniform(-20, L + 80, n_far)
    place(s_far, rng.choice([-1.0, 1.0], n_far) * rng.uniform(*scene.far_lateral, n_far),
          rng.uniform(*scene.far_height, n_far))
    pts, s_all = np.concatenate(pts), np.concatenate(s_all)
    # keep the road clear: no point within `clearance` of the driven path
    from scipy.spatial import cKDTree

    d, _ = cKDTree(poses[:, :2, 3]).query(pts[:, :2])
    ok = d >= scene.clearance
    return pts[ok], s_all[ok]


def project(cam_T_world, steps, pts, K_s):
    """Stereo pixels (n, 4) and depth (n,) of points pts (n, 3) seen at steps (n,)."""
    G = cam_T_world[steps]
    q = np.einsum("nij,nj->ni", G[:, :3, :3], pts) + G[:, :3, 3]
    depth = q[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = q[:, 0] / depth, q[:, 1] / depth
        fb = -K_s[2, 3]  # fsu·b
        uL = K_s[0, 0] * x + K_s[0, 2]
        vL = K_s[1, 1] * y + K_s[1, 2]
        uR = uL - fb / depth
    return np.stack([uL, vL, uR, vL], axis=1), depth


def visible(z, depth):
    W, H = IMAGE_SIZE
    return ((depth >= DEPTH_RANGE[0]) & (depth <= DEPTH_RANGE[1])
            & (z[:, 0] >= 0) & (z[:, 0] < W) & (z[:, 2] >= 0) & (z[:, 2] < W)
            & (z[:, 1] >= 0) & (z[:, 1] < H))


def visibility_runs(cam_T_world, arc, pts, s_pts, K_s, back=75.0, ahead=15.0,
                     chunk=4000):
    """For each candidate, its longest run of consecutive visible steps.

    Returns (first_step (N,), length (N,)), length 0 when never visible. Only the steps whose
    arc position is within ``[s - back, s + ahead]`` of the point's are tested."""
    N = len(pts)
    lo = np.searchsorted(arc, s_pts - back)
    hi = np.searchsorted(arc, s_pts + ahead, side="right")
    first = np.zeros(N, np.int64)
    length = np.zeros(N, np.int64)
    for c0 in range(0, N, chunk):
        c1 = min(N, c0 + chunk)
        cnt = np.maximum(hi[c0:c1] - lo[c0:c1], 0)
        tot = int(cnt.sum())
        if tot == 0:
            continue
        cand = np.repeat(np.arange(c0, c1), cnt)
        offs = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        steps = lo[cand] + (np.arange(tot) - np.repeat(offs, cnt))
        z, depth = project(cam_T_world, steps, pts[cand], K_s)
        vis = visible(z, depth)
        same_prev = np.concatenate([[False], cand[1:] == cand[:-1]])
        same_next = np.concatenate([cand[1:] == cand[:-1], [False]])
        prev_vis = np.concatenate([[False], vis[:-1]]) & same_prev
        next_vis = np.concatenate([vis[1:], [False]]) & same_next
        starts = np.nonzero(vis & ~prev_vis)[0]
        ends = np.nonzero(vis & ~next_vis)[0]
        if len(starts) == 0:
            continue
        run_len = ends - starts + 1
        run_cand = cand[starts]
        order = np.lexsort((-run_len, run_cand))  # per candidate, longest (then first) run
        run_cand, run_len, run_start = run_cand[order], run_len[order], steps[starts][order]
        u, i = np.unique(run_cand, return_index=True)
        first[u] = run_start[i]
        length[u] = run_len[i]
    return first, length


def tracks(first, length, n_steps, rng, new_tracks, dropout, min_track):
    """Choose the feature tracks: about ``new_tracks`` new ones per step among the candidates.

    Each usable candidate (visible for ≥ min_track steps) gets a start step uniform in its
    visible run and a length ``min_track - 1 + Geometric(dropout)`` cut at the end of the run;
    at each step a Poisson(new_tracks) number of the candidates starting there is kept.
    Returns (candidate index, start, length) of the kept tracks, ordered by start."""
    # a candidate already visible at step 0 may have been tracked since before the drive
    # starts: its run is extended back by `lead` steps, and tracks are cut at step 0
    lead = 4 * int(np.ceil(1 / dropout))
    ok = np.nonzero((length >= min_track) | ((first == 0) & (length > 0)))[0]
    f, n = first[ok].copy(), length[ok].copy()
    f[f == 0] -= lead
    n[f < 0] += lead
    start = f + np.floor(rng.random(len(ok)) * np.maximum(n - min_track + 1, 1)).astype(np.int64)
    want = min_track - 1 + rng.geometric(dropout, len(ok))
    L = np.minimum(want, f + n - start)
    tie = rng.random(len(ok))
    order = np.lexsort((tie, start))
    ok, start, L = ok[order], start[order], L[order]
    slot = np.clip(start + lead, 0, n_steps + lead - 1)  # steps -lead .. n_steps-1
    counts = np.bincount(slot, minlength=n_steps + lead)
    bounds = np.concatenate([[0], np.cumsum(counts)])
    rank = np.arange(len(start)) - bounds[slot]
    quota = rng.poisson(new_tracks, n_steps + lead)
    keep = (start < n_steps) & (rank < quota[slot])
    cut = np.maximum(-start, 0)  # steps before the drive
    L = L - cut
    start = start + cut
    keep &= L >= min_track
    return ok[keep], start[keep], L[keep]
