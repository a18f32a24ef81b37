"""The paper's nonlinear estimators of the projective motion H (eqs. 13-17).

Both refine the normalised DLT (eq. 1, :func:`~drake_ibvs.geometry.motion.estimate_motion_linear`)
with Levenberg-Marquardt (MINPACK's ``lmder`` through ``scipy.optimize.leastsq``) over H's 16
entries, with analytic Jacobians for every residual:

- :func:`estimate_reprojection`: eq. 13, the symmetric transfer error in pixels,
  C1(H) = sum_i d(x*_i, P H X_i)^2 + d(x'*_i, P' H X_i)^2 + d(x_i, P H^-1 X*_i)^2
  + d(x'_i, P' H^-1 X*_i)^2.
- :func:`estimate_full`: eq. 17, C1 + w1 C2 + w2 C3 with the Euclidean-structure costs
  C2(H, c) = ||p(Hn)||_F^2, p(z) = (z - 1)^2 (z^2 - 2 c z + 1) (eqs. 14-15, Cayley-Hamilton;
  c = cos theta is a 17th unknown) and C3(H) = det(Hn - I)^2 (eq. 16), Hn = H / det(H)^(1/4).

The 16 entries of H carry one free scale, which C1 does not see; a gauge residual
``GAUGE_WEIGHT * log|det H|`` fixes it at det H = 1 (docs/design.md §6). The start is scaled to
det H = 1 with tr H > 0; det H <= 0 is not a displacement, and as LM cannot change the sign
it raises DrakeIbvsError. A trial step that crosses det H = 0 (where H^-1 and C1 blow up) is
answered with huge residuals, so LM rejects it: det H > 0 all along, and Hn = H / det(H)^(1/4).

Frame. C1 is invariant under a change of projective frame, but ||p(Hn)||_F and det(Hn - I)
are not: their size, and so the meaning of w1 and w2, depends on the frame. Both are
therefore evaluated, and the whole fit run, in a normalised frame X~ = T X: T the similarity
moving the centroid of the initial and goal points (dehomogenised) to the origin with mean
distance sqrt(3), as in the DLT; H~ = T H T^-1, P~ = P T^-1. The conditions p(H) = 0 and
det(H - I) = 0 are conjugation invariant, so this only fixes the scale of the costs.

With M = 5 gripper points the DLT maps the triangulated points exactly, and since they are
optimally triangulated every term of C1 is then already at its minimum: `reprojection`
returns the linear H unchanged (it differs from `linear` only for M > 5). `full` moves H off
that minimum towards the displacement conjugates. Extra poses join the correspondences for
F, and their DLT motions give the plane at infinity only where the goal motion does not fix
it (a pure rotation; :func:`~drake_ibvs.geometry.estimate.plane_from_extra_poses`).

The weights w1, w2 and the evaluation budget are the best measured by
``benchmarks/paper_weights.py``; the measurements, and the speed levers kept and dropped, are
in benchmarks/README.md ("paper_weights.py").

The planner registers the estimators as ``"reprojection"`` and ``"full"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import leastsq

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.estimate import MotionEstimate, plane_from_extra_poses
from drake_ibvs.geometry.motion import estimate_motion_linear, normalising_similarity
from drake_ibvs.geometry.reconstruction import Reconstruction

#: Weight of the gauge residual log|det H| (pixel-like units, like C1's residuals).
GAUGE_WEIGHT = 10.0
#: Default weight w1 of C2 (eq. 17), measured best (module docstring).
DEFAULT_W1 = 1.0
#: Default weight w2 of C3 (eq. 17), measured best (module docstring).
DEFAULT_W2 = 1e3
#: LM budget: evaluations of the residuals (MINPACK's maxfev), chosen for latency (module
#: docstring); the median task converges within it.
MAX_EVALUATIONS = 30
#: LM's relative tolerances ftol and xtol.
TOLERANCE = 1e-8

_EYE4 = np.eye(4)
#: Residual value of a trial step that crosses det H = 0 (rejected by LM, see
#: :class:`_LeastSquaresFunctions`).
_BARRIER_RESIDUAL = 1e30


def adjugate4(A: np.ndarray) -> tuple[np.ndarray, float]:
    """Adjugate `(4, 4)` and determinant of a `(4, 4)` matrix, exact also when A is singular.

    adj(A) A = A adj(A) = det(A) I and d det A = tr(adj(A) dA). Closed form: Laplace
    expansion over the 2x2 minors s_k of rows 0-1 and c_k of rows 2-3, in scalar Python
    (~3 us; numpy's per-call overhead makes ``det`` + ``inv`` ~2x slower on 4x4, and ``inv``
    fails where the adjugate of a singular A - I is still needed, eq. 16).
    """
    A = np.asarray(A, dtype=np.float64)
    if A.shape != (4, 4):
        raise DrakeIbvsError(f"adjugate4 needs a (4, 4) matrix, got shape {A.shape}")
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = (
        A.tolist()
    )
    s0 = a00 * a11 - a10 * a01
    s1 = a00 * a12 - a10 * a02
    s2 = a00 * a13 - a10 * a03
    s3 = a01 * a12 - a11 * a02
    s4 = a01 * a13 - a11 * a03
    s5 = a02 * a13 - a12 * a03
    c0 = a20 * a31 - a30 * a21
    c1 = a20 * a32 - a30 * a22
    c2 = a20 * a33 - a30 * a23
    c3 = a21 * a32 - a31 * a22
    c4 = a21 * a33 - a31 * a23
    c5 = a22 * a33 - a32 * a23
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    adj = np.array(
        [
            [
                a11 * c5 - a12 * c4 + a13 * c3,
                -a01 * c5 + a02 * c4 - a03 * c3,
                a31 * s5 - a32 * s4 + a33 * s3,
                -a21 * s5 + a22 * s4 - a23 * s3,
            ],
            [
                -a10 * c5 + a12 * c2 - a13 * c1,
                a00 * c5 - a02 * c2 + a03 * c1,
                -a30 * s5 + a32 * s2 - a33 * s1,
                a20 * s5 - a22 * s2 + a23 * s1,
            ],
            [
                a10 * c4 - a11 * c2 + a13 * c0,
                -a00 * c4 + a01 * c2 - a03 * c0,
                a30 * s4 - a31 * s2 + a33 * s0,
                -a20 * s4 + a21 * s2 - a23 * s0,
            ],
            [
                -a10 * c3 + a11 * c1 - a12 * c0,
                a00 * c3 - a01 * c1 + a02 * c0,
                -a30 * s3 + a31 * s1 - a32 * s0,
                a20 * s3 - a21 * s1 + a22 * s0,
            ],
        ]
    )
    return adj, det


def _det4(A: np.ndarray) -> float:
    """Determinant of a `(4, 4)` matrix (the 2x2-minor expansion of :func:`adjugate4`)."""
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = (
        A.tolist()
    )
    return (
        (a00 * a11 - a10 * a01) * (a22 * a33 - a32 * a23)
        - (a00 * a12 - a10 * a02) * (a21 * a33 - a31 * a23)
        + (a00 * a13 - a10 * a03) * (a21 * a32 - a31 * a22)
        + (a01 * a12 - a11 * a02) * (a20 * a33 - a30 * a23)
        - (a01 * a13 - a11 * a03) * (a20 * a32 - a30 * a22)
        + (a02 * a13 - a12 * a03) * (a20 * a31 - a30 * a21)
    )


@dataclass(frozen=True)
class MotionProblem:
    """One motion's least-squares problem in the normalised frame.

    Attributes:
        points: `(M, 4)` initial points X~_i = T X_i.
        goal_points: `(M, 4)` goal points X~*_i = T X*_i.
        cameras: `(2, 3, 4)` the cameras P T^-1, P' T^-1.
        initial_px: `(2, M, 2)` measured pixels of the initial pose (left, right).
        goal_px: `(2, M, 2)` measured pixels of the goal pose.
        w1: weight of C2 (eq. 17); with w1 = w2 = 0 only C1 (eq. 13) and the gauge.
        w2: weight of C3 (eq. 17).
        with_c: True for eq. 17: the parameters are H~'s 16 entries then c = cos theta.
    """

    points: np.ndarray
    goal_points: np.ndarray
    cameras: np.ndarray
    initial_px: np.ndarray
    goal_px: np.ndarray
    w1: float = 0.0
    w2: float = 0.0
    with_c: bool = False
    #: `(2M, 2, 2)` (point, camera, u/v): goal pixels (forward rows), then initial pixels.
    measured: np.ndarray = field(init=False, repr=False, compare=False)
    #: `(4, 6)` both cameras' rows as columns: points `(N, 4)` @ it = `(N, 6)` projections.
    camera_columns: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = len(self.points)
        shapes = {
            "points": (np.shape(self.points), (m, 4)),
            "goal_points": (np.shape(self.goal_points), (m, 4)),
            "cameras": (np.shape(self.cameras), (2, 3, 4)),
            "initial_px": (np.shape(self.initial_px), (2, m, 2)),
            "goal_px": (np.shape(self.goal_px), (2, m, 2)),
        }
        for name, (shape, expected) in shapes.items():
            if shape != expected:
                raise DrakeIbvsError(
                    f"MotionProblem.{name} must have shape {expected} for M = {m} points, "
                    f"got {shape}"
                )
        for name in ("w1", "w2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise DrakeIbvsError(
                    f"the weight {name} of eq. 17 must be finite and >= 0, got {value!r}; "
                    f"use e.g. the defaults w1 = {DEFAULT_W1:g}, w2 = {DEFAULT_W2:g}"
                )
        measured = np.concatenate(
            [np.swapaxes(self.goal_px, 0, 1), np.swapaxes(self.initial_px, 0, 1)]
        )
        object.__setattr__(self, "measured", np.ascontiguousarray(measured, dtype=np.float64))
        columns = np.ascontiguousarray(np.reshape(self.cameras, (6, 4)).T, dtype=np.float64)
        object.__setattr__(self, "camera_columns", columns)

    @property
    def num_params(self) -> int:
        """17 with the unknown c, else 16."""
        return 17 if self.with_c else 16

    @property
    def num_residuals(self) -> int:
        """8M transfer residuals (eq. 13), 1 gauge, then 16 of C2 and 1 of C3 if with_c."""
        return 8 * len(self.points) + 1 + (17 if self.with_c else 0)


def evaluate(
    params: np.ndarray, problem: MotionProblem, with_jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Residuals `(R,)` and (if `with_jacobian`) their analytic Jacobian `(R, 16 or 17)`.

    `params` `(16,)` or `(17,)` = H~'s 16 entries (row-major), then c if `problem.with_c`.
    Residual rows, in order (R = :attr:`MotionProblem.num_residuals`):

    - eq. 13 forward, `(M, 2, 2)` (point, camera, u/v), pixels: P~ H~ X~_i - x*_i. With
      q = P~ H~ X~, dq / dH_ab = P~[:, a] X~_b, then through the projection.
    - eq. 13 backward, `(M, 2, 2)`, pixels: P~ H~^-1 X~*_i - x_i. With Z = H~^-1 X~*,
      dZ / dH_ab = -H~^-1[:, a] Z_b.
    - gauge: GAUGE_WEIGHT log|det H~|, derivative GAUGE_WEIGHT H~^-T.
    - eq. 15, 16 entries: sqrt(w1) p(Hn) with A = Hn - I, B = Hn^2 - 2c Hn + I, p = A^2 B;
      dp = dHn (A B) + A dHn B + A^2 dHn Hn + (A^2 Hn - 2c A^2) dHn, dp/dc = -2 A^2 Hn,
      and dHn = |det H|^(-1/4) dH - Hn tr(H^-1 dH) / 4.
    - eq. 16, 1 entry: sqrt(w2) det(Hn - I), derivative tr(adj(Hn - I) dHn).

    Raises DrakeIbvsError when H~ is singular or not finite.
    """
    result = _evaluate(params, problem, with_jacobian)
    if result is None:
        raise DrakeIbvsError(
            "the projective motion is singular (det H = 0) or not finite; the nonlinear "
            "refinement needs an invertible start: check the correspondences or use more "
            "gripper points"
        )
    return result


