"""Weak calibration: the fundamental matrix and the canonical projective cameras (§II-A)."""

from __future__ import annotations

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError

#: OpenCV estimators selectable by name; "8point" is Hartley's normalised 8-point algorithm.
FUNDAMENTAL_METHODS = {
    "8point": cv2.FM_8POINT,
    "lmeds": cv2.FM_LMEDS,
    "ransac": cv2.FM_RANSAC,
    "magsac": cv2.USAC_MAGSAC,
}


def estimate_fundamental(
    left: np.ndarray,
    right: np.ndarray,
    method: str = "8point",
    threshold_px: float = 3.0,
    refine: bool = True,
) -> np.ndarray:
    """Fundamental matrix F with x'^T F x = 0 from `(N, 2)` pixel correspondences, N >= 8.

    `method` is one of :data:`FUNDAMENTAL_METHODS`; the robust ones ("lmeds", "ransac",
    "magsac") reject outliers. With `refine`, the estimate is refined on the inliers by
    minimising the Sampson distance (Hartley & Zisserman §11.4.3): OpenCV's linear solution
    is accurate to only ~1e-5 px on exact data. Returns `(3, 3)`, unit Frobenius norm.
    """
    left = np.ascontiguousarray(left, dtype=np.float64)
    right = np.ascontiguousarray(right, dtype=np.float64)
    if len(left) < 8:
        raise DrakeIbvsError(
            f"the fundamental matrix needs at least 8 correspondences, got {len(left)}: "
            "add calibration correspondences"
        )
    if method not in FUNDAMENTAL_METHODS:
        raise DrakeIbvsError(
            f"unknown fundamental-matrix method {method!r}; choose one of "
            f"{sorted(FUNDAMENTAL_METHODS)}"
        )
    F, mask = cv2.findFundamentalMat(
        left, right, FUNDAMENTAL_METHODS[method], threshold_px, 0.999, 2000
    )
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        raise DrakeIbvsError(
            "the fundamental matrix could not be estimated: the correspondences are "
            "degenerate (e.g. all on one plane or line); add correspondences off that surface"
        )
    F = F / np.linalg.norm(F)
    if refine:
        inliers = np.ones(len(left), bool) if mask is None else mask.ravel().astype(bool)
        F = refine_fundamental(F, left[inliers], right[inliers])
    return F


