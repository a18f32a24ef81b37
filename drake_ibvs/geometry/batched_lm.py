"""Levenberg-Marquardt on many small, independent least-squares problems at once."""

from __future__ import annotations

import functools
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
        dense[:, self.rows[:, :, None], _point_columns(num_shared, num_points, block)] = self.points
        return dense

    def take(self, index: np.ndarray) -> PointBlockJacobian:
        return replace(self, shared=self.shared[index], points=self.points[index])


@functools.cache
def _point_columns(num_shared: int, num_points: int, block: int) -> np.ndarray:
    """`(M, 1, B)` the columns of each point's parameters in the dense Jacobian."""
    columns = num_shared + block * np.arange(num_points)[:, None] + np.arange(block)
    columns.flags.writeable = False
    return columns[:, None, :]


#: A Jacobian as the evaluation gives it: `(C, R, N)` dense, or by blocks.
Jacobian = np.ndarray | PointBlockJacobian
#: evaluate(x, with_jacobian): `(C, R)` residuals of `(C, N)` parameters, and with the
#: Jacobian also its :data:`Jacobian`.
BatchedResiduals = Callable[[np.ndarray, bool], np.ndarray | tuple[np.ndarray, Jacobian]]


@dataclass(frozen=True)
class Staged:
    """Residuals first, their Jacobian only on request.

    `evaluate(x)` gives the `(C, R)` residuals of `(C, N)` parameters and a function that
    returns their :data:`Jacobian` from the values computed on the way, so a step that no
    start takes costs only the residuals (a damped step is often refused).
    """

    evaluate: Callable[[np.ndarray], tuple[np.ndarray, Callable[[], Jacobian]]]


#: done(iteration, x, cost): `(C,)` True for the starts that may end after `iteration` steps
#: (1, 2, ...), given the parameters `(C, N)` and costs `(C,)` of every start so far.
StoppingRule = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


def _choose(better: np.ndarray, new: Jacobian, old: Jacobian) -> Jacobian:
    """`new` for the starts where `better` `(C,)`, else `old` (Jacobians, residuals or
    parameters)."""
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


