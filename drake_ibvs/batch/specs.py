"""One run of a comparison: its spec, its identity, its options, and running it.

A *controller* is a reference and a Jacobian, written ``REFERENCE+JACOBIAN`` as the
``simulate`` options ``--reference`` and ``--jacobian`` take them: ``planned+broyden`` is the
paper's method, ``direct+true`` plain IBVS with the exact J (a ground-truth baseline), and so
on (:data:`CONTROLLERS`).

A run is identified by its :attr:`RunSpec.key`, (task, seed, controller). Everything else that
enters it (the feature source, the renderer, the duration, the noise bound and the task's
scenario itself) is its :meth:`RunSpec.fingerprint`, stored with each result so that a resumed
comparison never mixes runs made with other options. A run's randomness comes from its spec
alone (the noise seed), so the same spec gives the same result in any process.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import time
from typing import Any

from drake_ibvs.control.modes import JACOBIANS, REFERENCES
from drake_ibvs.diagram.scenario import Scenario, dump_scenario
from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "CONTROLLERS",
    "HOLD_RUN_VARIABLE",
    "JACOBIANS",
    "JOINT_ERROR_TARGET",
    "REFERENCES",
    "RunSpec",
    "parse_controller",
    "run_one",
    "scenario_digest",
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
#: rad: the final joint error counted as on target.
JOINT_ERROR_TARGET = 0.02
#: Run details copied into each row.
DETAILS = (
    "stop_reason",
    "final_tool_position_error_mm",
    "final_tool_rotation_error_deg",
    "final_q",
    "reexplorations",
    "stall_reexplorations",
)
#: Fault injection for the crash tests: ``TASK:CONTROLLER:PIDFILE`` makes that run write its
#: process id to PIDFILE and wait there (to be killed or interrupted) instead of simulating.
HOLD_RUN_VARIABLE = "DRAKE_IBVS_HOLD_RUN"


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


def scenario_digest(scenario: Scenario) -> str:
    """A short hash of the scenario's YAML: a task whose file changed is another task."""
    return hashlib.sha256(dump_scenario(scenario).encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a comparison.

    Attributes:
        task: a task name for :func:`~drake_ibvs.diagram.tasks.load_task`.
        controller: REFERENCE+JACOBIAN.
        seed: the noise seed (the task's own when the comparison gives none).
        features, renderer, duration, noise_px: as
            :func:`~drake_ibvs.diagram.simulate.simulate` (None: the task's).
        scenario: :func:`scenario_digest` of the task as loaded.
    """

    task: str
    controller: str
    seed: int
    features: str | None = None
    renderer: str | None = None
    duration: float | None = None
    noise_px: float | None = None
    scenario: str = ""

    @property
    def key(self) -> tuple[str, int, str]:
        """The run's identity: (task, seed, controller)."""
        return (self.task, self.seed, self.controller)

    def overrides(self) -> dict[str, Any]:
        """The scenario overrides of this run (``Scenario.with_overrides``)."""
        reference, jacobian = parse_controller(self.controller)
        features = {"seed": self.seed, "source": self.features, "renderer": self.renderer,
                    "noise_px": self.noise_px}  # fmt: skip
        features = {key: value for key, value in features.items() if value is not None}
        return {"planner": {"reference": reference}, "jacobian": jacobian, "features": features}

    def fingerprint(self) -> dict[str, Any]:
        """What else enters the run: the options and the scenario digest."""
        return {
            "features": self.features,
            "renderer": self.renderer,
            "duration": self.duration,
            "noise_px": self.noise_px,
            "scenario": self.scenario,
        }

    def label(self) -> str:
        """``"random-3 seed 3 planned+broyden"``."""
        return f"{self.task} seed {self.seed} {self.controller}"


def row_key(row: dict[str, Any]) -> tuple[str, int, str]:
    """:attr:`RunSpec.key` of a result row."""
    return (row["task"], row["seed"], row["controller"])


def _row_head(spec: RunSpec) -> dict[str, Any]:
    """A row's first entries: the run's key and its fingerprint (``options``)."""
    return {
        "task": spec.task,
        "seed": spec.seed,
        "controller": spec.controller,
        "options": spec.fingerprint(),
    }


def failed_row(spec: RunSpec, error: str, **extra: Any) -> dict[str, Any]:
    """The row of a run that ended without a summary (``error``: why)."""
    return _row_head(spec) | {"error": error, **extra}


def run_one(spec: RunSpec, scenario: Scenario | None = None) -> dict[str, Any]:
    """Simulate one run; returns its row: the key, ``options`` (the fingerprint), then
    ``summary`` and the details of :data:`DETAILS`, or ``error``: why the run failed (a
    failed run, a planner failure say, is a result, not the end of a comparison).

    Args:
        spec: the run.
        scenario: ``spec.task`` already loaded (None: load it here).
    """
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.diagram.tasks import load_task

    parse_controller(spec.controller)
    _hold_if_asked(spec)
    try:
        if scenario is None:
            scenario = load_task(spec.task)
        summary = simulate(scenario, overrides=spec.overrides(), duration=spec.duration)
    except Exception as error:  # noqa: BLE001 - a failed run is a result, with its reason
        message = str(error) if isinstance(error, DrakeIbvsError) else repr(error)
        return failed_row(spec, message)
    row = _row_head(spec)
    row["summary"] = summary.to_dict()
    row.update({key: summary.details.get(key) for key in DETAILS})
    return row


def _hold_if_asked(spec: RunSpec) -> None:
    """:data:`HOLD_RUN_VARIABLE`: write this process's id and wait (crash tests only)."""
    task, _, rest = os.environ.get(HOLD_RUN_VARIABLE, "").partition(":")
    controller, _, pidfile = rest.partition(":")
    if (task, controller) != (spec.task, spec.controller) or not pidfile:
        return
    with open(pidfile + ".tmp", "w") as file:
        file.write(str(os.getpid()))
    os.replace(pidfile + ".tmp", pidfile)
    time.sleep(120.0)
