"""The valve board wire protocol, versions 1 and 2: frames <-> bytes, no I/O (docs/valve-board-protocol.md).

Shared by both ends: the host's serial board and the virtual board (and a firmware's tests).

- A frame on the wire is ``COBS(payload) 0x00``; ``payload = version u8 | type u8 | body | crc u16``.
- CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over version, type
  and body, appended little-endian. Check value: ``crc16(b"123456789") == 0x29B1``.
- Every integer is little-endian; pressures are int32 Pa gauge; times are uint32 microseconds.
- Version 2 differs from version 1 on the wire in one frame only: CAPABILITIES ends its fixed
  head with the setpoint and vacuum resolutions (two uint16, Pa). Every other body is the same;
  the version byte of each frame is the session's (the version of the HELLO that started it).

:class:`Decoder` turns any byte stream into valid frames and counts what it drops, by reason; it
never raises. :func:`decode_payload` raises :class:`ProtocolError` (and only that) on a bad payload.
"""

from __future__ import annotations

import binascii
import enum
import struct
from collections import Counter
from dataclasses import dataclass
from typing import Union

__all__ = [
    "VERSION", "MAX_PAYLOAD", "MAX_CHANNELS", "MAX_NAME", "MAX_STATE_RATE", "FrameType", "ErrorCode",
    "BoardFlag", "ChannelFlag", "DropReason", "HelloField", "ProtocolError", "Hello", "SetFibers", "SetChambers",
    "Vent", "Heartbeat", "Capabilities", "State", "Error", "ForeignHello", "Frame", "VERSIONS", "crc16",
    "cobs_encode", "cobs_decode", "encode", "encode_payload", "decode_payload", "Decoder",
]

VERSION = 2               # the newest version this codec speaks
VERSIONS = (1, 2)         # every version it decodes and encodes
DETAIL_NONE = 255         # ERROR.detail when no channel is concerned (the vacuum level, a v1 HELLO refusal)
MAX_PAYLOAD = 1024        # bytes of one payload before COBS (version + type + body + crc)
MAX_CHANNELS = 64         # fibers + chambers of one board
MAX_NAME = 31             # bytes of one channel or board name (ASCII, printable)
MAX_STATE_RATE = 500      # Hz
WATCHDOG_RANGE = (10, 60000)   # ms
_MAX_ENCODED = MAX_PAYLOAD + MAX_PAYLOAD // 254 + 2


class FrameType(enum.IntEnum):
    HELLO = 0x01          # host -> board: start a session (the board vents), state rate, watchdog
    SET_FIBERS = 0x02     # host -> board: fiber valves and vacuum level
    SET_CHAMBERS = 0x03   # host -> board: chamber pressure setpoints
    VENT = 0x04           # host -> board: every channel to atmosphere now
    HEARTBEAT = 0x05      # host -> board: feeds the board's watchdog, nothing else
    CAPABILITIES = 0x81   # board -> host: answer to HELLO
    STATE = 0x82          # board -> host: streamed at the session's state rate
    ERROR = 0x83          # board -> host: a frame it refused (nothing of it applied)


class ErrorCode(enum.IntEnum):
    BAD_LENGTH = 1        # v1 boards only: the body's length does not fit (v2 boards count it in rx_dropped)
    UNKNOWN_TYPE = 2      # a board-to-host type sent to the board; detail: the type byte
    BAD_CHANNEL = 3       # detail: the channel index the board does not have
    OUT_OF_RANGE = 4      # detail: the chamber index, 255: the vacuum level; refusing a HELLO: HelloField
    NOT_READY = 5         # a command or heartbeat before HELLO (after a reboot); detail: 0
    UNSUPPORTED_VERSION = 6   # a HELLO of a version the board does not speak; detail: the board's newest version


class HelloField(enum.IntEnum):
    """ERROR.detail of an OUT_OF_RANGE that refuses a HELLO (version 2; a v1 board sends 255)."""

    STATE_RATE = 0        # the board cannot stream STATE at the asked rate (above its max_state_rate)
    WATCHDOG = 1          # the board cannot keep a watchdog that short (below its min_watchdog_ms)


