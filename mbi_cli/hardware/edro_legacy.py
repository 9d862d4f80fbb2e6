"""The EdRo arm's legacy byte protocol (recovered from the robot's original demo software).

115200 baud, 8N1, no framing and no CRC:

* **poll**: the host sends one byte ``0x80`` (128); the device answers 14 bytes, seven
  unsigned 16-bit sensor readings, big-endian, channel 0 first. A reading ``x`` means the
  physical value ``(x + offset) * gain`` (per channel, from the :class:`Calibration`).
* **command**: the host sends ``0x00`` then 6 actuator bytes, actuator 0 first. Byte ``b``
  means the normalised command ``(b - 127) / 127``: 127 is zero, 0 is -1, 254 is +1 (255 is
  read as +1). The device does not answer.

Joints 1-3 (base, upper arm, forearm) are the sensor channels and actuators the calibration
names; their velocities are not sent and are obtained by differencing successive positions.
Timeouts and length checks are the only guards: see ``docs/protocols.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mbi_cli.errors import DataFormatError, InputError

__all__ = [
    "BAUDRATE",
    "COMMAND",
    "N_ACTUATORS",
    "N_SENSORS",
    "POLL",
    "REPLY_LEN",
    "ZERO_BYTE",
    "Calibration",
    "DeviceParser",
    "command_bytes",
    "decode_command",
    "decode_sensors",
    "encode_command",
    "encode_sensors",
]

BAUDRATE = 115200
POLL = 0x80
"""Host -> device: send the sensor readings."""
COMMAND = 0x00
"""Host -> device: the next 6 bytes are actuator commands."""
N_SENSORS = 7
N_ACTUATORS = 6
REPLY_LEN = 2 * N_SENSORS
"""Bytes of a sensor reply: 7 big-endian uint16."""
ZERO_BYTE = 127
"""Actuator byte meaning zero command."""


def command_bytes(c: np.ndarray | Sequence[float]) -> bytes:
    """Actuator bytes for normalised commands: ``127 + round(127 c)``, c clipped to [-1, 1].

    ``round`` rounds half away from zero, so ``c`` and ``-c`` map symmetrically about 127.

    Parameters
    ----------
    c : array_like, shape (k,)
        Normalised commands; values outside [-1, 1] are clipped, NaN is an error.

    Returns
    -------
    bytes, length k
        Each in 0..254.
    """
    arr = np.asarray(c, dtype=float).reshape(-1)
    if np.any(np.isnan(arr)):
        raise InputError("actuator command is NaN")
    arr = np.clip(arr, -1.0, 1.0)
    x = 127.0 * arr
    steps = np.sign(x) * np.floor(np.abs(x) + 0.5)  # round half away from zero: symmetric
    return bytes(int(127 + v) for v in steps)


def encode_command(actuators: np.ndarray | Sequence[float]) -> bytes:
    """The 7-byte command message: ``0x00`` then 6 actuator bytes (see :func:`command_bytes`).

    Parameters
    ----------
    actuators : array_like, shape (6,)
        Normalised command of every actuator, in [-1, 1] (clipped).
    """
    arr = np.asarray(actuators, dtype=float).reshape(-1)
    if arr.shape != (N_ACTUATORS,):
        raise InputError(f"the EdRo takes {N_ACTUATORS} actuator commands, got {arr.shape}")
    return bytes([COMMAND]) + command_bytes(arr)


def decode_command(data: bytes) -> np.ndarray:
    """Normalised commands, shape (6,), from the 6 actuator bytes (255 reads as +1)."""
    if len(data) != N_ACTUATORS:
        raise DataFormatError(f"an EdRo command has {N_ACTUATORS} bytes, got {len(data)}")
    b = np.frombuffer(bytes(data), dtype=np.uint8).astype(float)
    return np.minimum((b - ZERO_BYTE) / 127.0, 1.0)


def encode_sensors(raw: np.ndarray | Sequence[int]) -> bytes:
    """The 14-byte sensor reply for 7 readings (clipped to 0..65535, rounded)."""
    arr = np.asarray(raw, dtype=float).reshape(-1)
    if arr.shape != (N_SENSORS,) or not np.all(np.isfinite(arr)):
        raise InputError(f"the EdRo reports {N_SENSORS} finite sensor readings, got {raw!r}")
    return np.clip(np.rint(arr), 0, 65535).astype(">u2").tobytes()


def decode_sensors(data: bytes) -> np.ndarray:
    """The 7 raw readings, int64 shape (7,), from a 14-byte reply; DataFormatError otherwise."""
    if len(data) != REPLY_LEN:
        raise DataFormatError(
            f"an EdRo sensor reply has {REPLY_LEN} bytes, got {len(data)}: the reply was "
            "cut short or merged with stray bytes"
        )
    return np.frombuffer(bytes(data), dtype=">u2").astype(np.int64)


@dataclass(frozen=True)
class Calibration:
    """How raw EdRo sensor readings and actuator bytes map to joint angles and volts.

    Attributes
    ----------
    offsets : tuple of 7 float
        Added to each raw reading (counts) before scaling.
    gains : tuple of 7 float
        Physical units per count, e.g. rad/count: value = (raw + offset) * gain.
    joint_channels : tuple of int
        Sensor channel (0-6) of each modelled joint, base first (default: 0, 1, 2).
    actuator_channels : tuple of int
        Actuator (0-5) driving each modelled joint (default: 0, 1, 2); the others get 127.
    supply_voltage : float
        Volts of a full-scale command: normalised command = sign * u / supply_voltage.
        Set it to 1 when the plant's input is already the normalised command.
    command_limit : float
        Largest |normalised command| ever sent, in (0, 1]; larger ones are clamped and
        flagged as saturated.
    command_sign : tuple of float or None
        +1 or -1 per joint, for motors wired the other way round; None = all +1.
    max_speed : float or None
        A joint speed, units/s, above which a difference of successive readings is treated
        as a corrupt reading (the transition is not learned from); None = no check.

    The defaults are assumptions (16-bit readings centred at 32768, 1e-4 rad per count,
    a +-12 V supply); the real arm's values belong in the config.
    """

    offsets: tuple[float, ...] = (-32768.0,) * N_SENSORS
    gains: tuple[float, ...] = (1e-4,) * N_SENSORS
    joint_channels: tuple[int, ...] = (0, 1, 2)
    actuator_channels: tuple[int, ...] = (0, 1, 2)
    supply_voltage: float = 12.0
    command_limit: float = 1.0
    command_sign: tuple[float, ...] | None = None
    max_speed: float | None = None

    def __post_init__(self) -> None:
        off = tuple(float(v) for v in self.offsets)
        gains = tuple(float(v) for v in self.gains)
        if len(off) != N_SENSORS or len(gains) != N_SENSORS:
            raise InputError(f"calibration offsets and gains need {N_SENSORS} values each")
        if not all(math.isfinite(v) for v in off + gains) or any(g == 0 for g in gains):
            raise InputError("calibration offsets and gains must be finite, gains non-zero")
        jc = tuple(int(v) for v in self.joint_channels)
        ac = tuple(int(v) for v in self.actuator_channels)
        if len(jc) < 1 or len(ac) != len(jc):
            raise InputError("calibration needs one sensor channel and one actuator per joint")
        if len(set(jc)) != len(jc) or not all(0 <= c < N_SENSORS for c in jc):
            raise InputError(f"joint_channels must be distinct channels in 0..6, got {jc}")
        if len(set(ac)) != len(ac) or not all(0 <= c < N_ACTUATORS for c in ac):
            raise InputError(f"actuator_channels must be distinct actuators in 0..5, got {ac}")
        sign = (
            (1.0,) * len(jc)
            if self.command_sign is None
            else tuple(float(v) for v in self.command_sign)
        )
        if len(sign) != len(jc) or any(s not in (1.0, -1.0) for s in sign):
            raise InputError(f"command_sign needs +1 or -1 per joint ({len(jc)}), got {sign}")
        if not (math.isfinite(self.supply_voltage) and self.supply_voltage > 0):
            raise InputError(f"supply_voltage must be > 0 V, got {self.supply_voltage!r}")
        if not (0 < self.command_limit <= 1):
            raise InputError(f"command_limit must be in (0, 1], got {self.command_limit!r}")
        if self.max_speed is not None and not self.max_speed > 0:
            raise InputError(f"max_speed must be > 0 or None, got {self.max_speed!r}")
        for name, value in (
            ("offsets", off),
            ("gains", gains),
            ("joint_channels", jc),
            ("actuator_channels", ac),
            ("command_sign", sign),
        ):
            object.__setattr__(self, name, value)

    @property
    def n_joints(self) -> int:
        """Number of modelled joints."""
        return len(self.joint_channels)

    # -- sensors ----------------------------------------------------------------------

    def positions(self, raw: np.ndarray) -> np.ndarray:
        """Joint positions, shape (n_joints,), from the 7 raw readings."""
        ch = list(self.joint_channels)
        r = np.asarray(raw, dtype=float)[ch]
        return (r + np.asarray(self.offsets)[ch]) * np.asarray(self.gains)[ch]

    def raw_from_positions(self, q: np.ndarray) -> np.ndarray:
        """Device side: the 7 raw readings, shape (7,), for joint positions ``q``.

        Channels that are not joints read ``-offset`` (a physical zero). Readings are
        rounded and clipped to 0..65535, as a 16-bit sensor would.
        """
        off = np.asarray(self.offsets, dtype=float)
        raw = -off
        ch = list(self.joint_channels)
        raw[ch] = np.asarray(q, dtype=float) / np.asarray(self.gains)[ch] - off[ch]
        return np.clip(np.rint(raw), 0, 65535)

    # -- actuators --------------------------------------------------------------------

    def command_from_volts(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        """Normalised commands, shape (n_joints,), for voltages ``u``, and whether clamped."""
        c = np.asarray(self.command_sign) * np.asarray(u, dtype=float) / self.supply_voltage
        lim = self.command_limit
        clamped = bool(np.any(np.abs(c) > lim + 1e-12))
        return np.clip(c, -lim, lim), clamped

    def volts_from_command(self, c: np.ndarray) -> np.ndarray:
        """Voltages, shape (n_joints,), for the joints' normalised commands ``c``."""
        return np.asarray(c, dtype=float) * self.supply_voltage * np.asarray(self.command_sign)

    def command_message(self, u: np.ndarray) -> tuple[bytes, bool, np.ndarray]:
        """The 7-byte command for joint voltages ``u``.

        Returns
        -------
        message : bytes
            ``0x00`` + 6 actuator bytes; actuators that are not joints get 127.
        clamped : bool
            Whether ``|u| / supply_voltage`` exceeded ``command_limit``.
        u_sent : ndarray, shape (n_joints,)
            The voltages the bytes actually encode (after clamping and quantisation).
        """
        c, clamped = self.command_from_volts(u)
        act = np.zeros(N_ACTUATORS)
        act[list(self.actuator_channels)] = c
        msg = encode_command(act)
        c_sent = decode_command(msg[1:])[list(self.actuator_channels)]
        return msg, clamped, self.volts_from_command(c_sent)

    def joint_commands(self, actuators: np.ndarray) -> np.ndarray:
        """Device side: the joints' normalised commands, shape (n_joints,), from 6 actuators."""
        return np.asarray(actuators, dtype=float)[list(self.actuator_channels)]


