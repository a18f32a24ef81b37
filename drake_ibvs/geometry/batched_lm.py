"""Levenberg-Marquardt on many small, independent least-squares problems at once."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: evaluate(x, with_jacobian): `(C, R)` residuals of `(C, N)` parameters, and with the
#: Jacobian also `(C, R, N)`.
BatchedResiduals = Callable[[np.ndarray, bool], np.ndarray | tuple[np.ndarray, np.ndarray]]


def batched_levenberg_marquardt(
    evaluate: BatchedResiduals,
    x: np.ndarray,
    iterations: int,
    tolerance: float = 1e-9,
    max_damping: float = 1e6,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the sum of squares of each of `(C, N)` starts: x and costs `(C,)`.

    A Marquardt-scaled step per start and iteration (the systems are tiny, so one batched
    solve does them all). A start is done once a step improves it by less than `tolerance`
    (relative) or it stalls at a damping above `max_damping`; only the others go on, for
    at most `iterations` steps.
    """
    x = np.array(x, dtype=float)
    residuals, jacobian = evaluate(x, True)
    cost = np.sum(residuals**2, axis=1)
    damping = np.full(len(x), 1e-3)
    active = np.arange(len(x))
    for _ in range(iterations):
        normal = np.swapaxes(jacobian, 1, 2) @ jacobian  # (A, N, N)
        gradient = np.einsum("arn,ar->an", jacobian, residuals)
        diagonal = np.einsum("ann->an", normal)
        scale = damping[active, None] * diagonal
        scale += 1e-12 * diagonal.max(axis=1, keepdims=True)
        system = normal + scale[:, :, None] * np.eye(normal.shape[1])
        with np.errstate(all="ignore"):
            trial = x[active] - np.linalg.solve(system, gradient[..., None])[..., 0]
            trial_cost = np.sum(evaluate(trial, False) ** 2, axis=1)
        previous = cost[active]
        better = np.isfinite(trial_cost) & (trial_cost < previous)
        converged = better & (previous - trial_cost <= tolerance * previous)
        x[active] = np.where(better[:, None], trial, x[active])
        cost[active] = np.where(better, trial_cost, previous)
        damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 4.0)
        going = ~(converged | (damping[active] > max_damping))
        if not going.any():
            break
        active = active[going]
        residuals, jacobian = evaluate(x[active], True)
    return x, cost
