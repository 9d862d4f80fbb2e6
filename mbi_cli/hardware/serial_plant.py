"""A plant on the far end of a serial port: the Plant protocol over mbi-line or edro-legacy.

:class:`SerialPlant` opens any pyserial URL (a device path, ``socket://``, ``loop://``, a
pseudo-terminal), does the protocol's handshake and then behaves like a simulator:
``reset()`` returns the current state, ``step(u)`` sends ``u`` and returns the next state.
Every ``info`` dict carries the link's health for that step (see :meth:`SerialPlant.step`).
Timeouts and disconnects raise :class:`~mbi_cli.errors.PlantError` with a sentence that says
what happened.
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import serial

from mbi_cli.core import protocols
from mbi_cli.errors import ConfigError, DataFormatError, InputError, PlantError
from mbi_cli.hardware import edro_legacy as legacy
from mbi_cli.hardware import mbi_line as ml

__all__ = [
    "PROTOCOLS",
    "Layout",
    "LinkOptions",
    "SerialPlant",
    "open_port",
    "parse_plant_spec",
    "set_low_latency",
]

#: The built-in protocols (others are registered by name: :mod:`mbi_cli.core.protocols`).
PROTOCOLS = tuple(protocols.BUILTIN)

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_LINK_ERRORS = (serial.SerialException, OSError, ValueError)


def parse_plant_spec(spec: str) -> str | None:
    """The port URL of a ``--plant serial:PORT`` value, or None for any other plant name.

    ``serial:/dev/ttyUSB0`` gives ``/dev/ttyUSB0``, ``serial:socket://host:5000`` gives
    ``socket://host:5000``. An empty port is an InputError.
    """
    if not isinstance(spec, str) or not spec.startswith("serial:"):
        return None
    url = spec[len("serial:") :].strip()
    if not url:
        raise InputError("--plant serial:PORT needs a port, e.g. serial:/dev/ttyUSB0")
    return url


@dataclass(frozen=True)
class Layout:
    """What the far end's state and input are: names, units, periodicity, Ts and limits.

    The field names match the Plant protocol's attributes (and a config's ``system``
    section), so ``Layout(**system_fields)`` or :meth:`from_plant` build one.

    Attributes
    ----------
    state_names, units : tuple of str, (n_state,)
    periodic : tuple of bool, (n_state,)
    Ts : float
        Sampling period, s.
    u_low, u_high : tuple of float, (n_input,)
        The host's input limits (the device may clamp further).
    input_names, input_units : tuple of str, (n_input,)
        Default ``u1..um`` and ``V``.
    """

    state_names: tuple[str, ...]
    units: tuple[str, ...]
    periodic: tuple[bool, ...]
    Ts: float
    u_low: tuple[float, ...]
    u_high: tuple[float, ...]
    input_names: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = tuple(str(v) for v in self.state_names)
        n = len(names)
        units = tuple(str(v) for v in self.units)
        periodic = tuple(bool(v) for v in np.asarray(self.periodic).reshape(-1))
        lo = tuple(float(v) for v in np.asarray(self.u_low, dtype=float).reshape(-1))
        hi = tuple(float(v) for v in np.asarray(self.u_high, dtype=float).reshape(-1))
        m = len(lo)
        if n < 1 or len(units) != n or len(periodic) != n:
            raise InputError(
                f"layout: state_names, units and periodic need one entry per state, got "
                f"{n}, {len(units)}, {len(periodic)}"
            )
        if m < 1 or len(hi) != m or not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise InputError(f"layout: u_low < u_high needed per input, got {lo} and {hi}")
        if not all(math.isfinite(v) for v in lo + hi):
            raise InputError("layout: input limits must be finite")
        if not (math.isfinite(self.Ts) and self.Ts > 0):
            raise InputError(f"layout: Ts must be a positive number of seconds, got {self.Ts!r}")
        in_names = tuple(str(v) for v in self.input_names) or tuple(f"u{i + 1}" for i in range(m))
        in_units = tuple(str(v) for v in self.input_units) or ("V",) * m
        if len(in_names) != m or len(in_units) != m:
            raise InputError(f"layout: input_names and input_units need {m} entries each")
        for k, v in (
            ("state_names", names),
            ("units", units),
            ("periodic", periodic),
            ("u_low", lo),
            ("u_high", hi),
            ("input_names", in_names),
            ("input_units", in_units),
            ("Ts", float(self.Ts)),
        ):
            object.__setattr__(self, k, v)

    @property
    def n_state(self) -> int:
        """Number of state dimensions."""
        return len(self.state_names)

    @property
    def n_input(self) -> int:
        """Number of inputs."""
        return len(self.u_low)

    @classmethod
    def from_plant(cls, plant: Any) -> Layout:
        """The layout of a Plant object (e.g. the simulator an emulator wraps)."""
        return cls(
            state_names=tuple(plant.state_names),
            units=tuple(plant.units),
            periodic=tuple(np.asarray(plant.periodic, dtype=bool)),
            Ts=float(plant.Ts),
            u_low=tuple(np.asarray(plant.u_low, dtype=float).reshape(-1)),
            u_high=tuple(np.asarray(plant.u_high, dtype=float).reshape(-1)),
            input_names=tuple(plant.input_names),
            input_units=tuple(plant.input_units),
        )


def set_low_latency(port: serial.SerialBase) -> bool:
    """Set Linux's ASYNC_LOW_LATENCY on a real serial tty; False where unsupported.

    Uses pyserial's ``set_low_latency_mode`` (TIOCGSERIAL/TIOCSSERIAL). Pseudo-terminals,
    sockets, ``loop://`` and non-Linux systems do not support it; that is not an error.
    """
    fn = getattr(port, "set_low_latency_mode", None)
    if fn is None:
        return False
    try:
        fn(True)
    except (AttributeError, ValueError, OSError, serial.SerialException, NotImplementedError):
        return False
    return True


def open_port(url: str, *, baudrate: int = 115200) -> serial.SerialBase:
    """Open a pyserial URL exclusively (where supported), non-blocking reads, 8N1.

    Raises
    ------
    PlantError
        When the port cannot be opened, with the reason and what to check.
    """
    kwargs: dict[str, Any] = {"baudrate": int(baudrate), "timeout": 0, "exclusive": True}
    try:
        try:
            return serial.serial_for_url(url, **kwargs)
        except TypeError:  # a URL handler without the exclusive option
            del kwargs["exclusive"]
            return serial.serial_for_url(url, **kwargs)
    except (serial.SerialException, OSError, ValueError) as e:
        raise PlantError(
            f"cannot open serial port {url!r}: {e}. Check the path or URL, that the device is "
            "plugged in and powered, and that no other program holds the port"
        ) from e


class _Io:
    """Reads and writes on a pyserial port, turning its failures into PlantError."""

    def __init__(self, port: serial.SerialBase, name: str) -> None:
        self.port = port
        self.name = name
        try:
            self.fd: int | None = int(port.fileno())
        except (AttributeError, OSError, ValueError, serial.SerialException):
            self.fd = None
        if self.fd is not None and port.timeout != 0:
            port.timeout = 0  # reads never block; waiting is done with select
        self.bytes_in = 0

    def fail(self, doing: str, e: BaseException) -> PlantError:
        return PlantError(
            f"the serial link {self.name} was lost while {doing} ({e}): the device was "
            "disconnected or powered off, or the port was closed"
        )

    def waiting(self) -> int:
        try:
            return int(self.port.in_waiting)
        except _LINK_ERRORS as e:
            raise self.fail("checking for input", e) from e

    def read(self, timeout: float, doing: str) -> bytes:
        """Wait up to ``timeout`` s for at least one byte; return all that is available."""
        try:
            if self.fd is not None:
                if self.port.in_waiting == 0:
                    r, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
                    if not r:
                        return b""
                data = self.port.read(max(1, self.port.in_waiting))
            else:
                self.port.timeout = max(timeout, 0.0)
                data = self.port.read(max(1, self.port.in_waiting))
                if data and self.port.in_waiting:
                    data += self.port.read(self.port.in_waiting)
        except _LINK_ERRORS as e:
            raise self.fail(doing, e) from e
        self.bytes_in += len(data)
        return data

    def write(self, data: bytes, doing: str) -> None:
        try:
            self.port.write(data)
        except _LINK_ERRORS as e:
            raise self.fail(doing, e) from e

    def discard_input(self, doing: str) -> int:
        """Drop what is waiting; return how many bytes that was."""
        n = self.waiting()
        if n:
            try:
                self.port.read(n)
            except _LINK_ERRORS as e:
                raise self.fail(doing, e) from e
        return n


@dataclass
class _Totals:
    steps: int = 0
    lost: int = 0
    corrupt: int = 0
    skipped: int = 0
    deadline_misses: int = 0
    not_learned: int = 0
    watchdog: int = 0
    device_errors: int = 0
    saturated: int = 0
    rtt_s: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "rtt_s"}
        if self.rtt_s:
            d["rtt_median_s"] = float(np.median(self.rtt_s))
            d["rtt_p99_s"] = float(np.percentile(self.rtt_s, 99))
        return d


def _wrap(x: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    if periodic.any():
        y = np.mod(x + _PI, _TWO_PI) - _PI
        x = np.where(periodic, np.where(y >= _PI, -_PI, y), x)
    return x


class SerialPlant:
    """The Plant protocol over a serial link to a rig (or to :class:`Emulator`).

    Parameters
    ----------
    port : str or serial.SerialBase
        A pyserial URL to open (exclusively, low-latency where supported), or an open port
        object, which the plant then owns and closes.
    layout : Layout
        Names, units, periodicity, Ts and input limits of the state and input. For
        ``edro-legacy`` the state is ``[q1, q1_dot, q2, q2_dot, ...]`` and the input one
        voltage per joint.
    protocol : str
        A registered serial protocol (:mod:`mbi_cli.core.protocols`): ``mbi-line``,
        ``edro-legacy``, or one a plugin registers.
    calibration : Calibration, optional
        edro-legacy only: sensor and actuator mapping (defaults are assumptions).
    baudrate : int
        115200 for both protocols.
    timeout_s : float, optional
        How long ``step``/``reset`` wait for the next state (mbi-line) or for a sensor reply
        (edro-legacy, per poll) before the link counts as dead. Default
        ``max(0.2, 10 Ts)`` for mbi-line, ``max(0.05, Ts)`` per poll for edro-legacy.
    hello_retries : int
        Handshake attempts (HELLO for mbi-line, a probing poll for edro-legacy).
    hello_timeout_s : float
        Wait for an answer per attempt, s.
    reset : {"rst", "none"}
        mbi-line: ``"rst"`` sends RST on ``reset()`` (honoured by the emulator, optional on
        rigs: a device answering ERR or ignoring it is then only read); ``"none"`` never
        sends it.
    reset_pause_s : float
        edro-legacy: stop polling this long in ``reset()``; the emulator reads a pause
        longer than its ``resync_gap_s`` as "the hand put the rig back at its start".
    poll_retries : int
        edro-legacy: extra polls after a missing or short reply before raising.
    late_tolerance : float
        edro-legacy: a poll later than this fraction of Ts is a deadline miss.
    low_latency : bool
        Try to set ASYNC_LOW_LATENCY on the port (ignored where unsupported).

    Attributes
    ----------
    state_names, units, periodic, Ts, u_low, u_high, n_state, n_input, input_names,
    input_units : as in the Plant protocol.
    url : str
        The port's name.
    low_latency : bool
        Whether low-latency mode was set.
    device_info : DeviceInfo or None
        mbi-line: the device's INFO frame.
    totals : dict
        Cumulative link counters (steps, lost, corrupt, skipped, deadline_misses,
        not_learned, watchdog, device_errors, saturated, rtt median and p99; the p99 in
        periods and whether it fits in one, ``rtt_fits_period``).
    """

    def __init__(
        self,
        port: str | serial.SerialBase,
        layout: Layout,
        *,
        protocol: str = "mbi-line",
        calibration: legacy.Calibration | None = None,
        baudrate: int = 115200,
        timeout_s: float | None = None,
        hello_retries: int = 5,
        hello_timeout_s: float = 0.2,
        reset: str = "rst",
        reset_pause_s: float = 0.0,
        poll_retries: int = 2,
        late_tolerance: float = 0.1,
        low_latency: bool = True,
    ) -> None:
        try:
            spec = protocols.get(protocol)
        except ConfigError as exc:
            raise InputError(str(exc)) from None
        if reset not in ("rst", "none"):
            raise InputError(f"reset must be 'rst' or 'none', got {reset!r}")
        if int(hello_retries) < 1 or not hello_timeout_s > 0:
            raise InputError("hello_retries must be >= 1 and hello_timeout_s > 0")
        if timeout_s is not None and not timeout_s > 0:
            raise InputError(f"timeout_s must be > 0, got {timeout_s!r}")
        self.layout = layout
        self.protocol = protocol
        self.state_names = layout.state_names
        self.units = layout.units
        self.input_names = layout.input_names
        self.input_units = layout.input_units
        self.periodic = np.array(layout.periodic, dtype=bool)
        self.Ts = layout.Ts
        self.u_low = np.array(layout.u_low)
        self.u_high = np.array(layout.u_high)
        self.n_state = layout.n_state
        self.n_input = layout.n_input
        self.device_info: ml.DeviceInfo | None = None
        self._totals = _Totals()
        self._closed = False

        if isinstance(port, str):
            self.url = port
            self._port = open_port(port, baudrate=baudrate)
        else:
            self.url = str(getattr(port, "name", None) or getattr(port, "port", None) or port)
            self._port = port
        self.low_latency = set_low_latency(self._port) if low_latency else False
        self._io = _Io(self._port, self.url)
        try:
            options = LinkOptions(
                timeout_s=timeout_s, hello_retries=int(hello_retries),
                hello_timeout_s=float(hello_timeout_s), reset=reset, calibration=calibration,
                reset_pause_s=float(reset_pause_s), poll_retries=int(poll_retries),
                late_tolerance=float(late_tolerance),
            )  # fmt: skip
            self._link = spec.make_link(self, options)
            self._link.handshake()
        except BaseException:
            self._close_port()
            raise

    # -- Plant protocol ---------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | Sequence[float] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode and return the current state.

        Parameters
        ----------
        seed : int, optional
            Ignored: a real rig has no random generator to seed.
        state : array_like, shape (n_state,), optional
            mbi-line with ``reset="rst"``: asks the device to go to this state (the
            emulator does; a rig may not, and then the state is only read). edro-legacy
            cannot set states.

        Returns
        -------
        state : ndarray, shape (n_state,)
        info : dict
            ``saturated`` (False), ``reset`` (``"device"``: the device honoured a reset,
            ``"read"``: the state was only read), ``state_age_s``.
        """
        self._check_open()
        if state is not None:
            s = np.asarray(state, dtype=float).reshape(-1)
            if s.shape != (self.n_state,) or not np.all(np.isfinite(s)):
                raise InputError(
                    f"initial state must be {self.n_state} finite numbers, got {state!r}"
                )
            state = s
        try:
            return self._link.reset(state)
        except PlantError:
            self.close()
            raise

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict[str, Any]]:
        """Send ``u`` for the latest state; return the next state and the link's health.

        Parameters
        ----------
        u : float or array_like, shape (n_input,)
            Input; clipped to [u_low, u_high].

        Returns
        -------
        state : ndarray, shape (n_state,)
        info : dict
            ``saturated`` (host clip or device clamp), ``u`` (the input as encoded),
            ``state_age_s`` (age of the returned state, s), ``lost`` (samples missed),
            ``corrupt`` (damaged frames or replies seen since the last step), ``rtt_s``
            (link round trip, s, or None), ``deadline_miss`` (the command did not act over
            exactly this period), ``watchdog`` (the device zeroed the input),
            ``not_learned`` (the transition into this state must not be learned from), and
            per protocol ``seq``/``skipped`` (mbi-line) or ``late_s`` (edro-legacy).

        Raises
        ------
        PlantError
            On a timeout or a disconnect; the port is then closed after a last attempt to
            send zero.
        """
        self._check_open()
        arr = np.asarray(u, dtype=float).reshape(-1)
        if arr.shape != (self.n_input,):
            raise InputError(f"u must have shape ({self.n_input},), got {np.shape(u)}")
        if np.any(np.isnan(arr)):
            raise InputError("u is NaN; the controller produced no valid input")
        clipped = np.clip(arr, self.u_low, self.u_high)
        saturated = bool(np.any(clipped != arr))
        try:
            s, info = self._link.step(clipped)
        except PlantError:
            self.close()
            raise
        info["saturated"] = saturated or info.get("saturated", False)
        t = self._totals
        t.steps += 1
        t.lost += info["lost"]
        t.corrupt += info["corrupt"]
        t.skipped += info.get("skipped", 0)
        t.deadline_misses += bool(info["deadline_miss"])
        t.not_learned += bool(info["not_learned"])
        t.watchdog += bool(info["watchdog"])
        t.saturated += bool(info["saturated"])
        if info["rtt_s"] is not None:
            t.rtt_s.append(info["rtt_s"])
        return s, info

    # -- lifetime ---------------------------------------------------------------------

    @property
    def totals(self) -> dict[str, Any]:
        """Cumulative link counters since the plant was opened."""
        d = self._totals.as_dict()
        d["device_errors"] = getattr(self._link, "device_errors", 0)
        if "rtt_p99_s" in d:  # does a reading come back within the period it was asked in?
            d["rtt_p99_periods"] = d["rtt_p99_s"] / self.Ts
            d["rtt_fits_period"] = bool(d["rtt_p99_s"] <= self.Ts)
        return d

    @property
    def io(self) -> _Io:
        """The port as a protocol's host side uses it: ``read(timeout, doing)``, ``waiting()``,
        ``discard_input(doing)``, ``write(data, doing)``; every failure a PlantError naming
        the port and what was being done."""
        return self._io

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran."""
        return self._closed

    def close(self) -> bool:
        """Send zero input if the port still takes it, then close the port.

        Returns
        -------
        bool
            Whether zero was sent. Safe to call twice.
        """
        if self._closed:
            return False
        sent = False
        link = getattr(self, "_link", None)
        if link is not None:
            try:
                link.send_zero()
                self._port.flush()
                sent = True
            except (PlantError, *_LINK_ERRORS):
                sent = False
        self._close_port()
        return sent

    def _close_port(self) -> None:
        self._closed = True
        try:
            self._port.close()
        except _LINK_ERRORS:
            pass

    def _check_open(self) -> None:
        if self._closed:
            raise PlantError(f"the serial plant on {self.url} is closed; open a new one")

    def __enter__(self) -> SerialPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SerialPlant({self.url!r}, protocol={self.protocol!r}, n_state={self.n_state})"


@dataclass(frozen=True)
class LinkOptions:
    """The options of a :class:`SerialPlant` that a protocol's host side may read (each
    protocol takes the ones it has; see :mod:`mbi_cli.core.protocols`).

    Attributes
    ----------
    timeout_s : float or None
        How long to wait for a state before the link counts as dead (None: the protocol's
        default, a few periods).
    hello_retries : int; hello_timeout_s : float
        Handshake attempts and the wait for an answer per attempt, s.
    reset : {"rst", "none"}
        Whether ``reset()`` asks the device to reset (where the protocol can).
    calibration : Calibration or None
        The EdRo legacy sensor and actuator mapping (``serial.calibration``).
    reset_pause_s, poll_retries, late_tolerance :
        Host-paced protocols: the pause at a reset, extra polls after a missing reply, the
        fraction of Ts a poll may be late before it is a deadline miss.
    """

    timeout_s: float | None
    hello_retries: int = 5
    hello_timeout_s: float = 0.2
    reset: str = "rst"
    calibration: Any = None
    reset_pause_s: float = 0.0
    poll_retries: int = 2
    late_tolerance: float = 0.1


def mbi_line_link(plant: SerialPlant, o: LinkOptions) -> _MbiLineLink:
    """The host side of mbi-line (the ``mbi-line`` protocol's ``host``)."""
    return _MbiLineLink(
        plant,
        timeout_s=o.timeout_s if o.timeout_s is not None else max(0.2, 10 * plant.Ts),
        hello_retries=o.hello_retries,
        hello_timeout_s=o.hello_timeout_s,
        reset_mode=o.reset,
    )


def legacy_link(plant: SerialPlant, o: LinkOptions) -> _LegacyLink:
    """The host side of the EdRo legacy protocol (the ``edro-legacy`` protocol's ``host``)."""
    return _LegacyLink(
        plant,
        o.calibration if o.calibration is not None else legacy.Calibration(),
        timeout_s=o.timeout_s if o.timeout_s is not None else max(0.05, plant.Ts),
        retries=o.hello_retries,
        hello_timeout_s=o.hello_timeout_s,
        poll_retries=o.poll_retries,
        reset_pause_s=o.reset_pause_s,
        late_tolerance=o.late_tolerance,
    )


# -- mbi-line ------------------------------------------------------------------------------


class _MbiLineLink:
    """Host side of mbi-line: handshake, reset and device-clocked steps."""

    def __init__(
        self,
        plant: SerialPlant,
        *,
        timeout_s: float,
        hello_retries: int,
        hello_timeout_s: float,
        reset_mode: str,
    ) -> None:
        self.p = plant
        self.io = plant._io
        self.timeout_s = timeout_s
        self.hello_retries = hello_retries
        self.hello_timeout_s = hello_timeout_s
        self.reset_mode = reset_mode
        self.rst_supported: bool | None = None
        self.parser = ml.FrameParser()
        self.queue: deque[tuple[ml.Frame, float]] = deque()
        self.bad_frames = 0  # valid CRC, wrong field count for its type
        self.device_errors = 0
        self.last_error: tuple[int, ...] | None = None
        self.last: ml.StateFrame | None = None
        self.last_rx = 0.0
        self._err_mark = 0
        self.s_scale = np.ones(plant.n_state)
        self.u_scale = np.ones(plant.n_input)

    # reading

    def _pump(self, timeout: float, doing: str) -> bool:
        data = self.io.read(timeout, doing)
        if not data:
            return False
        t = time.perf_counter()
        for f in self.parser.feed(data):
            self.queue.append((f, t))
        return True

    def _errors(self) -> int:
        return self.parser.stats.errors + self.bad_frames

    def _note_error(self, frame: ml.Frame) -> None:
        self.device_errors += 1
        self.last_error = frame.fields

    def handshake(self) -> None:
        p = self.p
        self.io.discard_input("clearing stale input before the handshake")
        self.parser.reset()
        info = None
        t_start = time.perf_counter()
        for _ in range(self.hello_retries):
            self.io.write(ml.hello_frame(), "sending HELLO")
            deadline = time.perf_counter() + self.hello_timeout_s
            while info is None:
                while self.queue and info is None:
                    f, _ = self.queue.popleft()
                    if f.type == "INFO":
                        try:
                            info = ml.DeviceInfo.from_frame(f)
                        except DataFormatError as e:
                            raise PlantError(f"{p.url}: the device's INFO is invalid: {e}") from e
                    elif f.type == "ERR":
                        self._note_error(f)
                        if f.fields[:1] == (ml.ERR_VERSION,):
                            detail = f.fields[1] if len(f.fields) > 1 else "?"
                            raise PlantError(
                                f"{p.url}: the device does not speak mbi-line version "
                                f"{ml.PROTOCOL_VERSION} (it speaks version {detail}); update "
                                "its firmware or mbi"
                            )
                remaining = deadline - time.perf_counter()
                if info is not None or remaining <= 0:
                    break
                self._pump(remaining, "waiting for the device's INFO")
            if info is not None:
                break
        if info is None:
            waited = time.perf_counter() - t_start
            heard = self.parser.stats
            raise PlantError(
                f"{p.url}: no INFO answer to HELLO after {self.hello_retries} tries in "
                f"{waited:.1f} s ({self.io.bytes_in} bytes heard, {heard.frames} valid "
                f"frames, {heard.crc_errors} CRC errors). Is the device powered, is the baud "
                "rate right, and does it speak mbi-line?"
            )
        if info.version != ml.PROTOCOL_VERSION:
            raise PlantError(
                f"{p.url}: the device speaks mbi-line version {info.version}, this host "
                f"version {ml.PROTOCOL_VERSION}"
            )
        if (info.n_state, info.n_input) != (p.n_state, p.n_input):
            raise PlantError(
                f"{p.url}: the device has {info.n_state} states and {info.n_input} inputs, the "
                f"config {p.n_state} and {p.n_input}; fix system.state_names/u_low in the config"
            )
        if abs(info.Ts - p.Ts) > 0.005 * p.Ts + 1e-6:
            raise PlantError(
                f"{p.url}: the device samples every {info.Ts * 1e3:.3f} ms, the config says "
                f"Ts = {p.Ts * 1e3:.3f} ms; set system.Ts to the device's period"
            )
        p.device_info = info
        self.s_scale = np.array(info.state_scale, dtype=float)
        self.u_scale = np.array(info.u_scale, dtype=float)
        self.u_dev_low = np.array(info.u_low, dtype=float) / self.u_scale
        self.u_dev_high = np.array(info.u_high, dtype=float) / self.u_scale

    def _next_state(
        self, after: int | None, deadline: float, doing: str, flag: int = 0
    ) -> tuple[ml.StateFrame, float, int]:
        """The newest state frame after seq ``after``, waiting until ``deadline``.

        With ``flag``, the first frame that carries it is returned as soon as it is read, and
        the frames after it stay queued: a host that reads several frames at once (late, on
        a loaded machine) would otherwise skip the one frame that says the device reset.
        """
        best: tuple[ml.StateFrame, float] | None = None
        skipped = 0
        n = self.p.n_state
        while True:
            while self.queue:
                f, t = self.queue.popleft()
                if f.type == "S":
                    try:
                        sf = ml.StateFrame.from_frame(f, n)
                    except DataFormatError:
                        self.bad_frames += 1
                        continue
                    if after is None or ml.seq_diff(sf.seq, after) > 0:
                        if best is not None:
                            skipped += 1
                        best = (sf, t)
                        if sf.flags & flag:
                            return sf, t, skipped
                elif f.type == "ERR":
                    self._note_error(f)
            if best is not None:
                if self.io.waiting() == 0:
                    return best[0], best[1], skipped
                self._pump(0.0, doing)
                continue
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                raise PlantError(
                    f"{self.p.url}: no state frame for {self.timeout_s:.2f} s while {doing} "
                    f"(the device samples every {self.p.Ts * 1e3:.0f} ms): it stopped "
                    "streaming, was reset or the cable is loose"
                )
            self._pump(remaining, doing)

    def _state(self, sf: ml.StateFrame) -> np.ndarray:
        return _wrap(np.asarray(sf.values, dtype=float) / self.s_scale, self.p.periodic)

    # protocol operations

    def reset(self, state: np.ndarray | None) -> tuple[np.ndarray, dict[str, Any]]:
        how = "read"
        t0 = time.perf_counter()
        deadline = t0 + self.timeout_s
        if self.reset_mode == "rst" and self.rst_supported is not False:
            ints = None if state is None else [int(v) for v in np.rint(state * self.s_scale)]
            self.io.write(ml.reset_frame(ints), "sending RST")
            errs = self.device_errors
            sf = None
            after = None if self.last is None else self.last.seq
            unflagged = 0
            resent = 0
            while True:
                try:
                    cand, t_rx, _ = self._next_state(
                        after, deadline, "waiting for the reset", flag=ml.FLAG_RESET
                    )
                except PlantError:
                    if sf is None:
                        raise
                    if self.rst_supported is None:
                        self.rst_supported = False  # streams, but never flagged the reset
                    break
                after = cand.seq
                sf = (cand, t_rx)
                if cand.flags & ml.FLAG_RESET:
                    how = "device"
                    self.rst_supported = True
                    break
                unflagged += 1
                if self.rst_supported and unflagged >= 5 and resent < 3:
                    # a device that honoured RST before: its acknowledging frame was lost on
                    # the link (or the RST itself); ask again rather than give up on resets
                    self.io.write(ml.reset_frame(ints), "sending RST")
                    resent += 1
                    unflagged = 0
                if (
                    self.device_errors > errs
                    and self.last_error
                    and self.last_error[0]
                    in (
                        ml.ERR_UNSUPPORTED,
                        ml.ERR_UNKNOWN_TYPE,
                    )
                ):
                    self.rst_supported = False
                    break
                if time.perf_counter() > deadline:
                    if self.rst_supported is None:
                        self.rst_supported = False  # silently ignored
                    break
            frame, t_rx = sf
        else:
            after = None if self.last is None else self.last.seq
            frame, t_rx, _ = self._next_state(after, deadline, "reading the initial state")
        self.last, self.last_rx = frame, t_rx
        self._err_mark = self._errors()
        s = self._state(frame)
        return s, {
            "saturated": False,
            "reset": how,
            "seq": frame.seq,
            "state_age_s": time.perf_counter() - t_rx,
        }

    def step(self, u: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if self.last is None:
            raise PlantError(f"{self.p.url}: step() called before reset(); call reset() first")
        ints = [int(v) for v in np.rint(u * self.u_scale)]
        prev = self.last
        t_send = time.perf_counter()
        self.io.write(ml.command_frame(prev.seq, ints), "sending a command")
        hold = t_send - self.last_rx
        sf, t_rx, skipped = self._next_state(
            prev.seq, t_send + self.timeout_s, "waiting for the next state"
        )
        gap = ml.seq_diff(sf.seq, prev.seq)
        lost = max(gap - 1 - skipped, 0)
        errs = self._errors()
        corrupt = errs - self._err_mark
        self._err_mark = errs
        applied = sf.aseq == prev.seq
        rtt = sf.lat_us * 1e-6 - hold if applied and sf.lat_us >= 0 else None
        watchdog = bool(sf.flags & ml.FLAG_WATCHDOG)
        deadline_miss = not applied or gap != 1
        not_learned = bool(
            lost or corrupt or skipped or deadline_miss or watchdog or sf.flags & ml.FLAG_RESET
        )
        self.last, self.last_rx = sf, t_rx
        s = self._state(sf)
        u_sent = np.clip(
            np.asarray(ints, dtype=float) / self.u_scale, self.u_dev_low, self.u_dev_high
        )
        return s, {
            "saturated": bool(sf.flags & ml.FLAG_CLAMPED),
            "u": u_sent,
            "seq": sf.seq,
            "device_time_s": sf.t_us * 1e-6,
            "state_age_s": time.perf_counter() - t_rx,
            "lost": lost,
            "skipped": skipped,
            "corrupt": corrupt,
            "rtt_s": rtt,
            "deadline_miss": deadline_miss,
            "watchdog": watchdog,
            "passive": bool(sf.flags & ml.FLAG_PASSIVE),
            "not_learned": not_learned,
        }

    def send_zero(self) -> None:
        seq = 0 if self.last is None else self.last.seq
        self.io.write(ml.command_frame(seq, [0] * self.p.n_input), "sending zero")


# -- edro-legacy ---------------------------------------------------------------------------


class _LegacyLink:
    """Host side of the EdRo legacy protocol: host-paced polls, commands, differencing."""

    def __init__(
        self,
        plant: SerialPlant,
        calibration: legacy.Calibration,
        *,
        timeout_s: float,
        retries: int,
        hello_timeout_s: float,
        poll_retries: int,
        reset_pause_s: float,
        late_tolerance: float,
    ) -> None:
        nj = calibration.n_joints
        if (plant.n_state, plant.n_input) != (2 * nj, nj):
            raise InputError(
                f"edro-legacy with {nj} calibrated joints needs 2*{nj} states [q1, q1_dot, ...] "
                f"and {nj} inputs, the layout has {plant.n_state} and {plant.n_input}"
            )
        self.p = plant
        self.io = plant._io
        self.cal = calibration
        self.timeout_s = timeout_s
        self.retries = retries
        self.hello_timeout_s = hello_timeout_s
        self.poll_retries = poll_retries
        self.reset_pause_s = reset_pause_s
        self.late_tolerance = late_tolerance
        self.q: np.ndarray | None = None
        self.t_poll = 0.0
        self.t_next = 0.0
        self.pos_periodic = plant.periodic[0::2]
        self.device_errors = 0

    def _poll(
        self, timeout: float, tries: int, doing: str
    ) -> tuple[np.ndarray, float, float, int, int]:
        """Poll until a full reply; return (raw, t_send, t_rx, lost, corrupt)."""
        lost = corrupt = 0
        for _ in range(tries):
            if self.io.discard_input("clearing stray bytes before a poll"):
                corrupt += 1
            t_send = time.perf_counter()
            self.io.write(bytes([legacy.POLL]), "polling the sensors")
            buf = b""
            deadline = t_send + timeout
            while len(buf) < legacy.REPLY_LEN:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                buf += self.io.read(remaining, doing)
            t_rx = time.perf_counter()
            if len(buf) == legacy.REPLY_LEN and self.io.waiting() == 0:
                return legacy.decode_sensors(buf), t_send, t_rx, lost, corrupt
            if not buf:
                lost += 1
            else:
                corrupt += 1
        raise PlantError(
            f"{self.p.url}: no 14-byte sensor reply to {tries} polls ({timeout * 1e3:.0f} ms "
            f"each) while {doing}: the EdRo was disconnected or powered off, or the baud rate "
            "is not 115200"
        )

    def handshake(self) -> None:
        self.io.discard_input("clearing stale input")
        raw, _, _, _, _ = self._poll(self.hello_timeout_s, self.retries, "probing the EdRo")
        self.q = self.cal.positions(raw)

    def send_zero(self) -> None:
        msg, _, _ = self.cal.command_message(np.zeros(self.cal.n_joints))
        self.io.write(msg, "sending zero")

    def _state(self, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        dq = _wrap(q - q_prev, self.pos_periodic)
        s = np.empty(self.p.n_state)
        s[0::2] = _wrap(q, self.pos_periodic)
        s[1::2] = dq / self.p.Ts
        return s

    def reset(self, state: np.ndarray | None) -> tuple[np.ndarray, dict[str, Any]]:
        self.send_zero()
        if self.reset_pause_s > 0:
            time.sleep(self.reset_pause_s)
        tries = 1 + self.poll_retries
        raw0, _, _, _, _ = self._poll(self.timeout_s, tries, "reading the initial state")
        t0 = time.perf_counter()
        q0 = self.cal.positions(raw0)
        _sleep_until(t0 + self.p.Ts)
        raw1, t_send, t_rx, _, _ = self._poll(self.timeout_s, tries, "reading the initial state")
        q1 = self.cal.positions(raw1)
        self.q, self.t_poll, self.t_next = q1, t_send, t_send + self.p.Ts
        return self._state(q1, q0), {
            "saturated": False,
            "reset": "read",
            "state_age_s": time.perf_counter() - t_rx,
        }

    def step(self, u: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if self.t_next == 0.0:
            raise PlantError(f"{self.p.url}: step() called before reset(); call reset() first")
        msg, clamped, u_sent = self.cal.command_message(u)
        self.io.write(msg, "sending a command")
        _sleep_until(self.t_next)
        late = time.perf_counter() - self.t_next
        raw, t_send, t_rx, lost, corrupt = self._poll(
            self.timeout_s, 1 + self.poll_retries, "waiting for the sensor reply"
        )
        q = self.cal.positions(raw)
        s = self._state(q, self.q)
        if self.cal.max_speed is not None and np.any(np.abs(s[1::2]) > self.cal.max_speed):
            corrupt += 1  # an implausible jump: a misread reply
        ts = self.p.Ts
        self.t_next = self.t_next + ts if late <= 0.5 * ts else t_send + ts
        self.q, self.t_poll = q, t_send
        deadline_miss = late > self.late_tolerance * ts or lost > 0 or corrupt > 0
        return s, {
            "saturated": clamped,
            "u": u_sent,
            "late_s": late,
            "state_age_s": time.perf_counter() - t_rx,
            "lost": lost,
            "corrupt": corrupt,
            "rtt_s": t_rx - t_send,
            "deadline_miss": deadline_miss,
            "watchdog": False,
            "not_learned": bool(deadline_miss),
        }


def _sleep_until(t: float) -> None:
    dt = t - time.perf_counter()
    if dt > 0:
        time.sleep(dt)
