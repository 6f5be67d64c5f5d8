"""The wire protocol between the table's computer and its microcontroller (docs/protocol.md).

Binary frames, little-endian throughout:

    0xA5 | length | type | seq | payload (length bytes) | crc16 (2 bytes, little-endian)

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no final
XOR) over length, type, seq and payload; crc16(b'123456789') == 0x29B1. Every host frame is
answered by exactly one reply carrying the same sequence number.

Plain Python (no rclpy, no numpy): the firmware's reference, shared by bridge_node, the link
and the emulator.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from typing import ClassVar

PROTOCOL_VERSION = 1
MIN_PROTOCOL_VERSION = 1  # the oldest firmware protocol the host accepts

START = 0xA5
HEADER_SIZE = 4  # start, length, type, seq
CRC_SIZE = 2
MAX_PAYLOAD = 255
MAX_FRAME = HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE
CHANNELS = 8  # motor channels (rods) the microcontroller drives
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


# --- CRC-16/CCITT-FALSE ---------------------------------------------------------------------


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of data (crc16(b'123456789') == 0x29B1).

    binascii.crc_hqx is the same CRC (polynomial 0x1021, MSB first, no final XOR) with the
    initial value as its argument.
    """
    return binascii.crc_hqx(data, crc)


# --- types and codes ------------------------------------------------------------------------


class MsgType(IntEnum):
    """Message types: host to microcontroller 0x01-0x7F, replies 0x80-0xBF; 0xC0-0xFF are
    reserved for unsolicited microcontroller messages of later protocol versions."""

    HELLO = 0x01
    SET_TARGETS = 0x02
    HOME = 0x03
    ENABLE = 0x04
    ESTOP = 0x05
    HEARTBEAT = 0x06
    CONFIGURE = 0x07
    ACK = 0x80
    NACK = 0x81
    STATUS = 0x82


class ErrorCode(IntEnum):
    """The error code of a NACK."""

    UNKNOWN_TYPE = 0x01
    BAD_LENGTH = 0x02
    BAD_CHANNEL = 0x03
    OUT_OF_RANGE = 0x04
    NOT_HOMED = 0x05
    DISABLED = 0x06
    ESTOPPED = 0x07
    BUSY = 0x08
    UNSUPPORTED_VERSION = 0x09


class StatusFlags(IntFlag):
    """Bits of STATUS.flags."""

    NONE = 0
    ESTOP = 0x01  # emergency stop latched (cleared by ENABLE with a non-zero mask)
    WATCHDOG = 0x02  # the host watchdog expired since the last ENABLE; motors were disabled
    POSITIONS = 0x04  # the payload ends with measured positions of all channels


class ProtocolError(ValueError):
    """A frame whose payload cannot be understood; `code` is the NACK error code."""

    def __init__(self, code: ErrorCode, text: str) -> None:
        super().__init__(text)
        self.code = code


# --- frames ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded frame: its type, sequence number and raw payload."""

    type: int
    seq: int
    payload: bytes = b''