class BoardFlag(enum.IntFlag):
    VENTED = 0x01         # every output is at atmosphere (session start, VENT, watchdog, fault)
    WATCHDOG = 0x02       # vented because the host went silent for longer than the watchdog
    OVERPRESSURE = 0x04   # the board's own pressure limit tripped (it vented)
    SUPPLY_LOW = 0x08     # vacuum or air supply out of range
    SENSOR_FAULT = 0x10   # a sensor reads out of its range (see the channel flags)
    RX_OVERFLOW = 0x20    # the board's receive buffer overflowed (bytes lost)


class ChannelFlag(enum.IntFlag):
    OPEN = 0x01           # fiber: sleeve on the vacuum supply; chamber: regulating (not vented)
    STUCK = 0x02          # the valve or regulator does not follow its command
    LEAK = 0x04           # pressure decays faster than the channel's tightness allows
    SENSOR_FAULT = 0x08


class DropReason(enum.Enum):
    COBS = "cobs"                # not a valid COBS block structure
    SHORT = "short"              # shorter than version + type + crc
    CRC = "crc"
    VERSION = "version"          # another protocol version
    UNKNOWN_TYPE = "unknown_type"
    LENGTH = "length"            # body length does not fit the type or its counts
    VALUE = "value"              # a field out of its range (a name, a count, a rate, ...)
    OVERSIZE = "oversize"        # more than MAX_PAYLOAD bytes without a delimiter


class ProtocolError(ValueError):
    """A payload that is not a valid frame; ``reason`` says which check it failed."""

    def __init__(self, reason: DropReason, message: str, version: int | None = None, kind: int | None = None):
        super().__init__(message)
        self.reason = reason
        self.version = version    # the frame's version byte, when the CRC was good
        self.kind = kind          # the frame's type byte, when the CRC was good


# ---------------------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class Hello:
    state_rate: int               # Hz, 1..500: rate of STATE frames
    watchdog_ms: int              # ms, 10..60000: the board vents when no valid frame came for this long
    version: int = VERSION        # protocol version of this HELLO (its version byte): the session's version


@dataclass(frozen=True)
class SetFibers:
    sequence: int                 # uint32, echoed in STATE.acked_sequence once applied
    vacuum_pa: int                # Pa gauge, < 0: vacuum level for open fibers; 0: keep the level
    channels: tuple[tuple[int, bool], ...]   # (fiber index, True: to vacuum), each index once


@dataclass(frozen=True)
class SetChambers:
    sequence: int
    setpoints: tuple[tuple[int, int], ...]   # (chamber index, setpoint Pa gauge >= 0), each once


@dataclass(frozen=True)
class Vent:
    sequence: int


@dataclass(frozen=True)
class Heartbeat:
    pass


@dataclass(frozen=True)
class Capabilities:
    board: str                    # board model / firmware, free text
    fibers: tuple[str, ...]       # fiber channel names, index order
    chambers: tuple[str, ...]     # chamber channel names, index order
    pressure_max_pa: int          # Pa gauge, > 0: the board refuses chamber setpoints above this
    vacuum_min_pa: int            # Pa gauge, < 0: deepest vacuum level it accepts
    vacuum_max_pa: int            # Pa gauge, in (vacuum_min_pa, 0]: shallowest vacuum level it accepts
    max_state_rate: int           # Hz, 1..500
    min_watchdog_ms: int          # ms, 10..60000: the shortest watchdog it supports
    # Version 2 only (None: a version 1 board, which does not declare them):
    pressure_resolution_pa: int | None = None   # Pa, 0..65535: |setpoint held - setpoint asked| <= this
    vacuum_resolution_pa: int | None = None     # Pa, 0..65535: |vacuum level held - level asked| <= this

    @property
    def version(self) -> int:
        """The protocol version whose layout this frame has (1: without the resolutions)."""
        return 1 if self.pressure_resolution_pa is None and self.vacuum_resolution_pa is None else 2