@dataclass(frozen=True)
class Poll:
    """A poll request (byte 128) seen by the device."""


@dataclass(frozen=True)
class Command:
    """A complete command seen by the device: the 6 actuator bytes."""

    data: bytes


class DeviceParser:
    """Device side of the legacy protocol: ``feed(bytes, now) -> [Poll() | Command(...)]``.

    Outside a command, byte 128 is a poll, byte 0 starts a command, any other byte is stray
    and dropped (counted). Inside a command the next 6 bytes are actuator bytes, whatever
    their value (so a 128 there is data, not a poll). A command left incomplete for more than
    ``command_timeout_s`` is dropped when the next byte arrives, which resynchronises the
    stream after a lost byte. Never raises.

    Attributes
    ----------
    polls, commands, stray_bytes, incomplete : int
        Counters.
    """

    def __init__(self, command_timeout_s: float = 0.02) -> None:
        self.command_timeout_s = float(command_timeout_s)
        self._cmd: bytearray | None = None
        self._t_cmd = 0.0
        self.polls = 0
        self.commands = 0
        self.stray_bytes = 0
        self.incomplete = 0

    def feed(self, data: bytes, now: float | None = None) -> list[Poll | Command]:
        """Consume ``data`` received at time ``now`` (``time.monotonic()`` by default)."""
        out: list[Poll | Command] = []
        if not isinstance(data, bytes | bytearray | memoryview):
            return out
        now = time.monotonic() if now is None else float(now)
        if self._cmd is not None and now - self._t_cmd > self.command_timeout_s and data:
            self.incomplete += 1
            self._cmd = None
        for b in bytes(data):
            if self._cmd is not None:
                self._cmd.append(b)
                if len(self._cmd) == N_ACTUATORS:
                    out.append(Command(bytes(self._cmd)))
                    self.commands += 1
                    self._cmd = None
            elif b == POLL:
                out.append(Poll())
                self.polls += 1
            elif b == COMMAND:
                self._cmd = bytearray()
                self._t_cmd = now
            else:
                self.stray_bytes += 1
        return out
