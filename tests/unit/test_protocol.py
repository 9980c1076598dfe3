"""The valve board wire protocol's codec (jam_controller.boards.protocol), without I/O."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings, strategies as st

from jam_controller.boards import protocol as p


def crc16_bitwise(data: bytes) -> int:
    """CRC-16/CCITT-FALSE written out bit by bit, as a firmware would (independent of binascii)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc_is_ccitt_false_with_its_check_value():
    assert p.crc16(b"123456789") == 0x29B1 == crc16_bitwise(b"123456789")


def test_cobs_matches_the_published_examples():
    # Cheshire & Baker's examples (Wikipedia's table)
    assert p.cobs_encode(b"\x00") == b"\x01\x01"
    assert p.cobs_encode(b"\x00\x00") == b"\x01\x01\x01"
    assert p.cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert p.cobs_encode(b"\x11\x00\x00\x00") == b"\x02\x11\x01\x01\x01"
    run = bytes(range(1, 255))
    assert p.cobs_encode(run) == b"\xff" + run + b"\x01"
    assert p.cobs_encode(b"\x00" + run) == b"\x01\xff" + run + b"\x01"


def test_a_state_frame_has_the_documented_layout():
    frame = p.State(counter=7, board_time_us=1000, acked_sequence=42, flags=int(p.BoardFlag.VENTED), rx_dropped=3,
                    vacuum_setpoint_pa=-10000, supply_vacuum_pa=-9990, fibers=((1, -9000),),
                    chambers=((1, 8000, 7990),))
    payload = p.encode_payload(frame)
    assert payload[:2] == bytes([p.VERSION, 0x82]) == bytes([2, 0x82])
    body = payload[2:-2]
    assert struct.unpack("<HIIHHiiBB", body[:24]) == (7, 1000, 42, 1, 3, -10000, -9990, 1, 1)
    assert struct.unpack("<Bi", body[24:29]) == (1, -9000)
    assert struct.unpack("<Bii", body[29:]) == (1, 8000, 7990)
    assert struct.unpack("<H", payload[-2:])[0] == crc16_bitwise(payload[:-2])


names = st.text(alphabet=st.characters(min_codepoint=0x21, max_codepoint=0x7E), min_size=1, max_size=p.MAX_NAME)
u32 = st.integers(0, 2**32 - 1)
i32 = st.integers(-2**31, 2**31 - 1)
frames = st.one_of(
    st.builds(p.Hello, st.integers(1, 500), st.integers(10, 60000)),
    st.builds(p.SetFibers, u32, st.integers(-2**31, 0),
              st.lists(st.tuples(st.integers(0, 63), st.booleans()), max_size=20,
                       unique_by=lambda x: x[0]).map(tuple)),
    st.builds(p.SetChambers, u32, st.lists(st.tuples(st.integers(0, 63), st.integers(0, 2**31 - 1)), max_size=20,
                                           unique_by=lambda x: x[0]).map(tuple)),
    st.builds(p.Vent, u32), st.just(p.Heartbeat()),
    st.builds(lambda board, chans, nf, pmax, vmin, rate, wd: p.Capabilities(
        board, tuple(chans[:nf]), tuple(chans[nf:]), pmax, vmin, -1, rate, wd),
        names, st.lists(names, min_size=1, max_size=30, unique=True), st.integers(0, 30), st.integers(1, 10**6),
        st.integers(-10**6, -2), st.integers(1, 500), st.integers(10, 60000)),
    st.builds(p.State, st.integers(0, 0xFFFF), u32, u32, st.integers(0, 0xFFFF), st.integers(0, 0xFFFF), i32, i32,
              st.lists(st.tuples(st.integers(0, 255), i32), max_size=30).map(tuple),
              st.lists(st.tuples(st.integers(0, 255), i32, i32), max_size=30).map(tuple)),
    st.builds(p.Error, u32, st.integers(0, 255), st.integers(0, 255)),
).filter(lambda f: not isinstance(f, p.State) or len(f.fibers) + len(f.chambers) <= p.MAX_CHANNELS)


@settings(max_examples=300, deadline=None)
@given(st.lists(frames, min_size=1, max_size=8), st.data())
def test_every_frame_round_trips_through_any_chunking(batch, data):
    stream = b"".join(p.encode(f) for f in batch)
    assert b"\x00" not in b"".join(p.cobs_encode(p.encode_payload(f)) for f in batch)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    decoder = p.Decoder()
    out = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)]):
        out += decoder.feed(stream[a:b])
    assert out == batch and decoder.dropped_total == 0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600))
def test_cobs_decode_inverts_encode(data):
    assert p.cobs_decode(p.cobs_encode(data)) == data


