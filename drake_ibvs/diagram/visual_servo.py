"""The visual servo: the planner, the image-Jacobian estimator and the IBVS controller (with
re-exploration), as one reusable ``Diagram`` that sees pixels and joint readings only.

::

    features --> ImageTrajectoryPlanner (plans once, from pixels) --> s*(t), ds*/dt
    features, joint_positions --> BroydenJacobianEstimator --> J   (or the ``jacobian`` input)
    features, s*, ds*/dt, J --> IbvsController (exploration first) --> joint_velocity_command
    IbvsController --reexploring--> planner (holds s*), estimator (refits J)

Inputs: ``features`` (4M) px (NaN where a point is not seen), ``joint_positions`` (6) rad,
optionally ``fresh`` (1: 0 while a camera delivers no new frame) and ``estimator_reset`` (1),
and, when J comes from outside (the labelled ground-truth baselines), ``jacobian`` (4M * 6).
Outputs: ``joint_velocity_command`` (6) rad/s; ``reference``, ``reference_rate`` (4M),
``jacobian`` (4M * 6), ``plan_timing`` (2) and the controller's ``waiting``, ``singular``,
``joint_limit`` and ``limited_joints`` (6) flags, for logging and the run's status. It never
sees a plant: wire it to a simulated station (:mod:`drake_ibvs.station`) or to real cameras
and an arm's velocity interface.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import PassThrough

from drake_ibvs.control.exploration import ExplorationSchedule, Reexploration
from drake_ibvs.control.modes import ESTIMATOR_METHODS, JACOBIANS
from drake_ibvs.diagram.servo_config import (
    ControllerConfig,
    EstimatorConfig,
    ExplorationConfig,
    PlannerConfig,
)
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import arm_named
from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator
from drake_ibvs.systems.ibvs_controller import IbvsController
from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner

__all__ = ["VisualServo", "make_visual_servo"]


class VisualServo(Diagram):
    """The visual servo of the module docstring.

    Args:
        goal_features: (4M,) the goal image, px.
        camera_period: the camera and controller period (s).
        jacobian: "broyden" or "rls" (estimated on line), or a true-Jacobian name, for which
            J comes in on the ``jacobian`` input port.
        planner, estimator, controller, exploration: the settings (``servo_config``).
        calibration: (2, N, 2) px, further correspondences for F, or None.
        num_joints: N.
        joint_limits: (N, 2) rad, the arm's joint limits (its interface data, not ground
            truth), kept when ``controller.respect_joint_limits``.
        image_sizes: ((width, height), (width, height)) px of the left and right images (the
            cameras' interface data), or None; a re-exploration after a stall then moves the
            joints the way that keeps the LEDs inside them (``IbvsController``).

    Attributes (for tests and analysis): ``planner``, ``estimator`` (or None), ``controller``.
    """

    def __init__(
        self,
        goal_features: np.ndarray,
        *,
        camera_period: float,
        jacobian: str = "broyden",
        planner: PlannerConfig | None = None,
        estimator: EstimatorConfig | None = None,
        controller: ControllerConfig | None = None,
        exploration: ExplorationConfig | None = None,
        calibration: np.ndarray | None = None,
        num_joints: int = 6,
        joint_limits: np.ndarray | None = None,
        image_sizes: tuple[tuple[float, float], tuple[float, float]] | None = None,
    ) -> None:
        super().__init__()
        if jacobian not in JACOBIANS:
            raise DrakeIbvsError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}.")
        planner = planner or PlannerConfig()
        estimator = estimator or EstimatorConfig()
        controller = controller or ControllerConfig()
        exploration = exploration or ExplorationConfig()
        goal = np.asarray(goal_features, dtype=float).reshape(-1)
        if goal.size % 4:
            raise DrakeIbvsError(f"goal_features must have 4M entries, got {goal.size}.")
        m, n, period = goal.size // 4, int(num_joints), float(camera_period)
        schedule = ExplorationSchedule(exploration.amplitude_rad, period, n)
        builder = DiagramBuilder()
        self.planner = builder.AddNamedSystem(
            "planner",
            ImageTrajectoryPlanner(
                m,
                goal,
                calibration=calibration,
                plan_time=schedule.duration + period,
                period=period,
                views=planner.views,
                knot_index=planner.knot_index,
                method=planner.method,
                use_exploration_views=True,
                exploration_views_as=planner.exploration_views_as,
                max_extra_poses=planner.max_extra_poses,
                peak_feature_speed=planner.peak_feature_speed,
                min_duration=planner.min_duration,
                duration=planner.duration,
                reference=planner.reference,
                pace=planner.tracking_pace(),
            ),
        )
        self.estimator = None
        if jacobian in ESTIMATOR_METHODS:
            self.estimator = builder.AddNamedSystem(
                "jacobian_estimator",
                BroydenJacobianEstimator(
                    m,
                    n,
                    method=jacobian,
                    forgetting=estimator.forgetting,
                    period=period,
                    initial_covariance=estimator.initial_covariance,
                    min_joint_step=estimator.min_joint_step,
                    broyden_step=estimator.broyden_step,
                    initial_fit_steps=schedule.num_moves if estimator.initial_fit else 0,
                    q_delay_periods=1,  # the feature sources output the previous sample
                    refit_steps=schedule.num_moves,
                    innovation_gate=estimator.innovation_gate,
                    innovation_floor_px=estimator.innovation_floor_px,
                    min_image_step_px=estimator.min_image_step_px,
                    exploration_end=schedule.duration + period,
                ),
            )
            jacobian_port = self.estimator.GetOutputPort("jacobian")
        else:  # J from outside: passed through, so that the ``jacobian`` output always exists
            external = builder.AddNamedSystem("jacobian_input", PassThrough(4 * m * n))
            builder.ExportInput(external.get_input_port(), "jacobian")
            jacobian_port = external.get_output_port()
        reexploration = None
        threshold = exploration.reexplore_tracking_error_px
        # Learnt again from zero, RLS is a least-squares fit of the moves, which leaves the
        # arm as short as before: the stall test serves Broyden only (ExplorationConfig).
        stall = exploration.reexplore_stall_error_px if jacobian == "broyden" else None
        if (threshold, stall) != (None, None) and planner.reference == "planned" and self.estimator:
            reexploration = Reexploration(
                threshold,
                exploration.max_reexplorations,
                exploration.reexplore_interval_s,
                stall,
                exploration.reexplore_stall_time_s,
            )
        self.controller = builder.AddNamedSystem(
            "controller",
            IbvsController(
                m,
                gain=controller.gain,
                period=period,
                feedforward=controller.feedforward,
                max_joint_velocity=controller.max_joint_velocity,
                exploration=schedule,
                damping=controller.damping,
                num_joints=n,
                gain_at_goal=controller.gain_at_goal,
                gain_error_scale_px=controller.gain_error_scale_px,
                reexploration=reexploration,
                min_points_per_camera=controller.min_points_per_camera,
                max_stale_periods=controller.max_stale_periods,
                joint_limits=joint_limits if controller.respect_joint_limits else None,
                joint_limit_margin=controller.joint_limit_margin,
                singular_threshold=controller.singular_threshold,
                image_sizes=image_sizes,
            ),
        )
        builder.Connect(jacobian_port, self.controller.GetInputPort("jacobian"))
        # s*(t) stands still while the controller re-explores or waits for the features.
        builder.Connect(
            self.controller.GetOutputPort("hold_reference"), self.planner.GetInputPort("hold")
        )
        if self.estimator is not None:  # the estimator refits J to every exploration run
            builder.Connect(
                self.controller.GetOutputPort("reexploring"),
                self.estimator.GetInputPort("reexploring"),
            )
        for name in ("reference", "reference_rate"):
            builder.Connect(self.planner.GetOutputPort(name), self.controller.GetInputPort(name))
        self._export_inputs(builder)
        outputs = {
            "joint_velocity_command": self.controller.GetOutputPort("joint_velocity_command"),
            "reference": self.planner.GetOutputPort("reference"),
            "reference_rate": self.planner.GetOutputPort("reference_rate"),
            "jacobian": jacobian_port,
            "plan_timing": self.planner.GetOutputPort("plan_timing"),
        }
        for name in ("waiting", "singular", "joint_limit", "limited_joints"):
            outputs[name] = self.controller.GetOutputPort(name)
        for name, port in outputs.items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)
        self.set_name("visual_servo")

    def _export_inputs(self, builder: DiagramBuilder) -> None:
        """One diagram input per name, fanned out to every subsystem that reads it. ``fresh``
        and ``estimator_reset`` are optional (unconnected: every frame new, no reset): a
        camera driver or a fault injector gives them."""
        systems = [self.planner, self.controller] + ([self.estimator] if self.estimator else [])
        names = {"q": "joint_positions", "reset": "estimator_reset"}
        sinks: dict[str, list] = {}
        for system in systems:
            for i in range(system.num_input_ports()):
                port = system.get_input_port(i)
                name = names.get(port.get_name(), port.get_name())
                if name in ("features", "joint_positions", "fresh", "estimator_reset"):
                    sinks.setdefault(name, []).append(port)
        for name in ("features", "joint_positions", "fresh", "estimator_reset"):
            exported = builder.ExportInput(sinks[name][0], name)
            for port in sinks[name][1:]:
                builder.ConnectInput(exported, port)


def make_visual_servo(scenario, goal_features: np.ndarray) -> VisualServo:
    """The visual servo of a :class:`~drake_ibvs.diagram.scenario.Scenario` for a goal image."""
    return VisualServo(
        goal_features,
        camera_period=scenario.camera_period,
        jacobian=scenario.jacobian,
        planner=scenario.planner,
        estimator=scenario.estimator,
        controller=scenario.controller,
        exploration=scenario.exploration,
        joint_limits=np.asarray(arm_named(scenario.robot).joint_limits, dtype=float),
        image_sizes=tuple((camera.width, camera.height) for camera in scenario.cameras),
    )
