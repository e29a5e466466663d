"""The motion model under diagnosis and the twists it gives (the equations are in the
package docstring, :mod:`vislam_lib.experiments.diagnose`).

:class:`MotionModel` holds the corrections of the measured twists, :func:`corrected_twists`
applies them (:func:`corrected_twists_jacobian`: their Jacobian with respect to the free
parameters), :func:`relative_poses` and :func:`dead_reckon` turn them into poses, and
:func:`compose_steps` chains one-step poses over spans of several steps. The helpers below
map the free parameters of a fit to and from a vector.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ...core.errors import InputError
from ...core.lie import exp_se3, exp_so3, hat, right_jacobian_so3
from ...data import Dataset

__all__ = ["MotionModel", "PARAMETERS", "corrected_twists", "corrected_twists_jacobian",
           "relative_poses", "compose_steps", "dead_reckon"]


@dataclass(frozen=True)
class MotionModel:
    """Corrections of the measured twists (the equations are in the module docstring).

    gyro_bias: (3,) rad/s, in the gyro frame, ``ω_meas = ... + b``;
    omega_rotation: (3,) rotation vector of R, ``ω_meas = R ω`` (gyro frame vs velocity frame);
    velocity_scale: s, ``v_meas = s v``;
    time_offset: δt (s): the twist over ``[t_k, t_{k+1}]`` is ``u_meas(t_k + δt)`` (δt > 0:
    the velocities are reported δt late);
    extrinsic_rotation: (3,) rotation vector of R_e, rotating both v and ω (the camera is at
    ``R_e⁻¹ imu_T_cam``);
    sample_shift: integer j, the twist over ``[t_k, t_{k+1}]`` starts from sample ``k + j``
    (clamped to the drive).
    """

    gyro_bias: tuple = (0.0, 0.0, 0.0)
    omega_rotation: tuple = (0.0, 0.0, 0.0)
    velocity_scale: float = 1.0
    time_offset: float = 0.0
    extrinsic_rotation: tuple = (0.0, 0.0, 0.0)
    sample_shift: int = 0

    def as_dict(self) -> dict:
        return {f.name: np.atleast_1d(np.asarray(getattr(self, f.name), float))
                for f in fields(self)}


#: the parameters a fit can free: for a vector, the components fitted (the others keep the
#: base value); None for a scalar. Left out: a roll of R_e (v is almost along x, and for ω a
#: roll of R_e is a roll of R) and a rotation of R about z (it mixes ω_x and ω_y only,
#: which a car hardly excites: the fit is then degenerate)
PARAMETERS = {
    "gyro_bias": (0, 1, 2),
    "omega_rotation": (0, 1),
    "velocity_scale": None,
    "time_offset": None,
    "extrinsic_rotation": (1, 2),
}

#: typical sizes of the parameters (the fits' convergence test)
_X_SCALE = {"gyro_bias": 1e-2, "omega_rotation": 1e-1, "velocity_scale": 1e-2,
            "time_offset": 1e-2, "extrinsic_rotation": 1e-2}


def _size(name) -> int:
    comps = PARAMETERS[name]
    return 1 if comps is None else len(comps)


def _model_from_vector(theta, free, base: MotionModel) -> MotionModel:
    kw, i = {}, 0
    for name in free:
        n = _size(name)
        x = np.asarray(theta[i:i + n], float)
        i += n
        comps = PARAMETERS[name]
        if comps is None:
            kw[name] = float(x[0])
        else:
            vec = np.array(getattr(base, name), float)
            vec[list(comps)] = x
            kw[name] = tuple(float(c) for c in vec)
    return replace(base, **kw)


def _vector_from_model(model: MotionModel, free) -> np.ndarray:
    d = model.as_dict()
    out = [d[name] if PARAMETERS[name] is None else d[name][list(PARAMETERS[name])]
           for name in free]
    return np.concatenate(out) if out else np.zeros(0)


def _labels(free) -> list:
    out = []
    for name in free:
        comps = PARAMETERS[name]
        out += [name] if comps is None else [f"{name}[{i}]" for i in comps]
    return out


def _check_free(free) -> tuple:
    free = (free,) if isinstance(free, str) else tuple(free)
    bad = [f for f in free if f not in PARAMETERS]
    if bad:
        raise InputError(f"unknown model parameter(s) {bad}; expected some of {list(PARAMETERS)}")
    return free


def _u_dot(ds: Dataset) -> np.ndarray:
    """(T, 6) smoothed time derivative of the measured twists: a Savitzky-Golay derivative
    over 15 samples (quadratic). Filtering only the derivative, and strongly, keeps the noise
    of the samples out of a time-offset fit (noise in the regressor would shrink δt)."""
    from scipy.signal import savgol_filter

    if ds.n_steps < 15:
        raise InputError(f"a time offset needs at least 15 steps, got {ds.n_steps}")
    return savgol_filter(ds.twists, 15, 2, deriv=1, delta=float(np.median(ds.tau)), axis=0)


def _rows(ds: Dataset, shift: int) -> np.ndarray:
    """(T-1,) the sample of each step: ``k + shift``, clamped to the drive."""
    return np.clip(np.arange(ds.n_steps - 1) + int(shift), 0, ds.n_steps - 1)


def _twist_at(ds: Dataset, dt: float, shift: int = 0, u_dot=None) -> np.ndarray:
    """(T-1, 6) measured twists for the steps: sample ``k + shift`` moved by a time offset,
    ``u + δt u̇`` (first order; u̇ from :func:`_u_dot` unless given)."""
    rows = _rows(ds, shift)
    u = ds.twists[rows]
    if dt == 0.0:
        return u
    u_dot = _u_dot(ds) if u_dot is None else u_dot
    return u + dt * u_dot[rows]


def corrected_twists(ds: Dataset, model: MotionModel | None = None, u_dot=None) -> np.ndarray:
    """(T-1, 6) twists ``[v; ω]`` (IMU frame) that drive step k -> k+1 under ``model``
    (``u_dot``: a precomputed :func:`_u_dot`, to save time in fits)."""
    model = model or MotionModel()
    u = _twist_at(ds, float(model.time_offset), int(model.sample_shift), u_dot)
    Re = exp_so3(np.asarray(model.extrinsic_rotation, float))
    R = exp_so3(np.asarray(model.omega_rotation, float))
    v = u[:, :3] @ Re / float(model.velocity_scale)  # R_eᵀ v / s, row-wise
    w = (u[:, 3:] - np.asarray(model.gyro_bias, float)) @ Re @ R  # Rᵀ R_eᵀ (ω - b)
    return np.concatenate([v, w], axis=1)


def corrected_twists_jacobian(ds: Dataset, model: MotionModel | None = None,
                              free=tuple(PARAMETERS), u_dot=None) -> np.ndarray:
    """(T-1, 6, p) Jacobian of :func:`corrected_twists` ``[v; ω]`` with respect to the free
    components, in the order of ``_labels(free)`` (``u_dot`` as there).

    With ``R = exp(φ_R^)``, ``R_e = exp(φ_e^)``: a rotation vector moves as ``exp(φ + dφ) =
    exp(φ) exp((J_r(φ) dφ)^)``, so ``d(exp(φ)ᵀ x) = (exp(φ)ᵀ x)^ J_r(φ) dφ``; and
    ``Rᵀ x^ = (Rᵀ x)^ Rᵀ``::

        dω/db = -Rᵀ R_eᵀ,   dω/dφ_R = ω^ J_r(φ_R),   dv/ds = -v / s,
        dv/dδt = R_eᵀ u̇_v / s,   dω/dδt = Rᵀ R_eᵀ u̇_ω,
        dv/dφ_e = v^ J_r(φ_e),   dω/dφ_e = ω^ Rᵀ J_r(φ_e),

    every other block zero (u̇ at the rows of :func:`_twist_at`)."""
    model = model or MotionModel()
    free = _check_free(free)
    u = corrected_twists(ds, model, u_dot)
    v, w = u[:, :3], u[:, 3:]
    phi_e = np.asarray(model.extrinsic_rotation, float)
    phi_R = np.asarray(model.omega_rotation, float)
    Re, R, s = exp_so3(phi_e), exp_so3(phi_R), float(model.velocity_scale)
    J = np.zeros((len(u), 6, len(_labels(free))))
    col = 0
    for name in free:
        comps = [0] if PARAMETERS[name] is None else list(PARAMETERS[name])
        c, col = slice(col, col + len(comps)), col + len(comps)
        if name == "gyro_bias":
            J[:, 3:, c] = -(Re @ R).T[:, comps]
        elif name == "omega_rotation":
            J[:, 3:, c] = _hat_times(w, right_jacobian_so3(phi_R)[:, comps])
        elif name == "velocity_scale":
            J[:, :3, c] = -v[:, :, None] / s
        elif name == "time_offset":
            ud = (_u_dot(ds) if u_dot is None else u_dot)[_rows(ds, model.sample_shift)]
            J[:, :3, c] = (ud[:, :3] @ Re / s)[:, :, None]
            J[:, 3:, c] = (ud[:, 3:] @ Re @ R)[:, :, None]
        elif name == "extrinsic_rotation":
            Jr = right_jacobian_so3(phi_e)[:, comps]
            J[:, :3, c] = _hat_times(v, Jr)
            J[:, 3:, c] = _hat_times(w, R.T @ Jr)
    return J


def _hat_times(x, A) -> np.ndarray:
    """(n, 3, m) ``x^ A`` for rows x (n, 3) and A (3, m): linear in x, ``Σ_k x_k (e_k^ A)``,
    one matrix product."""
    return (x @ (hat(np.eye(3)) @ A).reshape(3, -1)).reshape(len(x), 3, -1)


def relative_poses(ds: Dataset, model: MotionModel | None = None, still=None) -> np.ndarray:
    """(T-1, 4, 4) model relative poses ``ΔT_k = exp(τ_k u_k^) = T_k⁻¹ T_{k+1}``; steps where
    the (T-1,) bool mask ``still`` is True do not move (e.g. repeated frames)."""
    u = corrected_twists(ds, model)
    if still is not None:
        u = np.where(np.asarray(still, bool)[:, None], 0.0, u)
    return exp_se3(ds.tau[:, None] * u)


def compose_steps(D, gap: int) -> np.ndarray:
    """(T-1, 4, 4) products ``D_k D_{k+1} ... D_{k+gap-1}`` of (T-1, 4, 4) relative poses
    (identity where the product would run past the end): the relative pose of k and k + gap."""
    D = np.asarray(D, float)
    out = np.broadcast_to(np.eye(4), D.shape).copy()
    n = len(D) - int(gap) + 1
    if n > 0:
        acc = D[:n].copy()
        for j in range(1, int(gap)):
            acc = acc @ D[j:j + n]
        out[:n] = acc
    return out


def dead_reckon(ds: Dataset, model: MotionModel | None = None, still=None) -> np.ndarray:
    """(T, 4, 4) world_T_imu from integrating the model from the identity."""
    D = relative_poses(ds, model, still)
    poses = np.empty((len(D) + 1, 4, 4))
    poses[0] = np.eye(4)
    for k in range(len(D)):
        poses[k + 1] = poses[k] @ D[k]
    return poses
