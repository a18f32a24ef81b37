"""The figures and the JSON of a comparison, from its runs (``runs.jsonl`` read back)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drake_ibvs.batch.specs import JOINT_ERROR_TARGET
from drake_ibvs.batch.tally import column, converged_in_view, summarize
from drake_ibvs.errors import DrakeIbvsError

__all__ = ["write_report"]

#: The error distributions of a report: (summary key or run detail, axis label, file name).
_REPORT_ERRORS = (
    ("final_joint_error_rad", "final joint error (rad)", "joint_error.png"),
    ("final_tool_position_error_mm", "final tool position error (mm)", "tool_error.png"),
    (
        "max_path_deviation_mm",
        "knot LED deviation from the straight line (mm)",
        "path_deviation.png",
    ),
)


def write_report(
    directory: str | Path,
    rows: Sequence[dict[str, Any]],
    controllers: Sequence[str] | None = None,
    joint_error_target: float = JOINT_ERROR_TARGET,
) -> list[Path]:
    """Write ``compare.json`` (the runs and the tally), ``outcomes.png`` (how each controller's
    runs ended) and one distribution per final error (``joint_error.png``, ``tool_error.png``,
    ``path_deviation.png``, over the runs that converged in view) to ``directory``.

    Returns:
        The paths written.

    Raises:
        DrakeIbvsError: the directory cannot be written.
    """
    from drake_ibvs.analysis import plots

    directory = Path(directory)
    summary = summarize(rows, controllers, joint_error_target)
    names = [s["controller"] for s in summary]
    try:
        directory.mkdir(parents=True, exist_ok=True)
        document = {"summary": summary, "runs": list(rows)}
        written = [directory / "compare.json"]
        written[0].write_text(json.dumps(document, indent=1) + "\n")
    except OSError as error:
        raise DrakeIbvsError(f"cannot write the report to {directory}: {error}") from error
    written.append(plots.plot_outcomes(directory / "outcomes.png", summary))
    for key, label, filename in _REPORT_ERRORS:
        values = {}
        for name in names:
            runs = [row for row in rows if row["controller"] == name]
            values[name] = column(converged_in_view(runs), key)
        target = joint_error_target if key == "final_joint_error_rad" else None
        written.append(plots.plot_error_distribution(directory / filename, values, label, target))
    return written
