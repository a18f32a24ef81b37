"""Candidate planes at infinity for starting the bundle adjustment.

A plane pi fixed by the gripper's motion makes the motion affine: in the affine
reconstruction Z = X_{1:3} / (pi^T X) every pose is an affine image L Z + t of the first,
and for a rigid motion L is conjugate to a rotation (eigenvalues {1, e^{+-i theta}} once
det L = 1). A trial plane is scored in pixels: fit L, t by least squares, move L's
eigenvalues to the nearest rotation's, and transfer the first pose to every other one and
back, measuring the error against the images in both cameras. Every trial plane is a row
of one vectorised computation; planes on a grid around the points (in whitened
coordinates: in the frame of F the points are a thin pancake) are scored, and the best are
polished together by a batched Levenberg-Marquardt. Planes that separate the points, or
the calibration points, are no planes at infinity and are charged as invalid. (The DLT's
own fixed plane is far too noisy to start from at the paper's noise level.)
"""

from __future__ import annotations

import numpy as np

from drake_ibvs.geometry.batched_lm import batched_levenberg_marquardt

#: Residual charged for a plane that cuts the gripper points or has no admissible motion.
INVALID_PX = 1e3


def _whitening_frame(poses: np.ndarray) -> np.ndarray:
    """`(4, 4)` affine T whitening the points: in T X they have centroid 0, unit covariance.

    In the projective frame of F the gripper points are a thin pancake (its axes differ by
    ~1000x), so only whitened coordinates make a grid of planes around them even.
    """
    Z = (poses[..., :3] / poses[..., 3:]).reshape(-1, 3)
    centroid = Z.mean(axis=0)
    _, spread, axes = np.linalg.svd(Z - centroid, full_matrices=False)
    spread = np.maximum(spread, 1e-12 * spread[0]) / np.sqrt(len(Z))
    T = np.eye(4)
    T[:3, :3] = axes / spread[:, None]
    T[:3, 3] = -T[:3, :3] @ centroid
    return T


def _fibonacci_sphere(count: int) -> np.ndarray:
    """`(count, 3)` nearly uniform unit vectors."""
    index = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * index / count)
    azimuth = np.pi * (1 + 5**0.5) * index
    return np.column_stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    )


