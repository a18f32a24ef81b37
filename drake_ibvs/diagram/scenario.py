"""Scenarios: the YAML description of one simulated servoing task, as typed dataclasses.

A scenario is loaded with :func:`pydrake.common.yaml.yaml_load_typed` into :class:`Scenario`
(unknown keys are an error; missing keys keep the dataclass defaults). The built-in scenarios
ship inside the package (``drake_ibvs/diagram/scenarios/*.yaml``) and are found by name:
``load_scenario("paper-case1")``; anything else is read as a file path.

What the diagram uses the fields for is documented on each dataclass. Two choices are worth
stating here:

* **Goal image** (the task specification, as in the paper): the goal image is computed once, at
  build time, with the *true* model at ``goal_q`` — the pinhole projection of the LED centres
  (no noise, no rounding) for projected features, or the features extracted from the images
  rendered at ``goal_q`` for rendered features (so that both share the extractor's biases).
  Nothing else of the true model reaches the planner, the estimator or the controller.
* **Calibration correspondences for F** (``planner.exploration_views_as``): the planner records
  the stereo views taken during the exploratory joint motions (2 N views of the M LEDs) and
  uses them, with the initial and the goal image, as point correspondences for the fundamental
  matrix (and, as ``extra_poses``, the ``planner.max_extra_poses`` most distinct of them to fix
  the plane at infinity). No other scene points are
  used: with N = 6 joints and M = 5 LEDs that is up to (12 + 2) x 5 = 70 correspondences (the
  paper used 31 gripper points).

(No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the dataclass field
types at run time.)
"""

import dataclasses
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "CameraConfig",
    "ControllerConfig",
    "EstimatorConfig",
    "ExplorationConfig",
    "FEATURE_SOURCES",
    "FeatureConfig",
    "PlannerConfig",
    "PlantConfig",
    "Scenario",
    "SimulationConfig",
    "builtin_scenarios",
    "dump_scenario",
    "load_scenario",
]

FEATURE_SOURCES = ("projected", "rendered")
RENDERERS = ("vtk", "gl")
#: The ground-truth Jacobian baselines and where each takes J (``TrueImageJacobian``'s ``at``).
TRUE_JACOBIANS = {"true": "current", "true-desired": "desired", "true-mean": "mean"}
_JACOBIANS = ("broyden", "rls", *TRUE_JACOBIANS)
_REFERENCES = ("planned", "direct")
_EXPLORATION_USES = ("extra_poses", "calibration")


@dataclass
class CameraConfig:
    """One fixed pinhole camera (ground truth for the simulator only).

    Frame C as Drake's ``RgbdSensor``: z forward, x right, y down; the optical axis through the
    image centre (principal point ((width - 1) / 2, (height - 1) / 2), pixel-centre convention).

    Attributes:
        name: "left" or "right" (the first camera is the left one).
        width, height: image size (px).
        focal_length_px: fx = fy (px).
        xyz: camera origin in the world (m).
        rpy: orientation of C in the world, Drake ``RollPitchYaw`` (rad).
    """

    name: str = ""
    width: int = 300
    height: int = 300
    focal_length_px: float = 700.0
    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class FeatureConfig:
    """The feature source (``ProjectedStereoFeatures`` or rendered images + extractor).

    Attributes:
        source: "projected" (the paper's pinhole model) or "rendered" (two ``RgbdSensor`` s
            and colour-blob extraction).
        renderer: the render engine of rendered features: "vtk" (``RenderEngineVtk``, runs
            headless) or "gl" (``RenderEngineGl``, about twice as fast on a software OpenGL,
            but needs an X display; ``xvfb-run`` gives one to a headless machine).
        noise_px: bound a of the uniform noise U[-a, a] (px; projected only; the paper: 3).
        seed: noise seed (projected only).
        respect_image_bounds: points outside the image are not measured (real cameras); False
            is the paper's simulation convention (projected only).
        round_to_pixels: round to integer pixels (projected only; the paper: yes).
    """

    source: str = "projected"
    renderer: str = "vtk"
    noise_px: float = 3.0
    seed: int = 0
    respect_image_bounds: bool = True
    round_to_pixels: bool = True


