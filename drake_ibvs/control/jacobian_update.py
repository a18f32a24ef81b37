"""On-line estimation of the image Jacobian from pixel and joint increments (pure numpy).

The image Jacobian J (4M x N, N joints, 4M = 2 images x M points x (u, v)) maps joint
velocity to feature velocity, ds ~= J dq. Park & Chung (2003, Sec. II, after eq. 12) estimate
it on line "based on a least-squared error method with a forgetting factor" [8] (Hosoda &
Asada), never from the model; docs/design.md §2 restates the update:

    Broyden (rank 1):  J+ = J + alpha (ds - J dq) dq^T / (dq^T dq)
    RLS, forgetting rho in (0, 1]:
        J+ = J + (ds - J dq) dq^T P / (rho + dq^T P dq)
        P+ = (P - P dq dq^T P / (rho + dq^T P dq)) / rho

Both updates

* skip (return the inputs unchanged) when |dq| < ``min_step``: without joint motion the pixel
  increment is noise and the secant is undefined;
* update only the rows whose features are visible in both samples (finite ``ds``); the other
  rows are left unchanged. For RLS the covariance P is shared by all rows (they have the same
  regressor dq) and is updated whenever at least one row is; a row that was invisible misses
  that information (a per-row P would fix this at 4M times the state; not worth it for the
  short occlusions this library expects).

Innovation gate (:func:`gate_innovations`): the rows of a point whose innovation ds - J dq is
far larger than that of the other points are skipped, so that one bad measurement (a reflection
taken for an LED, a noise burst) does not corrupt J.

Guard on P (RLS). With rho < 1, P grows as rho^-k along joint directions that are not excited
(the servo motion is nearly one-dimensional), which is "covariance wind-up". We clip P's
eigenvalues to [min_covariance, max_covariance] after each update (and symmetrise it). This
bounds the gain of the update in any direction by that of an update with P = max_covariance I
(i.e. at worst a full Broyden step in that direction) and keeps P symmetric positive definite
under round-off; directions that *are* excited are not affected, unlike a trace rescaling,
which would also slow down the well-excited directions. The natural choice is
max_covariance = the initial P's scale: forgetting may bring the estimator back to its initial
uncertainty, never beyond it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpotrf

from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "DEFAULT_FORGETTING",
    "DEFAULT_INITIAL_COVARIANCE",
    "DEFAULT_INNOVATION_FLOOR_PX",
    "DEFAULT_MIN_COVARIANCE",
    "DEFAULT_MIN_JOINT_STEP",
    "broyden_update",
    "broyden_update_unchecked",
    "gate_innovations",
    "rls_update",
    "rls_update_unchecked",
]

#: rho: memory of 1 / (1 - rho) = 20 samples = 2 s at the paper's 100 ms camera period, short
#: against a servo task (~10 s) over which J changes considerably, long against pixel noise.
DEFAULT_FORGETTING = 0.95
#: |dq| (rad) below which no update is made: far below the exploratory (0.1 rad) and typical
#: servo steps (~1e-2 rad per 100 ms), far above round-off and simulated encoder noise.
DEFAULT_MIN_JOINT_STEP = 1e-4
#: Initial RLS covariance scale and default cap (rad^-2). With the exploratory step a = 0.1 rad,
#: the first update of a column reaches the finite difference to rho / (P a^2) ~ 1e-4 relative.
DEFAULT_INITIAL_COVARIANCE = 1e6
#: Lower eigenvalue clip of P (rad^-2): keeps P positive definite under round-off.
DEFAULT_MIN_COVARIANCE = 1e-9


#: Innovations (pixel length per point) up to this always pass the gate: several times the
#: length of the increment noise of two samples at the paper's +-3 px (about 3.5 px typical).
DEFAULT_INNOVATION_FLOOR_PX = 10.0


def gate_innovations(
    J: np.ndarray,
    ds: np.ndarray,
    dq: np.ndarray,
    gate: float,
    floor_px: float = DEFAULT_INNOVATION_FLOOR_PX,
) -> tuple[np.ndarray, int]:
    """ds with the rows of the points that fail the innovation gate set to NaN.

    The innovation of point p is e_p = |(ds - J dq)[2p : 2p + 2]| (pixels). With at least three
    points seen, a point fails when e_p > max(gate * median_p(e_p), floor_px): the median over
    the points of the same update is the robust scale (one outlier among 2M points moves it
    little), and a J that is wrong for every point is not mistaken for outliers.

    Args:
        J: (4M, N) current estimate.
        ds: (4M,) feature increment (pixels), NaN where unseen.
        dq: (N,) joint increment (rad).
        gate: k > 0.
        floor_px: innovations up to this always pass (pixels).

    Returns:
        (ds, number of points that failed); ``ds`` itself when none did.
    """
    innovation = (ds - J @ dq).reshape(-1, 2)  # (2M, 2) pixels
    length = np.hypot(innovation[:, 0], innovation[:, 1])  # (2M,), NaN where unseen
    seen = np.isfinite(length)
    if seen.sum() < 3:
        return ds, 0
    bound = max(gate * float(np.median(length[seen])), floor_px)
    bad = seen & (length > bound)
    if not bad.any():
        return ds, 0
    ds = ds.copy()
    ds.reshape(-1, 2)[bad] = np.nan
    return ds, int(bad.sum())


def _check_shapes(J: np.ndarray, ds: np.ndarray, dq: np.ndarray) -> None:
    if J.ndim != 2:
        raise DrakeIbvsError(f"The Jacobian must be a 2-D (4M, N) array, got shape {J.shape}.")
    if ds.shape != (J.shape[0],):
        raise DrakeIbvsError(
            f"ds must have shape ({J.shape[0]},) to match J {J.shape}, got {ds.shape}."
        )
    if dq.shape != (J.shape[1],):
        raise DrakeIbvsError(
            f"dq must have shape ({J.shape[1]},) to match J {J.shape}, got {dq.shape}."
        )


def _excited(dq: np.ndarray, min_step: float) -> bool:
    squared = float(dq @ dq)  # inf or NaN when an entry is
    return math.isfinite(squared) and squared >= min_step * min_step


def broyden_update(
    J: np.ndarray,
    ds: np.ndarray,
    dq: np.ndarray,
    alpha: float = 1.0,
    min_step: float = DEFAULT_MIN_JOINT_STEP,
) -> np.ndarray:
    """Rank-1 Broyden update of the image Jacobian (Park & Chung ref. [15], docs/design.md §2).

    J+ = J + alpha (ds - J dq) dq^T / (dq^T dq), applied to the rows with finite ``ds``.
    With alpha = 1 the updated J satisfies the secant condition J+ dq = ds on those rows and
    changes J only along dq; hence, from J = 0, N mutually orthogonal steps fill in the N
    finite-difference columns exactly (for a linear map).

    Args:
        J: (4M, N) current estimate.
        ds: (4M,) feature increment s_k - s_{k-1} (pixels); NaN where a feature is invisible
            in either sample.
        dq: (N,) joint increment q_k - q_{k-1} (rad).
        alpha: step size in (0, 1]; 1 = full secant step.
        min_step: no update when |dq| < min_step (rad).

    Returns:
        (4M, N) updated estimate (a new array; the input is returned unchanged when skipped).
    """
    J = np.asarray(J, dtype=float)
    ds = np.asarray(ds, dtype=float)
    dq = np.asarray(dq, dtype=float)
    _check_shapes(J, ds, dq)
    if not 0.0 < alpha <= 1.0:
        raise DrakeIbvsError(f"Broyden step alpha must be in (0, 1], got {alpha}.")
    if not _excited(dq, min_step):
        return J
    return broyden_update_unchecked(J, ds, dq, alpha)


def broyden_update_unchecked(
    J: np.ndarray, ds: np.ndarray, dq: np.ndarray, alpha: float
) -> np.ndarray:
    """:func:`broyden_update` for a caller that has checked its arguments: float arrays of
    matching shapes, alpha in (0, 1] and |dq| > 0 (a sampled estimator, once per period)."""
    rows = np.isfinite(ds)
    if rows.all():
        return J + (alpha / (dq @ dq)) * np.outer(ds - J @ dq, dq)
    if not rows.any():
        return J
    residual = ds[rows] - J[rows] @ dq  # (r,)
    J_new = J.copy()
    J_new[rows] += (alpha / (dq @ dq)) * np.outer(residual, dq)
    return J_new


def rls_update(
    J: np.ndarray,
    P: np.ndarray,
    ds: np.ndarray,
    dq: np.ndarray,
    forgetting: float = DEFAULT_FORGETTING,
    min_step: float = DEFAULT_MIN_JOINT_STEP,
    max_covariance: float | None = DEFAULT_INITIAL_COVARIANCE,
    min_covariance: float = DEFAULT_MIN_COVARIANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Recursive least squares with exponential forgetting (Hosoda & Asada [8], Piepmeier [15]).

    Minimises sum_j rho^(k-j) |ds_j - J dq_j|^2 recursively (docs/design.md §2)::

        g  = P dq / (rho + dq^T P dq)                  (N,)
        J+ = J + (ds - J dq) g^T                       rows with finite ds only
        P+ = (P - P dq dq^T P / (rho + dq^T P dq)) / rho

    then P+ is symmetrised and its eigenvalues clipped to [min_covariance, max_covariance]
    (module docstring). From J = 0, P = p I with p a^2 >> rho, N orthogonal steps of length a
    give the finite-difference columns to a relative error rho / (p a^2).

    Args:
        J: (4M, N) current estimate.
        P: (N, N) symmetric positive-definite covariance (rad^-2).
        ds: (4M,) feature increment (pixels), NaN where a feature is invisible in either sample.
        dq: (N,) joint increment (rad).
        forgetting: rho in (0, 1]; 1 = no forgetting.
        min_step: no update when |dq| < min_step (rad).
        max_covariance: upper eigenvalue bound for P+ (None: no upper bound).
        min_covariance: lower eigenvalue bound for P+ (> 0).

    Returns:
        (J+, P+): (4M, N) and (N, N); the inputs unchanged when the update is skipped.
    """
    J = np.asarray(J, dtype=float)
    P = np.asarray(P, dtype=float)
    ds = np.asarray(ds, dtype=float)
    dq = np.asarray(dq, dtype=float)
    _check_shapes(J, ds, dq)
    n = J.shape[1]
    if P.shape != (n, n):
        raise DrakeIbvsError(f"P must have shape ({n}, {n}) to match J {J.shape}, got {P.shape}.")
    if not 0.0 < forgetting <= 1.0:
        raise DrakeIbvsError(f"The forgetting factor must be in (0, 1], got {forgetting}.")
    if not min_covariance > 0.0:
        raise DrakeIbvsError(f"min_covariance must be > 0, got {min_covariance}.")
    if max_covariance is not None and not max_covariance >= min_covariance:
        raise DrakeIbvsError(
            f"max_covariance ({max_covariance}) must be >= min_covariance ({min_covariance})."
        )
    if not _excited(dq, min_step):
        return J, P
    return rls_update_unchecked(J, P, ds, dq, forgetting, max_covariance, min_covariance)


