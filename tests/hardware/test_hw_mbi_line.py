"""mbi-line frames: encoding, the CRC, and a streaming parser that survives any input."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.hardware import mbi_line as ml

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

types = st.from_regex(r"[A-Z][A-Z0-9]{0,7}", fullmatch=True)
ints = st.integers(min_value=-(10**12), max_value=10**12)
frames = st.builds(
    ml.Frame, types, st.lists(ints, max_size=8).map(tuple)
)  # at most ~8 * 14 + 20 bytes: well under MAX_LINE
garbage = st.binary(max_size=80)


def test_crc_is_ccitt_false_and_frames_are_exact_bytes():
    assert ml.crc16(b"123456789") == 0x29B1  # the CRC-16/CCITT-FALSE check value
    payload = b"U,41,1500"
    assert ml.encode_frame("U", (41, 1500)) == b"$U,41,1500*%04X\n" % ml.crc16(payload)
    assert ml.hello_frame() == ml.encode_frame("HELLO", (1,))
    assert ml.reset_frame() == ml.encode_frame("RST", (0,))
    assert ml.reset_frame([3, -4]) == ml.encode_frame("RST", (1, 3, -4))
    assert ml.command_frame(2**32 + 5, [7]) == ml.encode_frame("U", (5, 7))  # seq wraps


@pytest.mark.parametrize(
    ("type_", "fields"),
    [("u", ()), ("1X", ()), ("TOOLONGTYPE", ()), ("S", (1.5,)), ("S", (True,)), ("S", (10**19,))],
)
def test_encode_rejects_what_the_parser_would_drop(type_, fields):
    with pytest.raises(InputError):
        ml.encode_frame(type_, fields)


def test_encode_rejects_over_long_frames():
    with pytest.raises(InputError, match="MAX_LINE"):
        ml.encode_frame("S", tuple([10**18] * 20))


@given(frames)
@FAST
def test_frame_round_trip(frame):
    p = ml.FrameParser()
    assert p.feed(frame.encode()) == [frame]
    assert p.stats == ml.ParserStats(frames=1)


@given(st.lists(frames, max_size=6), st.data())
@FAST
def test_frames_survive_any_split(fs, data):
    stream = b"".join(f.encode() for f in fs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    p, out, prev = ml.FrameParser(), [], 0
    for c in [*cuts, len(stream)]:
        out += p.feed(stream[prev:c])
        prev = c
    assert out == fs


@given(st.binary(max_size=600))
@settings(max_examples=300, deadline=None)
def test_random_bytes_never_raise(data):
    p = ml.FrameParser()
    out = p.feed(data)
    assert all(isinstance(f, ml.Frame) for f in out)
    s = p.stats
    assert s.bytes_dropped <= len(data)
    assert len(p._buf) <= ml.MAX_LINE  # bounded memory


@given(st.lists(st.tuples(garbage, frames), max_size=6), garbage)
@FAST
def test_valid_frames_interleaved_with_garbage_are_recovered(pairs, tail):
    """Every valid frame is recovered, in order, whatever garbage surrounds it."""
    stream = b"".join(g + f.encode() for g, f in pairs) + tail
    p = ml.FrameParser()
    out = p.feed(stream)
    want = [f for _, f in pairs]
    it = iter(out)  # garbage may (vanishingly rarely) form a valid frame: subsequence test
    assert all(any(w == o for o in it) for w in want)
    assert p.stats.frames == len(out)


@given(frames, st.integers(0, 10_000), st.integers(1, 255))
@FAST
def test_any_single_byte_error_is_detected_and_the_next_frame_survives(frame, pos, xor):
    raw = bytearray(frame.encode())
    raw[pos % len(raw)] ^= xor
    nxt = ml.Frame("S", (1, 2, 3))
    p = ml.FrameParser()
    out = p.feed(bytes(raw) + nxt.encode())
    assert out[-1] == nxt
    if out[:-1]:  # only a harmless change passes: the case of a CRC hex digit
        assert out[:-1] == [frame] and bytes(raw).lower() == frame.encode().lower()
    else:
        assert p.stats.errors >= 1


def test_parser_counts_each_kind_of_damage():
    good = ml.encode_frame("S", (1, 2))
    p = ml.FrameParser()
    bad_crc = good.replace(b"S,1,2", b"S,1,3")
    assert p.feed(bad_crc) == [] and p.stats.crc_errors == 1
    assert p.feed(b"$S,1,2*12\n") == [] and p.stats.malformed == 1  # CRC field too short
    assert p.feed(b"$S,1" + good) == [ml.Frame("S", (1, 2))]  # cut by a new '$'
    assert p.stats.malformed == 2
    assert p.feed(b"noise" + good) == [ml.Frame("S", (1, 2))] and p.stats.noise == 1
    payload = b"S,1.5"
    assert p.feed(b"$%s*%04X\n" % (payload, ml.crc16(payload))) == []  # good CRC, bad field
    assert p.stats.malformed == 3
    assert p.feed(b"$" + b"1" * 400 + b"\n" + good) == [ml.Frame("S", (1, 2))]  # over-long
    assert p.stats.malformed == 4
    assert p.feed(good.replace(b"\n", b"\r\n")) == [ml.Frame("S", (1, 2))]  # CRLF is fine
    lower = good[:-5] + good[-5:-1].lower() + b"\n"
    assert p.feed(lower) == [ml.Frame("S", (1, 2))]  # lower-case hex is fine
    assert p.feed("not bytes") == []  # type: ignore[arg-type]


def test_device_info_and_state_frame_round_trip():
    info = ml.DeviceInfo(1, 2, 1, 30000, (10**6, 10**6), (1000,), (-3000,), (3000,))
    [f] = ml.FrameParser().feed(info.encode())
    assert ml.DeviceInfo.from_frame(f) == info and info.Ts == pytest.approx(0.03)
    sf = ml.StateFrame(7, 210000, 6, 312, ml.FLAG_CLAMPED, (-3141592, 25))
    [f] = ml.FrameParser().feed(sf.encode())
    assert ml.StateFrame.from_frame(f, 2) == sf
    with pytest.raises(DataFormatError):
        ml.StateFrame.from_frame(f, 3)
    with pytest.raises(DataFormatError, match="fields"):
        ml.DeviceInfo.from_frame(ml.Frame("INFO", (1, 2, 1, 30000, 1)))
    assert ml.seq_diff(3, 2**32 - 2) == 5 and ml.seq_diff(5, 9) == -4