def encode_frame(msg_type: int, seq: int, payload: bytes = b'') -> bytes:
    """The bytes on the wire of one frame."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f'payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}')
    if not (0 <= msg_type <= 0xFF and 0 <= seq <= 0xFF):
        raise ValueError(f'type {msg_type} and seq {seq} must be bytes')
    body = bytes((len(payload), msg_type, seq)) + bytes(payload)
    return bytes((START,)) + body + struct.pack('<H', crc16(body))


@dataclass
class DecoderStats:
    frames: int = 0  # valid frames returned
    crc_errors: int = 0  # candidate frames whose CRC did not match
    dropped_bytes: int = 0  # bytes skipped while searching for a start byte
    false_starts: int = 0  # incomplete candidates given up for a valid frame after them


class FrameDecoder:
    """Stream decoder: feed it bytes as they arrive, get whole valid frames back.

    Resynchronises after garbage or corruption: bytes before a start byte are skipped; a
    candidate frame whose CRC fails costs only its start byte, so a real frame that began inside
    the bad one is still found; and a candidate still waiting for its bytes (a garbage start byte
    followed by a large length) is given up as soon as a complete valid frame starts after it,
    so a false start never delays the frames behind it.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.stats = DecoderStats()

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect)."""
        self._buffer.clear()

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for the rest of a frame."""
        return len(self._buffer)

    @staticmethod
    def _frame_at(buffer: bytearray, start: int) -> int:
        """Size of a complete frame with a valid CRC at start; 0 if incomplete, -1 if bad."""
        if len(buffer) < start + 2:
            return 0
        total = HEADER_SIZE + buffer[start + 1] + CRC_SIZE
        if len(buffer) < start + total:
            return 0
        end = start + total
        expected = buffer[end - 2] | (buffer[end - 1] << 8)
        with memoryview(buffer) as view:
            valid = crc16(view[start + 1:end - CRC_SIZE]) == expected
        return total if valid else -1

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        buffer = self._buffer
        buffer += data
        frames = []
        stats = self.stats
        while buffer:
            start = buffer.find(START)
            if start < 0:
                stats.dropped_bytes += len(buffer)
                buffer.clear()
                break
            if start:
                stats.dropped_bytes += start
                del buffer[:start]
            size = self._frame_at(buffer, 0)
            if size < 0:
                stats.crc_errors += 1
                stats.dropped_bytes += 1
                del buffer[:1]
                continue
            if size == 0:
                later = self._valid_frame_after_start(buffer)
                if later is None:
                    break  # wait for more bytes
                stats.false_starts += 1
                stats.dropped_bytes += later
                del buffer[:later]
                continue
            frames.append(Frame(buffer[2], buffer[3], bytes(buffer[HEADER_SIZE:size - 2])))
            stats.frames += 1
            del buffer[:size]
        return frames

    def _valid_frame_after_start(self, buffer: bytearray) -> int | None:
        """Offset of the first complete valid frame after the incomplete one at 0."""
        index = buffer.find(START, 1)
        while index >= 0:
            if self._frame_at(buffer, index) > 0:
                return index
            index = buffer.find(START, index + 1)
        return None


# --- channel masks --------------------------------------------------------------------------


def mask_of(channels) -> int:
    """Bit mask of channel numbers (bit i = channel i)."""
    mask = 0
    for channel in channels:
        if not 0 <= channel < CHANNELS:
            raise ValueError(f'channel {channel} outside 0..{CHANNELS - 1}')
        mask |= 1 << channel
    return mask


def channels_of(mask: int) -> list[int]:
    """Channel numbers of a bit mask, ascending."""
    return [channel for channel in range(CHANNELS) if mask >> channel & 1]


def _check_length(name: str, payload: bytes, size: int, at_least: bool = False) -> None:
    if len(payload) < size or (not at_least and len(payload) != size):
        raise ProtocolError(ErrorCode.BAD_LENGTH,
                            f'{name}: payload of {len(payload)} bytes, expected '
                            f'{"at least " if at_least else ""}{size}')


# --- messages -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hello:
    """Host hello: its protocol version and the watchdog the firmware should apply (ms without
    a valid frame before it disables the motors; 0 = off). Answered by STATUS."""

    TYPE: ClassVar[MsgType] = MsgType.HELLO
    FORMAT: ClassVar[str] = '<BH'
    version: int = PROTOCOL_VERSION
    watchdog_ms: int = 500

    def encode(self) -> bytes:
        return struct.pack(self.FORMAT, self.version, self.watchdog_ms)

    @classmethod
    def decode(cls, payload: bytes) -> Hello:
        # Newer hosts may append fields: only the first three bytes are read.
        _check_length('HELLO', payload, struct.calcsize(cls.FORMAT), at_least=True)
        return cls(*struct.unpack_from(cls.FORMAT, payload))


@dataclass(frozen=True)
class SetTargets:
    """Targets of one or many channels: {channel: (slide_steps, spin_steps)}. Answered by ACK,
    or NACK without applying any of them."""

    TYPE: ClassVar[MsgType] = MsgType.SET_TARGETS
    targets: dict[int, tuple[int, int]] = field(default_factory=dict)

    def encode(self) -> bytes:
        channels = sorted(self.targets)
        payload = bytearray((mask_of(channels),))
        for channel in channels:
            slide, spin = self.targets[channel]
            payload += struct.pack('<ii', slide, spin)
        return bytes(payload)

    @classmethod
    def decode(cls, payload: bytes) -> SetTargets:
        _check_length('SET_TARGETS', payload, 1, at_least=True)
        channels = channels_of(payload[0])
        _check_length('SET_TARGETS', payload, 1 + 8 * len(channels))
        return cls({channel: struct.unpack_from('<ii', payload, 1 + 8 * i)
                    for i, channel in enumerate(channels)})


