"""The PUMA-560 / gripper / work-cell models and the default cameras (drake_ibvs.station)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_ibvs.station import robot as R
from drake_ibvs.station.arms import PUMA560
from drake_ibvs.station.cameras import (
    DEFAULT_RIGS,
    PUMA560_FIXATION_POINT,
    PinholeCameraConfig,
)

# The paper's scenarios (Park & Chung 2003, section IV-B), rad.
CASE1_INITIAL = [-0.3770, 0.9424, -0.8168, 0.1026, 1.9478, 0.6284]
CASE1_GOAL = [-0.3770, 0.0628, 0.4398, 0.7540, 0.8168, -0.5027]
CASE2_INITIAL = CASE1_INITIAL
CASE2_GOAL = [0.1784, 0.1154, 0.4670, 0.1708, 0.4523, -0.6115]
SCENARIO_POSES = {
    "case1_initial": CASE1_INITIAL,
    "case1_goal": CASE1_GOAL,
    "case2_initial": CASE2_INITIAL,
    "case2_goal": CASE2_GOAL,
}

# Corke's Puma560 dynamic parameters (DH link frames): mass, centre of mass, inertia about it.
CORKE_MASS = [1e-3, 17.4, 4.8, 0.82, 0.34, 0.09]  # link1: Corke has 0 (see models/README.md)
CORKE_COM = [(0, 0, 0), (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.070), (0, 0.019, 0),
             (0, 0, 0), (0, 0, 0.032)]
MODEL_INERTIA = [(0.35, 0.35, 0.35), (0.13, 0.524, 0.539), (0.066, 0.086, 0.021),
                 (1.8e-3, 1.3e-3, 1.8e-3), (0.3e-3, 0.4e-3, 0.3e-3), (0.15e-3, 0.15e-3, 0.04e-3)]



def _led_positions(plant, context, robot) -> np.ndarray:
    """(5, 3) world LED centres in a plant context."""
    world = plant.world_frame()
    return np.array(
        [plant.CalcRelativeTransform(context, world, f).translation() for f in robot.led_frames]
    )

def _plant(time_step: float = 0.0, **kwargs) -> tuple[MultibodyPlant, R.RobotModel]:
    plant = MultibodyPlant(time_step)
    robot = R.add_robot(plant, **kwargs)
    plant.Finalize()
    return plant, robot


@pytest.fixture(scope="module")
def model():
    plant, robot = _plant()
    return plant, robot, plant.CreateDefaultContext()


def _rpy_to_matrix(rpy) -> np.ndarray:
    """Drake's RollPitchYaw convention, R = Rz(yaw) Ry(pitch) Rx(roll), in plain numpy."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _pinhole(cam: PinholeCameraConfig, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
    """(u, v) pixels and depths of world points, numpy only (x right, y down, z forward)."""
    R_WC = _rpy_to_matrix(cam.rpy)  # noqa: N806
    p_C = (p_W - np.asarray(cam.xyz)) @ R_WC  # noqa: N806  (= R_WC^T (p_W - p_WC))
    u = cam.focal_length_px * p_C[:, 0] / p_C[:, 2] + (cam.width / 2 - 0.5)
    v = cam.focal_length_px * p_C[:, 1] / p_C[:, 2] + (cam.height / 2 - 0.5)
    return np.column_stack([u, v]), p_C[:, 2]


def _min_coplanarity_distance(points: np.ndarray) -> float:
    """Smallest distance of any 4th point to the plane through any other 3."""
    best = np.inf
    for quad in itertools.combinations(range(len(points)), 4):
        for k in quad:
            a, b, c = (points[j] for j in quad if j != k)
            n = np.cross(b - a, c - a)
            best = min(best, abs(n @ (points[k] - a)) / np.linalg.norm(n))
    return best