def test_bad_frames_are_refused_with_the_codec_error_and_a_reason():
    good = p.encode_payload(p.Vent(5))
    cases = {
        p.DropReason.SHORT: good[:3],
        p.DropReason.CRC: good[:-1] + bytes([good[-1] ^ 1]),
        p.DropReason.VERSION: p.encode_payload(p.Vent(5), version=3),
    }
    body = bytes([2, 0x04]) + b"\x01\x02"          # VENT with 2 body bytes instead of 4
    cases[p.DropReason.LENGTH] = body + struct.pack("<H", p.crc16(body))
    body = bytes([2, 0x7F])
    cases[p.DropReason.UNKNOWN_TYPE] = body + struct.pack("<H", p.crc16(body))
    body = bytes([2, 0x01]) + struct.pack("<HH", 501, 100)   # HELLO at 501 Hz
    cases[p.DropReason.VALUE] = body + struct.pack("<H", p.crc16(body))
    for reason, payload in cases.items():
        with pytest.raises(p.ProtocolError) as info:
            p.decode_payload(payload)
        assert info.value.reason == reason, (reason, info.value)


def test_an_endless_run_without_delimiter_is_dropped_and_the_buffer_stays_bounded():
    decoder = p.Decoder()
    for _ in range(100):
        assert decoder.feed(b"\x55" * 1000) == []
    assert len(decoder._buffer) <= 2 * p.MAX_PAYLOAD
    assert decoder.feed(b"\x00" + p.encode(p.Vent(9))) == [p.Vent(9)]
    assert decoder.dropped[p.DropReason.OVERSIZE] == 1


def test_encoding_refuses_values_outside_their_fields():
    for frame in (p.Hello(0, 100), p.Hello(100, 5), p.SetFibers(1, 10, ()), p.SetChambers(1, ((0, -1),)),
                  p.Vent(2**32), p.SetFibers(1, -5, ((0, True), (0, False)))):
        with pytest.raises(p.ProtocolError):
            p.encode(frame)


# ------------------------------------------------------------------ every frame type, byte for byte
def payload_of(kind: int, body: bytes, version: int = 2) -> bytes:
    data = bytes([version, kind]) + body
    return data + struct.pack("<H", crc16_bitwise(data))


EXAMPLES = [   # (frame, type byte, body as docs/valve-board-protocol.md lays it out)
    (p.Hello(100, 250), 0x01, struct.pack("<HH", 100, 250)),
    (p.Hello(1, 10), 0x01, struct.pack("<HH", 1, 10)),
    (p.Hello(500, 60000), 0x01, struct.pack("<HH", 500, 60000)),
    (p.SetFibers(7, -10000, ((3, True), (0, False))), 0x02, struct.pack("<IiB", 7, -10000, 2) + bytes([3, 1, 0, 0])),
    (p.SetFibers(2**32 - 1, -(2**31), ()), 0x02, struct.pack("<IiB", 2**32 - 1, -(2**31), 0)),
    (p.SetFibers(0, 0, ((63, True),)), 0x02, struct.pack("<IiB", 0, 0, 1) + bytes([63, 1])),
    (p.SetChambers(9, ((1, 12000), (0, 0))), 0x03, struct.pack("<IB", 9, 2) + struct.pack("<Bi", 1, 12000)
     + struct.pack("<Bi", 0, 0)),
    (p.SetChambers(1, ((63, 2**31 - 1),)), 0x03, struct.pack("<IB", 1, 1) + struct.pack("<Bi", 63, 2**31 - 1)),
    (p.Vent(5), 0x04, struct.pack("<I", 5)),
    (p.Vent(0), 0x04, struct.pack("<I", 0)),
    (p.Heartbeat(), 0x05, b""),
    (p.Capabilities("jam-v2", ("f0", "f1"), ("c0",), 20000, -80000, -1000, 500, 10, 50, 0), 0x81,
     struct.pack("<BBiiiHHHH", 2, 1, 20000, -80000, -1000, 500, 10, 50, 0) + b"\x06jam-v2\x02f0\x02f1\x02c0"),
    (p.Capabilities("B" * 31, (), ("~!",), 1, -2, -1, 1, 60000, 65535, 65535), 0x81,
     struct.pack("<BBiiiHHHH", 0, 1, 1, -2, -1, 1, 60000, 65535, 65535) + b"\x1f" + b"B" * 31 + b"\x02~!"),
    (p.State(65535, 2**32 - 1, 3, 0x03, 65535, -(2**31), 2**31 - 1, ((255, -5),), ()), 0x82,
     struct.pack("<HIIHHiiBB", 65535, 2**32 - 1, 3, 3, 65535, -(2**31), 2**31 - 1, 1, 0) + struct.pack("<Bi", 255, -5)),
    (p.Error(12, int(p.ErrorCode.OUT_OF_RANGE), 255), 0x83, struct.pack("<IBB", 12, 4, 255)),
    (p.Error(0, 0, 0), 0x83, struct.pack("<IBB", 0, 0, 0)),          # every u8 code and detail (channel 0)
]


