"""Bundle adjustment on the manifold of displacement conjugates (the "bundle" method).

Every motion of the gripper is H_j = A^-1 D_j A with D_j rigid and A the unknown upgrade
from the projective frame of F to a Euclidean one. In the canonical frame (P = [I|0]),
A^-1 = [[K, 0], [v^T, 1]] with K upper-triangular (K_33 = 1: it fixes the scale of A) and
the plane at infinity pi = (-K^-T v, 1); the cameras of the Euclidean frame are then

    Q = [K | 0],   Q' = [B K + e' v^T | e'],   with P' = [B | e'] from F.

The unknowns are K (5), v (3), a rigid motion per pose after the first (6 each) and the
gripper points in the first pose (3 each); the residuals are every gripper point's pixel
error in both images at every pose and, optionally, a weak square-pixel prior: the relative
skew and aspect error of both cameras, times a weight (`prior_weight`, in pixels), and a
weaker prior on their principal points and focal lengths (:class:`ImageFramePrior`). The fit
is a Levenberg-Marquardt least squares with an analytic Jacobian. With two poses and no
prior one direction stays free (a scaling along the screw axis commutes with the motion);
the views are invariant to it, and the prior fixes it.

Every estimate of this form is exactly a displacement conjugate, so its eigenvalues are
{1, 1, e^{i theta}, e^{-i theta}} by construction (the paper's eqs. 14-16 hold exactly).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize_scalar

from drake_ibvs.geometry.batched_lm import (
    PointBlockJacobian,
    Staged,
    StoppingRule,
    batched_levenberg_marquardt,
)
from drake_ibvs.geometry.motion import rigid_motion
from drake_ibvs.geometry.plane_search import nearest_rotation_conjugates
from drake_ibvs.geometry.triangulation import orient_by_first_camera

_K_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))
#: Where the first motion's rotation vector r_1 lies in the parameters of :class:`_Problem`
#: (after the five entries of K and the three of v).
FIRST_ROTATION = slice(8, 11)
_IDENTITY = np.eye(3)
#: A fit has converged when a step lowers its cost by less than this fraction.
FIT_TOLERANCE = 1e-4


@dataclass(frozen=True)
class EuclideanModel:
    """A rigid gripper seen by a stereo rig, in a Euclidean frame of the canonical one.

    Attributes:
        K: `(3, 3)` upper triangular, K_33 = 1.
        v: `(3,)` so that A^-1 = [[K, 0], [v^T, 1]].
        rotations: `(J, 3, 3)` the gripper's rotation at every pose (the first is I).
        translations: `(J, 3)`.
        points: `(M, 3)` the gripper points at the first pose.
        rms_px: RMS pixel residual of the fit (the prior's residuals not included).
    """

    K: np.ndarray
    v: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    points: np.ndarray
    rms_px: float

    @property
    def upgrade_inverse(self) -> np.ndarray:
        """A^-1 `(4, 4)`: Euclidean homogeneous points to the canonical projective frame."""
        return np.block([[self.K, np.zeros((3, 1))], [self.v[None, :], np.ones((1, 1))]])

    @property
    def plane_at_infinity(self) -> np.ndarray:
        """pi = A^T (0, 0, 0, 1) in the canonical frame, `(4,)`."""
        return np.r_[-np.linalg.solve(self.K.T, self.v), 1.0]

    def motion(self, pose: int) -> np.ndarray:
        """H_j = A^-1 D_j A `(4, 4)` from the first pose to `pose`."""
        D = np.eye(4)
        D[:3, :3] = self.rotations[pose]
        D[:3, 3] = self.translations[pose]
        A_inv = self.upgrade_inverse
        return A_inv @ D @ np.linalg.inv(A_inv)

    def projective_points(self, pose: int) -> np.ndarray:
        """`(M, 4)` gripper points at `pose` in the canonical projective frame."""
        Z = self.points @ self.rotations[pose].T + self.translations[pose]
        return np.column_stack([Z, np.ones(len(Z))]) @ self.upgrade_inverse.T


@dataclass(frozen=True)
class ImageFramePrior:
    """A weak prior on where the cameras' principal points and focal lengths lie.

    A camera aimed at a scene has its principal point near the middle of what it sees and
    a focal length of the order of the image's extent: the weak priors of practical
    self-calibration (e.g. Pollefeys et al., "Visual modeling with a hand-held camera",
    IJCV 2004: principal point near the image centre, focal length within a factor of a
    few of the image size). With two poses the pixels leave flat valleys along which the
    principal point wanders off the image and the focal length drifts (down to a few
    pixels: a fish-eye, which no pinhole camera is) at a nearly constant pixel RMS; this
    prior holds the fit where a camera is plausible. The terms are relative (divided by
    `size`, the log of the focal length), so they do not depend on the image scale.

    Attributes:
        centres: `(2, 2)` expected principal point of each camera (px).
        size: expected focal length (px), the unit of the principal-point terms.
        centre_weight: weight (px) of the terms (principal point - centre) / size.
        focal_weight: weight (px) of the terms log(focal length / size).
    """

    centres: np.ndarray
    size: float
    centre_weight: float
    focal_weight: float


class _Problem:
    """Residuals and Jacobian of the bundle adjustment for fixed canonical cameras.

    The residuals are the pixel errors `(J, 2, M, 2)`, flattened, then with a positive
    `prior_weight` the four square-pixel terms of :meth:`_prior`, then with a
    `frame_prior` its six terms (:class:`ImageFramePrior`).
    """

    def __init__(
        self,
        B: np.ndarray,
        e2: np.ndarray,
        images: np.ndarray,
        prior_weight: float = 0.0,
        frame_prior: ImageFramePrior | None = None,
    ):
        self.B = B
        self.e2 = e2
        self.images = images  # (J, 2, M, 2)
        self.prior_weight = prior_weight
        self.frame_prior = frame_prior
        # per camera: (skew, aspect) with the square-pixel prior, then (cx, cy, log f)
        weights = [prior_weight] * 2 if prior_weight > 0 else []
        if frame_prior is not None:
            weights += [frame_prior.centre_weight] * 2 + [frame_prior.focal_weight]
        self._prior_weights = np.array(weights)
        self.num_prior = 2 * len(weights)
        self.num_poses, _, self.num_points, _ = images.shape
        self.num_params = 8 + 6 * (self.num_poses - 1) + 3 * self.num_points
        self._k_rows, self._k_cols = np.array(_K_ENTRIES).T
        self._sources = np.stack([np.eye(3), B])  # dC/dK_ij = S[:, i] e_j^T, left and right
        self._camera_offsets = np.stack([np.zeros(3), e2])  # (2, 3)
        # (the same, shaped to broadcast in evaluate_staged)
        self._e2_column, self._offsets_by_camera = e2[:, None], self._camera_offsets[:, None]
        self._sources_by_camera = self._sources[:, None]
        self._pose_index = np.arange(self.num_poses - 1)
        # d(camera 3x3 part)/d(K_ij or v_l) = u g^T, u constant, g a column of the part:
        # u = S[:, i], g = column j for K_ij; u = e' (right camera only), g = column l for v_l
        directions = np.zeros((2, 8, 3))
        directions[:, :5] = np.swapaxes(self._sources[:, :, self._k_rows], 1, 2)
        directions[1, 5:] = e2
        # the entries (a, b) of W = C C^T the prior needs: 00, 01, 11, 02, 12, 22
        self._prior_rows, self._prior_cols = (
            np.array([0, 0, 1, 0, 1, 2]),
            np.array([0, 1, 1, 2, 2, 2]),
        )
        self._prior_u = (directions[..., self._prior_rows], directions[..., self._prior_cols])
        self._prior_columns = np.r_[self._k_cols, 0, 1, 2]
        # the pixel rows of each point: (pose, camera, coordinate) of the (J, 2, M, 2) layout
        pixel_index = np.arange(images.size).reshape(images.shape)
        self._point_rows = np.moveaxis(pixel_index, 2, 0).reshape(self.num_points, -1)

    def _prior(self, cameras: np.ndarray):
        """Prior residuals `(C, T)` of the `(C, 2, 3, 3)` camera parts, and a function that
        gives their Jacobian `(C, T, 8)`.

        For each camera C = K_c R_c the upper-left Schur complement N of W = C C^T is
        K2 K2^T, K2 = [[fx, s], [0, fy]]: the terms 2 N_01 / tr N ~ s / f (skew) and
        (N_00 - N_11) / tr N ~ (fx - fy) / f (aspect), times `prior_weight` (T = 4). With a
        `frame_prior`, also the principal point (W_02, W_12) / W_22 less its centre over
        its size, and log f = log(tr N / (2 W_22)) / 2 less log size (T += 6). Each term
        is a function of the six entries of W, so its Jacobian is its gradient in them
        times theirs in the parameters (one product for all terms).
        """
        W = cameras @ np.swapaxes(cameras, -1, -2)  # (C, 2, 3, 3)
        w = W[..., self._prior_rows, self._prior_cols]  # (C, 2, 6): 00, 01, 11, 02, 12, 22
        w00, w01, w11, w02, w12, w22 = w.transpose(2, 0, 1)
        e0, e1 = w02 / w22, w12 / w22
        n00, n01, n11 = w00 - e0 * w02, w01 - e0 * w12, w11 - e1 * w12
        trace = n00 + n11
        skew, aspect = 2 * n01 / trace, (n00 - n11) / trace
        frame = self.frame_prior
        square = self.prior_weight > 0
        weights = self._prior_weights
        terms = np.empty(e0.shape + weights.shape)  # (C, 2, T / 2)
        if square:
            terms[..., 0], terms[..., 1] = skew, aspect
        if frame is not None:
            terms[..., -3] = (e0 - frame.centres[:, 0]) / frame.size
            terms[..., -2] = (e1 - frame.centres[:, 1]) / frame.size
            terms[..., -1] = 0.5 * np.log(trace / (2 * w22 * frame.size**2))
        residuals = (terms * weights).reshape(len(W), -1)  # per camera
        jacobian_of = functools.partial(
            self._prior_jacobian, cameras, e0, e1, w22, trace, skew, aspect
        )
        return residuals, jacobian_of

    def _prior_jacobian(self, cameras, e0, e1, w22, trace, skew, aspect) -> np.ndarray:
        """The Jacobian `(C, T, 8)` of :meth:`_prior`, from its intermediate `(C, 2)` values."""
        frame = self.frame_prior
        square = self.prior_weight > 0
        weights = self._prior_weights
        g = np.swapaxes(cameras[..., self._prior_columns], -1, -2)  # (C, 2, 8, 3)
        u_a, u_b = self._prior_u  # (2, 8, 6)
        d_w = u_a * g[..., self._prior_cols] + g[..., self._prior_rows] * u_b  # (C, 2, 8, 6)
        # gradients in (w00, w01, w11, w02, w12, w22) of n00, n01, n11 and of the terms
        d_n = np.zeros(e0.shape + (3, 6))
        d_n[..., 0, 0] = d_n[..., 1, 1] = d_n[..., 2, 2] = 1.0
        d_n[..., 0, 3], d_n[..., 0, 5] = -2 * e0, e0 * e0
        d_n[..., 1, 3], d_n[..., 1, 4], d_n[..., 1, 5] = -e1, -e0, e0 * e1
        d_n[..., 2, 4], d_n[..., 2, 5] = -2 * e1, e1 * e1
        d_trace = d_n[..., 0, :] + d_n[..., 2, :]
        trace = trace[..., None]
        gradients = np.empty(e0.shape + (len(weights), 6))  # (C, 2, T / 2, 6)
        if square:
            skew_gradient = 2 * d_n[..., 1, :] - skew[..., None] * d_trace
            np.divide(skew_gradient, trace, out=gradients[..., 0, :])
            aspect_gradient = d_n[..., 0, :] - d_n[..., 2, :] - aspect[..., None] * d_trace
            np.divide(aspect_gradient, trace, out=gradients[..., 1, :])
        if frame is not None:
            centre, focal = gradients[..., -3:-1, :], gradients[..., -1, :]
            centre[...] = 0.0
            centre[..., 0, 3] = centre[..., 1, 4] = 1.0 / w22 / frame.size
            centre[..., 0, 5] = -e0 / w22 / frame.size
            centre[..., 1, 5] = -e1 / w22 / frame.size
            np.divide(0.5 * d_trace, trace, out=focal)
            focal[..., 5] -= 0.5 / w22
        d_terms = weights[:, None] * gradients @ np.swapaxes(d_w, -1, -2)
        return d_terms.reshape(len(e0), -1, 8)  # (C, 2, T/2, 8) per camera

    def pack(self, K, v, rotation_vectors, translations, points) -> np.ndarray:
        """The parameters `(..., N)` (K entries, v, r and t of every pose, the points) of
        `(..., 3, 3)` K, `(..., 3)` v, `(..., J - 1, 3)` r and t and `(..., M, 3)` points."""
        batch = K.shape[:-2]
        motions = np.concatenate([rotation_vectors, translations], axis=-1)
        return np.concatenate(
            [
                K[..., self._k_rows, self._k_cols],
                v,
                motions.reshape(batch + (-1,)),
                points.reshape(batch + (-1,)),
            ],
            axis=-1,
        )

    def unpack(self, x: np.ndarray):
        K = np.eye(3)
        for value, (i, j) in zip(x[:5], _K_ENTRIES, strict=True):
            K[i, j] = value
        v = x[5:8]
        poses = x[8 : 8 + 6 * (self.num_poses - 1)].reshape(-1, 6)
        points = x[8 + 6 * (self.num_poses - 1) :].reshape(-1, 3)
        return K, v, poses[:, :3], poses[:, 3:], points

    def evaluate(self, x: np.ndarray, with_jacobian: bool):
        """Residuals `(R,)` pixels and, optionally, their Jacobian `(R, N)` at `(N,)` x."""
        if not with_jacobian:
            return self.evaluate_batch(x[None], False)[0]
        residuals, jacobian = self.evaluate_batch(x[None], True)
        return residuals[0], jacobian[0]

    def evaluate_batch(self, x: np.ndarray, with_jacobian: bool):
        """:meth:`evaluate` for `(C, N)` parameter vectors at once: `(C, R)`, `(C, R, N)`."""
        if not with_jacobian:
            return self.evaluate_blocks(x, False)
        residuals, jacobian = self.evaluate_blocks(x, True)
        return residuals, jacobian.dense()

    def evaluate_blocks(self, x: np.ndarray, with_jacobian: bool):
        """:meth:`evaluate_batch` with the Jacobian by blocks, a
        :class:`~drake_ibvs.geometry.batched_lm.PointBlockJacobian` (each gripper point's
        three coordinates enter only its own 4 J pixel residuals)."""
        residuals, jacobian_of = self.evaluate_staged(x)
        return (residuals, jacobian_of()) if with_jacobian else residuals

    def evaluate_staged(self, x: np.ndarray):
        """The `(C, R)` residuals of `(C, N)` x, and a function that gives their Jacobian by
        blocks (:meth:`evaluate_blocks`) from the values computed on the way."""
        C, M, J = len(x), self.num_points, self.num_poses
        K = np.zeros((C, 3, 3))
        K[:, 2, 2] = 1.0
        rows, cols = self._k_rows, self._k_cols
        K[:, rows, cols] = x[:, :5]
        v = x[:, 5:8]
        pose_parameters = x[:, 8 : 8 + 6 * (J - 1)].reshape(C, J - 1, 6)
        points = x[:, 8 + 6 * (J - 1) :].reshape(C, M, 3)
        moved = np.empty((C * (J - 1), 3, 3))
        derivatives = np.empty((C * (J - 1), 3, 9))  # dR/dr, derivative index first
        for k, rotation_vector in enumerate(pose_parameters[..., :3].reshape(-1, 3)):
            moved[k], derivatives[k] = cv2.Rodrigues(rotation_vector)
        rotations = np.empty((C, J, 3, 3))
        rotations[:, 0] = _IDENTITY
        rotations[:, 1:] = moved.reshape(C, J - 1, 3, 3)
        derivatives = derivatives.reshape(C, J - 1, 3, 3, 3)
        Z = rotations @ np.swapaxes(points, 1, 2)[:, None]  # (C, J, 3, M)
        Z = np.swapaxes(Z, 2, 3)  # (C, J, M, 3)
        Z[:, 1:] += pose_parameters[..., None, 3:]
        cameras = np.empty((C, 2, 3, 3))
        cameras[:, 0] = K
        np.matmul(self.B, K, out=cameras[:, 1])
        cameras[:, 1] += self._e2_column * v[:, None, :]
        # (broadcast matmuls: faster than einsum on these small stacks)
        w = Z[:, :, None] @ np.swapaxes(cameras, -1, -2)[:, None]  # (C, J, 2, M, 3)
        w += self._offsets_by_camera
        uv = w[..., :2] / w[..., 2:]  # (C, J, 2, M, 2)
        residuals = (uv - self.images).reshape(C, -1)
        prior_jacobian_of = None
        if self.num_prior:
            prior, prior_jacobian_of = self._prior(cameras)
            residuals = np.concatenate([residuals, prior], axis=1)
        jacobian_of = functools.partial(
            self._jacobian, points, rotations, derivatives, Z, cameras, w, uv, prior_jacobian_of
        )
        return residuals, jacobian_of

    def _jacobian(
        self, points, rotations, derivatives, Z, cameras, w, uv, prior_jacobian_of
    ) -> PointBlockJacobian:
        """The Jacobian of :meth:`evaluate_staged` from its values on the way there."""
        C, J, _, M, _ = uv.shape
        rows, cols = self._k_rows, self._k_cols
        d_uv = np.zeros((C, J, 2, M, 2, 3))  # d(uv)/dw
        d_uv[..., 0, 0] = d_uv[..., 1, 1] = 1.0 / w[..., 2]
        d_uv[..., 2] = -uv / w[..., 2:]
        num_prior, num_shared = self.num_prior, 8 + 6 * (J - 1)
        pixel_rows = uv[0].size
        shared = np.zeros((C, pixel_rows + num_prior, num_shared))
        if num_prior:
            shared[:, -num_prior:, :8] = prior_jacobian_of()
        jacobian = shared[:, :pixel_rows].reshape(C, J, 2, M, 2, num_shared)
        through = d_uv @ self._sources_by_camera  # (C, J, 2, M, 2, 3)
        jacobian[..., :5] = through[..., rows] * Z[:, :, None, :, None][..., cols]
        jacobian[:, :, 1, :, :, 5:8] = (d_uv[:, :, 1] @ self.e2)[..., None] * Z[:, :, :, None]
        d_Z = d_uv @ cameras[:, None, :, None]  # (C, J, 2, M, 2, 3)
        if J > 1:
            dZ_dr = np.einsum("cjkab,cmb->cjmak", derivatives, points)  # (C, J-1, M, 3, 3)
            pose_block = np.concatenate([d_Z[:, 1:] @ dZ_dr[:, :, None], d_Z[:, 1:]], axis=-1)
            pose_columns = jacobian[:, 1:, ..., 8:].reshape(C, J - 1, 2, M, 2, J - 1, 6)
            pose_index = self._pose_index
            by_pose = pose_block.transpose(1, 0, 2, 3, 4, 5)  # (J - 1, C, 2, M, 2, 6)
            pose_columns[:, pose_index, :, :, :, pose_index] = by_pose
        point_block = d_Z @ rotations[:, :, None, None]  # (C, J, 2, M, 2, 3)
        point_block = point_block.transpose(0, 3, 1, 2, 4, 5).reshape(C, M, 4 * J, 3)
        return PointBlockJacobian(shared, point_block, self._point_rows)


def _invariant_conics(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`(P, 2, 3, 3)` p.s.d. conics l l^T and Re(c c^H) invariant under rotation conjugates.

    Each of `linear` `(P, 3, 3)` is first moved to the nearest rotation conjugate
    (eigenvalues {1, e^{+-i theta}}); l and c are its left eigenvectors for 1 and
    e^{i theta}, so every positive combination a l l^T + b Re(c c^H) is a metric in which it
    is a rotation. Also `(P,)` valid: False (and the conics meaningless) when a matrix is not
    near a rotation conjugate (det <= 0 or no complex pair).
    """
    moved, valid = nearest_rotation_conjugates(linear)
    values, vectors = np.linalg.eig(np.swapaxes(moved, 1, 2))
    index = np.arange(len(linear))
    axis = vectors[index, :, np.argmin(np.abs(values.imag), axis=1)].real  # (P, 3)
    circular = vectors[index, :, np.argmax(values.imag, axis=1)]
    planar = np.einsum("pi,pj->pij", circular, circular.conj()).real
    axial = np.einsum("pi,pj->pij", axis, axis) / np.sum(axis**2, axis=1)[:, None, None]
    planar = planar / np.trace(planar, axis1=1, axis2=2)[:, None, None]
    return np.stack([axial, planar], axis=1), valid


def _conic_from_motions(affine_linear: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """omega `(P, 3, 3)` p.d. with M_j^T omega M_j = omega for each row of `(P, Q, 3, 3)` M_j.

    Several motions fix omega up to scale (least squares over their invariance conditions).
    One rotation leaves a two-dimensional cone a l l^T + b Re(c c^H), a, b > 0 (a scaling
    along the axis commutes with the motion); the member closest to `prior` is taken. Falls
    back to `prior` when no positive-definite solution exists.
    """
    # Work in the frame of the prior's camera, where omega is near the identity and the
    # conditions are well scaled: M' = S^-1 M S, omega' = S^T omega S with S S^T = prior^-1.
    S = _upper_cholesky_of_inverse(prior[None])[0]
    S_inv = np.linalg.inv(S)
    omega = _conic_in_prior_frame(S_inv @ affine_linear @ S, S.T @ prior @ S)
    return S_inv.T @ omega @ S_inv


def _conic_in_prior_frame(affine_linear: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """:func:`_conic_from_motions` for well-scaled motions and a prior near the identity."""
    prior = prior / np.linalg.norm(prior)
    count, num_motions = affine_linear.shape[:2]
    solved = np.zeros(count, dtype=bool)
    omega = np.zeros((count, 3, 3))
    if num_motions > 1:
        index = np.triu_indices(3)
        basis = np.zeros((6, 3, 3))  # symmetric unit matrices E_ij = E_ji
        basis[np.arange(6), index[0], index[1]] = 1.0
        basis[np.arange(6), index[1], index[0]] = 1.0
        motions = affine_linear / np.cbrt(np.abs(np.linalg.det(affine_linear)))[..., None, None]
        # the invariance M^T omega M = omega, linear in omega's six entries: (P, Q, 6, 6)
        moved = np.einsum("pqba,ebc,pqcd->pqead", motions, basis, motions) - basis
        rows = np.swapaxes(moved[..., index[0], index[1]], -1, -2).reshape(count, -1, 6)
        _, singular, vt = np.linalg.svd(rows)
        omega[:, index[0], index[1]] = vt[:, -1]
        omega = omega + np.swapaxes(omega, 1, 2) - omega * np.eye(3)
        omega *= np.sign(np.trace(omega, axis1=1, axis2=2))[:, None, None]
        solved = (singular[:, -2] > 1e-6 * singular[:, 0]) & (np.linalg.eigvalsh(omega)[:, 0] > 0)
    cones, valid = _invariant_conics(affine_linear.reshape(-1, 3, 3))
    cones, valid = cones.reshape(count, num_motions, 2, 3, 3), valid.reshape(count, -1)
    cone = cones[np.arange(count), np.argmax(valid, axis=1)]  # the first valid motion's
    constrained = valid.any(axis=1)  # else every motion a translation: omega is free
    gram = np.einsum("paij,pbij->pab", cone, cone)
    gram = np.where(constrained[:, None, None], gram, np.eye(2))
    weights = np.linalg.solve(gram, np.einsum("paij,ij->pa", cone, prior)[..., None])[..., 0]
    weights = np.maximum(weights, 1e-3 * np.max(np.abs(weights), axis=1, keepdims=True) + 1e-12)
    from_cone = np.where(
        constrained[:, None, None], np.einsum("pa,paij->pij", weights, cone), prior
    )
    return np.where(solved[:, None, None], omega, from_cone)


def _upper_cholesky_of_inverse(omega: np.ndarray) -> np.ndarray:
    """Upper-triangular K `(P, 3, 3)` with K K^T = omega^-1, K_33 = 1, for `(P, 3, 3)` omega."""
    flip = np.eye(3)[::-1]
    lower = np.linalg.cholesky(flip @ np.linalg.inv(omega) @ flip)
    K = flip @ lower @ flip
    return K / K[:, 2:, 2:]


def initial_models(
    poses: np.ndarray, planes: np.ndarray, pixel_scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """K, v, rotations, translations and points from projective `(J, M, 4)` poses.

    One start per row of `planes` `(P, 4)`, estimates of pi_inf in the canonical frame: the
    affine reconstruction a plane gives fixes the absolute conic through the motions'
    linear parts. Returns `(P, 3, 3)`, `(P, 3)`, `(P, J, 3, 3)`, `(P, J, 3)` and
    `(P, M, 3)`; raises LinAlgError if a plane's start is degenerate.
    """
    planes = planes / planes[:, 3:]
    Z = poses[None, ..., :3] / np.einsum("jmi,pi->pjm", poses, planes)[..., None]  # (P, J, M, 3)
    source = np.concatenate([Z[:, 0], np.ones(Z.shape[:1] + Z.shape[2:3] + (1,))], axis=-1)
    affine = np.linalg.pinv(source)[:, None] @ Z[:, 1:]  # (P, J - 1, 4, 3): each pose's fit
    linear_parts = np.swapaxes(affine[..., :3, :], -1, -2)
    prior_K = np.diag([pixel_scale, pixel_scale, 1.0])
    prior = np.linalg.inv(prior_K @ prior_K.T)
    K = _upper_cholesky_of_inverse(_conic_from_motions(linear_parts, prior))
    v = -np.einsum("pji,pj->pi", K, planes[:, :3])
    Y = np.linalg.solve(K[:, None], np.swapaxes(Z, -1, -2))  # (P, J, 3, M)
    Y = np.swapaxes(Y, -1, -2)
    R, t = rigid_motion(Y[:, :1], Y[:, 1:])
    rotations = np.concatenate([np.broadcast_to(np.eye(3), (len(planes), 1, 3, 3)), R], axis=1)
    translations = np.concatenate([np.zeros((len(planes), 1, 3)), t], axis=1)
    return K, v, rotations, translations, Y[:, 0]


def _starts(
    problem: _Problem,
    poses: np.ndarray,
    images: np.ndarray,
    planes: list[np.ndarray],
    scene_points: np.ndarray,
) -> np.ndarray:
    """`(C, N)` parameters of :func:`initial_models` for the planes that leave all the points
    on one side (those with a degenerate start are left out)."""
    pixel_scale = float(np.max(np.abs(images)))
    points = np.vstack([poses.reshape(-1, 4), scene_points])
    planes = np.array(planes).reshape(-1, 4)
    planes = planes[(planes[:, 3] != 0) & quasi_affine(planes, points)]
    if not len(planes):
        return np.empty((0, problem.num_params))
    try:
        starts = [initial_models(poses, planes, pixel_scale)]
    except np.linalg.LinAlgError:  # some start is degenerate: find it, keep the others
        starts = []
        for plane in planes:
            try:
                starts.append(initial_models(poses, plane[None], pixel_scale))
            except np.linalg.LinAlgError:
                continue
    if not starts:
        return np.empty((0, problem.num_params))
    K, v, rotations, translations, points = (
        np.concatenate(part) for part in zip(*starts, strict=True)
    )
    motions = rotations[:, 1:].reshape(-1, 3, 3)
    rotation_vectors = np.array([cv2.Rodrigues(R)[0].ravel() for R in motions])
    shape = translations[:, 1:].shape
    return problem.pack(K, v, rotation_vectors.reshape(shape), translations[:, 1:], points)


def _fit_batch(
    problem: _Problem, x: np.ndarray, iterations: int, prune_ratio: float | None = None
) -> list[EuclideanModel]:
    """Models adjusted from `(C, N)` parameter vectors by batched Levenberg-Marquardt."""
    x, cost = batched_levenberg_marquardt(
        Staged(problem.evaluate_staged),
        x,
        iterations,
        tolerance=FIT_TOLERANCE,
        prune_ratio=prune_ratio,
    )
    models = [_model(problem, p) for p, c in zip(x, cost, strict=True) if np.isfinite(c)]
    return sorted(models, key=lambda model: model.rms_px)


def _model(problem: _Problem, parameters: np.ndarray) -> EuclideanModel:
    """The model of `(N,)` parameters, with the RMS of its pixel residuals."""
    K, v, rotation_vectors, translations, points = problem.unpack(parameters)
    rotations = np.array([np.eye(3)] + [cv2.Rodrigues(r)[0] for r in rotation_vectors])
    pixels = problem.images.size
    residuals = problem.evaluate(parameters, False)[:pixels]  # without the prior's
    rms = float(np.sqrt(np.sum(residuals**2) / (pixels / 2)))
    translations = np.vstack([np.zeros(3), translations])
    return EuclideanModel(K, v, rotations, translations, points, rms)


def first_motion_angle(x: np.ndarray) -> np.ndarray:
    """`(...)` the rotation angle |r_1| (rad) of the first motion of `(..., N)` parameters."""
    return np.linalg.norm(x[..., FIRST_ROTATION], axis=-1)


def model_parameters(model: EuclideanModel) -> np.ndarray:
    """The `(N,)` parameter vector of `model` (the layout of :class:`_Problem`)."""
    rotation_vectors = np.array([cv2.Rodrigues(R)[0].ravel() for R in model.rotations[1:]])
    motions = np.column_stack([rotation_vectors, model.translations[1:]])
    K = model.K
    return np.concatenate(
        [K[tuple(np.array(_K_ENTRIES).T)], model.v, motions.ravel(), model.points.ravel()]
    )


def refit_without_priors(
    model: EuclideanModel,
    images: np.ndarray,
    cameras: tuple[np.ndarray, np.ndarray],
    iterations: int,
    done: StoppingRule | None = None,
) -> tuple[EuclideanModel, np.ndarray]:
    """`model` adjusted further on the pixels alone: the model and its `(N,)` parameters.

    At most `iterations` steps, fewer where the stopping rule `done` (on the parameters and
    the pixel cost) ends them."""
    problem = _Problem(cameras[1][:, :3], cameras[1][:, 3], images)
    x, _ = batched_levenberg_marquardt(
        Staged(problem.evaluate_staged),
        model_parameters(model)[None],
        iterations,
        tolerance=1e-12,
        done=done,
    )
    return _model(problem, x[0]), x[0]


def intrinsics_implausibility(model: EuclideanModel, B: np.ndarray, e2: np.ndarray) -> float:
    """How far both cameras of `model` are from square pixels (zero skew, unit aspect).

    For omega = (C C^T)^-1 of a camera's 3x3 part C, zero skew is omega_01 = 0 and unit
    aspect omega_00 = omega_11. With two poses the frame is free up to a scaling s along the
    screw axis a, which moves omega to omega + t l l^T (t = s^2 - 1, l = C^-T a); the best t
    is taken. Returns the RMS of the four relative terms (0 for ideal cameras).
    """
    cameras = (model.K, B @ model.K + np.outer(e2, model.v))
    conics = [np.linalg.inv(C @ C.T) for C in cameras]
    if len(model.rotations) == 2:
        values, vectors = np.linalg.eig(model.rotations[1])
        axis = vectors[:, np.argmin(np.abs(values - 1))].real
        directions = [np.linalg.solve(C.T, axis) for C in cameras]
    else:
        directions = [np.zeros(3), np.zeros(3)]

    # the entries 00, 01, 11 of each conic and of its l l^T (scalars: a 1-D search)
    entries = [
        (omega[0, 0], omega[0, 1], omega[1, 1], d[0] * d[0], d[0] * d[1], d[1] * d[1])
        for omega, d in zip(conics, directions, strict=True)
    ]

    def terms(t: float) -> np.ndarray:
        out = []
        for o00, o01, o11, l00, l01, l11 in entries:
            m00, m01, m11 = o00 + t * l00, o01 + t * l01, o11 + t * l11
            mean = 0.5 * (m00 + m11)
            out += [m01 / mean, (m00 - m11) / mean]
        return np.array(out)

    if len(model.rotations) != 2:
        return float(np.sqrt(np.mean(terms(0.0) ** 2)))
    fit = minimize_scalar(lambda t: np.sum(terms(t) ** 2), bounds=(-0.999, 1e3), method="bounded")
    return float(np.sqrt(fit.fun / 4))


def quasi_affine(plane: np.ndarray, points: np.ndarray) -> bool | np.ndarray:
    """True if `plane` `(4,)` has all consistently signed `(K, 4)` points on one side.

    The plane at infinity never separates points seen in front of the cameras (nor cuts
    through them), so a candidate that does is no plane at infinity. For `(P, 4)` planes,
    `(P,)` booleans.
    """
    sides = points @ np.asarray(plane).T  # (K,) or (K, P)
    one_side = np.all(sides > 0, axis=0) | np.all(sides < 0, axis=0)
    return bool(one_side) if np.ndim(plane) == 1 else one_side


def screen_candidates(
    poses: np.ndarray,
    images: np.ndarray,
    cameras: tuple[np.ndarray, np.ndarray],
    planes: list[np.ndarray],
    keep: int,
    screen_iterations: int = 15,
    polish_iterations: int = 200,
    prune_ratio: float | None = None,
    scene_points: np.ndarray | None = None,
    prior_weight: float = 0.0,
    frame_prior: ImageFramePrior | None = None,
) -> list[EuclideanModel]:
    """Models from many candidate planes: all adjusted briefly, the `keep` best further.

    Batched Levenberg-Marquardt (:mod:`drake_ibvs.geometry.batched_lm`); best RMS first.
    With `prune_ratio`, a fit is no longer polished once its cost exceeds that multiple of
    the best one's. Planes that separate the gripper points or the `scene_points` `(N, 4)`
    (same frame) are not tried, and fits that end up separating them
    (:func:`is_admissible`) are polished only when too few others are left. A positive
    `prior_weight` (px) adds the square-pixel prior to the fit, and `frame_prior` the
    principal-point and focal-length prior (:class:`_Problem`).
    """
    scene_points = np.zeros((0, 4)) if scene_points is None else scene_points
    problem = _Problem(cameras[1][:, :3], cameras[1][:, 3], images, prior_weight, frame_prior)
    starts = _starts(problem, poses, images, planes, scene_points)
    if not len(starts):
        return []
    x, cost = batched_levenberg_marquardt(
        Staged(problem.evaluate_staged), starts, screen_iterations
    )
    order = [index for index in np.argsort(cost) if np.isfinite(cost[index])]
    admissible: list[int] = []
    for index in order:  # the best `keep` admissible fits, then the best of the others
        if is_admissible(_model(problem, x[index]), cameras, scene_points):
            admissible.append(index)
            if len(admissible) == keep:
                break
    best = (admissible + [index for index in order if index not in admissible])[:keep]
    return _fit_batch(problem, x[best], polish_iterations, prune_ratio)


def is_admissible(
    model: EuclideanModel, cameras: tuple[np.ndarray, np.ndarray], scene_points: np.ndarray
) -> bool:
    """True if the plane at infinity of `model` leaves its gripper points (every pose) and
    the `(N, 4)` `scene_points` (canonical frame, signed by the first camera) on one side."""
    gripper = np.vstack([model.projective_points(pose) for pose in range(len(model.rotations))])
    points = orient_by_first_camera(cameras[0], np.vstack([gripper, scene_points]))
    return quasi_affine(model.plane_at_infinity, points)


def most_plausible(
    models: list[EuclideanModel],
    cameras: tuple[np.ndarray, np.ndarray],
    tolerance: float,
    scene_points: np.ndarray | None = None,
) -> EuclideanModel:
    """Among models within `tolerance` x the best RMS, the one with the squarest pixels.

    With few poses the least-squares optimum is not always the true motion: distinct
    solutions fit the pixels almost equally well, and the wrong ones tend to put the plane
    at infinity through the scene (:func:`quasi_affine`, tested on the gripper points and
    on `scene_points` `(N, 4)`, same frame) or to need skewed or stretched cameras
    (:func:`intrinsics_implausibility`). Models that pass the first test are preferred.
    """
    scene_points = np.zeros((0, 4)) if scene_points is None else scene_points
    admissible = [model for model in models if is_admissible(model, cameras, scene_points)]
    models = admissible or models
    best = min(model.rms_px for model in models)
    close = [model for model in models if model.rms_px <= tolerance * best + 1e-12]
    B, e2 = cameras[1][:, :3], cameras[1][:, 3]
    return min(close, key=lambda model: intrinsics_implausibility(model, B, e2))
