"""The report's Monte-Carlo section: a comparison on random tasks, binned by task size.

The runs are those of :func:`drake_ibvs.batch.compare` (streamed to ``runs.jsonl``, resumable),
and the comparison's own figures (:func:`drake_ibvs.batch.write_report`). The size of each
task, from the model (for analysis only): the distance the knot LED travels on the straight
path (mm) and the gripper's turn (deg).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_ibvs.analysis import report_plots
from drake_ibvs.analysis.metrics import pose_error
from drake_ibvs.batch import RUNS_FILE, compare, summarize, write_report
from drake_ibvs.batch.tally import converged_in_view
from drake_ibvs.diagram.tasks import load_task, task_names
from drake_ibvs.station.arms import arm_named
from drake_ibvs.station.robot import led_positions_from_q

__all__ = ["run_monte_carlo", "task_size"]


def task_size(name: str) -> tuple[float, float]:
    """(knot-LED travel in mm, gripper turn in deg) of the task ``name``, from the model."""
    scenario = load_task(name)
    arm = arm_named(scenario.robot)
    knot = scenario.planner.knot_index
    start, goal = (
        led_positions_from_q(q, arm)[knot] for q in (scenario.initial_q, scenario.goal_q)
    )
    T0, T1 = (arm.forward_kinematics(q) for q in (scenario.initial_q, scenario.goal_q))
    return 1000.0 * float(np.linalg.norm(goal - start)), float(np.degrees(pose_error(T0, T1)[1]))


def _edges(values: np.ndarray, step: float) -> np.ndarray:
    """Bin edges on multiples of ``step`` that hold every value (at least one bin)."""
    low = step * np.floor(values.min() / step)
    high = max(step * np.ceil(values.max() / step), low + step)
    return np.arange(low, high + 0.5 * step, step)


def _binned(values: np.ndarray, success: dict[str, np.ndarray], edges: np.ndarray) -> list[dict]:
    """Per bin: its edges, the number of tasks and each controller's successes."""
    bins = np.clip(np.digitize(values, edges) - 1, 0, len(edges) - 2)
    return [
        {
            "low": float(edges[b]),
            "high": float(edges[b + 1]),
            "tasks": int(np.sum(bins == b)),
            "converged_in_view": {name: int(np.sum(ok[bins == b])) for name, ok in success.items()},
        }
        for b in range(len(edges) - 1)
    ]


def run_monte_carlo(
    directory: str | Path,
    tasks: int,
    controllers: Sequence[str],
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Run ``controllers`` on the random tasks random-0 .. random-(tasks - 1) into
    ``directory`` and return the section's numbers (the tally, the bins, the figure paths
    relative to ``directory``'s parent)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    names = task_names([f"random-0:{tasks}"])
    rows = compare(
        names,
        controllers,
        jobs=jobs,
        scheduler=scheduler,
        runs_file=directory / RUNS_FILE,
        resume=resume,
        progress=progress,
    )
    figures = write_report(directory, rows, controllers)
    sizes = np.array([task_size(name) for name in names])  # (T, 2)
    position = {name: i for i, name in enumerate(names)}
    good = {
        controller: converged_in_view([r for r in rows if r["controller"] == controller])
        for controller in controllers
    }
    success = {}
    for controller in controllers:
        ok = np.zeros(len(names), dtype=bool)
        ok[[position[row["task"]] for row in good[controller]]] = True
        success[controller] = ok
    bins = {}
    for column, (key, label, step) in enumerate(
        (("translation", "knot-LED travel (mm)", 50.0), ("rotation", "gripper turn (deg)", 10.0))
    ):
        edges = _edges(sizes[:, column], step)
        bins[key] = _binned(sizes[:, column], success, edges)
        figures.append(
            report_plots.plot_success_by_bin(
                directory / f"success_by_{key}.png", sizes[:, column], success, edges, label
            )
        )
    deviation = {
        controller: [row["summary"]["max_path_deviation_mm"] for row in good[controller]]
        for controller in controllers
    }
    return {
        "tasks": len(names),
        "controllers": list(controllers),
        "summary": summarize(rows, controllers),
        "statuses": {
            controller: _statuses([r for r in rows if r["controller"] == controller])
            for controller in controllers
        },
        "task_sizes": {
            "translation_mm": [float(sizes[:, 0].min()), float(sizes[:, 0].max())],
            "rotation_deg": [float(sizes[:, 1].min()), float(sizes[:, 1].max())],
        },
        "bins": bins,
        "path_deviation_mm": deviation,
        "figures": [
            str(Path(directory.name) / Path(f).name) for f in figures if str(f).endswith(".png")
        ],
    }


def _statuses(rows: list[dict]) -> dict[str, int]:
    """How many runs ended in each status (``error`` for a run without a summary)."""
    counts: dict[str, int] = {}
    for row in rows:
        status = row["summary"]["status"] if "summary" in row else "error"
        counts[status] = counts.get(status, 0) + 1
    return dict(sorted(counts.items()))