@pytest.mark.parametrize("frame, kind, body", EXAMPLES)
def test_each_frame_type_encodes_to_its_documented_bytes_and_back(frame, kind, body):
    payload = payload_of(kind, body)
    assert p.encode_payload(frame) == payload
    assert p.encode(frame) == p.cobs_encode(payload) + b"\x00"
    assert p.decode_payload(payload) == frame
    decoder = p.Decoder()
    assert decoder.feed(p.encode(frame) * 3) == [frame] * 3
    assert decoder.frames == 3 and decoder.dropped_total == 0 and decoder.last_error is None


def refusal(payload: bytes) -> p.ProtocolError:
    with pytest.raises(p.ProtocolError) as info:
        p.decode_payload(payload)
    return info.value


def refused(payload: bytes):
    return refusal(payload).reason


I32 = "(-2147483648, 2147483647)"
U32 = "(0, 4294967295)"
CAPS_HEAD = struct.pack("<BBiiiHHHH", 0, 0, 1, -2, -1, 1, 10, 0, 0)   # no channels, valid limits: then the names
LIMITS_RULE = "limits: pressure_max_pa > 0, vacuum_min_pa < vacuum_max_pa <= 0"
NAME_RULE = "1..31 printable ASCII bytes without spaces"


# Every refusal of the decoder: its drop reason and its whole message, which names the frame type, the rule
# broken and the value that broke it (bad input gets a clear error naming what is wrong).
@pytest.mark.parametrize("kind, body, reason, message", [
    (0x01, struct.pack("<HH", 0, 100), p.DropReason.VALUE, "HELLO: state_rate = 0 outside (1, 500)"),
    (0x01, struct.pack("<HH", 501, 100), p.DropReason.VALUE, "HELLO: state_rate = 501 outside (1, 500)"),
    (0x01, struct.pack("<HH", 1, 9), p.DropReason.VALUE, "HELLO: watchdog_ms = 9 outside (10, 60000)"),
    (0x01, struct.pack("<HH", 1, 60001), p.DropReason.VALUE, "HELLO: watchdog_ms = 60001 outside (10, 60000)"),
    (0x01, struct.pack("<HHB", 1, 10, 0), p.DropReason.LENGTH, "HELLO: 5 body bytes, expected 4"),
    (0x02, struct.pack("<Ii", 1, -1), p.DropReason.LENGTH, "SET_FIBERS: short body"),
    (0x02, struct.pack("<IiB", 1, -1, 2) + bytes([0, 1]), p.DropReason.LENGTH,                 # 1 item of 2
     "SET_FIBERS: 11 body bytes, expected 13"),
    (0x02, struct.pack("<IiB", 1, 1, 0), p.DropReason.VALUE, "SET_FIBERS: vacuum_pa = 1 outside (-2147483648, 0)"),
    (0x02, struct.pack("<IiB", 1, -1, 2) + bytes([0, 1, 5, 2]), p.DropReason.VALUE,
     "SET_FIBERS: fiber 5 valve state = 2 outside (0, 1)"),
    (0x02, struct.pack("<IiB", 1, -1, 2) + bytes([4, 1, 4, 0]), p.DropReason.VALUE, "SET_FIBERS: a fiber listed twice"),
    (0x02, struct.pack("<IiB", 1, -1, 65) + b"".join(bytes([i, 1]) for i in range(65)), p.DropReason.VALUE,
     "SET_FIBERS: 65 channels, at most 64"),
    (0x03, struct.pack("<I", 1), p.DropReason.LENGTH, "SET_CHAMBERS: short body"),
    (0x03, struct.pack("<IB", 1, 1), p.DropReason.LENGTH, "SET_CHAMBERS: 5 body bytes, expected 10"),
    (0x03, struct.pack("<IB", 1, 2) + struct.pack("<Bi", 0, 5) + struct.pack("<Bi", 7, -1), p.DropReason.VALUE,
     "SET_CHAMBERS: chamber 7 setpoint = -1 outside (0, 2147483647)"),
    (0x03, struct.pack("<IB", 1, 2) + struct.pack("<Bi", 2, 5) * 2, p.DropReason.VALUE,
     "SET_CHAMBERS: a chamber listed twice"),
    (0x03, struct.pack("<IB", 1, 65) + b"".join(struct.pack("<Bi", i, 0) for i in range(65)), p.DropReason.VALUE,
     "SET_CHAMBERS: 65 channels, at most 64"),
    (0x04, b"", p.DropReason.LENGTH, "VENT: 0 body bytes, expected 4"),
    (0x05, b"\x00", p.DropReason.LENGTH, "HEARTBEAT: 1 body bytes, expected 0"),
    (0x81, CAPS_HEAD[:-2], p.DropReason.LENGTH, "CAPABILITIES: short body"),
    (0x81, CAPS_HEAD, p.DropReason.LENGTH, "CAPABILITIES: names run past the frame end"),      # no board name
    (0x81, CAPS_HEAD + b"\x03ab", p.DropReason.LENGTH, "CAPABILITIES: a name of 3 bytes"),     # cut short
    (0x81, CAPS_HEAD + b"\x00", p.DropReason.VALUE, "CAPABILITIES: a name of 0 bytes"),
    (0x81, CAPS_HEAD + b"\x20" + b"a" * 32, p.DropReason.VALUE, "CAPABILITIES: a name of 32 bytes"),
    (0x81, CAPS_HEAD + b"\x02a b", p.DropReason.VALUE, "CAPABILITIES: a name that is not printable ASCII"),
    (0x81, CAPS_HEAD + b"\x01ax", p.DropReason.LENGTH, "CAPABILITIES: bytes after the last name"),
    (0x81, struct.pack("<BBiiiHHHH", 40, 25, 1, -2, -1, 1, 10, 0, 0), p.DropReason.VALUE, "CAPABILITIES: 65 channels"),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 0, -2, -1, 1, 10, 0, 0) + b"\x01a", p.DropReason.VALUE,
     "CAPABILITIES: pressure_max_pa = 0, vacuum_min_pa = -2, vacuum_max_pa = -1; " + LIMITS_RULE),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 1, -1, -1, 1, 10, 0, 0) + b"\x01a", p.DropReason.VALUE,  # vmin == vmax
     "CAPABILITIES: pressure_max_pa = 1, vacuum_min_pa = -1, vacuum_max_pa = -1; " + LIMITS_RULE),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 1, -2, 1, 1, 10, 0, 0) + b"\x01a", p.DropReason.VALUE,           # vmax > 0
     "CAPABILITIES: pressure_max_pa = 1, vacuum_min_pa = -2, vacuum_max_pa = 1; " + LIMITS_RULE),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 1, -2, 0, 501, 10, 0, 0) + b"\x01a", p.DropReason.VALUE,
     "CAPABILITIES: max_state_rate = 501 outside (1, 500)"),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 1, -2, 0, 0, 10, 0, 0) + b"\x01a", p.DropReason.VALUE,
     "CAPABILITIES: max_state_rate = 0 outside (1, 500)"),
    (0x81, struct.pack("<BBiiiHHHH", 0, 0, 1, -2, 0, 1, 9, 0, 0) + b"\x01a", p.DropReason.VALUE,
     "CAPABILITIES: min_watchdog_ms = 9 outside (10, 60000)"),
    (0x81, struct.pack("<BBiiiHHHH", 1, 1, 1, -2, 0, 1, 10, 0, 0) + b"\x01a\x01x\x01x", p.DropReason.VALUE,
     "CAPABILITIES: channel names must be unique"),
    (0x82, struct.pack("<HIIHHiiB", 0, 0, 0, 0, 0, 0, 0, 0), p.DropReason.LENGTH, "STATE: short body"),
    (0x82, struct.pack("<HIIHHiiBB", 0, 0, 0, 0, 0, 0, 0, 1, 0), p.DropReason.LENGTH,
     "STATE: 24 body bytes, expected 29"),
    (0x82, struct.pack("<HIIHHiiBB", 0, 0, 0, 0, 0, 0, 0, 40, 25) + struct.pack("<Bi", 0, 0) * 40
     + struct.pack("<Bii", 0, 0, 0) * 25, p.DropReason.VALUE, "STATE: 65 channels"),
    (0x83, struct.pack("<IB", 1, 1), p.DropReason.LENGTH, "ERROR: 5 body bytes, expected 6"),
    (0x06, b"", p.DropReason.UNKNOWN_TYPE, "unknown frame type 0x06"),
])
def test_a_payload_that_breaks_a_rule_is_refused_with_its_reason_and_a_message_naming_it(kind, body, reason, message):
    error = refusal(payload_of(kind, body))
    assert (error.reason, str(error)) == (reason, message)


