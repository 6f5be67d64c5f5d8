"""Protocol-level scenarios over the host's SerialLink, each against the Python emulator and the
C firmware in simavr (the `device` parameter): the handshake, refusals all or nothing,
resynchronisation after damaged bytes, the watchdog, the emergency stop (message and pin),
homing with bouncing switches, and the motion profile under the CONFIGURE'd limits.

The firmware's motion is judged from the harness' pin log (every STEP edge with its simulated
time); the emulator's from the positions its STATUS reports, sampled with its uptime.
"""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest
from firmware_support import (  # noqa: F401  (the *_fixture imports register the fixtures)
    ALL,
    Device,
    EmulatorDevice,
    FirmwareDevice,
    Host,
    axis_limits,
    configured_limits,
    device_fixture,
    device_kind_fixture,
    device_positions,
    device_sleep,
    generated_constant,
    make_device_fixture,
    ready_host,
    wait_still,
)
from pinlog import (
    AXES,
    ENABLE_PINS,
    check_motion_limits,
    port_series,
    rx_times,
    sampled_positions,
    step_events,
)

from foosball_bridge.protocol import (
    CHANNELS,
    Ack,
    Configure,
    Enable,
    ErrorCode,
    EStop,
    FrameDecoder,
    Heartbeat,
    Home,
    MsgType,
    Nack,
    SetTargets,
    StatusFlags,
    encode_frame,
    encode_message,
)


def nack(reply, request: MsgType, error: ErrorCode) -> bool:
    return isinstance(reply, Nack) and reply.request == request and reply.error == error


def in_range_targets(device: Device, offset: int = 0) -> dict[int, tuple[int, int]]:
    """A target of every channel inside its CONFIGURE'd range: the slide near its range's low
    end, the spin a little positive."""
    limits = configured_limits(device)
    return {c: (limits[c][0].minimum + 400 + offset, 200 + offset) for c in range(CHANNELS)}


def as_axes(targets: dict[int, tuple[int, int]]) -> list[int]:
    return [targets[c][0] for c in range(CHANNELS)] + [targets[c][1] for c in range(CHANNELS)]


# --- handshake ----------------------------------------------------------------------------------


def test_hello_configure_home_enable_handshake(device: Device) -> None:
    host = Host(device, watchdog_ms=0)
    try:
        hello = host.hello_status
        assert hello is not None and hello.version == 1
        assert hello.enabled == 0 and hello.homed == 0 and hello.homing == 0
        assert not hello.flags & (StatusFlags.ESTOP | StatusFlags.WATCHDOG)
        targets = in_range_targets(device)
        # Before homing: refused, whatever the channel.
        assert nack(host.set_targets(targets), MsgType.SET_TARGETS, ErrorCode.NOT_HOMED)
        host.configure(configured_limits(device))
        reply = host.request(Home(ALL))
        assert reply == Ack(MsgType.HOME)
        homing = host.status()
        if homing.homing:  # still homing (the emulator takes 0.2 s, the firmware longer)
            assert nack(host.set_targets(targets), MsgType.SET_TARGETS, ErrorCode.BUSY)
        status = host.home(send=False)
        assert status.homed == ALL and status.homing == 0
        assert status.enabled == ALL  # HOME enables the channels it homes
        host.enable(0)
        assert nack(host.set_targets(targets), MsgType.SET_TARGETS, ErrorCode.DISABLED)
        host.enable(ALL)
        host.park()
        assert host.set_targets(targets) == Ack(MsgType.SET_TARGETS)
        assert wait_still(device, host) == as_axes(targets)
        # An unknown type is refused, never fatal.
        mark = host.mark()
        host.raw(encode_frame(0x42, 240))
        assert [r.message for r in host.new_replies(mark, 1)] == [
            Nack(0x42, ErrorCode.UNKNOWN_TYPE)]
        later = host.status()
        assert later.uptime_ms > hello.uptime_ms and later.enabled == ALL
    finally:
        host.close()


# --- refusals -----------------------------------------------------------------------------------


