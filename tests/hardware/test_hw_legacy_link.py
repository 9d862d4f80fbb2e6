"""SerialPlant <-> Emulator over a real pty with the EdRo legacy byte protocol.

The arm is a 3-joint stand-in (damped double integrators, ``tests/standin.py``), so
these tests do not depend on the EdRo simulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from mbi_cli.errors import InputError, PlantError
from mbi_cli.hardware import Calibration, Emulator, Faults, Layout, SerialPlant
from tests.standin import JointStandIn

from ..realtime import Disturbed, on_time

TS = 0.02
CAL = Calibration()  # 1e-4 rad per count, centred at 32768: +-3.27 rad
U = np.array([1.0, -0.5, 0.25])


def _open(emu: Emulator, sim: JointStandIn, **kw) -> SerialPlant:
    return SerialPlant(
        emu.path, Layout.from_plant(sim), protocol="edro-legacy", calibration=CAL, **kw
    )


class _CountingStandIn(JointStandIn):
    """The device's simulator, counting the periods the emulator advanced it: the device's
    own clock, which the host's timing cannot be read from (see :func:`_legacy_episode`)."""

    def __init__(self, Ts: float) -> None:  # noqa: N803
        super().__init__(Ts=Ts)
        self.periods = 0

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict]:
        self.periods += 1
        return super().step(u)


def _legacy_episode() -> None:
    """25 steps over the legacy link, each checked against a local simulator.

    The emulated device advances its simulator by the whole periods elapsed on its own clock
    when a poll reaches it: a poll a few ms late (the host, or the emulator's thread, on a
    loaded machine) makes it advance 2 periods, the next one 0. The reference follows the
    device's count, so the decoded values are checked on every step.

    The host's pacing is checked on the device's clock over the episode: the device's
    periods between the reset's last poll and the last step's poll are those of the host's
    25-period schedule, give or take one at each end, plus only what the host itself measured
    (the time it fell behind and started its schedule again, ``late_s`` > Ts/2; the last
    poll's lateness and round trip; the reset's round trip). Load cannot make a poll early
    nor a host that keeps its schedule poll more often; a wrong period does. A lost reply,
    a watchdog trip (3 periods without a command) or a quarter-second stall (the device takes
    it for a pause and restarts) leave the episode ``Disturbed``.
    """
    sim = _CountingStandIn(Ts=TS)
    with Emulator(sim, protocol="edro-legacy", calibration=CAL) as emu:
        with _open(emu, sim) as plant:
            t0 = time.perf_counter()
            s, info = plant.reset()
            reset_s = time.perf_counter() - t0  # a period between its polls, + round trips
            assert info["reset"] == "read", info
            np.testing.assert_allclose(s, 0, atol=1e-4 / TS)
            ref = JointStandIn(Ts=TS)
            r, _ = ref.reset()  # at rest with zero input: the reset's polls do not move it
            q_prev = r[0::2]
            periods, behind = [], 0.0
            for k in range(25):
                before = sim.periods
                s, info = plant.step(U)
                n = sim.periods - before
                periods.append(n)
                if emu.counters.watchdog_trips:
                    raise Disturbed(f"step {k}: the device's watchdog tripped (a 3-period stall)")
                if emu.counters.resets > 1:
                    raise Disturbed(f"step {k}: a stall the device took for a pause")
                if info["lost"] or info["corrupt"]:
                    raise Disturbed(f"step {k}: a reply later than the timeout: {info}")
                for _ in range(n):
                    r, _ = ref.step(info["u"])  # the voltages the bytes encode
                q = r[0::2]
                np.testing.assert_allclose(s[0::2], q, atol=0.51e-4)  # half a count
                np.testing.assert_allclose(s[1::2], (q - q_prev) / TS, atol=1.01e-4 / TS)
                q_prev = q
                assert info["rtt_s"] > 0, info
                if k < 24 and info["late_s"] > TS / 2:
                    behind += info["late_s"]  # the host's schedule starts again from here
            np.testing.assert_allclose(info["u"], np.round(U / 12 * 127) / 127 * 12)
        assert emu.counters.commands_received >= 26  # 25 steps + the zero of reset (+ close)
    low = 24 - (reset_s - TS) / TS
    # + a quarter period for the microseconds between the host's lateness and its poll
    high = 26 + (behind + info["late_s"] + info["rtt_s"]) / TS + 0.25
    assert low <= sum(periods) <= high, (
        f"the device advanced {sum(periods)} periods in 25 polls, not {low:.2f} to "
        f"{high:.2f}: the host does not poll once per period ({periods})"
    )
    assert abs(s[0]) > 0.2, s  # it moved