def test_a_capabilities_frame_at_the_channel_limit_is_accepted():
    names = tuple(f"c{i}" for i in range(64))
    caps = p.Capabilities("b", names[:40], names[40:], 1, -2, 0, 1, 10)
    assert p.decode_payload(p.encode_payload(caps)) == caps
    state = p.State(0, 0, 0, 0, 0, 0, 0, ((0, 0),) * 30, ((0, 0, 0),) * 34)
    assert p.decode_payload(p.encode_payload(state)) == state
    for frame in (p.SetFibers(1, -1, tuple((i, i % 2 == 0) for i in range(64))),
                  p.SetChambers(1, tuple((i, 100 * i) for i in range(64))),
                  p.SetChambers(1, ()), p.State(0, 0, 0, 0, 0, 0, 0, (), ())):   # 64 channels, or none
        assert p.decode_payload(p.encode_payload(frame)) == frame
    many = struct.pack("<HIIHHiiBB", 0, 0, 0, 0, 0, 0, 0, 0, 65) + struct.pack("<Bii", 0, 0, 0) * 65
    assert refused(payload_of(0x82, many)) == p.DropReason.VALUE                  # 65 chambers
    head = struct.pack("<BBiiiHHHH", 0, 0, 1, -2, -1, 1, 10, 0, 0)
    assert refused(payload_of(0x81, head + b"\x02a\x7f")) == p.DropReason.VALUE   # DEL is not printable
    assert refused(payload_of(0x81, head + b"\x02a\x80")) == p.DropReason.VALUE