def test_out_of_range_and_bad_length_frames_are_refused_all_or_nothing(device: Device) -> None:
    host = ready_host(device)
    try:
        start = in_range_targets(device)
        assert host.set_targets(start) == Ack(MsgType.SET_TARGETS)
        before = wait_still(device, host)
        bad_before = host.status().rx_bad_frames
        limits = configured_limits(device)
        moved = in_range_targets(device, offset=300)
        # Channel 0 fine, channel 5's spin one step beyond its maximum: nothing applied.
        outside = dict(moved)
        outside[5] = (moved[5][0], limits[5][1].maximum + 1)
        assert nack(host.set_targets(outside), MsgType.SET_TARGETS, ErrorCode.OUT_OF_RANGE)
        outside = dict(moved)
        outside[7] = (limits[7][0].minimum - 1, moved[7][1])
        assert nack(host.set_targets(outside), MsgType.SET_TARGETS, ErrorCode.OUT_OF_RANGE)
        # Mask of two channels, payload of one (and one byte short, and one too many).
        one = struct.pack('<ii', *moved[0])
        for payload in (bytes((0x03,)) + one, bytes((0x01,)) + one[:-1],
                        bytes((0x01,)) + one + b'\x00', b''):
            mark = host.mark()
            host.raw(encode_frame(MsgType.SET_TARGETS, 250, payload))
            replies = host.new_replies(mark, 1)
            assert [r.message for r in replies] == [Nack(MsgType.SET_TARGETS,
                                                         ErrorCode.BAD_LENGTH)], replies
        # Other requests of a wrong length or channel.
        assert nack(host.request(Configure(9, limits[0][0], limits[0][1])), MsgType.CONFIGURE,
                    ErrorCode.BAD_CHANNEL)
        for msg_type, payload in ((MsgType.HOME, b''), (MsgType.ENABLE, b'\x01\x02'),
                                  (MsgType.HEARTBEAT, b'\x00'), (MsgType.CONFIGURE, b'\x00')):
            mark = host.mark()
            host.raw(encode_frame(msg_type, 251, payload))
            replies = host.new_replies(mark, 1)
            assert [r.message for r in replies] == [Nack(msg_type, ErrorCode.BAD_LENGTH)]
        device_sleep(device, 0.2)
        assert device_positions(device, host) == before  # nothing moved
        status = host.status()
        assert status.enabled == ALL and status.homed == ALL
        # rx_bad_frames counts at least the malformed ones (4 + 1 + 4; refusals of well-formed
        # frames may count too).
        assert status.rx_bad_frames - bad_before >= 9
        # And the channels still take a good frame.
        assert host.set_targets(moved) == Ack(MsgType.SET_TARGETS)
        assert wait_still(device, host) == as_axes(moved)
    finally:
        host.close()


# --- resynchronisation --------------------------------------------------------------------------


def heartbeat(seq: int) -> bytes:
    return encode_message(Heartbeat(), seq)


def without_start_byte(data: bytes) -> bool:
    return 0xA5 not in data


def test_corrupted_truncated_and_interleaved_bytes_are_resynchronised(device: Device) -> None:
    host = Host(device)
    try:
        base = host.status().rx_crc_errors
        expected_crc_errors = 0

        def answered(data: bytes, seq: int, expect: int) -> list:
            mark = host.mark()
            host.raw(data)
            return [r.message for r in host.new_replies(mark, expect, timeout=0.5)
                    if r.seq == seq]

        # Garbage without a start byte before a frame: skipped, no CRC error.
        assert len(answered(b'\x00\x11\x22\x33\xff' * 7 + heartbeat(201), 201, 1)) == 1
        # A damaged frame (one bit of its payload, then of its CRC): never answered, counted.
        for index in (5, 9):
            frame = bytearray(encode_message(SetTargets({0: (1000, 0)}), 202))
            frame[index] ^= 0x10
            assert answered(bytes(frame), 202, 0) == []
            expected_crc_errors += 1
        assert len(answered(heartbeat(203), 203, 1)) == 1
        # Interleaved: a frame's first five bytes, a whole heartbeat, then the first frame's
        # rest. The first candidate fails its CRC (one error); its start byte alone is dropped
        # and the heartbeat inside is found.
        first = encode_message(SetTargets({0: (1000, 0)}), 204)
        assert without_start_byte(first[1:])
        mixed = first[:5] + heartbeat(205) + first[5:]
        oracle = FrameDecoder()
        assert [f.seq for f in oracle.feed(mixed)] == [205] and oracle.stats.crc_errors == 1
        mark = host.mark()
        host.raw(mixed)
        assert [r.seq for r in host.new_replies(mark, 1)] == [205]
        expected_crc_errors += 1
        # Truncated: three bytes of a frame, then silence past the 20 ms partial-frame
        # timeout, then a frame whose first bytes would otherwise have completed it.
        host.raw(heartbeat(206)[:3])
        device_sleep(device, 0.15)
        assert len(answered(heartbeat(207), 207, 1)) == 1
        # A burst of random bytes (start bytes included), a pause, then a frame.
        rng = np.random.default_rng(5)
        noise = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
        host.raw(noise)
        device_sleep(device, 0.15)
        assert len(answered(heartbeat(208), 208, 1)) == 1
        status = host.status()
        # The noise may hold candidates of any length: each of its start bytes may cost one
        # CRC error; the errors before it are exact.
        assert status.rx_crc_errors - base >= expected_crc_errors
        assert status.rx_crc_errors - base <= expected_crc_errors + noise.count(0xA5)
        assert host.link.stats().crc_errors == 0  # the device's replies were never damaged
    finally:
        host.close()


