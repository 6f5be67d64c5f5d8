"""The pin-log reader and its analysis on synthetic logs: step counting from STEP edges with DIR
and ENABLE, the probe's intervals, UART frames, and the limit checks' quantisation allowance
(an ideal profile on a timer grid passes, one over a limit fails)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinlog import (
    RECORD,
    check_motion_limits,
    high_intervals,
    read_pin_log,
    sampled_positions,
    step_events,
    uart_frames,
)

from foosball_bridge.protocol import Heartbeat, MsgType, encode_message

ENABLED = 0x00  # every ENABLE pin LOW


def records(*rows: tuple[int, bytes, int]) -> np.ndarray:
    log = np.zeros(len(rows), dtype=RECORD)
    for index, (t_ns, letter, value) in enumerate(rows):
        log[index]['t_ns'], log[index]['kind'], log[index]['value'] = t_ns, letter[0], value
    return log


def test_a_log_file_reads_back_and_a_torn_last_record_is_left_out(tmp_path) -> None:
    log = records((5, b'A', 1), (9, b'R', 0xA5))
    path = tmp_path / 'pins.bin'
    path.write_bytes(log.tobytes() + b'\x01\x02\x03')
    back = read_pin_log(path)
    assert back['t_ns'].tolist() == [5, 9] and bytes(back['kind']) == b'AR'


def test_steps_count_rising_edges_with_dir_and_only_while_enabled() -> None:
    log = records(
        (0, b'H', 0xFF), (0, b'G', 0xFF),  # all drivers disabled
        (10, b'A', 0x01),  # slide 0 step while disabled: ignored
        (20, b'A', 0x00),
        (30, b'H', ENABLED), (30, b'G', ENABLED),
        (40, b'L', 0x01),  # slide 0 DIR HIGH: counts up
        (50, b'A', 0x03),  # slide 0 up, slide 1 down (its DIR LOW)
        (60, b'A', 0x01),  # falling edge of slide 1 only: nothing
        (70, b'A', 0x00),
        (80, b'A', 0x01),
        (90, b'C', 0x80), (95, b'F', 0x80), (96, b'C', 0x00), (97, b'C', 0x80),  # spin 7
        (100, b'G', 0x20),  # channel 7 disabled (PG5 HIGH)
        (110, b'C', 0x00), (120, b'C', 0x80),  # ignored
    )
    steps = step_events(log)
    assert steps[0].t_ns.tolist() == [50, 80] and steps[0].net == 2
    assert steps[1].direction.tolist() == [-1]
    assert steps[15].t_ns.tolist() == [90, 97] and steps[15].direction.tolist() == [-1, 1]
    assert steps[15].net == 0
    assert all(steps[axis].net == 0 for axis in (2, 3, 8, 14))
    assert steps[0].position_at(np.array([49, 50, 79, 80]), 100).tolist() == [100, 101, 101, 102]
    assert len(step_events(log, respect_enable=False)[0].t_ns) == 3


def test_probe_intervals_and_uart_frames() -> None:
    log = records((10, b'E', 0x08), (15, b'E', 0x0A), (25, b'E', 0x02), (40, b'E', 0x08))
    assert high_intervals(log, b'E', 3).tolist() == [[10, 25]]  # the open one left out
    frame = encode_message(Heartbeat(), 7)
    rows = [(100 + 10 * i, b'R', b) for i, b in enumerate(b'\x00' + frame)]
    rows.insert(3, (105, b'T', 0x55))
    frames = uart_frames(records(*rows), b'R')
    assert [(t, f.type, f.seq) for t, f in frames] == [(100 + 10 * len(frame), MsgType.HEARTBEAT,
                                                        7)]


def trapezoid_step_times(distance: int, speed: float, acceleration: float,
                         tick: float) -> np.ndarray:
    """The instants of an ideal trapezoidal move's steps, each delayed to the next timer tick."""
    accel_time = speed / acceleration
    accel_steps = 0.5 * acceleration * accel_time**2
    if 2 * accel_steps > distance:  # a triangle
        accel_time = math.sqrt(distance / acceleration)
        accel_steps = distance / 2
        speed = acceleration * accel_time
    cruise_time = (distance - 2 * accel_steps) / speed
    times = []
    for k in range(1, distance + 1):
        if k <= accel_steps:
            t = math.sqrt(2 * k / acceleration)
        elif k <= distance - accel_steps:
            t = accel_time + (k - accel_steps) / speed
        else:
            remaining = distance - k
            t = 2 * accel_time + cruise_time - math.sqrt(2 * remaining / acceleration)
        times.append(math.ceil(t / tick) * tick)
    return np.array(times)


def as_events(times_s: np.ndarray):
    from pinlog import StepEvents

    return StepEvents((times_s * 1e9).round().astype(np.int64),
                      np.ones(len(times_s), dtype=np.int64))


@pytest.mark.parametrize('tick', [1 / 25600, 1e-6])
def test_an_ideal_profile_on_a_timer_grid_passes_and_a_faster_one_fails(tick: float) -> None:
    speed, acceleration = 20000.0, 400000.0
    events = as_events(trapezoid_step_times(3000, speed, acceleration, tick))
    t, x = sampled_positions(events, 0, 0, int(events.t_ns[-1]) + 1_000_000)
    assert x[-1] == 3000
    report = check_motion_limits(t, x, speed, acceleration, tick_s=tick)
    assert report.ok, report
    too_fast = check_motion_limits(t, x, speed * 0.9, acceleration, tick_s=tick)
    assert too_fast.speed_excess_steps > 10, too_fast
    too_hard = check_motion_limits(t, x, speed, acceleration * 0.7, tick_s=tick)
    assert too_hard.acceleration_ratio > 1.1 and too_hard.speed_excess_steps <= 1e-6, too_hard


def test_a_step_too_many_in_a_burst_is_caught() -> None:
    """Three steps 10 us apart at 20 000 steps/s: from the first step's instant to the third's,
    2 more steps in 20 us > 0.4 + 1, beyond one step's allowance; two such steps are within
    it (1 step in 10 us <= 0.2 + 1)."""
    events = as_events(np.array([0.001, 0.00101, 0.00102]))
    t, x = sampled_positions(events, 0, 0, 3_000_000)
    report = check_motion_limits(t, x, 20000.0, 1e9)
    assert 0.5 < report.speed_excess_steps < 0.7, report
    t, x = sampled_positions(as_events(np.array([0.001, 0.00101])), 0, 0, 3_000_000)
    assert check_motion_limits(t, x, 20000.0, 1e9).ok
