"""A change of projective frame that keeps every reconstructed point on one side of w = 0.

The canonical cameras put their plane at infinity (w = 0) through the second camera's
centre; it often cuts through the gripper points, so their inhomogeneous coordinates blow up
and a normalised DLT breaks. The frame is a pure gauge: views projected through the changed
cameras are unchanged (docs/design.md §6).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from drake_ibvs.errors import DrakeIbvsError


def separating_plane(X: np.ndarray) -> np.ndarray:
    """A unit plane `(4,)` with pi^T X_i > 0 for all `(K, 4)` consistently-signed points.

    Tries the mean direction of the unit points first; when that fails to separate, solves
    the linear program max t s.t. pi^T X_i >= t, -1 <= pi <= 1.
    """
    Xn = X / np.linalg.norm(X, axis=1, keepdims=True)
    plane = Xn.mean(axis=0)
    plane /= np.linalg.norm(plane)
    if np.min(Xn @ plane) > 0.05:
        return plane
    result = linprog(
        c=np.r_[np.zeros(4), -1.0],
        A_ub=np.column_stack([-Xn, np.ones(len(Xn))]),
        b_ub=np.zeros(len(Xn)),
        bounds=[(-1, 1)] * 4 + [(None, 1)],
    )
    if not result.success or result.x[4] <= 1e-9:
        raise DrakeIbvsError(
            "the reconstructed points do not lie on one side of any plane: the "
            "correspondences are inconsistent with one rigid scene (check left/right order "
            "and that every point is seen in front of both cameras)"
        )
    plane = result.x[:4]
    return plane / np.linalg.norm(plane)


def frame_with_finite_points(plane: np.ndarray) -> np.ndarray:
    """An orthogonal `(4, 4)` G whose last row is `plane`: in X' = G X, w' = plane^T X."""
    q, _ = np.linalg.qr(np.column_stack([plane, np.eye(4)[:, :3]]))
    G = np.vstack([q[:, 1:].T, q[:, 0]])
    if np.dot(G[3], plane) < 0:
        G[3] *= -1
    if np.linalg.det(G) < 0:
        G[0] *= -1
    return G
