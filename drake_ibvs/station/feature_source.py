"""The station's cameras and feature source: projected pinhole features (the paper's camera
model) or rendered images and colour-blob extraction; and the goal image.

Ground truth appears here only because this *is* the simulated camera rig.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import RgbdSensor

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import Arm
from drake_ibvs.station.config import RENDERERS, FeatureConfig
from drake_ibvs.station.robot import LED_COLORS, FramePositions, RobotModel, add_robot
from drake_ibvs.systems.projected_stereo_features import ProjectedStereoFeatures
from drake_ibvs.systems.stereo_feature_extractor import StereoFeatureExtractor, make_rgbd_sensor
from drake_ibvs.vision.pinhole import PinholeCamera, stereo_measurement

__all__ = [
    "add_feature_source",
    "add_renderer",
    "check_initial_view",
    "goal_features",
    "led_offsets",
]

_RENDERER = "drake_ibvs"


def add_renderer(scene_graph: SceneGraph, renderer: str) -> str:
    """Add the render engine of rendered features to ``scene_graph``; return its name.

    Args:
        renderer: "vtk" (``RenderEngineVtk``) or "gl" (``RenderEngineGl``, needs an X display).

    Raises:
        DrakeIbvsError: an unknown renderer, or "gl" without a display it can open.
    """
    if renderer == "vtk":
        engine = MakeRenderEngineVtk(RenderEngineVtkParams())
    elif renderer == "gl":
        try:
            engine = MakeRenderEngineGl(RenderEngineGlParams())
        except RuntimeError as error:
            raise DrakeIbvsError(
                f"the gl renderer (RenderEngineGl) cannot start: {error} Run under an X display "
                "(on a headless machine: xvfb-run -a drake-ibvs simulate ...) or use the vtk "
                "renderer (--renderer vtk)."
            ) from None
    else:
        raise DrakeIbvsError(f"renderer must be one of {RENDERERS}, got {renderer!r}.")
    scene_graph.AddRenderer(_RENDERER, engine)
    return _RENDERER


def led_offsets(robot: RobotModel) -> tuple[int, np.ndarray]:
    """(body index, (M, 3) LED centres in that body's frame) of the gripper's LEDs."""
    bodies = {int(f.body().index()) for f in robot.led_frames}
    if len(bodies) != 1:
        raise DrakeIbvsError("every LED must be fixed to the same gripper body.")
    offsets = np.array([f.GetFixedPoseInBodyFrame().translation() for f in robot.led_frames])
    return bodies.pop(), offsets


def add_feature_source(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    robot: RobotModel,
    cameras: tuple[PinholeCamera, PinholeCamera],
    config: FeatureConfig,
    period: float,
) -> tuple[LeafSystem, tuple[RgbdSensor, RgbdSensor] | None]:
    """Add the feature source (named ``features``) and, for rendered features, the sensors.

    Returns:
        (the system with outputs ``features`` (4M) and ``visibility`` (2M), the two
        ``RgbdSensor`` s or None).
    """
    if config.source == "projected":
        body, offsets = led_offsets(robot)
        source = builder.AddNamedSystem(
            "features",
            ProjectedStereoFeatures(
                *cameras,
                body,
                offsets,
                noise_px=config.noise_px,
                seed=config.seed,
                period=period,
                respect_image_bounds=config.respect_image_bounds,
                round_to_pixels=config.round_to_pixels,
            ),
        )
        builder.Connect(plant.get_body_poses_output_port(), source.GetInputPort("body_poses"))
        return source, None
    engine = add_renderer(scene_graph, config.renderer)
    world = scene_graph.world_frame_id()
    sensors = tuple(
        builder.AddNamedSystem(f"{name}_camera", make_rgbd_sensor(camera, world, engine))
        for name, camera in zip(("left", "right"), cameras, strict=True)
    )
    source = builder.AddNamedSystem(
        "features", StereoFeatureExtractor(LED_COLORS[: len(robot.led_frames)], period=period)
    )
    for sensor, port in zip(sensors, ("left_image", "right_image"), strict=True):
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        builder.Connect(sensor.color_image_output_port(), source.GetInputPort(port))
    return source, sensors


def goal_features(
    station, goal_q: np.ndarray, config: FeatureConfig, period: float, label: str = ""
) -> np.ndarray:
    """The goal image (4M,), the task specification, from the true model at ``goal_q``.

    Projected features: the exact pinhole projection of the LED centres (no noise, no
    rounding). Rendered features: the LEDs extracted from the images rendered at ``goal_q``
    (so that the goal and the measurements share the extractor's biases).

    Args:
        station: the :class:`~drake_ibvs.station.Station` (its plant, robot and cameras).

    Raises:
        DrakeIbvsError: an LED is not seen in both images at the goal pose.
    """
    projected = _projected(station, goal_q)
    s = projected
    if config.source == "rendered":
        s = _rendered(station.robot.arm_description, goal_q, station.cameras, config, period)
    _check_seen(s, projected, f"scenario {label!r}", "goal_q")
    return s


def check_initial_view(station, initial_q: np.ndarray, label: str = "") -> None:
    """Refuse a task whose LEDs are not all inside both images at the start.

    Raises:
        DrakeIbvsError: naming the LEDs (left then right) outside an image at ``initial_q``.
    """
    s = _projected(station, initial_q)
    _check_seen(s, s, f"scenario {label!r}", "initial_q")


def _projected(station, q: np.ndarray) -> np.ndarray:
    """(4M,) exact projections of the LED centres at arm positions q (NaN outside an image)."""
    points = FramePositions(station.plant, station.robot).positions(q, station.robot.led_frames)
    s, _ = stereo_measurement(
        station.cameras, points, 0.0, None, round_to_pixels=False, respect_bounds=True
    )
    return s


def _rendered(
    arm: Arm,
    q: np.ndarray,
    cameras: tuple[PinholeCamera, PinholeCamera],
    config: FeatureConfig,
    period: float,
) -> np.ndarray:
    """(4M,) the LEDs the extractor finds in images rendered at arm positions q."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_robot(plant, arm)
    plant.Finalize()
    source, sensors = add_feature_source(
        builder, plant, scene_graph, robot, cameras, config, period
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), robot.arm, q)
    images = [
        sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data
        for sensor in sensors
    ]
    s, _ = source.extract(*images)
    return s


def _check_seen(s: np.ndarray, projected: np.ndarray, where: str, pose: str) -> None:
    """Raise if a feature of ``s`` (4M,) is missing: out of the image, or (where its true
    projection is in the image) hidden from the camera."""
    missing = np.flatnonzero(~np.isfinite(s[::2]))
    if missing.size == 0:
        return
    in_image = np.isfinite(projected[::2])
    outside = [int(i) for i in missing if not in_image[i]]
    hidden = [int(i) for i in missing if in_image[i]]
    m = s.size // 4

    def names(indices: list[int]) -> str:
        return ", ".join(f"{('left', 'right')[i // m]} LED {i % m}" for i in indices)

    parts = []
    if outside:
        parts.append(f"outside the image: {names(outside)}")
    if hidden:
        parts.append(f"inside the image but occluded (hidden by the arm): {names(hidden)}")
    raise DrakeIbvsError(
        f"{where}: at {pose} some LEDs are not seen ({'; '.join(parts)}); move the cameras or "
        f"the {pose.removesuffix('_q')} pose so that every LED is seen in both images."
    )