# ------------------------------------------------------------------------------------------
def test_model_files_are_installed():
    for name in (PUMA560.urdf, R.GRIPPER_SDF, R.WORKCELL_SDF, "README.md"):
        assert R.model_path(name).endswith(name)
    with pytest.raises(FileNotFoundError):
        R.model_path("no_such_model.urdf")


def test_plant_finalizes_with_gripper_and_workcell(model):
    plant, robot, _ = model
    assert plant.num_positions() == 6 and plant.num_velocities() == 6
    assert plant.num_actuators() == 6
    assert [j.name() for j in robot.joints] == list(PUMA560.joint_names)
    assert robot.flange_frame.name() == "link6"
    assert robot.tool_frame.name() == "tool"
    assert [f.name() for f in robot.led_frames] == list(R.LED_NAMES)
    assert robot.knot_frame is robot.led_frames[0]
    assert robot.workcell is not None
    # Everything beyond the six joints is welded: the gripper adds no degree of freedom.
    assert plant.num_positions(robot.gripper) == 0
    assert plant.num_positions(robot.workcell) == 0
    # No collision geometry anywhere: the arm cannot collide with itself or the cell.
    for body in (plant.get_body(i) for i in plant.GetBodyIndices(robot.arm)):
        assert not plant.GetCollisionGeometriesForBody(body)


def test_add_robot_rejects_finalized_plant():
    plant, _ = _plant(add_workcell=False)
    with pytest.raises(ValueError, match="finalized"):
        R.add_robot(plant)


def test_forward_kinematics_matches_dh(model):
    plant, robot, context = model
    rng = np.random.default_rng(20030401)
    world = plant.world_frame()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        plant.SetPositions(context, robot.arm, q)
        X_WF = plant.CalcRelativeTransform(context, world, robot.flange_frame)  # noqa: N806
        np.testing.assert_allclose(X_WF.GetAsMatrix4(), PUMA560.forward_kinematics(q), atol=1e-9)
        for i, frame in enumerate(robot.dh_frames):
            X_WD = plant.CalcRelativeTransform(context, world, frame)  # noqa: N806
            np.testing.assert_allclose(
                X_WD.GetAsMatrix4(), PUMA560.forward_kinematics(q, n=i + 1), atol=1e-9
            )


def test_zero_pose_is_the_l_shape():
    # Corke's qz: upper arm horizontal along +x, forearm pointing up, wrist centre at
    # (a2 + a3, -d3, d1 + d4).
    T = PUMA560.forward_kinematics(np.zeros(6))  # noqa: N806
    np.testing.assert_allclose(T[:3, 3], [0.4521, -0.15005, 0.67183 + 0.4318], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)


def test_masses_and_inertias(model):
    plant, robot, context = model
    for i, name in enumerate(PUMA560.link_names):
        body = plant.GetBodyByName(name, robot.arm)
        assert body.default_mass() == pytest.approx(CORKE_MASS[i])
        M_BBo_B = body.CalcSpatialInertiaInBodyFrame(context)  # noqa: N806
        assert M_BBo_B.IsPhysicallyValid()
        # Express centre of mass and central inertia in the standard DH frame of the link.
        X_BD = robot.dh_frames[i].GetFixedPoseInBodyFrame()  # noqa: N806
        M_DDo_D = M_BBo_B.ReExpress(X_BD.rotation().inverse()).Shift(  # noqa: N806
            X_BD.rotation().inverse() @ X_BD.translation()
        )
        np.testing.assert_allclose(M_DDo_D.get_com(), CORKE_COM[i], atol=1e-12)
        I_Dcm = M_DDo_D.Shift(M_DDo_D.get_com()).CalcRotationalInertia().CopyToFullMatrix3()  # noqa: N806
        np.testing.assert_allclose(I_Dcm, np.diag(MODEL_INERTIA[i]), atol=1e-12)
    gripper = plant.GetBodyByName("gripper_base", robot.gripper)
    assert 0.1 < gripper.default_mass() < 0.5
    assert gripper.CalcSpatialInertiaInBodyFrame(context).IsPhysicallyValid()