def test_crc_errors_are_counted_exactly(device: Device) -> None:
    """Damaged frames only (no noise): STATUS.rx_crc_errors counts each one, and a frame
    truncated before a pause costs no CRC error."""
    host = Host(device)
    try:
        base = host.status().rx_crc_errors
        for seq in range(10, 15):
            frame = bytearray(heartbeat(seq))
            frame[-1] ^= 0x01
            host.raw(bytes(frame))
            device_sleep(device, 0.03)
        host.raw(heartbeat(16)[:3])
        device_sleep(device, 0.15)
        status = host.status()
        assert status.rx_crc_errors - base == 5, status
    finally:
        host.close()


# --- watchdog -----------------------------------------------------------------------------------


WATCHDOG_MS = 200
# The harness logs a received byte ('R') when it hands it to simavr's UART; the AVR has it one
# byte time later (352 cycles at 16 MHz, firmware/sim/foosball_sim.c).
RX_BYTE_NS = 22_000


def test_watchdog_stops_every_axis_when_the_host_goes_silent(device: Device) -> None:
    host = ready_host(device, watchdog_ms=WATCHDOG_MS)
    try:
        limits = configured_limits(device)
        far = {c: (limits[c][0].maximum - 10, limits[c][1].maximum - 10)
               for c in range(CHANNELS)}
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
        device_sleep(device, WATCHDOG_MS / 1000 + 0.4)  # the host says nothing
        if isinstance(device, FirmwareDevice):
            first = device.positions()[1]
            device_sleep(device, 0.2)
            assert device.positions()[1] == first, 'the axes moved on after the watchdog'
            # Judged from the pin log, before any HEARTBEAT: the last byte received is the
            # SET_TARGETS frame's.
            records = device.records()
            last_frame_ns = int(rx_times(records)[-1])
            latest_step = max(int(s.t_ns[-1]) for s in step_events(records) if len(s.t_ns))
            assert latest_step > last_frame_ns + 50e6, 'the axes were not moving any more'
            # Within the configured time (and the 1 ms of the firmware's millisecond clock).
            assert latest_step <= last_frame_ns + (WATCHDOG_MS + 1) * 1e6 + RX_BYTE_NS, (
                f'last step {(latest_step - last_frame_ns) / 1e6} ms after the last frame')
            for channel, (letter, bit) in enumerate(ENABLE_PINS):
                times, values = port_series(records, letter)
                disabled_at = times[(times > last_frame_ns) & ((values >> bit & 1) == 1)]
                assert len(disabled_at), f'channel {channel} never disabled'
                assert disabled_at[0] <= last_frame_ns + (WATCHDOG_MS + 1) * 1e6 + RX_BYTE_NS, (
                    f'channel {channel} disabled {(disabled_at[0] - last_frame_ns) / 1e6} ms '
                    'after the last frame')
        else:
            tripped = device.events('watchdog')
            assert tripped, device.events()
            # (its loop runs every 2 ms, a Python process on a shared machine: 50 ms leeway)
            assert WATCHDOG_MS / 1000 <= tripped[0]['silent_s'] <= WATCHDOG_MS / 1000 + 0.05
            first = device_positions(device, host)
            time.sleep(0.2)
            assert device_positions(device, host) == first
        assert first != as_axes(far)  # stopped on the way
        status = host.status()
        assert status.flags & StatusFlags.WATCHDOG and status.enabled == 0
        assert nack(host.set_targets(far), MsgType.SET_TARGETS, ErrorCode.DISABLED)
        host.enable(ALL)  # clears the flag
        assert not host.status().flags & StatusFlags.WATCHDOG
    finally:
        host.close()


