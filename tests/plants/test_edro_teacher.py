"""The EdRo kinesthetic teacher: closed 3-D paths by inverse kinematics, states only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.plants import record_demos
from mbi_cli.plants.edro.sim import EdroParams, JointLimits, check_joint_limits, end_effector
from mbi_cli.plants.edro.teacher import (
    EdroPath,
    demo_end_effector_path,
    edro_path_from_config,
    edro_teacher_start,
    hand_phase,
    record_edro_demos,
)

from ..paths import ROOT

EDRO = ROOT / "configs" / "edro.yaml"
PATHS = ("tilted_loop", "circle")


def _config(kind: str, *overrides: str):
    return load_config(EDRO, [f"teacher.path.kind={kind}", *overrides])


def _nearest_distance(points: np.ndarray, path: EdroPath) -> np.ndarray:
    """Distance from each point (n, 3) to the nearest of 5000 points of the path, m."""
    dense = path.sample(5000)
    d = np.linalg.norm(points[:, None, :] - dense[None, :, :], axis=2)
    return d.min(axis=1)


def _loops(points: np.ndarray, path: EdroPath) -> float:
    """Turns of the points around the path's centre, in the path's own coordinates."""
    e1, e2 = path.axes
    rel = points - np.asarray(path.center)
    angle = np.unwrap(np.arctan2(rel @ e2 / path.radii[1], rel @ e1 / path.radii[0]))
    return abs(angle[-1] - angle[0]) / (2 * math.pi)


@pytest.mark.parametrize("kind", PATHS)
def test_demo_is_about_200_state_only_samples_of_three_closed_loops(kind):
    cfg = _config(kind)
    (demo,) = record_demos(cfg)
    assert isinstance(demo, Demo)
    assert demo.state.shape == (201, 6) and demo.n_transitions == 200
    np.testing.assert_allclose(demo.t, 0.05 * np.arange(201))
    assert demo.direction == kind and demo.source == f"sim-teacher:edro-kinesthetic-{kind}"
    assert not hasattr(demo, "u") and not hasattr(demo, "actions")  # states only
    path = edro_path_from_config(cfg)
    ee = demo_end_effector_path(demo, cfg.plant.params)
    assert ee.shape == (201, 3)
    # Closed: back at the start point, at the start angles.
    assert np.linalg.norm(ee[-1] - ee[0]) < 1e-9
    np.testing.assert_allclose(demo.state[-1, 0::2], demo.state[0, 0::2], atol=1e-9)
    # Three loops in 10 s, on the path (sensor off: exactly, up to the dense sampling).
    assert _loops(ee, path) == pytest.approx(3.0, abs=1e-6)
    assert _nearest_distance(ee, path).max() < 1e-4
    # Starts at rest (the hand picks the arm up), and the configured start is that state.
    np.testing.assert_array_equal(demo.state[0, 1::2], 0.0)
    np.testing.assert_allclose(edro_teacher_start(cfg), demo.state[0], atol=1e-12)
    check_joint_limits(demo.state, cfg.plant.joint_limits, "demo")


@pytest.mark.parametrize("kind", PATHS)
def test_velocities_are_differenced_angles_and_the_motion_is_smooth_and_periodic(kind):
    (demo,) = record_demos(_config(kind))
    s = demo.state
    np.testing.assert_allclose(s[1:, 1::2], np.diff(s[:, 0::2], axis=0) / 0.05, atol=1e-12)
    # Smooth: a hand, not a jerk (largest change of velocity per sample).
    assert np.abs(np.diff(s[:, 1::2], axis=0)).max() < 0.3
    # Periodic after the hand's speed-up: one loop later the state repeats.
    w0 = 2 * math.pi * 3 / (10.0 - 0.25)
    period = 2 * math.pi / w0  # 3.25 s = 65 samples
    k = int(round(period / 0.05))
    assert math.isclose(k * 0.05, period, abs_tol=1e-9)
    np.testing.assert_allclose(s[20 + k :], s[20:-k], atol=1e-9)
    # Every joint takes part.
    assert np.all(np.ptp(s[:, 0::2], axis=0) > 0.3)


def test_the_two_paths_have_the_configured_sizes():
    loop = edro_path_from_config(_config("tilted_loop"))
    circle = edro_path_from_config(_config("circle"))
    assert loop == EdroPath("tilted_loop", (0.28, 0.0, 0.30), (0.12, 0.10), 30.0)
    assert circle == EdroPath("circle", (0.30, 0.0, 0.25), (0.08, 0.08), 0.0)
    ee_loop = demo_end_effector_path(record_demos(_config("tilted_loop"))[0])
    ee_circle = demo_end_effector_path(record_demos(_config("circle"))[0])
    # The loop spans 24 cm sideways and 10 cm x 2 tilted by 30 degrees: 17 cm forward and
    # 10 cm up; the circle 16 cm across at a constant height.
    np.testing.assert_allclose(np.ptp(ee_loop, axis=0), [0.2 * math.cos(math.pi / 6), 0.24, 0.1],
                               atol=2e-3)  # fmt: skip
    np.testing.assert_allclose(np.ptp(ee_circle, axis=0), [0.16, 0.16, 0.0], atol=2e-3)
    c = _config("circle", "teacher.path.circle.radius=0.05", "teacher.path.loops=2")
    ee = demo_end_effector_path(record_demos(c)[0])
    np.testing.assert_allclose(np.ptp(ee, axis=0), [0.1, 0.1, 0.0], atol=2e-3)
    assert _loops(ee, edro_path_from_config(c)) == pytest.approx(2.0, abs=1e-6)


def test_encoder_model_applies_to_the_demo_too():
    cfg = _config("tilted_loop", "plant.sensor.encoder_counts=4096")
    (demo,) = record_demos(cfg)
    quantum = 2 * math.pi / 4096
    a = demo.state[:, 0::2] / quantum
    np.testing.assert_allclose(a, np.round(a), atol=1e-9)
    ee = demo_end_effector_path(demo)
    assert _nearest_distance(ee, edro_path_from_config(cfg)).max() < 3e-3  # within a few mm
    noisy = _config("tilted_loop", "plant.sensor.noise_std=[1e-3, 1e-3, 1e-3]")
    d1, d2 = record_demos(noisy)[0], record_demos(noisy)[0]
    np.testing.assert_array_equal(d1.state, d2.state)  # teacher.seed fixes the noise
    d3 = record_demos(load_config(EDRO, ["plant.sensor.noise_std=[1e-3, 1e-3, 1e-3]",
                                         "teacher.seed=1"]))[0]  # fmt: skip
    assert not np.array_equal(d1.state, d3.state)
    np.testing.assert_allclose(d1.state[1:, 1::2], np.diff(d1.state[:, 0::2], axis=0) / 0.05)


def test_joint_limit_violations_are_detected():
    path = EdroPath("tilted_loop", (0.28, 0.0, 0.30), (0.12, 0.10), 30.0)
    tight = JointLimits(alpha=(-0.3, 0.5))
    with pytest.raises(
        InputError, match=r"^teacher path 'tilted_loop': sample \d+ violates the joint limit of "
        r"alpha: -0\.\d+ rad is outside \[-0\.3, 0\.5\]"
    ):  # fmt: skip
        record_edro_demos(EdroParams(), 0.05, path, joint_limits=tight)
    # Through the config: the error names the file and the key.
    with pytest.raises(ConfigError, match=r"teacher\.path\.tilted_loop: .*joint limit of alpha"):
        load_config(EDRO, ["plant.joint_limits.alpha=[-0.3, 0.5]"])
    # A demonstration read from elsewhere is checked the same way.
    (demo,) = record_demos(load_config(EDRO))
    with pytest.raises(InputError, match=r"^demos\.h5: demo_000: sample \d+ violates"):
        check_joint_limits(demo.state, tight, "demos.h5: demo_000")


def test_unreachable_or_degenerate_paths_are_clear_errors():
    far = EdroPath("circle", (0.5, 0.0, 0.3), (0.15, 0.15), 0.0)
    with pytest.raises(InputError, match=r"^teacher path 'circle': the point .* out of reach"):
        record_edro_demos(path=far)
    around_axis = EdroPath("circle", (0.0, 0.0, 0.45), (0.1, 0.1), 0.0)
    with pytest.raises(InputError, match=r"joint alpha jumps .* too close to the base's axis"):
        record_edro_demos(path=around_axis)
    with pytest.raises(InputError, match=r"fewer than 2 periods"):
        record_edro_demos(duration=0.05)
    with pytest.raises(InputError, match=r"shape \(n, 6\)"):
        demo_end_effector_path(np.zeros((5, 2)))


def test_hand_phase_starts_at_rest_and_ends_after_the_loops():
    t = np.linspace(-1.0, 10.0, 110001)
    s = hand_phase(t, 10.0, 3.0, 0.5)
    assert np.all(s[t <= 0] == 0.0)
    assert s[-1] == pytest.approx(6 * math.pi, abs=1e-12)
    speed = np.gradient(s, t)
    assert np.all(np.diff(s) >= 0) and np.abs(np.diff(speed)).max() < 1e-3  # C1: no kink
    w0 = 6 * math.pi / 9.75
    assert speed[t > 0.6].min() == pytest.approx(w0, rel=1e-6)
    assert hand_phase(np.array([2.0]), 10.0, 3.0, 0.0)[0] == pytest.approx(2 * 6 * math.pi / 10)


def test_end_effector_path_of_a_demo_is_forward_kinematics():
    (demo,) = record_demos(load_config(EDRO))
    np.testing.assert_allclose(demo_end_effector_path(demo), end_effector(demo.state[:, 0::2]))
    np.testing.assert_allclose(demo_end_effector_path(demo.state), demo_end_effector_path(demo))
