"""A device emulator: a simulator behind a pseudo-terminal, speaking mbi-line or edro-legacy.

The emulator opens a pseudo-terminal (``os.openpty``) and serves the device side of a
protocol on it, backed by a simulator Plant (e.g. :class:`~mbi_cli.plants.Pendulum`) and
paced in real time. Any program can open :attr:`Emulator.path` (``/dev/pts/N``, or the
symlink given as ``link``) as if a rig were plugged in.

mbi-line (device-clocked): after a HELLO the device answers INFO and, every Ts, advances the
simulator one period with the latest command (clamped to the plant's limits; zero when none
came for ``watchdog_periods`` periods: the watchdog) and sends the state frame.
edro-legacy (host-paced): each poll advances the simulator by the whole periods elapsed since
the previous sample and answers the 14-byte sensor reply; commands are applied as they come.

Passive mode (``demos=...``) replays recorded state trajectories with the motors held at
zero, as if a person moved the rig by hand: mbi-line starts the next demo on each RST,
edro-legacy on the first poll after a pause of ``resync_gap_s``; after its end a demo holds its
last state.

Faults (:class:`Faults`, seeded) act on the device's state frames / sensor replies: dropped,
corrupted (one byte per frame, or per byte), delayed, and a disconnect (the pty is closed).
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mbi_cli.config import FaultsConfig
from mbi_cli.core import protocols
from mbi_cli.errors import ConfigError, InputError, PlantError
from mbi_cli.hardware import edro_legacy as legacy
from mbi_cli.hardware import mbi_line as ml

__all__ = ["Emulator", "EmulatorCounters", "Faults", "LegacyDevice", "MbiLineDevice", "serve"]

_OUT_CAP = 1 << 16  # bytes queued for a host that does not read, before dropping


#: Seeded fault injection on what the device sends (state frames, sensor replies): the
#: config's ``emulator.faults`` section itself (:class:`~mbi_cli.config.FaultsConfig`, one
#: definition of the fields, their meaning and checks), built with keywords or from a config.
Faults = FaultsConfig


@dataclass
class EmulatorCounters:
    """What the emulator did (read them while it runs; they only grow).

    Attributes
    ----------
    frames_sent : int
        State frames (mbi-line) or sensor replies (edro-legacy) written, damaged or not.
    commands_received : int
        Valid commands received.
    watchdog_trips : int
        Times the watchdog zeroed the input (once per silence).
    resets : int
        Resets honoured (RST, or a legacy pause).
    hellos, polls : int
        Handshakes answered; legacy polls answered or dropped.
    bad_input : int
        Host bytes the device could not use (damaged frames, stray bytes, bad fields).
    dropped, corrupted, delayed : int
        Faults injected (frames).
    overruns : int
        Periods the emulator itself was too late for (it skipped ahead).
    overflow_bytes : int
        Bytes thrown away because nobody read the port.
    disconnected : bool
        The disconnect fault fired.
    """

    frames_sent: int = 0
    commands_received: int = 0
    watchdog_trips: int = 0
    resets: int = 0
    hellos: int = 0
    polls: int = 0
    bad_input: int = 0
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    overruns: int = 0
    overflow_bytes: int = 0
    disconnected: bool = False

    @property
    def faults_injected(self) -> int:
        """Dropped + corrupted + delayed frames."""
        return self.dropped + self.corrupted + self.delayed

    def as_dict(self) -> dict[str, Any]:
        """The counters as a plain dict (plus ``faults_injected``)."""
        d = dict(self.__dict__)
        d["faults_injected"] = self.faults_injected
        return d


@dataclass
class _Cmd:
    seq: int
    u: np.ndarray
    t_rx: float


@dataclass
class _Out:
    send_at: float
    data: bytes
    seq: int | None  # state frame number (mbi-line), for the latency measurement
    counted: bool  # a frame counted in frames_sent (state frames, sensor replies)


@dataclass
class _Replay:
    demos: list[np.ndarray]
    index: int = -1  # demo being played; -1 = none yet (hold demos[0][0])
    pos: int = 0

    def current(self) -> np.ndarray:
        d = self.demos[max(self.index, 0)]
        return d[min(self.pos, len(d) - 1)]

    def restart(self) -> np.ndarray:
        """Start the next demo; a demo not yet moved from its start is started again."""
        if self.index < 0 or self.pos > 0:
            self.index = (self.index + 1) % len(self.demos)
        self.pos = 0
        return self.current()

    def advance(self) -> np.ndarray:
        if self.index >= 0:
            self.pos += 1
        return self.current()


class Emulator:
    """Serve a protocol's device side on a pseudo-terminal, backed by a simulator.

    Parameters
    ----------
    plant : Plant
        The simulator (its Ts, input limits and state layout are the device's). For
        edro-legacy its state is ``[q1, q1_dot, q2, q2_dot, ...]``, one input per joint.
    protocol : str
        A registered serial protocol with a device side (``mbi-line``, ``edro-legacy``, or
        one a plugin registers: :mod:`mbi_cli.core.protocols`).
    demos : sequence of arrays (n_i, n_state) or of Demo, optional
        Passive mode: replay these instead of simulating; commands are received (and feed
        the watchdog) but the motors are held at zero.
    faults : Faults, optional
    watchdog_periods : float
        Zero the input when no command arrived for this many periods.
    state_scale, u_scale : sequence of int, optional
        mbi-line integer scales (counts per unit); default 10**6 per state, 1000 per input.
    calibration : Calibration, optional
        edro-legacy sensor/actuator mapping of the rig: its offsets, gains and channels must
        be the host's; its ``command_sign`` is the rig's wiring (-1: that joint's motor is
        wired the other way round, and turns the right way only for a host whose
        ``command_sign`` says so too).
    link : str, optional
        Also make a symlink at this path to the pty (removed on stop).
    seed : int, optional
        Seed of the simulator's ``reset``.
    initial_state : array_like, optional
        The simulator's state at start (and after a legacy pause); default: its own.
    resync_gap_s : float, optional
        edro-legacy: a pause in polling at least this long restarts (passive: next demo;
        active: the simulator's reset). Default ``max(0.25, 5 Ts)``.

    Attributes
    ----------
    path : str
        The pty's slave path (``/dev/pts/N``), or ``link`` when given.
    counters : EmulatorCounters
    fault_log : deque of (seq, kind)
        mbi-line: the sequence numbers faults hit (``"drop"``, ``"corrupt"``, ``"delay"``).
    """

    def __init__(
        self,
        plant: Any,
        *,
        protocol: str = "mbi-line",
        demos: Sequence[Any] | None = None,
        faults: Faults | None = None,
        watchdog_periods: float = 3.0,
        state_scale: Sequence[int] | None = None,
        u_scale: Sequence[int] | None = None,
        calibration: legacy.Calibration | None = None,
        link: str | None = None,
        seed: int | None = None,
        initial_state: Sequence[float] | np.ndarray | None = None,
        resync_gap_s: float | None = None,
    ) -> None:
        try:
            spec = protocols.get(protocol)
        except ConfigError as exc:
            raise InputError(str(exc)) from None
        if not watchdog_periods > 0:
            raise InputError(f"watchdog_periods must be > 0, got {watchdog_periods!r}")
        self.plant = plant
        self.protocol = protocol
        self.Ts = float(plant.Ts)
        self.n_state = int(plant.n_state)
        self.n_input = int(plant.n_input)
        self.u_low = np.asarray(plant.u_low, dtype=float).reshape(-1)
        self.u_high = np.asarray(plant.u_high, dtype=float).reshape(-1)
        self.faults = faults if faults is not None else Faults()
        self.watchdog_s = float(watchdog_periods) * self.Ts
        self.state_scale = tuple(int(v) for v in (state_scale or (10**6,) * self.n_state))
        self.u_scale = tuple(int(v) for v in (u_scale or (1000,) * self.n_input))
        if len(self.state_scale) != self.n_state or len(self.u_scale) != self.n_input:
            raise InputError("state_scale/u_scale need one integer per state/input")
        if min(self.state_scale) < 1 or min(self.u_scale) < 1:
            raise InputError("state_scale/u_scale must be positive integers")
        self.calibration = calibration if calibration is not None else legacy.Calibration()
        self.resync_gap_s = max(0.25, 5 * self.Ts) if resync_gap_s is None else resync_gap_s
        self._seed = seed
        self._initial = None if initial_state is None else np.asarray(initial_state, float)
        self._replay: _Replay | None = None
        if demos is not None:
            arrs = [np.asarray(getattr(d, "state", d), dtype=float) for d in demos]
            if not arrs or any(a.ndim != 2 or a.shape[1] != self.n_state or not len(a)
                               for a in arrs):  # fmt: skip
                raise InputError(
                    f"demos must be non-empty (n, {self.n_state}) state arrays for passive mode"
                )
            self._replay = _Replay(arrs)
        self.counters = EmulatorCounters()
        self.fault_log: deque[tuple[int, str]] = deque(maxlen=100_000)
        self._rng = np.random.default_rng(self.faults.seed)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._done = threading.Event()
        self._error: BaseException | None = None
        self._link = link
        self._reset_plant()
        self._device = spec.make_device(self)  # checks the plant against the protocol

        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass as they are
        os.set_blocking(self._master, False)
        self.pty_path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        if link is not None:
            try:
                _make_link(self.pty_path, link)
            except InputError:
                self._link = None  # not ours: never removed
                self._close_fds()
                raise
        self.path = link if link is not None else self.pty_path

        # device state
        self._out: deque[_Out] = deque()
        self._wbuf = bytearray()
        self._last_send_at = 0.0
        self._cmd: _Cmd | None = None
        self._wd_active = False
        self._u_applied = np.zeros(self.n_input)
        self._sent_at: dict[int, float] = {}
        self._streaming = False
        self._seq = -1
        self._t0 = 0.0
        self._next_tick = 0.0
        self._reset_req: np.ndarray | bool | None = None
        self._parser = ml.FrameParser()

    # -- public -----------------------------------------------------------------------

    @property
    def passive(self) -> bool:
        """Whether the emulator replays demos (motors held at zero)."""
        return self._replay is not None

    @property
    def u_applied(self) -> np.ndarray:
        """The input applied over the last period (after clamp and watchdog), a copy."""
        return self._u_applied.copy()

    @property
    def last_command(self) -> np.ndarray | None:
        """The input of the last valid command received, before clamp and watchdog (None:
        none since the last reset): tells a zero the host sent from the watchdog's."""
        cmd = self._cmd
        return None if cmd is None else np.array(cmd.u, dtype=float)

    @property
    def state(self) -> np.ndarray:
        """The state the device reports now, a copy."""
        return self._state.copy()

    @property
    def running(self) -> bool:
        """Whether the serving thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the serving loop, if any."""
        return self._error

    def start(self) -> Emulator:
        """Serve in a background thread; returns self."""
        if self._thread is not None:
            raise PlantError("the emulator was already started; make a new one")
        self._thread = threading.Thread(target=self._run_safe, name="mbi-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> EmulatorCounters:
        """Stop serving, close the pty and remove the link; return the counters."""
        self._stop.set()
        wake = self._wake_w
        if wake is not None:
            try:
                os.write(wake, b"x")
            except OSError:
                pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_fds()
        return self.counters

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the serving loop ends (stop or disconnect); True if it did."""
        return self._done.wait(timeout)

    def run(self) -> None:
        """Serve in the calling thread until :meth:`stop` (or the disconnect fault)."""
        try:
            self._t_start = time.perf_counter()
            self._device.run()
        finally:
            self._done.set()

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        mode = "passive" if self.passive else "active"
        return f"Emulator({self.protocol}, {mode}, path={self.path!r})"

    # -- services for a protocol's device side (docs/protocols.md) ---------------------

    def stopping(self, now: float) -> bool:
        """Whether to stop serving (:meth:`stop`, or the disconnect fault's time)."""
        return self._should_stop(now)

    def flush(self, now: float) -> None:
        """Write what is due to the host."""
        self._flush(now)

    def receive(self, now: float, until: float | None = None) -> bytes:
        """The host's bytes, waiting until ``until`` (None: a short while) or a due send."""
        return self._wait(now, until)

    def send(self, data: bytes, now: float, seq: int | None = None) -> None:
        """Send a state message to the host, through the fault injector (counted, dropped,
        corrupted or delayed as ``faults`` says; ``seq`` names it in ``fault_log``)."""
        self._inject(data, seq, now)

    def reply(self, data: bytes, now: float) -> None:
        """Send a message that is not a state (an answer to a handshake, an error), fault
        free."""
        self._queue(data, None, now)

    def command(self, u: np.ndarray, now: float, seq: int = 0) -> None:
        """A command from the host received at ``now``: the input from then on."""
        self._cmd = _Cmd(seq, np.asarray(u, dtype=float), now)
        self._wd_active = False
        self.counters.commands_received += 1

    def input(self, now: float) -> np.ndarray:
        """The input over the period ending ``now``: the last command clamped to the limits,
        zero after the watchdog's time without one (or while replaying demonstrations)."""
        return self._input(now)[0]

    def advance(self, u: np.ndarray) -> None:
        """The simulator one period on under ``u`` (a demonstration's next state when
        replaying)."""
        self._advance(u)

    def restart(self, *, reset_plant: bool = True) -> None:
        """A new session: the demonstration replay from its start, or (``reset_plant``) the
        simulator reset; no input applied."""
        if self._replay is not None:
            self._state = self._replay.restart().copy()
        elif reset_plant:
            self._reset_plant()
        self.counters.resets += 1
        self._u_applied = np.zeros(self.n_input)

    # -- common -----------------------------------------------------------------------

    def _run_safe(self) -> None:
        try:
            self.run()
        except BaseException as e:  # reported through .error; the thread must not print
            self._error = e

    def _reset_plant(self) -> None:
        if self._replay is not None:
            self._state = self._replay.current().copy()
            return
        kwargs: dict[str, Any] = {"seed": self._seed}
        if self._initial is not None:
            kwargs["state"] = self._initial
        self._state, _ = self.plant.reset(**kwargs)
        self._state = np.asarray(self._state, dtype=float).reshape(-1)

    def _close_fds(self) -> None:
        with self._lock:
            for name in ("_master", "_slave", "_wake_r", "_wake_w"):
                fd = getattr(self, name, None)
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
                    setattr(self, name, None)
            if self._link is not None:
                _remove_link(self._link, self.pty_path)
                self._link = None

    def _disconnect(self) -> None:
        self.counters.disconnected = True
        self._close_fds()

    def _inject(self, data: bytes, seq: int | None, now: float) -> None:
        """Queue a frame the device sends, through the fault injector."""
        f, c = self.faults, self.counters
        send_at = now
        if f.drop and self._rng.random() < f.drop:
            c.dropped += 1
            if seq is not None:
                self.fault_log.append((seq, "drop"))
            return
        damaged = False
        if f.corrupt_frames and self._rng.random() < f.corrupt_frames:
            b = bytearray(data)
            i = int(self._rng.integers(len(b)))
            b[i] ^= int(self._rng.integers(1, 256))
            data, damaged = bytes(b), True
        if f.corrupt_bytes:
            hit = self._rng.random(len(data)) < f.corrupt_bytes
            if hit.any():
                b = bytearray(data)
                for i in np.flatnonzero(hit):
                    b[i] ^= int(self._rng.integers(1, 256))
                data, damaged = bytes(b), True
        if damaged:
            c.corrupted += 1
            if seq is not None:
                self.fault_log.append((seq, "corrupt"))
        if f.delay and f.delay_s and self._rng.random() < f.delay:
            send_at = now + f.delay_s
            c.delayed += 1
            if seq is not None:
                self.fault_log.append((seq, "delay"))
        self._queue(data, seq, send_at, counted=True)

    def _queue(
        self, data: bytes, seq: int | None, send_at: float, *, counted: bool = False
    ) -> None:
        send_at = max(send_at, self._last_send_at)  # a UART keeps the order
        self._last_send_at = send_at
        self._out.append(_Out(send_at, data, seq, counted))

    def _flush(self, now: float) -> None:
        t_write = time.perf_counter()  # stamp state frames as close to the write as we can
        while self._out and self._out[0].send_at <= now:
            o = self._out.popleft()
            self._wbuf += o.data
            if o.seq is not None:
                self._sent_at[o.seq] = t_write
                if len(self._sent_at) > 256:
                    for k in list(self._sent_at)[:128]:
                        del self._sent_at[k]
            if o.counted:
                self.counters.frames_sent += 1
        if self._wbuf and self._master is not None:
            try:
                n = os.write(self._master, self._wbuf)
            except BlockingIOError:
                n = 0
            except OSError:
                n = len(self._wbuf)  # nobody on the other end: lost
                self.counters.overflow_bytes += n
            del self._wbuf[:n]
            if len(self._wbuf) > _OUT_CAP:
                self.counters.overflow_bytes += len(self._wbuf)
                self._wbuf.clear()

    def _wait(self, now: float, until: float | None) -> bytes:
        """Wait for host bytes until ``until`` (or a queued send / stop); return them."""
        t = 0.05 if until is None else until - now
        if self._out:
            t = min(t, self._out[0].send_at - now)
        if self.faults.disconnect_after_s is not None:
            t = min(t, self._t_start + self.faults.disconnect_after_s - now)
        fds = [self._master, self._wake_r]
        wfds = [self._master] if self._wbuf else []
        try:
            r, _, _ = select.select(fds, wfds, [], max(t, 0.0))
        except (OSError, ValueError):
            return b""
        if self._master in r:
            try:
                return os.read(self._master, 4096)
            except (BlockingIOError, InterruptedError):
                return b""
            except OSError:  # EIO: no slave open (cannot happen while we hold one)
                time.sleep(min(max(t, 0.0), 0.01))
                return b""
        return b""

    def _should_stop(self, now: float) -> bool:
        if self._stop.is_set() or self._master is None:
            return True
        d = self.faults.disconnect_after_s
        if d is not None and now - self._t_start >= d:
            self._disconnect()
            return True
        return False

    def _input(self, now: float) -> tuple[np.ndarray, int, int, int]:
        """The input for the period ending now: (u, flags, aseq, lat_us)."""
        flags = ml.FLAG_PASSIVE if self._replay is not None else 0
        cmd = self._cmd
        if cmd is None:
            return np.zeros(self.n_input), flags, -1, -1
        if now - cmd.t_rx > self.watchdog_s:
            if not self._wd_active:
                self._wd_active = True
                self.counters.watchdog_trips += 1
            return np.zeros(self.n_input), flags | ml.FLAG_WATCHDOG, -1, -1
        u = np.clip(cmd.u, self.u_low, self.u_high)
        if np.any(u != cmd.u):
            flags |= ml.FLAG_CLAMPED
        sent = self._sent_at.get(cmd.seq)
        lat = -1 if sent is None else int(round((cmd.t_rx - sent) * 1e6))
        if self._replay is not None:
            u = np.zeros(self.n_input)
        return u, flags, cmd.seq, lat

    def _advance(self, u: np.ndarray) -> None:
        self._u_applied = u
        if self._replay is not None:
            self._state = self._replay.advance().copy()
        else:
            s, _ = self.plant.step(u)
            self._state = np.asarray(s, dtype=float).reshape(-1)

    # -- mbi-line ---------------------------------------------------------------------

    def _run_line(self) -> None:
        pc = time.perf_counter
        while True:
            now = pc()
            if self._should_stop(now):
                return
            if self._streaming and now >= self._next_tick:
                self._tick(now)
                self._next_tick += self.Ts
                if now - self._next_tick > 3 * self.Ts:  # we fell far behind: skip ahead
                    self.counters.overruns += 1
                    self._next_tick = now + self.Ts
            self._flush(now)
            data = self._wait(now, self._next_tick if self._streaming else None)
            if data:
                self._handle_line(data, pc())

    def _tick(self, now: float) -> None:
        self._seq = (self._seq + 1) % ml.SEQ_MOD
        passive = ml.FLAG_PASSIVE if self._replay is not None else 0
        aseq, lat = -1, -1
        if self._reset_req is not None:
            flags = passive | self._do_reset(now)
        elif self._seq == 0:  # the first sample of a stream: nothing applied yet
            flags = passive
        else:
            u, flags, aseq, lat = self._input(now)
            self._advance(u)
        values = tuple(int(v) for v in np.rint(self._state * np.asarray(self.state_scale)))
        t_us = int((now - self._t0) * 1e6)
        frame = ml.StateFrame(self._seq, t_us, aseq, lat, flags, values).encode()
        self._inject(frame, self._seq, now)

    def _do_reset(self, now: float) -> int:
        """Honour a pending RST; return the flags for this sample."""
        req, self._reset_req = self._reset_req, None
        if self._replay is not None:
            self._state = self._replay.restart().copy()
        else:
            try:
                if isinstance(req, np.ndarray):
                    s, _ = self.plant.reset(state=req)
                else:
                    s, _ = self.plant.reset()
            except (InputError, PlantError):  # a state the simulator refuses
                self.counters.bad_input += 1
                self._queue(ml.error_frame(ml.ERR_BAD_FIELDS, 1), None, now)
                return 0
            self._state = np.asarray(s, dtype=float).reshape(-1)
        self.counters.resets += 1
        self._cmd = None
        self._wd_active = False
        self._u_applied = np.zeros(self.n_input)
        return ml.FLAG_RESET

    def _handle_line(self, data: bytes, now: float) -> None:
        before = self._parser.stats.errors
        frames = self._parser.feed(data)
        self.counters.bad_input += self._parser.stats.errors - before
        for f in frames:
            if f.type == "U":
                self._on_command(f, now)
            elif f.type == "HELLO":
                self._on_hello(f, now)
            elif f.type == "RST":
                self._on_reset(f)
            elif f.type == "ERR":
                pass  # the host's complaint; nothing to do
            else:
                self.counters.bad_input += 1
                self._queue(ml.error_frame(ml.ERR_UNKNOWN_TYPE), None, now)

    def _on_hello(self, f: ml.Frame, now: float) -> None:
        if f.fields[:1] != (ml.PROTOCOL_VERSION,):
            self.counters.bad_input += 1
            self._queue(ml.error_frame(ml.ERR_VERSION, ml.PROTOCOL_VERSION), None, now)
            return
        self.counters.hellos += 1
        self._out.clear()  # stale frames of an earlier session
        self._wbuf.clear()
        self._last_send_at = now
        us = np.asarray(self.u_scale, dtype=float)
        info = ml.DeviceInfo(
            ml.PROTOCOL_VERSION,
            self.n_state,
            self.n_input,
            int(round(self.Ts * 1e6)),
            self.state_scale,
            self.u_scale,
            tuple(int(v) for v in np.ceil(self.u_low * us - 1e-9)),
            tuple(int(v) for v in np.floor(self.u_high * us + 1e-9)),
        )
        self._queue(info.encode(), None, now)
        self._streaming = True
        self._seq = -1
        self._t0 = now
        self._next_tick = now
        self._cmd = None
        self._wd_active = False
        self._sent_at.clear()

    def _on_command(self, f: ml.Frame, now: float) -> None:
        if not self._streaming:
            self.counters.bad_input += 1
            self._queue(ml.error_frame(ml.ERR_NOT_READY), None, now)
            return
        if len(f.fields) != 1 + self.n_input or ml.seq_diff(f.fields[0], self._seq) > 0:
            self.counters.bad_input += 1
            self._queue(ml.error_frame(ml.ERR_BAD_FIELDS, 0), None, now)
            return
        seq = f.fields[0]
        if self._cmd is not None and ml.seq_diff(seq, self._cmd.seq) < 0:
            return  # older than the command in effect
        u = np.asarray(f.fields[1:], dtype=float) / np.asarray(self.u_scale)
        self._cmd = _Cmd(seq, u, now)
        self._wd_active = False
        self.counters.commands_received += 1

    def _on_reset(self, f: ml.Frame) -> None:
        if not self._streaming:
            self.counters.bad_input += 1
            self._queue(ml.error_frame(ml.ERR_NOT_READY), None, time.perf_counter())
            return
        fl = f.fields
        if fl == (0,):
            self._reset_req = True
        elif len(fl) == 1 + self.n_state and fl[0] == 1:
            self._reset_req = np.asarray(fl[1:], dtype=float) / np.asarray(self.state_scale)
        else:
            self.counters.bad_input += 1
            self._queue(ml.error_frame(ml.ERR_BAD_FIELDS, 0), None, time.perf_counter())


class MbiLineDevice:
    """The device side of mbi-line: after HELLO, a state frame every period (the device's
    clock); U commands, RST resets (the ``mbi-line`` protocol's ``device``)."""

    def __init__(self, emulator: Emulator) -> None:
        self.emulator = emulator

    def run(self) -> None:
        self.emulator._run_line()


class LegacyDevice:
    """The device side of the EdRo legacy protocol, host-paced: each poll advances the
    simulator by the whole periods since the previous one and answers with the sensors; a
    command is the input from then on; a pause in polling of ``resync_gap_s`` starts a new
    session (the ``edro-legacy`` protocol's ``device``). Written on the emulator's services
    only, as a protocol of your own would be."""

    def __init__(self, emulator: Emulator) -> None:
        cal = emulator.calibration
        nj = cal.n_joints
        if (emulator.n_state, emulator.n_input) != (2 * nj, nj):
            raise InputError(
                f"edro-legacy with {nj} calibrated joints needs a plant with {2 * nj} "
                f"states [q1, q1_dot, ...] and {nj} inputs, got {emulator.n_state}, "
                f"{emulator.n_input}"
            )
        self.emulator = emulator
        self.parser = legacy.DeviceParser()
        self.anchor: float | None = None
        self.last_poll = -1e9

    def run(self) -> None:
        emu, pc = self.emulator, time.perf_counter
        while True:
            now = pc()
            if emu.stopping(now):
                return
            emu.flush(now)
            data = emu.receive(now)
            if not data:
                continue
            now = pc()
            for ev in self.parser.feed(data, now):
                if isinstance(ev, legacy.Command):
                    c = emu.calibration.joint_commands(legacy.decode_command(ev.data))
                    emu.command(emu.calibration.volts_from_command(c), now)
                else:
                    self._on_poll(now)
            emu.counters.bad_input = self.parser.stray_bytes + self.parser.incomplete

    def _on_poll(self, now: float) -> None:
        emu = self.emulator
        emu.counters.polls += 1
        if self.anchor is None or now - self.last_poll >= emu.resync_gap_s:
            self.anchor = now  # a new session, or the hand put the rig back
            emu.restart(reset_plant=emu.counters.polls > 1)
        else:
            n = int(round((now - self.anchor) / emu.Ts))
            if n > 0:
                self.anchor += n * emu.Ts
                for _ in range(n):
                    emu.advance(emu.input(now))
        self.last_poll = now
        q = emu.state[0::2]
        emu.send(legacy.encode_sensors(emu.calibration.raw_from_positions(q)), now)


def _make_link(pty_path: str, link: str) -> None:
    """Make ``link`` a symlink to ``pty_path``; only a dangling symlink (left by an emulator
    that was killed) is replaced: a live one belongs to another emulator, anything else to
    the user."""
    if os.path.islink(link):
        if os.path.exists(link):
            raise InputError(
                f"--link {link!r} already points to {os.readlink(link)!r}, which exists (another "
                "emulator?); choose a new path or stop that one"
            )
        os.remove(link)
    elif os.path.lexists(link):
        raise InputError(f"--link {link!r} exists and is not a symlink; choose a new path")
    try:
        os.symlink(pty_path, link)
    except OSError as exc:
        raise InputError(f"--link {link!r}: cannot make the symlink: {exc.strerror}") from None


def _remove_link(link: str, pty_path: str) -> None:
    """Remove ``link`` only if it is still our symlink (another emulator may own it now)."""
    try:
        if os.path.islink(link) and os.readlink(link) == pty_path:
            os.remove(link)
    except OSError:
        pass


def serve(
    emulator: Emulator,
    *,
    on_ready: Callable[[Emulator], None] | None = None,
    on_status: Callable[[EmulatorCounters], None] | None = None,
    status_every_s: float = 1.0,
) -> EmulatorCounters:
    """Run ``emulator`` until Ctrl-C, SIGTERM or its disconnect fault; return its counters.

    Parameters
    ----------
    emulator : Emulator
    on_ready : callable, optional
        Called once serving, with the emulator (print ``emulator.path`` there).
    on_status : callable, optional
        Called every ``status_every_s`` with the counters (a live display).
    """
    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():

        def _stop(signum: int, frame: object) -> None:
            raise KeyboardInterrupt

        # SIGINT explicitly too: a process started in the background inherits it ignored
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, _stop)
    try:
        emulator.start()
        if on_ready is not None:
            on_ready(emulator)
        while not emulator.wait(status_every_s):
            if on_status is not None:
                on_status(emulator.counters)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if emulator.error is not None:
        raise PlantError(f"the emulator stopped on an error: {emulator.error}") from emulator.error
    return emulator.counters
