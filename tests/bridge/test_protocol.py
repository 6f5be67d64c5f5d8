"""The wire protocol (docs/protocol.md): CRC, frames, messages and the stream decoder."""

from __future__ import annotations

import re
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foosball_bridge.protocol import (
    CHANNELS,
    INT32_MAX,
    INT32_MIN,
    MAX_PAYLOAD,
    PROTOCOL_VERSION,
    START,
    Ack,
    AxisLimits,
    Configure,
    Enable,
    ErrorCode,
    EStop,
    Frame,
    FrameDecoder,
    Heartbeat,
    Hello,
    Home,
    MsgType,
    Nack,
    ProtocolError,
    SetTargets,
    Status,
    StatusFlags,
    channels_of,
    crc16,
    decode_message,
    encode_frame,
    encode_message,
    mask_of,
)

# Deterministic examples: a corrupted frame passes a CRC-16 with probability 2^-16, and a run
# must not fail on such a (correctly handled) coincidence.
DETERMINISTIC = settings(derandomize=True, database=None, max_examples=200,
                         suppress_health_check=[HealthCheck.too_slow])

frames = st.builds(Frame, st.integers(0, 255), st.integers(0, 255),
                   st.binary(max_size=MAX_PAYLOAD))
int32 = st.integers(INT32_MIN, INT32_MAX)
uint32 = st.integers(0, 2**32 - 1)
channel_targets = st.dictionaries(st.integers(0, CHANNELS - 1), st.tuples(int32, int32))
axis_limits = st.builds(AxisLimits, int32, int32, uint32, uint32)
masks = st.integers(0, 255)
statuses = st.builds(
    Status, st.integers(0, 255), st.tuples(*[st.integers(0, 255)] * 3),
    st.sampled_from([StatusFlags.NONE, StatusFlags.ESTOP, StatusFlags.WATCHDOG,
                     StatusFlags.ESTOP | StatusFlags.WATCHDOG]),
    masks, masks, masks, uint32, st.integers(0, 0xFFFF), st.integers(0, 0xFFFF),
    st.none() | st.tuples(*[st.tuples(int32, int32)] * CHANNELS))
messages = st.one_of(
    st.builds(Hello, st.integers(0, 255), st.integers(0, 0xFFFF)),
    st.builds(SetTargets, channel_targets),
    st.builds(Home, masks), st.builds(Enable, masks), st.just(EStop()), st.just(Heartbeat()),
    st.builds(Configure, st.integers(0, CHANNELS - 1), axis_limits, axis_limits),
    st.builds(Ack, st.integers(0, 255)), st.builds(Nack, st.integers(0, 255),
                                                   st.integers(0, 255)),
    statuses)


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({cut % (len(data) + 1) for cut in cuts})
    return [data[a:b] for a, b in zip([0, *points], [*points, len(data)], strict=True)]


# --- CRC ----------------------------------------------------------------------------------


