"""TrueImageJacobian: the exact image Jacobian from the model — a labelled GROUND-TRUTH baseline.

**This is the only place where ground truth enters the servo loop**, and only when the scenario
asks for it (``jacobian: true`` and its variants, ``--jacobian true``): the "true Jacobian"
baseline of the paper's Fig. 7a (plain IBVS with the exact J still drives the gripper out of
the image). It reads the true cameras, the LED positions on the gripper and the arm's
kinematics. The paper's method never uses it: its J comes from
:class:`~drake_ibvs.systems.broyden_jacobian_estimator.BroydenJacobianEstimator` (pixels and
joint readings only, docs/design.md §1).

Where J is taken (``at``, the interaction-matrix policy of ViSP's ``vpServo``):

* ``"current"``: J(q) at every sample (``jacobian: true``);
* ``"desired"``: J(q_goal), constant for the whole run (``jacobian: true-desired``) — the
  conventional IBVS the paper describes in §II-C ("often considered as a constant matrix
  during the entire servoing task"; Espiau, Chaumette & Rives 1992);
* ``"mean"``: (J(q) + J(q_goal)) / 2 (``jacobian: true-mean``; Malis 2004).

Ports (M LEDs, N = 6 joints):

* input ``joint_positions`` (N): q (rad);
* output ``jacobian`` (4M * N): J = ds/dq, row-major (``J.reshape(4 * M, N)``), rows in feature
  order [u_L1, v_L1, ..., u_LM, v_LM, u_R1, ..., v_RM] — the convention of the estimator's
  ``jacobian`` port. Direct feed-through, computed on demand (the controller evaluates it once
  per camera period).

Maths, for LED i at p_W (world) seen by a camera with rotation R_CW, p_C = R_CW p_W + p_CW:

    u = fx x / z + cx,  v = fy y / z + cy,
    d(u, v)/d p_C = [[fx / z, 0, -fx x / z^2], [0, fy / z, -fy y / z^2]]   (2 x 3),
    d(u, v)/dq = d(u, v)/d p_C  R_CW  Jv_i                                 (2 x N),

with Jv_i (3 x N) = ``MultibodyPlant.CalcJacobianTranslationalVelocity`` of the LED centre
(w.r.t. q-dot, expressed in the world). A point at or behind a camera gives NaN rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import BasicVector, Context

from drake_ibvs.control.modes import JACOBIAN_POLICIES
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem
from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = ["JACOBIAN_POLICIES", "TrueImageJacobian", "pinhole_projection_jacobian"]



def pinhole_projection_jacobian(
    camera: PinholeCamera, points_W: np.ndarray, point_jacobians_W: np.ndarray
) -> np.ndarray:
    """d(u, v)/dq of M world points through one pinhole camera.

    Args:
        camera: the (true) camera.
        points_W: (M, 3) point positions in the world (m).
        point_jacobians_W: (M, 3, N) d p_W / dq of every point (m/rad).

    Returns:
        (2M, N) rows [u_1, v_1, ..., u_M, v_M] (px/rad); NaN rows for points with depth <= 0.
    """
    p_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
    Jp = np.asarray(point_jacobians_W, dtype=float)
    X_CW = camera.X_CW
    R_CW = X_CW[:3, :3]
    p_C = p_W @ R_CW.T + X_CW[:3, 3]  # (M, 3)
    x, y, z = p_C.T
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.where(z > 0, 1.0 / z, np.nan)
    m = p_C.shape[0]
    D = np.zeros((m, 2, 3))  # d(u, v)/d p_C
    D[:, 0, 0] = camera.fx * inv_z
    D[:, 0, 2] = -camera.fx * x * inv_z**2
    D[:, 1, 1] = camera.fy * inv_z
    D[:, 1, 2] = -camera.fy * y * inv_z**2
    J = D @ R_CW @ Jp  # (M, 2, 3) @ (3, 3) @ (M, 3, N) -> (M, 2, N)
    return J.reshape(2 * m, -1)


class TrueImageJacobian(NoWitnessLeafSystem):
    """GROUND-TRUTH BASELINE: the exact stereo image Jacobian ds/dq from the model.

    Only for the "true Jacobian" baseline (module docstring); the paper's method estimates J
    on line instead.

    Args:
        plant: the finalized plant carrying the arm and the LED frames (kept by reference; a
            private context of it is used for the kinematics).
        arm: the arm's model instance; ``joint_positions`` are its N positions.
        led_frames: M frames at the LED centres (``RobotModel.led_frames``).
        left, right: the true cameras.
        at: "current", "desired" or "mean" (module docstring).
        goal_q: q_goal (N,), needed by "desired" and "mean".
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        arm: ModelInstanceIndex,
        led_frames: Sequence[Frame],
        left: PinholeCamera,
        right: PinholeCamera,
        at: str = "current",
        goal_q: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        if at not in JACOBIAN_POLICIES:
            raise DrakeIbvsError(
                f"at must be one of {JACOBIAN_POLICIES} (where J is taken), got {at!r}."
            )
        if at != "current" and goal_q is None:
            raise DrakeIbvsError(f"at={at!r} takes J at the goal: give goal_q.")
        if not plant.is_finalized():
            raise DrakeIbvsError("TrueImageJacobian needs a finalized MultibodyPlant.")
        if len(led_frames) == 0:
            raise DrakeIbvsError("TrueImageJacobian needs at least one LED frame.")
        for cam in (left, right):
            if not isinstance(cam, PinholeCamera):
                raise DrakeIbvsError("left and right must be PinholeCamera instances.")
        self._plant = plant
        self._arm = arm
        self._cameras = (left, right)
        self._plant_context = plant.CreateDefaultContext()
        self._num_joints = plant.num_positions(arm)
        if plant.num_velocities(arm) != self._num_joints:
            raise DrakeIbvsError("TrueImageJacobian expects an arm with nq = nv (revolute joints).")
        # All LEDs on one body: one Jacobian call for all of them.
        bodies = {f.body().index() for f in led_frames}
        if len(bodies) != 1:
            raise DrakeIbvsError("TrueImageJacobian expects every LED frame on the same body.")
        self._body_frame = led_frames[0].body().body_frame()
        self._p_BL = np.array(
            [f.GetFixedPoseInBodyFrame().translation() for f in led_frames]
        ).T  # (3, M)
        # Columns of the full-plant Jacobian that belong to the arm's velocities.
        selector = np.arange(plant.num_velocities(), dtype=float)
        self._columns = plant.GetVelocitiesFromArray(arm, selector).astype(int)
        self._num_points = len(led_frames)
        n_out = 4 * self._num_points * self._num_joints
        self._q_port = self.DeclareVectorInputPort("joint_positions", self._num_joints)
        self._at = at
        self._goal_jacobian = None if at == "current" else self.jacobian_at(goal_q)
        self.DeclareVectorOutputPort("jacobian", n_out, self._calc_jacobian)

    @property
    def num_points(self) -> int:
        """M."""
        return self._num_points

    def jacobian_at(self, q: np.ndarray) -> np.ndarray:
        """J (4M, N) at joint positions q (N,), rows left-image points then right."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self._num_joints,):
            raise DrakeIbvsError(f"q must have {self._num_joints} entries, got {q.size}.")
        plant, ctx = self._plant, self._plant_context
        plant.SetPositions(ctx, self._arm, q)
        world = plant.world_frame()
        Jv = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kQDot, self._body_frame, self._p_BL, world, world
        )  # (3M, nv), point-major
        Jv = Jv[:, self._columns].reshape(self._num_points, 3, self._num_joints)
        X_WB = plant.CalcRelativeTransform(ctx, world, self._body_frame)
        p_W = (X_WB.rotation().matrix() @ self._p_BL).T + X_WB.translation()
        return np.vstack([pinhole_projection_jacobian(cam, p_W, Jv) for cam in self._cameras])

    @property
    def at(self) -> str:
        """Where J is taken: "current", "desired" or "mean"."""
        return self._at

    def _calc_jacobian(self, context: Context, output: BasicVector) -> None:
        if self._at == "desired":
            J = self._goal_jacobian
        else:
            J = self.jacobian_at(self._q_port.Eval(context))
            if self._at == "mean":
                J = 0.5 * (J + self._goal_jacobian)
        output.SetFromVector(J.ravel())
