"""Tests for drake_ibvs.systems.projected_stereo_features."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import BodyIndex, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.projected_stereo_features import NOISE_BLOCK, ProjectedStereoFeatures
from drake_ibvs.vision.pinhole import PinholeCamera, stereo_measurement

OFFSETS = np.array(
    [[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [0.0, -0.04, 0.03], [0.02, 0.02, 0.08]]
)


def _rig() -> tuple[PinholeCamera, PinholeCamera]:
    left = PinholeCamera.from_pose(300, 300, 400.0, [-0.3, -1.5, 0.5], [-np.pi / 2, 0, -0.2])
    right = PinholeCamera.from_pose(300, 300, 400.0, [0.3, -1.5, 0.5], [-np.pi / 2, 0, 0.2])
    return left, right


def _sample(system: ProjectedStereoFeatures, context) -> tuple[np.ndarray, np.ndarray]:
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    f = system.GetOutputPort("features").Eval(context)
    v = system.GetOutputPort("visibility").Eval(context)
    return f, v


def _poses(X_WB: RigidTransform) -> list[RigidTransform]:
    return [RigidTransform(), X_WB]  # body 0 = world, body 1 = the gripper


def test_fixed_input_exact_projection() -> None:
    left, right = _rig()
    sys = ProjectedStereoFeatures(
        left, right, BodyIndex(1), OFFSETS, noise_px=0.0, round_to_pixels=False
    )
    ctx = sys.CreateDefaultContext()
    X_WB = RigidTransform(RollPitchYaw(0.2, -0.1, 0.4), [0.02, 0.0, 0.5])
    sys.GetInputPort("body_poses").FixValue(ctx, _poses(X_WB))
    f0 = sys.GetOutputPort("features").Eval(ctx)
    assert f0.shape == (20,) and np.all(np.isnan(f0))  # nothing sampled yet
    f, v = _sample(sys, ctx)
    pts_W = OFFSETS @ X_WB.rotation().matrix().T + X_WB.translation()
    np.testing.assert_allclose(f[:10].reshape(5, 2), left.project(pts_W)[0], atol=1e-9)
    np.testing.assert_allclose(f[10:].reshape(5, 2), right.project(pts_W)[0], atol=1e-9)
    np.testing.assert_array_equal(v, np.ones(10))


def test_leds_on_separate_bodies() -> None:
    left, right = _rig()
    sys = ProjectedStereoFeatures(left, right, [1, 2, 2, 1, 2], OFFSETS, noise_px=0.0)
    ctx = sys.CreateDefaultContext()
    X1 = RigidTransform([0.0, 0.0, 0.5])
    X2 = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.05, 0.0, 0.45])
    sys.GetInputPort("body_poses").FixValue(ctx, [RigidTransform(), X1, X2])
    f, _ = _sample(sys, ctx)
    pts = np.array(
        [(X1 if b == 1 else X2).multiply(o) for b, o in zip([1, 2, 2, 1, 2], OFFSETS, strict=True)]
    )
    expected, _ = stereo_measurement([left, right], pts, 0.0, None)
    np.testing.assert_array_equal(f, expected)
    with pytest.raises(DrakeIbvsError):
        sys.GetInputPort("body_poses").FixValue(ctx, [RigidTransform(), X1])
        _sample(sys, ctx)


def test_noise_bounded_reproducible_per_context_and_seed() -> None:
    left, right = _rig()
    sys = ProjectedStereoFeatures(left, right, BodyIndex(1), OFFSETS, noise_px=3.0, seed=11)
    exact_sys = ProjectedStereoFeatures(
        left, right, BodyIndex(1), OFFSETS, noise_px=0.0, round_to_pixels=False
    )
    poses = _poses(RigidTransform([0.0, 0.0, 0.5]))
    ectx = exact_sys.CreateDefaultContext()
    exact_sys.GetInputPort("body_poses").FixValue(ectx, poses)
    exact, _ = _sample(exact_sys, ectx)

    def run(seed: int | None = None) -> np.ndarray:
        ctx = sys.CreateDefaultContext()
        if seed is not None:
            sys.set_seed(ctx, seed)
        sys.GetInputPort("body_poses").FixValue(ctx, poses)
        return np.array([_sample(sys, ctx)[0] for _ in range(30)])

    a, b, c = run(), run(), run(seed=12)
    np.testing.assert_array_equal(a, b)  # same context history -> same noise
    assert np.any(a != c)  # another seed -> other noise
    assert np.any(a[0] != a[1])  # consecutive samples differ
    np.testing.assert_array_equal(a, np.round(a))
    assert np.abs(a - exact).max() <= 3.5 + 1e-12


def test_noise_of_a_sample_depends_only_on_the_seed_and_the_sample_count() -> None:
    left, right = _rig()
    sys = ProjectedStereoFeatures(left, right, BodyIndex(1), OFFSETS, noise_px=3.0, seed=5)
    poses = _poses(RigidTransform([0.0, 0.0, 0.5]))
    count = NOISE_BLOCK + 10  # across a block boundary

    def new_context(seed: int):
        ctx = sys.CreateDefaultContext()
        sys.set_seed(ctx, seed)
        sys.GetInputPort("body_poses").FixValue(ctx, poses)
        return ctx

    def run(contexts) -> np.ndarray:  # (count, len(contexts), 4M), sampled in turns
        return np.array([[_sample(sys, c)[0] for c in contexts] for _ in range(count)])

    five, six = run([new_context(5)])[:, 0], run([new_context(6)])[:, 0]
    turns = run([new_context(5), new_context(6)])
    np.testing.assert_array_equal(turns[:, 0], five)
    np.testing.assert_array_equal(turns[:, 1], six)
    assert np.any(five != six)
    assert np.any(five[0] != five[NOISE_BLOCK])  # the next block is new noise


def test_out_of_view_not_seen() -> None:
    left, right = _rig()
    sys = ProjectedStereoFeatures(left, right, BodyIndex(1), OFFSETS, noise_px=1.0)
    ctx = sys.CreateDefaultContext()
    # Far to the side: outside both images.
    sys.GetInputPort("body_poses").FixValue(ctx, _poses(RigidTransform([3.0, 0.0, 0.5])))
    f, v = _sample(sys, ctx)
    assert np.all(v == 0) and np.all(np.isnan(f))
    # Behind the cameras.
    sys.GetInputPort("body_poses").FixValue(ctx, _poses(RigidTransform([0.0, -3.0, 0.5])))
    f, v = _sample(sys, ctx)
    assert np.all(v == 0) and np.all(np.isnan(f))


def test_bad_parameters_raise() -> None:
    left, right = _rig()
    with pytest.raises(DrakeIbvsError):
        ProjectedStereoFeatures(left, right, [1, 1], OFFSETS)
    with pytest.raises(DrakeIbvsError):
        ProjectedStereoFeatures(left, right, 1, OFFSETS[:, :2])
    with pytest.raises(DrakeIbvsError):
        ProjectedStereoFeatures(left, right, 1, OFFSETS, noise_px=-1.0)
    with pytest.raises(DrakeIbvsError):
        ProjectedStereoFeatures(left, right, 1, OFFSETS, seed=-3)


def test_in_diagram_with_plant_samples_at_camera_rate() -> None:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("gripper", SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    left, right = _rig()
    sys = builder.AddSystem(
        ProjectedStereoFeatures(left, right, body.index(), OFFSETS, noise_px=0.0, period=0.1)
    )
    builder.Connect(plant.get_body_poses_output_port(), sys.GetInputPort("body_poses"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    X_WB = RigidTransform([0.0, 0.0, 0.5])
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(ctx), body, X_WB)
    sim.AdvanceTo(0.0)  # the t = 0 sample
    sctx = sys.GetMyContextFromRoot(ctx)
    f = sys.GetOutputPort("features").Eval(sctx)
    expected, _ = stereo_measurement([left, right], OFFSETS + X_WB.translation(), 0.0, None)
    np.testing.assert_array_equal(f, expected)
    sim.AdvanceTo(0.35)
    assert sctx.get_discrete_state(2).GetAtIndex(0) == 4  # t = 0, 0.1, 0.2, 0.3
