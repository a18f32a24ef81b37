"""Run metrics computed from logs (drake_ibvs.analysis.metrics)."""

import numpy as np

from drake_ibvs.analysis import metrics


def test_joint_error_wraps_whole_turns():
    goal = np.array([0.1, -0.2, 0.3, 0.0, 1.0, -0.5])
    assert metrics.max_joint_error(goal + [0, 0, 0, 0, 0, 2 * np.pi], goal) < 1e-12
    assert metrics.max_joint_error(goal - [4 * np.pi, 0, 0, 0, 0, 0], goal) < 1e-12
    shifted = goal + [0, 0.05, 0, 0, 0, 2 * np.pi - 0.2]
    np.testing.assert_allclose(metrics.max_joint_error(shifted, goal), 0.2)
    np.testing.assert_allclose(metrics.max_joint_error(goal + [0, 0, 3.0, 0, 0, 0], goal), 3.0)
