"""The Kalman filter, from one dimension to planar SLAM (lesson 00).

In teaching order:

- the g-h filter: ``gh_filter``;
- one dimension, as Bayes' rule on Gaussians: ``gaussian_add`` (predict: variances add),
  ``gaussian_multiply`` (update: the product of prior and likelihood), ``kf_1d`` (the two,
  over a sequence);
- the linear filter in n dimensions: ``constant_velocity_model`` (F, Q of a white-noise
  acceleration), ``kf_predict`` (``P ← F P Fᵀ + Q``), ``innovation_update`` and ``kf_update``
  (the gain through a Cholesky factor of S and the symmetric downdate ``P - BᵀB``, the same
  form as the joint filter of lesson 04; they return the NIS), ``run_kf`` over a sequence;
- the planar EKF: ``wrap_angle``, ``unicycle_motion`` and ``unicycle_jacobians`` (pose
  ``[x, y, θ]``, control ``[v, ω]``), ``range_bearing`` and ``range_bearing_jacobians``,
  ``init_landmark`` (the inverse observation and its Jacobians), ``planar_slam_step`` and
  ``run_planar_slam`` (the joint state of pose and landmarks, 2-D SLAM).

Every function takes plain arrays; batch dimensions lead where it matters (``...``).

>>> import numpy as np
>>> x, P = kf_predict(np.zeros(2), np.eye(2), *constant_velocity_model(1.0, 0.0))
>>> P
array([[2., 1.],
       [1., 1.]])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FilterHealthError, InputError

__all__ = [
    "gh_filter",
    "gaussian_add",
    "gaussian_multiply",
    "kf_1d",
    "constant_velocity_model",
    "kf_predict",
    "innovation_update",
    "kf_update",
    "run_kf",
    "wrap_angle",
    "unicycle_motion",
    "unicycle_jacobians",
    "range_bearing",
    "range_bearing_jacobians",
    "init_landmark",
    "PlanarSlamState",
    "PlanarSlamResult",
    "planar_slam_step",
    "run_planar_slam",
    "innovation_cholesky",
]


# ------------------------------------------------------------------ the g-h filter
def gh_filter(z, x0: float, dx0: float, g: float, h: float, dt: float = 1.0):
    """The g-h filter on measurements ``z`` (T, ...): predict with the current rate, then move
    the estimate by ``g`` and the rate by ``h / dt`` times the residual. Returns the estimates
    and the rates after each measurement, both of the shape of ``z``.

    >>> x, dx = gh_filter([1.0, 2.0, 3.0], x0=0.0, dx0=1.0, g=0.5, h=0.5)
    >>> x, dx
    (array([1., 2., 3.]), array([1., 1., 1.]))
    """
    z = np.asarray(z, dtype=float)
    x = np.full(z.shape[1:], float(x0))
    dx = np.full(z.shape[1:], float(dx0))
    xs, dxs = np.empty_like(z), np.empty_like(z)
    for k in range(len(z)):
        x_pred = x + dx * dt
        r = z[k] - x_pred
        dx = dx + h * r / dt
        x = x_pred + g * r
        xs[k], dxs[k] = x, dx
    return xs, dxs


# ------------------------------------------------------------------ one dimension
def gaussian_add(mean, var, move, move_var):
    """Predict in 1-D: the sum of two independent Gaussians, ``N(mean + move, var +
    move_var)``. Returns (mean, var).

    >>> gaussian_add(10.0, 4.0, 1.0, 2.0)
    (11.0, 6.0)
    """
    return mean + move, var + move_var


def gaussian_multiply(mean, var, z, z_var):
    """Update in 1-D: the normalised product of the prior ``N(mean, var)`` and the likelihood
    ``N(z, z_var)``, with the gain ``K = var / (var + z_var)``: ``mean + K (z - mean)``,
    ``(1 - K) var``. Returns (mean, var).

    >>> gaussian_multiply(10.0, 4.0, 12.0, 4.0)
    (11.0, 2.0)
    """
    K = var / (var + z_var)
    return mean + K * (z - mean), (1 - K) * var


def kf_1d(z, q, r, x0=None, p0=None):
    """The 1-D filter of a random walk (process variance ``q`` per step) measured with
    variance ``r``, over measurements ``z`` (T, ...): at each step ``gaussian_add`` then
    ``gaussian_multiply``. It starts from ``x0``, ``p0`` (default: the first measurement,
    ``r``, so the first step is a measurement only). q and r broadcast against ``z[0]``.
    Returns the estimates, variances and gains (each (T, ...)); the first gain is 1.

    >>> x, p, K = kf_1d(np.zeros(60), 1.0, 1.0)
    >>> round(float(K[-1]), 6), round(float(p[-1]), 6)  # the golden ratio: K²/(1-K) = Q/R
    (0.618034, 0.618034)
    """
    z = np.asarray(z, dtype=float)
    shape = np.broadcast_shapes(z.shape[1:], np.shape(q), np.shape(r))
    if x0 is None:
        mean, var, k0 = np.broadcast_to(z[0], shape).astype(float), \
            np.broadcast_to(r, shape).astype(float), 1
    else:
        mean, var, k0 = np.broadcast_to(x0, shape).astype(float), \
            np.broadcast_to(p0, shape).astype(float), 0
    xs, ps, gains = (np.empty((len(z), *shape)) for _ in range(3))
    if k0:
        xs[0], ps[0], gains[0] = mean, var, 1.0
    for k in range(k0, len(z)):
        mean, prior = gaussian_add(mean, var, 0.0, q)
        gains[k] = prior / (prior + r)
        mean, var = gaussian_multiply(mean, prior, z[k], r)
        xs[k], ps[k] = mean, var
    return xs, ps, gains


# ------------------------------------------------------------------ n dimensions
def constant_velocity_model(dt: float, q: float):
    """F (2, 2) and Q (2, 2) of a constant-velocity state ``[position, velocity]`` driven by
    white-noise acceleration of spectral density ``q``:
    ``F = [[1, dt], [0, 1]]``, ``Q = q [[dt³/3, dt²/2], [dt²/2, dt]]``.

    >>> F, Q = constant_velocity_model(2.0, 3.0)
    >>> F, Q
    (array([[1., 2.],
           [0., 1.]]), array([[8., 6.],
           [6., 6.]]))
    """
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    return F, Q


def kf_predict(x, P, F, Q):
    """``x ← F x``, ``P ← F P Fᵀ + Q``. x (..., n), P (..., n, n), F and Q (n, n).

    >>> kf_predict(np.array([1.0]), np.array([[2.0]]), np.array([[1.0]]), np.array([[0.5]]))
    (array([1.]), array([[2.5]]))
    """
    x = np.asarray(x, dtype=float) @ np.asarray(F).T
    P = F @ np.asarray(P, dtype=float) @ np.asarray(F).T + Q
    return x, P


def innovation_cholesky(S, where: str = "Kalman update"):
    """The lower Cholesky factor L (..., m, m) of the innovation covariance S, or a
    :class:`FilterHealthError` naming ``where`` (the update, its step) when S is not
    positive definite."""
    try:
        return np.linalg.cholesky(S)
    except np.linalg.LinAlgError as err:
        m = np.shape(S)[-1]
        raise FilterHealthError(f"{where}: the innovation covariance S "
                                f"({m}x{m}) is not positive definite") from err


def innovation_update(x, P, r, H, R):
    """The Kalman update for the residual ``r = z - h(x)`` (..., m) with the Jacobian H
    (..., m, n) and the noise R (m, m): ``S = H P Hᵀ + R = L Lᵀ``, ``B = L⁻¹ H P``,
    ``y = L⁻¹ r``; then ``x + Bᵀ y`` (= x + K r with ``K = P Hᵀ S⁻¹``), ``P - Bᵀ B``
    (= (I - K H) P, symmetric by construction) and the NIS ``rᵀ S⁻¹ r = |y|²``.
    Returns (x (..., n), P (..., n, n), nis (...)); S is never inverted.

    >>> x, P, nis = innovation_update(np.zeros(1), np.eye(1), np.array([2.0]), np.eye(1),
    ...                               np.eye(1))
    >>> x, P, round(float(nis), 12)
    (array([1.]), array([[0.5]]), 2.0)
    """
    P = np.asarray(P, dtype=float)
    H = np.asarray(H, dtype=float)
    HP = H @ P
    S = HP @ np.swapaxes(H, -1, -2) + R
    L = innovation_cholesky(S)
    B = np.linalg.solve(L, HP)  # (..., m, n)
    y = np.linalg.solve(L, np.asarray(r, dtype=float)[..., None])[..., 0]  # (..., m)
    x = np.asarray(x, dtype=float) + np.einsum("...mn,...m->...n", B, y)
    P = P - np.swapaxes(B, -1, -2) @ B
    return x, P, np.einsum("...m,...m->...", y, y)


def kf_update(x, P, z, H, R):
    """The linear Kalman update with the measurement ``z = H x + v``, ``v ~ N(0, R)``:
    :func:`innovation_update` with ``r = z - H x``. Returns (x, P, nis).

    >>> x, P, nis = kf_update(np.zeros(2), np.eye(2), np.array([1.0]),
    ...                       np.array([[1.0, 0.0]]), np.array([[1.0]]))
    >>> x, np.diag(P), round(float(nis), 12)
    (array([0.5, 0. ]), array([0.5, 1. ]), 0.5)
    """
    x = np.asarray(x, dtype=float)
    H = np.asarray(H, dtype=float)
    return innovation_update(x, P, np.asarray(z, dtype=float) - x @ H.T, H, R)


def run_kf(zs, x0, P0, F, Q, H, R):
    """The linear filter over measurements ``zs`` (T, ..., m): predict, then update, at every
    step (the batch dimensions ``...`` are independent runs). Returns the estimates
    (T, ..., n), covariances (T, ..., n, n) and NIS (T, ...), after each update.

    >>> F, Q = constant_velocity_model(1.0, 0.01)
    >>> xs, Ps, nis = run_kf(np.arange(1.0, 6.0)[:, None], [0.0, 1.0], np.eye(2), F, Q,
    ...                      np.array([[1.0, 0.0]]), np.array([[1.0]]))
    >>> xs[-1].round(6) + 0.0, nis.round(6) + 0.0
    (array([5., 1.]), array([0., 0., 0., 0., 0.]))
    """
    zs = np.asarray(zs, dtype=float)
    batch = zs.shape[1:-1]
    x = np.broadcast_to(np.asarray(x0, dtype=float), (*batch, len(F))).copy()
    P = np.broadcast_to(np.asarray(P0, dtype=float), (*batch, len(F), len(F))).copy()
    xs = np.empty((len(zs), *x.shape))
    Ps = np.empty((len(zs), *P.shape))
    nis = np.empty((len(zs), *batch))
    for k, z in enumerate(zs):
        x, P = kf_predict(x, P, F, Q)
        x, P, nis[k] = kf_update(x, P, z, H, R)
        xs[k], Ps[k] = x, P
    return xs, Ps, nis


# ------------------------------------------------------------------ the planar EKF
def wrap_angle(a):
    """Angles to [-π, π).

    >>> float(wrap_angle(3 * np.pi / 2))
    -1.5707963267948966
    """
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def unicycle_motion(x, u, dt: float):
    """One step of the unicycle: pose ``x = [px, py, θ]`` (..., 3), control ``u = [v, ω]``
    (..., 2) held for ``dt``: ``[px + v dt cos θ, py + v dt sin θ, θ + ω dt]`` (θ wrapped).

    >>> unicycle_motion(np.array([0.0, 0.0, np.pi / 2]), np.array([2.0, 0.0]), 0.5).round(4)
    array([0.    , 1.    , 1.5708])
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v, w, th = u[..., 0], u[..., 1], x[..., 2]
    return np.stack([x[..., 0] + v * dt * np.cos(th), x[..., 1] + v * dt * np.sin(th),
                     wrap_angle(th + w * dt)], axis=-1)


