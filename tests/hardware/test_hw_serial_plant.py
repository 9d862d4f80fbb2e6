"""SerialPlant <-> Emulator over real pseudo-terminals, for the pendulum over mbi-line.

Every test runs the real driver against a device on an ``os.openpty`` pair (the emulator,
or a scripted device for protocol corner cases) in real time, at a fast Ts.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from mbi_cli.core.plant import Plant
from mbi_cli.errors import InputError, PlantError
from mbi_cli.hardware import Emulator, Faults, Layout, SerialPlant, parse_plant_spec
from mbi_cli.hardware import mbi_line as ml
from mbi_cli.plants import Pendulum

from ..realtime import Disturbed, on_time

TS = 0.01  # fast enough to keep tests short, slow enough for 2 loaded cores


def _layout(Ts: float = TS, u_max: float = 3.0) -> Layout:  # noqa: N803
    return Layout.from_plant(Pendulum(Ts=Ts, u_low=-u_max, u_high=u_max))


@contextlib.contextmanager
def scripted_device(
    answer: Callable[[ml.Frame], bytes], stream: Callable[[int], bytes] | None = None
) -> Iterator[str]:
    """A device on a real pty that answers each frame with ``answer(frame)`` and, when
    ``stream`` is given, writes ``stream(k)`` every TS. Yields the pty path."""
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def run() -> None:
        parser, k, t_next = ml.FrameParser(), 0, time.perf_counter()
        while not stop.is_set():
            r, _, _ = select.select([master], [], [], 0.005)
            if r:
                for f in parser.feed(os.read(master, 4096)):
                    os.write(master, answer(f))
            if stream is not None and time.perf_counter() >= t_next:
                os.write(master, stream(k))
                k, t_next = k + 1, t_next + TS

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        yield os.ttyname(slave)
    finally:
        stop.set()
        th.join()
        os.close(master)
        os.close(slave)


INFO = ml.DeviceInfo(1, 2, 1, int(TS * 1e6), (10**6, 10**6), (1000,), (-3000,), (3000,))


def _state(k: int) -> bytes:
    return ml.StateFrame(k, k * 10_000, k - 1, 100, 0, (-3_000_000, 0)).encode()


# -- the happy path -----------------------------------------------------------------------


def _steps_against_the_simulator(
    emu: Emulator, plant: SerialPlant, n: int, u: float, u_device: float
) -> tuple[np.ndarray, list[dict]]:
    """``n`` steps at ``u`` from a device reset to [3, 0], each state checked against a
    local simulator at ``u_device`` (what the device applies).

    The device is clocked by itself: a host that reads late gets the newest state, some
    periods on. The reference follows the frames' sequence numbers, so every state is
    checked; it is right only if the first command acted from the first period (the device
    applies zero before a command came) and the watchdog never tripped: without both, or
    with round trips slower than a period, the episode is ``Disturbed``.
    """
    s, info = plant.reset(state=[3.0, 0.0])
    assert info["reset"] == "device", info
    np.testing.assert_allclose(s, [3.0, 0.0])
    seq0 = info["seq"]
    ref = Pendulum(Ts=TS)
    r, _ = ref.reset(state=[3.0, 0.0])
    periods = 0
    infos = []
    for k in range(n):
        t0 = time.perf_counter()
        s, info = plant.step(u)
        took = time.perf_counter() - t0
        infos.append(info)
        if k == 0 and info["deadline_miss"]:
            raise Disturbed(f"the first command missed the first period: {info}")
        if emu.counters.watchdog_trips:
            raise Disturbed(f"step {k}: the device's watchdog tripped (a 3-period stall)")
        while periods < ml.seq_diff(info["seq"], seq0):
            r, _ = ref.step(u_device)
            periods += 1
        np.testing.assert_allclose(s, r, atol=2e-6)  # 1e-6 per count, plus rounding
        assert (info["lost"], info["corrupt"]) == (0, 0), info
        # the frame came after this step's command (the queue is empty between steps)
        assert 0 <= info["state_age_s"] <= took, (info, took)
        if info["deadline_miss"]:
            assert info["not_learned"], info
    rtts = [i["rtt_s"] for i in infos if not i["deadline_miss"]]
    assert all(rtt > 0 for rtt in rtts), rtts
    if np.median(rtts) >= TS:  # a stalled thread can delay a few; a defect, all
        raise Disturbed(f"round trips took {np.median(rtts) * 1e3:.1f} ms (median) > a period")
    return s, infos


def test_pendulum_over_a_pty_matches_the_simulator_run_directly():
    def episode() -> None:
        sim = Pendulum(Ts=TS)
        with Emulator(sim) as emu, SerialPlant(emu.path, _layout()) as plant:
            assert isinstance(plant, Plant)
            assert plant.device_info == ml.DeviceInfo(
                1, 2, 1, 10_000, (10**6, 10**6), (1000,), (-3000,), (3000,)
            )
            s, infos = _steps_against_the_simulator(emu, plant, 30, 1.5, 1.5)
            assert not any(i["saturated"] for i in infos)
            assert plant.totals["steps"] == 30, plant.totals
            assert plant.totals["lost"] == 0, plant.totals
            assert abs(s[0]) > 0.5  # it really moved: 1.5 V pushes it away from hanging
        assert emu.counters.hellos == 1, emu.counters
        assert emu.counters.commands_received >= 30, emu.counters
        assert emu.counters.bad_input == 0, emu.counters

    on_time(episode)


def test_device_clamps_what_the_host_lets_through_and_says_so():
    sim = Pendulum(Ts=TS)  # the device clamps to +-3 V; the host allows +-10 V

    def episode() -> None:
        with Emulator(sim) as emu, SerialPlant(emu.path, _layout(u_max=10.0)) as plant:
            _, infos = _steps_against_the_simulator(emu, plant, 5, 5.0, 3.0)
            assert all(i["saturated"] for i in infos), infos
            u_applied = emu.u_applied[0]
            if emu.counters.watchdog_trips:  # read after it: a trip zeroes u_applied after
                raise Disturbed("the device's watchdog tripped after the last step")
            assert u_applied == 3.0
            s, info = plant.step(20.0)  # beyond the host's limit: clipped there first
            assert info["saturated"], info
            assert info["u"][0] == 3.0

    on_time(episode)
    with pytest.raises(InputError, match="NaN"), Emulator(sim) as emu:
        with SerialPlant(emu.path, _layout()) as plant:
            plant.reset()
            plant.step(np.nan)


def test_close_sends_zero_and_the_plant_refuses_further_use():
    sim = Pendulum(Ts=TS)
    with Emulator(sim) as emu:
        plant = SerialPlant(emu.path, _layout())
        plant.reset()
        for _ in range(3):
            plant.step(2.0)
        trips, received = emu.counters.watchdog_trips, emu.counters.commands_received
        assert plant.close() is True
        deadline = time.monotonic() + 2.0
        while emu.u_applied[0] != 0.0 and time.monotonic() < deadline:
            time.sleep(TS / 10)
        # the zero came with the host's last command, not from the device's watchdog (which
        # would trip only 3 periods after it; observed right away, so load does not matter)
        assert emu.u_applied[0] == 0.0 and emu.counters.commands_received > received
        assert emu.counters.watchdog_trips == trips
        assert plant.close() is False
        with pytest.raises(PlantError, match="closed"):
            plant.step(0.0)


# -- faults -------------------------------------------------------------------------------


def test_dropped_and_corrupted_frames_are_counted_and_not_learned_from():
    sim = Pendulum(Ts=TS)
    faults = Faults(drop=0.1, corrupt_frames=0.1, seed=7)
    with Emulator(sim, faults=faults) as emu, SerialPlant(emu.path, _layout()) as plant:
        _, info = plant.reset()
        first = info["seq"]
        infos = [plant.step(0.5)[1] for _ in range(80)]
        last = infos[-1]["seq"]
        hits = [kind for seq, kind in emu.fault_log if first < seq <= last]
    lost = sum(i["lost"] for i in infos)
    corrupt = sum(i["corrupt"] for i in infos)
    n_drop, n_bad = hits.count("drop"), hits.count("corrupt")
    assert n_drop > 0 and n_bad > 0
    assert lost == n_drop + n_bad  # a damaged frame is a missing sample too
    assert n_bad <= corrupt <= 2 * n_bad + 2  # a cut frame can also leave a noise run
    for i in infos:
        if i["lost"] or i["corrupt"]:
            assert i["not_learned"]
    assert plant.totals["not_learned"] >= sum(1 for i in infos if i["lost"])


def test_delayed_frames_are_deadline_misses_and_control_continues():
    sim = Pendulum(Ts=TS)
    faults = Faults(delay=0.15, delay_s=1.5 * TS, seed=3)
    with Emulator(sim, faults=faults) as emu, SerialPlant(emu.path, _layout()) as plant:
        plant.reset()
        infos = [plant.step(0.0)[1] for _ in range(50)]
        assert emu.counters.delayed > 0
    misses = [i for i in infos if i["deadline_miss"]]
    assert misses, "no step was a deadline miss"
    assert [i for i in misses if not i["not_learned"]] == []
    assert sum(i["skipped"] for i in infos) > 0  # a late frame arrives with its successor


def _wait_for(cond: Callable[[], bool], timeout_s: float = 2.0) -> None:
    """Wait until ``cond()`` (the emulator's thread may run late on a loaded machine)."""
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(TS / 10)


def _watchdog_episode() -> None:
    sim = Pendulum(Ts=TS)
    with Emulator(sim) as emu, SerialPlant(emu.path, _layout()) as plant:
        plant.reset()
        for _ in range(5):
            plant.step(2.0)
        u_applied = emu.u_applied[0]
        if emu.counters.watchdog_trips:  # read after u_applied: a trip zeroes it after
            raise Disturbed("the watchdog tripped while the host sent commands (a stall)")
        assert u_applied == 2.0
        time.sleep(8 * TS)  # the host computes for too long
        _wait_for(lambda: emu.counters.watchdog_trips > 0)
        assert emu.counters.watchdog_trips == 1, emu.counters
        assert emu.u_applied[0] == 0.0
        sent = emu.counters.frames_sent  # two more: the tripped frame is on the line
        _wait_for(lambda: emu.counters.frames_sent >= sent + 2)
        _, info = plant.step(2.0)
        if info["rtt_s"] is not None:  # the newest frame already came from the new command
            raise Disturbed(f"the host read the frames of the silence late: {info}")
        assert info["watchdog"], info
        assert info["not_learned"], info
        assert info["skipped"] > 0, info
        for _ in range(5):  # commands resume it: the first frame a command acted on
            _, info = plant.step(2.0)
            if not info["deadline_miss"]:
                break
        else:
            raise Disturbed(f"no command acted within its period in 5 steps: {info}")
        assert not info["watchdog"], info
        u_applied = emu.u_applied[0]
        if emu.counters.watchdog_trips != 1:
            raise Disturbed(f"the watchdog tripped again (a stall): {emu.counters}")
        assert u_applied == 2.0


def test_watchdog_zeroes_the_voltage_when_the_host_goes_silent():
    on_time(_watchdog_episode)


def test_a_disconnect_raises_promptly_with_a_clear_message():
    sim = Pendulum(Ts=TS)
    with Emulator(sim, faults=Faults(disconnect_after_s=0.3)) as emu:
        cut: list[float] = []

        def watch() -> None:  # the emulator's loop ends right after it closed the pty
            if emu.wait(timeout=10.0):
                cut.append(time.perf_counter())

        watcher = threading.Thread(target=watch, daemon=True)
        plant = SerialPlant(emu.path, _layout())
        plant.reset()
        watcher.start()
        steps = 0
        with pytest.raises(PlantError, match=r"was lost while .*disconnected") as exc:
            while True:
                plant.step(1.0)
                steps += 1
        t_raise = time.perf_counter()
        watcher.join(timeout=10.0)
    assert emu.counters.disconnected and plant.closed
    assert cut, "the emulator's loop never ended: the cable was not pulled"
    assert steps >= 0.2 / TS  # the link worked until the cut, ~0.3 s in
    assert t_raise - cut[0] < 1.0  # raised within a second of the cut, not at a far timeout
    assert emu.path in str(exc.value)


def test_a_device_that_stops_streaming_times_out_with_a_clear_message():
    def answer(f):
        return INFO.encode() if f.type == "HELLO" else b""

    with scripted_device(answer) as path:  # answers HELLO, never streams
        plant = SerialPlant(path, _layout(), timeout_s=0.2)
        t0 = time.perf_counter()
        with pytest.raises(PlantError, match=r"no state frame for 0\.20 s"):
            plant.reset()
        assert time.perf_counter() - t0 < 0.5


# -- handshake ----------------------------------------------------------------------------


def test_handshake_retries_then_explains_a_silent_device():
    with scripted_device(lambda f: b"") as path:
        t0 = time.perf_counter()
        with pytest.raises(PlantError, match=r"no INFO answer to HELLO after 3 tries"):
            SerialPlant(path, _layout(), hello_retries=3, hello_timeout_s=0.05)
        assert time.perf_counter() - t0 < 0.5
    with pytest.raises(PlantError, match="no INFO answer"):  # loop:// echoes our HELLO back
        SerialPlant("loop://", _layout(), hello_retries=2, hello_timeout_s=0.02)


def test_handshake_answered_on_a_retry_after_garbage():
    hellos = []

    def answer(f):
        if f.type != "HELLO":
            return b""  # a rig without RST that ignores it silently
        hellos.append(f)
        return b"\xff\x00garbage$S,1*00" + (INFO.encode() if len(hellos) >= 2 else b"")

    with scripted_device(answer, stream=_state) as path:
        plant = SerialPlant(path, _layout(), hello_timeout_s=0.05)
        s, info = plant.reset(state=[0.1, 0.0])  # RST is ignored by this device
        assert info["reset"] == "read" and np.allclose(s, [-3.0, 0.0])
        _, info = plant.step(0.0)
        plant.close()
    assert len(hellos) >= 2 and hellos[0] == ml.Frame("HELLO", (1,))


def test_a_reset_frame_read_together_with_its_successor_is_still_the_reset():
    """A host that reads late (a loaded machine) gets the device's reset frame and the next
    one in one read; it used to keep only the newest, wait out its timeout for a reset flag
    and then take RST for unsupported, for good."""
    seq = [0]

    def frame(flags: int, values: tuple[int, ...]) -> bytes:
        seq[0] += 1
        return ml.StateFrame(seq[0], seq[0] * 10_000, -1, -1, flags, values).encode()

    def answer(f):
        if f.type == "HELLO":
            return INFO.encode()
        if f.type == "RST":  # the reset frame and, as read late, its successor
            return frame(ml.FLAG_RESET, tuple(f.fields[1:])) + frame(0, (105_000, 500_000))
        return b""

    with scripted_device(answer) as path, SerialPlant(path, _layout(), timeout_s=0.2) as plant:
        for k in range(2):  # and RST is still used the second time
            s, info = plant.reset(state=[0.1, 0.0])
            assert info["reset"] == "device", info
            assert info["seq"] == 2 * k + 1, info
            np.testing.assert_allclose(s, [0.1, 0.0])
            _, info = plant.step(0.0)  # the frame after the reset is the next state
            assert info["seq"] == 2 * k + 2, info


def test_handshake_refuses_a_mismatched_device():
    def version(f):
        return ml.error_frame(ml.ERR_VERSION, 2)

    with scripted_device(version) as path:
        with pytest.raises(PlantError, match="speaks version 2"):
            SerialPlant(path, _layout())
    with Emulator(Pendulum(Ts=0.02)) as emu:
        with pytest.raises(PlantError, match=r"samples every 20\.000 ms.*Ts = 10\.000 ms"):
            SerialPlant(emu.path, _layout())
        with pytest.raises(PlantError, match="the config 6 and 1"):
            SerialPlant(emu.path, Layout(("a",) * 6, ("rad",) * 6, (False,) * 6, 0.02, (-1,), (1,)))


def test_port_errors_are_plant_errors():
    with pytest.raises(PlantError, match="cannot open serial port '/dev/nonexistent-mbi'"):
        SerialPlant("/dev/nonexistent-mbi", _layout())
    with Emulator(Pendulum(Ts=TS)) as emu, SerialPlant(emu.path, _layout()):
        with pytest.raises(PlantError, match="cannot open"):  # exclusive: one host per port
            SerialPlant(emu.path, _layout())
    assert parse_plant_spec("serial:/dev/ttyUSB0") == "/dev/ttyUSB0"
    assert parse_plant_spec("pendulum") is None
    with pytest.raises(InputError):
        parse_plant_spec("serial:")


def test_mbi_emulate_serves_a_separate_process_until_sigint(tmp_path):
    link = tmp_path / "rig"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from mbi_cli.launch import main; main()", "emulate", "-c",
         "pendulum", "--set", f"system.Ts={TS}", "--link", str(link)],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "COLUMNS": "400"},
    )  # fmt: skip
    try:
        first = proc.stdout.readline()
        assert f"on {link}" in first and f"--plant serial:{link}" in first, first
        with SerialPlant(str(link), _layout()) as plant:
            plant.reset(state=[3.0, 0.0])
            for _ in range(10):
                _, info = plant.step(1.0)
            assert plant.totals["lost"] == 0
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "11 commands received" in out and "no faults injected" in out, out  # 10 + zero
    assert not link.exists()


def test_a_controller_swings_the_pendulum_up_through_a_faulty_link():
    """5 % dropped and 1 % corrupted frames at the real 33 Hz: the swing-up still works."""
    from mbi_cli.plants.pendulum.teacher import PendulumTeacher

    Ts = 0.03  # noqa: N806
    sim = Pendulum(Ts=Ts)
    faults = Faults(drop=0.05, corrupt_frames=0.01, seed=1)
    with Emulator(sim, faults=faults) as emu, SerialPlant(emu.path, _layout(Ts)) as plant:
        s, _ = plant.reset(state=[3.0, 0.0])
        teacher = PendulumTeacher(Ts=Ts)
        teacher.reset(1)
        alphas = []
        for _ in range(80):
            s, info = plant.step(teacher(s))
            alphas.append(s[0])
        assert emu.counters.dropped + emu.counters.corrupted > 0
        assert plant.totals["lost"] > 0 and plant.totals["not_learned"] > 0
    assert np.max(np.abs(alphas[-10:])) < 0.05  # balanced upright at the end
