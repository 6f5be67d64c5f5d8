"""The real bridge_node on the device's pty (no SerialLink of the test's own), against the
emulator and against the C firmware in simavr: it says HELLO, CONFIGUREs, HOMEs and ENABLEs
every channel, then streams SET_TARGETS at 120 Hz; every axis arrives at the commanded step
and, for the firmware, the pin log shows that no axis broke its CONFIGURE'd speed or
acceleration on the way.

The firmware runs at a fixed --speed (SIM_SPEED simulated seconds per wall second) and
bridge_node's rates and timeouts are scaled by it, so the firmware sees the protocol's timing in
its own time: the stream's rates are judged on the pin log's clock, and a run in which the
simulation fell behind its --speed fails (its stream would be denser than a real board's).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import wait_until
from firmware_support import (  # noqa: F401  (the *_fixture imports register the fixtures)
    ALL,
    Device,
    FirmwareDevice,
    axis_limits,
    configured_limits,
    device_fixture,
    device_kind_fixture,
    generated_constant,
    make_device_fixture,
)
from pinlog import AXES, check_motion_limits, sampled_positions, step_events, uart_frames

from foosball_bridge.protocol import CHANNELS, MsgType, Status
from foosball_core.table import ROD_COUNT, Team
from foosball_core.types import RodTargets

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# Joint targets (m, rad) per team; the home attack rod's slide is beyond its travel: clamped.
TARGETS = {
    Team.HOME: ([0.1, -0.05, 0.02, 0.5], [0.5, -0.3, 0.0, 1.0]),
    Team.AWAY: ([-0.2, 0.1, -0.03, 0.05], [-0.8, 0.4, 0.2, -1.2]),
}
SEND_RATE, HEARTBEAT_RATE = 120.0, 10.0  # Hz of the device's time


def bridge_parameters(speed: float) -> dict:
    """bridge_node's parameters for a device running at `speed` (its seconds per wall second):
    every rate and timeout in the device's time (the timeouts generous: a busy test process
    publishes its targets unevenly). firmware_watchdog is counted by the firmware in its own
    (simulated) time: not scaled."""
    return dict(send_rate=SEND_RATE * speed, publish_rate=20.0 * speed,
                heartbeat_rate=HEARTBEAT_RATE * speed, diagnostics_period=0.5 / speed,
                target_timeout=1.0 / speed, hold_timeout=5.0 / speed,
                reply_timeout=0.5 / speed, reconnect_min=0.05 / speed,
                reconnect_max=0.3 / speed, homing_timeout=30.0 / speed,
                firmware_watchdog=1.0,
                send_on_targets=False)  # the timer alone sends SET_TARGETS


def expected_steps(device: Device) -> list[int]:
    """The 16 axes' step targets (slides of channels 0-7, then spins) bridge_node must reach."""
    hardware = device.hardware()
    channels: dict[int, tuple[int, int]] = {}
    for team, (slide, spin) in TARGETS.items():
        channels.update(hardware.targets_to_steps(team, RodTargets(np.array(slide),
                                                                   np.array(spin))))
    assert sorted(channels) == list(range(CHANNELS))
    return [channels[c][0] for c in range(CHANNELS)] + [channels[c][1] for c in range(CHANNELS)]


def index_edge_near(position: int) -> int:
    """The edge of a spin's index sensor (LOW for the first INDEX_WIDTH steps of each turn)
    nearest to a true position."""
    turn = generated_constant('HW_SPIN_STEPS_PER_TURN')
    width = generated_constant('HW_INDEX_WIDTH')
    base = position - position % turn
    edges = [base + k * turn + e for k in (-1, 0, 1) for e in (0, width - 1)]
    return min(edges, key=lambda edge: abs(edge - position))


def measured_steps(device: Device, joint_state) -> list[int]:
    """/rods/state (the emulator's measured positions) back in steps, per axis."""
    hardware = device.hardware()
    steps = [0] * AXES
    for team in Team:
        offset = int(team) * 2 * ROD_COUNT
        for rod in range(ROD_COUNT):
            calibration = hardware.rod(team, rod)
            steps[calibration.channel] = calibration.slide.to_steps(
                joint_state.position[offset + rod])
            steps[CHANNELS + calibration.channel] = calibration.spin.to_steps(
                joint_state.position[offset + ROD_COUNT + rod])
    return steps