def unicycle_jacobians(x, u, dt: float):
    """Jacobians of :func:`unicycle_motion` at (x, u): ``F = ∂f/∂x`` (..., 3, 3) and
    ``G = ∂f/∂u`` (..., 3, 2). The process noise of a control noise ``M`` is ``G M Gᵀ``.

    >>> F, G = unicycle_jacobians(np.zeros(3), np.array([1.0, 0.0]), 1.0)
    >>> F[:, 2] + 0.0, G[:, 0]
    (array([0., 1., 1.]), array([1., 0., 0.]))
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
    v = u[..., 0]
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    F = np.broadcast_to(np.eye(3), (*batch, 3, 3)).copy()
    F[..., 0, 2] = -v * dt * s
    F[..., 1, 2] = v * dt * c
    G = np.zeros((*batch, 3, 2))
    G[..., 0, 0] = dt * c
    G[..., 1, 0] = dt * s
    G[..., 2, 1] = dt
    return F, G


def range_bearing(x, m):
    """Range and bearing of landmarks ``m`` (..., 2) seen from the pose ``x = [px, py, θ]``
    (3,) or (..., 3): ``[|m - p|, atan2(dy, dx) - θ]`` (..., 2), the bearing wrapped.

    >>> range_bearing(np.array([0.0, 0.0, np.pi / 2]), np.array([[3.0, 4.0]])).round(4)
    array([[ 5.    , -0.6435]])
    """
    x = np.asarray(x, dtype=float)
    d = np.asarray(m, dtype=float) - x[..., :2]
    r = np.hypot(d[..., 0], d[..., 1])
    return np.stack([r, wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - x[..., 2])], axis=-1)


def range_bearing_jacobians(x, m):
    """Jacobians of :func:`range_bearing` for landmarks ``m`` (..., 2) from the pose x (3,):
    ``H_x`` (..., 2, 3) and ``H_m`` (..., 2, 2). With ``d = m - p``, ``q = |d|²``:
    ``H_m = [[dx, dy] / √q, [-dy, dx] / q]`` and ``H_x = [-H_m, [0, -1]ᵀ]``.

    >>> Hx, Hm = range_bearing_jacobians(np.zeros(3), np.array([2.0, 0.0]))
    >>> Hx + 0.0, Hm + 0.0
    (array([[-1. ,  0. ,  0. ],
           [ 0. , -0.5, -1. ]]), array([[1. , 0. ],
           [0. , 0.5]]))
    """
    x = np.asarray(x, dtype=float)
    d = np.asarray(m, dtype=float) - x[:2]
    q = np.einsum("...i,...i->...", d, d)
    r = np.sqrt(q)
    Hm = np.empty((*d.shape[:-1], 2, 2))
    Hm[..., 0, 0] = d[..., 0] / r
    Hm[..., 0, 1] = d[..., 1] / r
    Hm[..., 1, 0] = -d[..., 1] / q
    Hm[..., 1, 1] = d[..., 0] / q
    Hx = np.zeros((*d.shape[:-1], 2, 3))
    Hx[..., :2] = -Hm
    Hx[..., 1, 2] = -1.0
    return Hx, Hm


def init_landmark(x, z):
    """The inverse observation: the landmark (..., 2) at range and bearing ``z = [r, b]``
    (..., 2) from the pose x (3,) or (..., 3), ``p + r [cos(θ + b), sin(θ + b)]``, with its
    Jacobians ``J_x`` (..., 2, 3) and ``J_z`` (..., 2, 2). A new landmark enters the filter with
    the covariance ``J_x P_xx J_xᵀ + J_z R J_zᵀ`` and the cross-covariance ``J_x P_x·``.

    >>> m, Jx, Jz = init_landmark(np.array([1.0, 0.0, 0.0]), np.array([2.0, np.pi / 2]))
    >>> m.round(6), Jz.round(6)
    (array([1., 2.]), array([[ 0., -2.],
           [ 1.,  0.]]))
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    r, a = z[..., 0], x[..., 2] + z[..., 1]
    c, s = np.cos(a), np.sin(a)
    m = np.stack([x[..., 0] + r * c, x[..., 1] + r * s], axis=-1)
    batch = np.broadcast_shapes(x.shape[:-1], z.shape[:-1])
    Jz = np.empty((*batch, 2, 2))
    Jz[..., 0, 0], Jz[..., 0, 1] = c, -r * s
    Jz[..., 1, 0], Jz[..., 1, 1] = s, r * c
    Jx = np.zeros((*batch, 2, 3))
    Jx[..., 0, 0] = Jx[..., 1, 1] = 1.0
    Jx[..., :, 2] = Jz[..., :, 1]
    return m, Jx, Jz