# --- emergency stop -----------------------------------------------------------------------------


def test_estop_message_stops_and_latches(device: Device) -> None:
    host = ready_host(device)
    try:
        limits = configured_limits(device)
        far = {c: (limits[c][0].maximum - 10, limits[c][1].minimum + 10)
               for c in range(CHANNELS)}
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
        device_sleep(device, 0.1)
        assert host.request(EStop()) == Ack(MsgType.ESTOP)
        stopped = wait_still(device, host, timeout=2.0)
        assert stopped != as_axes(far)
        status = host.status()
        assert status.flags & StatusFlags.ESTOP and status.enabled == 0
        assert status.homed == ALL  # homed channels stay homed
        assert nack(host.set_targets(far), MsgType.SET_TARGETS, ErrorCode.ESTOPPED)
        assert nack(host.request(Home(ALL)), MsgType.HOME, ErrorCode.ESTOPPED)
        assert host.request(Enable(0)) == Ack(MsgType.ENABLE)  # a zero mask clears nothing
        assert host.status().flags & StatusFlags.ESTOP
        host.enable(ALL)
        assert not host.status().flags & StatusFlags.ESTOP
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
    finally:
        host.close()


def test_estop_pin_stops_and_latches(device: Device) -> None:
    if not isinstance(device, FirmwareDevice):
        pytest.skip('the emulator has no emergency-stop input (only the ESTOP message, '
                    'test_estop_message_stops_and_latches)')
    host = ready_host(device)
    try:
        limits = configured_limits(device)
        far = {c: (limits[c][0].maximum - 10, limits[c][1].maximum - 10)
               for c in range(CHANNELS)}
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
        device_sleep(device, 0.1)
        device.set_estop(True)
        device_sleep(device, 0.2)
        status = host.status()
        assert status.flags & StatusFlags.ESTOP and status.enabled == 0
        records = device.records()
        times, values = port_series(records, b'D')
        pressed_at = int(times[(values & 1) == 1][0])
        latest_step = max(int(s.t_ns[-1]) for s in step_events(records) if len(s.t_ns))
        assert latest_step > pressed_at - 20e6, 'nothing was moving'
        # "At once": within 1 ms of the input changing (the INT0 edge).
        assert latest_step <= pressed_at + 1e6, (
            f'last step {(latest_step - pressed_at) / 1e6} ms after the e-stop input')
        stopped = device.positions()[1]
        assert stopped != as_axes(far)
        assert nack(host.set_targets(far), MsgType.SET_TARGETS, ErrorCode.ESTOPPED)
        # While the input is active, ENABLE is refused too.
        assert nack(host.request(Enable(ALL)), MsgType.ENABLE, ErrorCode.ESTOPPED)
        device.set_estop(False)
        device_sleep(device, 0.05)
        assert host.status().flags & StatusFlags.ESTOP  # released, still latched
        assert nack(host.set_targets(far), MsgType.SET_TARGETS, ErrorCode.ESTOPPED)
        assert device.positions()[1] == stopped
        host.enable(ALL)
        assert not host.status().flags & StatusFlags.ESTOP
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
        assert wait_still(device, host) == as_axes(far)
    finally:
        host.close()


# --- homing -------------------------------------------------------------------------------------


@pytest.mark.parametrize('bounce_us', [0, 3000])
def test_homing_with_bouncing_switches_finds_step_zero(make_device, bounce_us: int) -> None:
    device = make_device(bounce_us=bounce_us)
    host = ready_host(device)
    try:
        if isinstance(device, FirmwareDevice):
            # Where the firmware counts 0 in the harness' true positions: the slides' home
            # switch is at 0 (LOW from there down) by the contract, checked by the move below;
            # each spin at an edge of its index (LOW for the first INDEX_WIDTH steps of a
            # turn), the same edge on every axis. Homing ends a few steps past the edge.
            turn = generated_constant('HW_SPIN_STEPS_PER_TURN')
            width = generated_constant('HW_INDEX_WIDTH')
            phases = {z % turn for z in device.zero[CHANNELS:]}
            assert phases in ({0}, {width - 1}), device.zero
            overshoot = [h - z for h, z in zip(device.homed_positions, device.zero, strict=True)]
            assert all(abs(o) <= 5 for o in overshoot), overshoot
        targets = in_range_targets(device)
        assert host.set_targets(targets) == Ack(MsgType.SET_TARGETS)
        assert wait_still(device, host) == as_axes(targets)
    finally:
        host.close()


