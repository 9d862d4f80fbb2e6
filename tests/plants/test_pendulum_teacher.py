"""The simulated pendulum teacher and the time-optimal reference figure."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mbi_cli.core.angles import wrap_angle
from mbi_cli.core.demo import Demo
from mbi_cli.errors import PlantError
from mbi_cli.plants import Pendulum, PendulumParams
from mbi_cli.plants.pendulum.teacher import (
    PendulumTeacher,
    bang_bang_min_time,
    final_direction,
    record_pendulum_demos,
    swing_up_time,
)

TS = 0.03


@pytest.fixture(scope="module")
def demos() -> list[Demo]:
    return record_pendulum_demos(PendulumParams(), TS, n_per_direction=5, duration=2.0, seed=0)


@pytest.fixture(scope="module")
def min_time():
    return bang_bang_min_time(PendulumParams(), TS)


def test_ten_demos_five_each_way_660_transitions(demos):
    assert len(demos) == 10
    assert [d.direction for d in demos].count("cw") == 5
    assert [d.direction for d in demos].count("ccw") == 5
    assert sum(d.n_transitions for d in demos) == 660
    for d in demos:
        assert d.t.shape == (67,) and d.state.shape == (67, 2)
        np.testing.assert_allclose(d.t, TS * np.arange(67))
        assert final_direction(d.state) == d.direction


def test_demos_start_near_hanging_and_end_balanced(demos):
    for d in demos:
        assert abs(wrap_angle(d.state[0, 0] - math.pi)) <= 0.2 + 1e-12
        assert abs(d.state[0, 1]) <= 0.3
        last = d.t >= d.t[-1] - 0.3 - 1e-9
        assert np.all(np.abs(d.state[last, 0]) <= 0.1)
        assert np.all(-math.pi <= d.state[:, 0]) and np.all(d.state[:, 0] < math.pi)
        assert swing_up_time(d.state, TS) <= 2.0 - 0.3


def test_demos_hold_states_only(demos):
    names = {f.name for f in dataclasses.fields(Demo)}
    assert names == {"t", "state", "direction", "source"}
    d = demos[0]
    assert not d.state.flags.writeable and not d.t.flags.writeable
    assert d.source


def test_demos_are_deterministic_given_the_seed(demos):
    again = record_pendulum_demos(PendulumParams(), TS, seed=0)
    other = record_pendulum_demos(PendulumParams(), TS, seed=1)
    for a, b in zip(demos, again, strict=True):
        np.testing.assert_array_equal(a.state, b.state)
        assert a.direction == b.direction
    assert not np.array_equal(demos[0].state, other[0].state)


def test_demos_record_measured_states_when_a_sensor_is_modelled():
    counts = 1024
    q = 2 * math.pi / counts
    demos = record_pendulum_demos(n_per_direction=1, seed=0, encoder_counts=counts)
    for d in demos:
        steps = d.state[:, 0] / q
        assert np.allclose(steps, np.round(steps), atol=1e-6)


def test_teacher_that_cannot_finish_says_so():
    with pytest.raises(PlantError, match="swing-up"):
        record_pendulum_demos(n_per_direction=1, duration=0.5, max_attempts=2)


def test_teacher_respects_voltage_limit():
    teacher = PendulumTeacher(PendulumParams(), TS, u_max=3.0)
    teacher.reset(first_push=1)
    rng = np.random.default_rng(0)
    for s in rng.uniform([-math.pi, -30.0], [math.pi, 30.0], size=(500, 2)):
        assert abs(teacher(s)) <= 3.0


def test_bang_bang_minimum_time(min_time, demos):
    times = [swing_up_time(d.state, TS) for d in demos]
    assert 0.3 <= min_time.time <= 1.5
    assert min_time.time <= float(np.median(times))
    assert 1 <= len(min_time.switch_times) <= 3
    a, w = min_time.capture_state
    assert abs(a) <= 0.1


def test_bang_bang_sequence_replays_and_is_caught(min_time):
    # Replay the switching sequence at the search's resolution (2 ms) with the plant class.
    dt = 2e-3
    fine = Pendulum(Ts=dt, substeps=1)
    fine.reset(state=[math.pi, 0.0])
    n = int(round(min_time.time / dt))
    switches = np.array(min_time.switch_times)
    for i in range(n):
        k = int(np.sum(switches <= i * dt + 1e-9))
        fine.step(min_time.u_first * (1 if k % 2 == 0 else -1))
    np.testing.assert_allclose(fine.true_state, min_time.capture_state, atol=1e-6)
    # From there the teacher's stabiliser, sampled at Ts, keeps it within 0.1 rad.
    teacher = PendulumTeacher(PendulumParams(), TS)
    plant = Pendulum()
    s, _ = plant.reset(state=min_time.capture_state)
    worst = abs(s[0])
    for _ in range(int(2.0 / TS)):
        s, _ = plant.step(teacher(s))
        worst = max(worst, abs(s[0]))
    assert worst <= 0.1
    assert abs(s[0]) < 1e-2 and abs(s[1]) < 1e-1