def test_joint_limits_and_actuators():
    plant, robot = _plant(add_workcell=False)
    for joint in robot.joints:  # default: position limits removed for the scenarios
        assert np.all(np.isinf(joint.position_lower_limits()))
        assert np.all(np.isinf(joint.position_upper_limits()))
    plant, robot = _plant(add_workcell=False, keep_position_limits=True)
    lower = [j.position_lower_limits()[0] for j in robot.joints]
    upper = [j.position_upper_limits()[0] for j in robot.joints]
    limits = np.column_stack([lower, upper])
    np.testing.assert_allclose(limits, np.asarray(PUMA560.joint_limits), atol=1e-12)
    assert not lower[4] <= CASE1_INITIAL[4] <= upper[4]  # the paper's start violates q5 limits
    efforts = [plant.GetJointActuatorByName(f"joint{i}_motor").effort_limit() for i in range(1, 7)]
    np.testing.assert_allclose(efforts, [97.6, 186.4, 89.4, 24.2, 20.1, 21.3])


def test_joints_outside_limits_counts_whole_turns():
    inside = np.radians([0.0, 90.0, -90.0, 30.0, 45.0, 0.0])
    assert PUMA560.joints_outside_limits(inside) == []
    assert PUMA560.joints_outside_limits(CASE1_INITIAL) == [4]  # q5 = 111.6 deg, past +-100
    turned = inside + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0 * np.pi])  # 360 deg: the same pose
    assert PUMA560.joints_outside_limits(turned) == []
    # joint 3 at 60 deg is outside [-225, 45] deg and so is 60 - 360 = -300 deg
    assert PUMA560.joints_outside_limits(inside + np.radians([0, 0, 150, 0, 0, 0])) == [2]


def test_scenario_start_is_quiet_in_discrete_plant():
    # Start at the paper's initial pose (q5 = 111.6 deg) in a discrete plant under gravity
    # compensation: without position limits nothing moves.
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 1e-3)
    robot = R.add_robot(plant, add_workcell=False)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.arm, CASE1_INITIAL)
    tau = -plant.CalcGravityGeneralizedForces(context)
    assert np.all(np.abs(tau) < [97.6, 186.4, 89.4, 24.2, 20.1, 21.3])  # holdable
    source = builder.AddSystem(ConstantVectorSource(tau))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, robot.arm, CASE1_INITIAL)
    simulator.AdvanceTo(0.05)
    np.testing.assert_allclose(plant.GetPositions(plant_context), CASE1_INITIAL, atol=1e-6)


def test_scenario_displacements_match_the_paper():
    # The paper: 366 mm / 71 deg (case 1) and 384 mm / 90 deg (case 2), at the flange.
    T0 = PUMA560.forward_kinematics(CASE1_INITIAL)  # noqa: N806
    for goal, dist, angle in ((CASE1_GOAL, 0.366, 71.0), (CASE2_GOAL, 0.384, 90.0)):
        T1 = PUMA560.forward_kinematics(goal)  # noqa: N806
        assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) == pytest.approx(dist, abs=1e-3)
        cos_theta = (np.trace(T0[:3, :3].T @ T1[:3, :3]) - 1) / 2
        assert np.degrees(np.arccos(cos_theta)) == pytest.approx(angle, abs=0.5)


def test_led_geometry(model):
    plant, robot, context = model
    gripper_frame = plant.GetFrameByName("gripper_base", robot.gripper)
    p = np.array(
        [plant.CalcRelativeTransform(context, gripper_frame, f).translation()
         for f in robot.led_frames]
    )
    np.testing.assert_allclose(p, R.LED_POSITIONS_GRIPPER, atol=1e-12)
    assert _min_coplanarity_distance(p) > 0.010
    across = max(np.linalg.norm(a - b) for a, b in itertools.combinations(p, 2))
    assert 0.070 < across < 0.090
    assert min(np.linalg.norm(a - b) for a, b in itertools.combinations(p, 2)) > 3 * R.LED_RADIUS
    # led_positions agrees with the pure-numpy model.
    plant.SetPositions(context, robot.arm, CASE1_GOAL)
    np.testing.assert_allclose(
        _led_positions(plant, context, robot), R.led_positions_from_q(CASE1_GOAL), atol=1e-12
    )


