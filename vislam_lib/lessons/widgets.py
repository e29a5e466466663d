"""Interactive figures for the lessons (ipywidgets), built on :mod:`vislam_lib.lessons.figures`.

Each widget is two functions: a pure drawing function (``draw_*``, returns a matplotlib
Figure; tested without a kernel) and a builder (``*_explorer``) that wires sliders to it.
Sliders use ``continuous_update=False``: the figure is redrawn when a slider is released.

Sections, one per lesson (append new sections below the last one):

1. Twists and screws (lesson 01): ``draw_twist``, ``twist_explorer``.
2. Uncertainty of the prediction (lesson 02): ``draw_prediction``, ``prediction_explorer``.
3. SLAM under other noise models (lesson 04): ``rerun_slam``, ``draw_slam_rerun``,
   ``slam_noise_explorer``.
4. The map over time (lesson 03): ``record_mapping`` (a ``MapHistory``), ``draw_map_step``,
   ``map_explorer``.
5. Single Monte Carlo runs behind an ANEES (lesson 05): ``draw_nees_runs``,
   ``nees_explorer``.
6. Tuning the gyro-bias state (lesson 06): ``draw_bias_filter``, ``bias_explorer``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.lie import exp_se3
from ..core.metrics import GATE_CHI2_4
from . import figures

__all__ = ["draw_twist", "twist_explorer"]


# =====================================================================================
# 1. Twists and screws (lesson 01)
# =====================================================================================
def draw_twist(v, w, tau: float = 1.0, n: int = 80, frames: int = 5):
    """Draw the rigid motion ``exp(τ ξ^)`` of the twist ``ξ = [v; ω]`` in 3-D: the start
    frame (identity, labelled ``I``), the end frame ``exp(τ ξ^)`` (labelled ``T``), the
    path of its origin for ``s ∈ [0, τ]`` and the screw axis.

    ``v``, ``w``: (3,) linear and angular parts; ``tau``: duration. Returns the Figure; its
    axes hold a line labelled ``"origin path"`` with the ``n`` path points."""
    v = np.asarray(v, dtype=float).reshape(3)
    w = np.asarray(w, dtype=float).reshape(3)
    xi = np.concatenate([v, w])
    screw = figures.screw_axis(xi)
    angle = abs(tau) * np.linalg.norm(w)
    pitch = "∞ (translation)" if not np.isfinite(screw.pitch) else f"{screw.pitch:.2f} m/rad"
    title = (r"$\exp(\tau\,\xi^\wedge)$:  angle $\tau|\omega|$ = "
             f"{np.degrees(angle):.0f}°,  pitch {pitch}")
    fig, ax = figures.axes_3d(title=title)
    figures.draw_frame(ax, np.eye(4), length=0.6, label="I")
    drawn = figures.draw_screw(ax, xi, tau, n=n, frames=frames)
    figures.draw_frame(ax, exp_se3(tau * xi), length=0.6, label="T", linewidth=3.0)
    pts = [drawn["poses"][:, :3, 3], np.zeros((1, 3)), np.eye(3) * 0.6]
    if drawn["axis"] is not None:
        pts.append(np.stack(drawn["axis"].get_data_3d(), axis=1))
    figures.set_equal_3d(ax, np.concatenate(pts), margin=0.3)
    ax.legend(handles=[h for h in (drawn["path"], drawn["axis"]) if h is not None],
              loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def twist_explorer(v=(0.5, 0.0, 0.3), w=(0.0, 0.0, 1.0), tau: float = 4.5, draw=None):
    """Sliders for ``v``, ``ω`` (each component in [-2, 2]) and ``τ`` (in [0, 2π]) that
    redraw ``draw_twist`` on release. ``draw`` replaces the drawing callback (for tests).

    Returns an ``ipywidgets.VBox``: the sliders in two columns, ``τ`` below, then the figure."""
    import ipywidgets as ipw
    from IPython.display import display

    def slider(name, value, lo, hi):
        return ipw.FloatSlider(value=float(value), min=lo, max=hi, step=0.05, description=name,
                               continuous_update=False, readout_format=".2f")

    controls = {f"v{c}": slider(f"v{c}", x, -2.0, 2.0) for c, x in zip("xyz", v, strict=True)}
    controls |= {f"w{c}": slider(f"ω{c}", x, -2.0, 2.0) for c, x in zip("xyz", w, strict=True)}
    controls["tau"] = slider("τ", tau, 0.0, round(2 * np.pi, 2))

    def show(vx, vy, vz, wx, wy, wz, tau):
        if draw is not None:
            return draw((vx, vy, vz), (wx, wy, wz), tau)
        import matplotlib.pyplot as plt

        fig = draw_twist((vx, vy, vz), (wx, wy, wz), tau)
        display(fig)
        plt.close(fig)

    out = ipw.interactive_output(show, controls)
    columns = ipw.HBox([ipw.VBox([controls[f"v{c}"] for c in "xyz"]),
                        ipw.VBox([controls[f"w{c}"] for c in "xyz"])])
    return ipw.VBox([columns, controls["tau"], out])


# =====================================================================================
# 2. Uncertainty of the prediction: W scale and time step (lesson 02)
# =====================================================================================
__all__ += ["draw_prediction", "prediction_explorer"]


def draw_prediction(ds, w_scale: float = 1.0, every: int = 1, nsigma: float = 2.0,
                    ellipses: int = 8):
    """Dead reckoning of ``ds`` (with ground truth) against the truth, for a W scale and a
    time step: ``consistency.coarse_dead_reckoning(ds, every, w_scale)`` keeps every
    ``every``-th velocity sample (τ' ≈ every·τ) and uses ``W = w_scale · τ'² diag(σ_v², σ_ω²)``.

    Left: the top-down view with ``nsigma`` position ellipses; right: the world x and y
    position errors inside their ``±nsigma`` envelopes. Returns the Figure; its left axes
    hold the line ``"dead reckoning"``, its right axes the lines ``"error x"``, ``"error y"``."""
    import matplotlib.pyplot as plt

    from ..experiments.prediction_nees import coarse_dead_reckoning, position_error

    if ds.gt_poses is None:
        raise ValueError("draw_prediction: the dataset has no ground truth to compare with")
    run = coarse_dead_reckoning(ds, every=every, w_scale=w_scale)
    err, sigma = position_error(run.poses, run.gt, run.covs)
    tau = float(np.median(np.diff(run.t)))
    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(11, 4.6),
                                         gridspec_kw={"width_ratios": [1.1, 1]})
    figures.plot_topdown({"ground truth": run.gt}, ax=ax_map)
    figures.draw_trajectory_2d(ax_map, run.poses, "dead reckoning", covs=run.covs,
                            ellipses=ellipses, nsigma=nsigma)
    ax_map.legend(loc="best", fontsize=8)
    ax_map.set_title(f"{nsigma:g}σ position ellipses", fontsize=10)
    for k, name in enumerate("xy"):
        figures.draw_error_band(ax_err, run.t, err[:, k], sigma[:, k], nsigma,
                             label=f"error {name}", color=figures.AXIS_COLORS[name])
    inside = np.mean(np.all(np.abs(err[1:, :2]) <= nsigma * sigma[1:, :2], axis=1))
    ax_err.set_xlabel("time (s)")
    ax_err.set_ylabel("position error, world (m)")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="upper left", fontsize=8)
    ax_err.set_title(f"x and y inside ±{nsigma:g}σ at {inside:.0%} of the steps", fontsize=10)
    fig.suptitle(f"τ' = {tau:.2f} s ({every} sample{'s' if every > 1 else ''} per step),  "
                 f"W = {w_scale:.3g} · τ'² diag(σ_v² I, σ_ω² I)", fontsize=11)
    fig.tight_layout()
    return fig


def prediction_explorer(ds, w_scale: float = 1.0, every: int = 1, draw=None):
    """Sliders for the W scale (log, 0.01 .. 100) and the time step (every 1 .. 20 velocity
    samples) that redraw ``draw_prediction(ds, ...)`` on release. ``draw`` replaces the
    drawing callback (for tests). Returns an ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw
    from IPython.display import display

    controls = {
        "w_scale": ipw.FloatLogSlider(value=float(w_scale), base=10, min=-2, max=2, step=0.25,
                                      description="W scale", continuous_update=False,
                                      readout_format=".3g"),
        "every": ipw.IntSlider(value=int(every), min=1, max=20, step=1,
                               description="τ' / τ", continuous_update=False),
    }

    def show(w_scale, every):
        if draw is not None:
            return draw(ds, w_scale, every)
        import matplotlib.pyplot as plt

        fig = draw_prediction(ds, w_scale, every)
        display(fig)
        plt.close(fig)

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([ipw.HBox([controls["w_scale"], controls["every"]]), out])


# =====================================================================================
# 3. SLAM under other noise models: V and W (lesson 04)
# =====================================================================================
__all__ += ["SlamRerun", "rerun_slam", "draw_slam_rerun", "slam_noise_explorer"]


@dataclass
class SlamRerun:
    """One SLAM re-run for the widget: ``result`` (SlamResult), ``dead_reckoning`` (T, 4, 4),
    ``config`` (the SlamConfig used), ``ate_slam`` and ``ate_dead_reckoning`` (m, SE(3)-aligned
    RMSE against ground truth), ``seconds`` (wall time of the filter)."""

    result: object
    dead_reckoning: np.ndarray
    config: object
    ate_slam: float
    ate_dead_reckoning: float
    seconds: float


def rerun_slam(ds, sigma_px: float = 1.0, v_scale: float = 1.0, w_scale: float = 1.0
               ) -> SlamRerun:
    """Run the joint EKF on ``ds`` (with ground truth) with the pixel noise ``V = σ_px² I``
    and the motion noise ``W = τ² diag(σ_v², σ_ω²)``, where ``σ_v = v_scale · σ_v⁰`` and
    ``σ_ω = w_scale · σ_ω⁰`` scale the dataset's own values (``slam.default_noise``).
    Raises ``FilterHealthError`` when the filter breaks down."""
    import time

    from ..core.metrics import ate
    from ..core.predict import dead_reckoning
    from ..core.slam import SlamConfig, default_noise, run_slam

    if ds.gt_poses is None:
        raise ValueError("rerun_slam: the dataset has no ground truth to compare with")
    for name, x in (("sigma_px", sigma_px), ("v_scale", v_scale), ("w_scale", w_scale)):
        if not (np.isfinite(x) and x > 0):
            raise ValueError(f"rerun_slam: {name} must be a finite number > 0, got {x}")
    sv, sw = default_noise(ds)
    config = SlamConfig(sigma_px=float(sigma_px), sigma_v=v_scale * sv, sigma_w=w_scale * sw)
    t0 = time.perf_counter()
    res = run_slam(ds, config)
    seconds = time.perf_counter() - t0
    dr, _ = dead_reckoning(ds.twists, ds.tau, T0=ds.gt_poses[0])
    return SlamRerun(res, dr, config, ate(res.poses, ds.gt_poses).rmse,
                     ate(dr, ds.gt_poses).rmse, seconds)


def draw_slam_rerun(ds, sigma_px: float = 1.0, v_scale: float = 1.0, w_scale: float = 1.0):
    """``rerun_slam(ds, ...)`` drawn: left, ground truth, dead reckoning and SLAM from above
    with SLAM's 2σ position ellipses and its map; right, the position error (m, no alignment:
    both start at the true pose) of dead reckoning and SLAM per step. The title gives both
    ATEs and the filter's mean NIS. Returns the Figure; its left axes hold the line
    ``"SLAM"`` (absent, and the error in the title, if the filter broke down)."""
    import matplotlib.pyplot as plt

    from ..core.errors import FilterHealthError
    from ..core.predict import dead_reckoning

    sv, sw = _noise_text(ds, v_scale, w_scale)
    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(11, 4.6),
                                         gridspec_kw={"width_ratios": [1.2, 1]})
    steps = np.arange(ds.n_steps)
    gt = ds.gt_poses
    try:
        run = rerun_slam(ds, sigma_px, v_scale, w_scale)
    except FilterHealthError as err:
        dr, _ = dead_reckoning(ds.twists, ds.tau, T0=gt[0] if gt is not None else None)
        figures.plot_topdown({"ground truth": gt, "dead reckoning": dr}, ax=ax_map)
        ax_err.plot(steps, np.linalg.norm(dr[:, :3, 3] - gt[:, :3, 3], axis=1),
                    label="dead reckoning", **figures.TRAJECTORY_STYLES["dead reckoning"])
        ax_map.set_title(f"the filter broke down: {err}"[:90], fontsize=9, color="tab:red")
    else:
        res = run.result
        figures.plot_topdown({"ground truth": gt, "dead reckoning": run.dead_reckoning,
                           "SLAM": res.poses}, covs={"SLAM": res.pose_covs},
                          landmarks=res.landmarks, ax=ax_map)
        for label, poses in (("dead reckoning", run.dead_reckoning), ("SLAM", res.poses)):
            ax_err.plot(steps, np.linalg.norm(poses[:, :3, 3] - gt[:, :3, 3], axis=1),
                        label=label, **figures.TRAJECTORY_STYLES[label])
        nis = float(np.mean(res.nis)) if len(res.nis) else float("nan")
        ax_map.set_title(f"ATE: SLAM {run.ate_slam:.2f} m, dead reckoning "
                         f"{run.ate_dead_reckoning:.2f} m;  mean NIS {nis:.1f} (4 if "
                         "consistent)", fontsize=9)
    ax_err.set_xlabel("step")
    ax_err.set_ylabel("position error (m)")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"V = ({sigma_px:.3g} px)² I,  W = τ² diag(({sv:.3g} m/s)² I, "
                 f"({sw:.3g} rad/s)² I)", fontsize=11)
    fig.tight_layout()
    return fig


