"""The paper's results as one report: ``drake-ibvs reproduce --output-dir DIR``.

:func:`reproduce` runs the paper's two cases (:mod:`~drake_ibvs.report.paper_runs`), measures
Tables I and II on the planner's inputs of case 1 (:mod:`~drake_ibvs.report.planner_tables`,
with the true poses of :mod:`~drake_ibvs.report.ground_truth`), compares controllers on random
tasks (:mod:`~drake_ibvs.report.monte_carlo`) and writes ``report.json``, the figures and
``REPORT.md`` (:mod:`~drake_ibvs.report.document`).
"""

from drake_ibvs.report.reproduce import DEFAULT_CONTROLLERS, DEFAULT_TASKS, reproduce

__all__ = ["DEFAULT_CONTROLLERS", "DEFAULT_TASKS", "reproduce"]
