"""Bundle adjustment on the manifold of displacement conjugates (the "bundle" method).

Every motion of the gripper is H_j = A^-1 D_j A with D_j rigid and A the unknown upgrade
from the projective frame of F to a Euclidean one. In the canonical frame (P = [I|0]),
A^-1 = [[K, 0], [v^T, 1]] with K upper-triangular (K_33 = 1: it fixes the scale of A) and
the plane at infinity pi = (-K^-T v, 1); the cameras of the Euclidean frame are then

    Q = [K | 0],   Q' = [B K + e' v^T | e'],   with P' = [B | e'] from F.

The unknowns are K (5), v (3), a rigid motion per pose after the first (6 each) and the
gripper points in the first pose (3 each); the residuals are every gripper point's pixel
error in both images at every pose. The fit is a Levenberg-Marquardt least squares with an
analytic Jacobian. With two poses one direction stays free (a scaling along the screw axis
commutes with the motion); the views are invariant to it.

Every estimate of this form is exactly a displacement conjugate, so its eigenvalues are
{1, 1, e^{i theta}, e^{-i theta}} by construction (the paper's eqs. 14-16 hold exactly).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize_scalar

from drake_ibvs.geometry.batched_lm import batched_levenberg_marquardt
from drake_ibvs.geometry.plane_search import nearest_rotation_conjugates
from drake_ibvs.geometry.triangulation import orient_by_first_camera

_K_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))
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
        rms_px: RMS pixel residual of the fit.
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


def _rodrigues(rotation_vector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R `(3, 3)` and dR/dr `(3, 3, 3)` (derivative index first)."""
    R, jacobian = cv2.Rodrigues(rotation_vector)
    return R, jacobian.reshape(3, 3, 3)