@dataclass(frozen=True)
class State:
    counter: int                  # uint16, +1 per STATE frame (wraps): missing frames show as gaps
    board_time_us: int            # uint32 us, board clock when measured (wraps after 71.6 min)
    acked_sequence: int           # uint32, sequence of the last applied frame (0 after HELLO)
    flags: int                    # BoardFlag bits
    rx_dropped: int               # uint16, frames the board dropped (bad CRC, ...), saturates at 65535
    vacuum_setpoint_pa: int       # Pa gauge, vacuum level in force
    supply_vacuum_pa: int         # Pa gauge, measured vacuum reservoir pressure
    fibers: tuple[tuple[int, int], ...]           # (ChannelFlag bits, measured sleeve pressure Pa)
    chambers: tuple[tuple[int, int, int], ...]    # (ChannelFlag bits, setpoint Pa, measured Pa)


@dataclass(frozen=True)
class Error:
    sequence: int                 # uint32, of the refused frame (0 when it has none)
    code: int                     # ErrorCode
    detail: int                   # uint8, see ErrorCode


@dataclass(frozen=True)
class ForeignHello:
    """Not a frame: what a board's decoder (``Decoder(hello_versions=True)``) yields for a HELLO of a
    version it does not speak, which the board answers with ERROR UNSUPPORTED_VERSION."""

    version: int                  # the HELLO's version byte


Frame = Union[Hello, SetFibers, SetChambers, Vent, Heartbeat, Capabilities, State, Error]

_HELLO = struct.Struct("<HH")
_SET_FIBERS = struct.Struct("<IiB")
_FIBER_ITEM = struct.Struct("<BB")
_SET_CHAMBERS = struct.Struct("<IB")
_CHAMBER_ITEM = struct.Struct("<Bi")
_SEQ = struct.Struct("<I")
_CAPS = struct.Struct("<BBiiiHH")
_CAPS_RESOLUTION = struct.Struct("<HH")       # version 2: after _CAPS, before the names
_STATE = struct.Struct("<HIIHHiiBB")
_STATE_FIBER = struct.Struct("<Bi")
_STATE_CHAMBER = struct.Struct("<Bii")
_ERROR = struct.Struct("<IBB")
_U32 = (0, 0xFFFFFFFF)
_I32 = (-(2 ** 31), 2 ** 31 - 1)


# ---------------------------------------------------------------------------------------- CRC, COBS
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF); binascii.crc_hqx computes exactly this."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: no 0x00 in the output (the frame delimiter)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode` (without the delimiter); ProtocolError(COBS) if malformed."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        end = i + code
        if code == 0 or end > n:
            raise ProtocolError(DropReason.COBS, f"COBS block code {code} at byte {i} of {n}")
        block = data[i + 1:end]
        if 0 in block:
            raise ProtocolError(DropReason.COBS, "a zero byte inside a COBS block")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


# ---------------------------------------------------------------------------------------- encode
def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ProtocolError(DropReason.VALUE, message)


def _in(value: int, bounds: tuple[int, int], what: str) -> int:
    _check(isinstance(value, int) and bounds[0] <= value <= bounds[1], f"{what} = {value!r} outside {bounds}")
    return value


def _name(text: str, what: str) -> bytes:
    raw = text.encode("ascii", errors="replace")
    _check(text.isascii() and 0 < len(raw) <= MAX_NAME and all(0x20 < b < 0x7F for b in raw),   # ("é" -> "?")
           f"{what} {text!r}: 1..{MAX_NAME} printable ASCII bytes without spaces")
    return bytes([len(raw)]) + raw


