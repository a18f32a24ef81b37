"""The paper's stereo camera model as a sampled Drake system.

Ports
-----
- input ``body_poses``: abstract ``list[RigidTransform]`` indexed by ``BodyIndex``, as from
  ``MultibodyPlant.get_body_poses_output_port()``.
- output ``features``: (4M,) ``[u_L1, v_L1, ..., u_LM, v_LM, u_R1, v_R1, ..., u_RM, v_RM]``
  pixels, NaN where not seen.
- output ``visibility``: (2M,) 1.0 / 0.0, left points then right points.

Sampling and noise
------------------
A periodic discrete update (``period``, offset 0: the first sample is at t = 0) evaluates the
LED positions, measures them with :func:`drake_ibvs.vision.pinhole.stereo_measurement` (a
:class:`~drake_ibvs.vision.pinhole.CameraRig`) and stores the result in
discrete state; the outputs read that state. Until the first sample, features are NaN and
visibility 0.

The noise lives in the context, not in the system: sample k adds row ``k % NOISE_BLOCK`` of
the block ``np.random.default_rng([seed, k // NOISE_BLOCK]).uniform(-a, a, (NOISE_BLOCK, 2, M,
2))`` (a ``SeedSequence`` of the two integers), where k is a counter in discrete state (group
``sample_count``) and ``seed`` is a numeric parameter of the context (default: the
constructor's ``seed``; change it per context with :meth:`set_seed`). The noise of sample k is
thus a function of (seed, k) alone: a context replays the same noise every time it is
simulated from the same initial state, and it does not depend on what other contexts did.
The system keeps the last block it drew, a cache only (one generator per 64 samples instead
of one per sample, which was a quarter of a sample's cost).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, DiscreteValues

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem
from drake_ibvs.vision.pinhole import CameraRig, PinholeCamera

__all__ = ["NOISE_BLOCK", "ProjectedStereoFeatures"]

#: Samples whose noise is drawn at once (module docstring).
NOISE_BLOCK = 64


class ProjectedStereoFeatures(NoWitnessLeafSystem):
    """Pinhole projection of LED points into two cameras with rounding and uniform noise.

    Args:
        left, right: the true cameras (ground truth; only this simulator sees them).
        led_bodies: the body carrying each LED, length M, or one ``BodyIndex`` for all.
        led_offsets: (M, 3) LED positions in their body's frame, metres.
        noise_px: uniform noise bound a, pixels (paper: 3); 0 for exact projections.
        seed: default noise seed (non-negative integer), stored as a context parameter.
        period: sampling period, seconds (paper: 0.1).
        respect_image_bounds: points outside an image are not seen (NaN, visibility 0).
        round_to_pixels: round measurements to integer pixels (paper: yes).
    """

    def __init__(
        self,
        left: PinholeCamera,
        right: PinholeCamera,
        led_bodies: BodyIndex | int | Sequence[BodyIndex | int],
        led_offsets: ArrayLike,
        noise_px: float = 3.0,
        seed: int = 0,
        period: float = 0.1,
        respect_image_bounds: bool = True,
        round_to_pixels: bool = True,
    ) -> None:
        super().__init__()
        offsets = np.asarray(led_offsets, dtype=float)
        if offsets.ndim != 2 or offsets.shape[1] != 3 or offsets.shape[0] == 0:
            raise DrakeIbvsError(
                f"led_offsets must be an (M, 3) array of LED positions, got shape {offsets.shape}."
            )
        m = offsets.shape[0]
        if isinstance(led_bodies, BodyIndex | int | np.integer):
            bodies = np.full(m, int(led_bodies), dtype=int)
        else:
            bodies = np.array([int(b) for b in led_bodies], dtype=int)
        if bodies.shape != (m,):
            raise DrakeIbvsError(
                f"led_bodies has {bodies.size} entries but led_offsets has {m} LEDs; give one "
                "BodyIndex per LED (or a single one for all)."
            )
        if np.any(bodies < 0):
            raise DrakeIbvsError("led_bodies must be valid (non-negative) body indices.")
        if not (np.isfinite(noise_px) and noise_px >= 0):
            raise DrakeIbvsError(f"noise_px must be >= 0, got {noise_px}.")
        if not (np.isfinite(period) and period > 0):
            raise DrakeIbvsError(f"period must be positive, got {period}.")
        self._check_seed(seed)
        for cam in (left, right):
            if not isinstance(cam, PinholeCamera):
                raise DrakeIbvsError("left and right must be PinholeCamera instances.")

        self._cameras = (left, right)
        self._rig = CameraRig(self._cameras)
        self._bodies = bodies
        # (body, LED selection) groups, computed once: _sample runs every camera period.
        self._groups = [(int(b), bodies == b) for b in np.unique(bodies)]
        self._max_body = int(bodies.max())
        self._offsets = offsets
        self._noise_px = float(noise_px)
        self._respect_bounds = bool(respect_image_bounds)
        self._round = bool(round_to_pixels)
        self._num_points = m
        self._noise_block: tuple[tuple[int, int], np.ndarray] | None = None  # a cache only

        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses", Value[list[RigidTransform]]([])
        )
        self._seed_index = self.DeclareNumericParameter(BasicVector([float(seed)]))
        self._features_index = self.DeclareDiscreteState(np.full(4 * m, np.nan))
        self._visibility_index = self.DeclareDiscreteState(np.zeros(2 * m))
        self._count_index = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("features", self._features_index)
        self.DeclareStateOutputPort("visibility", self._visibility_index)

    # ------------------------------------------------------------------ public helpers
    @property
    def num_points(self) -> int:
        """M, the number of LEDs."""
        return self._num_points

    @property
    def cameras(self) -> tuple[PinholeCamera, PinholeCamera]:
        """(left, right) ground-truth cameras."""
        return self._cameras

    def set_seed(self, context: Context, seed: int) -> None:
        """Set the noise seed of this system in ``context`` (its own context, not the root)."""
        self._check_seed(seed)
        context.get_mutable_numeric_parameter(self._seed_index).SetAtIndex(0, float(seed))

    def led_positions_W(self, body_poses: Sequence[RigidTransform]) -> np.ndarray:
        """(M, 3) LED positions in the world from the plant's body poses."""
        n = len(body_poses)
        if self._max_body >= n:
            raise DrakeIbvsError(
                f"led_bodies {self._bodies.tolist()} index past the {n} body poses on the "
                "body_poses port; connect MultibodyPlant.get_body_poses_output_port() of the "
                "plant whose BodyIndex values were given."
            )
        if len(self._groups) == 1:  # every LED on one body (the gripper)
            X = body_poses[self._groups[0][0]].GetAsMatrix4()
            return self._offsets @ X[:3, :3].T + X[:3, 3]
        out = np.empty((self._num_points, 3))
        for b, sel in self._groups:
            X = body_poses[b].GetAsMatrix4()
            out[sel] = self._offsets[sel] @ X[:3, :3].T + X[:3, 3]
        return out

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _check_seed(seed: int) -> None:
        if int(seed) != seed or seed < 0 or seed >= 2**53:
            raise DrakeIbvsError(f"seed must be an integer in [0, 2**53), got {seed}.")

    def _noise(self, seed: int, k: int) -> np.ndarray | None:
        """(2, M, 2) pixel noise of sample k (module docstring), or None without noise."""
        if self._noise_px == 0.0:
            return None
        block, row = divmod(k, NOISE_BLOCK)
        cached = self._noise_block
        if cached is None or cached[0] != (seed, block):
            rng = np.random.default_rng([seed, block])
            size = (NOISE_BLOCK, 2, self._num_points, 2)
            cached = ((seed, block), rng.uniform(-self._noise_px, self._noise_px, size=size))
            self._noise_block = cached
        return cached[1][row]

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        points_W = self.led_positions_W(self._poses_port.Eval(context))
        seed = int(context.get_numeric_parameter(self._seed_index).GetAtIndex(0))
        k = int(context.get_discrete_state(self._count_index).GetAtIndex(0))
        features, visibility = self._rig.measure(
            points_W,
            self._noise(seed, k),
            round_to_pixels=self._round,
            respect_bounds=self._respect_bounds,
        )
        discrete_state.set_value(self._features_index, features)
        discrete_state.set_value(self._visibility_index, visibility)
        discrete_state.set_value(self._count_index, [k + 1.0])
