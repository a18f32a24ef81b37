"""``drake-ibvs reproduce``: the paper's figures and tables, and a Monte-Carlo comparison, as
one report (``REPORT.md``, ``report.json`` and the figures) in one folder."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drake_ibvs.analysis import metrics, report_plots
from drake_ibvs.batch import parse_controller
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.report import document, monte_carlo, paper_runs, planner_tables
from drake_ibvs.station.cameras import rig_cameras
from drake_ibvs.station.robot import LED_COLORS

__all__ = ["DEFAULT_TASKS", "reproduce"]

#: Random tasks of the Monte-Carlo section by default.
DEFAULT_TASKS = 100
#: The controllers of the Monte-Carlo section by default: the paper's method, plain IBVS.
DEFAULT_CONTROLLERS = ("planned+broyden", "direct+true")
FIGURES = "figures"


def _json_ready(value: Any) -> Any:
    """``value`` with NaN and infinities as None and numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _case_figures(runs: paper_runs.CaseRuns, folder: Path, figure: str) -> dict[str, str]:
    """Fig. 7 or 8 of one case, and its Fig. 9; the paths relative to the report."""
    plain, planned = runs.plain_unbounded.logs, runs.planned.logs
    m = planned.goal_features.size // 4
    stereo = metrics.split_stereo
    path = (
        stereo(planned.planned_path)
        if planned.planned_path is not None
        else stereo(planned.features[:1])
    )
    cameras = rig_cameras(runs.scenario.robot, runs.scenario.cameras)
    sizes = [(cam.width, cam.height) for cam in cameras]
    name = runs.scenario.name
    fig = report_plots.plot_paper_figure(
        folder / f"fig{figure}_{name}.png",
        stereo(plain.features),
        path,
        stereo(planned.features),
        stereo(planned.goal_features),
        sizes,
        colors=LED_COLORS[:m],
        title=f"{name}: plain IBVS and the planned trajectories (the paper's Fig. {figure})",
    )
    errors = stereo(planned.features)[:, 1] - stereo(planned.goal_features)[1]
    fig9 = report_plots.plot_point_errors(
        folder / f"fig9_{name}.png",
        planned.times,
        errors,
        colors=LED_COLORS[:m],
        servo_start_s=planned.servo_start,
        title=f"{name}, planned + Broyden, right image (the paper's Fig. 9)",
    )
    return {
        "figure": str(Path(FIGURES) / fig.name),
        "point_errors_figure": str(Path(FIGURES) / fig9.name),
    }


def _check(tasks: int, jobs: int, controllers: Sequence[str], output_dir: Path) -> None:
    """Refuse bad options before the first run."""
    for controller in controllers:
        parse_controller(controller)
    if not controllers:
        raise DrakeIbvsError("--controllers needs at least one REF+J pair.")
    if not isinstance(tasks, int | np.integer) or isinstance(tasks, bool) or tasks < 0:
        raise DrakeIbvsError(f"--tasks must be an integer >= 0, got {tasks!r}.")
    if not isinstance(jobs, int | np.integer) or isinstance(jobs, bool) or jobs < 1:
        raise DrakeIbvsError(f"--jobs must be an integer >= 1, got {jobs!r}.")
    if output_dir.exists() and not output_dir.is_dir():
        raise DrakeIbvsError(f"--output-dir {output_dir} exists and is not a folder.")


def reproduce(
    output_dir: str | Path,
    *,
    tasks: int = DEFAULT_TASKS,
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    jobs: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = False,
    command: str = "drake-ibvs reproduce",
) -> dict[str, Any]:
    """Write the report to ``output_dir``; returns what ``report.json`` holds.

    Args:
        output_dir: the report's folder (made if missing).
        tasks: random tasks of the Monte-Carlo section (0: no such section).
        controllers, jobs, scheduler, resume: as :func:`drake_ibvs.batch.compare`, for the
            Monte-Carlo section (its runs go to ``output_dir/monte-carlo/runs.jsonl``).
        progress: a progress bar on stderr.
        command: the command line named in the report.

    Raises:
        DrakeIbvsError: bad options, a folder that cannot be written, or a Monte-Carlo
            ``runs.jsonl`` there already (without ``resume``).
    """
    output_dir = Path(output_dir)
    _check(tasks, jobs, controllers, output_dir)
    started = time.perf_counter()
    figures = output_dir / FIGURES
    try:
        figures.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DrakeIbvsError(f"cannot write the report to {output_dir}: {error}") from error
    steps = [*(f"{name} runs" for name in paper_runs.PAPER_CASES), "Tables I and II"]
    steps += ["Monte Carlo"] if tasks else []
    bar = tqdm(steps, file=sys.stderr, disable=not progress, unit="step",
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}]")  # fmt: skip
    report: dict[str, Any] = {"command": command, "cases": {}}
    for figure, name in zip(("7", "8"), paper_runs.PAPER_CASES, strict=True):
        bar.set_description(f"{name}: plain and planned runs")
        runs = paper_runs.run_case(name)
        report["cases"][name] = runs.summary() | _case_figures(runs, figures, figure)
        bar.update()
    bar.set_description("Tables I and II")
    inputs = planner_tables.planner_inputs(load_scenario(paper_runs.PAPER_CASES[0]))
    report["table_i"] = planner_tables.eigenvalue_table(inputs)
    report["table_ii"] = planner_tables.view_table(inputs)
    bar.update()
    report["monte_carlo"] = None
    if tasks:
        bar.set_description(f"Monte Carlo, {tasks} tasks")
        report["monte_carlo"] = monte_carlo.run_monte_carlo(
            output_dir / "monte-carlo",
            int(tasks),
            list(controllers),
            jobs=int(jobs),
            scheduler=scheduler,
            resume=resume,
            progress=progress,
        )
        bar.update()
    bar.close()
    report["versions"] = {"drake_ibvs": version("drake-ibvs"), "drake": version("drake")}
    report["wall_time_s"] = time.perf_counter() - started
    report = _json_ready(report)
    (output_dir / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    (output_dir / "REPORT.md").write_text(document.render_markdown(report))
    return report