def reference_crc16(data: bytes) -> int:
    """Bit by bit, as in the firmware's reference (docs/protocol.md)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc16_ccitt_false_check_value():
    assert crc16(b'123456789') == 0x29B1  # the catalogue's check value
    assert crc16(b'') == 0xFFFF


@given(st.binary(max_size=300))
def test_crc16_matches_the_bitwise_reference(data):
    assert crc16(data) == reference_crc16(data)


def test_documented_example_frame():
    """The example of docs/protocol.md, byte for byte."""
    frame = encode_message(SetTargets({4: (4650, -255)}), seq=7)
    assert frame.hex(' ') == 'a5 09 02 07 10 2a 12 00 00 01 ff ff ff c7 6a'
    assert encode_message(Heartbeat(), seq=0).hex(' ') == 'a5 00 06 00 3a 66'
    assert encode_message(Hello(1, 500), seq=0).hex(' ') == 'a5 03 01 00 01 f4 01 b5 92'
    assert encode_message(Ack(MsgType.SET_TARGETS), seq=7).hex(' ') == 'a5 01 80 07 02 fb 70'


def test_every_frame_of_the_example_session_in_docs_is_valid():
    from conftest import REPO_ROOT

    text = (REPO_ROOT / 'docs' / 'protocol.md').read_text()
    block = text.split('## Example session')[1].split('```')[1]
    stream, starts = bytearray(), 0
    for line in block.splitlines():
        # The leading run of hex bytes after the direction arrow; comments follow it.
        run = re.match(r'[→← ]\s*((?:[0-9a-f]{2}(?: |$))+)', line)
        if run:
            stream += bytes.fromhex(run.group(1))
            starts += run.group(1).startswith('a5')
    decoder = FrameDecoder()
    frames = decoder.feed(bytes(stream))
    assert len(frames) == starts >= 10
    assert decoder.stats.crc_errors == 0 and decoder.pending == 0
    for frame in frames:
        if frame.type != 0x81:
            decode_message(frame)


# --- frames -------------------------------------------------------------------------------


@DETERMINISTIC
@given(st.lists(frames, max_size=6), st.lists(st.integers(0, 2000), max_size=8))
def test_frames_round_trip_through_the_stream_decoder_in_any_chunks(sent, cuts):
    data = b''.join(encode_frame(f.type, f.seq, f.payload) for f in sent)
    decoder = FrameDecoder()
    received = [frame for chunk in chunked(data, cuts) for frame in decoder.feed(chunk)]
    assert received == sent
    assert decoder.stats.crc_errors == 0 and decoder.stats.dropped_bytes == 0
    assert decoder.pending == 0


@DETERMINISTIC
@given(frames, st.data())
def test_a_flipped_bit_is_rejected_by_the_crc(frame, data):
    encoded = bytearray(encode_frame(frame.type, frame.seq, frame.payload))
    # Any bit after the length byte: type, seq, payload or the CRC itself.
    bit = data.draw(st.integers(16, 8 * len(encoded) - 1))
    encoded[bit // 8] ^= 1 << (bit % 8)
    decoder = FrameDecoder()
    assert decoder.feed(bytes(encoded)) == []
    assert decoder.stats.crc_errors >= 1
    # The decoder is not stuck: the next good frame comes through.
    good = Frame(MsgType.ACK, 42, b'\x02')
    assert decoder.feed(encode_frame(good.type, good.seq, good.payload) * 2)[-1] == good


@DETERMINISTIC
@given(frames, st.integers(0, 255), st.binary(min_size=1, max_size=4))
def test_a_damaged_burst_of_up_to_16_bits_is_always_detected(frame, offset, burst):
    """CRC-16 detects every burst error of 16 bits or less."""
    encoded = bytearray(encode_frame(frame.type, frame.seq, frame.payload))
    start = 2 + offset % (len(encoded) - 2)
    burst = burst[:2]
    changed = False
    for i, value in enumerate(burst):
        if start + i < len(encoded) and value:
            encoded[start + i] ^= value
            changed = True
    decoder = FrameDecoder()
    result = decoder.feed(bytes(encoded))
    assert result == [] if changed else result == [frame]


def test_a_corrupted_length_byte_costs_only_that_frame():
    first = encode_frame(MsgType.ACK, 1, b'\x02')
    damaged = bytearray(first)
    damaged[1] = 200  # the decoder now waits for a 200-byte payload...
    good = [Frame(MsgType.ACK, seq, b'\x02') for seq in range(2, 80)]
    decoder = FrameDecoder()
    received = decoder.feed(bytes(damaged) + b''.join(
        encode_frame(f.type, f.seq, f.payload) for f in good))
    assert received == good  # ...finds the CRC wrong and rescans from the next start byte
    assert decoder.stats.crc_errors == 1


@DETERMINISTIC
@given(st.lists(st.tuples(st.binary(max_size=40), frames), min_size=1, max_size=5),
       st.binary(max_size=40))
def test_the_decoder_resynchronises_after_garbage(pieces, tail):
    """Garbage (start bytes included) between frames is skipped and counted."""
    stream = bytearray()
    sent = []
    for garbage, frame in pieces:
        stream += bytes(START if i % 7 == 3 else b for i, b in enumerate(garbage))
        stream += encode_frame(frame.type, frame.seq, frame.payload)
        sent.append(frame)
    decoder = FrameDecoder()
    received = decoder.feed(bytes(stream))
    # A frame is only ever lost to a garbage start byte whose candidate frame swallowed it and
    # passed the CRC by chance: this deterministic set of examples has none.
    assert received == sent
    assert decoder.stats.dropped_bytes >= sum(len(g) for g, _ in pieces) - decoder.pending
    decoder.feed(tail)  # garbage at the end is held or dropped, never a frame
    assert decoder.stats.frames == len(sent)


def test_a_false_start_does_not_delay_the_frames_behind_it():
    """A garbage start byte with a large length would make a naive decoder wait for 261
    bytes; the real frame after it comes out at once."""
    good = Frame(MsgType.STATUS, 3, Status().encode())
    decoder = FrameDecoder()
    assert decoder.feed(bytes([START, 0xF0, 0x11]) + encode_frame(*vars_of(good))) == [good]
    assert decoder.stats.false_starts == 1 and decoder.pending == 0
    # A genuine frame arriving in pieces is still waited for.
    whole = encode_frame(*vars_of(good))
    assert decoder.feed(whole[:5]) == [] and decoder.feed(whole[5:]) == [good]


def vars_of(frame: Frame) -> tuple[int, int, bytes]:
    return frame.type, frame.seq, frame.payload


def test_garbage_without_start_bytes_is_dropped_at_once():
    decoder = FrameDecoder()
    assert decoder.feed(bytes(range(0, 0xA5))) == []
    assert decoder.stats.dropped_bytes == 0xA5 and decoder.pending == 0


def test_payload_size_is_limited():
    encode_frame(1, 0, bytes(MAX_PAYLOAD))
    with pytest.raises(ValueError):
        encode_frame(1, 0, bytes(MAX_PAYLOAD + 1))


# --- messages -----------------------------------------------------------------------------


@DETERMINISTIC
@given(messages, st.integers(0, 255))
def test_messages_round_trip(message, seq):
    frames = FrameDecoder().feed(encode_message(message, seq))
    assert len(frames) == 1 and frames[0].seq == seq and frames[0].type == message.TYPE
    decoded = decode_message(frames[0])
    if isinstance(message, Status):
        expected_flags = message.flags | (StatusFlags.POSITIONS if message.positions else 0)
        assert decoded.flags == expected_flags
        assert (decoded.positions, decoded.homed, decoded.uptime_ms) == (
            message.positions, message.homed, message.uptime_ms)
    elif isinstance(message, SetTargets):
        assert decoded.targets == message.targets
    else:
        assert decoded == message


def test_set_targets_layout_is_mask_then_pairs_in_channel_order():
    payload = SetTargets({6: (1, -1), 2: (300, 400)}).encode()
    assert payload[0] == 0b0100_0100
    assert struct.unpack('<iiii', payload[1:]) == (300, 400, 1, -1)


def test_unknown_types_and_bad_lengths_are_protocol_errors_with_nack_codes():
    with pytest.raises(ProtocolError) as unknown:
        decode_message(Frame(0x42, 0, b''))
    assert unknown.value.code == ErrorCode.UNKNOWN_TYPE
    with pytest.raises(ProtocolError) as short:
        decode_message(Frame(MsgType.SET_TARGETS, 0, b'\x03' + bytes(8)))  # 2 channels, 1 pair
    assert short.value.code == ErrorCode.BAD_LENGTH
    with pytest.raises(ProtocolError) as channel:
        decode_message(Frame(MsgType.CONFIGURE, 0, bytes([9]) + bytes(32)))
    assert channel.value.code == ErrorCode.BAD_CHANNEL


def test_later_firmware_may_append_status_fields_and_nack_codes():
    status = Status(PROTOCOL_VERSION + 1, (2, 0, 0), StatusFlags(0x80), enabled=3)
    payload = status.encode() + b'future fields'
    decoded = decode_message(Frame(MsgType.STATUS, 0, payload))
    assert decoded.version == PROTOCOL_VERSION + 1 and decoded.enabled == 3
    assert decoded.positions is None
    assert Nack(MsgType.SET_TARGETS, 0x77).error_name == 'error 0x77'
    assert Nack(MsgType.SET_TARGETS, ErrorCode.BUSY).error_name == 'BUSY'


def test_channel_masks():
    assert mask_of([0, 3, 7]) == 0b1000_1001
    assert channels_of(0b1000_1001) == [0, 3, 7]
    with pytest.raises(ValueError):
        mask_of([8])