# ------------------------------------------------------------------ planar SLAM
@dataclass
class PlanarSlamState:
    """The joint state: ``x = [px, py, θ, m₁x, m₁y, ...]`` (3 + 2k,), its covariance ``P``,
    and ``ids`` (k,), the landmark id of each landmark slot in the order they were seen."""

    x: np.ndarray
    P: np.ndarray
    ids: np.ndarray

    def rows(self, slots):
        """State rows (n, 2) of the landmark slots (n,)."""
        return 3 + 2 * np.asarray(slots)[:, None] + np.arange(2)


@dataclass
class PlanarSlamResult:
    """A planar SLAM run of T steps over M landmark ids: the poses (T+1, 3) and their
    covariances (T+1, 3, 3); the landmark means (T+1, M, 2) and marginal covariances
    (T+1, M, 2, 2), NaN before a landmark is first seen; the NIS of every accepted
    observation (n,) and the count of observations, accepted and gated."""

    poses: np.ndarray
    pose_covs: np.ndarray
    landmarks: np.ndarray
    landmark_covs: np.ndarray
    nis: np.ndarray
    n_obs: int
    n_gated: int


def planar_slam_step(st: PlanarSlamState, u, dt: float, M, ids, z, R,
                     gate: float | None = None) -> tuple[np.ndarray, int]:
    """One EKF step of planar SLAM, in place on ``st``: predict the pose with the control u
    (2,) and its noise M (2, 2) (only the pose rows and columns change: ``P_pp ← F P_pp Fᵀ +
    G M Gᵀ``, ``P_pm ← F P_pm``); gate each observation ``z`` (k, 2) of a known landmark by
    its own NIS (2 dof, ``gate`` None: no gate), update with the accepted ones at once; then
    add the landmarks seen for the first time (:func:`init_landmark`). Returns (NIS of the
    accepted (a,), number gated)."""
    ids = np.asarray(ids)
    z = np.asarray(z, dtype=float).reshape(-1, 2)
    # predict
    F, G = unicycle_jacobians(st.x[:3], u, dt)
    st.x[:3] = unicycle_motion(st.x[:3], u, dt)
    P = st.P
    P[:3, :] = F @ P[:3, :]
    P[:, :3] = P[:, :3] @ F.T
    P[:3, :3] += G @ M @ G.T
    # update with the known landmarks
    slot_of = {int(i): s for s, i in enumerate(st.ids)}
    known = np.array([int(i) in slot_of for i in ids], dtype=bool)
    nis_acc, n_gated = np.zeros(0), 0
    if known.any():
        slots = np.array([slot_of[int(i)] for i in ids[known]])
        rows = st.rows(slots)
        m = st.x[rows]
        Hx, Hm = range_bearing_jacobians(st.x[:3], m)
        r = z[known] - range_bearing(st.x[:3], m)
        r[:, 1] = wrap_angle(r[:, 1])
        k, n = len(slots), len(st.x)
        H = np.zeros((k, 2, n))
        H[:, :, :3] = Hx
        H[np.arange(k)[:, None, None], np.arange(2)[None, :, None], rows[:, None, :]] = Hm
        # each observation's own NIS, for the gate
        _, _, nis = innovation_update(np.zeros((k, n)), P, r, H, R)
        ok = np.ones(k, bool) if gate is None else nis <= gate
        n_gated = int((~ok).sum())
        if ok.any():
            Ha = H[ok].reshape(-1, n)
            Ra = np.kron(np.eye(int(ok.sum())), R)
            dx, P, _ = innovation_update(np.zeros(n), P, r[ok].reshape(-1), Ha, Ra)
            st.x += dx
            st.x[2] = wrap_angle(st.x[2])
        nis_acc = nis[ok]
    # new landmarks
    new = ~known
    if new.any():
        mz, Jx, Jz = init_landmark(st.x[:3], z[new])
        k, n = len(mz), len(st.x)
        Pxa = np.einsum("kij,jn->kin", Jx, P[:3, :]).reshape(2 * k, n)  # J_x P_x·
        Pnn = np.einsum("kij,jl,mnl->kimn", Jx, P[:3, :3], Jx)  # J_x P_xx J_xᵀ, all pairs
        Pnn[np.arange(k), :, np.arange(k), :] += Jz @ R @ np.swapaxes(Jz, 1, 2)
        Pnn = Pnn.reshape(2 * k, 2 * k)
        P = np.block([[P, Pxa.T], [Pxa, Pnn]])
        st.x = np.concatenate([st.x, mz.ravel()])
        st.ids = np.concatenate([st.ids, ids[new]]).astype(int)
    st.P = P
    return nis_acc, n_gated


