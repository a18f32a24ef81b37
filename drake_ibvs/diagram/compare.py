"""Servo controllers compared on many tasks: the runs, a tally per controller, a table.

A *controller* is a reference and a Jacobian, written ``REFERENCE+JACOBIAN`` as the
``simulate`` options ``--reference`` and ``--jacobian`` take them: ``planned+broyden`` is the
paper's method, ``direct+true`` plain IBVS with the exact J (a ground-truth baseline), and so
on (:data:`CONTROLLERS`). Each (task, noise seed, controller) is one
:func:`~drake_ibvs.diagram.simulate.simulate` run, to convergence, a field-of-view exit or the
task's duration; the runs can go to worker processes. A run that fails (a planner failure,
say) is a result, kept with its message, not the end of the comparison.

Per controller, :func:`summarize` counts the runs that converged in view, that left the image,
that converged in view within the joint-error target and that failed, and gives the median
and 90th percentile of the final joint error, the tool's position and rotation error (from the
model, for analysis) and the knot LED's deviation from the straight line over the runs that
converged in view.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import multiprocessing
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drake_ibvs.control.modes import JACOBIANS, REFERENCES
from drake_ibvs.diagram.scenario import Scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.config import FEATURE_SOURCES, RENDERERS

__all__ = [
    "CONTROLLERS",
    "JOINT_ERROR_TARGET",
    "RunSpec",
    "compare",
    "format_table",
    "parse_controller",
    "run_one",
    "summarize",
    "write_report",
]

#: The usual line-up: the paper's method with each estimator, the same plans with the exact J
#: (what the estimate costs), plain IBVS with the estimate, with the exact J at the current q
#: and with the goal's J held constant (conventional IBVS).
CONTROLLERS = (
    "planned+broyden",
    "planned+rls",
    "planned+true",
    "direct+broyden",
    "direct+true",
    "direct+true-desired",
)
#: rad: the issue's final joint-error target.
JOINT_ERROR_TARGET = 0.02
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: Run details copied into each row.
_DETAILS = (
    "stop_reason",
    "final_tool_position_error_mm",
    "final_tool_rotation_error_deg",
    "final_q",
    "reexplorations",
)


def parse_controller(text: str) -> tuple[str, str]:
    """``"planned+broyden"`` -> ("planned", "broyden").

    Raises:
        DrakeIbvsError: not REFERENCE+JACOBIAN with a known reference and Jacobian.
    """
    reference, plus, jacobian = text.partition("+")
    if not plus or reference not in REFERENCES or jacobian not in JACOBIANS:
        raise DrakeIbvsError(
            f"controller {text!r} must be REFERENCE+JACOBIAN with REFERENCE one of "
            f"{', '.join(REFERENCES)} and JACOBIAN one of {', '.join(JACOBIANS)} "
            "(e.g. planned+broyden)."
        )
    return reference, jacobian


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a comparison.

    Attributes:
        task: a task name for :func:`~drake_ibvs.diagram.tasks.load_task`.
        controller: REFERENCE+JACOBIAN.
        seed: the noise seed, or None for the task's own.
        features, renderer: as :func:`~drake_ibvs.diagram.simulate.simulate` (None: the
            task's).
    """

    task: str
    controller: str
    seed: int | None = None
    features: str | None = None
    renderer: str | None = None

    def overrides(self) -> dict[str, Any]:
        """The scenario overrides of this run (``Scenario.with_overrides``)."""
        reference, jacobian = parse_controller(self.controller)
        features = {"seed": self.seed, "source": self.features, "renderer": self.renderer}
        features = {key: value for key, value in features.items() if value is not None}
        return {"planner": {"reference": reference}, "jacobian": jacobian, "features": features}


def run_one(spec: RunSpec, scenario: Scenario | None = None) -> dict[str, Any]:
    """Simulate one run; returns its row (the spec, then ``summary`` and the details of
    ``_DETAILS``, or ``error``: why the run failed).

    Args:
        spec: the run.
        scenario: ``spec.task`` already loaded (None: load it here).
    """
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.diagram.tasks import load_task

    row: dict[str, Any] = dataclasses.asdict(spec)
    parse_controller(spec.controller)
    try:
        if scenario is None:
            scenario = load_task(spec.task)
        row["seed"] = scenario.features.seed if spec.seed is None else spec.seed
        summary = simulate(scenario, overrides=spec.overrides())
    except Exception as error:  # noqa: BLE001 - a failed run is a result, with its reason
        row["error"] = str(error) if isinstance(error, DrakeIbvsError) else repr(error)
        return row
    row["summary"] = summary.to_dict()
    row.update({key: summary.details.get(key) for key in _DETAILS})
    return row