def sampson_distance(F: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """First-order geometric error of `(N, 2)` correspondences under F, `(N,)` pixels."""
    x = np.column_stack([left, np.ones(len(left))])
    x2 = np.column_stack([right, np.ones(len(right))])
    Fx = x @ F.T
    Ftx2 = x2 @ F
    algebraic = np.einsum("ij,ij->i", x2, Fx)
    return algebraic / np.sqrt(Fx[:, 0] ** 2 + Fx[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2)


def _sampson_and_jacobian(
    F: np.ndarray, x: np.ndarray, x2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sampson residuals `(N,)` and their derivative `(N, 9)` w.r.t. F's entries (row-major)."""
    Fx = x @ F.T
    Ftx2 = x2 @ F
    algebraic = np.einsum("ij,ij->i", x2, Fx)
    den = Fx[:, 0] ** 2 + Fx[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2
    d_algebraic = np.einsum("ia,ib->iab", x2, x)
    d_den = np.zeros_like(d_algebraic)
    d_den[:, :2, :] += 2.0 * Fx[:, :2, None] * x[:, None, :]
    d_den[:, :, :2] += 2.0 * x2[:, :, None] * Ftx2[:, None, :2]
    root = np.sqrt(den)
    jacobian = (
        d_algebraic / root[:, None, None] - (algebraic / (2.0 * den * root))[:, None, None] * d_den
    )
    return algebraic / root, jacobian.reshape(-1, 9)


def refine_fundamental(
    F: np.ndarray, left: np.ndarray, right: np.ndarray, iterations: int = 30
) -> np.ndarray:
    """Levenberg-Marquardt on the Sampson distance over rank-2 matrices (7 parameters).

    F = U diag(1, s, 0) V^T is updated by rotations of U and V and a log-ratio of s, with
    analytic derivatives; a few iterations reach the minimum. The fit runs in coordinates
    centred per image and scaled by one common factor, which keeps it well conditioned and
    scales every Sampson distance by that same factor.
    """
    c1, c2 = left.mean(axis=0), right.mean(axis=0)
    scale = np.sqrt(2.0) / np.mean(
        np.r_[np.linalg.norm(left - c1, axis=1), np.linalg.norm(right - c2, axis=1)]
    )
    T1 = np.array([[scale, 0, -scale * c1[0]], [0, scale, -scale * c1[1]], [0, 0, 1]])
    T2 = np.array([[scale, 0, -scale * c2[0]], [0, scale, -scale * c2[1]], [0, 0, 1]])
    F_normalised = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
    refined = _refine_normalised(
        F_normalised / np.linalg.norm(F_normalised),
        np.column_stack([left, np.ones(len(left))]) @ T1.T,
        np.column_stack([right, np.ones(len(right))]) @ T2.T,
        iterations,
    )
    F = T2.T @ refined @ T1
    return F / np.linalg.norm(F)


def _refine_normalised(F: np.ndarray, x: np.ndarray, x2: np.ndarray, iterations: int) -> np.ndarray:
    """The LM iterations of :func:`refine_fundamental` on homogeneous `(N, 3)` points."""
    U, singular, Vt = np.linalg.svd(F)
    V = Vt.T
    ratio = singular[1] / singular[0]
    if ratio <= 0:
        return F
    generators = [skew(e) for e in np.eye(3)]

    def compose(U: np.ndarray, V: np.ndarray, ratio: float) -> np.ndarray:
        return U @ np.diag([1.0, ratio, 0.0]) @ V.T

    current = compose(U, V, ratio)
    residual, d_entries = _sampson_and_jacobian(current, x, x2)
    cost = residual @ residual
    damping = 1e-3
    for _ in range(iterations):
        D = np.diag([1.0, ratio, 0.0])
        tangents = [U @ g @ D @ V.T for g in generators]
        tangents += [-U @ D @ g @ V.T for g in generators]
        tangents.append(U @ np.diag([0.0, ratio, 0.0]) @ V.T)
        J = d_entries @ np.array([t.ravel() for t in tangents]).T
        normal = J.T @ J
        gradient = J.T @ residual
        while True:
            step = np.linalg.solve(normal + damping * np.diag(np.diag(normal) + 1e-12), -gradient)
            U_new = U @ cv2.Rodrigues(step[:3])[0]
            V_new = V @ cv2.Rodrigues(step[3:6])[0]
            ratio_new = ratio * np.exp(step[6])
            candidate = compose(U_new, V_new, ratio_new)
            new_residual, new_d = _sampson_and_jacobian(candidate, x, x2)
            new_cost = new_residual @ new_residual
            if new_cost <= cost:
                break
            damping *= 10.0
            if damping > 1e12:
                return current / np.linalg.norm(current)
        converged = np.abs(step).max() < 1e-12 or new_cost < 1e-28 * len(x)
        U, V, ratio, current = U_new, V_new, ratio_new, candidate
        residual, d_entries, cost = new_residual, new_d, new_cost
        damping = max(damping / 10.0, 1e-9)
        if converged:
            break
    return current / np.linalg.norm(current)


def epipoles(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The epipoles `(e, e')` as unit 3-vectors: F e = 0 and F^T e' = 0."""
    _, _, vt = np.linalg.svd(F)
    _, _, vt_t = np.linalg.svd(F.T)
    return vt[-1], vt_t[-1]


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]x of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def canonical_cameras(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The canonical projective cameras P = [I|0], P' = [[e']x F | e'], each `(3, 4)`."""
    _, e2 = epipoles(F)
    P = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([skew(e2) @ F, e2[:, None]])
    return P, P2


def symmetric_epipolar_distance(F: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Per correspondence, the RMS of the two point-to-epipolar-line distances, `(N,)` pixels."""
    x = np.column_stack([left, np.ones(len(left))])
    x2 = np.column_stack([right, np.ones(len(right))])
    lines2 = x @ F.T  # epipolar lines in the right image
    lines1 = x2 @ F  # epipolar lines in the left image
    algebraic = np.einsum("ij,ij->i", x2, lines2)
    d2 = algebraic / np.hypot(lines2[:, 0], lines2[:, 1])
    d1 = algebraic / np.hypot(lines1[:, 0], lines1[:, 1])
    return np.sqrt(0.5 * (d1**2 + d2**2))
