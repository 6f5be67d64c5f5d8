"""The emulated microcontroller's logic (foosball_bridge.emulator.Firmware) on a fake clock."""

from __future__ import annotations

import argparse

import pytest

from foosball_bridge import emulator
from foosball_bridge.emulator import Firmware
from foosball_bridge.protocol import (
    PROTOCOL_VERSION,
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
    SetTargets,
    Status,
    StatusFlags,
    decode_message,
    encode_message,
)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def firmware(clock):
    events = []
    fw = Firmware(firmware=(1, 2, 3), homing_time=0.5, clock=clock, log=events.append,
                  report_positions=True)
    fw.events = events
    return fw


def ask(firmware: Firmware, message, seq: int = 0):
    frame = FrameDecoder().feed(encode_message(message, seq))[0]
    replies = FrameDecoder().feed(firmware.handle(frame))
    assert len(replies) == 1 and replies[0].seq == seq
    return decode_message(replies[0])


def nack_code(reply) -> ErrorCode:
    assert isinstance(reply, Nack), reply
    return ErrorCode(reply.error)


def homed(firmware: Firmware, clock: Clock, mask: int = 0b1) -> None:
    assert isinstance(ask(firmware, Home(mask)), Ack)
    clock.now += 0.6
    firmware.advance()


def test_hello_is_answered_with_the_status(firmware):
    status = ask(firmware, Hello(PROTOCOL_VERSION, 250), seq=9)
    assert isinstance(status, Status)
    assert status.version == PROTOCOL_VERSION and status.firmware_text == '1.2.3'
    assert status.homed == 0 and status.enabled == 0 and status.positions is not None
    assert firmware.watchdog == 0.25
    assert isinstance(ask(firmware, Heartbeat()), Status)


def test_unknown_and_malformed_frames_are_nacked_not_fatal(firmware):
    assert nack_code(ask_raw(firmware, Frame(0x42, 1, b'xyz'))) == ErrorCode.UNKNOWN_TYPE
    assert nack_code(ask_raw(firmware, Frame(MsgType.STATUS, 2, b''))) == ErrorCode.UNKNOWN_TYPE
    assert nack_code(ask_raw(firmware, Frame(MsgType.ENABLE, 3, b''))) == ErrorCode.BAD_LENGTH
    assert isinstance(ask(firmware, Heartbeat()), Status)
    assert firmware.status().rx_bad_frames == 3


def ask_raw(firmware: Firmware, frame: Frame):
    return decode_message(FrameDecoder().feed(firmware.handle(frame))[0])


def test_targets_need_homing_enabling_and_range(firmware, clock):
    targets = SetTargets({0: (100, 50)})
    assert nack_code(ask(firmware, targets)) == ErrorCode.NOT_HOMED
    assert isinstance(ask(firmware, Home(0b1)), Ack)
    assert nack_code(ask(firmware, targets)) == ErrorCode.BUSY
    assert ask(firmware, Heartbeat()).homing == 0b1
    clock.now += 0.6
    status = ask(firmware, Heartbeat())
    assert (status.homed, status.homing, status.enabled) == (0b1, 0, 0b1)
    assert isinstance(ask(firmware, targets), Ack)
    assert isinstance(ask(firmware, Enable(0)), Ack)
    assert nack_code(ask(firmware, targets)) == ErrorCode.DISABLED
    ask(firmware, Enable(0b1))
    limits = AxisLimits(0, 1000, 10_000, 1_000_000)
    ask(firmware, Configure(0, limits, AxisLimits(-500, 500, 10_000, 1_000_000)))
    assert nack_code(ask(firmware, SetTargets({0: (1001, 0)}))) == ErrorCode.OUT_OF_RANGE
    # All or nothing: one bad channel refuses the whole frame.
    assert nack_code(ask(firmware, SetTargets({0: (10, 0), 1: (0, 0)}))) == ErrorCode.NOT_HOMED
    assert firmware.motors.target[0] != 10


def test_motors_follow_targets_under_their_speed_and_acceleration_limits(firmware, clock):
    homed(firmware, clock)
    ask(firmware, Configure(0, AxisLimits(0, 5000, 1000, 10_000),
                            AxisLimits(-500, 500, 500, 100_000)))
    assert isinstance(ask(firmware, SetTargets({0: (1000, -200)})), Ack)
    previous, fastest = 0.0, 0.0
    for _ in range(150):  # 1.5 s in 10 ms steps
        clock.now += 0.01
        firmware.advance()
        position = firmware.motors.position[0]
        fastest = max(fastest, (position - previous) / 0.01)
        previous = position
    assert fastest <= 1000 * 1.001
    # Accelerating at 10000 steps/s^2 takes 0.1 s to full speed: 1000 steps take ~1.1 s.
    status = ask(firmware, Heartbeat())
    assert status.positions[0] == (1000, -200)


def test_the_watchdog_disables_the_motors_when_the_host_goes_silent(firmware, clock):
    ask(firmware, Hello(PROTOCOL_VERSION, 100))
    homed(firmware, clock)
    ask(firmware, Enable(0b1))
    clock.now += 0.05
    assert ask(firmware, Heartbeat()).enabled == 0b1  # any frame feeds the watchdog
    clock.now += 0.15
    firmware.advance()
    status = ask(firmware, Heartbeat())
    assert status.enabled == 0 and status.flags & StatusFlags.WATCHDOG
    assert any(event['event'] == 'watchdog' for event in firmware.events)
    ask(firmware, Enable(0b1))
    assert not ask(firmware, Heartbeat()).flags & StatusFlags.WATCHDOG


def test_the_emergency_stop_latches_until_enable(firmware, clock):
    homed(firmware, clock)
    ask(firmware, SetTargets({0: (3000, 0)}))
    clock.now += 0.05
    firmware.advance()
    assert isinstance(ask(firmware, EStop()), Ack)
    stopped_at = firmware.motors.position[0]
    clock.now += 0.5
    status = ask(firmware, Heartbeat())
    assert status.enabled == 0 and status.flags & StatusFlags.ESTOP
    assert firmware.motors.position[0] == stopped_at
    assert nack_code(ask(firmware, SetTargets({0: (0, 0)}))) == ErrorCode.ESTOPPED
    assert nack_code(ask(firmware, Home(0b1))) == ErrorCode.ESTOPPED
    ask(firmware, Enable(0b1))
    assert not ask(firmware, Heartbeat()).flags & StatusFlags.ESTOP
    assert isinstance(ask(firmware, SetTargets({0: (0, 0)})), Ack)


def test_enabling_does_not_jump_to_an_old_target(firmware, clock):
    homed(firmware, clock)
    ask(firmware, SetTargets({0: (800, 0)}))
    ask(firmware, Enable(0))
    clock.now += 1.0
    ask(firmware, Enable(0b1))
    clock.now += 1.0
    firmware.advance()
    assert firmware.motors.position[0] < 800


def test_command_line_arguments():
    parser = argparse.ArgumentParser()
    emulator.add_arguments(parser)
    args = parser.parse_args(['--link', '/tmp/x', '--drop', '0.1', '--firmware', '1.4.0',
                              '--positions', '--reappear-after', '0.5'])
    assert args.firmware == (1, 4, 0) and args.drop == 0.1 and args.positions
    with pytest.raises(SystemExit):
        parser.parse_args(['--corrupt', '2'])
    assert emulator.__doc__ and callable(emulator.run)


def test_the_foosball_command_offers_the_emulator():
    from foosball_bringup.cli import COMMANDS

    assert COMMANDS['mcu-emulator'][0] == 'foosball_bridge.emulator'
