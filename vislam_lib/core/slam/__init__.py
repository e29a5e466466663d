"""Joint visual-inertial SLAM with an EKF on SE(3) (the report's part II-C, corrected).

State (:mod:`.state`): the IMU pose ``μ = world_T_imu``, optionally a gyro bias, and the
*active* landmarks ``m_j`` (world), with the full joint covariance in named blocks.
How an error of that state is defined is the filter's error model (:mod:`.models`):
``StandardEKF``, ``GyroBiasEKF`` or ``InvariantEKF``, one interface.

One step (:func:`run_slam`):

1. predict: ``model.propagate``; the standard EKF touches only the pose rows and columns,
   ``Σ_pp ← F Σ_pp Fᵀ + W``, ``Σ_pm ← F Σ_pm`` (O(N));
2. :func:`update`: gate each observation of a known landmark on its own NIS
   (:func:`observation_nis`), then one :func:`joint_update` with the accepted ones:
   ``H Σ`` from the touched rows (:func:`H_times`), stereo rows compressed 4 -> 3
   (:func:`compress_stereo`), Cholesky, the symmetric downdate, and ``model.retract``;
3. :func:`add_landmarks`: a landmark seen for the first time enters with its
   triangulation's full covariance and cross-covariance ``J_x Σ_x·``;
4. :func:`marginalize`: a landmark not seen for ``max_age`` steps leaves the state
   exactly (its rows and columns are dropped) and keeps its mean and marginal for the map.

Options of a run (``SlamConfig``): ``robust`` weighs each accepted residual by its own NIS
(:mod:`.robust`, :func:`robust_update`: the gate and the update ``run_slam`` uses);
``drop_p`` drops landmarks that fail their later observations (:mod:`.landmark_health`).

:func:`run_slam_dense` is the textbook filter over the full state, the reference.

:func:`run_msckf` (:mod:`.msckf`) keeps no landmark in the state: a sliding window of pose
clones, each feature track used once, from its multi-view triangulation, projected onto the
null space of its point (the multi-state constraint Kalman filter, with the invariant
error); it is ``vislam run``'s default filter (lesson 07 measures why).
"""

from .config import SlamConfig, SlamResult, default_noise, step_noises
from .dense import dense_add_landmarks, dense_joint_predict, dense_joint_update, run_slam_dense
from .landmark_health import LandmarkHealth, outlier_figures
from .models import GyroBiasEKF, InvariantEKF, StandardEKF, error_model
from .msckf import run_msckf
from .robust import robust_update
from .run import run_slam
from .state import JointState, check_health
from .update import (
    H_times,
    add_landmarks,
    compress_stereo,
    joint_update,
    marginalize,
    observation_nis,
    update,
)

__all__ = [
    "SlamConfig", "SlamResult", "default_noise", "step_noises",
    "JointState", "check_health",
    "StandardEKF", "GyroBiasEKF", "InvariantEKF", "error_model",
    "H_times", "compress_stereo", "observation_nis", "joint_update", "update",
    "add_landmarks", "marginalize", "robust_update", "LandmarkHealth", "outlier_figures",
    "run_slam", "run_msckf", "run_slam_dense", "dense_joint_predict", "dense_joint_update",
    "dense_add_landmarks",
]
