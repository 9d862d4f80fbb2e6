"""The pendulum's sensor model as a rig has it: encoder quantisation, velocity by differencing
(optionally low-pass filtered), Gaussian noise, measurement delay; used by the plant and by
the teacher's recording alike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.angles import wrap_angle
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.plants import make_plant, record_demos
from mbi_cli.plants.pendulum.sim import Pendulum
from mbi_cli.plants.pendulum.teacher import record_pendulum_demos

from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
TS = 0.03
INPUTS = 3.0 * np.sin(np.arange(120) * 0.35)  # a rich input sequence, V


def drive(plant: Pendulum, start=(-3.0, 0.4), seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Measured and true states over INPUTS, each shape (121, 2)."""
    meas, true = [], []
    s, info = plant.reset(seed=seed, state=list(start))
    meas.append(s)
    true.append(info["true_state"])
    for u in INPUTS:
        s, _ = plant.step(float(u))
        meas.append(s)
        true.append(plant.true_state)
    return np.array(meas), np.array(true)


def test_the_encoder_reads_whole_counts():
    counts = 1024
    q = 2 * math.pi / counts
    meas, true = drive(Pendulum(encoder_counts=counts))
    np.testing.assert_allclose(meas[:, 0] / q, np.round(meas[:, 0] / q), atol=1e-9)
    err = np.abs(wrap_angle(meas[:, 0] - true[:, 0]))
    assert err.max() <= q / 2 + 1e-12 and err.max() > q / 4  # rounded, not truncated to 0
    np.testing.assert_array_equal(meas[:, 1], true[:, 1])  # a tachometer is not quantised


def test_differenced_velocity_is_the_wrapped_backward_difference_of_the_readings():
    counts = 1024
    plant = Pendulum(encoder_counts=counts, velocity="difference")
    # start near the seam moving through it: the difference must wrap, not jump by 2 pi / Ts
    meas, true = drive(plant, start=(3.1, 6.0))
    d = wrap_angle(np.diff(meas[:, 0]))
    np.testing.assert_allclose(meas[1:, 1], d / TS, atol=1e-9)
    assert np.any(np.abs(np.diff(meas[:, 0])) > math.pi)  # the seam was crossed
    assert np.all(np.abs(meas[:, 1]) < 40)
    # it lags: the backward difference is the mean velocity over the last period
    mean_v = wrap_angle(np.diff(true[:, 0])) / TS
    q = 2 * math.pi / counts
    assert np.max(np.abs(meas[1:, 1] - mean_v)) <= q / TS + 1e-9
    # the first reading differences against a virtual reading one period back along the
    # initial velocity (not 0)
    assert abs(meas[0, 1] - 6.0) < q / TS + 1e-9


def test_the_velocity_filter_is_a_first_order_low_pass():
    tau = 0.1
    raw = Pendulum(velocity="difference")
    filt = Pendulum(velocity="difference", velocity_filter_s=tau)
    m_raw, _ = drive(raw)
    m_f, _ = drive(filt)
    a = 1 - math.exp(-TS / tau)
    expect = [m_raw[0, 1]]
    for v in m_raw[1:, 1]:
        expect.append(expect[-1] + a * (v - expect[-1]))
    np.testing.assert_allclose(m_f[:, 1], expect, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(m_f[:, 0], m_raw[:, 0])


def test_angle_noise_reaches_the_differenced_velocity_without_seam_jumps():
    std = 0.01
    plant = Pendulum(noise_std=(std, 0.0), velocity="difference")
    plant.reset(seed=3, state=[-math.pi, 0.0])  # hanging at rest stays there, on the seam
    v = np.array([plant.step(0.0)[0][1] for _ in range(3000)])
    # the readings straddle +-pi, but the difference is wrapped: sqrt(2) std / Ts
    assert abs(np.std(v) / (math.sqrt(2) * std / TS) - 1) < 0.05
    assert np.max(np.abs(v)) < 8 * math.sqrt(2) * std / TS


def test_one_sample_of_delay_returns_the_previous_measurement():
    now = Pendulum(encoder_counts=4096, velocity="difference", noise_std=(0.002, 0.05))
    late = Pendulum(
        encoder_counts=4096, velocity="difference", noise_std=(0.002, 0.05), delay_steps=1
    )
    m_now, t_now = drive(now, seed=5)
    m_late, t_late = drive(late, seed=5)
    np.testing.assert_array_equal(t_late, t_now)  # the plant itself is the same
    np.testing.assert_array_equal(m_late[0], m_now[0])  # reset: the initial reading
    np.testing.assert_array_equal(m_late[1:], m_now[:-1])  # then one period late


def test_two_samples_of_delay():
    now, late = Pendulum(), Pendulum(delay_steps=2)
    m_now, _ = drive(now)
    m_late, _ = drive(late)
    np.testing.assert_array_equal(m_late[:3], np.tile(m_now[0], (3, 1)))
    np.testing.assert_array_equal(m_late[2:], m_now[:-2])


def test_bad_sensor_arguments_are_refused():
    for kwargs in ({"velocity": "tacho"}, {"velocity_filter_s": -1.0}, {"delay_steps": 0.5}):
        with pytest.raises(InputError):
            Pendulum(**kwargs)


def test_the_config_section_and_its_defaults():
    cfg = load_config(CONFIG)
    s = cfg.plant.sensor
    assert (s.noise_std, s.encoder_counts, s.velocity, s.velocity_filter_s, s.delay_samples) == (
        None, None, "true", None, 0,
    )  # fmt: skip
    cfg = load_config(
        CONFIG,
        [
            "plant.sensor.encoder_counts=1024",
            "plant.sensor.velocity=difference",
            "plant.sensor.velocity_filter_s=0.05",
            "plant.sensor.delay_samples=1",
        ],
    )
    plant = make_plant(cfg)
    assert (plant.encoder_counts, plant.velocity, plant.delay_steps) == (1024, "difference", 1)
    assert load_config(CONFIG, ["plant.sensor.velocity=true"]).plant.sensor.velocity == "true"
    with pytest.raises(ConfigError, match=r"plant.sensor.velocity: expected one of true"):
        load_config(CONFIG, ["plant.sensor.velocity=tacho"])
    with pytest.raises(ConfigError, match=r"plant.sensor.delay_samples"):
        load_config(CONFIG, ["plant.sensor.delay_samples=-1"])


def test_the_teacher_records_through_the_same_sensor():
    counts = 1024
    q = 2 * math.pi / counts
    cfg = load_config(
        CONFIG,
        [
            "teacher.n_per_direction=1",
            f"plant.sensor.encoder_counts={counts}",
            "plant.sensor.velocity=difference",
            "plant.sensor.delay_samples=1",
        ],
    )
    demos = record_demos(cfg)
    plain = record_pendulum_demos(n_per_direction=1, encoder_counts=counts, velocity="difference")
    for d, p in zip(demos, plain, strict=True):
        np.testing.assert_allclose(d.state[:, 0] / q, np.round(d.state[:, 0] / q), atol=1e-9)
        np.testing.assert_allclose(d.state[1:, 1], wrap_angle(np.diff(d.state[:, 0])) / 0.03)
        # a delayed sensor records the same readings, one period later: the demo still
        # starts at the start state and is as long
        np.testing.assert_array_equal(d.state, p.state)
