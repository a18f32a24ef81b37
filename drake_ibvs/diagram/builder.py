"""All of the closed loop's ``DiagramBuilder`` wiring, in one place (docs/design.md §3).

::

    MultibodyPlant (discrete, PUMA-560 + LED gripper + work cell) + SceneGraph
      |-- body_poses --> ProjectedStereoFeatures ------------------------------.
      |   (or SceneGraph query --> 2 RgbdSensor (VTK) --> StereoFeatureExtractor) |
      |-- arm state --> [q, v] --> q (encoders)                                features s
      |                                                                           |
      s --> ImageTrajectoryPlanner (plans once, from pixels) --> s*(t), ds*/dt     |
      s, q --> BroydenJacobianEstimator (or TrueImageJacobian(q), ground truth) --> J
      s, s*, ds*/dt, J --> IbvsController (exploration first) --> q_dot command
      IbvsController --reexploring--> planner (holds s*), estimator (refits J)
      q_dot --> joint servo: q_d = initial_q + sum(h q_dot); [q_d, q_dot] desired state
            --> PD + inverse dynamics --> plant actuation

Joint servo: computed torque (inverse dynamics). The commanded joint velocity is integrated
at the plant step by a ``DiscreteTimeIntegrator`` (plus the constant ``initial_q``) into the
desired state x_d = [q_d, q_dot_cmd]; the desired acceleration is the PD law
vd* = kp (q_d - q) + kd (v_d - v) (a ``MatrixGain`` on [x_d, x]) with kp = wn^2,
kd = 2 zeta wn (``scenario.plant``), and Drake's ``InverseDynamics`` system (mode
``kInverseDynamics``, on the robot's own model) turns it into joint torques
tau = M(q) vd* + C(q, v) v - tau_g(q), applied to the plant's actuation port (so the URDF effort
limits are enforced). Why this choice:

* computed torque decouples the joints into identical, critically damped second-order error
  dynamics (wn = 30 rad/s: errors decay with 1/wn = 33 ms on every joint, whatever its inertia
  and gravity load; with the velocity feed-forward a ramp is tracked without lag), so the arm
  follows the visual controller's velocity commands like the paper's ideal joint-velocity
  loop (until an effort limit saturates, e.g. joint 1 at the exploration's 1 rad/s
  reversals); a PD + gravity servo would
  track the heavy shoulder and the light wrist with very different lags (its gains would have
  to be tuned per joint against the reflected rotor inertias, 0.2-2.3 kg m^2);
* it is exactly the law of Drake's ``InverseDynamicsController`` with ki = 0, built from the
  same parts without its PID integrator, whose (unused) continuous state would make the
  Simulator integrate an ODE between the plant's discrete steps (+30 % cost, measured); here
  every state is discrete;
* the servo uses the robot's own joint-space model, as a real PUMA controller would; it sees
  no camera, no LED and no Cartesian quantity, so docs/design.md §1 holds: the planner, the
  estimator and the visual controller see pixels and joint readings only.

Ground truth appears only in the feature sources (they *are* the simulated cameras), in the
goal image (the task specification, computed once here, see ``scenario.py``), in
``TrueImageJacobian`` (the labelled baseline) and in what :class:`DiagramHandles` exposes for
the metrics.

Exported diagram ports (named): outputs ``features`` (4M), ``visibility`` (2M), ``reference``
(4M), ``reference_rate`` (4M), ``jacobian`` (4M * 6), ``joint_velocity_command`` (6),
``joint_positions`` (6), ``desired_joint_positions`` (6), ``plant_state`` (12),
``body_poses`` (abstract); with rendered features also ``left_image``, ``right_image``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.geometry import (
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    DiscreteTimeIntegrator,
    MatrixGain,
    Multiplexer,
    VectorLogSink,
)
from pydrake.systems.sensors import RgbdSensor

from drake_ibvs.control.exploration import ExplorationSchedule, Reexploration
from drake_ibvs.diagram.meshcat_drawing import draw_cameras, draw_points
from drake_ibvs.diagram.robot import DEFAULT_CAMERAS, LED_COLORS, RobotModel, add_robot
from drake_ibvs.diagram.scenario import RENDERERS, TRUE_JACOBIANS, Scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator
from drake_ibvs.systems.ibvs_controller import IbvsController
from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner
from drake_ibvs.systems.projected_stereo_features import ProjectedStereoFeatures
from drake_ibvs.systems.stereo_feature_extractor import StereoFeatureExtractor, make_rgbd_sensor
from drake_ibvs.systems.true_image_jacobian import TrueImageJacobian
from drake_ibvs.vision.pinhole import PinholeCamera, stereo_measurement

__all__ = [
    "DiagramHandles",
    "add_renderer",
    "build_diagram",
    "goal_features",
    "led_offsets",
    "resolve_scenario",
    "scenario_cameras",
]

_RENDERER = "drake_ibvs"
_NUM_JOINTS = 6


@dataclasses.dataclass
class DiagramHandles:
    """The systems of a built diagram that a caller or an analysis needs.

    Attributes:
        scenario: the scenario after the build options were applied (``resolve_scenario``).
        plant, scene_graph, robot: the simulated robot (ground truth).
        cameras: (left, right) true cameras (ground truth; for metrics and plots).
        features: the feature source (``ProjectedStereoFeatures`` or
            ``StereoFeatureExtractor``).
        sensors: the two ``RgbdSensor`` s (rendered features) or None.
        planner, controller: the visual servo.
        jacobian: ``BroydenJacobianEstimator`` or the ``TrueImageJacobian`` baseline.
        servo_integrator: the q_dot -> q_d ``DiscreteTimeIntegrator``.
        loggers: ``VectorLogSink`` s at the camera period: "features" (s, 4M), "reference"
            (s*, 4M), "q" (6), "visibility" (2M), "command" (6).
        goal_features: (4M,) the goal image given to the planner.
        visualizer: the ``MeshcatVisualizer`` or None; meshcat: its ``Meshcat`` or None.
    """

    scenario: Scenario
    plant: MultibodyPlant
    scene_graph: SceneGraph
    robot: RobotModel
    cameras: tuple[PinholeCamera, PinholeCamera]
    features: ProjectedStereoFeatures | StereoFeatureExtractor
    sensors: tuple[RgbdSensor, RgbdSensor] | None
    planner: ImageTrajectoryPlanner
    jacobian: BroydenJacobianEstimator | TrueImageJacobian
    controller: IbvsController
    servo_integrator: DiscreteTimeIntegrator
    loggers: dict[str, VectorLogSink]
    goal_features: np.ndarray
    visualizer: MeshcatVisualizer | None = None
    meshcat: Meshcat | None = None

    @property
    def num_points(self) -> int:
        """M, the number of LEDs."""
        return len(self.robot.led_frames)

    @property
    def initial_q(self) -> np.ndarray:
        """(6,) rad."""
        return np.asarray(self.scenario.initial_q, dtype=float)

    @property
    def goal_q(self) -> np.ndarray:
        """(6,) rad."""
        return np.asarray(self.scenario.goal_q, dtype=float)


# --------------------------------------------------------------------------------------------
# Scenario helpers.
# --------------------------------------------------------------------------------------------
def resolve_scenario(
    scenario: Scenario,
    *,
    features: str | None = None,
    renderer: str | None = None,
    reference: str | None = None,
    jacobian: str | None = None,
    seed: int | None = None,
    noise_px: float | None = None,
    ignore_image_bounds: bool = False,
) -> Scenario:
    """A validated copy of ``scenario`` with the given overrides (None: keep the scenario's).

    Raises:
        DrakeIbvsError: a bad choice, e.g. rendered features with ``ignore_image_bounds``.
    """
    feature_cfg = dataclasses.replace(scenario.features)
    if features is not None:
        feature_cfg.source = features
    if renderer is not None:
        feature_cfg.renderer = renderer
    if seed is not None:
        if int(seed) != seed or seed < 0:
            raise DrakeIbvsError(f"--seed must be a non-negative integer, got {seed}.")
        feature_cfg.seed = int(seed)
    if noise_px is not None:
        if not (np.isfinite(noise_px) and noise_px >= 0):
            raise DrakeIbvsError(f"--noise must be >= 0 px, got {noise_px}.")
        feature_cfg.noise_px = float(noise_px)
    if ignore_image_bounds:
        feature_cfg.respect_image_bounds = False
    planner_cfg = dataclasses.replace(scenario.planner)
    if reference is not None:
        planner_cfg.reference = reference
    changes: dict[str, object] = {"features": feature_cfg, "planner": planner_cfg}
    if jacobian is not None:
        changes["jacobian"] = jacobian
    return scenario.replace(**changes).validate()


def scenario_cameras(scenario: Scenario) -> tuple[PinholeCamera, PinholeCamera]:
    """(left, right) true cameras of the scenario (``DEFAULT_CAMERAS`` when none are given)."""
    specs: Sequence = scenario.cameras or DEFAULT_CAMERAS
    left, right = (
        PinholeCamera.from_pose(c.width, c.height, c.focal_length_px, c.xyz, c.rpy) for c in specs
    )
    return left, right


def led_offsets(plant: MultibodyPlant, robot: RobotModel) -> tuple[int, np.ndarray]:
    """(body index, (M, 3) LED centres in that body's frame) of the gripper's LEDs."""
    bodies = {int(f.body().index()) for f in robot.led_frames}
    if len(bodies) != 1:
        raise DrakeIbvsError("every LED must be fixed to the same gripper body.")
    offsets = np.array([f.GetFixedPoseInBodyFrame().translation() for f in robot.led_frames])
    return bodies.pop(), offsets


def _led_positions_W(plant: MultibodyPlant, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(M, 3) world LED centres at arm positions q, from a fresh plant context."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.arm, np.asarray(q, dtype=float))
    world = plant.world_frame()
    return np.array(
        [plant.CalcRelativeTransform(context, world, f).translation() for f in robot.led_frames]
    )


def goal_features(
    scenario: Scenario,
    plant: MultibodyPlant,
    robot: RobotModel,
    cameras: tuple[PinholeCamera, PinholeCamera],
) -> np.ndarray:
    """The goal image (4M,), the task specification (computed from the true model once).

    Projected features: the exact pinhole projection of the LED centres at ``goal_q`` (no
    noise, no rounding). Rendered features: the LEDs extracted from the images rendered at
    ``goal_q`` (so that goal and measurements share the extractor's biases).

    Raises:
        DrakeIbvsError: an LED is not seen in both images at the goal pose.
    """
    if scenario.features.source == "rendered":
        s = _rendered_goal_features(scenario, cameras)
    else:
        points = _led_positions_W(plant, robot, scenario.goal_q)
        s, _ = stereo_measurement(
            cameras, points, 0.0, None, round_to_pixels=False, respect_bounds=True
        )
    if not np.all(np.isfinite(s)):
        missing = np.flatnonzero(~np.isfinite(s[::2]))
        raise DrakeIbvsError(
            f"scenario {scenario.name!r}: LED features {missing.tolist()} (left then right) are "
            "not seen at goal_q; move the cameras or the goal so that every LED is in both "
            "images."
        )
    return s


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


def _rendered_goal_features(
    scenario: Scenario, cameras: tuple[PinholeCamera, PinholeCamera]
) -> np.ndarray:
    """Render the scene at ``goal_q`` with the scenario's sensors and extract the LEDs."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_robot(plant)
    plant.Finalize()
    engine_name = add_renderer(scene_graph, scenario.features.renderer)
    sensors = [
        builder.AddSystem(make_rgbd_sensor(cam, scene_graph.world_frame_id(), engine_name))
        for cam in cameras
    ]
    for sensor in sensors:
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), robot.arm, scenario.goal_q)
    images = [
        s.color_image_output_port().Eval(s.GetMyContextFromRoot(context)).data for s in sensors
    ]
    extractor = StereoFeatureExtractor(LED_COLORS[: len(robot.led_frames)], scenario.camera_period)
    features, _ = extractor.extract(*images)
    return features


# --------------------------------------------------------------------------------------------
# The diagram.
# --------------------------------------------------------------------------------------------
def _add_joint_servo(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    robot: RobotModel,
    scenario: Scenario,
) -> tuple[DiscreteTimeIntegrator, tuple[InputPort, InputPort], Adder]:
    """q_dot command -> desired state -> PD + inverse dynamics -> actuation (module docstring).

    Returns:
        (integrator, (q_dot input of the integrator, v_d input of the PD: connect the command
        to both), the ``Adder`` whose output is q_d (6,)).
    """
    n = _NUM_JOINTS
    h = scenario.plant.time_step
    wn = scenario.plant.servo_natural_frequency
    zeta = scenario.plant.servo_damping_ratio
    kp, kd = wn**2, 2.0 * zeta * wn

    integrator = builder.AddNamedSystem("servo_integrator", DiscreteTimeIntegrator(n, h))
    q_start = builder.AddNamedSystem(
        "servo_initial_q", ConstantVectorSource(np.asarray(scenario.initial_q, dtype=float))
    )
    q_desired = builder.AddNamedSystem("servo_desired_q", Adder(2, n))
    builder.Connect(integrator.get_output_port(), q_desired.get_input_port(0))
    builder.Connect(q_start.get_output_port(), q_desired.get_input_port(1))

    # [q_d, v_d, q, v] -> vd* = kp (q_d - q) + kd (v_d - v)
    stack = builder.AddNamedSystem("servo_error_mux", Multiplexer([n, n, 2 * n]))
    builder.Connect(q_desired.get_output_port(), stack.get_input_port(0))
    builder.Connect(plant.get_state_output_port(robot.arm), stack.get_input_port(2))
    eye = np.eye(n)
    pd = builder.AddNamedSystem(
        "servo_pd", MatrixGain(np.hstack([kp * eye, kd * eye, -kp * eye, -kd * eye]))
    )
    builder.Connect(stack.get_output_port(), pd.get_input_port())
    # The servo's robot model is the simulated plant itself (owned by the diagram; the arm is
    # its only model with degrees of freedom). InverseDynamics keeps a private context of it.
    inverse_dynamics = builder.AddNamedSystem(
        "servo_inverse_dynamics",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
    )
    builder.Connect(
        plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
    )
    builder.Connect(pd.get_output_port(), inverse_dynamics.get_input_port_desired_acceleration())
    builder.Connect(
        inverse_dynamics.get_output_port_generalized_force(),
        plant.get_actuation_input_port(robot.arm),
    )
    return integrator, (integrator.get_input_port(), stack.get_input_port(1)), q_desired


def build_diagram(
    scenario: Scenario,
    *,
    features: str | None = None,
    renderer: str | None = None,
    reference: str | None = None,
    jacobian: str | None = None,
    seed: int | None = None,
    noise_px: float | None = None,
    ignore_image_bounds: bool = False,
    meshcat: Meshcat | None = None,
) -> tuple[Diagram, DiagramHandles]:
    """Build the closed loop for ``scenario`` (module docstring).

    Args:
        scenario: the task (``load_scenario``).
        features: "projected" | "rendered" (None: the scenario's).
        renderer: "vtk" | "gl", the render engine of rendered features (None: the scenario's).
        reference: "planned" | "direct" (None: the scenario's).
        jacobian: "broyden" | "rls" | "true" | "true-desired" | "true-mean" (None: the
            scenario's).
        seed: the noise seed (None: the scenario's).
        noise_px: bound a of the uniform pixel noise (None: the scenario's; projected only).
        ignore_image_bounds: measure points outside the image (the paper's simulation
            convention; projected features only).
        meshcat: add a ``MeshcatVisualizer`` of the arm and draw the cameras and goal LEDs.

    Returns:
        (diagram, handles). The diagram's default context starts at ``initial_q`` at rest.

    Raises:
        DrakeIbvsError: bad options, or a goal LED not in view.
    """
    scenario = resolve_scenario(
        scenario,
        features=features,
        renderer=renderer,
        reference=reference,
        jacobian=jacobian,
        seed=seed,
        noise_px=noise_px,
        ignore_image_bounds=ignore_image_bounds,
    )
    period = scenario.camera_period
    n = _NUM_JOINTS
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, scenario.plant.time_step)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    robot = add_robot(plant)
    plant.Finalize()
    if plant.num_velocities() != n or plant.num_velocities(robot.arm) != n:
        raise DrakeIbvsError(
            f"the plant must have exactly the arm's {n} degrees of freedom (the joint servo "
            f"inverts its dynamics), got {plant.num_velocities()}."
        )
    plant.SetDefaultPositions(robot.arm, np.asarray(scenario.initial_q, dtype=float))
    cameras = scenario_cameras(scenario)
    m = len(robot.led_frames)

    # Encoders: q from the arm's state.
    state_demux = builder.AddNamedSystem("encoders", Demultiplexer([n, n]))
    builder.Connect(plant.get_state_output_port(robot.arm), state_demux.get_input_port())
    q_port = state_demux.get_output_port(0)

    # Joint servo.
    integrator, (command_in, v_desired_in), q_desired = _add_joint_servo(
        builder, plant, robot, scenario
    )

    # Cameras + features.
    sensors = None
    if scenario.features.source == "projected":
        body, offsets = led_offsets(plant, robot)
        feature_system = builder.AddNamedSystem(
            "features",
            ProjectedStereoFeatures(
                cameras[0],
                cameras[1],
                body,
                offsets,
                noise_px=scenario.features.noise_px,
                seed=scenario.features.seed,
                period=period,
                respect_image_bounds=scenario.features.respect_image_bounds,
                round_to_pixels=scenario.features.round_to_pixels,
            ),
        )
        builder.Connect(
            plant.get_body_poses_output_port(), feature_system.GetInputPort("body_poses")
        )
    else:
        engine_name = add_renderer(scene_graph, scenario.features.renderer)
        left = builder.AddNamedSystem(
            "left_camera", make_rgbd_sensor(cameras[0], scene_graph.world_frame_id(), engine_name)
        )
        right = builder.AddNamedSystem(
            "right_camera", make_rgbd_sensor(cameras[1], scene_graph.world_frame_id(), engine_name)
        )
        sensors = (left, right)
        feature_system = builder.AddNamedSystem(
            "features", StereoFeatureExtractor(LED_COLORS[:m], period=period)
        )
        for sensor, port in ((left, "left_image"), (right, "right_image")):
            builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
            builder.Connect(sensor.color_image_output_port(), feature_system.GetInputPort(port))
            builder.ExportOutput(sensor.color_image_output_port(), port)
    s_port = feature_system.GetOutputPort("features")

    # The task specification and the planner.
    goal = goal_features(scenario, plant, robot, cameras)
    schedule = ExplorationSchedule(scenario.exploration.amplitude_rad, period, n)
    planner_cfg = scenario.planner
    planner = builder.AddNamedSystem(
        "planner",
        ImageTrajectoryPlanner(
            m,
            goal,
            calibration=None,
            plan_time=schedule.duration + period,
            period=period,
            views=planner_cfg.views,
            knot_index=planner_cfg.knot_index,
            method=planner_cfg.method or None,
            use_exploration_views=True,
            exploration_views_as=planner_cfg.exploration_views_as,
            max_extra_poses=planner_cfg.max_extra_poses or None,
            peak_feature_speed=planner_cfg.peak_feature_speed,
            min_duration=planner_cfg.min_duration,
            duration=planner_cfg.duration if planner_cfg.duration > 0 else None,
            reference=planner_cfg.reference,
        ),
    )
    builder.Connect(s_port, planner.GetInputPort("features"))

    # The image Jacobian.
    if scenario.jacobian in TRUE_JACOBIANS:
        jacobian_system: LeafSystem = builder.AddNamedSystem(
            "true_jacobian",
            TrueImageJacobian(
                plant,
                robot.arm,
                robot.led_frames,
                *cameras,
                at=TRUE_JACOBIANS[scenario.jacobian],
                goal_q=np.asarray(scenario.goal_q, dtype=float),
            ),
        )
        builder.Connect(q_port, jacobian_system.GetInputPort("joint_positions"))
    else:
        est = scenario.estimator
        jacobian_system = builder.AddNamedSystem(
            "jacobian_estimator",
            BroydenJacobianEstimator(
                m,
                n,
                method=scenario.jacobian,
                forgetting=est.forgetting,
                period=period,
                initial_covariance=est.initial_covariance,
                min_joint_step=est.min_joint_step,
                broyden_step=est.broyden_step,
                initial_fit_steps=schedule.num_moves if est.initial_fit else 0,
                q_delay_periods=1,  # the feature systems output the previous period's sample
                refit_steps=schedule.num_moves,
            ),
        )
        builder.Connect(s_port, jacobian_system.GetInputPort("features"))
        builder.Connect(q_port, jacobian_system.GetInputPort("q"))

    # The visual controller; it explores again when an estimated J loses the planned track.
    ex = scenario.exploration
    reexploration = None
    if (
        ex.reexplore_tracking_error_px > 0
        and planner_cfg.reference == "planned"
        and scenario.jacobian not in TRUE_JACOBIANS
    ):
        reexploration = Reexploration(
            ex.reexplore_tracking_error_px, ex.max_reexplorations, ex.reexplore_interval_s
        )
    ctrl = scenario.controller
    controller = builder.AddNamedSystem(
        "controller",
        IbvsController(
            m,
            gain=ctrl.gain,
            period=period,
            feedforward=ctrl.feedforward,
            max_joint_velocity=ctrl.max_joint_velocity or None,
            exploration=schedule,
            damping=ctrl.damping,
            num_joints=n,
            gain_at_goal=ctrl.gain_at_goal or None,
            gain_error_scale_px=ctrl.gain_error_scale_px,
            reexploration=reexploration,
        ),
    )
    if reexploration is not None:
        reexploring = controller.GetOutputPort("reexploring")
        builder.Connect(reexploring, planner.GetInputPort("hold"))
        builder.Connect(reexploring, jacobian_system.GetInputPort("reexploring"))
    builder.Connect(s_port, controller.GetInputPort("features"))
    builder.Connect(planner.GetOutputPort("reference"), controller.GetInputPort("reference"))
    builder.Connect(
        planner.GetOutputPort("reference_rate"), controller.GetInputPort("reference_rate")
    )
    builder.Connect(jacobian_system.GetOutputPort("jacobian"), controller.GetInputPort("jacobian"))
    command = controller.GetOutputPort("joint_velocity_command")
    builder.Connect(command, command_in)
    builder.Connect(command, v_desired_in)

    # Loggers at the camera rate.
    loggers: dict[str, VectorLogSink] = {}
    for name, port in (
        ("features", s_port),
        ("visibility", feature_system.GetOutputPort("visibility")),
        ("reference", planner.GetOutputPort("reference")),
        ("q", q_port),
        ("command", command),
    ):
        logger = builder.AddNamedSystem(f"{name}_logger", VectorLogSink(port.size(), period))
        builder.Connect(port, logger.get_input_port())
        loggers[name] = logger

    # Exported outputs.
    for name, port in (
        ("features", s_port),
        ("visibility", feature_system.GetOutputPort("visibility")),
        ("reference", planner.GetOutputPort("reference")),
        ("reference_rate", planner.GetOutputPort("reference_rate")),
        ("jacobian", jacobian_system.GetOutputPort("jacobian")),
        ("joint_velocity_command", command),
        ("joint_positions", q_port),
        ("desired_joint_positions", q_desired.get_output_port()),
        ("plant_state", plant.get_state_output_port(robot.arm)),
        ("body_poses", plant.get_body_poses_output_port()),
    ):
        builder.ExportOutput(port, name)

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=period / 4)
        )
        draw_cameras(meshcat, cameras)
        draw_points(
            meshcat,
            "drake_ibvs/goal_leds",
            _led_positions_W(plant, robot, scenario.goal_q),
            LED_COLORS[:m],
            alpha=0.35,
        )

    diagram = builder.Build()
    diagram.set_name(f"ibvs_{scenario.name or 'scenario'}")
    handles = DiagramHandles(
        scenario=scenario,
        plant=plant,
        scene_graph=scene_graph,
        robot=robot,
        cameras=cameras,
        features=feature_system,
        sensors=sensors,
        planner=planner,
        jacobian=jacobian_system,
        controller=controller,
        servo_integrator=integrator,
        loggers=loggers,
        goal_features=goal,
        visualizer=visualizer,
        meshcat=meshcat,
    )
    return diagram, handles
