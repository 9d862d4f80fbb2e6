"""Any closed arm path: ``teacher.path.kind: waypoints``, a periodic cubic spline through
end-effector points, checked against the workspace and the joint limits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.plants import record_demos
from mbi_cli.plants.edro.sim import EdroParams, JointLimits, inverse_kinematics
from mbi_cli.plants.edro.spec import FIGURE_EIGHT
from mbi_cli.plants.edro.teacher import (
    WaypointPath,
    check_waypoints,
    demo_end_effector_path,
    edro_path_from_config,
    edro_teacher_start,
    record_edro_demos,
)

from ..paths import ROOT

CONFIGS = ROOT / "configs"
EDRO = CONFIGS / "edro.yaml"
FIGURE8 = CONFIGS / "edro-figure8.yaml"
#: A square in the plane x = 0.30 (y, z +-6 cm around (0, 0.30)); its spline bulges out.
SQUARE = [[0.30, 0.06, 0.36], [0.30, -0.06, 0.36], [0.30, -0.06, 0.24], [0.30, 0.06, 0.24]]


def _points_set(points) -> str:
    return f"teacher.path.waypoints.points={json.dumps(points)}"


def test_the_spline_passes_through_the_points_in_order_from_the_first():
    path = WaypointPath(FIGURE_EIGHT)
    s = path.waypoint_s()
    np.testing.assert_allclose(path.point(s), np.array(FIGURE_EIGHT), atol=1e-9)
    assert s[0] == 0.0 and np.all(np.diff(s) > 0) and s[-1] < 2 * math.pi
    np.testing.assert_allclose(path.point(0.0), FIGURE_EIGHT[0], atol=1e-12)
    assert path.kind == "waypoints" and len(path.sample(100)) == 100


def test_the_path_is_closed_periodic_and_smooth_at_the_start():
    path = WaypointPath(FIGURE_EIGHT)
    np.testing.assert_allclose(path.point(2 * math.pi), path.point(0.0), atol=1e-12)
    np.testing.assert_allclose(path.point(4 * math.pi + 1.0), path.point(1.0), atol=1e-12)
    h = 1e-3  # one-sided differences on both sides of s = 0 agree: C1 and C2 there
    before = (path.point(0.0) - path.point(-h)) / h
    after = (path.point(h) - path.point(0.0)) / h
    np.testing.assert_allclose(before, after, atol=2e-3 * np.abs(after).max())
    acc_before = (path.point(0.0) - 2 * path.point(-h) + path.point(-2 * h)) / h**2
    acc_after = (path.point(2 * h) - 2 * path.point(h) + path.point(0.0)) / h**2
    np.testing.assert_allclose(acc_before, acc_after, atol=0.02 * np.abs(acc_after).max())


def test_the_hand_moves_at_constant_speed_along_the_path():
    path = WaypointPath(FIGURE_EIGHT)
    s = np.linspace(0.0, 2 * math.pi, 20001)
    step = np.linalg.norm(np.diff(path.point(s), axis=0), axis=1)
    speed = step / np.diff(s)
    np.testing.assert_allclose(speed, path.length / (2 * math.pi), rtol=0.01)
    assert 0.7 < path.length < 0.8  # the figure-eight, ~0.75 m around


def test_a_figure_eight_crosses_itself_with_two_directions():
    path = WaypointPath(FIGURE_EIGHT)
    s = path.waypoint_s()
    np.testing.assert_allclose(path.point(s[4]), path.point(s[12]), atol=1e-12)
    h = 1e-4
    t4 = path.point(s[4] + h) - path.point(s[4] - h)
    t12 = path.point(s[12] + h) - path.point(s[12] - h)
    cos = t4 @ t12 / np.linalg.norm(t4) / np.linalg.norm(t12)
    assert cos < 0.5  # the two passes cross at an angle, not tangentially


def test_an_explicitly_closed_list_is_the_same_path():
    closed = WaypointPath((*FIGURE_EIGHT, FIGURE_EIGHT[0]))
    assert closed == WaypointPath(FIGURE_EIGHT)
    np.testing.assert_allclose(closed.sample(50), WaypointPath(FIGURE_EIGHT).sample(50))


def test_degenerate_lists_are_clear_errors():
    with pytest.raises(InputError, match=r"at least 3 waypoints, got 2"):
        WaypointPath(((0.3, 0.0, 0.3), (0.3, 0.1, 0.3)))
    with pytest.raises(InputError, match=r"waypoints 1 and 2 coincide"):
        WaypointPath(((0.3, 0.0, 0.3), (0.3, 0.1, 0.3), (0.3, 0.1, 0.3), (0.25, 0.05, 0.3)))
    with pytest.raises(InputError, match=r"waypoint 1 .* not finite"):
        WaypointPath(((0.3, 0.0, 0.3), (0.3, math.nan, 0.3), (0.25, 0.05, 0.3)))
    with pytest.raises(InputError, match=r"\[x, y, z\]"):
        WaypointPath(((0.3, 0.0), (0.3, 0.1), (0.25, 0.05)))


def test_a_waypoint_out_of_reach_is_named():
    points = [list(p) for p in FIGURE_EIGHT]
    points[5] = [0.70, -0.05, 0.32]  # 0.74 m from the shoulder; the arm reaches 0.55 m
    with pytest.raises(InputError, match=r"^here: waypoint 5 \[0\.7, -0\.05, 0\.32\] is out of "
                                         r"reach: it is 0\.7\d+ m from the shoulder"):  # fmt: skip
        check_waypoints(WaypointPath(points), where="here")
    with pytest.raises(ConfigError, match=r"teacher\.path\.waypoints\.points: .*waypoint 5 .*out "
                                          r"of reach"):  # fmt: skip
        load_config(FIGURE8, [_points_set(points)])
    near_axis = [[0.01, 0.0, 0.40], [0.20, 0.05, 0.35], [0.20, -0.05, 0.35]]
    with pytest.raises(InputError, match=r"waypoint 0 .* too close to the base's yaw axis"):
        check_waypoints(WaypointPath(near_axis))


def test_a_waypoint_outside_the_joint_limits_is_named():
    points = [list(p) for p in FIGURE_EIGHT]
    q = inverse_kinematics(np.array(points))
    hi = float(np.sort(q[:, 2])[-3]) + 1e-4  # the two most bent waypoints (2, 10) are beyond
    tight = JointLimits(phi=(float(q[:, 2].min()) - 0.01, hi))
    first = int(np.flatnonzero(q[:, 2] > hi)[0])
    with pytest.raises(InputError, match=rf"waypoint {first} \[.*\] is outside the joint "
                                         r"limits: joint phi would be \d\.\d+ rad"):  # fmt: skip
        check_waypoints(WaypointPath(points), joint_limits=tight)
    lo, hi = tight.phi
    with pytest.raises(ConfigError, match=r"teacher\.path\.waypoints\.points: .*waypoint \d+ .*"
                                          r"joint phi"):  # fmt: skip
        load_config(FIGURE8, [f"plant.joint_limits.phi=[{lo}, {hi}]"])


def test_the_spline_between_waypoints_is_checked_too():
    # The corners of the square are at alpha = +-0.197 rad; the spline through them bulges
    # out to ~+-0.27 rad between them.
    q = inverse_kinematics(np.array(SQUARE))
    assert np.abs(q[:, 0]).max() < 0.2
    limits = JointLimits(alpha=(-0.25, 0.25))
    check_waypoints(WaypointPath(SQUARE))  # within the default limits
    with pytest.raises(InputError, match=r"between waypoints (0 and 1|1 and 2|2 and 3|3 and 0) "
                                         r"the spline passes .* outside the joint limits: joint "
                                         r"alpha .*add one between them"):  # fmt: skip
        check_waypoints(WaypointPath(SQUARE), joint_limits=limits)
    with pytest.raises(InputError, match=r"teacher path 'waypoints': between waypoints"):
        record_edro_demos(EdroParams(), 0.05, WaypointPath(SQUARE), joint_limits=limits)


def test_the_teacher_records_three_closed_loops_along_the_spline():
    cfg = load_config(FIGURE8)
    assert cfg.teacher.path.kind == "waypoints"
    path = edro_path_from_config(cfg)
    assert path == WaypointPath(FIGURE_EIGHT)
    (demo,) = record_demos(cfg)
    assert demo.state.shape == (201, 6) and demo.direction == "waypoints"
    assert demo.source == "sim-teacher:edro-kinesthetic-waypoints"
    ee = demo_end_effector_path(demo, cfg.plant.params)
    dense = path.sample(20000)
    dist = np.linalg.norm(ee[:, None, :] - dense[None, :, :], axis=2).min(axis=1)
    assert dist.max() < 1e-4  # on the spline
    np.testing.assert_allclose(ee[-1], FIGURE_EIGHT[0], atol=1e-9)  # back at the start
    np.testing.assert_allclose(demo.state[0, 0::2], edro_teacher_start(cfg)[0::2], atol=1e-12)
    assert np.all(demo.state[0, 1::2] == 0.0)  # from rest
    # Any list of points: the square, through --set.
    sq = load_config(EDRO, ["teacher.path.kind=waypoints", _points_set(SQUARE)])
    ee = demo_end_effector_path(record_demos(sq)[0])
    np.testing.assert_allclose(np.ptp(ee, axis=0)[0], 0.0, atol=1e-12)  # in the plane x = 0.3
    assert 0.12 < np.ptp(ee[:, 1]) < 0.2  # through the corners, bulging a little


def test_bad_points_in_the_config_name_the_key():
    few = r"teacher\.path\.waypoints\.points: expected a list of points \[x, y, z\] \(m\) "
    with pytest.raises(ConfigError, match=few + r"\(at least 3\)"):
        load_config(FIGURE8, ["teacher.path.waypoints.points=[[0.3, 0.0, 0.3]]"])
    with pytest.raises(ConfigError, match=r"teacher\.path\.waypoints\.points: item 1: expected "
                                          r"a list of 3 numbers"):  # fmt: skip
        load_config(FIGURE8, ["teacher.path.waypoints.points=[[0.3, 0, 0.3], [0.3, 0.1], "
                              "[0.25, 0.05, 0.3]]"])  # fmt: skip
    with pytest.raises(ConfigError, match=r"teacher\.path\.waypoints\.points: .*waypoints 0 and "
                                          r"1 coincide"):  # fmt: skip
        load_config(FIGURE8, ["teacher.path.waypoints.points=[[0.3, 0, 0.3], [0.3, 0, 0.3], "
                              "[0.25, 0.05, 0.3]]"])  # fmt: skip
    with pytest.raises(ConfigError, match=r"teacher\.path\.kind: expected one of tilted_loop, "
                                          r"circle, waypoints"):  # fmt: skip
        load_config(FIGURE8, ["teacher.path.kind=spiral"])
