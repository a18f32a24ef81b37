"""Many runs of the closed loop: controllers compared over tasks and noise seeds.

:func:`compare` makes every (task, seed, controller) run (:mod:`~drake_ibvs.batch.specs`) here,
on worker processes or on a Dask cluster (:mod:`~drake_ibvs.batch.executors`), streaming each
finished run to ``runs.jsonl`` (:mod:`~drake_ibvs.batch.run_log`) so that a comparison can be
resumed; :func:`summarize` and :func:`format_table` tally the runs
(:mod:`~drake_ibvs.batch.tally`) and :func:`write_report` draws them
(:mod:`~drake_ibvs.batch.report`).
"""

from drake_ibvs.batch.comparison import ComparisonInterrupted, compare, plan_runs
from drake_ibvs.batch.executors import WORKER_DIED
from drake_ibvs.batch.report import write_report
from drake_ibvs.batch.run_log import RUNS_FILE, RunLog
from drake_ibvs.batch.specs import (
    CONTROLLERS,
    JOINT_ERROR_TARGET,
    RunSpec,
    parse_controller,
    run_one,
)
from drake_ibvs.batch.tally import format_table, summarize

__all__ = [
    "CONTROLLERS",
    "JOINT_ERROR_TARGET",
    "RUNS_FILE",
    "WORKER_DIED",
    "ComparisonInterrupted",
    "RunLog",
    "RunSpec",
    "compare",
    "format_table",
    "parse_controller",
    "plan_runs",
    "run_one",
    "summarize",
    "write_report",
]
