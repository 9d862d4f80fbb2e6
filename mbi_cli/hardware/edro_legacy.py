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

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mbi_cli.config import CalibrationConfig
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


class Calibration(CalibrationConfig):
    """How raw EdRo sensor readings and actuator bytes map to joint angles and volts.

    The fields, their defaults and their checks are those of the config's
    ``serial.calibration`` (:class:`~mbi_cli.config.CalibrationConfig`: offsets, gains,
    joint_channels, actuator_channels, supply_voltage, command_limit, command_sign,
    max_speed), defined once there; this class adds the mapping. Build it from a config
    with :meth:`of`, or directly with keywords (the same checks raise InputError).
    """

    @classmethod
    def of(cls, section: CalibrationConfig) -> Calibration:
        """The calibration of a config's ``serial.calibration`` section."""
        return cls(**{f.name: getattr(section, f.name) for f in dataclasses.fields(section)})

    @property
    def signs(self) -> tuple[float, ...]:
        """``command_sign`` with None resolved: +1 or -1 per joint."""
        return (1.0,) * self.n_joints if self.command_sign is None else self.command_sign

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
        c = np.asarray(self.signs) * np.asarray(u, dtype=float) / self.supply_voltage
        lim = self.command_limit
        clamped = bool(np.any(np.abs(c) > lim + 1e-12))
        return np.clip(c, -lim, lim), clamped

    def volts_from_command(self, c: np.ndarray) -> np.ndarray:
        """Voltages, shape (n_joints,), for the joints' normalised commands ``c``."""
        return np.asarray(c, dtype=float) * self.supply_voltage * np.asarray(self.signs)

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
