"""The comparison of controllers moved to :mod:`drake_ibvs.batch`; these names stay here."""

from drake_ibvs.batch import (
    CONTROLLERS,
    JOINT_ERROR_TARGET,
    RunSpec,
    compare,
    format_table,
    parse_controller,
    run_one,
    summarize,
    write_report,
)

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
