"""Motions of point sets: the 4x4 projective H with X*_i ~ H X_i (eq. 1), estimated
linearly, and the rigid motion between Euclidean ones."""

from __future__ import annotations

import numpy as np

from drake_ibvs.errors import DrakeIbvsError


def normalising_similarity(X: np.ndarray) -> np.ndarray:
    """The `(4, 4)` similarity moving `(M, 4)` points' centroid to 0, mean distance sqrt(3)."""
    Y = X[:, :3] / X[:, 3:]
    centroid = Y.mean(axis=0)
    spread = np.mean(np.linalg.norm(Y - centroid, axis=1))
    if not np.isfinite(spread) or spread <= 0:
        raise DrakeIbvsError(
            "the reconstructed gripper points are degenerate (all at one point or at "
            "infinity); check the correspondences"
        )
    scale = np.sqrt(3.0) / spread
    T = np.diag([scale, scale, scale, 1.0])
    T[:3, 3] = -scale * centroid
    return T


def estimate_motion_linear(X: np.ndarray, X_goal: np.ndarray) -> np.ndarray:
    """Normalised DLT for H from `(M, 4)` point pairs, M >= 5, X_goal_i ~ H X_i (eq. 1).

    Each pair gives 3 equations X*_4 (H X)_j - X*_j (H X)_4 = 0; both point sets must have
    w well away from zero (see :mod:`drake_ibvs.geometry.projective_frame`). Returns `(4, 4)`.
    """
    if len(X) < 5:
        raise DrakeIbvsError(f"H needs at least 5 gripper points, got {len(X)}")
    T, T_goal = normalising_similarity(X), normalising_similarity(X_goal)
    A = (T @ X.T).T
    B = (T_goal @ X_goal.T).T
    rows = []
    for j in range(3):
        row = np.zeros((len(A), 16))
        row[:, 4 * j : 4 * j + 4] = B[:, 3:] * A
        row[:, 12:16] = -B[:, j : j + 1] * A
        rows.append(row)
    design = np.vstack(rows)
    _, singular_values, vt = np.linalg.svd(design)
    if len(singular_values) >= 15 and singular_values[14] < 1e-9 * singular_values[0]:
        raise DrakeIbvsError(
            "the projective motion H is not determined: the gripper points are (nearly) "
            "coplanar or repeated; use at least 5 points with no four on one plane"
        )
    H = np.linalg.inv(T_goal) @ vt[-1].reshape(4, 4) @ T
    return H / np.linalg.norm(H)


def transfer_points(H: np.ndarray, X: np.ndarray) -> np.ndarray:
    """`(M, 4)` points mapped by the `(4, 4)` H."""
    return X @ H.T


def rigid_motion(source: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) `(..., 3, 3)`, `(..., 3)` minimising |R source + t - target| (Kabsch).

    `source` and `targets` `(..., M, 3)` Euclidean points (broadcast against each other).
    """
    cs, ct = source.mean(axis=-2), targets.mean(axis=-2)
    u, _, vt = np.linalg.svd(
        np.swapaxes(targets - ct[..., None, :], -1, -2) @ (source - cs[..., None, :])
    )
    flip = np.ones(u.shape[:-1])
    flip[..., 2] = np.sign(np.linalg.det(u @ vt))
    R = (u * flip[..., None, :]) @ vt
    return R, ct - np.einsum("...ij,...j->...i", R, cs)
