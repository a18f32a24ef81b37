"""Screw analysis of a projective displacement H = T D T^-1 (eqs. 3-5).

The eigenvalues of a displacement, scaled to det H = 1, are {1, 1, e^{i theta}, e^{-i theta}}.
The eigenvector E1 of eigenvalue 1 (the screw direction) and the complex pair E3, E4 (the
circular points of the planes perpendicular to the axis) span the plane at infinity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_ibvs.errors import DrakeIbvsError

#: Relative size below which a singular value of (H - I) counts as zero (noise-free data).
#: Exact pure rotations give sigma_3 / sigma_1 <= 7e-13 and general screws down to 1.4e-8
#: (a 0.19 mm pitch over a 136 deg turn, task 659 of benchmarks/planner.py), so 1e-10 keeps
#: two decades on either side; noisy estimates sit far above both.
DEGENERACY_TOLERANCE = 1e-10
#: sigma_2 (H - I) / |H| below which the motion is a pure translation (rank-one H - I). An
#: estimate of a pure translation carries a sigma_2 of estimation error that does not shrink
#: with the translation, so a test relative to sigma_1 took small translations for rotations
#: (noise-free linear estimates of 1-20 mm: 5e-10 to 1.3e-10 of sigma_1). Relative to |H|,
#: 100 noise-free tasks per kind gave at most 1.1e-10 for pure translations (linear and
#: bundle methods) and at least 1.1e-3 for turns of 0.5 deg or more. sqrt(eps) sits between,
#: and below it the eigenvalues e^{+-i theta} of a near-defective H are not resolved anyway.
TRANSLATION_TOLERANCE = 1e-8


@dataclass(frozen=True)
class ScrewAnalysis:
    """The projective screw of a displacement conjugate H.

    Attributes:
        H: `(4, 4)` the motion scaled to det H = 1, trace >= 0.
        theta: rotation angle about the screw axis (rad), in [0, pi] (eq. 4).
        eigenvalues: `(4,)` complex, ordered (1-ish, 1-ish, e^{i theta}, e^{-i theta}).
        axis_point: `(4,)` E1, the screw direction's point at infinity.
        circular_point: `(4,)` complex E3 (E4 is its conjugate).
        plane_at_infinity: `(4,)` unit plane through E1, E3, E4, or None when one motion
            does not fix it (a pure rotation).
        kind: "general", "pure_rotation" (no translation along the axis) or
            "pure_translation" (theta = 0).
    """

    H: np.ndarray
    theta: float
    eigenvalues: np.ndarray
    axis_point: np.ndarray
    circular_point: np.ndarray | None
    plane_at_infinity: np.ndarray | None
    kind: str


def normalize_motion(H: np.ndarray) -> np.ndarray:
    """H scaled to det H = 1 with tr H >= 0 (the sign of a 4x4 determinant is intrinsic)."""
    det = np.linalg.det(H)
    if not np.isfinite(det) or det <= 0:
        raise DrakeIbvsError(
            "the estimated motion is not a displacement (det H <= 0: it reverses orientation); "
            "check the correspondences or use more gripper points"
        )
    Hn = H / det**0.25
    return -Hn if np.trace(Hn) < 0 else Hn


def analyse_screw(H: np.ndarray, plane_at_infinity: np.ndarray | None = None) -> ScrewAnalysis:
    """Eigen-analysis of H (eqs. 4-5); with `plane_at_infinity` given, E1, E3 lie on it.

    Raises DrakeIbvsError when H has no admissible eigen-structure (det H <= 0, or a
    rotation with no complex eigenvalue pair).
    """
    Hn = normalize_motion(H)
    singular = np.linalg.svd(Hn - np.eye(4), compute_uv=False)
    scale = max(singular[0], 1e-300)
    if singular[0] < DEGENERACY_TOLERANCE:
        kind = "identity"
    elif singular[1] < TRANSLATION_TOLERANCE * np.linalg.norm(Hn, 2):
        kind = "pure_translation"
    elif singular[2] < DEGENERACY_TOLERANCE * scale:
        kind = "pure_rotation"
    else:
        kind = "general"

    if kind in ("identity", "pure_translation"):
        # An elation I + d pi^T: its row space is the plane at infinity (eq. 6 text).
        _, _, vt = np.linalg.svd(Hn - np.eye(4))
        plane = vt[0] if kind == "pure_translation" else plane_at_infinity
        direction = (Hn - np.eye(4)) @ vt[0] if kind == "pure_translation" else np.eye(4)[0]
        return ScrewAnalysis(
            H=Hn,
            theta=0.0,
            eigenvalues=np.ones(4, dtype=complex),
            axis_point=direction / np.linalg.norm(direction),
            circular_point=None,
            plane_at_infinity=plane if plane_at_infinity is None else plane_at_infinity,
            kind="pure_translation",
        )

    eigenvalues, vectors = np.linalg.eig(Hn)
    pair = np.argsort(-np.abs(eigenvalues.imag))[:2]
    if np.abs(eigenvalues[pair[0]].imag) < 1e-12:
        raise DrakeIbvsError(
            "the estimated motion has no complex eigenvalue pair, so it is not a rotation "
            f"(eigenvalues {np.round(eigenvalues, 3).tolist()}): the projective motion is too "
            "noisy for this estimator; use method 'bundle', more gripper points or extra poses"
        )
    upper = pair[0] if eigenvalues[pair[0]].imag > 0 else pair[1]
    real_ones = np.setdiff1d(np.arange(4), pair)
    theta = float(np.angle(eigenvalues[upper]))
    circular = vectors[:, upper]

    if plane_at_infinity is None and kind == "general":
        # range(H - I) = span{E1, E3, E4} (the Jordan chain of eigenvalue 1 ends in E1), so
        # pi_inf is the left null vector of H - I: well conditioned where E1 itself, an
        # eigenvector of a defective eigenvalue, is not.
        u, _, _ = np.linalg.svd(Hn - np.eye(4))
        plane_at_infinity = u[:, 3]
    if plane_at_infinity is not None:
        plane = plane_at_infinity / np.linalg.norm(plane_at_infinity)
        axis = _axis_on_plane(Hn, plane)
        circular = _circular_on_plane(Hn, plane, eigenvalues[upper])
    else:
        # A pure rotation: E1 is the real eigenvector closest to the span of E3, E4.
        candidates = vectors[:, real_ones].real
        q, _ = np.linalg.qr(np.column_stack([circular.real, circular.imag]))
        off_plane = [np.linalg.norm(c - q @ (q.T @ c)) / np.linalg.norm(c) for c in candidates.T]
        axis = candidates[:, int(np.argmin(off_plane))]
        plane = None
    ordered = np.r_[eigenvalues[real_ones], eigenvalues[upper], np.conj(eigenvalues[upper])]
    return ScrewAnalysis(
        H=Hn,
        theta=abs(theta),
        eigenvalues=ordered,
        axis_point=axis / np.linalg.norm(axis),
        circular_point=circular / np.linalg.norm(circular),
        plane_at_infinity=plane,
        kind=kind,
    )


def _affine_basis(plane: np.ndarray) -> np.ndarray:
    """`(4, 3)` orthonormal basis of the points on `plane` (its null space)."""
    _, _, vt = np.linalg.svd(plane[None, :])
    return vt[1:].T


def _restricted(Hn: np.ndarray, plane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H acting on the points of its fixed `plane`: `(3, 3)` matrix in the plane's basis."""
    B = _affine_basis(plane)
    return B.T @ Hn @ B, B


