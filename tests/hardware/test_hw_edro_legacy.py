"""EdRo legacy protocol: byte mapping, calibration, and the device-side byte parser."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.hardware import edro_legacy as lg

FAST = settings(max_examples=150, deadline=None)


def test_command_byte_mapping_is_exact():
    assert lg.command_bytes([0.0, -1.0, 1.0, 0.5, -0.5, 2.0]) == bytes([127, 0, 254, 191, 63, 254])
    assert lg.command_bytes([1 / 127, -1 / 127]) == bytes([128, 126])
    msg = lg.encode_command(np.zeros(6))
    assert msg == bytes([0]) + bytes([127] * 6)
    np.testing.assert_allclose(lg.decode_command(bytes([127, 0, 254, 255, 191, 63])),
                               [0, -1, 1, 1, 64 / 127, -64 / 127])  # fmt: skip
    with pytest.raises(InputError):
        lg.command_bytes([np.nan])
    with pytest.raises(InputError):
        lg.encode_command(np.zeros(3))
    with pytest.raises(DataFormatError):
        lg.decode_command(b"\x7f" * 5)


@given(st.lists(st.floats(-1, 1), min_size=6, max_size=6))
@FAST
def test_command_round_trip_within_half_a_step(c):
    back = lg.decode_command(lg.encode_command(c)[1:])
    np.testing.assert_allclose(back, c, atol=0.5 / 127 + 1e-12)


@given(st.lists(st.integers(0, 65535), min_size=7, max_size=7))
@FAST
def test_sensor_round_trip(raw):
    data = lg.encode_sensors(raw)
    assert len(data) == 14 and data[:2] == bytes([raw[0] >> 8, raw[0] & 0xFF])  # big-endian
    np.testing.assert_array_equal(lg.decode_sensors(data), raw)


def test_sensor_reply_length_is_checked():
    with pytest.raises(DataFormatError, match="14 bytes, got 13"):
        lg.decode_sensors(b"\0" * 13)


def test_calibration_maps_counts_and_volts():
    cal = lg.Calibration(
        offsets=(-32768.0, -1000, -32768, 0, 0, 0, -32768),
        gains=(1e-4, -2e-4, 1e-4, 1, 1, 1, 1e-4),
        joint_channels=(0, 1, 6),
        actuator_channels=(5, 0, 2),
        supply_voltage=12.0,
        command_limit=0.5,
        command_sign=(1, -1, 1),
    )
    raw = np.array([32768 + 10000, 1000 + 500, 0, 0, 0, 0, 32768 - 2000])
    np.testing.assert_allclose(cal.positions(raw), [1.0, -0.1, -0.2])
    back = cal.raw_from_positions(cal.positions(raw))
    np.testing.assert_array_equal(back[[0, 1, 6]], raw[[0, 1, 6]])
    msg, clamped, u_sent = cal.command_message(np.array([3.0, 3.0, 12.0]))
    assert clamped  # 12 V is a command of 1 > command_limit 0.5
    assert msg[0] == 0 and msg[1 + 1] == 127 and msg[1 + 3] == 127  # unused actuators: zero
    assert msg[1 + 5] == 127 + 32 and msg[1 + 0] == 127 - 32 and msg[1 + 2] == 127 + 64
    np.testing.assert_allclose(u_sent, [32 / 127 * 12, 32 / 127 * 12, 64 / 127 * 12])
    with pytest.raises(InputError):
        lg.Calibration(joint_channels=(0, 0, 1))
    with pytest.raises(InputError):
        lg.Calibration(command_limit=1.5)


def _messages():
    poll = st.just(("poll", None))
    cmd = st.binary(min_size=6, max_size=6).map(lambda b: ("cmd", b))
    return st.lists(st.one_of(poll, cmd), max_size=10)


def _encode(msgs):
    return b"".join(bytes([128]) if k == "poll" else bytes([0]) + b for k, b in msgs)


def _expected(msgs):
    return [lg.Poll() if k == "poll" else lg.Command(b) for k, b in msgs]


@given(_messages(), st.data())
@FAST
def test_device_parser_recovers_valid_streams_split_anywhere(msgs, data):
    stream = _encode(msgs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=5)))
    p, out, prev = lg.DeviceParser(), [], 0
    for c in [*cuts, len(stream)]:
        out += p.feed(stream[prev:c], now=0.0)
        prev = c
    assert out == _expected(msgs)


@given(st.binary(max_size=300), _messages())
@settings(max_examples=300, deadline=None)
def test_device_parser_never_raises_and_resyncs_after_a_quiet_gap(garbage, msgs):
    p = lg.DeviceParser(command_timeout_s=0.02)
    p.feed(garbage, now=0.0)  # anything at all
    out = p.feed(_encode(msgs), now=1.0)  # after a gap longer than the command timeout
    assert out == _expected(msgs)
    assert p.feed("text", now=2.0) == []  # type: ignore[arg-type]