@dataclass(frozen=True)
class Home:
    """Home the channels of the mask (drive to the home switch, set the step count to 0).
    Answered by ACK when homing starts; STATUS.homing/homed show its progress."""

    TYPE: ClassVar[MsgType] = MsgType.HOME
    mask: int = 0

    def encode(self) -> bytes:
        return bytes((self.mask,))

    @classmethod
    def decode(cls, payload: bytes) -> Home:
        _check_length('HOME', payload, 1)
        return cls(payload[0])


@dataclass(frozen=True)
class Enable:
    """Enable the motors of the mask's channels and disable all others. A non-zero mask also
    clears a latched emergency stop. Answered by ACK."""

    TYPE: ClassVar[MsgType] = MsgType.ENABLE
    mask: int = 0

    def encode(self) -> bytes:
        return bytes((self.mask,))

    @classmethod
    def decode(cls, payload: bytes) -> Enable:
        _check_length('ENABLE', payload, 1)
        return cls(payload[0])


class _NoPayload:
    """A request that carries nothing but its type."""

    TYPE: ClassVar[MsgType]

    def encode(self) -> bytes:
        return b''

    @classmethod
    def decode(cls, payload: bytes):
        _check_length(cls.TYPE.name, payload, 0)
        return cls()


@dataclass(frozen=True)
class EStop(_NoPayload):
    """Emergency stop: every motor stops at once and is disabled; latched. Answered by ACK."""

    TYPE: ClassVar[MsgType] = MsgType.ESTOP


