"""The valve board wire protocol's codec (jam_controller.boards.protocol), without I/O."""

from __future__ import annotations

import random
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
    assert payload[:2] == bytes([1, 0x82])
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
        p.DropReason.VERSION: p.encode_payload(p.Vent(5), version=2),
    }
    body = bytes([1, 0x04]) + b"\x01\x02"          # VENT with 2 body bytes instead of 4
    cases[p.DropReason.LENGTH] = body + struct.pack("<H", p.crc16(body))
    body = bytes([1, 0x7F])
    cases[p.DropReason.UNKNOWN_TYPE] = body + struct.pack("<H", p.crc16(body))
    body = bytes([1, 0x01]) + struct.pack("<HH", 501, 100)   # HELLO at 501 Hz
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