def _read_obj(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(V, 3) vertices, (V, 3) normals and (F, 3) 0-based faces of an OBJ with v//vn faces."""
    v, vn, f = [], [], []
    for line in open(path):
        head, *rest = line.split()
        if head == "v":
            v.append([float(x) for x in rest])
        elif head == "vn":
            vn.append([float(x) for x in rest])
        elif head == "f":
            corners = [c.split("//") for c in rest]
            assert all(a == b for a, b in corners), "each vertex carries its own normal"
            f.append([int(a) - 1 for a, _ in corners])
    return np.array(v), np.array(vn), np.array(f)


def test_led_mesh_is_a_closed_outward_unit_icosphere():
    v, vn, f = _read_obj(R.model_path("led_icosphere.obj"))
    assert f.shape == (320, 3) and v.shape == (162, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-8)
    np.testing.assert_allclose(vn, v, atol=1e-8)  # a sphere's normal is its position
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c)
    assert np.all(outward > 0), "faces are wound counter-clockwise seen from outside"
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2), "closed: every edge is shared by exactly two faces"
    # The silhouette is within 2 % of the sphere's: the face centres' distance from the centre.
    assert np.linalg.norm((a + b + c) / 3, axis=1).min() > 0.98


def test_every_led_is_drawn_as_the_icosphere_at_its_frame():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = R.add_robot(plant)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    by_name = {inspector.GetName(g): g for g in inspector.GetAllGeometryIds()}
    for name, frame in zip(R.LED_NAMES, robot.led_frames, strict=True):
        gid = by_name[f"gripper::{name}"]
        shape = inspector.GetShape(gid)
        assert type(shape).__name__ == "Mesh" and shape.scale() == R.LED_RADIUS
        assert str(shape.source().path()).endswith("led_icosphere.obj")
        np.testing.assert_allclose(
            inspector.GetPoseInFrame(gid).translation(),
            frame.GetFixedPoseInBodyFrame().translation(),
            atol=1e-12,
        )
        assert inspector.GetPerceptionProperties(gid) is not None