def _run_pair(pair: tuple[RunSpec, Scenario]) -> dict[str, Any]:
    """:func:`run_one` of a (spec, scenario) pair (``Pool.imap`` passes one argument)."""
    return run_one(*pair)


def compare(
    tasks: Sequence[str],
    controllers: Sequence[str] = ("planned+broyden", "direct+true"),
    seeds: Sequence[int] | None = None,
    *,
    features: str | None = None,
    renderer: str | None = None,
    jobs: int = 1,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run every controller on every task (and noise seed); returns the rows of
    :func:`run_one`, in the order task, seed, controller.

    Args:
        tasks: task names (:func:`~drake_ibvs.diagram.tasks.load_task`; expand
            ``random-A:B`` ranges with :func:`~drake_ibvs.diagram.tasks.task_names`).
        controllers: REFERENCE+JACOBIAN pairs.
        seeds: noise seeds, each run on every task; None: each task's own seed.
        features, renderer: as :func:`~drake_ibvs.diagram.simulate.simulate`.
        jobs: worker processes (1: run here).
        progress: show a progress bar on stderr.

    Raises:
        DrakeIbvsError: no task, a bad controller, seed, job count, feature source or renderer,
            or a task that does not load (all checked before the first run).
    """
    from drake_ibvs.diagram.tasks import load_task

    if not tasks:
        raise DrakeIbvsError("give at least one task.")
    if not controllers:
        raise DrakeIbvsError("give at least one controller.")
    for controller in controllers:
        parse_controller(controller)
    if seeds is not None:
        seeds = list(seeds)
        if not seeds or not all(
            isinstance(s, int | np.integer) and not isinstance(s, bool) and s >= 0 for s in seeds
        ):
            raise DrakeIbvsError(
                f"seeds must be one or more non-negative integers, got {seeds} (or None: each "
                "task's own)."
            )
    if not isinstance(jobs, int | np.integer) or jobs < 1:
        raise DrakeIbvsError(f"jobs must be a positive integer, got {jobs!r}.")
    if features not in (None, *FEATURE_SOURCES):
        raise DrakeIbvsError(f"features must be one of {FEATURE_SOURCES}, got {features!r}.")
    if renderer not in (None, *RENDERERS):
        raise DrakeIbvsError(f"renderer must be one of {RENDERERS}, got {renderer!r}.")
    # Each task loaded once, here: a typo fails now, not after an hour of runs.
    scenarios = {task: load_task(task) for task in dict.fromkeys(tasks)}
    specs = [
        RunSpec(task, controller, None if seed is None else int(seed), features, renderer)
        for task in tasks
        for seed in (seeds if seeds is not None else [None])
        for controller in controllers
    ]
    work = [(spec, scenarios[spec.task]) for spec in specs]
    with contextlib.ExitStack() as stack:
        if jobs > 1 and len(specs) > 1:
            # One BLAS thread per worker: the workers share the cores (inherited at spawn).
            for variable in _THREAD_VARIABLES:
                os.environ.setdefault(variable, "1")
            context = multiprocessing.get_context("spawn")
            pool = stack.enter_context(context.Pool(min(int(jobs), len(specs))))
            results = pool.imap(_run_pair, work, chunksize=1)  # lazily, in order
        else:
            results = itertools.starmap(run_one, work)
        # disable=None: a bar only on a terminal.
        bar = stack.enter_context(
            tqdm(total=len(specs), file=sys.stderr, disable=None if progress else True, unit="run")
        )
        rows = []
        for row in results:
            rows.append(row)
            bar.update()
    return rows


def _converged_in_view(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of runs that converged without a feature leaving the image."""
    return [
        row
        for row in rows
        if "summary" in row and row["summary"]["converged"] and not row["summary"]["fov_exit"]
    ]


def _column(rows: list[dict[str, Any]], key: str) -> np.ndarray:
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
        good = _converged_in_view(done)

        errors = _column(good, "final_joint_error_rad")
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
                    _column(good, "final_tool_position_error_mm")
                ),
                "final_tool_rotation_error_deg": _stats(
                    _column(good, "final_tool_rotation_error_deg")
                ),
                "max_path_deviation_mm": _stats(_column(good, "max_path_deviation_mm")),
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
            values[name] = _column(_converged_in_view(runs), key)
        target = joint_error_target if key == "final_joint_error_rad" else None
        written.append(plots.plot_error_distribution(directory / filename, values, label, target))
    return written