@dataclass(frozen=True)
class _DenseNormalEquations:
    """J^T J `(A, N, N)` and J^T r `(A, N, 1)` of `(A, R, N)` Jacobians, undamped."""

    system: np.ndarray
    gradient: np.ndarray
    diagonal: np.ndarray  # (A, N)
    floor: np.ndarray  # (A, 1)

    @classmethod
    def of(cls, jacobian: np.ndarray, residuals: np.ndarray) -> _DenseNormalEquations:
        transposed = np.swapaxes(jacobian, 1, 2)
        system = transposed @ jacobian
        gradient = transposed @ residuals[..., None]
        index = np.arange(system.shape[1])
        diagonal = system[:, index, index]
        # (a floor keeps a start with a vanishing Jacobian solvable: its step is 0)
        floor = 1e-12 * diagonal.max(axis=1, keepdims=True) + 1e-300
        return cls(system, gradient, diagonal, floor)

    def step(self, damping: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The damped Gauss-Newton steps `(A, N)` (one batched solve) and the falls of the
        cost they are predicted to give `(A,)` (:func:`_predicted_fall`)."""
        system = self.system.copy()
        index = np.arange(system.shape[1])
        added = damping[:, None] * self.diagonal + self.floor
        system[:, index, index] += added
        step = np.linalg.solve(system, self.gradient)[..., 0]
        return step, _predicted_fall(step, self.gradient[..., 0], added)


@dataclass(frozen=True)
class _BlockNormalEquations:
    """The normal equations [[U, W], [W^T, V]] of a :class:`PointBlockJacobian`, undamped.

    V is block-diagonal (one B x B block per point), so a step solves the Schur complement
    U - W V^-1 W^T for the shared parameters and each point's block for its own: linear in
    the number of points, where the dense solve is cubic. The same damping and floor as the
    dense step, so the same step.
    """

    U: np.ndarray  # (A, G, G)
    shared_gradient: np.ndarray  # (A, G, 1)
    W: np.ndarray  # (A, M, G, B)
    V: np.ndarray  # (A, M, B, B)
    point_gradient: np.ndarray  # (A, M, B, 1)
    shared_diagonal: np.ndarray  # (A, G)
    point_diagonal: np.ndarray  # (A, M, B)
    floor: np.ndarray  # (A,)

    @classmethod
    def of(cls, jacobian: PointBlockJacobian, residuals: np.ndarray) -> _BlockNormalEquations:
        shared, points = jacobian.shared, jacobian.points  # (A, R, G), (A, M, Q, B)
        block = points.shape[3]
        point_residuals = residuals[:, jacobian.rows, None]  # (A, M, Q, 1)
        shared_transposed = np.swapaxes(shared, 1, 2)
        U = shared_transposed @ shared
        shared_gradient = shared_transposed @ residuals[..., None]
        W = np.swapaxes(shared[:, jacobian.rows], -1, -2) @ points
        points_transposed = np.swapaxes(points, -1, -2)
        V = points_transposed @ points
        point_gradient = points_transposed @ point_residuals
        shared_index, block_index = np.arange(U.shape[1]), np.arange(block)
        shared_diagonal = U[:, shared_index, shared_index]
        point_diagonal = V[..., block_index, block_index]
        largest = np.maximum(shared_diagonal.max(axis=1), point_diagonal.max(axis=(1, 2)))
        floor = 1e-12 * largest + 1e-300
        return cls(U, shared_gradient, W, V, point_gradient, shared_diagonal, point_diagonal, floor)

    def step(self, damping: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The damped Gauss-Newton steps `(A, G + M B)`, the points eliminated, and their
        predicted falls of the cost `(A,)`."""
        W, point_gradient = self.W, self.point_gradient
        count, num_points, _, block = W.shape
        U, V = self.U.copy(), self.V.copy()
        shared_index, block_index = np.arange(U.shape[1]), np.arange(block)
        shared_added = damping[:, None] * self.shared_diagonal + self.floor[:, None]
        point_added = damping[:, None, None] * self.point_diagonal + self.floor[:, None, None]
        U[:, shared_index, shared_index] += shared_added
        V[..., block_index, block_index] += point_added
        V_inverse = np.linalg.inv(V)
        # the sums over points as one product each: (A, G, M B) matrices
        W_flat = W.transpose(0, 2, 1, 3).reshape(count, -1, num_points * block)
        W_V_inverse = (W @ V_inverse).transpose(0, 2, 1, 3).reshape(W_flat.shape)
        schur = U - W_V_inverse @ np.swapaxes(W_flat, 1, 2)
        reduced_gradient = self.shared_gradient - W_V_inverse @ point_gradient.reshape(count, -1, 1)
        shared_step = np.linalg.solve(schur, reduced_gradient)  # (A, G, 1)
        point_step = V_inverse @ (
            point_gradient - np.swapaxes(W, -1, -2) @ shared_step[:, None]
        )  # (A, M, B, 1)
        step = np.concatenate([shared_step[..., 0], point_step.reshape(count, -1)], axis=1)
        gradient = np.concatenate(
            [self.shared_gradient[..., 0], point_gradient.reshape(count, -1)], axis=1
        )
        added = np.concatenate([shared_added, point_added.reshape(count, -1)], axis=1)
        return step, _predicted_fall(step, gradient, added)


def _predicted_fall(step: np.ndarray, gradient: np.ndarray, added: np.ndarray) -> np.ndarray:
    """`(A,)` the fall of the cost that the linearisation predicts for the `(A, N)` steps of
    the damped system (J^T J + D) step = J^T r, D = diag(`added`): |r|^2 - |r - J step|^2,
    which is step^T J^T r + step^T D step."""
    return np.sum(step * gradient, axis=1) + np.sum(added * step**2, axis=1)


#: The damping of the first step, relative to the diagonal of the normal equations.
INITIAL_DAMPING = 1e-3
#: A :class:`PointBlockJacobian` is solved by blocks from this many starts times the cube of
#: the parameter count on (below, the dense solve's fewer calls are faster: one start of
#: 20 points, or 91 starts of 5, take about as long either way).
BLOCK_SOLVE_MIN_WORK = 1e6

_NormalEquations = _DenseNormalEquations | _BlockNormalEquations


def _by_blocks(jacobian: Jacobian) -> bool:
    """Whether the steps of `jacobian` are solved by blocks (where that is faster)."""
    if not isinstance(jacobian, PointBlockJacobian):
        return False
    count, _, num_shared = jacobian.shared.shape
    num_parameters = num_shared + jacobian.points.shape[1] * jacobian.points.shape[3]
    return count * num_parameters**3 >= BLOCK_SOLVE_MIN_WORK


def _normal_equations(jacobian: Jacobian, residuals: np.ndarray) -> _NormalEquations:
    """The undamped normal equations of each start, by blocks where that is faster."""
    if _by_blocks(jacobian):
        return _BlockNormalEquations.of(jacobian, residuals)
    if isinstance(jacobian, PointBlockJacobian):
        jacobian = jacobian.dense()
    return _DenseNormalEquations.of(jacobian, residuals)


def _staged(evaluate: BatchedResiduals | Staged) -> Staged:
    """`evaluate` as a :class:`Staged` evaluation (a plain one's Jacobian comes at once)."""
    if isinstance(evaluate, Staged):
        return evaluate

    def staged(x: np.ndarray) -> tuple[np.ndarray, Callable[[], Jacobian]]:
        residuals, jacobian = evaluate(x, True)
        return residuals, lambda: jacobian

    return Staged(staged)


def batched_levenberg_marquardt(
    evaluate: BatchedResiduals | Staged,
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
    matters). `evaluate` is :data:`BatchedResiduals` or, where the Jacobian can wait,
    :class:`Staged`.
    """
    staged = _staged(evaluate).evaluate
    x = np.array(x, dtype=float)
    residuals, jacobian_of = staged(x)
    jacobian = jacobian_of()
    cost = np.sum(residuals**2, axis=1)
    # the starts still going: their rows of x, and their parameters, costs and damping
    index, current, current_cost = np.arange(len(x)), x.copy(), cost.copy()
    damping, growth = np.full(len(x), INITIAL_DAMPING), np.full(len(x), 2.0)
    normal = None  # kept while no start takes its step: then only the damping changes
    with np.errstate(all="ignore"):  # (a trial may overflow: its cost is then inf)
        for iteration in range(1, iterations + 1):
            if normal is None:
                normal = _normal_equations(jacobian, residuals)
            step, predicted = normal.step(damping)
            trial = current - step
            trial_residuals, trial_jacobian_of = staged(trial)
            trial_cost = (trial_residuals**2).sum(axis=1)
            fall = current_cost - trial_cost
            gain = fall / predicted
            better = np.isfinite(trial_cost) & (fall > 0)
            converged = better & (fall <= tolerance * current_cost)
            if better.any():
                trial_jacobian = trial_jacobian_of()
                if better.all():  # (most steps: no copies)
                    jacobian, residuals = trial_jacobian, trial_residuals
                    current, current_cost = trial, trial_cost
                else:
                    jacobian = _choose(better, trial_jacobian, jacobian)
                    residuals = _choose(better, trial_residuals, residuals)
                    current = _choose(better, trial, current)
                    current_cost = np.where(better, trial_cost, current_cost)
                x[index], cost[index] = current, current_cost
                normal = None
            # Nielsen's update (Madsen, Nielsen & Tingleff, "Methods for non-linear least
            # squares problems", 2004, sec. 3.2): a step the linearisation predicted well
            # (gain near 1) lowers the damping threefold, a poorer one less; each refusal
            # in a row raises it twice as much as the last.
            shrink = np.maximum(1.0 / 3.0, 1.0 - (2.0 * gain.clip(0.0, 1.0) - 1.0) ** 3)
            damping = np.where(better, damping * shrink, damping * growth)
            growth = np.where(better, 2.0, 2.0 * growth)
            # A step too small to move x (a start at its floating-point optimum) also ends it.
            frozen = (np.abs(step) <= 1e-14 * (np.abs(current) + 1e-14)).all(axis=1)
            going = ~(converged | frozen | (damping > max_damping))
            if prune_ratio is not None:
                going &= current_cost <= prune_ratio * cost.min()
            if done is not None:
                going &= ~done(iteration, x, cost)[index]
            if not going.any():
                break
            if not going.all():
                index, current, current_cost = index[going], current[going], current_cost[going]
                damping, growth, residuals = damping[going], growth[going], residuals[going]
                jacobian = _take(jacobian, going)
                normal = None  # (not taken by rows: a product's last bit depends on the batch)
    return x, cost