def _evaluate(
    params: np.ndarray, problem: MotionProblem, with_jacobian: bool, barrier: bool = False
) -> tuple[np.ndarray, np.ndarray | None] | None:
    """:func:`evaluate`, or None where det H = 0 or is not finite (with `barrier`: <= 0)."""
    H = params[:16].reshape(4, 4)
    adj_H, det = adjugate4(H)
    if not (math.isfinite(det) and (det > 0.0 if barrier else det != 0.0)):
        return None
    Hinv = adj_H / det
    X, Y = problem.points, problem.goal_points
    M = len(X)
    n_transfer = 8 * M
    g = n_transfer  # row of the gauge residual
    residuals = np.empty(problem.num_residuals)

    # eq. 13: the goal pixels predicted from the initial points (rows 0..M-1 of the stack)
    # and the initial pixels predicted from the goal points (rows M..2M-1).
    points = np.concatenate([X @ H.T, Y @ Hinv.T])  # (2M, 4)
    cams = problem.cameras
    q = (points @ problem.camera_columns).reshape(2 * M, 2, 3)
    inv_w = 1.0 / q[..., 2]
    uv = q[..., :2] * inv_w[..., None]  # (2M, 2, 2)
    residuals[:n_transfer] = (uv - problem.measured).ravel()
    # gauge: the free scale of H.
    residuals[g] = GAUGE_WEIGHT * math.log(abs(det))

    jacobian = None
    if with_jacobian:
        jacobian = np.empty((problem.num_residuals, problem.num_params))
        # d(pixel)/d(point) (2M, 2, 2, 4): (C_k - u_k C_3) / (C_3 X), camera rows C_k.
        d_uv = (cams[None, :, :2, :] - uv[..., None] * cams[None, :, 2:3, :]) * inv_w[
            ..., None, None
        ]
        # forward: d point / dH_ab = e_a X_b; backward: d Z / dH_ab = -H^-1[:, a] Z_b.
        left = np.concatenate([d_uv[:M], -(d_uv[M:] @ Hinv)])  # (2M, 2, 2, 4)
        right = np.concatenate([X, points[M:]])  # (2M, 4)
        jacobian[:n_transfer, :16] = (left[..., :, None] * right[:, None, None, None, :]).reshape(
            n_transfer, 16
        )
        jacobian[g, :16] = GAUGE_WEIGHT * Hinv.T.ravel()
        if problem.with_c:
            jacobian[: g + 1, 16] = 0.0
    if not problem.with_c:
        return residuals, jacobian

    c = float(params[16])
    root = abs(det) ** -0.25
    Hn = root * H
    A = Hn - _EYE4
    A2 = A @ A
    B = Hn @ Hn - 2.0 * c * Hn + _EYE4
    s1 = math.sqrt(problem.w1)
    s2 = math.sqrt(problem.w2)
    adj_A, det_A = adjugate4(A) if with_jacobian else (None, _det4(A))
    residuals[g + 1 : g + 17] = s1 * (A2 @ B).ravel()
    residuals[g + 17] = s2 * det_A
    if jacobian is not None:
        A2H = A2 @ Hn
        # dp/dHn as a (16, 16) map on row-major vec(dHn) (eq. 15 differentiated): the sum
        # over the four terms X_r dHn Y_r, L[(i, j), (k, l)] = sum_r X_r[i, k] Y_r[l, j].
        lefts = np.array([_EYE4, A, A2, A2H - 2.0 * c * A2])
        rights = np.array([A @ B, B, Hn, _EYE4])
        L = np.einsum("rik,rlj->ijkl", lefts, rights).reshape(16, 16)
        # dHn/dH = root I - vec(Hn) vec(H^-T)^T / 4 (the det normalisation).
        hinv_t = Hinv.T.ravel()
        hn = Hn.ravel()
        jacobian[g + 1 : g + 17, :16] = s1 * (root * L - 0.25 * np.outer(L @ hn, hinv_t))
        jacobian[g + 1 : g + 17, 16] = -2.0 * s1 * A2H.ravel()
        assert adj_A is not None
        adj_t = adj_A.T.ravel()  # d det(A) / dA_ij = adj(A)_ji
        jacobian[g + 17, :16] = s2 * (root * adj_t - 0.25 * (adj_t @ hn) * hinv_t)
        jacobian[g + 17, 16] = 0.0
    return residuals, jacobian