def test_payload_length_limits_and_the_checks_order():
    short = refusal(b"\x01\x05\x00")
    assert (short.reason, str(short)) == (p.DropReason.SHORT, "3 bytes, a frame has at least 4")
    assert refused(b"") == p.DropReason.SHORT
    assert p.decode_payload(payload_of(0x05, b"")) == p.Heartbeat()                # 4 bytes: the shortest frame
    big = payload_of(0x7F, b"\x00" * (p.MAX_PAYLOAD - 4))
    assert len(big) == p.MAX_PAYLOAD and refused(big) == p.DropReason.UNKNOWN_TYPE  # at the limit: read
    over = refusal(payload_of(0x7F, b"\x00" * (p.MAX_PAYLOAD - 3)))
    assert (over.reason, str(over)) == (p.DropReason.OVERSIZE, "1025 bytes, at most 1024")
    bad = bytearray(payload_of(0x04, struct.pack("<I", 5)))
    for i in range(len(bad)):                                  # any flipped bit is a CRC error (before the version)
        for bit in range(8):
            flipped = bytes(bad[:i]) + bytes([bad[i] ^ (1 << bit)]) + bytes(bad[i + 1:])
            assert refused(flipped) == p.DropReason.CRC, (i, bit)
    assert refused(payload_of(0x04, struct.pack("<I", 5), version=0)) == p.DropReason.VERSION
    error = pytest.raises(p.ProtocolError, p.decode_payload, payload_of(0x04, b"", version=7)).value
    assert str(error) == "protocol version 7, this end speaks 1, 2" and isinstance(error, ValueError)
    assert (error.version, error.kind) == (7, 0x04)           # a good CRC: the bytes that say what it was