@dataclass
class PlantConfig:
    """The simulated arm and its joint servo.

    The servo integrates the commanded joint velocity into a desired state [q_d, q_dot_d]
    (``DiscreteTimeIntegrator`` at the plant step, started at ``initial_q``) that Drake's
    ``InverseDynamicsController`` tracks (computed torque: kp = wn^2, kd = 2 zeta wn, ki = 0).

    Attributes:
        time_step: discrete ``MultibodyPlant`` step (s).
        servo_natural_frequency: wn (rad/s) of the tracking error dynamics.
        servo_damping_ratio: zeta.
    """

    time_step: float = 0.002
    servo_natural_frequency: float = 30.0
    servo_damping_ratio: float = 1.0


@dataclass
class ControllerConfig:
    """``IbvsController`` settings (eq. 12).

    The defaults are the paper scenarios' servo: the ideal joint-velocity loop of eq. 12 with
    no limits, at the gain that reproduces Figs. 7a and 8a (the paper gives neither), lowered
    near the goal, where the pixel noise sets the final joint error.

    Attributes:
        gain: lambda (1/s); lambda * camera_period < 1. With ``gain_at_goal``, the gain far
            from the goal.
        gain_at_goal: lambda at zero image error (1/s), same bound; 0 for a constant gain
            (``drake_ibvs.control.ibvs_law.GainSchedule``).
        gain_error_scale_px: the RMS image error (pixels) over which the gain rises from
            ``gain_at_goal`` to ``gain`` (63 % of the way at this error).
        feedforward: add J^+ ds*/dt.
        max_joint_velocity: per-joint limits (rad/s), uniform scaling; one value for all
            joints; [] for none (e.g. PUMA-like: [1, 1, 1, 2, 2, 2]).
        damping: mu (px/rad) of the damped least-squares pseudo-inverse.
    """

    gain: float = 3.75
    gain_at_goal: float = 2.0
    gain_error_scale_px: float = 10.0
    feedforward: bool = True
    max_joint_velocity: list[float] = field(default_factory=list)
    damping: float = 1.0


@dataclass
class ExplorationConfig:
    """The out-and-back single-joint motions that give the initial Jacobian and the views.

    Attributes:
        amplitude_rad: a, the displacement of each move (rad); each move lasts one camera
            period, so the command is a / camera_period.
        reexplore_tracking_error_px: with the planned reference and an estimated J, run the
            moves again when the RMS of s - s*(t) exceeds this (pixels); 0 = never
            (``drake_ibvs.control.Reexploration``).
        max_reexplorations: at most this many per run.
        reexplore_interval_s: the servo runs at least this long between two (s).
    """

    amplitude_rad: float = 0.1
    reexplore_tracking_error_px: float = 25.0
    max_reexplorations: int = 2
    reexplore_interval_s: float = 2.0


@dataclass
class EstimatorConfig:
    """``BroydenJacobianEstimator`` settings (``Scenario.jacobian`` picks the method; ignored
    with the true Jacobian).

    Attributes:
        forgetting: rho in (0, 1] (rls).
        initial_covariance: P_0 = p I (rls, and the initial fit).
        min_joint_step: no update while |dq| < this (rad).
        broyden_step: alpha in (0, 1] (broyden).
        initial_fit: fit the first J to the exploratory moves by least squares (both methods;
            ``BroydenJacobianEstimator``, "Initial fit"); false: the method's own update from
            J = 0 (the paper's; with a partial Broyden step the first J is then short of the
            finite differences, see the paper scenarios' YAML).
    """

    forgetting: float = 0.95
    initial_covariance: float = 1e6
    min_joint_step: float = 1e-4
    broyden_step: float = 1.0
    initial_fit: bool = False


