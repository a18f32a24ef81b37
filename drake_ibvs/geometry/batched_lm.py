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
    prune_ratio: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the sum of squares of each of `(C, N)` starts: x and costs `(C,)`.

    A Marquardt-scaled step per start and iteration (the systems are tiny, so one batched
    solve does them all). A start is done once a step improves it by less than `tolerance`
    (relative), its step no longer moves it, or it stalls at a damping above `max_damping`;
    only the others go on, for at most `iterations` steps. With `prune_ratio`, a start is
    also dropped once its cost exceeds that multiple of the best cost so far (when only the
    best fits matter).
    """
    x = np.array(x, dtype=float)
    residuals, jacobian = evaluate(x, True)
    cost = np.sum(residuals**2, axis=1)
    damping = np.full(len(x), 1e-3)
    active = np.arange(len(x))
    diagonal_index = np.arange(x.shape[1])
    for _ in range(iterations):
        transposed = np.swapaxes(jacobian, 1, 2)
        system = transposed @ jacobian  # (A, N, N) normal equations, damped in place
        gradient = transposed @ residuals[..., None]  # (A, N, 1)
        diagonal = system[:, diagonal_index, diagonal_index]
        system[:, diagonal_index, diagonal_index] += damping[active, None] * diagonal
        # (a floor keeps a start with a vanishing Jacobian solvable: its step is 0)
        floor = 1e-12 * diagonal.max(axis=1, keepdims=True) + 1e-300
        system[:, diagonal_index, diagonal_index] += floor
        with np.errstate(all="ignore"):
            step = np.linalg.solve(system, gradient)[..., 0]
            trial = x[active] - step
            # The Jacobian comes with the trial: most steps are taken, and one call per
            # step halves the overhead of these small problems.
            trial_residuals, trial_jacobian = evaluate(trial, True)
            trial_cost = np.sum(trial_residuals**2, axis=1)
        previous = cost[active]
        better = np.isfinite(trial_cost) & (trial_cost < previous)
        converged = better & (previous - trial_cost <= tolerance * previous)
        x[active] = np.where(better[:, None], trial, x[active])
        cost[active] = np.where(better, trial_cost, previous)
        residuals = np.where(better[:, None], trial_residuals, residuals)
        jacobian = np.where(better[:, None, None], trial_jacobian, jacobian)
        damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 4.0)
        # A step too small to move x (a start at its floating-point optimum) also ends it.
        frozen = np.all(np.abs(step) <= 1e-14 * (np.abs(x[active]) + 1e-14), axis=1)
        going = ~(converged | frozen | (damping[active] > max_damping))
        if prune_ratio is not None:
            going &= cost[active] <= prune_ratio * cost.min()
        if not going.any():
            break
        active, residuals, jacobian = active[going], residuals[going], jacobian[going]
    return x, cost