def rls_update_unchecked(
    J: np.ndarray,
    P: np.ndarray,
    ds: np.ndarray,
    dq: np.ndarray,
    forgetting: float,
    max_covariance: float | None,
    min_covariance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rls_update` for a caller that has checked its arguments: float arrays of matching
    shapes, valid bounds and |dq| > 0 (a sampled estimator, once per period)."""
    rows = np.isfinite(ds)
    if not rows.any():
        return J, P
    P_dq = P @ dq  # (N,); dq^T P = (P dq)^T since P is symmetric
    denom = forgetting + dq @ P_dq
    if rows.all():
        J_new = J + np.outer(ds - J @ dq, P_dq / denom)
    else:
        J_new = J.copy()
        J_new[rows] += np.outer(ds[rows] - J[rows] @ dq, P_dq / denom)

    P_new = (P - np.outer(P_dq, P_dq) / denom) / forgetting
    P_new = 0.5 * (P_new + P_new.T)
    return J_new, _clip_eigenvalues(P_new, min_covariance, max_covariance)


def _clip_eigenvalues(P: np.ndarray, low: float, high: float | None) -> np.ndarray:
    """P (symmetric) with its eigenvalues clipped to [low, high] (high None: no upper bound).

    Two Cholesky factorisations prove the common case, every eigenvalue strictly inside, in a
    fraction of the eigendecomposition's time; P is then returned as it is, as the clip would.
    """
    n = P.shape[0]
    shift = np.eye(n)
    inside = dpotrf(P - low * shift, lower=True, clean=False, overwrite_a=True)[1] == 0
    if inside and high is not None:
        inside = dpotrf(high * shift - P, lower=True, clean=False, overwrite_a=True)[1] == 0
    if inside:
        return P
    eigvals, eigvecs = np.linalg.eigh(P)
    clipped = np.clip(eigvals, low, np.inf if high is None else high)
    if np.any(clipped != eigvals):
        P = (eigvecs * clipped) @ eigvecs.T
        P = 0.5 * (P + P.T)
    return P
