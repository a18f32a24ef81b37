"""The closed-loop runs of the paper's two cases (Figs. 7-9 and the final joint angles).

Per case three runs, each with the scenario's own noise seed:

* plain IBVS (the direct reference with the exact J), with the image bounds ignored, so its
  whole path shows, as in the paper's Figs. 7a and 8a;
* the same with the image bounds enforced: how it ends when leaving the image ends the run;
* the planned reference with the on-line estimated J (``planned+broyden``, the method the
  comparisons run), Figs. 7b-c, 8b-c and 9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_ibvs.batch.specs import RunSpec
from drake_ibvs.diagram.results import SimulationSummary
from drake_ibvs.diagram.scenario import Scenario, load_scenario
from drake_ibvs.diagram.simulate import simulate

__all__ = ["PAPER_CASES", "PAPER_FINAL_Q", "CaseRuns", "run_case"]

#: The paper's two tasks (Sec. IV-B), as built-in scenarios.
PAPER_CASES = ("paper-case1", "paper-case2")

#: The joint angles the paper reports at the end of its planned runs (rad). The extracted text
#: lost the minus signs; each value lies next to the goal's, whose sign it takes.
PAPER_FINAL_Q = {
    "paper-case1": (-0.3812, 0.0681, 0.4305, 0.7704, 0.8114, -0.5057),
    "paper-case2": (0.1714, 0.1162, 0.4615, 0.2152, 0.4442, -0.6180),
}

PLAIN = "direct+true"
PLANNED = "planned+broyden"


@dataclass
class CaseRuns:
    """The three runs of one case (module docstring)."""

    scenario: Scenario
    plain_unbounded: SimulationSummary
    plain: SimulationSummary
    planned: SimulationSummary

    def summary(self) -> dict:
        """The runs' summaries, and the final joint angles next to the goal's and the paper's."""
        logs = self.planned.logs
        q_final = logs.q[-1]
        return {
            "task": self.scenario.name,
            "initial_q": list(self.scenario.initial_q),
            "goal_q": list(self.scenario.goal_q),
            "runs": {
                f"{PLAIN} (image bounds ignored)": self.plain_unbounded.to_dict(),
                PLAIN: self.plain.to_dict(),
                PLANNED: self.planned.to_dict(),
            },
            "final_q": {
                "ours": [float(v) for v in q_final],
                "paper": list(PAPER_FINAL_Q.get(self.scenario.name, ())),
                "goal": list(self.scenario.goal_q),
                "ours_minus_goal_max_rad": float(
                    np.max(np.abs(q_final - np.asarray(self.scenario.goal_q)))
                ),
            },
        }


def _run(scenario: Scenario, controller: str, **features) -> SimulationSummary:
    spec = RunSpec(task=scenario.name, controller=controller, seed=scenario.features.seed)
    overrides = spec.overrides()
    overrides["features"].update(features)
    return simulate(scenario, overrides=overrides)


def run_case(name: str) -> CaseRuns:
    """Simulate the three runs of the built-in scenario ``name``."""
    scenario = load_scenario(name)
    return CaseRuns(
        scenario=scenario,
        plain_unbounded=_run(scenario, PLAIN, respect_image_bounds=False),
        plain=_run(scenario, PLAIN),
        planned=_run(scenario, PLANNED),
    )
