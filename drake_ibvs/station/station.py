"""The station: the arm plant with its joint servo, two fixed cameras and the feature source,
as one ``Diagram`` whose exported ports are all a visual servo may use.

Exported ports (named):

* input ``joint_velocity_command`` (6) rad/s;
* outputs ``features`` (4M) pixels (NaN where not seen), ``visibility`` (2M),
  ``joint_positions`` (6) rad (the encoders);
* ground truth, for loggers, metrics and the labelled baselines only:
  ``desired_joint_positions`` (6), ``plant_state`` (12), ``body_poses`` (abstract),
  ``true_jacobian`` (4M * 6, when asked for), ``left_image`` / ``right_image`` (rendered
  features).

As Drake's hardware-station examples do, the scenario is data and the caller adds its
controller to these ports (:func:`drake_ibvs.diagram.builder.build_diagram`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import arm_named
from drake_ibvs.station.cameras import PinholeCameraConfig, rig_cameras
from drake_ibvs.station.config import FeatureConfig, PlantConfig
from drake_ibvs.station.feature_source import add_feature_source
from drake_ibvs.station.joint_servo import add_joint_servo
from drake_ibvs.station.robot import add_robot
from drake_ibvs.systems.true_image_jacobian import TrueImageJacobian

__all__ = ["Station", "make_station"]


class Station(Diagram):
    """The simulated work cell (module docstring); its subsystems are attributes for the
    metrics, the monitor and the tests: ``plant``, ``scene_graph``, ``robot``, ``cameras``
    (true ``PinholeCamera`` s), ``feature_source``, ``sensors`` (or None), ``true_jacobian``
    (or None), ``visualizer`` (or None)."""

    def __init__(
        self,
        *,
        robot: str,
        initial_q: Sequence[float],
        camera_period: float,
        cameras: list[PinholeCameraConfig] | None,
        features: FeatureConfig,
        plant: PlantConfig,
        true_jacobian: str | None = None,
        goal_q: Sequence[float] | None = None,
        meshcat: Meshcat | None = None,
    ) -> None:
        super().__init__()
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, plant.time_step)
        self.plant.set_name("plant")
        self.scene_graph.set_name("scene_graph")
        self.robot = add_robot(self.plant, arm_named(robot))
        self.plant.Finalize()
        n = self.plant.num_velocities(self.robot.arm)
        if self.plant.num_velocities() != n:
            raise DrakeIbvsError(
                f"the plant must have exactly the arm's {n} degrees of freedom (the joint servo "
                f"inverts its dynamics), got {self.plant.num_velocities()}."
            )
        self.plant.SetDefaultPositions(self.robot.arm, np.asarray(initial_q, dtype=float))
        self.cameras = rig_cameras(robot, cameras)

        arm_state = self.plant.get_state_output_port(self.robot.arm)
        encoders = builder.AddNamedSystem("encoders", Demultiplexer([n, n]))
        builder.Connect(arm_state, encoders.get_input_port())
        servo = add_joint_servo(builder, self.plant, self.robot, plant, initial_q)
        command = builder.ExportInput(servo.position_command, "joint_velocity_command")
        builder.ConnectInput(command, servo.velocity_command)

        self.feature_source, self.sensors = add_feature_source(
            builder, self.plant, self.scene_graph, self.robot, self.cameras, features,
            camera_period,
        )  # fmt: skip
        exported = {
            "features": self.feature_source.GetOutputPort("features"),
            "visibility": self.feature_source.GetOutputPort("visibility"),
            "joint_positions": encoders.get_output_port(0),
            "desired_joint_positions": servo.desired_positions,
            "plant_state": arm_state,
            "body_poses": self.plant.get_body_poses_output_port(),
        }
        for sensor, name in zip(self.sensors or (), ("left_image", "right_image"), strict=False):
            exported[name] = sensor.color_image_output_port()
        self.true_jacobian = None
        if true_jacobian is not None:
            self.true_jacobian = builder.AddNamedSystem(
                "true_jacobian",
                TrueImageJacobian(
                    self.plant, self.robot.arm, self.robot.led_frames, *self.cameras,
                    at=true_jacobian,
                    goal_q=None if goal_q is None else np.asarray(goal_q, dtype=float),
                ),
            )  # fmt: skip
            builder.Connect(
                exported["joint_positions"], self.true_jacobian.GetInputPort("joint_positions")
            )
            exported["true_jacobian"] = self.true_jacobian.GetOutputPort("jacobian")
        for name, port in exported.items():
            builder.ExportOutput(port, name)
        self.visualizer = None
        if meshcat is not None:
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                builder,
                self.scene_graph,
                meshcat,
                MeshcatVisualizerParams(publish_period=camera_period / 4),
            )
        builder.BuildInto(self)
        self.set_name("station")

    @property
    def num_points(self) -> int:
        """M, the number of LEDs."""
        return len(self.robot.led_frames)


def make_station(scenario, meshcat: Meshcat | None = None) -> Station:
    """The station of a :class:`drake_ibvs.diagram.scenario.Scenario` (its ground truth)."""
    return Station(
        robot=scenario.robot,
        initial_q=scenario.initial_q,
        camera_period=scenario.camera_period,
        cameras=scenario.cameras,
        features=scenario.features,
        plant=scenario.plant,
        true_jacobian=scenario.true_jacobian_policy(),
        goal_q=scenario.goal_q,
        meshcat=meshcat,
    )
