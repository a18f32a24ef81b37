"""The tally of a comparison: per controller, how its runs ended and how well.

Per controller, :func:`summarize` counts the runs that converged in view, that left the image,
that converged in view within the joint-error target and that failed, and gives the median
and 90th percentile of the final joint error, the tool's position and rotation error (from the
model, for analysis) and the knot LED's deviation from the straight line over the runs that
converged in view. :func:`format_table` prints it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_ibvs.batch.specs import JOINT_ERROR_TARGET

__all__ = ["column", "converged_in_view", "format_table", "summarize"]


def converged_in_view(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of runs that converged without a feature leaving the image."""
    return [
        row
        for row in rows
        if "summary" in row and row["summary"]["converged"] and not row["summary"]["fov_exit"]
    ]


def column(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    """(len(rows),) a summary key or a run detail of each row; NaN where it is None."""
    values = [row["summary"].get(key, row.get(key)) for row in rows]
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def _stats(values: np.ndarray) -> dict[str, float | None]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"median": None, "p90": None}
    return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}


def summarize(
    rows: Sequence[dict[str, Any]],
    controllers: Sequence[str] | None = None,
    joint_error_target: float = JOINT_ERROR_TARGET,
) -> list[dict[str, Any]]:
    """The tally of each controller (module docstring), in the order of ``controllers``
    (default: as they first appear in ``rows``)."""
    if controllers is None:
        controllers = list(dict.fromkeys(row["controller"] for row in rows))
    out = []
    for controller in controllers:
        runs = [row for row in rows if row["controller"] == controller]
        done = [row for row in runs if "summary" in row]
        good = converged_in_view(done)

        errors = column(good, "final_joint_error_rad")
        out.append(
            {
                "controller": controller,
                "runs": len(runs),
                "errors": len(runs) - len(done),
                "converged_in_view": len(good),
                "fov_exit": sum(bool(row["summary"]["fov_exit"]) for row in done),
                "reexplored": sum(bool(row.get("reexplorations")) for row in done),
                "within_joint_error_target": int(np.sum(errors <= joint_error_target)),
                "final_joint_error_rad": _stats(errors),
                "final_tool_position_error_mm": _stats(
                    column(good, "final_tool_position_error_mm")
                ),
                "final_tool_rotation_error_deg": _stats(
                    column(good, "final_tool_rotation_error_deg")
                ),
                "max_path_deviation_mm": _stats(column(good, "max_path_deviation_mm")),
            }
        )
    return out


def _median_p90(stats: dict[str, float | None], spec: str) -> str:
    if stats["median"] is None:
        return "-"
    return f"{stats['median']:{spec}}/{stats['p90']:{spec}}"


def format_table(
    summary: Sequence[dict[str, Any]], joint_error_target: float = JOINT_ERROR_TARGET
) -> str:
    """:func:`summarize`'s tally as a text table (errors: median/90th percentile over the runs
    that converged in view)."""
    target = f"<= {joint_error_target:g} rad"
    header = (
        f"{'controller':20} {'converged':>9} {'fov exit':>8} {target:>11} {'failed':>6} "
        f"{'q err (rad)':>13} {'tool (mm)':>11} {'tool (deg)':>11} {'path dev (mm)':>13} "
        f"{'re-explored':>11}"
    )
    lines = [header, "-" * len(header)]
    for s in summary:
        n = s["runs"]
        w = max(3, len(str(n)))
        lines.append(
            f"{s['controller']:20} {s['converged_in_view']:>5}/{n:<{w}} "
            f"{s['fov_exit']:>4}/{n:<{w}} {s['within_joint_error_target']:>7}/{n:<{w}} "
            f"{s['errors']:>6} "
            f"{_median_p90(s['final_joint_error_rad'], '.3f'):>13} "
            f"{_median_p90(s['final_tool_position_error_mm'], '.1f'):>11} "
            f"{_median_p90(s['final_tool_rotation_error_deg'], '.1f'):>11} "
            f"{_median_p90(s['max_path_deviation_mm'], '.0f'):>13} "
            f"{s.get('reexplored', 0):>7}/{n:<{w}}"
        )
    lines.append("(errors over the runs that converged in view: median/90th percentile)")
    return "\n".join(lines)