def residuals_and_jacobian(
    params: np.ndarray, problem: MotionProblem
) -> tuple[np.ndarray, np.ndarray]:
    """Residuals `(R,)` and analytic Jacobian `(R, 16 or 17)`; see :func:`evaluate`."""
    residuals, jacobian = evaluate(params, problem, with_jacobian=True)
    assert jacobian is not None
    return residuals, jacobian


class _LeastSquaresFunctions:
    """`func` and `Dfun` for ``scipy.optimize.leastsq``, with a barrier at det H = 0.

    A displacement conjugate has det H > 0, and H^-1 (eq. 13's backward transfer) blows up
    at det H = 0, but a finite LM step can jump across it. `fun` answers a trial step with
    det H <= 0 (or any non-finite residual) with huge residuals, so LM rejects it and
    shrinks its trust region; `jac` is only asked at accepted points.
    """

    def __init__(self, problem: MotionProblem) -> None:
        self.problem = problem

    def fun(self, x: np.ndarray) -> np.ndarray:
        result = _evaluate(x, self.problem, with_jacobian=False, barrier=True)
        if result is None or not math.isfinite(float(result[0].sum())):
            return np.full(self.problem.num_residuals, _BARRIER_RESIDUAL)
        return result[0]

    def jac(self, x: np.ndarray) -> np.ndarray:
        return residuals_and_jacobian(x, self.problem)[1]