@dataclass
class PlannerConfig:
    """``ImageTrajectoryPlanner`` settings.

    The planner plans once, one camera period after the exploration ends (its image then shows
    the arm back at the start).

    Attributes:
        reference: "planned" (the paper's method) or "direct" (s* = goal image, plain IBVS).
        views: n, the number of intermediate views.
        method: the projective-motion estimator ("bundle", "linear", ...; "" = the default).
        knot_index: the LED that moves on the straight line.
        exploration_views_as: "extra_poses" (for F and the plane at infinity) or
            "calibration" (for F only).
        max_extra_poses: with "extra_poses", how many of the most distinct views also fix the
            plane at infinity (the others serve F only); 0 = all of them.
        peak_feature_speed: v_peak (px/s) of the trajectory-duration rule.
        min_duration: minimum trajectory duration (s).
        duration: a fixed trajectory duration (s); 0 = use the rule.
    """

    reference: str = "planned"
    views: int = 6
    method: str = ""
    knot_index: int = 0
    exploration_views_as: str = "extra_poses"
    max_extra_poses: int = 6
    peak_feature_speed: float = 40.0
    min_duration: float = 5.0
    duration: float = 0.0


@dataclass
class SimulationConfig:
    """Run length and stop conditions.

    The run stops early when a feature leaves the image (failure, unless the image bounds are
    ignored) or when converged: the RMS image error |s - s_goal| is below
    ``convergence_tolerance_px`` and every joint speed below ``convergence_joint_speed`` for
    ``convergence_hold_time``.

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


@dataclass
class Scenario:
    """One servoing task.

    Attributes:
        name: short name.
        description: one line.
        initial_q: initial joint angles (rad).
        goal_q: joint angles at which the goal image is taken (rad).
        camera_period: the camera / controller sample period (s; the paper: 0.1).
        cameras: left and right camera; empty = ``drake_ibvs.diagram.robot.DEFAULT_CAMERAS``.
        jacobian: "rls" (least squares with forgetting factor, the paper's choice), "broyden"
            (on-line estimates from the exploration on) or a ground-truth baseline
            (``TrueImageJacobian``): "true" (J at the current q), "true-desired" (J at goal_q,
            constant: conventional IBVS) or "true-mean" (their mean).
    """

    name: str = ""
    description: str = ""
    initial_q: list[float] = field(default_factory=lambda: [0.0] * 6)
    goal_q: list[float] = field(default_factory=lambda: [0.0] * 6)
    camera_period: float = 0.1
    cameras: list[CameraConfig] = field(default_factory=list)
    jacobian: str = "rls"
    features: FeatureConfig = field(default_factory=FeatureConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)

    def validate(self) -> "Scenario":
        """Check the values; raise :class:`DrakeIbvsError` naming the bad field. Returns self."""
        for key in ("initial_q", "goal_q"):
            q = np.asarray(getattr(self, key), dtype=float)
            if q.shape != (6,) or not np.all(np.isfinite(q)):
                raise DrakeIbvsError(
                    f"scenario {self.name!r}: {key} must be 6 finite angles (rad)."
                )
        if len(self.cameras) not in (0, 2):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: give exactly two cameras (left, right) or none (the "
                f"default rig), got {len(self.cameras)}."
            )
        choices = (
            ("jacobian", self.jacobian, _JACOBIANS),
            ("features.source", self.features.source, FEATURE_SOURCES),
            ("features.renderer", self.features.renderer, RENDERERS),
            ("planner.reference", self.planner.reference, _REFERENCES),
            ("planner.exploration_views_as", self.planner.exploration_views_as, _EXPLORATION_USES),
        )
        if self.planner.max_extra_poses < 0:
            raise DrakeIbvsError(
                f"scenario {self.name!r}: planner.max_extra_poses must be >= 0 (0 = all), got "
                f"{self.planner.max_extra_poses}."
            )
        for key, value, allowed in choices:
            if value not in allowed:
                raise DrakeIbvsError(
                    f"scenario {self.name!r}: {key} must be one of {allowed}, got {value!r}."
                )
        positive = (
            ("camera_period", self.camera_period),
            ("plant.time_step", self.plant.time_step),
            ("plant.servo_natural_frequency", self.plant.servo_natural_frequency),
            ("plant.servo_damping_ratio", self.plant.servo_damping_ratio),
            ("simulation.duration", self.simulation.duration),
            ("simulation.convergence_tolerance_px", self.simulation.convergence_tolerance_px),
            ("simulation.convergence_joint_speed", self.simulation.convergence_joint_speed),
            ("exploration.amplitude_rad", self.exploration.amplitude_rad),
        )
        for key, value in positive:
            if not (np.isfinite(value) and value > 0):
                raise DrakeIbvsError(f"scenario {self.name!r}: {key} must be > 0, got {value}.")
        hold = self.simulation.convergence_hold_time
        if not (np.isfinite(hold) and hold >= 0):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: simulation.convergence_hold_time must be >= 0 (s), "
                f"got {hold}."
            )
        ex = self.exploration
        threshold = ex.reexplore_tracking_error_px
        if not (np.isfinite(threshold) and threshold >= 0):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: exploration.reexplore_tracking_error_px must be >= 0 "
                f"(pixels; 0 = never), got {ex.reexplore_tracking_error_px}."
            )
        if ex.max_reexplorations < 1:
            raise DrakeIbvsError(
                f"scenario {self.name!r}: exploration.max_reexplorations must be >= 1, got "
                f"{ex.max_reexplorations}."
            )
        if not (np.isfinite(ex.reexplore_interval_s) and ex.reexplore_interval_s >= 0):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: exploration.reexplore_interval_s must be >= 0 (s), got "
                f"{ex.reexplore_interval_s}."
            )
        limits = np.asarray(self.controller.max_joint_velocity, dtype=float)
        if limits.size not in (0, 1, 6) or not np.all(np.isfinite(limits) & (limits > 0)):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: controller.max_joint_velocity must be 6 positive "
                f"limits (rad/s), one for all joints, or [] for none, got "
                f"{self.controller.max_joint_velocity}."
            )
        gains = [("gain", self.controller.gain)]
        if self.controller.gain_at_goal != 0:
            gains.append(("gain_at_goal", self.controller.gain_at_goal))
        for key, value in gains:
            if not (np.isfinite(value) and value > 0):
                raise DrakeIbvsError(
                    f"scenario {self.name!r}: controller.{key} must be > 0 (1/s)"
                    + (" or 0 for a constant gain" if key == "gain_at_goal" else "")
                    + f", got {value}."
                )
            if value * self.camera_period >= 1.0:
                raise DrakeIbvsError(
                    f"scenario {self.name!r}: controller.{key} * camera_period must be < 1 "
                    f"(eq. 12), got {value} * {self.camera_period}; use a gain below "
                    f"{1.0 / self.camera_period:g} 1/s."
                )
        scale = self.controller.gain_error_scale_px
        if not (np.isfinite(scale) and scale > 0):
            raise DrakeIbvsError(
                f"scenario {self.name!r}: controller.gain_error_scale_px must be > 0 (pixels), "
                f"got {scale}."
            )
        ratio = self.camera_period / self.plant.time_step
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise DrakeIbvsError(
                f"scenario {self.name!r}: camera_period ({self.camera_period} s) must be an "
                f"integer multiple of plant.time_step ({self.plant.time_step} s)."
            )
        if self.features.source == "rendered" and not self.features.respect_image_bounds:
            raise DrakeIbvsError(
                "rendered features cannot be measured outside the image; "
                "--ignore-image-bounds (features.respect_image_bounds: false) needs projected "
                "features."
            )
        return self

    def replace(self, **changes: object) -> "Scenario":
        """A deep copy with top-level fields replaced (nested ones: ``dataclasses.replace``)."""
        copy = yaml_load_typed(schema=Scenario, data=dump_scenario(self))
        return dataclasses.replace(copy, **changes)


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
    return path.read_text(), str(path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario: a built-in name (``"paper-case1"``) or a YAML path.

    Raises:
        DrakeIbvsError: unknown name, missing file, bad YAML, an unknown key or a bad value.
    """
    text, label = _resolve(name_or_path)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except Exception as error:  # yaml_load_typed raises RuntimeError / TypeError / yaml errors
        message = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
        raise DrakeIbvsError(
            f"scenario {label}: {message} (check the keys against "
            "drake_ibvs.diagram.scenario.Scenario; unknown keys are not allowed)"
        ) from error
    if not scenario.name:
        scenario.name = Path(label).stem
    return scenario.validate()


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (loads back with :func:`load_scenario`)."""
    return yaml_dump_typed(scenario)
