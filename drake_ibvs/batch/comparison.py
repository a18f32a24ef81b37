"""Servo controllers compared on many tasks: every (task, noise seed, controller) run.

Each run is one :func:`~drake_ibvs.diagram.simulate.simulate`, to convergence, a field-of-view
exit or the task's duration, made by :func:`~drake_ibvs.batch.specs.run_one` here, in worker
processes or on a Dask cluster (:mod:`drake_ibvs.batch.executors`). With a ``runs_file`` each
run is appended to it the moment it finishes (:mod:`drake_ibvs.batch.run_log`), and
``resume=True`` does only the runs not in it yet.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drake_ibvs.batch import executors
from drake_ibvs.batch.run_log import RunLog
from drake_ibvs.batch.specs import RunSpec, parse_controller, row_key, scenario_digest
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.config import FEATURE_SOURCES, RENDERERS

__all__ = ["ComparisonInterrupted", "compare", "plan_runs"]


class ComparisonInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a comparison; the runs finished so far are in ``runs_file``.

    Attributes:
        recorded: runs of the comparison recorded (this time and before).
        total: runs in the comparison.
        runs_file: where they are (None: nowhere, the comparison streamed to no file).
    """

    def __init__(self, recorded: int, total: int, runs_file: Path | None) -> None:
        super().__init__(f"interrupted with {recorded} of {total} runs done")
        self.recorded, self.total, self.runs_file = recorded, total, runs_file


def _check_number(name: str, value: float | None, minimum: float, strict: bool) -> None:
    if value is None:
        return
    ok = isinstance(value, int | float | np.number) and math.isfinite(value)
    ok = ok and (value > minimum if strict else value >= minimum)
    if not ok:
        relation = ">" if strict else ">="
        raise DrakeIbvsError(f"{name} must be a number {relation} {minimum:g}, got {value!r}.")


def plan_runs(
    tasks: Sequence[str],
    controllers: Sequence[str] = ("planned+broyden", "direct+true"),
    seeds: Sequence[int] | None = None,
    *,
    features: str | None = None,
    renderer: str | None = None,
    duration: float | None = None,
    noise_px: float | None = None,
) -> list[tuple[RunSpec, Any]]:
    """The (spec, scenario) of every run, in the order task, seed, controller (each task,
    controller and seed once).

    Raises:
        DrakeIbvsError: no task, a bad controller, seed, feature source, renderer, duration or
            noise bound, or a task that does not load (all checked before the first run).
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
    if features not in (None, *FEATURE_SOURCES):
        raise DrakeIbvsError(f"features must be one of {FEATURE_SOURCES}, got {features!r}.")
    if renderer not in (None, *RENDERERS):
        raise DrakeIbvsError(f"renderer must be one of {RENDERERS}, got {renderer!r}.")
    _check_number("duration (s)", duration, 0.0, strict=True)
    _check_number("noise (px)", noise_px, 0.0, strict=False)
    # Each task loaded once, here: a typo fails now, not after an hour of runs.
    scenarios = {task: load_task(task) for task in dict.fromkeys(tasks)}
    work = []
    for task, scenario in scenarios.items():
        digest = scenario_digest(scenario)
        task_seeds = [scenario.features.seed] if seeds is None else dict.fromkeys(seeds)
        for seed in task_seeds:
            for controller in dict.fromkeys(controllers):
                spec = RunSpec(
                    task,
                    controller,
                    int(seed),
                    features,
                    renderer,
                    None if duration is None else float(duration),
                    None if noise_px is None else float(noise_px),
                    digest,
                )
                work.append((spec, scenario))
    return work


def compare(
    tasks: Sequence[str],
    controllers: Sequence[str] = ("planned+broyden", "direct+true"),
    seeds: Sequence[int] | None = None,
    *,
    features: str | None = None,
    renderer: str | None = None,
    duration: float | None = None,
    noise_px: float | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    runs_file: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run every controller on every task (and noise seed); returns the rows of
    :func:`~drake_ibvs.batch.specs.run_one`, in the order task, seed, controller.

    Args:
        tasks: task names (:func:`~drake_ibvs.diagram.tasks.load_task`; expand
            ``random-A:B`` ranges with :func:`~drake_ibvs.diagram.tasks.task_names`).
        controllers: REFERENCE+JACOBIAN pairs.
        seeds: noise seeds, each run on every task; None: each task's own seed.
        features, renderer, duration, noise_px: as
            :func:`~drake_ibvs.diagram.simulate.simulate` (None: each task's).
        jobs: worker processes (1: run here), or the workers of ``scheduler="local"``.
        scheduler: None for local processes; a Dask scheduler's address, or ``"local"`` for a
            ``LocalCluster`` of ``jobs`` workers on this machine.
        runs_file: append each finished run to this ``runs.jsonl`` (it must not exist yet,
            unless ``resume``); at the end it holds the runs in the order above.
        resume: skip the runs already in ``runs_file`` (a cut-off last line is redone).
        progress: show a progress bar and notes on stderr.

    Raises:
        DrakeIbvsError: bad input (:func:`plan_runs`, or ``jobs``), a ``runs_file`` that
            exists without ``resume`` or that holds runs made with other options.
        ComparisonInterrupted: Ctrl-C; the runs finished are in ``runs_file``.
    """
    if not isinstance(jobs, int | np.integer) or isinstance(jobs, bool) or jobs < 1:
        raise DrakeIbvsError(f"jobs must be a positive integer, got {jobs!r}.")
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.strip()):
        raise DrakeIbvsError(f"scheduler must be an address or 'local', got {scheduler!r}.")
    work = plan_runs(
        tasks,
        controllers,
        seeds,
        features=features,
        renderer=renderer,
        duration=duration,
        noise_px=noise_px,
    )
    specs = [spec for spec, _ in work]
    log = None if runs_file is None else RunLog(runs_file)
    results: dict[tuple, dict[str, Any]] = {}
    others: list[dict[str, Any]] = []  # recorded runs of other tasks, kept as they are
    if log is not None and resume:
        rows, cut_off = log.resume(specs)
        wanted = {spec.key for spec in specs}
        for row in rows:
            if row_key(row) in wanted:
                results.setdefault(row_key(row), row)
            else:
                others.append(row)
        if progress:
            cut = " (a cut-off last line dropped, that run redone)" if cut_off else ""
            print(f"resuming: {len(results)} of {len(specs)} runs done{cut}", file=sys.stderr)
    elif log is not None and log.path.exists() and log.path.stat().st_size > 0:
        raise DrakeIbvsError(
            f"{log.path} already holds runs: add --resume to finish that comparison, or use "
            "another --output-dir (or remove the file) to start a new one."
        )
    todo = [(spec, scenario) for spec, scenario in work if spec.key not in results]
    bar = tqdm(
        total=len(specs),
        initial=len(results),
        file=sys.stderr,
        disable=None if progress else True,  # None: a bar only on a terminal
        unit="run",
    )

    def record(row: dict[str, Any]) -> None:
        if log is not None:
            log.append(row)
        results[row_key(row)] = row
        bar.update()

    try:
        if scheduler is not None:
            executors.run_on_dask(todo, record, scheduler, int(jobs))
        elif jobs > 1 and len(todo) > 1:
            executors.run_in_processes(todo, record, int(jobs))
        else:
            executors.run_here(todo, record)
    except KeyboardInterrupt:
        path = None if log is None else log.path
        raise ComparisonInterrupted(len(results), len(specs), path) from None
    finally:
        bar.close()
        if log is not None:
            log.close()
    rows = [results[spec.key] for spec in specs]
    if log is not None:
        log.rewrite([*rows, *others])
    return rows