def test_arm_over_the_legacy_protocol_matches_the_simulator():
    on_time(_legacy_episode)


def test_commands_beyond_the_command_limit_are_clamped_and_flagged():
    sim = JointStandIn(Ts=TS)
    cal = Calibration(command_limit=0.25)
    with Emulator(sim, protocol="edro-legacy", calibration=cal) as emu:
        with SerialPlant(
            emu.path, Layout.from_plant(sim), protocol="edro-legacy", calibration=cal
        ) as plant:
            plant.reset()
            _, info = plant.step(np.array([6.0, 0.0, -1.0]))
            assert info["saturated"]
            np.testing.assert_allclose(info["u"], [32 / 127 * 12, 0, -11 / 127 * 12])
            time.sleep(0.002)
            np.testing.assert_allclose(emu._cmd.u, info["u"])  # what the device received


def test_lost_and_corrupt_replies_are_counted_retried_and_not_learned_from():
    sim = JointStandIn(Ts=TS)
    cal = Calibration(max_speed=20.0)  # a misread high byte jumps by >= 0.025 rad / TS
    faults = Faults(drop=0.1, corrupt_frames=0.1, seed=11)
    with Emulator(sim, protocol="edro-legacy", calibration=cal, faults=faults) as emu:
        with SerialPlant(
            emu.path, Layout.from_plant(sim), protocol="edro-legacy", calibration=cal,
            timeout_s=0.03, poll_retries=3,
        ) as plant:  # fmt: skip
            plant.reset()
            infos = [plant.step(np.zeros(3))[1] for _ in range(40)]
        assert emu.counters.dropped > 0 and emu.counters.corrupted > 0
    lost = sum(i["lost"] for i in infos)
    assert lost > 0 and lost <= emu.counters.dropped
    assert sum(i["corrupt"] for i in infos) > 0  # the jumps a corrupt high byte makes
    assert all(i["not_learned"] for i in infos if i["lost"] or i["corrupt"])


def test_legacy_disconnect_and_silence_raise_promptly():
    sim = JointStandIn(Ts=TS)
    with Emulator(sim, protocol="edro-legacy", faults=Faults(disconnect_after_s=0.2)) as emu:
        plant = _open(emu, sim)
        plant.reset()
        with pytest.raises(PlantError, match="was lost while"):
            while True:
                plant.step(U)
        t_cut = time.perf_counter()
        assert emu.counters.disconnected and plant.closed
    assert time.perf_counter() - t_cut < 1.0
    with Emulator(sim, protocol="edro-legacy", faults=Faults(drop=1.0)) as emu:
        t0 = time.perf_counter()
        with pytest.raises(PlantError, match=r"no 14-byte sensor reply to 2 polls"):
            _open(emu, sim, hello_retries=2, hello_timeout_s=0.05)
        assert time.perf_counter() - t0 < 0.5


def test_layout_must_fit_the_calibrated_joints():
    sim = JointStandIn(Ts=TS)
    with Emulator(sim, protocol="edro-legacy") as emu:
        with pytest.raises(InputError, match="2\\*2 states"):
            SerialPlant(
                emu.path, Layout.from_plant(sim), protocol="edro-legacy",
                calibration=Calibration(joint_channels=(0, 1), actuator_channels=(0, 1)),
            )  # fmt: skip
