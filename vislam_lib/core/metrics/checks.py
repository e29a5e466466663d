"""The error of every metric and the checks of a pose array that they share.

>>> check_poses(np.eye(4)[None], "est").shape
(1, 4, 4)
"""

from __future__ import annotations

import numpy as np

from ..errors import MetricsError
from ..lie import LieShapeError, as_poses

__all__ = ["MetricsError", "check_poses", "check_pose_pair"]



def check_poses(x, name: str) -> np.ndarray:
    """``x`` as a float array of finite poses (T, 4, 4) (:func:`~vislam_lib.core.lie.as_poses`,
    rotations not checked: estimates are compared as they are); raises MetricsError naming
    ``name``."""
    try:
        return as_poses(x, name, rot_tol=None)
    except LieShapeError as err:
        raise MetricsError(str(err)) from None


def check_pose_pair(est, gt) -> tuple[np.ndarray, np.ndarray]:
    """An estimate and its ground truth as :func:`check_poses`, of one length T >= 2 (poses
    matched one to one: associate them first)."""
    est, gt = check_poses(est, "est"), check_poses(gt, "gt")
    if len(est) != len(gt):
        raise MetricsError(f"est and gt must have the same number of poses (associate them "
                           f"first), got {len(est)} and {len(gt)}")
    if len(est) < 2:
        raise MetricsError(f"expected at least 2 poses, got {len(est)}")
    return est, gt