# Every refusal of the encoder: its whole message, which names the field (or the rule) and the value and range.
@pytest.mark.parametrize("frame, message", [
    (p.Hello(0, 100), "state_rate = 0 outside (1, 500)"), (p.Hello(501, 100), "state_rate = 501 outside (1, 500)"),
    (p.Hello(1.0, 100), "state_rate = 1.0 outside (1, 500)"),
    (p.Hello(1, 9), "watchdog_ms = 9 outside (10, 60000)"),
    (p.Hello(1, 60001), "watchdog_ms = 60001 outside (10, 60000)"),
    (p.SetFibers(2**32, -1, ()), f"sequence = 4294967296 outside {U32}"),
    (p.SetFibers(-1, -1, ()), f"sequence = -1 outside {U32}"),
    (p.SetFibers(1, 1, ()), "vacuum_pa = 1 outside (-2147483648, 0)"),
    (p.SetFibers(1, -1, ((64, True),)), "fiber = 64 outside (0, 63)"),
    (p.SetFibers(1, -1, ((-1, True),)), "fiber = -1 outside (0, 63)"),
    (p.SetFibers(1, -1, ((3, True), (3, False))), "a fiber listed twice"),
    (p.SetFibers(1, -1, tuple((i, True) for i in range(65))), "too many channels"),
    (p.SetChambers(1, ((64, 0),)), "chamber = 64 outside (0, 63)"),
    (p.SetChambers(1, ((0, 2**31),)), "setpoint = 2147483648 outside (0, 2147483647)"),
    (p.SetChambers(1, ((0, -1),)), "setpoint = -1 outside (0, 2147483647)"),
    (p.SetChambers(1, ((0, 1), (0, 2))), "a chamber listed twice"),
    (p.SetChambers(1, tuple((i, 0) for i in range(65))), "too many channels"),
    (p.SetChambers(2**32, ()), f"sequence = 4294967296 outside {U32}"),
    (p.Vent(-1), f"sequence = -1 outside {U32}"), (p.Vent(2**32), f"sequence = 4294967296 outside {U32}"),
    (p.Capabilities("b", ("a",), ("a",), 1, -2, 0, 1, 10), "channel names must be unique"),
    (p.Capabilities("b", tuple(f"f{i}" for i in range(33)), tuple(f"c{i}" for i in range(32)), 1, -2, 0, 1, 10),
     "65 channels, at most 64"),
    (p.Capabilities("b", (), (), 0, -2, 0, 1, 10), LIMITS_RULE),
    (p.Capabilities("b", (), (), 1, -2, -2, 1, 10), LIMITS_RULE),
    (p.Capabilities("b", (), (), 1, -2, 1, 1, 10), LIMITS_RULE),
    (p.Capabilities("b", (), (), 2**31, -2, 0, 1, 10), f"pressure_max_pa = 2147483648 outside {I32}"),
    (p.Capabilities("b", (), (), 1, -(2**31) - 1, 0, 1, 10), f"vacuum_min_pa = -2147483649 outside {I32}"),
    (p.Capabilities("b", (), (), 1, -2, -1.0, 1, 10), f"vacuum_max_pa = -1.0 outside {I32}"),   # not an integer
    (p.Capabilities("b", (), (), 1, -2, 0, 0, 10), "max_state_rate = 0 outside (1, 500)"),
    (p.Capabilities("b", (), (), 1, -2, 0, 1, 60001), "min_watchdog_ms = 60001 outside (10, 60000)"),
    (p.Capabilities("", (), (), 1, -2, 0, 1, 10), "board '': " + NAME_RULE),
    (p.Capabilities("b" * 32, (), (), 1, -2, 0, 1, 10), f"board '{'b' * 32}': " + NAME_RULE),
    (p.Capabilities("a b", (), (), 1, -2, 0, 1, 10), "board 'a b': " + NAME_RULE),
    (p.Capabilities("b", ("é",), (), 1, -2, 0, 1, 10), "channel 'é': " + NAME_RULE),
    (p.Capabilities("b", (), ("\x7f",), 1, -2, 0, 1, 10), r"channel '\x7f': " + NAME_RULE),
    (p.State(65536, 0, 0, 0, 0, 0, 0, (), ()), "counter = 65536 outside (0, 65535)"),
    (p.State(0, 2**32, 0, 0, 0, 0, 0, (), ()), f"board_time_us = 4294967296 outside {U32}"),
    (p.State(0, 0, -1, 0, 0, 0, 0, (), ()), f"acked_sequence = -1 outside {U32}"),
    (p.State(0, 0, 0, 65536, 0, 0, 0, (), ()), "flags = 65536 outside (0, 65535)"),
    (p.State(0, 0, 0, 0, 65536, 0, 0, (), ()), "rx_dropped = 65536 outside (0, 65535)"),
    (p.State(0, 0, 0, 0, 0, 2**31, 0, (), ()), f"vacuum_setpoint_pa = 2147483648 outside {I32}"),
    (p.State(0, 0, 0, 0, 0, 0, -(2**31) - 1, (), ()), f"supply_vacuum_pa = -2147483649 outside {I32}"),
    (p.State(0, 0, 0, 0, 0, 0, 0, ((256, 0),), ()), "flags = 256 outside (0, 255)"),
    (p.State(0, 0, 0, 0, 0, 0, 0, ((0, 2**31),), ()), f"pressure = 2147483648 outside {I32}"),
    (p.State(0, 0, 0, 0, 0, 0, 0, (), ((256, 0, 0),)), "flags = 256 outside (0, 255)"),
    (p.State(0, 0, 0, 0, 0, 0, 0, (), ((0, 2**31, 0),)), f"setpoint = 2147483648 outside {I32}"),
    (p.State(0, 0, 0, 0, 0, 0, 0, (), ((0, 0, 2**31),)), f"pressure = 2147483648 outside {I32}"),
    (p.State(0, 0, 0, 0, 0, 0, 0, ((0, 0),) * 33, ((0, 0, 0),) * 32), "too many channels"),
    (p.Error(2**32, 1, 0), f"sequence = 4294967296 outside {U32}"), (p.Error(0, 256, 0), "code = 256 outside (0, 255)"),
    (p.Error(0, 1, 256), "detail = 256 outside (0, 255)"), (p.Error(0, -1, 0), "code = -1 outside (0, 255)"),
    (p.Error(0, 1, -1), "detail = -1 outside (0, 255)"),
    ("not a frame", "not a frame: str"),
])
def test_encoding_refuses_a_field_outside_its_range_with_a_message_naming_it(frame, message):
    with pytest.raises(p.ProtocolError) as info:
        p.encode_payload(frame)
    reason = p.DropReason.UNKNOWN_TYPE if isinstance(frame, str) else p.DropReason.VALUE
    assert (info.value.reason, str(info.value)) == (reason, message)