def _body(frame: Frame, version: int) -> tuple[FrameType, bytes]:
    if isinstance(frame, Hello):
        _in(frame.state_rate, (1, MAX_STATE_RATE), "state_rate")
        _in(frame.watchdog_ms, WATCHDOG_RANGE, "watchdog_ms")
        return FrameType.HELLO, _HELLO.pack(frame.state_rate, frame.watchdog_ms)
    if isinstance(frame, SetFibers):
        _check(len(frame.channels) <= MAX_CHANNELS, "too many channels")
        _check(len({c for c, _ in frame.channels}) == len(frame.channels), "a fiber listed twice")
        _in(frame.vacuum_pa, (_I32[0], 0), "vacuum_pa")
        items = b"".join(_FIBER_ITEM.pack(_in(c, (0, MAX_CHANNELS - 1), "fiber"), bool(on)) for c, on in frame.channels)
        return FrameType.SET_FIBERS, _SET_FIBERS.pack(_in(frame.sequence, _U32, "sequence"), frame.vacuum_pa,
                                                      len(frame.channels)) + items
    if isinstance(frame, SetChambers):
        _check(len(frame.setpoints) <= MAX_CHANNELS, "too many channels")
        _check(len({c for c, _ in frame.setpoints}) == len(frame.setpoints), "a chamber listed twice")
        items = b"".join(_CHAMBER_ITEM.pack(_in(c, (0, MAX_CHANNELS - 1), "chamber"), _in(p, (0, _I32[1]), "setpoint"))
                         for c, p in frame.setpoints)
        return FrameType.SET_CHAMBERS, _SET_CHAMBERS.pack(_in(frame.sequence, _U32, "sequence"),
                                                          len(frame.setpoints)) + items
    if isinstance(frame, Vent):
        return FrameType.VENT, _SEQ.pack(_in(frame.sequence, _U32, "sequence"))
    if isinstance(frame, Heartbeat):
        return FrameType.HEARTBEAT, b""
    if isinstance(frame, Capabilities):
        n = len(frame.fibers) + len(frame.chambers)
        _check(n <= MAX_CHANNELS, f"{n} channels, at most {MAX_CHANNELS}")
        _check(len(set(frame.fibers) | set(frame.chambers)) == n, "channel names must be unique")
        _check(frame.pressure_max_pa > 0 and frame.vacuum_min_pa < frame.vacuum_max_pa <= 0,
               "limits: pressure_max_pa > 0, vacuum_min_pa < vacuum_max_pa <= 0")
        head = _CAPS.pack(len(frame.fibers), len(frame.chambers), _in(frame.pressure_max_pa, _I32, "pressure_max_pa"),
                          _in(frame.vacuum_min_pa, _I32, "vacuum_min_pa"), _in(frame.vacuum_max_pa, _I32, "vacuum_max_pa"),
                          _in(frame.max_state_rate, (1, MAX_STATE_RATE), "max_state_rate"),
                          _in(frame.min_watchdog_ms, WATCHDOG_RANGE, "min_watchdog_ms"))
        if version >= 2:
            head += _CAPS_RESOLUTION.pack(_in(frame.pressure_resolution_pa or 0, (0, 0xFFFF), "pressure_resolution_pa"),
                                          _in(frame.vacuum_resolution_pa or 0, (0, 0xFFFF), "vacuum_resolution_pa"))
        names = _name(frame.board, "board") + b"".join(_name(x, "channel") for x in (*frame.fibers, *frame.chambers))
        return FrameType.CAPABILITIES, head + names
    if isinstance(frame, State):
        _check(len(frame.fibers) + len(frame.chambers) <= MAX_CHANNELS, "too many channels")
        head = _STATE.pack(_in(frame.counter, (0, 0xFFFF), "counter"), _in(frame.board_time_us, _U32, "board_time_us"),
                           _in(frame.acked_sequence, _U32, "acked_sequence"), _in(frame.flags, (0, 0xFFFF), "flags"),
                           _in(frame.rx_dropped, (0, 0xFFFF), "rx_dropped"),
                           _in(frame.vacuum_setpoint_pa, _I32, "vacuum_setpoint_pa"),
                           _in(frame.supply_vacuum_pa, _I32, "supply_vacuum_pa"), len(frame.fibers), len(frame.chambers))
        fibers = b"".join(_STATE_FIBER.pack(_in(f, (0, 255), "flags"), _in(p, _I32, "pressure")) for f, p in frame.fibers)
        chambers = b"".join(_STATE_CHAMBER.pack(_in(f, (0, 255), "flags"), _in(s, _I32, "setpoint"), _in(p, _I32, "pressure"))
                            for f, s, p in frame.chambers)
        return FrameType.STATE, head + fibers + chambers
    if isinstance(frame, Error):
        return FrameType.ERROR, _ERROR.pack(_in(frame.sequence, _U32, "sequence"), _in(frame.code, (0, 255), "code"),
                                            _in(frame.detail, (0, 255), "detail"))
    raise ProtocolError(DropReason.UNKNOWN_TYPE, f"not a frame: {type(frame).__name__}")


