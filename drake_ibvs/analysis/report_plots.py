"""The figures of ``drake-ibvs reproduce`` (matplotlib, Agg backend; imports no system or
diagram): the paper's Figs. 7-9 and the Monte-Carlo plots.

* :func:`plot_paper_figure`: both image planes of one case, (a) plain IBVS, (b) the planned
  trajectories, (c) the executed motion over the plan (the paper's Figs. 7 and 8);
* :func:`plot_point_errors`: u and v error of each point in one image over time (Fig. 9);
* :func:`plot_success_by_bin`: per controller, the share of tasks that converged in view, per
  bin of a task quantity (rotation, translation).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_ibvs.analysis.plots import draw_image_tracks  # noqa: E402

__all__ = ["plot_paper_figure", "plot_point_errors", "plot_success_by_bin"]

_PANELS = ("(a) plain IBVS, exact J", "(b) planned trajectories", "(c) executed over the plan")


def _limits(arrays: Sequence[np.ndarray], width: int, height: int) -> tuple[float, ...]:
    """Axes limits holding the image (with a margin) and every finite point of ``arrays``."""
    pad = 0.08 * max(width, height)
    low, high = np.array([-pad, -pad]), np.array([width + pad, height + pad])
    for array in arrays:
        points = np.asarray(array, dtype=float).reshape(-1, 2)
        points = points[np.all(np.isfinite(points), axis=1)]
        if len(points):
            low = np.minimum(low, points.min(axis=0) - 0.5 * pad)
            high = np.maximum(high, points.max(axis=0) + 0.5 * pad)
    return (low[0], high[0], low[1], high[1])


def plot_paper_figure(
    path: str | Path,
    plain: np.ndarray,
    planned_path: np.ndarray,
    executed: np.ndarray,
    goal: np.ndarray,
    sizes: Sequence[tuple[int, int]],
    colors: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """Both image planes (rows) of one case, in three panels (columns) as the paper's Figs. 7
    and 8; the 300 x 300 frame is drawn, and tracks outside it are shown.

    Args:
        path: output PNG.
        plain: (K, 2, M, 2) plain IBVS's measured points (left, right).
        planned_path: (P, 2, M, 2) the planned image trajectories.
        executed: (K', 2, M, 2) the planned run's measured points.
        goal: (2, M, 2) the goal image.
        sizes: per camera (width, height) px.
        colors: (M, 3) RGB per point.
        title: the figure's title.
    """
    path = Path(path)
    fig, axes = plt.subplots(2, 3, figsize=(12.0, 8.2), squeeze=False)
    for c, name in enumerate(("left", "right")):
        width, height = sizes[c]
        limits = _limits([plain[:, c], planned_path[:, c], executed[:, c]], width, height)
        panels = (
            dict(executed=plain[:, c]),
            dict(executed=None, planned=planned_path[:, c], start=planned_path[0, c]),
            dict(executed=executed[:, c], planned=planned_path[:, c]),
        )
        for p, panel in enumerate(panels):
            ax = axes[c, p]
            draw_image_tracks(ax, goal=goal[c], width=width, height=height, colors=colors,
                              limits=limits, **panel)  # fmt: skip
            ax.set_title(f"{_PANELS[p]}, {name} image", fontsize=10)
            ax.legend(loc="lower right", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_point_errors(
    path: str | Path,
    times: np.ndarray,
    errors: np.ndarray,
    colors: np.ndarray | None = None,
    servo_start_s: float | None = None,
    title: str = "",
) -> Path:
    """u and v error of each point over time, one panel each (the paper's Fig. 9).

    Args:
        path: output PNG.
        times: (K,) s.
        errors: (K, M, 2) measured minus goal (px; NaN where not seen).
        colors: (M, 3) RGB per point.
        servo_start_s: when the servo started (a vertical line).
        title: the figure's title.
    """
    path = Path(path)
    errors = np.asarray(errors, dtype=float)
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    for axis, (ax, name) in enumerate(zip(axes, ("(a) u", "(b) v"), strict=True)):
        for i in range(errors.shape[1]):
            color = None if colors is None else colors[i]
            ax.plot(times, errors[:, i, axis], color=color, linewidth=1.2, label=f"point {i + 1}")
        ax.axhline(0.0, color="k", linewidth=0.8)
        if servo_start_s is not None:
            ax.axvline(servo_start_s, color="0.5", linestyle=":", linewidth=1.0)
        ax.set_ylabel(f"{name} - goal (px)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=5, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title or "image error per point")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_success_by_bin(
    path: str | Path,
    values: np.ndarray,
    success: dict[str, np.ndarray],
    edges: np.ndarray,
    label: str,
    title: str = "",
) -> Path:
    """Per controller, the share of tasks that succeeded in each bin of a task quantity, with
    the number of tasks per bin.

    Args:
        path: output PNG.
        values: (T,) the quantity of each task (e.g. its rotation, deg).
        success: controller -> (T,) bool, whether its run on each task succeeded.
        edges: (B + 1,) bin edges.
        label: the quantity and its unit, for the axis.
        title: axes title.
    """
    path = Path(path)
    values = np.asarray(values, dtype=float)
    bins = np.clip(np.digitize(values, edges) - 1, 0, len(edges) - 2)
    counts = np.bincount(bins, minlength=len(edges) - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, ok in success.items():
        ok = np.asarray(ok, dtype=float)
        wins = np.bincount(bins, weights=ok, minlength=len(edges) - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = 100.0 * wins / counts
        ax.plot(centres, rate, "o-", label=name)
    for x, n in zip(centres, counts, strict=True):
        ax.annotate(f"{n}", (x, 0), textcoords="offset points", xytext=(0, 4), ha="center",
                    fontsize=7, color="0.4")  # fmt: skip
    ax.set_xticks(edges)
    ax.set_ylim(-2, 105)
    ax.set_xlabel(label)
    ax.set_ylabel("converged in view (% of tasks)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "success rate (numbers: tasks per bin)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
