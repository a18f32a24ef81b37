"""Levenberg-Marquardt on many small, independent least-squares problems at once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class PointBlockJacobian:
    """A Jacobian `(C, R, G + B M)` stored by blocks, as in bundle adjustment: G shared
    parameters, then M points of B parameters each, every point entering only its own rows.

    Attributes:
        shared: `(C, R, G)` the shared parameters' columns, every row.
        points: `(C, M, Q, B)` each point's columns on its own Q rows.
        rows: `(M, Q)` those rows (the same for every start).
    """

    shared: np.ndarray
    points: np.ndarray
    rows: np.ndarray

    def dense(self) -> np.ndarray:
        """The whole `(C, R, G + B M)` Jacobian."""
        count, num_rows, num_shared = self.shared.shape
        num_points, _, block = self.points.shape[1:]
        dense = np.zeros((count, num_rows, num_shared + block * num_points))
        dense[..., :num_shared] = self.shared
        columns = num_shared + block * np.arange(num_points)[:, None] + np.arange(block)
        dense[:, self.rows[:, :, None], columns[:, None, :]] = self.points
        return dense

    def take(self, index: np.ndarray) -> PointBlockJacobian:
        return replace(self, shared=self.shared[index], points=self.points[index])


#: A Jacobian as the evaluation gives it: `(C, R, N)` dense, or by blocks.
Jacobian = np.ndarray | PointBlockJacobian
#: evaluate(x, with_jacobian): `(C, R)` residuals of `(C, N)` parameters, and with the
#: Jacobian also its :data:`Jacobian`.
BatchedResiduals = Callable[[np.ndarray, bool], np.ndarray | tuple[np.ndarray, Jacobian]]
#: done(iteration, x, cost): `(C,)` True for the starts that may end after `iteration` steps
#: (1, 2, ...), given the parameters `(C, N)` and costs `(C,)` of every start so far.
StoppingRule = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


def _choose(better: np.ndarray, new: Jacobian, old: Jacobian) -> Jacobian:
    """`new` for the starts where `better` `(C,)`, else `old` (Jacobians, residuals or
    parameters)."""
    if better.all():  # (most steps: no copy)
        return new
    if isinstance(new, PointBlockJacobian):
        return replace(
            new,
            shared=np.where(better[:, None, None], new.shared, old.shared),
            points=np.where(better[:, None, None, None], new.points, old.points),
        )
    return np.where(better.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)


def _take(jacobian: Jacobian, going: np.ndarray) -> Jacobian:
    """The starts where `going` `(C,)`."""
    return jacobian.take(going) if isinstance(jacobian, PointBlockJacobian) else jacobian[going]


def _dense_step(jacobian: np.ndarray, residuals: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """The damped Gauss-Newton steps `(A, N)` of `(A, R, N)` Jacobians: one batched solve."""
    transposed = np.swapaxes(jacobian, 1, 2)
    system = transposed @ jacobian  # (A, N, N) normal equations, damped in place
    gradient = transposed @ residuals[..., None]  # (A, N, 1)
    index = np.arange(system.shape[1])
    diagonal = system[:, index, index]
    # (a floor keeps a start with a vanishing Jacobian solvable: its step is 0)
    floor = 1e-12 * diagonal.max(axis=1, keepdims=True) + 1e-300
    system[:, index, index] += damping[:, None] * diagonal + floor
    return np.linalg.solve(system, gradient)[..., 0]


def _block_step(
    jacobian: PointBlockJacobian, residuals: np.ndarray, damping: np.ndarray
) -> np.ndarray:
    """:func:`_dense_step` for a :class:`PointBlockJacobian`, the points eliminated.

    The normal equations [[U, W], [W^T, V]] have V block-diagonal (one B x B block per
    point), so the shared step solves the Schur complement U - W V^-1 W^T and each point's
    step follows from its own block: linear in the number of points, where the dense solve
    is cubic. The same damping and floor as the dense step, so the same step.
    """
    shared, points = jacobian.shared, jacobian.points  # (A, R, G), (A, M, Q, B)
    count, num_points, _, block = points.shape
    point_residuals = residuals[:, jacobian.rows, None]  # (A, M, Q, 1)
    shared_transposed = np.swapaxes(shared, 1, 2)
    U = shared_transposed @ shared  # (A, G, G)
    shared_gradient = shared_transposed @ residuals[..., None]  # (A, G, 1)
    W = np.swapaxes(shared[:, jacobian.rows], -1, -2) @ points  # (A, M, G, B)
    points_transposed = np.swapaxes(points, -1, -2)
    V = points_transposed @ points  # (A, M, B, B)
    point_gradient = points_transposed @ point_residuals  # (A, M, B, 1)
    shared_index, block_index = np.arange(U.shape[1]), np.arange(block)
    shared_diagonal = U[:, shared_index, shared_index]  # (A, G)
    point_diagonal = V[..., block_index, block_index]  # (A, M, B)
    largest = np.maximum(shared_diagonal.max(axis=1), point_diagonal.max(axis=(1, 2)))
    floor = 1e-12 * largest + 1e-300  # (A,)
    U[:, shared_index, shared_index] += damping[:, None] * shared_diagonal + floor[:, None]
    V[..., block_index, block_index] += (
        damping[:, None, None] * point_diagonal + floor[:, None, None]
    )
    V_inverse = np.linalg.inv(V)
    # the sums over points as one product each: (A, G, M B) matrices
    W_flat = W.transpose(0, 2, 1, 3).reshape(count, -1, num_points * block)
    W_V_inverse = (W @ V_inverse).transpose(0, 2, 1, 3).reshape(W_flat.shape)
    schur = U - W_V_inverse @ np.swapaxes(W_flat, 1, 2)
    reduced_gradient = shared_gradient - W_V_inverse @ point_gradient.reshape(count, -1, 1)
    shared_step = np.linalg.solve(schur, reduced_gradient)  # (A, G, 1)
    point_step = V_inverse @ (
        point_gradient - np.swapaxes(W, -1, -2) @ shared_step[:, None]
    )  # (A, M, B, 1)
    return np.concatenate([shared_step[..., 0], point_step.reshape(count, -1)], axis=1)


#: A :class:`PointBlockJacobian` is solved by blocks from this many starts times the cube of
#: the parameter count on (below, the dense solve's fewer calls are faster: one start of
#: 20 points, or 91 starts of 5, take about as long either way).
BLOCK_SOLVE_MIN_WORK = 1e6


def _step(jacobian: Jacobian, residuals: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """The damped Gauss-Newton steps `(A, N)`, by blocks where that is faster."""
    if not isinstance(jacobian, PointBlockJacobian):
        return _dense_step(jacobian, residuals, damping)
    count, _, num_shared = jacobian.shared.shape
    num_parameters = num_shared + jacobian.points.shape[1] * jacobian.points.shape[3]
    if count * num_parameters**3 < BLOCK_SOLVE_MIN_WORK:
        return _dense_step(jacobian.dense(), residuals, damping)
    return _block_step(jacobian, residuals, damping)


def batched_levenberg_marquardt(
    evaluate: BatchedResiduals,
    x: np.ndarray,
    iterations: int,
    tolerance: float = 1e-9,
    max_damping: float = 1e6,
    prune_ratio: float | None = None,
    done: StoppingRule | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the sum of squares of each of `(C, N)` starts: x and costs `(C,)`.

    A Marquardt-scaled step per start and iteration (the systems are small, so one batched
    solve does them all; a :class:`PointBlockJacobian` eliminates its points first). A
    start is done once a step improves it by less than `tolerance` (relative), its step no
    longer moves it, or it stalls at a damping above `max_damping`; only the others go on,
    for at most `iterations` steps. With `prune_ratio`, a start is also dropped once its
    cost exceeds that multiple of the best cost so far (when only the best fits matter),
    and with `done`, once that rule says so (when a decision on the cost is all that
    matters).
    """
    x = np.array(x, dtype=float)
    residuals, jacobian = evaluate(x, True)
    cost = np.sum(residuals**2, axis=1)
    # the starts still going: their rows of x, and their parameters, costs and damping
    index, current, current_cost = np.arange(len(x)), x.copy(), cost.copy()
    damping = np.full(len(x), 1e-3)
    for iteration in range(1, iterations + 1):
        with np.errstate(all="ignore"):
            step = _step(jacobian, residuals, damping)
            trial = current - step
            # The Jacobian comes with the trial: most steps are taken, and one call per
            # step halves the overhead of these small problems.
            trial_residuals, trial_jacobian = evaluate(trial, True)
            trial_cost = np.sum(trial_residuals**2, axis=1)
        better = np.isfinite(trial_cost) & (trial_cost < current_cost)
        converged = better & (current_cost - trial_cost <= tolerance * current_cost)
        current = _choose(better, trial, current)
        current_cost = np.where(better, trial_cost, current_cost)
        residuals = _choose(better, trial_residuals, residuals)
        jacobian = _choose(better, trial_jacobian, jacobian)
        damping = np.where(better, damping / 3.0, damping * 4.0)
        x[index], cost[index] = current, current_cost
        # A step too small to move x (a start at its floating-point optimum) also ends it.
        frozen = np.all(np.abs(step) <= 1e-14 * (np.abs(current) + 1e-14), axis=1)
        going = ~(converged | frozen | (damping > max_damping))
        if prune_ratio is not None:
            going &= current_cost <= prune_ratio * cost.min()
        if done is not None:
            going &= ~done(iteration, x, cost)[index]
        if not going.any():
            break
        if not going.all():
            index, current, current_cost = index[going], current[going], current_cost[going]
            damping, residuals, jacobian = damping[going], residuals[going], _take(jacobian, going)
    return x, cost