def _check_weights(w1: float, w2: float) -> tuple[float, float]:
    """`(w1, w2)` as floats; DrakeIbvsError unless both are finite and >= 0."""
    try:
        weights = (float(w1), float(w2))
    except (TypeError, ValueError) as error:
        raise DrakeIbvsError(
            f"the weights w1, w2 of eq. 17 must be numbers, got {w1!r}, {w2!r}"
        ) from error
    if not all(np.isfinite(w) and w >= 0 for w in weights):
        raise DrakeIbvsError(
            f"the weights w1, w2 of eq. 17 must be finite and >= 0, got {w1!r}, {w2!r}; "
            f"use e.g. the defaults w1 = {DEFAULT_W1:g}, w2 = {DEFAULT_W2:g}"
        )
    return weights


def _displacement_start(H: np.ndarray) -> np.ndarray:
    """`(4, 4)` H scaled to det H = 1, tr H >= 0; DrakeIbvsError when det H <= 0."""
    det = np.linalg.det(H)
    if not np.isfinite(det) or det <= 0:
        raise DrakeIbvsError(
            f"the linear estimate of the motion is not a displacement (det H = {det:.3g} <= 0: "
            "it reverses orientation), and the nonlinear refinement of eqs. 13-17 cannot "
            "change its sign; reduce the image noise, use more gripper points, or use method "
            "'bundle'"
        )
    Hn = H / det**0.25
    return -Hn if np.trace(Hn) < 0 else Hn


