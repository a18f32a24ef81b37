"""Plots of a servoing run and of a comparison of controllers (matplotlib, Agg backend;
imports no system or diagram).

One ``plot_*`` function per quantity; each writes one PNG and returns its path:

* :func:`plot_image_tracks`: one camera's image plane, planned vs executed feature tracks (as the
  paper's Fig. 7 and 8);
* :func:`plot_image_error`: the RMS image error |s - s_goal| over time (the paper's Fig. 9);
* :func:`plot_joint_errors`: q - q_goal over time;
* :func:`plot_outcomes`: per controller, how its runs ended (``drake_ibvs.batch``);
* :func:`plot_error_distribution`: per controller, one final error over its runs that converged
  in view.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "draw_image_tracks",
    "plot_error_distribution",
    "plot_image_error",
    "plot_image_tracks",
    "plot_joint_errors",
    "plot_outcomes",
]


def plot_image_tracks(
    path: str | Path,
    executed: np.ndarray,
    goal: np.ndarray,
    width: int,
    height: int,
    planned: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """One camera's image plane: executed (solid) and planned (dashed) tracks of M points.

    Args:
        path: output PNG.
        executed: (K, M, 2) measured (u, v) over time (px; NaN where not seen).
        goal: (M, 2) goal image points (px), drawn as crosses.
        width, height: image size (px), drawn as the frame; v points down.
        planned: (P, M, 2) planned (u, v) along the path, or None (direct reference: a dotted
            straight line from the first executed point to the goal).
        colors: (M, 3) RGB per point (default: matplotlib's cycle).
        title: axes title.
    """
    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    draw_image_tracks(ax, executed, goal, width, height, planned, colors)
    ax.set_title(title or "image plane")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_image_tracks(
    ax,
    executed: np.ndarray | None,
    goal: np.ndarray,
    width: int,
    height: int,
    planned: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    start: np.ndarray | None = None,
    limits: tuple[float, float, float, float] | None = None,
) -> None:
    """Draw one camera's image plane into ``ax`` (:func:`plot_image_tracks`).

    Args:
        executed: (K, M, 2) measured (u, v), or None to draw the plan alone.
        start: (M, 2) the initial points, drawn as dots when ``executed`` is None.
        limits: (u_min, u_max, v_min, v_max) of the axes (default: the image and a margin).
        Others as :func:`plot_image_tracks`.
    """
    goal = np.asarray(goal, dtype=float)
    m = goal.shape[0]
    if colors is None:
        cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        colors = [cycle[i % len(cycle)] for i in range(m)]
    ax.add_patch(
        plt.Rectangle((-0.5, -0.5), width, height, fill=False, edgecolor="k", linewidth=1.2)
    )
    executed = None if executed is None else np.asarray(executed, dtype=float)
    for i in range(m):
        c = colors[i]
        if planned is not None:
            p = np.asarray(planned, dtype=float)[:, i]
            ax.plot(
                p[:, 0], p[:, 1], "--", color=c, linewidth=1.0, label="planned" if i == 0 else None
            )
        elif executed is not None:
            first = executed[np.flatnonzero(np.all(np.isfinite(executed[:, i]), axis=1))[:1], i]
            if len(first):
                ax.plot(
                    [first[0, 0], goal[i, 0]],
                    [first[0, 1], goal[i, 1]],
                    ":",
                    color=c,
                    linewidth=1.0,
                    label="straight to goal" if i == 0 else None,
                )
        if executed is not None:
            e = executed[:, i]
            ax.plot(
                e[:, 0],
                e[:, 1],
                "-",
                color=c,
                linewidth=1.4,
                alpha=0.9,
                label="executed" if i == 0 else None,
            )
            finite = np.flatnonzero(np.all(np.isfinite(e), axis=1))
            if finite.size:
                ax.plot(*e[finite[0]], "o", color=c, markersize=5)
        elif start is not None:
            ax.plot(*np.asarray(start, dtype=float)[i], "o", color=c, markersize=5)
        ax.plot(*goal[i], "x", color=c, markersize=8, markeredgewidth=2)
    if limits is None:
        pad = 0.08 * max(width, height)
        limits = (-pad, width + pad, -pad, height + pad)
    ax.set_xlim(limits[0], limits[1])
    ax.set_ylim(limits[3], limits[2])  # v down
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")


def plot_image_error(
    path: str | Path,
    times: np.ndarray,
    error_px: np.ndarray,
    tolerance_px: float | None = None,
    servo_start_s: float | None = None,
    title: str = "",
) -> Path:
    """RMS image error over time (the paper's Fig. 9).

    Args:
        path: output PNG.
        times: (K,) s.
        error_px: (K,) RMS of s - s_goal (px; NaN where nothing was seen).
        tolerance_px: convergence tolerance, drawn as a horizontal line.
        servo_start_s: when the servo started (end of the exploration), a vertical line.
        title: axes title.
    """
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(times, error_px, "-", color="C0", linewidth=1.4, label="RMS |s - s_goal|")
    if tolerance_px is not None:
        ax.axhline(tolerance_px, color="C2", linestyle="--", linewidth=1.0, label="tolerance")
    if servo_start_s is not None:
        ax.axvline(servo_start_s, color="0.5", linestyle=":", linewidth=1.0, label="servo start")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("image error (px)")
    finite = np.asarray(error_px, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size and finite.max() > 50 * max(finite.min(), 1e-3):
        ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or "image error")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_joint_errors(
    path: str | Path, times: np.ndarray, q: np.ndarray, q_goal: np.ndarray, title: str = ""
) -> Path:
    """q_i - q_goal_i over time, one line per joint.

    Args:
        path: output PNG.
        times: (K,) s.
        q: (K, N) joint positions (rad).
        q_goal: (N,) goal joint positions (rad).
        title: axes title.
    """
    path = Path(path)
    err = np.asarray(q, dtype=float) - np.asarray(q_goal, dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for j in range(err.shape[1]):
        ax.plot(times, err[:, j], linewidth=1.2, label=f"q{j + 1}")
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("q - q_goal (rad)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or "joint errors")
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: How a run of a comparison ended: the tally key, the label and the colour of its bar.
_OUTCOMES = (
    ("converged_in_view", "converged in view", "C2"),
    ("fov_exit", "left the image", "C3"),
    ("not_settled", "in view, not settled", "0.6"),
    ("errors", "failed (error)", "k"),
)


def plot_outcomes(path: str | Path, summary: Sequence[dict], title: str = "") -> Path:
    """How each controller's runs ended, as stacked horizontal bars.

    Args:
        path: output PNG.
        summary: the tally of :func:`drake_ibvs.batch.summarize` (one dict per
            controller with ``runs``, ``converged_in_view``, ``fov_exit`` and ``errors``).
        title: axes title.
    """
    path = Path(path)
    names = [s["controller"] for s in summary]
    counts = {
        key: np.array([s.get(key, 0) for s in summary], dtype=float)
        for key, _, _ in _OUTCOMES
        if key != "not_settled"
    }
    runs = np.array([s["runs"] for s in summary], dtype=float)
    counts["not_settled"] = (
        runs - counts["converged_in_view"] - counts["fov_exit"] - counts["errors"]
    )
    fig, ax = plt.subplots(figsize=(6.4, 0.9 + 0.45 * max(len(names), 1)))
    left = np.zeros(len(names))
    y = np.arange(len(names))
    for key, label, color in _OUTCOMES:
        ax.barh(y, counts[key], left=left, color=color, label=label, height=0.6)
        for yi, x0, n in zip(y, left, counts[key], strict=True):
            if n > 0:
                ax.text(
                    x0 + n / 2,
                    yi,
                    f"{n:.0f}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="w" if color in ("k", "C3") else "k",
                )
        left = left + counts[key]
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel("runs")
    ax.set_xlim(0, max(float(runs.max(initial=0.0)), 1.0))
    ax.set_title(title or "how the runs ended", pad=22)
    ax.legend(fontsize=8, ncol=4, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_error_distribution(
    path: str | Path,
    values: dict[str, np.ndarray],
    label: str,
    target: float | None = None,
    title: str = "",
) -> Path:
    """One final error per run, a box (median, quartiles, 5-95 % whiskers) and the runs as dots
    per controller.

    Args:
        path: output PNG.
        values: controller -> (K,) the error of each of its runs that converged in view (NaN
            entries are left out; a controller with none gets an empty row).
        label: the quantity and its unit, for the axis (e.g. "final joint error (rad)").
        target: a target value, drawn as a vertical line.
        title: axes title.
    """
    path = Path(path)
    names = list(values)
    data = [np.asarray(values[n], dtype=float) for n in names]
    data = [d[np.isfinite(d)] for d in data]
    fig, ax = plt.subplots(figsize=(6.4, 0.9 + 0.45 * max(len(names), 1)))
    y = np.arange(len(names))
    filled = [i for i, d in enumerate(data) if d.size]
    if filled:
        ax.boxplot(
            [data[i] for i in filled],
            positions=y[filled],
            orientation="horizontal",
            whis=(5, 95),
            widths=0.5,
            showfliers=False,
        )
    rng = np.random.default_rng(0)  # vertical jitter of the dots, for legibility only
    for i, d in enumerate(data):
        ax.plot(
            d, y[i] + rng.uniform(-0.15, 0.15, d.size), ".", color="C0", alpha=0.4, markersize=3
        )
    if target is not None:
        ax.axvline(target, color="C3", linestyle="--", linewidth=1.0, label="target")
        ax.legend(fontsize=8)
    ax.set_yticks(y, [f"{n} ({d.size})" for n, d in zip(names, data, strict=True)])
    ax.invert_yaxis()
    ax.set_xlabel(label)
    positive = np.concatenate(data) if data else np.zeros(0)
    positive = positive[positive > 0]
    if positive.size and positive.max() > 30 * positive.min():
        ax.set_xscale("log")
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_title(title or "runs that converged in view")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