@pytest.mark.timeout(10)          # a decoder that does not advance on a zero code would spin for ever
def test_cobs_decoding_refuses_malformed_blocks():
    assert p.cobs_decode(b"\x03\x11\x22\x02\x33") == b"\x11\x22\x00\x33"
    assert p.cobs_decode(b"\x01\x01") == b"\x00" and p.cobs_decode(b"\x01") == b""
    run = bytes(range(1, 255))
    assert p.cobs_decode(b"\xff" + run + b"\x01") == run                        # a full block adds no zero
    assert p.cobs_decode(b"\xff" + run + b"\x02\x07") == run + b"\x07"
    assert p.cobs_decode(b"") == b""
    # (a block that runs past the end first: a zero code, refused last, is where a broken check spins)
    for data, message in ((b"\x05\x11\x22", "COBS block code 5 at byte 0 of 3"),
                          (b"\x03\x11\x00", "a zero byte inside a COBS block"),
                          (b"\x02\x11\x00\x01", "COBS block code 0 at byte 2 of 4"),
                          (b"\x00", "COBS block code 0 at byte 0 of 1")):
        with pytest.raises(p.ProtocolError) as info:
            p.cobs_decode(data)
        assert (info.value.reason, str(info.value)) == (p.DropReason.COBS, message), data


def test_the_decoder_counts_frames_and_drops_by_reason_and_keeps_the_last_error():
    decoder = p.Decoder()
    assert decoder.feed(b"") == [] and decoder.feed(b"\x00\x00\x00") == []       # idle line: nothing dropped
    assert decoder.dropped_total == 0 and decoder.last_error is None and decoder.frames == 0
    crc = bytearray(p.encode(p.Vent(1)))
    crc[2] ^= 0x40
    stream = (b"\x00\x00" + p.encode(p.Vent(1)) + bytes(crc) + b"\x05\x11\x00" + p.encode(p.Heartbeat())
              + bytes(crc) + b"\x00" + p.encode(p.Vent(2)))
    assert decoder.feed(stream) == [p.Vent(1), p.Heartbeat(), p.Vent(2)]
    assert decoder.frames == 3
    assert decoder.dropped == {p.DropReason.CRC: 2, p.DropReason.COBS: 1} and decoder.dropped_total == 3
    assert decoder.last_error.reason == p.DropReason.CRC and str(decoder.last_error) == "CRC mismatch"


def test_the_decoder_drops_runs_longer_than_the_largest_frame_exactly_there():
    longest = p._MAX_ENCODED
    for n, dropped in ((longest, 0), (longest + 1, 1)):
        decoder = p.Decoder()                      # between two delimiters, in one piece: the frame after it is read
        assert decoder.feed(b"\x00" + b"\x55" * n + b"\x00" + p.encode(p.Vent(3))) == [p.Vent(3)]
        assert decoder.dropped[p.DropReason.OVERSIZE] == dropped, n
        if dropped:
            assert str(decoder.last_error) == f"{n} bytes between delimiters"
        decoder = p.Decoder()                      # without a delimiter yet
        assert decoder.feed(b"\x55" * n) == []
        assert decoder.dropped[p.DropReason.OVERSIZE] == dropped, n
    decoder = p.Decoder()                          # the rest of an oversized run is skipped up to its delimiter
    assert decoder.feed(b"\x55" * (longest + 1)) == [] and decoder.feed(b"\x55" * 10) == []
    assert decoder.feed(b"\x55\x00" + p.encode(p.Vent(4)) + p.encode(p.Vent(5))) == [p.Vent(4), p.Vent(5)]
    assert decoder.dropped_total == 1 and decoder.frames == 2
    assert str(decoder.last_error) == f"no delimiter within {longest} bytes"


# ------------------------------------------------------------------ the sizes docs/valve-board-protocol.md states
def wire(frame, version: int = p.VERSION) -> tuple[int, int]:
    """(body bytes, bytes on the wire) of a frame as the encoder gives them."""
    return len(p.encode_payload(frame, version)) - 4, len(p.encode(frame, version))