def refine_motion(
    points: np.ndarray,
    goal_points: np.ndarray,
    cameras: tuple[np.ndarray, np.ndarray],
    initial_px: np.ndarray,
    goal_px: np.ndarray,
    w1: float = 0.0,
    w2: float = 0.0,
    with_c: bool = False,
    max_evaluations: int | None = None,
) -> np.ndarray:
    """H `(4, 4)` (det 1, tr >= 0, working frame) minimising eq. 13, or eq. 17 with `with_c`.

    Args:
        points, goal_points: `(M, 4)` reconstructions of the initial and goal pose.
        cameras: `(P, P')`, each `(3, 4)`, in the same frame.
        initial_px, goal_px: `(2, M, 2)` measured pixels of the two poses.
        w1, w2: weights of C2 and C3 (eq. 17), finite and >= 0; used only with `with_c`.
        with_c: minimise eq. 17 (C1 + w1 C2 + w2 C3, unknowns H and c = cos theta).
        max_evaluations: LM's residual-evaluation budget (None: :data:`MAX_EVALUATIONS`).

    Raises DrakeIbvsError when the weights are bad, the linear start is not a displacement
    (det H <= 0) or the refinement fails numerically.
    """
    w1, w2 = _check_weights(w1, w2)
    budget = MAX_EVALUATIONS if max_evaluations is None else int(max_evaluations)
    if budget < 1:
        raise DrakeIbvsError(f"max_evaluations must be >= 1, got {max_evaluations!r}")
    T = normalising_similarity(np.vstack([points, goal_points]))
    T_inv = np.linalg.inv(T)
    problem = MotionProblem(
        points=points @ T.T,
        goal_points=goal_points @ T.T,
        cameras=np.stack(cameras) @ T_inv,
        initial_px=initial_px,
        goal_px=goal_px,
        w1=w1,
        w2=w2,
        with_c=with_c,
    )
    H0 = _displacement_start(T @ estimate_motion_linear(points, goal_points) @ T_inv)
    x0 = H0.ravel()
    if with_c:
        x0 = np.r_[x0, np.clip((np.trace(H0) - 2.0) / 2.0, -1.0, 1.0)]
    functions = _LeastSquaresFunctions(problem)
    with np.errstate(all="ignore"):
        try:
            x, _, info, message, status = leastsq(
                functions.fun,
                x0,
                Dfun=functions.jac,
                full_output=True,
                ftol=TOLERANCE,
                xtol=TOLERANCE,
                maxfev=budget,
            )
        except DrakeIbvsError:
            raise
        except (np.linalg.LinAlgError, ValueError, TypeError) as error:
            raise DrakeIbvsError(
                f"the nonlinear refinement of the motion failed ({error}); check the "
                "correspondences, use more gripper points or use method 'bundle'"
            ) from error
    if status not in (1, 2, 3, 4, 5):  # 5: the budget ran out, the best point is kept
        raise DrakeIbvsError(
            f"the nonlinear refinement of the motion failed ({message}); check the "
            "correspondences or use method 'bundle'"
        )
    H = T_inv @ x[:16].reshape(4, 4) @ T
    det = np.linalg.det(H)
    if not (np.all(np.isfinite(H)) and np.isfinite(det) and det > 0):
        raise DrakeIbvsError(
            "the nonlinear refinement of the motion diverged (its result is not an "
            "invertible displacement); check the correspondences or use method 'bundle'"
        )
    Hn = H / det**0.25
    return -Hn if np.trace(Hn) < 0 else Hn