def encode_payload(frame: Frame, version: int | None = None) -> bytes:
    """version | type | body | crc16 (before COBS). ``version``: the session's; None: a HELLO's own,
    a CAPABILITIES' layout (1 without resolutions), else the newest. Any byte value is written (tests
    of other versions); the body's layout is version 2's from 2 on."""
    if version is None:
        version = frame.version if isinstance(frame, (Hello, Capabilities)) else VERSION
    if isinstance(frame, Hello):
        _in(frame.version, (0, 255), "version")
    kind, body = _body(frame, version)
    data = bytes([version & 0xFF, kind]) + body
    return data + struct.pack("<H", crc16(data))


def encode(frame: Frame, version: int | None = None) -> bytes:
    """The bytes to write: COBS(payload) followed by the 0x00 delimiter (``version`` as for encode_payload)."""
    return cobs_encode(encode_payload(frame, version)) + b"\x00"


# ---------------------------------------------------------------------------------------- decode
def _length(body: bytes, expected: int, what: str) -> None:
    if len(body) != expected:
        raise ProtocolError(DropReason.LENGTH, f"{what}: {len(body)} body bytes, expected {expected}")


def _decode_names(body: bytes, offset: int, count: int) -> tuple[list[str], int]:
    names = []
    for _ in range(count):
        if offset >= len(body):
            raise ProtocolError(DropReason.LENGTH, "CAPABILITIES: names run past the frame end")
        size = body[offset]
        raw = body[offset + 1:offset + 1 + size]
        if not 0 < size <= MAX_NAME or len(raw) != size:
            raise ProtocolError(DropReason.LENGTH if len(raw) != size else DropReason.VALUE,
                                f"CAPABILITIES: a name of {size} bytes")
        if not all(0x20 < b < 0x7F for b in raw):
            raise ProtocolError(DropReason.VALUE, "CAPABILITIES: a name that is not printable ASCII")
        names.append(raw.decode("ascii"))
        offset += 1 + size
    return names, offset