def test_bridge_node_streams_targets_that_every_axis_reaches_within_its_limits(
        device: Device, test_node, ros_node) -> None:
    import rclpy
    from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import JointState

    from foosball_interfaces.msg import RodTargets as RodTargetsMsg

    reliable = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=20,
                          reliability=QoSReliabilityPolicy.RELIABLE)
    states: list = []
    test_node.create_subscription(JointState, '/rods/state', states.append, reliable)
    publishers = {team: test_node.create_publisher(RodTargetsMsg, f'/{team.name.lower()}/'
                                                   'rod_targets', reliable) for team in Team}
    bridge = ros_node('foosball_bridge', 'bridge_node', port=str(device.link),
                      hardware_config=str(device.hardware_config), driven=['all'],
                      **bridge_parameters(device.speed))
    expected = expected_steps(device)

    def publish() -> None:
        for team, (slide, spin) in TARGETS.items():
            msg = RodTargetsMsg(team=int(team))
            msg.slide, msg.spin = slide, spin
            publishers[team].publish(msg)
        rclpy.spin_once(test_node, timeout_sec=0.02)
        assert bridge.poll() is None, bridge.stdout.read()
        assert device.alive(), device.output()

    if isinstance(device, FirmwareDevice):
        def arrived() -> bool:
            return [p - z for p, z in zip(device.positions()[1], device.zero,
                                          strict=True)] == expected

        # Where the firmware counts 0: the true positions when it first reported every
        # channel homed (from its replies in the pin log).
        def homed() -> bool:
            records = device.records()
            for t_ns, frame in uart_frames(records, b'T'):
                if frame.type == MsgType.STATUS:
                    status = Status.decode(frame.payload)
                    if status.homed == ALL and not status.homing:
                        steps = step_events(records)
                        homed = [int(steps[a].position_at(t_ns, device.start[a]))
                                 for a in range(AXES)]
                        # The slides count from their switch at 0; each spin from the edge
                        # of its index that homing stopped a few steps past.
                        device.zero = [0] * CHANNELS + [index_edge_near(p) for p in
                                                        homed[CHANNELS:]]
                        device.homed_ns = t_ns
                        return True
            return False

        wait_until(homed, device.wall(30), step=publish, interval=0.05)
        device.assert_kept_up()  # through the handshake and homing
        stream_from = device.mark_time()
    else:
        def arrived() -> bool:
            return bool(states) and measured_steps(device, states[-1]) == expected

    started = time.monotonic()
    wait_until(arrived, device.wall(30), step=publish, interval=0.05,
               describe=lambda: f'{time.monotonic() - started:.1f} s, expected {expected}')
    # Stays there (the setpoint stream goes on, 0.5 s of the device's time).
    stay_until = time.monotonic() + device.wall(0.5)
    while time.monotonic() < stay_until:
        publish()
    assert arrived()

    if isinstance(device, FirmwareDevice):
        records = device.records()
        steps = step_events(records)
        _, true = device.positions()
        # The pin log's step count agrees with the harness' motor model...
        assert [device.start[a] + steps[a].net for a in range(AXES)] == true
        # ...the simulation kept its --speed all along (else the stream below was denser
        # than a real board's)...
        device.assert_kept_up()
        # ...the targets came as a 120 Hz stream of SET_TARGETS and the heartbeats at 10 Hz,
        # in the firmware's own time...
        sim_ns = int(records['t_ns'][-1])
        received = [(t, f.type) for t, f in uart_frames(records, b'R')
                    if stream_from[1] < t <= sim_ns]
        seconds = (sim_ns - stream_from[1]) * 1e-9
        assert seconds > 0.6, f'a stream of only {seconds:.2f} s'
        for kind, rate, low, high in ((MsgType.SET_TARGETS, SEND_RATE, 0.75, 1.08),
                                      (MsgType.HEARTBEAT, HEARTBEAT_RATE, 0.6, 1.4)):
            seen = sum(1 for _, t in received if t == kind) / seconds
            assert low * rate <= seen <= high * rate, (
                f'{kind.name} at {seen:.1f} Hz of simulated time (asked {rate:g} Hz) over '
                f'{seconds:.2f} s')
        # ...and no axis broke its CONFIGURE'd limits after homing (one step's allowance).
        limits = configured_limits(device)
        failures = []
        for axis in range(AXES):
            limit = axis_limits(limits, axis)
            t, x = sampled_positions(steps[axis], device.start[axis], device.homed_ns,
                                     int(records['t_ns'][-1]))
            report = check_motion_limits(t, x, limit.max_speed, limit.max_acceleration,
                                         tick_s=1 / generated_constant('HW_TICK_HZ'))
            if not report.ok:
                failures.append(f'axis {axis}: {report}')
        assert not failures, '\n'.join(failures)
    bridge.terminate()
    output = bridge.communicate(timeout=20)[0]
    assert 'Traceback' not in output, output
