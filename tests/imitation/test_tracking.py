"""The time-indexed PD tracker (the baseline of the obstacle comparison)."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.core.episode import SATURATED
from mbi_cli.errors import InputError
from mbi_cli.imitation.tracking import TrackingController, position_velocity_pairs


def test_pairs_positions_with_their_velocities():
    names = ["alpha", "alpha_dot", "delta", "delta_dot", "phi", "phi_dot"]
    assert position_velocity_pairs(names) == [(0, 1), (2, 3), (4, 5)]
    with pytest.raises(InputError, match="'phi' has no velocity"):
        position_velocity_pairs(["phi", "x_dot"])


def test_pd_law_time_index_and_saturation():
    traj = np.array([[0.0, 0.0, 1.0, 0.0], [0.1, 1.0, 1.1, 2.0], [0.2, 1.0, 1.3, 2.0]])
    tr = TrackingController(traj, ["a", "a_dot", "b", "b_dot"], kp=[10, 20], kd=[1, 2],
                            u_low=[-5, -5], u_high=[5, 5])  # fmt: skip
    des, u, fl = tr.act(np.array([0.0, 0.0, 1.0, 0.0]))
    np.testing.assert_array_equal(des, traj[1])
    np.testing.assert_allclose(u, [10 * 0.1 + 1 * 1.0, 5.0])  # 20 * 0.1 + 2 * 2 = 6 -> 5
    assert fl == SATURATED
    des, u, fl = tr.act(np.array([0.2, 1.0, 1.3, 2.0]))
    np.testing.assert_array_equal(des, traj[2])
    np.testing.assert_array_equal(u, [0.0, 0.0])  # on the trajectory: no error, no input
    assert fl == 0
    des, u, fl = tr.act(np.zeros(4))  # cyclic: after the last sample comes the first
    np.testing.assert_array_equal(des, traj[0])
    np.testing.assert_allclose(u, [0.0, 5.0])  # 20 * 1.0 = 20 -> 5
    assert fl == SATURATED
    # velocity error alone: the D term acts on desired minus *measured* velocity
    tr.reset()
    des, u, fl = tr.act(np.array([0.1, 0.5, 1.1, 1.5]))
    np.testing.assert_allclose(u, [1 * (1.0 - 0.5), 2 * (2.0 - 1.5)])
    assert fl == 0
    tr.reset()
    np.testing.assert_array_equal(tr.act(np.zeros(4))[0], traj[1])