def _decode_body(kind: int, body: bytes, version: int = VERSION) -> Frame:
    if kind == FrameType.HELLO:
        _length(body, _HELLO.size, "HELLO")
        rate, watchdog = _HELLO.unpack(body)
        return Hello(_in(rate, (1, MAX_STATE_RATE), "HELLO: state_rate"),
                     _in(watchdog, WATCHDOG_RANGE, "HELLO: watchdog_ms"), version)
    if kind == FrameType.SET_FIBERS:
        if len(body) < _SET_FIBERS.size:
            raise ProtocolError(DropReason.LENGTH, "SET_FIBERS: short body")
        sequence, vacuum, n = _SET_FIBERS.unpack_from(body)
        _length(body, _SET_FIBERS.size + n * _FIBER_ITEM.size, "SET_FIBERS")
        items = tuple(_FIBER_ITEM.iter_unpack(body[_SET_FIBERS.size:]))
        _in(vacuum, (_I32[0], 0), "SET_FIBERS: vacuum_pa")
        _check(n <= MAX_CHANNELS, f"SET_FIBERS: {n} channels, at most {MAX_CHANNELS}")
        for c, on in items:
            _in(on, (0, 1), f"SET_FIBERS: fiber {c} valve state")
        _check(len({c for c, _ in items}) == n, "SET_FIBERS: a fiber listed twice")
        return SetFibers(sequence, vacuum, tuple((c, bool(on)) for c, on in items))
    if kind == FrameType.SET_CHAMBERS:
        if len(body) < _SET_CHAMBERS.size:
            raise ProtocolError(DropReason.LENGTH, "SET_CHAMBERS: short body")
        sequence, n = _SET_CHAMBERS.unpack_from(body)
        _length(body, _SET_CHAMBERS.size + n * _CHAMBER_ITEM.size, "SET_CHAMBERS")
        items = tuple(_CHAMBER_ITEM.iter_unpack(body[_SET_CHAMBERS.size:]))
        _check(n <= MAX_CHANNELS, f"SET_CHAMBERS: {n} channels, at most {MAX_CHANNELS}")
        for c, setpoint in items:
            _in(setpoint, (0, _I32[1]), f"SET_CHAMBERS: chamber {c} setpoint")
        _check(len({c for c, _ in items}) == n, "SET_CHAMBERS: a chamber listed twice")
        return SetChambers(sequence, items)
    if kind == FrameType.VENT:
        _length(body, _SEQ.size, "VENT")
        return Vent(_SEQ.unpack(body)[0])
    if kind == FrameType.HEARTBEAT:
        _length(body, 0, "HEARTBEAT")
        return Heartbeat()
    if kind == FrameType.CAPABILITIES:
        if len(body) < _CAPS.size:
            raise ProtocolError(DropReason.LENGTH, "CAPABILITIES: short body")
        nf, nc, pmax, vmin, vmax, rate, watchdog = _CAPS.unpack_from(body)
        if nf + nc > MAX_CHANNELS:
            raise ProtocolError(DropReason.VALUE, f"CAPABILITIES: {nf + nc} channels")
        names_at, resolution = _CAPS.size, (None, None)
        if version >= 2:
            if len(body) < _CAPS.size + _CAPS_RESOLUTION.size:
                raise ProtocolError(DropReason.LENGTH, "CAPABILITIES: short body")
            resolution = _CAPS_RESOLUTION.unpack_from(body, _CAPS.size)
            names_at += _CAPS_RESOLUTION.size
        names, end = _decode_names(body, names_at, 1 + nf + nc)
        if end != len(body):
            raise ProtocolError(DropReason.LENGTH, "CAPABILITIES: bytes after the last name")
        _check(pmax > 0 and vmin < vmax <= 0,
               f"CAPABILITIES: pressure_max_pa = {pmax}, vacuum_min_pa = {vmin}, vacuum_max_pa = {vmax}; "
               "limits: pressure_max_pa > 0, vacuum_min_pa < vacuum_max_pa <= 0")
        _in(rate, (1, MAX_STATE_RATE), "CAPABILITIES: max_state_rate")
        _in(watchdog, WATCHDOG_RANGE, "CAPABILITIES: min_watchdog_ms")
        _check(len(set(names[1:])) == nf + nc, "CAPABILITIES: channel names must be unique")
        return Capabilities(names[0], tuple(names[1:1 + nf]), tuple(names[1 + nf:]), pmax, vmin, vmax, rate, watchdog,
                            *resolution)
    if kind == FrameType.STATE:
        if len(body) < _STATE.size:
            raise ProtocolError(DropReason.LENGTH, "STATE: short body")
        *head, nf, nc = _STATE.unpack_from(body)
        _length(body, _STATE.size + nf * _STATE_FIBER.size + nc * _STATE_CHAMBER.size, "STATE")
        if nf + nc > MAX_CHANNELS:
            raise ProtocolError(DropReason.VALUE, f"STATE: {nf + nc} channels")
        split = _STATE.size + nf * _STATE_FIBER.size
        fibers = tuple(_STATE_FIBER.iter_unpack(body[_STATE.size:split]))
        chambers = tuple(_STATE_CHAMBER.iter_unpack(body[split:]))
        return State(*head, fibers=fibers, chambers=chambers)
    if kind == FrameType.ERROR:
        _length(body, _ERROR.size, "ERROR")
        return Error(*_ERROR.unpack(body))
    raise ProtocolError(DropReason.UNKNOWN_TYPE, f"unknown frame type 0x{kind:02x}")