def _estimate(
    recon: Reconstruction, w1: float, w2: float, with_c: bool, max_evaluations: int | None
) -> MotionEstimate:
    """Refine the motion to the goal; extra poses as in ``linear`` (module docstring)."""
    poses, images = recon.poses, recon.images
    H = refine_motion(
        poses[0], poses[1], recon.cameras, images[0], images[1], w1, w2, with_c, max_evaluations
    )
    return MotionEstimate(H, poses[0], poses[1], recon.cameras, plane_from_extra_poses(H, poses))


def estimate_reprojection(recon: Reconstruction) -> MotionEstimate:
    """H minimising the symmetric pixel transfer error C1 (eq. 13), from the linear DLT.

    Extra poses: :func:`~drake_ibvs.geometry.estimate.plane_from_extra_poses`.
    """
    return _estimate(recon, 0.0, 0.0, False, None)


def estimate_full(
    recon: Reconstruction,
    w1: float = DEFAULT_W1,
    w2: float = DEFAULT_W2,
    max_evaluations: int | None = None,
) -> MotionEstimate:
    """H minimising eq. 17, C1 + w1 C2 + w2 C3, over H and c = cos theta (eqs. 13-17).

    Started from the linear DLT scaled to det H = 1, tr H > 0 and c = (tr Hn - 2) / 2
    clipped to [-1, 1]. C2 and C3 are measured in the normalised frame (module docstring).
    Extra poses: :func:`~drake_ibvs.geometry.estimate.plane_from_extra_poses`.
    `max_evaluations`: LM's budget (None: the module default).
    """
    return _estimate(recon, w1, w2, True, max_evaluations)


def make_full_estimator(
    w1: float, w2: float, max_evaluations: int | None = None
) -> Callable[[Reconstruction], MotionEstimate]:
    """An estimator (the planner's ``Estimator`` signature) for eq. 17 with weights w1, w2.

    Raises DrakeIbvsError unless w1, w2 are finite and >= 0 (and max_evaluations >= 1).
    """
    w1, w2 = _check_weights(w1, w2)
    if max_evaluations is not None and int(max_evaluations) < 1:
        raise DrakeIbvsError(f"max_evaluations must be >= 1, got {max_evaluations!r}")

    def estimator(recon: Reconstruction) -> MotionEstimate:
        return estimate_full(recon, w1, w2, max_evaluations)

    estimator.__name__ = f"estimate_full_w1_{w1:g}_w2_{w2:g}"
    estimator.__doc__ = f"Eq. 17 with w1 = {w1:g}, w2 = {w2:g} (see :func:`estimate_full`)."
    return estimator
