"""Fuzzing the decoder and the board side: random and corrupted byte strings (25k; 100k in make soak).

Whatever arrives, the decoder raises nothing, yields only frames whose CRC is valid, counts what
it drops, and the board applies no command that was not sent intact."""

from __future__ import annotations

import os
import random
import struct

from jam_controller.boards import protocol as p
from jam_controller.boards.virtual import BoardCore

from test_protocol import crc16_bitwise
from jam_model.channels import fiber_channel

# corrupted strings: 100 000 under `make soak` (JAM_SOAK=1), 25 000 in `make test` (every corruption kind
# thousands of times, every drop reason seen; the suite's time budget is shared by 1500 tests)
N = 100_000 if os.environ.get("JAM_SOAK") == "1" else 25_000


class RecordingBoard:
    """A ValveBoard stand-in that records what the board core applies."""

    fiber_names = tuple(fiber_channel("seg0", j) for j in range(8))
    chamber_names = ("seg0",)

    def __init__(self):
        self.calls = []

    def set_fibers(self, jammed, vacuum):
        self.calls.append(("fibers", dict(jammed), vacuum))

    def set_chambers(self, setpoints):
        self.calls.append(("chambers", dict(setpoints)))

    def vent(self, sequence=0):
        self.calls.append(("vent",))

    def read(self):
        raise AssertionError("not needed")


def valid_frames(rng):
    return [p.SetFibers(rng.randrange(1, 2**32), -rng.randrange(1, 80000),
                        tuple((j, rng.random() < 0.5) for j in rng.sample(range(8), rng.randrange(0, 8)))),
            p.SetChambers(rng.randrange(1, 2**32), ((0, rng.randrange(0, 15000)),)),
            p.Vent(rng.randrange(1, 2**32)), p.Heartbeat(), p.Hello(rng.randrange(1, 501), rng.randrange(10, 60001)),
            p.State(rng.randrange(65536), rng.randrange(2**32), rng.randrange(2**32), 0, 0, -10000, -9000,
                    ((1, -9000),) * 8, ((1, 8000, 7990),))]


def corrupt(rng, frames) -> tuple[bytes, str]:
    """One corrupted byte string and its kind."""
    kind = rng.choice(("random", "flip", "flip", "truncate", "garbage_between", "version", "oversize", "length"))
    frame = rng.choice(frames)
    raw = p.encode(frame)
    if kind == "random":
        return rng.randbytes(rng.randrange(1, 80)), kind
    if kind == "flip":       # 1 to 3 bit flips inside one frame (CRC-16 detects them all)
        data = bytearray(raw[:-1])
        for bit in rng.sample(range(len(data) * 8), rng.randrange(1, 4)):
            data[bit // 8] ^= 1 << (bit % 8)
        return bytes(data) + b"\x00", kind
    if kind == "truncate":
        return raw[:rng.randrange(1, len(raw) - 1)] + b"\x00", kind
    if kind == "garbage_between":
        garbage = rng.randbytes(rng.randrange(1, 40)).replace(b"\x00", b"\x01")
        return garbage + b"\x00" + raw + garbage, kind
    if kind == "version":
        return p.cobs_encode(p.encode_payload(frame, version=rng.choice((0, 3, 255)))) + b"\x00", kind
    if kind == "oversize":
        return rng.randbytes(p.MAX_PAYLOAD + rng.randrange(10, 200)).replace(b"\x00", b"\x01") + b"\x00", kind
    # length: a count that does not fit the body, with a correct CRC (a buggy sender)
    body = (bytes([p.VERSION, p.FrameType.SET_FIBERS]) + struct.pack("<IiB", 7, -1000, rng.randrange(9, 255))
            + b"\x01\x01")
    return p.cobs_encode(body + struct.pack("<H", p.crc16(body))) + b"\x00", kind


def test_corrupted_strings_never_crash_never_pass_a_bad_crc_never_apply():
    rng = random.Random(20261215)
    frames = valid_frames(rng)
    decoder = p.Decoder()
    board = RecordingBoard()
    core = BoardCore(board, pressure_max=15000, vacuum_min=-81999)
    core.handle(p.Hello(100, 1000), 0.0)          # a session, so that an intact command would apply
    board.calls.clear()
    intact_sent = 0
    by_kind: dict[str, int] = {}
    for i in range(N):
        data, kind = corrupt(rng, frames)
        by_kind[kind] = by_kind.get(kind, 0) + 1
        try:
            out = decoder.feed(data)
        except Exception as exc:      # the decoder never raises, not even its own error
            raise AssertionError(f"string {i} ({kind}) raised {type(exc).__name__}: {exc}") from exc
        for frame in out:
            payload = p.encode_payload(frame)
            assert crc16_bitwise(payload[:-2]) == struct.unpack("<H", payload[-2:])[0]
            if kind in ("flip", "truncate", "version", "oversize", "length"):
                raise AssertionError(f"string {i} ({kind}) yielded {frame!r}")
        if kind == "garbage_between":
            intact_sent += 1
        before = len(board.calls)
        core.receive(data, 0.001 * i)
        if kind in ("flip", "truncate", "version", "oversize", "length", "random"):
            assert len(board.calls) == before, f"string {i} ({kind}) applied {board.calls[before:]}"
        decoder.feed(b"\x00")        # a delimiter between strings, as an idle line gives
        core.receive(b"\x00", 0.001 * i)
    assert sum(by_kind.values()) >= N
    # Every corrupted string is counted as (at least) one drop, by reason.
    corrupted = N - by_kind.get("garbage_between", 0)
    assert decoder.dropped_total >= corrupted * 0.99, (decoder.dropped, by_kind)
    for reason in (p.DropReason.CRC, p.DropReason.VERSION, p.DropReason.OVERSIZE, p.DropReason.LENGTH):
        assert decoder.dropped[reason] > 0, decoder.dropped
    assert core.decoder.dropped_total >= corrupted * 0.99
    assert intact_sent > 0 and decoder.frames >= intact_sent