def test_every_frames_size_is_the_documented_one_and_the_omni_state_is_79_bytes_on_the_wire():
    from jam_model.scene import default_scene

    omni = default_scene()
    nf, nc = len(omni.fiber_names), len(omni.chamber_names)
    assert (nf, nc) == (8, 1)
    for n in (0, 1, 8, 25):
        assert wire(p.SetFibers(1, -1, tuple((i, True) for i in range(n)))) == (9 + 2 * n, 15 + 2 * n)
        assert wire(p.SetChambers(1, tuple((i, 1) for i in range(n)))) == (5 + 5 * n, 11 + 5 * n)
    assert wire(p.Hello(100, 500)) == (4, 10) and wire(p.Vent(3)) == (4, 10)
    assert wire(p.Heartbeat()) == (0, 6) and wire(p.Error(1, 4, 255)) == (6, 12)
    state = p.State(1, 2, 3, 1, 0, -10000, -9000, ((1, -9000),) * nf, ((1, 8000, 7990),) * nc)
    assert wire(state) == (24 + 5 * nf + 9 * nc, 24 + 5 * nf + 9 * nc + 6) == (73, 79)
    assert wire(state, 1) == (73, 79)                      # the same in version 1
    names = ("jam-virtual-board", tuple(omni.fiber_names), tuple(omni.chamber_names))
    text = sum(1 + len(n) for n in (*names[1], *names[2]))
    caps = p.Capabilities(*names, 15000, -81999, -1, 500, 10, 0, 0)
    assert wire(caps) == (23 + len(names[0]) + text, 29 + len(names[0]) + text) == (109, 115)
    assert wire(caps, 1) == (19 + len(names[0]) + text, 25 + len(names[0]) + text) == (105, 111)
    # 25 chambers: the largest STATE below 254 payload bytes, body + 6 on the wire; above, one more COBS byte per
    # run of 254 bytes without a zero, at most
    big = p.State(0, 0, 0, 0, 0, 0, 0, (), ((1, 1, 1),) * 25)
    assert wire(big) == (249, 255)
    bigger = p.State(0, 0, 0, 0, 0, 0, 0, ((1, 1),) * 1, ((1, 1, 1),) * 25)
    assert wire(bigger) == (254, 260)                      # its zeros end every COBS block before 254 bytes
    no_zero = bytes(range(1, 255)) * 4                     # the worst case: 1016 bytes without a zero
    assert len(p.cobs_encode(no_zero)) == len(no_zero) + 1 + len(no_zero) // 254
    assert 500 * 79 == 39_500                              # B/s of the omni stream at 500 Hz


def test_version_2_capabilities_carry_the_resolutions_and_version_1_decodes_without_them():
    caps = p.Capabilities("b", ("f0",), ("c0",), 15000, -80000, -1000, 500, 10, 50, 25)
    body = struct.pack("<BBiiiHHHH", 1, 1, 15000, -80000, -1000, 500, 10, 50, 25) + b"\x01b\x02f0\x02c0"
    assert p.encode_payload(caps) == payload_of(0x81, body, version=2)
    v1 = p.decode_payload(payload_of(0x81, struct.pack("<BBiiiHH", 1, 1, 15000, -80000, -1000, 500, 10)
                                     + b"\x01b\x02f0\x02c0", version=1))
    assert v1 == p.Capabilities("b", ("f0",), ("c0",), 15000, -80000, -1000, 500, 10) and v1.version == 1
    assert p.encode_payload(v1) == payload_of(0x81, struct.pack("<BBiiiHH", 1, 1, 15000, -80000, -1000, 500, 10)
                                              + b"\x01b\x02f0\x02c0", version=1)
    hello = p.decode_payload(payload_of(0x01, struct.pack("<HH", 100, 500), version=1))
    assert hello == p.Hello(100, 500, version=1) and p.encode_payload(hello)[0] == 1


def test_a_board_decoder_turns_a_hello_of_another_version_into_an_answerable_marker_not_a_drop():
    board = p.Decoder(hello_versions=True)
    assert board.feed(p.encode(p.Hello(100, 500, version=9))) == [p.ForeignHello(9)]
    assert board.dropped_total == 0
    assert board.feed(p.encode(p.Vent(1), 9)) == [] and board.dropped[p.DropReason.VERSION] == 1
    host = p.Decoder()
    assert host.feed(p.encode(p.Hello(100, 500, version=9))) == [] and host.dropped_total == 1
    # the answer, framed in the HELLO's version 9: a host reads an ERROR of any version, nothing else of it
    answer = p.encode(p.Error(0, p.ErrorCode.UNSUPPORTED_VERSION, 2), 9)
    host = p.Decoder(errors_of_any_version=True)
    assert host.feed(answer + p.encode(p.Vent(1), 9)) == [p.Error(0, p.ErrorCode.UNSUPPORTED_VERSION, 2)]
    assert host.dropped == {p.DropReason.VERSION: 1}
    assert p.Decoder().feed(answer) == []
