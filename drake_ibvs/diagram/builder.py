"""The closed loop: a station and a visual servo, wired in one place (docs/design.md §3).

::

    Station (plant + joint servo + cameras + feature source; ground truth)
      features, joint_positions [, true_jacobian] --> VisualServo --> joint_velocity_command
      joint_velocity_command --> Station

Ground truth crosses only as the goal image (the task specification, computed once) and, for
the labelled baselines, the station's ``true_jacobian``. Exported outputs (named):
``features`` (4M), ``visibility`` (2M), ``reference`` and ``reference_rate`` (4M),
``jacobian`` (4M * 6), ``joint_velocity_command`` (6), ``joint_positions`` (6),
``desired_joint_positions`` (6), ``plant_state`` (12), ``body_poses`` (abstract), and with
rendered features ``left_image`` and ``right_image``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from drake_ibvs.diagram.logging import add_loggers
from drake_ibvs.diagram.meshcat_drawing import draw_cameras, draw_points
from drake_ibvs.diagram.scenario import Scenario
from drake_ibvs.diagram.visual_servo import VisualServo, make_visual_servo
from drake_ibvs.station import Station, make_station
from drake_ibvs.station.feature_source import check_initial_view, goal_features
from drake_ibvs.station.robot import LED_COLORS, FramePositions
from drake_ibvs.systems.fault_injector import FaultInjector

__all__ = ["DiagramHandles", "build_diagram"]


@dataclasses.dataclass
class DiagramHandles:
    """The parts of a built loop that a caller or an analysis needs.

    Attributes:
        scenario: the validated scenario.
        station: the simulated work cell (ground truth: plant, robot, true cameras, ...).
        servo: the visual servo (planner, estimator, controller).
        loggers: ``VectorLogSink`` s at the camera period: "features" (4M), "reference" (4M),
            "q" (6).
        goal_features: (4M,) the goal image given to the servo.
        meshcat: the ``Meshcat`` drawn into, or None.
    """

    scenario: Scenario
    station: Station
    servo: VisualServo
    loggers: dict[str, VectorLogSink]
    goal_features: np.ndarray
    meshcat: Meshcat | None = None

    plant = property(lambda self: self.station.plant)
    robot = property(lambda self: self.station.robot)
    cameras = property(lambda self: self.station.cameras)
    features = property(lambda self: self.station.feature_source)
    sensors = property(lambda self: self.station.sensors)
    visualizer = property(lambda self: self.station.visualizer)
    planner = property(lambda self: self.servo.planner)
    controller = property(lambda self: self.servo.controller)
    jacobian = property(lambda self: self.servo.estimator or self.station.true_jacobian)
    num_points = property(lambda self: self.station.num_points)
    initial_q = property(lambda self: np.asarray(self.scenario.initial_q, dtype=float))
    goal_q = property(lambda self: np.asarray(self.scenario.goal_q, dtype=float))


def build_diagram(
    scenario: Scenario, meshcat: Meshcat | None = None
) -> tuple[Diagram, DiagramHandles]:
    """The closed loop of ``scenario``; its default context starts at ``initial_q`` at rest.

    Raises:
        DrakeIbvsError: a bad scenario, or a goal LED not in view.
    """
    sc = scenario.validate()
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(sc, meshcat))
    check_initial_view(station, sc.initial_q, sc.name)
    goal = goal_features(station, sc.goal_q, sc.features, sc.camera_period, sc.name)
    servo = builder.AddSystem(make_visual_servo(sc, goal))
    out = {name: station.GetOutputPort(name) for name in _station_outputs(station)}
    if sc.faults:
        out.update(_add_faults(builder, sc, station, servo, out))
    builder.Connect(out["features"], servo.GetInputPort("features"))
    builder.Connect(out["joint_positions"], servo.GetInputPort("joint_positions"))
    if servo.estimator is None:
        builder.Connect(out["true_jacobian"], servo.GetInputPort("jacobian"))
    command = servo.GetOutputPort("joint_velocity_command")
    builder.Connect(command, station.GetInputPort("joint_velocity_command"))
    reference = servo.GetOutputPort("reference")
    loggers = add_loggers(
        builder,
        {"features": out["features"], "reference": reference, "q": out["joint_positions"]},
        sc.camera_period,
    )
    out.pop("true_jacobian", None)
    for name in ("reference", "reference_rate", "jacobian", "joint_velocity_command"):
        out[name] = servo.GetOutputPort(name)
    for name, port in out.items():
        builder.ExportOutput(port, name)
    if meshcat is not None:
        draw_cameras(meshcat, station.cameras)
        goal_leds = FramePositions(station.plant, station.robot).positions(
            sc.goal_q, station.robot.led_frames
        )
        draw_points(meshcat, "drake_ibvs/goal_leds", goal_leds, LED_COLORS, alpha=0.35)
    diagram = builder.Build()
    diagram.set_name(f"ibvs_{sc.name or 'scenario'}")
    return diagram, DiagramHandles(sc, station, servo, loggers, goal, meshcat)


def _add_faults(builder, sc: Scenario, station: Station, servo: VisualServo, out: dict) -> dict:
    """A ``FaultInjector`` between the station's features and the servo; returns the faulted
    ``features`` and ``visibility`` ports."""
    injector = builder.AddNamedSystem(
        "faults",
        FaultInjector(station.num_points, sc.faults, sc.camera_period, seed=sc.features.seed),
    )
    for name in ("features", "visibility"):
        builder.Connect(out[name], injector.GetInputPort(name))
    builder.Connect(servo.GetOutputPort("plan_timing"), injector.GetInputPort("plan_timing"))
    for name in ("fresh", "estimator_reset"):
        builder.Connect(injector.GetOutputPort(name), servo.GetInputPort(name))
    return {name: injector.GetOutputPort(name) for name in ("features", "visibility")}


def _station_outputs(station: Station) -> list[str]:
    return [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
