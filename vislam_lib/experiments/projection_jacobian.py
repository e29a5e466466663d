"""How wrong a Jacobian of the projection is, against depth (the "predict, then move" widget
of lesson 03).

- :func:`jacobian_errors`: the relative error of Jacobians of ``π`` against central finite
  differences, for points at a range of depths;
- :func:`pixel_shifts`: the exact stereo pixel shift of a moved point and its first-order
  prediction ``K_s dπ/dq δq`` by each Jacobian.

The Jacobians are passed in (``{label: f(q (..., 4)) -> (..., 4, 4)}``), so that a lesson can
compare the library's ``core.camera.dpi_dq`` with the misprinted forms it teaches against.
"""

from __future__ import annotations

import numpy as np

from ..core.camera import pi, pixels
from ..core.numdiff import fd_jacobian

__all__ = ["optical_points", "jacobian_errors", "pixel_shifts"]


def optical_points(depths, x: float = 2.0, y: float = 1.5) -> np.ndarray:
    """Homogeneous optical-frame points ``[x, y, z, 1]`` (n, 4) at the depths ``z`` (n,) (m);
    ``y`` is the height below the optical axis (the optical frame's y points down)."""
    z = np.atleast_1d(np.asarray(depths, dtype=float))
    return np.stack([np.full_like(z, x), np.full_like(z, y), z, np.ones_like(z)], axis=-1)


def jacobian_errors(jacobians: dict, depths, x: float = 2.0, y: float = 1.5) -> dict:
    """``{label: (n,)}``: ``‖J(q) - J_fd(q)‖_F / ‖J_fd(q)‖_F`` of each Jacobian at the points
    :func:`optical_points` ``(depths, x, y)``, with ``J_fd`` the central finite differences
    of ``π`` (``core.numdiff.fd_jacobian``).

    >>> from vislam_lib.core.camera import dpi_dq
    >>> bool(jacobian_errors({"dpi_dq": dpi_dq}, [5.0, 40.0])["dpi_dq"].max() < 1e-8)
    True
    """
    q = optical_points(depths, x, y)
    J_fd = np.stack([fd_jacobian(pi, qi) for qi in q])
    norm = np.linalg.norm(J_fd, axis=(1, 2))
    return {label: np.linalg.norm(np.asarray(f(q)) - J_fd, axis=(1, 2)) / norm
            for label, f in jacobians.items()}


def pixel_shifts(jacobians: dict, K_s, depth: float, x: float = 2.0, y: float = 1.5,
                 move: float = 0.02):
    """A point at ``(x, y, depth)`` (optical frame) moved by ``move·depth`` along each axis:
    returns ``(exact (4,), {label: (4,)})``, the exact change of its pixels ``[uL, vL, uR,
    vR]`` and the first-order change ``K_s J(q) δq`` by each Jacobian (px).

    >>> from vislam_lib.core.camera import dpi_dq, stereo_matrix
    >>> K_s = stereo_matrix(np.array([[550.0, 0, 600], [0, 550, 200], [0, 0, 1]]), 0.6)
    >>> exact, lin = pixel_shifts({"dpi_dq": dpi_dq}, K_s, 20.0, move=1e-4)
    >>> bool(np.abs(lin["dpi_dq"] - exact).max() < 1e-4)
    True
    """
    K_s = np.asarray(K_s, dtype=float)
    q = optical_points([depth], x, y)[0]
    dq = np.r_[np.full(3, move * depth), 0.0]
    exact = pixels(K_s, q[:3] + dq[:3]) - pixels(K_s, q[:3])
    return exact, {label: K_s @ np.asarray(f(q)) @ dq for label, f in jacobians.items()}