@dataclass(frozen=True)
class Heartbeat(_NoPayload):
    """Keep-alive and status request. Answered by STATUS."""

    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one axis in steps: position range, speed (steps/s), acceleration (steps/s^2)."""

    minimum: int
    maximum: int
    max_speed: int
    max_acceleration: int


@dataclass(frozen=True)
class Configure:
    """Limits of one channel's slide and spin axes, enforced by the firmware's motion profile.
    Answered by ACK."""

    TYPE: ClassVar[MsgType] = MsgType.CONFIGURE
    FORMAT: ClassVar[str] = '<BiiIIiiII'
    channel: int
    slide: AxisLimits
    spin: AxisLimits

    def encode(self) -> bytes:
        return struct.pack(self.FORMAT, self.channel,
                           self.slide.minimum, self.slide.maximum, self.slide.max_speed,
                           self.slide.max_acceleration, self.spin.minimum, self.spin.maximum,
                           self.spin.max_speed, self.spin.max_acceleration)

    @classmethod
    def decode(cls, payload: bytes) -> Configure:
        _check_length('CONFIGURE', payload, struct.calcsize(cls.FORMAT))
        channel, *values = struct.unpack(cls.FORMAT, payload)
        if channel >= CHANNELS:
            raise ProtocolError(ErrorCode.BAD_CHANNEL, f'CONFIGURE: channel {channel}')
        return cls(channel, AxisLimits(*values[:4]), AxisLimits(*values[4:]))


@dataclass(frozen=True)
class Ack:
    """The request (echoed sequence number) of type `request` was applied."""

    TYPE: ClassVar[MsgType] = MsgType.ACK
    request: int

    def encode(self) -> bytes:
        return bytes((self.request,))

    @classmethod
    def decode(cls, payload: bytes) -> Ack:
        _check_length('ACK', payload, 1, at_least=True)
        return cls(payload[0])


@dataclass(frozen=True)
class Nack:
    """The request of type `request` was refused, for `error` (an ErrorCode value; later
    firmware may send codes this host does not know)."""

    TYPE: ClassVar[MsgType] = MsgType.NACK
    request: int
    error: int

    def encode(self) -> bytes:
        return bytes((self.request, self.error))

    @classmethod
    def decode(cls, payload: bytes) -> Nack:
        _check_length('NACK', payload, 2, at_least=True)
        return cls(payload[0], payload[1])

    @property
    def error_name(self) -> str:
        try:
            return ErrorCode(self.error).name
        except ValueError:
            return f'error 0x{self.error:02x}'


@dataclass(frozen=True)
class Status:
    """Firmware state: versions, flags, channel masks, counters and, with the POSITIONS flag,
    the measured (slide, spin) steps of all eight channels. Hosts ignore bytes beyond what
    they know, so later protocol versions can append fields."""

    TYPE: ClassVar[MsgType] = MsgType.STATUS
    FORMAT: ClassVar[str] = '<BBBBBBBBIHH'
    version: int = PROTOCOL_VERSION
    firmware: tuple[int, int, int] = (0, 0, 0)
    flags: StatusFlags = StatusFlags.NONE
    enabled: int = 0
    homed: int = 0
    homing: int = 0
    uptime_ms: int = 0
    rx_crc_errors: int = 0
    rx_bad_frames: int = 0
    positions: tuple[tuple[int, int], ...] | None = None  # per channel, with POSITIONS

    def encode(self) -> bytes:
        flags = self.flags & ~StatusFlags.POSITIONS
        if self.positions is not None:
            flags |= StatusFlags.POSITIONS
        payload = struct.pack(self.FORMAT, self.version, *self.firmware, int(flags),
                              self.enabled, self.homed, self.homing, self.uptime_ms & 0xFFFFFFFF,
                              min(self.rx_crc_errors, 0xFFFF), min(self.rx_bad_frames, 0xFFFF))
        if self.positions is not None:
            if len(self.positions) != CHANNELS:
                raise ValueError(f'positions of {CHANNELS} channels expected')
            payload += b''.join(struct.pack('<ii', *pair) for pair in self.positions)
        return payload

    @classmethod
    def decode(cls, payload: bytes) -> Status:
        size = struct.calcsize(cls.FORMAT)
        _check_length('STATUS', payload, size, at_least=True)
        (version, major, minor, patch, flags, enabled, homed, homing, uptime, crc_errors,
         bad_frames) = struct.unpack_from(cls.FORMAT, payload)
        flags = StatusFlags(flags & 0xFF)
        positions = None
        if flags & StatusFlags.POSITIONS:
            _check_length('STATUS', payload, size + 8 * CHANNELS, at_least=True)
            positions = tuple(struct.unpack_from('<ii', payload, size + 8 * channel)
                              for channel in range(CHANNELS))
        return cls(version, (major, minor, patch), flags, enabled, homed, homing, uptime,
                   crc_errors, bad_frames, positions)

    @property
    def firmware_text(self) -> str:
        return '.'.join(str(part) for part in self.firmware)


Message = Hello | SetTargets | Home | Enable | EStop | Heartbeat | Configure | Ack | Nack | Status
MESSAGES: dict[int, type] = {cls.TYPE: cls for cls in (
    Hello, SetTargets, Home, Enable, EStop, Heartbeat, Configure, Ack, Nack, Status)}
# What each host request is answered with (besides a NACK).
REPLY_TO: dict[int, MsgType] = {
    MsgType.HELLO: MsgType.STATUS, MsgType.HEARTBEAT: MsgType.STATUS,
    MsgType.SET_TARGETS: MsgType.ACK, MsgType.HOME: MsgType.ACK, MsgType.ENABLE: MsgType.ACK,
    MsgType.ESTOP: MsgType.ACK, MsgType.CONFIGURE: MsgType.ACK,
}


def encode_message(message: Message, seq: int) -> bytes:
    """A message as one frame on the wire."""
    return encode_frame(message.TYPE, seq, message.encode())


def decode_message(frame: Frame) -> Message:
    """The message of a frame, or ProtocolError (UNKNOWN_TYPE, BAD_LENGTH, ...)."""
    cls = MESSAGES.get(frame.type)
    if cls is None:
        raise ProtocolError(ErrorCode.UNKNOWN_TYPE, f'unknown message type 0x{frame.type:02x}')
    try:
        return cls.decode(frame.payload)
    except struct.error as error:
        raise ProtocolError(ErrorCode.BAD_LENGTH, f'{cls.__name__}: {error}') from error


def is_request(msg_type: int) -> bool:
    """Host-to-microcontroller types (0x01-0x7F)."""
    return 0x01 <= msg_type <= 0x7F