# --- motion profile -----------------------------------------------------------------------------


EMULATOR_SAMPLE_RTT = 0.002  # s: the slowest STATUS answer kept as an emulator sample


@pytest.mark.slow
def test_motion_keeps_the_configured_speed_and_acceleration(device: Device) -> None:
    host = ready_host(device)
    limits = configured_limits(device)
    try:
        samples: list[tuple[float, list[int]]] = []

        def sample() -> None:  # emulator: its STATUS positions at its uptime
            if isinstance(device, EmulatorDevice):
                asked = time.monotonic()
                status = host.status()
                # Its positions are those of its last model step, its uptime the clock's when
                # it answered: a slow answer (the process descheduled in between, on a busy
                # machine) can put them any time apart, so only quick answers are samples.
                if time.monotonic() - asked <= EMULATOR_SAMPLE_RTT:
                    samples.append((status.uptime_ms / 1000, [p[0] for p in status.positions]
                                    + [p[1] for p in status.positions]))

        # A jump across the travel (the profile alone limits it), then setpoints streamed
        # at 120 Hz of the device's time that jump back and forth faster than the axes can
        # follow.
        far = {c: (limits[c][0].maximum - 10, limits[c][1].maximum - 10)
               for c in range(CHANNELS)}
        near = in_range_targets(device)
        if isinstance(device, FirmwareDevice):
            begun = device.mark_time()
            begun_ns = begun[1]
        assert host.set_targets(far) == Ack(MsgType.SET_TARGETS)
        deadline = time.monotonic() + device.wall(0.6)
        while time.monotonic() < deadline:
            sample()
            time.sleep(0.002)
        period = device.wall(1 / 120)
        for frame in range(60):
            goal = near if (frame // 12) % 2 == 0 else far
            assert host.set_targets(goal) == Ack(MsgType.SET_TARGETS)
            next_frame = time.monotonic() + period
            while time.monotonic() < next_frame:
                sample()
                time.sleep(0.001)
        assert host.set_targets(near) == Ack(MsgType.SET_TARGETS)
        deadline = time.monotonic() + device.wall(0.6)
        while time.monotonic() < deadline:
            sample()
            time.sleep(0.002)
        assert wait_still(device, host) == as_axes(near)
        failures = []
        if isinstance(device, FirmwareDevice):
            device.assert_kept_up(begun)  # the stream reached it at 120 Hz of its time
            records = device.records()
            steps = step_events(records)
            t0, t1 = begun_ns, int(records['t_ns'][-1])  # from the first jump (not homing)
            for axis in range(AXES):
                t, x = sampled_positions(steps[axis], 0, t0, t1)
                limit = axis_limits(limits, axis)
                report = check_motion_limits(t, x, limit.max_speed, limit.max_acceleration,
                                             tick_s=1 / generated_constant('HW_TICK_HZ'))
                if not report.ok:
                    failures.append(f'axis {axis}: {report}')
        else:
            t = np.array([s[0] for s in samples])
            x = np.array([s[1] for s in samples], dtype=float)
            for axis in range(AXES):
                limit = axis_limits(limits, axis)
                # The positions are those of the model's last 1 ms substep, the uptime the
                # clock's when it answered (within the answer's round trip) rounded to the ms,
                # plus half a step of rounding.
                apart = 0.001 + EMULATOR_SAMPLE_RTT + 0.0005
                report = check_motion_limits(t, x[:, axis], limit.max_speed,
                                             limit.max_acceleration,
                                             count_error=1 + limit.max_speed * apart,
                                             spacings=(0.05, 0.1))
                if not report.ok:
                    failures.append(f'axis {axis}: {report}')
            assert len(samples) > 100
        assert not failures, '\n'.join(failures)
    finally:
        host.close()