class _Problem:
    """Residuals and Jacobian of the bundle adjustment for fixed canonical cameras."""

    def __init__(self, B: np.ndarray, e2: np.ndarray, images: np.ndarray):
        self.B = B
        self.e2 = e2
        self.images = images  # (J, 2, M, 2)
        self.num_poses, _, self.num_points, _ = images.shape
        self.num_params = 8 + 6 * (self.num_poses - 1) + 3 * self.num_points
        self._k_rows, self._k_cols = np.array(_K_ENTRIES).T
        self._sources = np.stack([np.eye(3), B])  # dC/dK_ij = S[:, i] e_j^T, left and right
        self._camera_offsets = np.stack([np.zeros(3), e2])  # (2, 3)

    def pack(self, K, v, rotation_vectors, translations, points) -> np.ndarray:
        return np.concatenate(
            [
                [K[i, j] for i, j in _K_ENTRIES],
                v,
                np.column_stack([rotation_vectors, translations]).ravel(),
                points.ravel(),
            ]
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
        C, M, J = len(x), self.num_points, self.num_poses
        K = np.zeros((C, 3, 3))
        K[:, 2, 2] = 1.0
        rows, cols = self._k_rows, self._k_cols
        K[:, rows, cols] = x[:, :5]
        v = x[:, 5:8]
        pose_parameters = x[:, 8 : 8 + 6 * (J - 1)].reshape(C, J - 1, 6)
        points = x[:, 8 + 6 * (J - 1) :].reshape(C, M, 3)
        rotations = np.empty((C, J, 3, 3))
        rotations[:, 0] = np.eye(3)
        derivatives = np.empty((C, J - 1, 3, 3, 3))
        for c in range(C):
            for j in range(J - 1):
                rotations[c, j + 1], derivatives[c, j] = _rodrigues(pose_parameters[c, j, :3])
        Z = rotations @ np.swapaxes(points, 1, 2)[:, None]  # (C, J, 3, M)
        Z = np.swapaxes(Z, 2, 3)  # (C, J, M, 3)
        Z[:, 1:] += pose_parameters[..., None, 3:]
        cameras = np.stack([K, self.B @ K + self.e2[None, :, None] * v[:, None, :]], axis=1)
        w = np.einsum("ckab,cjmb->cjkma", cameras, Z) + self._camera_offsets[None, None, :, None]
        uv = w[..., :2] / w[..., 2:]  # (C, J, 2, M, 2)
        residuals = (uv - self.images).reshape(C, -1)
        if not with_jacobian:
            return residuals
        d_uv = np.zeros((C, J, 2, M, 2, 3))  # d(uv)/dw
        d_uv[..., 0, 0] = d_uv[..., 1, 1] = 1.0 / w[..., 2]
        d_uv[..., 2] = -uv / w[..., 2:]
        jacobian = np.zeros((C, J, 2, M, 2, self.num_params))
        through = np.einsum("cjkmxa,kai->cjkmxi", d_uv, self._sources)
        jacobian[..., :5] = through[..., rows] * Z[:, :, None, :, None][..., cols]
        jacobian[:, :, 1, :, :, 5:8] = (d_uv[:, :, 1] @ self.e2)[..., None] * Z[:, :, :, None]
        d_Z = np.einsum("cjkmxa,ckab->cjkmxb", d_uv, cameras)  # (C, J, 2, M, 2, 3)
        if J > 1:
            dZ_dr = np.einsum("cjkab,cmb->cjmak", derivatives, points)  # (C, J-1, M, 3, 3)
            pose_block = np.concatenate(
                [np.einsum("cjkmxa,cjmal->cjkmxl", d_Z[:, 1:], dZ_dr), d_Z[:, 1:]], axis=-1
            )
            pose_columns = jacobian[:, 1:, ..., 8 : 8 + 6 * (J - 1)].reshape(
                C, J - 1, 2, M, 2, J - 1, 6
            )
            pose_index = np.arange(J - 1)
            pose_columns[:, pose_index, :, :, :, pose_index] = np.moveaxis(pose_block, 1, 0)
        point_block = np.einsum("cjkmxa,cjab->mcjkxb", d_Z, rotations)  # (M, C, J, 2, 2, 3)
        point_columns = jacobian[..., 8 + 6 * (J - 1) :].reshape(C, J, 2, M, 2, M, 3)
        point_index = np.arange(M)
        point_columns[:, :, :, point_index, :, point_index] = point_block
        return residuals, jacobian.reshape(C, -1, self.num_params)


def _invariant_conics(linear: np.ndarray) -> np.ndarray | None:
    """`(2, 3, 3)` the p.s.d. conics l l^T and Re(c c^H) invariant under a rotation conjugate.

    `linear` `(3, 3)` is first moved to the nearest rotation conjugate (eigenvalues
    {1, e^{+-i theta}}); l and c are its left eigenvectors for 1 and e^{i theta}, so every
    positive combination a l l^T + b Re(c c^H) is a metric in which it is a rotation. None
    when `linear` is not near a rotation conjugate (det <= 0 or no complex pair).
    """
    moved, valid = nearest_rotation_conjugates(linear[None])
    if not valid[0]:
        return None
    values, vectors = np.linalg.eig(moved[0].T)
    real = np.argmin(np.abs(values.imag))
    rotating = np.argmax(values.imag)
    axis = vectors[:, real].real
    circular = vectors[:, rotating]
    planar = np.outer(circular, circular.conj()).real
    return np.stack([np.outer(axis, axis) / (axis @ axis), planar / np.trace(planar)])


def _conic_from_motions(affine_linear: list[np.ndarray], prior: np.ndarray) -> np.ndarray:
    """omega `(3, 3)` p.d. with M_j^T omega M_j = omega for the affine linear parts M_j.

    Several motions fix omega up to scale (least squares over their invariance conditions).
    One rotation leaves a two-dimensional cone a l l^T + b Re(c c^H), a, b > 0 (a scaling
    along the axis commutes with the motion); the member closest to `prior` is taken. Falls
    back to `prior` when no positive-definite solution exists.
    """
    # Work in the frame of the prior's camera, where omega is near the identity and the
    # conditions are well scaled: M' = S^-1 M S, omega' = S^T omega S with S S^T = prior^-1.
    S = _upper_cholesky_of_inverse(prior)
    S_inv = np.linalg.inv(S)
    affine_linear = [S_inv @ M @ S for M in affine_linear]
    return S_inv.T @ _conic_in_prior_frame(affine_linear, S.T @ prior @ S) @ S_inv


def _conic_in_prior_frame(affine_linear: list[np.ndarray], prior: np.ndarray) -> np.ndarray:
    """:func:`_conic_from_motions` for well-scaled motions and a prior near the identity."""
    prior = prior / np.linalg.norm(prior)
    if len(affine_linear) > 1:
        index = np.triu_indices(3)
        basis = np.zeros((6, 3, 3))  # symmetric unit matrices E_ij = E_ji
        basis[np.arange(6), index[0], index[1]] = 1.0
        basis[np.arange(6), index[1], index[0]] = 1.0
        motions = np.array(affine_linear)
        motions /= np.cbrt(np.abs(np.linalg.det(motions)))[:, None, None]
        # the invariance M^T omega M = omega, linear in omega's six entries: (P, 6, 6)
        moved = np.einsum("pba,ebc,pcd->pead", motions, basis, motions) - basis
        rows = np.swapaxes(moved[:, :, index[0], index[1]], 1, 2).reshape(-1, 6)
        _, singular, vt = np.linalg.svd(rows)
        omega = np.zeros((3, 3))
        omega[index] = vt[-1]
        omega = omega + omega.T - np.diag(np.diag(omega))
        omega *= np.sign(np.trace(omega))
        if singular[-2] > 1e-6 * singular[0] and np.linalg.eigvalsh(omega)[0] > 0:
            return omega
    cones = (cone for M in affine_linear if (cone := _invariant_conics(M)) is not None)
    cone = next(cones, None)
    if cone is None:  # every motion a translation: omega is not constrained
        return prior
    gram = np.einsum("aij,bij->ab", cone, cone)
    weights = np.linalg.solve(gram, np.einsum("aij,ij->a", cone, prior))
    weights = np.maximum(weights, 1e-3 * np.max(np.abs(weights)) + 1e-12)
    return np.einsum("a,aij->ij", weights, cone)


def _upper_cholesky_of_inverse(omega: np.ndarray) -> np.ndarray:
    """Upper-triangular K with K K^T = omega^-1, K_33 = 1."""
    S = np.linalg.inv(omega)
    flip = np.eye(3)[::-1]
    lower = np.linalg.cholesky(flip @ S @ flip)
    K = flip @ lower @ flip
    return K / K[2, 2]


def _kabsch(source: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) `(P, 3, 3)`, `(P, 3)` minimising |R source + t - target| for each target.

    `source` `(M, 3)`, `targets` `(P, M, 3)`.
    """
    cs, ct = source.mean(axis=0), targets.mean(axis=1)
    u, _, vt = np.linalg.svd(np.swapaxes(targets - ct[:, None], 1, 2) @ (source - cs))
    flip = np.ones((len(targets), 3))
    flip[:, 2] = np.sign(np.linalg.det(u @ vt))
    R = (u * flip[:, None]) @ vt
    return R, ct - R @ cs


def initial_model(
    poses: np.ndarray, plane: np.ndarray, pixel_scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """K, v, rotations, translations and points from projective `(J, M, 4)` poses.

    `plane` is an estimate of pi_inf in the canonical frame: the affine reconstruction it
    gives fixes the absolute conic through the motions' linear parts.
    """
    plane = plane / plane[3]
    A_affine = np.eye(4)
    A_affine[3] = plane
    affine_points = poses @ A_affine.T
    Z = affine_points[..., :3] / affine_points[..., 3:]
    source = np.column_stack([Z[0], np.ones(len(Z[0]))])
    affine = np.linalg.pinv(source) @ Z[1:]  # (J - 1, 4, 3): every pose's affine fit
    linear_parts = list(np.swapaxes(affine[:, :3], 1, 2))
    prior_K = np.array([[pixel_scale, 0, 0], [0, pixel_scale, 0], [0, 0, 1.0]])
    prior = np.linalg.inv(prior_K @ prior_K.T)
    K = _upper_cholesky_of_inverse(_conic_from_motions(linear_parts, prior))
    v = -K.T @ plane[:3]
    Y = np.linalg.solve(K, Z.reshape(-1, 3).T).T.reshape(Z.shape)
    R, t = _kabsch(Y[0], Y[1:])
    rotations = np.concatenate([np.eye(3)[None], R])
    translations = np.concatenate([np.zeros((1, 3)), t])
    return K, v, rotations, translations, Y[0]


def _pack_start(problem: _Problem, start: tuple[np.ndarray, ...]) -> np.ndarray:
    """The parameter vector of `start` = (K, v, rotations, translations, points)."""
    K, v, rotations, translations, points = start
    rotation_vectors = np.array([cv2.Rodrigues(R)[0].ravel() for R in rotations[1:]])
    return problem.pack(K, v, rotation_vectors.reshape(-1, 3), translations[1:], points)


def _fit_batch(
    problem: _Problem, x: np.ndarray, iterations: int, prune_ratio: float | None = None
) -> list[EuclideanModel]:
    """Models adjusted from `(C, N)` parameter vectors by batched Levenberg-Marquardt."""
    x, cost = batched_levenberg_marquardt(
        problem.evaluate_batch, x, iterations, tolerance=FIT_TOLERANCE, prune_ratio=prune_ratio
    )
    models = [_model(problem, p, c) for p, c in zip(x, cost, strict=True) if np.isfinite(c)]
    return sorted(models, key=lambda model: model.rms_px)


def _model(problem: _Problem, parameters: np.ndarray, cost: float) -> EuclideanModel:
    """The model of `(N,)` parameters whose sum of squared residuals is `cost`."""
    K, v, rotation_vectors, translations, points = problem.unpack(parameters)
    rotations = np.array([np.eye(3)] + [cv2.Rodrigues(r)[0] for r in rotation_vectors])
    rms = float(np.sqrt(cost / (problem.images.size / 2)))
    return EuclideanModel(K, v, rotations, np.vstack([np.zeros(3), translations]), points, rms)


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

    def terms(t: float) -> np.ndarray:
        out = []
        for omega, direction in zip(conics, directions, strict=True):
            moved = omega + t * np.outer(direction, direction)
            mean = 0.5 * (moved[0, 0] + moved[1, 1])
            out += [moved[0, 1] / mean, (moved[0, 0] - moved[1, 1]) / mean]
        return np.array(out)

    if len(model.rotations) != 2:
        return float(np.sqrt(np.mean(terms(0.0) ** 2)))
    fit = minimize_scalar(lambda t: np.sum(terms(t) ** 2), bounds=(-0.999, 1e3), method="bounded")
    return float(np.sqrt(fit.fun / 4))


def quasi_affine(plane: np.ndarray, points: np.ndarray) -> bool:
    """True if `plane` `(4,)` has all consistently signed `(K, 4)` points on one side.

    The plane at infinity never separates points seen in front of the cameras (nor cuts
    through them), so a candidate that does is no plane at infinity.
    """
    sides = points @ plane
    return bool(np.all(sides > 0) or np.all(sides < 0))


def _starts(
    poses: np.ndarray, images: np.ndarray, planes: list[np.ndarray], scene_points: np.ndarray
) -> list[tuple]:
    """:func:`initial_model` for each plane that leaves all the points on one side."""
    pixel_scale = float(np.max(np.abs(images)))
    points = np.vstack([poses.reshape(-1, 4), scene_points])
    starts = []
    for plane in planes:
        if plane[3] == 0 or not quasi_affine(plane, points):
            continue
        try:
            starts.append(initial_model(poses, plane, pixel_scale))
        except np.linalg.LinAlgError:
            continue
    return starts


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
) -> list[EuclideanModel]:
    """Models from many candidate planes: all adjusted briefly, the `keep` best further.

    Batched Levenberg-Marquardt (:mod:`drake_ibvs.geometry.batched_lm`); best RMS first.
    With `prune_ratio`, a fit is no longer polished once its cost exceeds that multiple of
    the best one's. Planes that separate the gripper points or the `scene_points` `(N, 4)`
    (same frame) are not tried, and fits that end up separating them
    (:func:`is_admissible`) are polished only when too few others are left.
    """
    scene_points = np.zeros((0, 4)) if scene_points is None else scene_points
    problem = _Problem(cameras[1][:, :3], cameras[1][:, 3], images)
    starts = [
        _pack_start(problem, start) for start in _starts(poses, images, planes, scene_points)
    ]
    if not starts:
        return []
    x, cost = batched_levenberg_marquardt(
        problem.evaluate_batch, np.array(starts), screen_iterations
    )
    order = [index for index in np.argsort(cost) if np.isfinite(cost[index])]
    admissible: list[int] = []
    for index in order:  # the best `keep` admissible fits, then the best of the others
        if is_admissible(_model(problem, x[index], cost[index]), cameras, scene_points):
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
