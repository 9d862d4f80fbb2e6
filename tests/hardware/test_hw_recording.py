"""Recording by hand through the emulator's passive mode (it replays a teacher's motion)."""

from __future__ import annotations

import time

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
from mbi_cli.plants import Pendulum
from mbi_cli.plants.pendulum.teacher import record_pendulum_demos
from tests.standin import JointStandIn

from ..realtime import Disturbed, on_time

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


def _replayed_rows(q: np.ndarray, demos: list[np.ndarray]) -> list[tuple[int, int] | None]:
    """(demo, sample) of the replayed sample each reading of positions ``q`` is, to half a
    count; None where it is none."""
    rows: list[tuple[int, int] | None] = []
    for reading in q:
        hits = [
            (j, i)
            for j, d in enumerate(demos)
            for i in range(len(d))
            if np.max(np.abs(reading - d[i, 0::2])) <= 0.51e-4
        ]
        rows.append(hits[0] if len(hits) == 1 else None)
    return rows


def _passive_arm_episode() -> None:
    """Two demos replayed over the legacy link, a pause before each.

    The emulator replays one sample per period of its own clock, which the pause's end
    starts: a poll a few ms late (a loaded machine) reads the next sample, the following one
    the same sample again. So each reading must be a sample of the demo being replayed, in
    order, the reset's first poll its first sample, and the velocities the differences of
    the samples read; the last sample read is the 14th give or take one, plus only what the
    host measured (as in ``test_hw_legacy_link``). A lost reply or a stall as long as the
    pause (the replay restarts) leave the episode ``Disturbed``.
    """
    sim = JointStandIn(Ts=TS)
    t = np.arange(N)[:, None] * TS
    demos = [
        np.hstack([0.1 * k + 2 * t**2, 4 * t, -t, -np.ones_like(t), 0 * t, 0 * t]) for k in (1, 2)
    ]
    cal = Calibration()
    pause = 0.1
    with Emulator(
        sim, protocol="edro-legacy", demos=demos, calibration=cal, resync_gap_s=0.08
    ) as emu:
        with SerialPlant(
            emu.path, Layout.from_plant(sim), protocol="edro-legacy", calibration=cal,
            reset_pause_s=pause,
        ) as plant:  # fmt: skip
            for k, d in enumerate(demos):
                infos: list[tuple[float, dict]] = []  # (when, info) of each sample

                def seen(t: float, s: np.ndarray, info: dict, infos: list = infos) -> None:
                    infos.append((time.perf_counter(), info))

                t0 = time.perf_counter()
                rec = record_hand_demo(plant, duration_s=(N - 3) * TS, on_sample=seen)
                if rec.lost or rec.corrupt:
                    raise Disturbed(f"demo {k}: a reply later than the timeout ({rec})")
                # the reset: the pause, a period between its polls, their round trips
                trips = infos[0][0] - t0 - pause - TS
                if trips + TS >= emu.resync_gap_s:
                    raise Disturbed(f"demo {k}: the reset's polls were a pause apart")
                q, v = rec.demo.state[:, 0::2], rec.demo.state[:, 1::2]
                rows = _replayed_rows(q, demos)
                assert None not in rows, (rows, q)  # decoded to half a count
                assert rows[0][0] == k, rows  # the pause restarted the replay, with demo k
                if {j for j, _ in rows} != {k}:  # a stall as long as a pause restarts it
                    raise Disturbed(f"demo {k}: the replay restarted mid-recording: {rows}")
                i = [0] + [i for _, i in rows]  # the reset's first poll: the pause's end
                assert np.all(np.diff(i) >= 0), rows  # the replay only moves forward
                np.testing.assert_allclose(q, d[i[1:], 0::2], atol=0.51e-4)
                want_v = np.diff(d[i, 0::2], axis=0) / TS  # differences of successive polls
                np.testing.assert_allclose(v, want_v, atol=1.01e-4 / TS)
                steps = [info for _, info in infos[1:]]
                behind = sum(i["late_s"] for i in steps[:-1] if i["late_s"] > TS / 2)
                last = steps[-1]["late_s"] + steps[-1]["rtt_s"]
                low, high = N - 2.5 - trips / TS, N - 1.25 + (behind + last + trips) / TS
                assert low <= i[-1] <= high, (
                    f"demo {k}: the last poll read sample {i[-1]}, not {low:.2f} to {high:.2f}:"
                    f" not one poll and one sample per period ({rows})"
                )
    assert np.all(emu.u_applied == 0)


def test_passive_arm_over_the_legacy_protocol_restarts_a_demo_after_a_pause():
    on_time(_passive_arm_episode)