def nearest_rotation_conjugates(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`(P, 3, 3)` linear parts with eigenvalues moved to {1, e^{+-i theta}}; `(P,)` valid.

    Keeps the eigenvectors and theta, sets det = 1, the real eigenvalue to 1 and the complex
    pair to unit modulus. Invalid: det <= 0 or no complex pair (not a rotation conjugate).
    """
    det = np.linalg.det(linear)
    valid = det > 0
    scaled = linear / np.cbrt(np.where(valid, det, 1.0))[:, None, None]
    values, vectors = np.linalg.eig(scaled)
    complex_pair = np.abs(values.imag) > 1e-12
    valid &= complex_pair.any(axis=1)
    moved = np.where(complex_pair, values / np.abs(values), 1.0)
    with np.errstate(all="ignore"):
        result = ((vectors * moved[:, None, :]) @ np.linalg.inv(vectors)).real
    valid &= np.all(np.isfinite(result), axis=(1, 2))
    return np.where(valid[:, None, None], result, np.eye(3)), valid


class _PlaneScore:
    """Pixel residuals `(P, R)` of trial planes q `(P, 3)`: the plane (q, -1), normalised."""

    def __init__(
        self, poses: np.ndarray, images: np.ndarray, cameras: tuple, scene_points: np.ndarray
    ) -> None:
        self.T = _whitening_frame(poses)
        self.poses = poses @ self.T.T  # (J, M, 4)
        self.scene_points = scene_points @ self.T.T  # (N, 4), signed like the poses
        self.cameras = np.stack(cameras) @ np.linalg.inv(self.T)  # (2, 3, 4)
        self.images = images  # (J, 2, M, 2)

    def plane(self, q: np.ndarray) -> np.ndarray:
        """The trial plane `(4,)` in the frame of the poses given to the constructor."""
        plane = self.T.T @ np.r_[q, -1.0]
        return plane / np.linalg.norm(plane)

    def _project(self, Z: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`(P, 2, M, 2)` pixels of affine points `(P, M, 3)`, via X = (Z, q.Z - 1)."""
        X = np.concatenate([Z, (Z @ q[..., None]) - 1.0], axis=-1)
        x = X[:, None] @ np.swapaxes(self.cameras, 1, 2)  # (P, 2, M, 3)
        return x[..., :2] / x[..., 2:]

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        w = np.einsum("jmi,pi->pjm", self.poses[..., :3], q) - self.poses[None, ..., 3]
        scene = np.einsum("ni,pi->pn", self.scene_points[:, :3], q) - self.scene_points[:, 3]
        w_all = np.concatenate([w.reshape(len(q), -1), scene], axis=1)
        valid = np.all(w_all > 0, axis=1) | np.all(w_all < 0, axis=1)  # quasi-affine
        w = np.where(valid[:, None, None], w, 1.0)
        Z = self.poses[None, ..., :3] / w[..., None]  # (P, J, M, 3)
        source = np.concatenate([Z[:, 0], np.ones(Z.shape[:1] + Z.shape[2:3] + (1,))], -1)
        normal = np.linalg.inv(np.swapaxes(source, 1, 2) @ source)  # (P, 4, 4)
        residuals = []
        for pose in range(1, Z.shape[1]):
            affine = normal @ np.swapaxes(source, 1, 2) @ Z[:, pose]  # (P, 4, 3)
            raw = np.swapaxes(affine[:, :3], 1, 2)
            linear, ok = nearest_rotation_conjugates(raw)
            # a pose whose fit is no rotation conjugate keeps its raw fit (and its error)
            linear = np.where(ok[:, None, None], linear, raw)
            offset = Z[:, pose].mean(axis=1) - (linear @ Z[:, 0].mean(1)[..., None])[..., 0]
            forward = Z[:, 0] @ np.swapaxes(linear, 1, 2) + offset[:, None]
            inverse = np.linalg.inv(linear)
            backward = (Z[:, pose] - offset[:, None]) @ np.swapaxes(inverse, 1, 2)
            residuals.append(self._project(forward, q) - self.images[pose])
            residuals.append(self._project(backward, q) - self.images[0])
        residuals = np.concatenate([r.reshape(len(q), -1) for r in residuals], axis=1)
        finite = np.all(np.isfinite(residuals), axis=1)
        return np.where((valid & finite)[:, None], residuals, INVALID_PX)


def _with_forward_differences(score: _PlaneScore):
    """`score` as a :data:`~drake_ibvs.geometry.batched_lm.BatchedResiduals` (q, (K, 3))."""

    def evaluate(q: np.ndarray, with_jacobian: bool):
        if not with_jacobian:
            return score(q)
        step = 1e-7 * (1.0 + np.abs(q))
        shifted = (q[:, None, :] + step[:, None, :] * np.eye(3)).reshape(-1, 3)
        both = score(np.vstack([q, shifted]))  # one batched evaluation
        residuals, moved = both[: len(q)], both[len(q) :].reshape(len(q), 3, -1)
        jacobian = (moved - residuals[:, None]) / step[..., None]
        return residuals, np.swapaxes(jacobian, 1, 2)

    return evaluate


def _polish(
    score: _PlaneScore, starts: np.ndarray, iterations: int = 40
) -> tuple[np.ndarray, np.ndarray]:
    """Batched Levenberg-Marquardt on `(K, 3)` starts (forward differences): q, costs."""
    return batched_levenberg_marquardt(
        _with_forward_differences(score), starts, iterations, tolerance=1e-10, max_damping=1e8
    )


def candidate_planes(
    poses: np.ndarray,
    images: np.ndarray,
    cameras: tuple[np.ndarray, np.ndarray],
    seeds: list[np.ndarray],
    num_candidates: int = 3,
    num_polished: int = 8,
    directions: int = 40,
    radii: tuple[float, ...] = (0.2, 0.45, 0.7, 0.9),
    iterations: int = 40,
    num_unpolished: int = 0,
    scene_points: np.ndarray | None = None,
) -> list[np.ndarray]:
    """The `num_candidates` best distinct planes `(4,)` from `seeds` and a grid, polished.

    `poses` `(J, M, 4)` with finite w and `cameras` in the same frame; `images`
    `(J, 2, M, 2)` the measured pixels. Grid planes are q^T Z = 1 in coordinates
    normalised to the points (|q| < 1 / max radius: the plane misses the points); the
    `num_polished` best are polished (at most `iterations` LM steps). `num_unpolished`
    further distinct grid planes, best score first, are appended (diverse starts for a
    search by bundle adjustment). Planes that separate the gripper points or the
    `scene_points` `(N, 4)` (same frame and signs) are invalid.
    """
    scene_points = np.zeros((0, 4)) if scene_points is None else scene_points
    score = _PlaneScore(poses, images, cameras, scene_points)
    normalised = score.poses
    max_radius = np.max(np.linalg.norm(normalised[..., :3] / normalised[..., 3:], axis=-1))
    starts = [np.zeros((1, 3))]
    starts += [radius / max_radius * _fibonacci_sphere(directions) for radius in radii]
    for seed in seeds:
        plane = np.linalg.inv(score.T).T @ seed  # planes map by T^-T
        if abs(plane[3]) > 1e-12:
            starts.append(-plane[None, :3] / plane[3])
    starts = np.vstack(starts)
    start_costs = np.sum(score(starts) ** 2, axis=1)
    q, costs = np.empty((0, 3)), np.empty(0)
    if num_polished > 0:
        q, costs = _polish(score, starts[np.argsort(start_costs)[:num_polished]], iterations)
    planes: list[np.ndarray] = []
    for index in np.argsort(costs):
        plane = score.plane(q[index])
        if costs[index] < INVALID_PX**2 and all(abs(abs(plane @ p) - 1) > 1e-6 for p in planes):
            planes.append(plane)
        if len(planes) == num_candidates:
            break
    polished = len(planes)
    for index in np.argsort(start_costs):
        if len(planes) - polished == num_unpolished or start_costs[index] >= INVALID_PX**2:
            break
        plane = score.plane(starts[index])
        if all(abs(abs(plane @ p) - 1) > 1e-3 for p in planes):
            planes.append(plane)
    return planes
