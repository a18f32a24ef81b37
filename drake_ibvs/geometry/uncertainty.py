"""How far to trust a bundle plan: the covariance of its least-squares problem.

The bundle adjustment (:mod:`~drake_ibvs.geometry.bundle_adjustment`) holds the right camera
P' = [B | e'] of F fixed. Its covariance alone leaves F's own uncertainty out, so the
covariance here is that of the joint problem: the bundle's parameters, the twelve entries
of P' and the calibration points (each in the three directions tangent to its projective
point), with every pixel the plan was made from as a residual. The normal matrix
J^T J, scaled by the residual variance, is inverted by its pseudo-inverse (the joint
problem has five gauge freedoms of the canonical frame; the angle and the views do not
depend on them), and the covariance is propagated to the rotation angle |r_1| and to the
synthesised views by a linearisation (central differences of the view synthesis in the
model's Euclidean frame, every parameter at once). The angle's variance also counts the other
local optima the search found, weighted by their likelihood
(:meth:`BundleCovariance.with_alternatives`): a linearisation sees one mode only.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_ibvs.geometry.bundle_adjustment import (
    FIRST_ROTATION,
    ImageFramePrior,
    _Problem,
    first_motion_angle,
)

#: Relative step of the central differences (of each parameter's scale).
DIFFERENCE_STEP = 1e-6
#: Singular values of the scaled normal matrix below this fraction of the largest count as
#: gauge freedoms.
GAUGE_TOLERANCE = 1e-10


@dataclass(frozen=True)
class PlanUncertainty:
    """Standard deviations of a plan, from the covariance of its least-squares fit.

    Attributes:
        angle_sd: standard deviation of the rotation angle theta (rad).
        view_sd_px: `(K,)` per view, the largest over the points and both images of a
            point's positional standard deviation sqrt(var u + var v) (px).
        noise_px: the pixel noise standard deviation the residuals imply.
    """

    angle_sd: float
    view_sd_px: np.ndarray
    noise_px: float


def _rodrigues_batch(r: np.ndarray) -> np.ndarray:
    """Rotation matrices `(..., 3, 3)` of rotation vectors `(..., 3)`."""
    angle = np.linalg.norm(r, axis=-1)[..., None, None]
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = r / safe[..., 0]
    cross = np.zeros(r.shape[:-1] + (3, 3))
    cross[..., 0, 1], cross[..., 0, 2] = -k[..., 2], k[..., 1]
    cross[..., 1, 0], cross[..., 1, 2] = k[..., 2], -k[..., 0]
    cross[..., 2, 0], cross[..., 2, 1] = -k[..., 1], k[..., 0]
    eye = np.broadcast_to(np.eye(3), cross.shape)
    return eye + np.sin(angle) * cross + (1 - np.cos(angle)) * (cross @ cross)


def _views(
    problem: _Problem,
    x: np.ndarray,
    cameras: np.ndarray,
    fractions: np.ndarray,
    knot_index: int,
) -> np.ndarray:
    """Synthesised views `(C, K, 2, M, 2)` of `(C, N)` parameters and `(C, 3, 4)` right cameras.

    In the model's Euclidean frame: the points rotate by s theta about the knot point and
    the knot point moves s of the way along its straight line (eq. 8), then they are seen
    through Q = [K | 0] and Q' = P' A^-1.
    """
    C, M = len(x), problem.num_points
    K = np.zeros((C, 3, 3))
    K[:, 2, 2] = 1.0
    K[:, problem._k_rows, problem._k_cols] = x[:, :5]
    v = x[:, 5:8]
    r1, t1 = x[:, 8:11], x[:, 11:14]
    points = x[:, 8 + 6 * (problem.num_poses - 1) :].reshape(C, M, 3)
    knot = points[:, knot_index]  # (C, 3)
    goal_knot = (_rodrigues_batch(r1) @ knot[..., None])[..., 0] + t1
    rotations = _rodrigues_batch(fractions[None, :, None] * r1[:, None])  # (C, S, 3, 3)
    relative = points - knot[:, None]
    Z = relative[:, None] @ np.swapaxes(rotations, -1, -2)  # (C, S, M, 3)
    Z += (knot[:, None] + fractions[None, :, None] * (goal_knot - knot)[:, None])[:, :, None]
    Y = np.concatenate([Z @ np.swapaxes(K, -1, -2)[:, None], (Z @ v[:, None, :, None]) + 1], -1)
    left = Y[..., :3]
    right = Y @ np.swapaxes(cameras, -1, -2)[:, None]
    pixels = np.stack([left[..., :2] / left[..., 2:], right[..., :2] / right[..., 2:]], axis=2)
    return pixels  # (C, S, 2, M, 2)


def _right_camera_jacobian(problem: _Problem, x: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """d(bundle residuals)/d(entries of P') `(R, 12)`: the right image's pixels analytically
    (u = P'_0 Y / P'_2 Y with Y = A^-1 (Z, 1)), the prior's terms by central differences."""
    K, v, rotation_vectors, translations, points = problem.unpack(x)
    rotations = np.concatenate([np.eye(3)[None], _rodrigues_batch(rotation_vectors)])
    translations = np.vstack([np.zeros(3), translations])
    Z = points @ np.swapaxes(rotations, 1, 2) + translations[:, None]  # (J, M, 3)
    Y = np.concatenate([Z @ K.T, Z @ v[:, None] + 1], axis=-1)  # (J, M, 4)
    w = Y @ camera.T
    uv = w[..., :2] / w[..., 2:]
    d_uv = np.zeros(w.shape[:-1] + (2, 3))
    d_uv[..., 0, 0] = d_uv[..., 1, 1] = 1.0 / w[..., 2]
    d_uv[..., 2] = -uv / w[..., 2:]
    pixels = np.zeros((problem.num_poses, 2, problem.num_points, 2, 12))
    pixels[:, 1] = (d_uv[..., :, None] * Y[..., None, None, :]).reshape(w.shape[:-1] + (2, 12))
    jacobian = pixels.reshape(-1, 12)
    if not problem.num_prior:
        return jacobian
    step = DIFFERENCE_STEP * max(np.abs(camera).max(), 1.0)
    moved = camera.ravel() + step * np.vstack([np.eye(12), -np.eye(12)])  # (24, 12)
    moved = moved.reshape(-1, 3, 4)
    cameras = np.stack(
        [np.broadcast_to(K, (24, 3, 3)), moved[:, :, :3] @ K + moved[:, :, 3:] * v[None, None]],
        axis=1,
    )
    prior, _ = problem._prior(cameras)
    return np.vstack([jacobian, ((prior[:12] - prior[12:]) / (2 * step)).T])


def _scene_blocks(
    camera: np.ndarray, points: np.ndarray, images: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residuals `(N, 4)`, Jacobians in each point's tangent `(N, 4, 3)` and in P' `(N, 4, 12)`.

    `points` `(N, 4)` canonical, `images` `(2, N, 2)`; rows (u, v) left then right.
    """
    points = points / np.linalg.norm(points, axis=1, keepdims=True)
    _, _, vt = np.linalg.svd(points[:, None, :])
    tangent = np.swapaxes(vt[:, 1:], 1, 2)  # (N, 4, 3), orthogonal to the point
    cameras = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]), camera])  # (2, 3, 4)
    w = points @ np.swapaxes(cameras, 1, 2)  # (2, N, 3)
    uv = w[..., :2] / w[..., 2:]
    residuals = np.concatenate([uv[0] - images[0], uv[1] - images[1]], axis=1)
    d_uv = np.zeros((2, len(points), 2, 3))  # d(uv)/dw
    d_uv[..., 0, 0] = d_uv[..., 1, 1] = 1.0 / w[..., 2]
    d_uv[..., 2] = -uv / w[..., 2:]
    d_point = d_uv @ cameras[:, None] @ tangent[None]  # (2, N, 2, 3)
    d_camera = np.zeros((len(points), 2, 3, 4))  # right image only: du/dP'_ab = d_uv[a] X_b
    d_camera = d_uv[1][..., :, None] * points[:, None, None, :]  # (N, 2, 3, 4)
    jac_camera = np.zeros((len(points), 4, 12))
    jac_camera[:, 2:] = d_camera.reshape(len(points), 2, 12)
    return residuals, np.concatenate([d_point[0], d_point[1]], axis=1), jac_camera


class BundleCovariance:
    """The covariance of a bundle fit `(N,)` in the canonical frame of F, and what it implies.

    `images` `(J, 2, M, 2)` the gripper's pixels, `camera` `(3, 4)` P' = [B | e'], the
    priors as in the fit (:class:`~drake_ibvs.geometry.bundle_adjustment._Problem`),
    `scene_points` `(S, 4)` the calibration points (canonical frame) seen at `scene_images`
    `(2, S, 2)`.
    """

    def __init__(
        self,
        images: np.ndarray,
        camera: np.ndarray,
        parameters: np.ndarray,
        prior_weight: float,
        frame_prior: ImageFramePrior | None,
        scene_points: np.ndarray,
        scene_images: np.ndarray,
    ):
        problem = _Problem(camera[:, :3], camera[:, 3], images, prior_weight, frame_prior)
        residuals, jacobian = problem.evaluate(parameters, True)
        jacobian = np.hstack([jacobian, _right_camera_jacobian(problem, parameters, camera)])
        pixel_rows = images.size
        normal = jacobian[:pixel_rows].T @ jacobian[:pixel_rows]
        square_sum = float(np.sum(residuals[:pixel_rows] ** 2))
        observations, unknowns = pixel_rows, problem.num_params + 7  # F: 7 degrees of freedom
        if len(scene_points):
            scene_res, d_point, d_camera = _scene_blocks(camera, scene_points, scene_images)
            square_sum += float(np.sum(scene_res**2))
            observations += scene_res.size
            unknowns += 3 * len(scene_points)
            # eliminate the scene points (Schur complement of their 3x3 blocks)
            point_normal = np.swapaxes(d_point, 1, 2) @ d_point  # (S, 3, 3)
            cross = np.swapaxes(d_point, 1, 2) @ d_camera  # (S, 3, 12)
            reduced = np.einsum("sra,srb->ab", d_camera, d_camera) - np.einsum(
                "sia,sib->ab", cross, np.linalg.pinv(point_normal) @ cross
            )
            normal[-12:, -12:] += reduced
        self.noise_px = float(np.sqrt(square_sum / max(observations - unknowns, 1)))
        self.alternative_angle_variance = 0.0
        self._pixel_normal = normal
        prior_rows = jacobian[pixel_rows:]
        self.root = self._root(normal + prior_rows.T @ prior_rows)
        self.problem, self.parameters, self.camera = problem, parameters, camera

    def _root(self, normal: np.ndarray) -> np.ndarray:
        """`(P, R)` with covariance = root @ root.T: the scaled pseudo-inverse of `normal`
        (NaN where the fit's Jacobian is not finite)."""
        if not (np.all(np.isfinite(normal)) and np.isfinite(self.noise_px)):
            return np.full((len(normal), 1), np.nan)
        scale = np.sqrt(np.maximum(np.diag(normal), 1e-300))
        values, vectors = np.linalg.eigh(normal / np.outer(scale, scale))
        keep = values > GAUGE_TOLERANCE * values[-1]
        return self.noise_px * vectors[:, keep] / np.sqrt(values[keep]) / scale[:, None]

    @functools.cached_property
    def _pixel_root(self) -> np.ndarray:
        """:meth:`_root` of the pixels' normal matrix alone (the plan asks for it several
        times: the prior tests and the choice of the fit to plan from)."""
        return self._root(self._pixel_normal)

    def without_priors(self) -> BundleCovariance:
        """The covariance at the same parameters with the priors' terms left out."""
        other = copy.copy(self)
        other.root = self._pixel_root
        return other

    def with_alternatives(self, alternatives: Sequence[np.ndarray]) -> BundleCovariance:
        """This covariance with the other fits of the search in the angle's spread.

        The search for the plane at infinity ends in several local optima, and the plan
        keeps one; the others are further modes of the same likelihood. `alternatives`
        `(N,)` are their parameter vectors (same layout). Each is weighted by its
        likelihood relative to the kept fit, w = exp(-(c - c_0) / (2 sigma^2)) (c the sum of
        squares of this problem's residuals, priors included, sigma the noise), and the
        angle's variance gains sum w (theta - theta_0)^2 / sum w over the kept fit and
        these, the spread of a mixture of the modes about the kept one. A clear winner adds
        nothing; near-ties with other angles widen the interval.
        """
        other = copy.copy(self)
        other.alternative_angle_variance = 0.0
        if not len(alternatives):
            return other
        x = np.vstack([self.parameters[None], np.asarray(alternatives)])
        residuals = self.problem.evaluate_batch(x, False)
        costs = np.sum(residuals**2, axis=1)
        angles = first_motion_angle(x)
        with np.errstate(over="ignore", invalid="ignore"):
            weights = np.exp(-np.maximum(costs - costs[0], 0.0) / (2.0 * self.noise_px**2))
        weights = np.where(np.isfinite(weights), weights, 0.0)
        weights[0] = 1.0
        spread = float(np.sum(weights * (angles - angles[0]) ** 2) / np.sum(weights))
        other.alternative_angle_variance = spread if np.isfinite(spread) else 0.0
        return other

    @property
    def angle_sd(self) -> float:
        """Standard deviation of the rotation angle |r_1| (rad): the linearised one, and
        the spread of the other fits (:meth:`with_alternatives`)."""
        r1 = self.parameters[FIRST_ROTATION]
        gradient = np.zeros(len(self.root))
        gradient[FIRST_ROTATION] = r1 / max(np.linalg.norm(r1), 1e-300)
        linear = float(np.linalg.norm(gradient @ self.root))
        return float(np.sqrt(linear**2 + self.alternative_angle_variance))

    def plan_uncertainty(self, fractions: np.ndarray, knot_index: int) -> PlanUncertainty:
        """The :class:`PlanUncertainty` of the views at `fractions` `(K,)` of the way."""
        centre = np.r_[self.parameters, self.camera.ravel()]
        steps = DIFFERENCE_STEP * np.maximum(np.abs(centre), 1e-3 * np.abs(centre).max())
        shifts = np.diag(steps)
        batch = np.vstack([centre + shifts, centre - shifts])
        views = _views(
            self.problem, batch[:, :-12], batch[:, -12:].reshape(-1, 3, 4), fractions, knot_index
        )
        count = len(centre)
        jacobian = (views[:count] - views[count:]) / (2 * steps[:, None, None, None, None])
        spread = np.tensordot(self.root, jacobian, axes=([0], [0]))  # (R, K, 2, M, 2)
        variance = np.sum(spread**2, axis=(0, -1))  # (K, 2, M)
        return PlanUncertainty(self.angle_sd, np.sqrt(variance).max(axis=(1, 2)), self.noise_px)


#: A plan warns when a view's standard deviation exceeds this (px): the failure threshold
#: of benchmarks/planner.py, where it flags about half of the plans more than 10 px off and
#: about 3 % of the others (benchmarks/README.md, "Uncertainty"). The angle's standard
#: deviation is no such signal: with two poses it is often large while the views are right.
VIEW_SD_WARNING_PX = 10.0


def uncertainty_warning(spread: PlanUncertainty) -> str | None:
    """The warning of a plan whose views are uncertain, else None."""
    view_sd = float(np.max(spread.view_sd_px))
    if not view_sd > VIEW_SD_WARNING_PX:
        return None
    return (
        f"the plan is uncertain: its views have a standard deviation of up to {view_sd:.1f} "
        f"px (rotation angle: {np.rad2deg(spread.angle_sd):.1f} deg), from the fit's "
        "covariance, so the views may be far off; give more gripper points, calibration "
        "points or extra_poses"
    )