def run_planar_slam(controls, dt: float, M, R, x0, P0=None, obs_step=None, obs_id=None,
                    obs_z=None, n_landmarks: int | None = None,
                    gate: float | None = None) -> PlanarSlamResult:
    """Planar SLAM over T controls (T, 2) with the observations given row by row:
    ``obs_step`` (n,) the step (1..T) after whose prediction they arrive, ``obs_id`` (n,)
    the landmark id (0..M-1), ``obs_z`` (n, 2) range and bearing. Without observations it
    is dead reckoning with its growing covariance. Returns a :class:`PlanarSlamResult`.

    >>> res = run_planar_slam(np.tile([1.0, 0.0], (10, 1)), 0.1, np.diag([0.01, 0.001]),
    ...                       np.diag([0.01, 0.001]), np.zeros(3))
    >>> res.poses[-1].round(6), bool(res.pose_covs[-1, 1, 1] > res.pose_covs[1, 1, 1])
    (array([1., 0., 0.]), True)
    """
    controls = np.asarray(controls, dtype=float)
    T = len(controls)
    if controls.shape != (T, 2):
        raise InputError(f"run_planar_slam: expected controls of shape (T, 2), got "
                         f"{controls.shape}")
    if obs_step is None:
        obs_step, obs_id, obs_z = np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2))
    obs_step, obs_id = np.asarray(obs_step, dtype=int), np.asarray(obs_id, dtype=int)
    obs_z = np.asarray(obs_z, dtype=float).reshape(-1, 2)
    if np.any(np.diff(obs_step) < 0):
        raise InputError("run_planar_slam: expected observations sorted by step")
    n_lm = int(n_landmarks if n_landmarks is not None
               else (obs_id.max() + 1 if len(obs_id) else 0))
    P0 = np.zeros((3, 3)) if P0 is None else np.asarray(P0, dtype=float)
    st = PlanarSlamState(np.asarray(x0, dtype=float).copy(), P0.copy(), np.zeros(0, int))
    poses, pose_covs = np.empty((T + 1, 3)), np.empty((T + 1, 3, 3))
    lms = np.full((T + 1, n_lm, 2), np.nan)
    lm_covs = np.full((T + 1, n_lm, 2, 2), np.nan)
    poses[0], pose_covs[0] = st.x[:3], st.P[:3, :3]
    bounds = np.searchsorted(obs_step, np.arange(T + 2))
    all_nis, n_obs, n_gated = [], 0, 0
    for t in range(1, T + 1):
        sl = slice(bounds[t], bounds[t + 1])
        nis, g = planar_slam_step(st, controls[t - 1], dt, M, obs_id[sl], obs_z[sl], R, gate)
        all_nis.append(nis)
        n_obs += sl.stop - sl.start
        n_gated += g
        poses[t], pose_covs[t] = st.x[:3], st.P[:3, :3]
        if len(st.ids):
            rows = st.rows(np.arange(len(st.ids)))
            lms[t, st.ids] = st.x[rows]
            lm_covs[t, st.ids] = st.P[rows[:, :, None], rows[:, None, :]]
    return PlanarSlamResult(poses, pose_covs, lms, lm_covs,
                            np.concatenate(all_nis) if all_nis else np.zeros(0), n_obs, n_gated)
