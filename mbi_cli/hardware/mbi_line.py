"""The ``mbi-line`` protocol: ASCII frames with a CRC-16, for microcontroller rigs.

A frame is one line ``$TYPE,field,...*XXXX\\n``: ``TYPE`` is 1-8 upper-case letters or
digits starting with a letter, every field is a decimal integer (optional leading ``-``, at
most 19 digits), and ``XXXX`` is the CRC-16/CCITT-FALSE (polynomial 0x1021, initial value
0xFFFF, ``binascii.crc_hqx(payload, 0xFFFF)``) of the bytes between ``$`` and ``*``, as 4 hex
digits (upper case when sent; either case accepted). A ``\\r`` before the ``\\n`` is tolerated.
A whole frame, ``$`` to ``\\n``, is at most :data:`MAX_LINE` bytes. ``docs/protocols.md``
describes every frame type byte by byte.

The parser (:class:`FrameParser`) is streaming and total: it takes any bytes, never raises,
resynchronises on the next ``$`` after garbage, and counts what it had to drop.
"""

from __future__ import annotations

import binascii
import re
from dataclasses import dataclass, field
from typing import Any

from mbi_cli.errors import DataFormatError, InputError

__all__ = [
    "ERR_BAD_FIELDS",
    "ERR_NOT_READY",
    "ERR_UNKNOWN_TYPE",
    "ERR_UNSUPPORTED",
    "ERR_VERSION",
    "FLAG_CLAMPED",
    "FLAG_PASSIVE",
    "FLAG_RESET",
    "FLAG_WATCHDOG",
    "MAX_LINE",
    "PROTOCOL_VERSION",
    "SEQ_MOD",
    "DeviceInfo",
    "Frame",
    "FrameParser",
    "ParserStats",
    "StateFrame",
    "command_frame",
    "crc16",
    "encode_frame",
    "error_frame",
    "hello_frame",
    "reset_frame",
    "seq_diff",
]

PROTOCOL_VERSION = 1
"""The protocol version this module speaks (sent in HELLO, answered in INFO)."""

MAX_LINE = 256
"""Longest frame accepted, in bytes from ``$`` to ``\\n`` inclusive."""

SEQ_MOD = 1 << 32
"""Sequence numbers and device timestamps are unsigned and wrap modulo 2**32."""

# Flags of a state frame (bit mask).
FLAG_CLAMPED = 1
"""The device clamped the commanded input to its limits during the period."""
FLAG_WATCHDOG = 2
"""The watchdog held the input at zero during the period (no command for too long)."""
FLAG_RESET = 4
"""First sample after a RST was honoured."""
FLAG_PASSIVE = 8
"""Motors held at zero; the state is moved by hand (or replayed by the emulator)."""

# Error codes of an ERR frame.
ERR_UNKNOWN_TYPE = 2
ERR_VERSION = 3
ERR_BAD_FIELDS = 4
ERR_UNSUPPORTED = 5
ERR_NOT_READY = 6

_TYPE_RE = re.compile(rb"[A-Z][A-Z0-9]{0,7}")
_PAYLOAD_RE = re.compile(rb"[A-Z][A-Z0-9]{0,7}(?:,-?[0-9]{1,19})*")
_HEX = frozenset(b"0123456789abcdefABCDEF")
_FIELD_LIMIT = 10**19