def _axis_on_plane(Hn: np.ndarray, plane: np.ndarray) -> np.ndarray:
    M, B = _restricted(Hn, plane)
    values, vectors = np.linalg.eig(M)
    real = int(np.argmin(np.abs(values.imag) + np.abs(values - 1)))
    return B @ vectors[:, real].real


def _circular_on_plane(Hn: np.ndarray, plane: np.ndarray, value: complex) -> np.ndarray:
    M, B = _restricted(Hn, plane)
    values, vectors = np.linalg.eig(M)
    if np.max(np.abs(values.imag)) < 1e-12:
        raise DrakeIbvsError(
            "the estimated motion has no complex eigenvalue pair on its plane at infinity, so "
            f"it is not a rotation there (eigenvalues {np.round(values.real, 3).tolist()}); "
            "the estimate is too noisy: use the bundle method, more gripper points or "
            "extra_poses"
        )
    best = int(np.argmin(np.abs(values - value)))
    return B @ vectors[:, best]


def rotation_about_point(screw: ScrewAnalysis, center: np.ndarray, fraction: float) -> np.ndarray:
    """H_k = V diag(1, 1, e^{i f theta}, e^{-i f theta}) V^-1 with V = [E1, G0, E3, E4] (eq. 5).

    The eigenvector missing from a defective H is replaced by the knot point `center` (G0),
    so H_k rotates by `fraction * theta` about the line through G0 parallel to the screw
    axis. Real by construction; `(4, 4)`.
    """
    if screw.circular_point is None:
        return np.eye(4)
    V = np.column_stack(
        [screw.axis_point, center, screw.circular_point, np.conj(screw.circular_point)]
    )
    if np.linalg.cond(V) > 1e12:
        raise DrakeIbvsError(
            "the estimated plane at infinity passes through the knot point, so the motion "
            "estimate is not consistent with a rigid gripper; check the correspondences, use "
            "more gripper points or give extra_poses"
        )
    phase = np.exp(1j * fraction * screw.theta)
    Hk = V @ np.diag([1.0, 1.0, phase, np.conj(phase)]) @ np.linalg.inv(V)
    return Hk.real


def screw_power(screw: ScrewAnalysis, fraction: float) -> np.ndarray:
    """H^fraction along the screw itself: every point moves on its arc about the true axis.

    The fall-back for a pure rotation, whose plane at infinity one motion does not fix
    (docs/design.md §6): the eigenvalue-1 eigenvectors are the axis points, so
    H^f = V diag(1, 1, e^{i f theta}, e^{-i f theta}) V^-1 is well defined. `(4, 4)`.
    """
    values, vectors = np.linalg.eig(screw.H)
    powered = np.where(
        np.abs(values.imag) > 1e-12,
        np.exp(1j * fraction * np.angle(values)),
        np.abs(values) ** fraction,
    )
    return (vectors @ np.diag(powered) @ np.linalg.inv(vectors)).real