def decode_payload(payload: bytes, versions: tuple[int, ...] = VERSIONS, errors_of_any_version: bool = False) -> Frame:
    """One payload (after COBS decoding) -> a frame; ProtocolError for anything else. A frame whose
    CRC is good carries its version and type byte in the error (``version``, ``kind``).
    ``errors_of_any_version``: an ERROR frame of a version not in ``versions`` is decoded too (its
    layout is the same in every version: a board answers a HELLO of a version it does not speak with
    UNSUPPORTED_VERSION framed in that version)."""
    if len(payload) < 4:
        raise ProtocolError(DropReason.SHORT, f"{len(payload)} bytes, a frame has at least 4")
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(DropReason.OVERSIZE, f"{len(payload)} bytes, at most {MAX_PAYLOAD}")
    data, crc = payload[:-2], payload[-2] | (payload[-1] << 8)
    if crc16(data) != crc:
        raise ProtocolError(DropReason.CRC, "CRC mismatch")
    if data[0] not in versions and not (errors_of_any_version and data[1] == FrameType.ERROR):
        raise ProtocolError(DropReason.VERSION, f"protocol version {data[0]}, this end speaks "
                                                f"{', '.join(map(str, versions))}", data[0], data[1])
    try:
        return _decode_body(data[1], bytes(data[2:]), data[0])
    except ProtocolError as exc:
        exc.version, exc.kind = data[0], data[1]
        raise


class Decoder:
    """A byte stream in, valid frames out. Never raises; every dropped frame is counted by reason.

    Bytes before the first delimiter of a stream (joined mid-frame) count as one dropped frame
    like any other corrupt one. A run longer than the largest possible frame is discarded up to
    the next delimiter (OVERSIZE), so the buffer stays bounded.
    """

    def __init__(self, versions: tuple[int, ...] = VERSIONS, hello_versions: bool = False,
                 errors_of_any_version: bool = False):
        self.versions = tuple(versions)
        self.hello_versions = hello_versions   # True (a board): a HELLO of another version -> ForeignHello
        self.errors_of_any_version = errors_of_any_version   # True (a host): ERROR frames of any version
        self._buffer = bytearray()
        self._skipping = False
        self.dropped: Counter[DropReason] = Counter()
        self.frames = 0
        self.last_error: ProtocolError | None = None

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def feed(self, data: bytes) -> list[Frame]:
        out: list[Frame] = []
        if not data:
            return out
        parts = bytes(data).split(b"\x00")
        for index, part in enumerate(parts):
            last = index == len(parts) - 1
            if self._skipping:
                if last:
                    break               # still inside the oversized run
                self._skipping = False
                continue
            if last:                    # no delimiter yet: keep it for the next feed
                self._buffer += part
                if len(self._buffer) > _MAX_ENCODED:
                    self._drop(ProtocolError(DropReason.OVERSIZE, f"no delimiter within {_MAX_ENCODED} bytes"))
                    self._buffer.clear()
                    self._skipping = True
                break
            encoded = bytes(self._buffer) + part
            self._buffer.clear()
            if not encoded:
                continue                # back-to-back delimiters: idle line, nothing dropped
            if len(encoded) > _MAX_ENCODED:
                self._drop(ProtocolError(DropReason.OVERSIZE, f"{len(encoded)} bytes between delimiters"))
                continue
            try:
                out.append(decode_payload(cobs_decode(encoded), self.versions, self.errors_of_any_version))
                self.frames += 1
            except ProtocolError as exc:
                if self.hello_versions and exc.reason == DropReason.VERSION and exc.kind == FrameType.HELLO:
                    out.append(ForeignHello(exc.version))      # answered (UNSUPPORTED_VERSION), not dropped
                else:
                    self._drop(exc)
        return out

    def _drop(self, exc: ProtocolError) -> None:
        self.dropped[exc.reason] += 1
        self.last_error = exc