def _noise_text(ds, v_scale, w_scale):
    from ..core.slam import default_noise

    sv, sw = default_noise(ds)
    return v_scale * sv, w_scale * sw


def slam_noise_explorer(ds, sigma_px: float = 1.0, v_scale: float = 1.0,
                        w_scale: float = 1.0, draw=None):
    """Sliders for the pixel noise σ_px (0.25 .. 4 px) and the scales of σ_v and σ_ω
    (log, 0.1 .. 10 times the dataset's values) that re-run SLAM on ``ds`` and redraw
    ``draw_slam_rerun`` on release (keep ``ds`` small: a subsample of a lesson dataset).
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw
    from IPython.display import display

    def log_slider(value, description):
        return ipw.FloatLogSlider(value=float(value), base=10, min=-1, max=1, step=0.1,
                                  description=description, continuous_update=False,
                                  readout_format=".2g")

    controls = {
        "sigma_px": ipw.FloatSlider(value=float(sigma_px), min=0.25, max=4.0, step=0.25,
                                    description="σ_px", continuous_update=False,
                                    readout_format=".2f"),
        "v_scale": log_slider(v_scale, "σ_v ×"),
        "w_scale": log_slider(w_scale, "σ_ω ×"),
    }

    def show(sigma_px, v_scale, w_scale):
        if draw is not None:
            return draw(ds, sigma_px, v_scale, w_scale)
        import matplotlib.pyplot as plt

        fig = draw_slam_rerun(ds, sigma_px, v_scale, w_scale)
        display(fig)
        plt.close(fig)

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([ipw.HBox(list(controls.values())), out])


# =====================================================================================
# 4. The map over time: landmark ellipses shrinking (lesson 03)
# =====================================================================================
__all__ += ["OUTCOMES", "MapHistory", "record_mapping", "draw_map_step", "map_explorer"]

OUTCOMES = ("initialized", "updated", "gated", "geometry")
"""What became of one observation in the mapping filter: it started its landmark
(triangulated), updated it, was rejected by the χ² gate, or could not be used (bad
disparity or depth on first sight, or a landmark behind the camera)."""


@dataclass
class MapHistory:
    """The mapping filter's state after every observation, rows aligned with the dataset's
    ``obs_step`` / ``obs_landmark`` (sorted by step).

    means: (n, 3) the observed landmark's mean after the row was processed (NaN until it is
    initialized); covs: (n, 3, 3); outcome: (n,) int8 index into :data:`OUTCOMES`;
    nis: (n,) the NIS of the residual (NaN where no update was tried); poses: (T, 4, 4)
    world_T_imu the map was built from; gt_poses, gt_landmarks: ground truth or None."""

    step: np.ndarray
    landmark: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    outcome: np.ndarray
    nis: np.ndarray
    poses: np.ndarray
    n_landmarks: int
    gt_poses: np.ndarray | None = None
    gt_landmarks: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return len(self.poses)

    def counts(self, rows=None) -> dict:
        """{outcome: number of observations} over all rows, or over ``rows`` (bool or index)."""
        out = self.outcome if rows is None else self.outcome[rows]
        return {name: int(np.sum(out == k)) for k, name in enumerate(OUTCOMES)}

    def state_at(self, step: int):
        """The map at the end of ``step``: ``(ids (k,), means (k, 3), covs (k, 3, 3),
        n_updates (k,))`` of the landmarks initialized by then, in index order;
        ``n_updates`` counts the observations that updated each one."""
        if not 0 <= step < self.n_steps:
            raise ValueError(f"state_at: step must be in [0, {self.n_steps - 1}], got {step}")
        end = int(np.searchsorted(self.step, step, side="right"))
        lm = self.landmark[:end]
        ids, first_rev = np.unique(lm[::-1], return_index=True)
        last = end - 1 - first_rev  # the last row of each landmark up to the step
        keep = np.isfinite(self.means[last, 0])
        ids, last = ids[keep], last[keep]
        upd = np.bincount(lm[self.outcome[:end] == OUTCOMES.index("updated")],
                          minlength=self.n_landmarks)
        return ids, self.means[last], self.covs[last], upd[ids]


def record_mapping(ds, poses, sigma_px: float = 1.0, gate: float | None = GATE_CHI2_4,
                   limits=None) -> MapHistory:
    """``mapping.map_landmarks`` step by step, keeping the state of every observed landmark
    after each of its observations (what the map widget scrubs through) and what became of
    each observation. Same arguments (``gate`` None: no gate), same final map."""
    from ..core.camera import landmark_from_stereo
    from ..core.errors import InputError
    from ..core.mapping import update_landmarks

    poses = np.asarray(poses, dtype=float)
    if poses.shape != (ds.n_steps, 4, 4) or not np.isfinite(poses).all():
        raise InputError(f"record_mapping: expected finite poses of shape ({ds.n_steps}, 4, 4), "
                         f"got shape {poses.shape}")
    V = sigma_px**2 * np.eye(4)
    M, n = ds.n_landmarks, ds.n_observations
    means, covs = np.full((M, 3), np.nan), np.zeros((M, 3, 3))
    init = np.zeros(M, dtype=bool)
    h_means, h_covs = np.full((n, 3), np.nan), np.zeros((n, 3, 3))
    outcome = np.zeros(n, dtype=np.int8)
    nis_rows = np.full(n, np.nan)
    U, G, X = (OUTCOMES.index(k) for k in ("updated", "gated", "geometry"))
    for t in range(ds.n_steps):
        a, b = ds.step_starts[t], ds.step_starts[t + 1]
        if b == a:
            continue
        ids, z = ds.obs_landmark[a:b], ds.obs_z[a:b]
        rows = np.arange(a, b)
        known = init[ids]
        if known.any():
            j, r = ids[known], rows[known]
            m_new, P_new, ok, nis, front = update_landmarks(means[j], covs[j], z[known],
                                                            poses[t], ds.K_s, ds.cam_T_imu,
                                                            V, gate)
            means[j], covs[j] = m_new, P_new
            outcome[r] = np.where(ok, U, np.where(front, G, X))
            nis_rows[r] = nis
        new = ~known
        if new.any():
            j, r = ids[new], rows[new]
            m0, _, Jz, valid = landmark_from_stereo(z[new], ds.K, ds.b, poses[t],
                                                    ds.imu_T_cam, limits)
            means[j[valid]] = m0[valid]
            covs[j[valid]] = Jz[valid] @ V @ np.swapaxes(Jz[valid], 1, 2)
            init[j[valid]] = True
            outcome[r] = np.where(valid, OUTCOMES.index("initialized"), X)
        h_means[a:b], h_covs[a:b] = means[ids], covs[ids]
    return MapHistory(step=ds.obs_step.copy(), landmark=ds.obs_landmark.copy(), means=h_means,
                      covs=h_covs, outcome=outcome, nis=nis_rows, poses=poses,
                      n_landmarks=M, gt_poses=ds.gt_poses, gt_landmarks=ds.gt_landmarks)


def draw_map_step(history: MapHistory, step: int, half_width: float = 40.0,
                  nsigma: float = 2.0, vmax: float = 2.0, figsize=(7.5, 6)):
    """The map at the end of ``step``, from above, in a window of ``±half_width`` m ahead of
    the vehicle: each landmark initialized so far as its ``nsigma`` x-y ellipse, coloured by
    its error against ground truth (0 .. ``vmax`` m; green without ground truth), the ones
    observed at this step drawn thicker; the trajectory up to the step. Returns the Figure;
    its axes hold the collection ``"landmark ellipses"`` (the window's landmarks in index
    order) and the title gives their count and median ellipse width."""
    import matplotlib.pyplot as plt

    ids, means, covs, _ = history.state_at(step)
    T = history.poses[step]
    heading = T[:2, 0] / max(np.linalg.norm(T[:2, 0]), 1e-12)
    center = T[:2, 3] + 0.5 * half_width * heading  # the camera looks ahead
    errors = None
    if history.gt_landmarks is not None:
        errors = np.linalg.norm(means - history.gt_landmarks[ids], axis=1)
    a, b = np.searchsorted(history.step, [step, step + 1])
    seen = np.isin(ids, history.landmark[a:b][np.isin(
        history.outcome[a:b], [OUTCOMES.index("updated"), OUTCOMES.index("initialized")])])
    trajs = {}
    if history.gt_poses is not None and not np.array_equal(history.gt_poses, history.poses):
        trajs["ground truth"] = history.gt_poses[: step + 1]
    trajs["estimate" if trajs else "ground truth"] = history.poses[: step + 1]
    fig, ax = plt.subplots(figsize=figsize)
    sel = figures.window_mask(means, center, half_width)
    width, _, _ = figures.ellipse_axes(covs[sel], nsigma) if sel.any() else (np.zeros(1),) * 3
    figures.plot_landmark_map(means, covs, errors, trajs, center=center, half_width=half_width,
                           nsigma=nsigma, vmax=vmax, highlight=seen, ax=ax,
                           title=f"step {step}: {int(sel.sum())} landmarks in view "
                                 f"({int((seen & sel).sum())} seen now), median {nsigma:g}σ "
                                 f"ellipse {np.median(width):.2f} m")
    ax.plot(*T[:2, 3], marker=(3, 0, np.degrees(np.arctan2(heading[1], heading[0])) - 90),
            color="tab:red", ms=12, ls="none", label="vehicle")
    fig.tight_layout()
    return fig


def map_explorer(history: MapHistory, step: int = 100, half_width: float = 40.0, draw=None):
    """A slider over the steps (and one for the window's half width, 10 .. 150 m) that
    redraws ``draw_map_step(history, step, half_width)`` on release. ``draw`` replaces the
    drawing callback (for tests). Returns an ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw
    from IPython.display import display

    controls = {
        "step": ipw.IntSlider(value=int(step), min=0, max=history.n_steps - 1, step=1,
                              description="step", continuous_update=False,
                              layout=ipw.Layout(width="60%")),
        "half_width": ipw.FloatSlider(value=float(half_width), min=10.0, max=150.0, step=5.0,
                                      description="window ±m", continuous_update=False,
                                      readout_format=".0f"),
    }

    def show(step, half_width):
        if draw is not None:
            return draw(history, step, half_width)
        import matplotlib.pyplot as plt

        fig = draw_map_step(history, step, half_width)
        display(fig)
        plt.close(fig)

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([ipw.HBox(list(controls.values())), out])


# =====================================================================================
# 5. Single Monte Carlo runs behind an ANEES (lesson 05)
# =====================================================================================
__all__ += ["NEES_BLOCKS", "draw_nees_runs", "nees_explorer"]

#: the NEES blocks of ``evaluation.pose_consistency``: key -> (name, dof)
NEES_BLOCKS = {"nees": ("pose", 6), "nees_pos": ("position", 3), "nees_rot": ("rotation", 3)}


def draw_nees_runs(mc: dict, run: int = 0, block: str = "nees", labels: dict | None = None,
                   dt: float = 0.1):
    """The NEES of one Monte Carlo run against the single-run χ² band, for every estimator of
    ``mc`` ({key: {"nees": (R, T), ...}}, as ``run_monte_carlo(evaluation.compare_nees_run,
    ...)`` returns): one panel per estimator, the run's NEES (thin), the average over all runs
    (thick) and the two-sided 95 % band ``chi2.ppf([0.025, 0.975], dof)`` of a single run;
    log y axis. ``block``: a key of :data:`NEES_BLOCKS`; steps are ``dt`` s apart.
    Returns the Figure; each panel holds lines labelled ``"run {run}"`` and ``"average"``."""
    import matplotlib.pyplot as plt
    from scipy.stats import chi2

    if block not in NEES_BLOCKS:
        raise ValueError(f"draw_nees_runs: block must be one of {list(NEES_BLOCKS)}, "
                         f"got {block!r}")
    labels = labels or {k: k for k in mc}
    name, dof = NEES_BLOCKS[block]
    first = np.asarray(mc[next(iter(labels))][block])
    if not 0 <= run < len(first):
        raise ValueError(f"draw_nees_runs: run must be in [0, {len(first) - 1}], got {run}")
    t = dt * np.arange(1, first.shape[1] + 1)
    lo, hi = chi2.ppf([0.025, 0.975], dof)
    fig, axes = plt.subplots(1, len(labels), figsize=(3.7 * len(labels), 3.4), sharey=True,
                             squeeze=False)
    for ax, (key, label) in zip(axes[0], labels.items(), strict=True):
        v = np.asarray(mc[key][block], dtype=float)
        ax.axhspan(lo, hi, color="0.6", alpha=0.3, lw=0, label=f"one run: [{lo:.2f}, {hi:.2f}]")
        ax.axhline(dof, color="0.3", ls="--", lw=1.0)
        ax.plot(t, v[run], color="tab:blue", lw=0.8, label=f"run {run}")
        ax.plot(t, v.mean(axis=0), color="black", lw=1.6, label="average")
        ax.set_yscale("log")
        ax.set_title(f"{label}: {name} NEES ({dof} dof)", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    return fig


def nees_explorer(mc: dict, labels: dict | None = None, run: int = 0, block: str = "nees",
                  draw=None):
    """A slider over the runs and a choice of block (pose, position, rotation) that redraw
    ``draw_nees_runs(mc, run, block, labels)`` on release. ``draw`` replaces the drawing
    callback (for tests). Returns an ``ipywidgets.VBox``: the controls, then the figure."""
    import ipywidgets as ipw
    from IPython.display import display

    n_runs = len(np.asarray(mc[next(iter(labels or mc))]["nees"]))
    controls = {
        "run": ipw.IntSlider(value=int(run), min=0, max=n_runs - 1, step=1, description="run",
                             continuous_update=False),
        "block": ipw.Dropdown(options=[(f"{n} ({d} dof)", k) for k, (n, d) in NEES_BLOCKS.items()],
                              value=block, description="block"),
    }

    def show(run, block):
        if draw is not None:
            return draw(mc, run, block, labels)
        import matplotlib.pyplot as plt

        fig = draw_nees_runs(mc, run, block, labels)
        display(fig)
        plt.close(fig)

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([ipw.HBox(list(controls.values())), out])


# =====================================================================================
# 6. Tuning the gyro-bias state (lesson 06)
# =====================================================================================
__all__ += ["draw_bias_filter", "bias_explorer"]


def draw_bias_filter(ds, bias_walk: float = 1e-4, bias_prior_std: float = 0.015,
                     truth=None, sigma_px: float | None = None):
    """Run SLAM with a gyro-bias state (random walk ``bias_walk`` rad/s/√s, prior std
    ``bias_prior_std`` rad/s) on ``ds`` and draw the bias estimate (mrad/s, ±2σ) against
    ``truth`` (3,) rad/s. The title gives the ATE against ground truth and the gate's
    acceptance. Returns the Figure; a filter that breaks down is drawn as its message."""
    from matplotlib.figure import Figure

    from ..core.metrics import ate
    from ..core.slam import SlamConfig, run_slam

    sigma_px = float(ds.meta.get("sigma_px", 1.0)) if sigma_px is None else sigma_px
    cfg = SlamConfig(sigma_px=sigma_px, prior_std=0.0, gyro_bias=True,
                     bias_prior_std=float(bias_prior_std), bias_walk=float(bias_walk))
    fig = Figure(figsize=(7, 5.5))
    axes = fig.subplots(3, 1, sharex=True)
    try:
        r = run_slam(ds, cfg)
    except ArithmeticError as err:
        axes[0].text(0.5, 0.5, f"the filter stopped: {err}", ha="center", wrap=True,
                     transform=axes[0].transAxes)
        return fig
    t = ds.time_stamps - ds.time_stamps[0]
    figures.plot_bias_estimate(t, r.gyro_bias, r.gyro_bias_std, truth=truth, axes=axes)
    tested = r.stats["accepted"] + r.stats["rejected_gate"]
    head = (f"bias walk {bias_walk:.1e} rad/s/√s, prior {1e3 * bias_prior_std:.1f} mrad/s: "
            f"gate accepts {r.stats['accepted'] / max(tested, 1):.1%}")
    if ds.gt_poses is not None:
        head += f", ATE {ate(r.poses, ds.gt_poses).rmse:.2f} m"
    fig.suptitle(head, fontsize=9)
    return fig


def bias_explorer(ds, truth=None, bias_walk: float = 1e-4, bias_prior_std: float = 0.015,
                  draw=None):
    """Log sliders for the bias random walk (1e-6 .. 1e-2 rad/s/√s) and its prior std
    (0.1 .. 100 mrad/s) that re-run ``draw_bias_filter`` on release (keep ``ds`` small).
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw
    from IPython.display import display

    controls = {
        "bias_walk": ipw.FloatLogSlider(value=float(bias_walk), base=10, min=-6, max=-2,
                                        step=0.25, description="bias walk",
                                        continuous_update=False, readout_format=".1e"),
        "bias_prior_std": ipw.FloatLogSlider(value=float(bias_prior_std), base=10, min=-4,
                                             max=-1, step=0.25, description="bias prior",
                                             continuous_update=False, readout_format=".1e"),
    }

    def show(bias_walk, bias_prior_std):
        if draw is not None:
            return draw(ds, bias_walk, bias_prior_std)
        display(draw_bias_filter(ds, bias_walk, bias_prior_std, truth=truth))

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([ipw.HBox(list(controls.values())), out])
