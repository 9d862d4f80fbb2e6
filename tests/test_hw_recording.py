"""Recording by hand through the emulator's passive mode (it replays a teacher's motion)."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.errors import InputError
from mbi_cli.hardware import (
    Calibration,
    Emulator,
    Faults,
    Layout,
    SerialPlant,
    record_hand_demo,
)
from mbi_cli.hardware.standin import JointStandIn
from mbi_cli.plants import Pendulum
from mbi_cli.teachers import record_pendulum_demos

TS = 0.02
N = 16  # samples replayed per demo: 0.3 s of the teacher's swing-up


@pytest.fixture(scope="module")
def teacher_demos():
    demos = record_pendulum_demos(Ts=TS, n_per_direction=1, duration=2.0, seed=0)
    return [d.state[:N] for d in demos]


def test_passive_pendulum_records_the_teachers_motion_with_motors_at_zero(teacher_demos):
    sim = Pendulum(Ts=TS)
    with Emulator(sim, demos=teacher_demos) as emu:
        with SerialPlant(emu.path, Layout.from_plant(sim)) as plant:
            seen = []
            for want in teacher_demos:
                rec = record_hand_demo(
                    plant,
                    duration_s=(N - 1) * TS,
                    on_sample=lambda t, s, info: seen.append((t, info)),
                )
                assert rec.stopped_by == "duration" and rec.lost == rec.filled == 0
                assert rec.demo.state.shape == (N, 2) and rec.demo.source == "hand"
                np.testing.assert_allclose(rec.demo.state, want, atol=1e-6)
                np.testing.assert_allclose(rec.demo.t, TS * np.arange(N))
            # every state frame after the reset said: motors held, moved by hand (the
            # reset's info documents no such flag)
            steps = [info["passive"] for t, info in seen if t > 0]
            assert len(steps) == 2 * (N - 1) and all(steps)
        assert np.all(emu.u_applied == 0) and emu.counters.resets == 2
        assert emu.counters.watchdog_trips == 0  # the recorder keeps sending zero


def test_recording_stops_on_request_and_fills_lost_samples(teacher_demos):
    sim = Pendulum(Ts=TS)
    with Emulator(sim, demos=teacher_demos, faults=Faults(drop=0.2, seed=5)) as emu:
        with SerialPlant(emu.path, Layout.from_plant(sim)) as plant:
            rec = record_hand_demo(plant, duration_s=(N - 1) * TS)
            n = []
            stopped = record_hand_demo(plant, stop=lambda: len(n) >= 5,
                                       on_sample=lambda t, s, i: n.append(t))  # fmt: skip
    assert rec.lost > 0 and rec.filled == rec.lost and rec.demo.state.shape == (N, 2)
    err = np.abs(rec.demo.state - teacher_demos[0])
    assert err[:, 0].max() < 0.05 and err[:, 1].max() < 1.0  # interpolated where lost
    assert np.sum(err.max(axis=1) < 1e-6) >= N - rec.filled
    assert stopped.stopped_by == "stop" and len(stopped.demo.t) == 5 + stopped.filled
    with pytest.raises(InputError):
        record_hand_demo(plant)


def test_passive_arm_over_the_legacy_protocol_restarts_a_demo_after_a_pause():
    sim = JointStandIn(Ts=TS)
    t = np.arange(N)[:, None] * TS
    demos = [
        np.hstack([0.1 * k + 2 * t**2, 4 * t, -t, -np.ones_like(t), 0 * t, 0 * t]) for k in (1, 2)
    ]
    cal = Calibration()
    with Emulator(
        sim, protocol="edro-legacy", demos=demos, calibration=cal, resync_gap_s=0.08
    ) as emu:
        with SerialPlant(
            emu.path, Layout.from_plant(sim), protocol="edro-legacy", calibration=cal,
            reset_pause_s=0.1,
        ) as plant:  # fmt: skip
            for d in demos:
                rec = record_hand_demo(plant, duration_s=(N - 3) * TS)
                q = rec.demo.state[:, 0::2]
                np.testing.assert_allclose(q, d[1 : N - 1, 0::2], atol=0.51e-4)  # reset: 2 polls
                v = np.diff(d[:, 0::2], axis=0)[: N - 2] / TS
                np.testing.assert_allclose(rec.demo.state[:, 1::2], v, atol=1.01e-4 / TS)
    assert np.all(emu.u_applied == 0)