def crc16(payload: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``payload`` (poly 0x1021, init 0xFFFF, no reflection, no xor)."""
    return binascii.crc_hqx(payload, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    """One decoded frame: its type and its integer fields.

    Attributes
    ----------
    type : str
        ``"HELLO"``, ``"INFO"``, ``"S"``, ``"U"``, ``"RST"``, ``"ERR"`` or any other valid
        type name (unknown types parse; the receiver decides what to do with them).
    fields : tuple of int
    """

    type: str
    fields: tuple[int, ...] = ()

    def encode(self) -> bytes:
        """The frame's bytes, ``$`` to ``\\n``."""
        return encode_frame(self.type, self.fields)


def encode_frame(type_: str, fields: tuple[int, ...] | list[int] = ()) -> bytes:
    """Encode one frame.

    Parameters
    ----------
    type_ : str
        1-8 upper-case letters or digits, starting with a letter.
    fields : sequence of int
        Each with ``|value| < 10**19``.

    Returns
    -------
    bytes
        ``$TYPE,f1,...*XXXX\\n``.

    Raises
    ------
    InputError
        On an invalid type name, a non-integer field or a frame longer than MAX_LINE.
    """
    tb = type_.encode("ascii", "replace") if isinstance(type_, str) else b""
    if not _TYPE_RE.fullmatch(tb):
        raise InputError(f"frame type must be 1-8 of A-Z0-9 starting with a letter, got {type_!r}")
    parts = [tb]
    for f in fields:
        if isinstance(f, bool) or not hasattr(f, "__index__"):
            raise InputError(f"frame fields must be integers, got {f!r} in a {type_} frame")
        v = int(f)
        if abs(v) >= _FIELD_LIMIT:
            raise InputError(f"frame field {v} does not fit in 19 digits ({type_} frame)")
        parts.append(str(v).encode("ascii"))
    payload = b",".join(parts)
    out = b"$" + payload + b"*" + f"{crc16(payload):04X}".encode("ascii") + b"\n"
    if len(out) > MAX_LINE:
        raise InputError(f"a {type_} frame of {len(out)} bytes exceeds MAX_LINE = {MAX_LINE}")
    return out


@dataclass
class ParserStats:
    """Counters of a :class:`FrameParser`.

    Attributes
    ----------
    frames : int
        Valid frames returned.
    crc_errors : int
        Complete frames whose CRC did not match.
    malformed : int
        Frames cut short by a new ``$``, over-long, or with a bad CRC field, type or field.
    noise : int
        Runs of bytes outside any frame (line noise, or a frame whose ``$`` was damaged).
    bytes_dropped : int
        Bytes that were not part of a valid frame.
    """

    frames: int = 0
    crc_errors: int = 0
    malformed: int = 0
    noise: int = 0
    bytes_dropped: int = 0

    @property
    def errors(self) -> int:
        """Damaged frames and noise runs seen: ``crc_errors + malformed + noise``."""
        return self.crc_errors + self.malformed + self.noise

    def copy(self) -> ParserStats:
        """A snapshot of the counters."""
        return ParserStats(
            self.frames, self.crc_errors, self.malformed, self.noise, self.bytes_dropped
        )


class FrameParser:
    """Streaming parser: ``feed(bytes) -> list[Frame]``, never raising on any input.

    Bytes before a ``$`` are dropped (one ``noise`` run per contiguous stretch). A frame
    runs from ``$`` to the next ``\\n``; a ``$`` inside it starts a new frame and the cut one
    counts as malformed. A frame with no ``\\n`` within ``max_line`` bytes is dropped as
    malformed and the parser hunts for the next ``$``. A complete line is checked for its CRC field
    (4 hex digits after the last ``*``), then its CRC, then the type and integer fields.

    Parameters
    ----------
    max_line : int
        Longest frame accepted, bytes.
    """

    def __init__(self, max_line: int = MAX_LINE) -> None:
        self.max_line = int(max_line)
        self.stats = ParserStats()
        self._buf = bytearray()  # empty, or a partial frame starting with '$'

    def reset(self) -> None:
        """Forget any partial frame (the counters are kept)."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Consume ``data``; return the complete valid frames it finished, in order."""
        out: list[Frame] = []
        st = self.stats
        if not isinstance(data, bytes | bytearray | memoryview):
            return out  # not bytes: nothing to parse
        buf = self._buf
        buf += data
        i, n, lim = 0, len(buf), self.max_line
        while i < n:
            if buf[i] != 0x24:  # not '$': noise up to the next '$'
                j = buf.find(b"$", i)
                end = n if j < 0 else j
                st.bytes_dropped += end - i
                st.noise += 1
                i = end
                continue
            nl = buf.find(b"\n", i + 1, i + lim)  # a frame ends within lim bytes
            d = buf.find(b"$", i + 1, nl if nl >= 0 else min(n, i + lim))
            if d >= 0:  # cut short by a new frame
                st.malformed += 1
                st.bytes_dropped += d - i
                i = d
                continue
            if nl >= 0:
                frame = self._decode(bytes(buf[i : nl + 1]))
                if frame is not None:
                    st.frames += 1
                    out.append(frame)
                else:
                    st.bytes_dropped += nl + 1 - i
                i = nl + 1
                continue
            if n - i >= lim:  # over-long: drop it, hunt for the next '$'
                st.malformed += 1
                st.bytes_dropped += lim
                i += lim
                continue
            break  # a partial frame: wait for more bytes
        del buf[:i]
        return out

    def _decode(self, line: bytes) -> Frame | None:
        body = line[1:-1]
        if body.endswith(b"\r"):
            body = body[:-1]
        star = body.rfind(b"*")
        crc_txt = body[star + 1 :]
        if star < 0 or len(crc_txt) != 4 or not all(c in _HEX for c in crc_txt):
            self.stats.malformed += 1
            return None
        payload = body[:star]
        if crc16(payload) != int(crc_txt, 16):
            self.stats.crc_errors += 1
            return None
        if not _PAYLOAD_RE.fullmatch(payload):
            self.stats.malformed += 1
            return None
        parts = payload.split(b",")
        return Frame(parts[0].decode("ascii"), tuple(int(p) for p in parts[1:]))


# -- frame types ---------------------------------------------------------------------------


def seq_diff(a: int, b: int) -> int:
    """``a - b`` for wrapping 32-bit counters, in [-2**31, 2**31)."""
    return (a - b + (SEQ_MOD >> 1)) % SEQ_MOD - (SEQ_MOD >> 1)


def hello_frame(version: int = PROTOCOL_VERSION) -> bytes:
    """``$HELLO,version*XXXX``: host asks for the device description and starts streaming."""
    return encode_frame("HELLO", (version,))


def command_frame(seq: int, values: list[int] | tuple[int, ...]) -> bytes:
    """``$U,seq,u1,...,um*XXXX``: the command answering state frame ``seq``, scaled ints."""
    return encode_frame("U", (seq % SEQ_MOD, *values))


def reset_frame(state: list[int] | tuple[int, ...] | None = None) -> bytes:
    """``$RST,0`` (device's own initial state) or ``$RST,1,x1,...,xn`` (go to this state)."""
    if state is None:
        return encode_frame("RST", (0,))
    return encode_frame("RST", (1, *state))


def error_frame(code: int, detail: int = 0) -> bytes:
    """``$ERR,code,detail*XXXX``."""
    return encode_frame("ERR", (code, detail))


@dataclass(frozen=True)
class DeviceInfo:
    """The INFO frame: what the device is and how it scales its integers.

    ``$INFO,version,n_state,n_input,Ts_us,sscale_1..n,uscale_1..m,ulow_1..m,uhigh_1..m``

    Attributes
    ----------
    version : int
        Protocol version the device speaks.
    n_state, n_input : int
    Ts_us : int
        Sampling period, microseconds.
    state_scale : tuple of int, (n_state,)
        Counts per state unit: value = integer / scale.
    u_scale : tuple of int, (n_input,)
        Counts per input unit (1000 for mV when the input is in V).
    u_low, u_high : tuple of int, (n_input,)
        The device's clamp, in input counts.
    """

    version: int
    n_state: int
    n_input: int
    Ts_us: int
    state_scale: tuple[int, ...]
    u_scale: tuple[int, ...]
    u_low: tuple[int, ...]
    u_high: tuple[int, ...]
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def Ts(self) -> float:  # noqa: N802 (the paper's symbol)
        """Sampling period, s."""
        return self.Ts_us * 1e-6

    def encode(self) -> bytes:
        """The INFO frame's bytes."""
        return encode_frame(
            "INFO",
            (
                self.version,
                self.n_state,
                self.n_input,
                self.Ts_us,
                *self.state_scale,
                *self.u_scale,
                *self.u_low,
                *self.u_high,
            ),
        )

    @classmethod
    def from_frame(cls, frame: Frame) -> DeviceInfo:
        """Decode an INFO frame; DataFormatError when its fields do not add up."""
        f = frame.fields
        if frame.type != "INFO" or len(f) < 4:
            raise DataFormatError(f"expected an INFO frame with >= 4 fields, got {frame}")
        version, n, m, ts = f[:4]
        if n < 1 or m < 1 or ts < 1 or len(f) != 4 + n + 3 * m:
            raise DataFormatError(
                f"INFO frame describes n_state={n}, n_input={m}, Ts_us={ts} but carries "
                f"{len(f)} fields (expected 4 + n_state + 3 n_input = {4 + n + 3 * m})"
            )
        ss = f[4 : 4 + n]
        us = f[4 + n : 4 + n + m]
        lo = f[4 + n + m : 4 + n + 2 * m]
        hi = f[4 + n + 2 * m :]
        if min(ss) < 1 or min(us) < 1 or any(a > b for a, b in zip(lo, hi, strict=True)):
            raise DataFormatError(f"INFO frame has non-positive scales or u_low > u_high: {f}")
        return cls(version, n, m, ts, tuple(ss), tuple(us), tuple(lo), tuple(hi))


@dataclass(frozen=True)
class StateFrame:
    """A state frame ``$S,seq,t_us,aseq,lat_us,flags,x1,...,xn*XXXX``.

    Attributes
    ----------
    seq : int
        Sample number, +1 per period since streaming started (wraps at 2**32).
    t_us : int
        Device clock at the sample, microseconds since streaming started (wraps at 2**32).
    aseq : int
        Sequence number of the command in effect over the period that ended at this sample,
        -1 when none was (no command yet, after a reset, or watchdog).
    lat_us : int
        For that command: microseconds from sending state frame ``aseq`` to receiving the
        command, as the device measured it; -1 when unknown.
    flags : int
        Bit mask of ``FLAG_*``.
    values : tuple of int, (n_state,)
        The state, each value times its ``state_scale``.
    """

    seq: int
    t_us: int
    aseq: int
    lat_us: int
    flags: int
    values: tuple[int, ...]

    def encode(self) -> bytes:
        """The state frame's bytes."""
        return encode_frame(
            "S",
            (
                self.seq % SEQ_MOD,
                self.t_us % SEQ_MOD,
                self.aseq,
                self.lat_us,
                self.flags,
                *self.values,
            ),
        )

    @classmethod
    def from_frame(cls, frame: Frame, n_state: int) -> StateFrame:
        """Decode an S frame with ``n_state`` values; DataFormatError otherwise."""
        f = frame.fields
        if frame.type != "S" or len(f) != 5 + n_state:
            raise DataFormatError(
                f"expected an S frame with {5 + n_state} fields, got {frame.type} with {len(f)}"
            )
        return cls(f[0], f[1], f[2], f[3], f[4], tuple(f[5:]))