def _illustration_colors() -> dict[str, np.ndarray]:
    """{geometry name: rgba} of every illustration geometry of the robot, gripper and cell."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    R.add_robot(plant)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    colors = {}
    for gid in inspector.GetAllGeometryIds():
        props = inspector.GetIllustrationProperties(gid)
        if props is None or not props.HasProperty("phong", "diffuse"):
            continue
        colors[inspector.GetName(gid)] = props.GetProperty("phong", "diffuse").rgba
    return colors


def test_led_colors_match_model_and_everything_else_is_grey():
    colors = _illustration_colors()
    for i, name in enumerate(R.LED_NAMES):
        (key,) = [k for k in colors if k.endswith(f"::{name}")]
        np.testing.assert_allclose(colors[key][:3], R.LED_COLORS[i])
    others = {k: c for k, c in colors.items() if not any(k.endswith(f"::{n}") for n in R.LED_NAMES)}
    assert len(others) > 20
    for name, rgba in others.items():
        rgb = np.asarray(rgba[:3])
        saturation = (rgb.max() - rgb.min()) / rgb.max()
        assert saturation < 0.3, f"{name} has colour saturation {saturation:.2f}"


def test_default_cameras():
    assert [c.name for c in DEFAULT_RIGS["puma560"]] == ["left", "right"]
    left, right = DEFAULT_RIGS["puma560"]
    assert 0.3 <= np.linalg.norm(np.subtract(left.xyz, right.xyz)) <= 0.6
    for cam in DEFAULT_RIGS["puma560"]:
        assert (cam.width, cam.height) == (300, 300)
        d = cam.as_dict()
        assert set(d) == {"name", "width", "height", "focal_length_px", "xyz", "rpy"}
        np.testing.assert_allclose(
            cam.X_WC().rotation().matrix(), _rpy_to_matrix(cam.rpy), atol=1e-12
        )
        # The optical axis passes within 1 cm of the fixation point.
        z = _rpy_to_matrix(cam.rpy)[:, 2]
        w = np.subtract(PUMA560_FIXATION_POINT, cam.xyz)
        assert np.linalg.norm(w - (w @ z) * z) < 0.01


@pytest.mark.parametrize("pose", sorted(SCENARIO_POSES))
def test_leds_in_view_of_both_cameras(model, pose):
    plant, robot, context = model
    plant.SetPositions(context, robot.arm, SCENARIO_POSES[pose])
    p_W = _led_positions(plant, context, robot)  # noqa: N806
    for cam in DEFAULT_RIGS["puma560"]:
        uv, depth = _pinhole(cam, p_W)
        np.testing.assert_allclose(uv, cam.project(p_W), atol=1e-9)
        assert np.all(depth > 0.5)
        margin = min(uv.min(), cam.width - 1 - uv[:, 0].max(), cam.height - 1 - uv[:, 1].max())
        assert margin >= 15, f"{cam.name} {pose}: LED {margin:.1f} px from the border"
        spacing = min(np.linalg.norm(a - b) for a, b in itertools.combinations(uv, 2))
        assert spacing >= 8, f"{cam.name} {pose}: two LEDs only {spacing:.1f} px apart"


def test_leds_unoccluded_in_rendered_images():
    """Render both default cameras (RenderEngineVtk) at the scenario poses: every LED shows as
    a blob of its own colour at its projected position, so nothing of the arm, the gripper or
    the work cell hides it."""
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = R.add_robot(plant)
    plant.Finalize()
    try:
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    except Exception as exc:  # pragma: no cover - depends on the machine's OpenGL
        pytest.skip(f"no VTK renderer: {exc}")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for pose in ("case1_initial", "case1_goal", "case2_goal"):
        plant.SetPositions(plant_context, robot.arm, SCENARIO_POSES[pose])
        query = scene_graph.get_query_output_port().Eval(
            scene_graph.GetMyContextFromRoot(context)
        )
        p_W = _led_positions(plant, plant_context, robot)  # noqa: N806
        for cam in DEFAULT_RIGS["puma560"]:
            core = RenderCameraCore(
                "vtk", CameraInfo(cam.width, cam.height, cam.K()), ClippingRange(0.05, 10.0),
                RigidTransform(),
            )
            try:
                image = query.RenderColorImage(
                    ColorRenderCamera(core, False), scene_graph.world_frame_id(), cam.X_WC()
                )
            except Exception as exc:  # pragma: no cover
                pytest.skip(f"rendering failed: {exc}")
            rgb = image.data[:, :, :3].astype(float) / 255.0
            brightest = rgb.max(axis=2)
            saturation = (brightest - rgb.min(axis=2)) / np.maximum(brightest, 1e-6)
            unit = rgb / np.maximum(np.linalg.norm(rgb, axis=2, keepdims=True), 1e-6)
            uv = cam.project(p_W)
            for i, color in enumerate(R.LED_COLORS):
                mask = (saturation > 0.6) & (brightest > 0.15)
                mask &= unit @ (color / np.linalg.norm(color)) > 0.97
                rows, cols = np.nonzero(mask)
                assert rows.size >= 40, f"{cam.name} {pose}: led{i} shows {rows.size} pixels"
                centroid = np.array([cols.mean(), rows.mean()])
                assert np.linalg.norm(centroid - uv[i]) < 1.5, (cam.name, pose, i, centroid)
