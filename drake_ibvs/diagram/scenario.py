"""Scenarios: the YAML description of one servoing task, as typed dataclasses.

A scenario is loaded with :func:`pydrake.common.yaml.yaml_load_typed` into :class:`Scenario`
(unknown keys are an error; missing keys keep the defaults). The built-in scenarios ship in
the package (``drake_ibvs/diagram/scenarios/*.yaml``) and are found by name
(``load_scenario("paper-case1")``); anything else is read as a file. Overrides go through the
same loader, with the scenario as the defaults (:meth:`Scenario.with_overrides`): the command
line's ``--scenario-text '{controller: {gain: 2}}'`` and its shorthand flags.

Two choices are worth stating here:

* **Goal image** (the task specification, as in the paper): computed once, at build time,
  with the *true* model at ``goal_q`` (:func:`drake_ibvs.station.feature_source.goal_features`).
  Nothing else of the true model reaches the planner, the estimator or the controller.
* **Calibration correspondences for F** (``planner.exploration_views_as``): the planner records
  the stereo views taken during the exploratory joint motions and uses them, with the initial
  and the goal image, as point correspondences for F (and the ``planner.max_extra_poses`` most
  distinct of them as extra poses that fix the plane at infinity). No other scene points.

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

import dataclasses
import json
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_ibvs.control.modes import JACOBIANS, TRUE_JACOBIANS
from drake_ibvs.diagram.servo_config import (
    ControllerConfig,
    EstimatorConfig,
    ExplorationConfig,
    PlannerConfig,
)
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig
from drake_ibvs.station.arms import ARMS
from drake_ibvs.station.cameras import PinholeCameraConfig
from drake_ibvs.station.config import FeatureConfig, PlantConfig
from drake_ibvs.station.robot import LED_NAMES

__all__ = [
    "Scenario",
    "SimulationConfig",
    "builtin_scenarios",
    "dump_scenario",
    "load_scenario",
]


@dataclass
class SimulationConfig:
    """Run length and stop conditions.

    The run stops early when a feature leaves the image (failure, unless the image bounds are
    ignored) or when converged: the RMS image error |s - s_goal| is below
    ``convergence_tolerance_px`` and the mean speed of every joint below
    ``convergence_joint_speed`` over ``convergence_hold_time``.

    Attributes:
        duration: simulated time limit (s).
        convergence_tolerance_px: RMS pixel error for convergence (the measured features carry
            the camera noise: U[-3, 3] + rounding has an RMS of 1.76 px).
        convergence_joint_speed: rad/s.
        convergence_hold_time: s.
    """

    duration: float = 30.0
    convergence_tolerance_px: float = 3.0
    convergence_joint_speed: float = 0.02
    convergence_hold_time: float = 1.0

    def validate(self, where: str) -> None:
        for key in ("duration", "convergence_tolerance_px", "convergence_joint_speed"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise DrakeIbvsError(f"{where}: simulation.{key} must be > 0, got {value}.")
        hold = self.convergence_hold_time
        if not (np.isfinite(hold) and hold >= 0):
            raise DrakeIbvsError(
                f"{where}: simulation.convergence_hold_time must be >= 0 (s), got {hold}."
            )


@dataclass
class Scenario:
    """One servoing task: the station (robot, cameras, features, plant) and the visual servo
    (jacobian, planner, estimator, controller, exploration).

    Attributes:
        name: short name.
        description: one line.
        robot: the arm (``drake_ibvs.station.ARMS``: "puma560", "ur5e").
        initial_q: initial joint angles (rad).
        goal_q: joint angles at which the goal image is taken (rad).
        camera_period: the camera and controller period (s; the paper: 0.1).
        cameras: left and right camera; null = the arm's default rig
            (``drake_ibvs.station.cameras.DEFAULT_RIGS``).
        jacobian: "rls" (least squares with forgetting, the paper's choice), "broyden", or a
            ground-truth baseline: "true" (J at the current q), "true-desired" (J at goal_q,
            constant: conventional IBVS) or "true-mean" (their mean).
        faults: sensor and estimator faults injected between the station and the servo
            (``drake_ibvs.faults``: dropout, noise_burst, outlier, frame_drop,
            estimator_reset); empty: none.
    """

    name: str = ""
    description: str = ""
    robot: str = "puma560"
    initial_q: list[float] = field(default_factory=lambda: [0.0] * 6)
    goal_q: list[float] = field(default_factory=lambda: [0.0] * 6)
    camera_period: float = 0.1
    cameras: list[PinholeCameraConfig] | None = None
    jacobian: str = "rls"
    features: FeatureConfig = field(default_factory=FeatureConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    faults: list[FaultConfig] = field(default_factory=list)

    def validate(self) -> "Scenario":
        """Check every value; raise :class:`DrakeIbvsError` naming the bad key. Returns self."""
        where = f"scenario {self.name!r}"
        if self.robot not in ARMS:
            raise DrakeIbvsError(
                f"{where}: robot must be one of {sorted(ARMS)}, got {self.robot!r}."
            )
        for key in ("initial_q", "goal_q"):
            q = np.asarray(getattr(self, key), dtype=float)
            if q.shape != (6,) or not np.all(np.isfinite(q)):
                raise DrakeIbvsError(f"{where}: {key} must be 6 finite angles (rad).")
        _check_goal_in_limits(where, self.robot, self.goal_q)
        if self.cameras is not None:
            if len(self.cameras) != 2:
                raise DrakeIbvsError(
                    f"{where}: give exactly two cameras (left, right), or null for the default "
                    f"rig, got {len(self.cameras)}."
                )
            for i, camera in enumerate(self.cameras):
                camera.validate(f"{where}: cameras[{i}]")
        if self.jacobian not in JACOBIANS:
            raise DrakeIbvsError(
                f"{where}: jacobian must be one of {JACOBIANS}, got {self.jacobian!r}."
            )
        if not (np.isfinite(self.camera_period) and self.camera_period > 0):
            raise DrakeIbvsError(f"{where}: camera_period must be > 0, got {self.camera_period}.")
        for part in (self.features, self.plant, self.exploration, self.estimator, self.planner,
                     self.simulation):  # fmt: skip
            part.validate(where)
        self.controller.validate(where, self.camera_period)
        for i, fault in enumerate(self.faults):
            try:
                fault.validate(num_points=len(LED_NAMES))
            except DrakeIbvsError as error:
                raise DrakeIbvsError(f"{where}: faults[{i}]: {error}") from None
        ratio = self.camera_period / self.plant.time_step
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise DrakeIbvsError(
                f"{where}: camera_period ({self.camera_period} s) must be an integer multiple "
                f"of plant.time_step ({self.plant.time_step} s)."
            )
        return self

    def true_jacobian_policy(self) -> str | None:
        """Where the ground-truth baseline takes J (``TrueImageJacobian``'s ``at``), or None."""
        return TRUE_JACOBIANS.get(self.jacobian)

    def replace(self, **changes: object) -> "Scenario":
        """A deep copy with top-level fields replaced (nested ones: ``dataclasses.replace``)."""
        copy = yaml_load_typed(schema=Scenario, data=dump_scenario(self))
        return dataclasses.replace(copy, **changes)

    def with_overrides(self, overrides: str | dict | None) -> "Scenario":
        """A validated copy with ``overrides`` applied: YAML text (``{controller: {gain: 2}}``)
        or a dict of the same shape, loaded with this scenario as the defaults.

        Raises:
            DrakeIbvsError: an unknown key or a bad value, named.
        """
        if overrides is None or overrides == {} or (isinstance(overrides, str) and
                                                    not overrides.strip()):  # fmt: skip
            text = "{}"
        else:
            text = json.dumps(overrides) if isinstance(overrides, dict) else overrides
        copy = _load_text(text, f"overrides of scenario {self.name!r}", defaults=self)
        return copy.validate()


def _check_goal_in_limits(where: str, robot: str, goal_q: list[float]) -> None:
    """Refuse a goal_q the arm cannot take: a joint outside its limits at every whole turn.

    The goal is the task; the simulated PUMA moves past its limits (the paper's start is past
    joint 5's), a real one does not, and a run that reached such a goal would be a success no
    arm can repeat (docs/design.md §3, "Joint limits and singular goals").
    """
    arm = ARMS[robot]
    outside = arm.joints_outside_limits(goal_q)
    if not outside:
        return
    joints = ", ".join(
        f"joint {j + 1} at {np.degrees(goal_q[j]):.1f} deg (limits "
        f"[{np.degrees(arm.joint_limits[j][0]):.0f}, {np.degrees(arm.joint_limits[j][1]):.0f}] "
        "deg)"
        for j in outside
    )
    raise DrakeIbvsError(
        f"{where}: goal_q puts {joints}, outside at every whole turn: the {robot} cannot take "
        "the goal pose. Give a goal_q with every joint inside its limits (models/README.md)."
    )


def _load_text(text: str, label: str, defaults: Scenario | None = None) -> Scenario:
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults or Scenario())
    except Exception as error:  # yaml_load_typed raises RuntimeError / TypeError / yaml errors
        message = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
        raise DrakeIbvsError(
            f"{label}: {message} (check the keys against drake_ibvs.diagram.scenario.Scenario; "
            "unknown keys are not allowed)"
        ) from error


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = files("drake_ibvs.diagram").joinpath("scenarios")
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _resolve(name_or_path: str | Path) -> tuple[str, str]:
    """(text, label) of a built-in scenario name or a YAML file path."""
    name = str(name_or_path)
    builtin = files("drake_ibvs.diagram").joinpath("scenarios", f"{name}.yaml")
    if "/" not in name and not name.endswith((".yaml", ".yml")) and builtin.is_file():
        return builtin.read_text(), name
    path = Path(name)
    if not path.is_file():
        raise DrakeIbvsError(
            f"scenario {name!r} is neither a built-in scenario ({', '.join(builtin_scenarios())})"
            " nor a YAML file that exists."
        )
    try:
        return path.read_text(), str(path)
    except (OSError, UnicodeDecodeError) as error:
        raise DrakeIbvsError(f"scenario {name!r} cannot be read: {error}") from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario: a built-in name (``"paper-case1"``) or a YAML path.

    Raises:
        DrakeIbvsError: unknown name, missing or empty file, bad YAML, an unknown key or a
            bad value.
    """
    text, label = _resolve(name_or_path)
    if not text.strip() or all(
        not line.strip() or line.lstrip().startswith("#") for line in text.splitlines()
    ):
        raise DrakeIbvsError(
            f"scenario {label}: the file is empty; a scenario needs at least initial_q and "
            "goal_q (see drake_ibvs/diagram/scenarios/paper-case1.yaml)."
        )
    scenario = _load_text(text, f"scenario {label}")
    if not scenario.name:
        scenario.name = Path(label).stem
    return scenario.validate()


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (loads back with :func:`load_scenario`)."""
    return yaml_dump_typed(scenario)
