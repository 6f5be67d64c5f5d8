"""bridge_node sends fresh targets at once (a tick brought forward keeps the motion limits) and,
with echo_commands, says when the command for each answer left: ~/commands."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from test_bridge_node import RELIABLE, Emulator, start_bridge

from foosball_core.joints import JointController
from foosball_interfaces.msg import RodTargets as RodTargetsMsg


def test_a_shortened_step_keeps_the_speed_and_acceleration_limits():
    controller = JointController(np.array([2.0]), np.array([1000.0]), 1.0 / 120.0)
    for dt in (None, 0.004, 0.001):
        position, velocity = np.zeros(1), np.zeros(1)
        controller.step(position, velocity, np.array([1.0]), dt)
        seconds = controller.dt if dt is None else dt
        assert 0.0 < position[0] <= 1000.0 * seconds ** 2 + 1e-12  # from rest: accel-limited
        for _ in range(200):
            controller.step(position, velocity, np.array([1.0]), dt)
            assert velocity[0] <= 2.0 + 1e-9


@pytest.mark.ros
def test_commands_echo_the_targets_each_frame_carried(test_node, ros_node, node_process,
                                                      tmp_path):
    emulator = Emulator(node_process, tmp_path, '--positions')
    echoes: list[RodTargetsMsg] = []
    test_node.create_subscription(RodTargetsMsg, '/bridge_node/commands', echoes.append,
                                  RELIABLE)
    targets = test_node.create_publisher(RodTargetsMsg, '/away/rod_targets', RELIABLE)
    bridge = start_bridge(ros_node, emulator, echo_commands=True)
    published: dict[int, float] = {}  # step -> wall time it was published
    step = 0
    deadline = time.monotonic() + 60
    while len(echoes) < 20:
        assert time.monotonic() < deadline, f'{len(echoes)} commands echoed'
        for process in (bridge, emulator.process):
            assert process.poll() is None, process.stdout.read()
        step += 1
        msg = RodTargetsMsg(team=RodTargetsMsg.AWAY, step=step)
        msg.slide = [0.1 * np.sin(step / 10), 0.0, 0.0, 0.0]
        published[step] = time.time()
        targets.publish(msg)
        end = time.monotonic() + 0.02
        while time.monotonic() < end:
            rclpy.spin_once(test_node, timeout_sec=0.005)
    steps = [echo.step for echo in echoes]
    assert steps == sorted(set(steps)) and set(steps) <= set(published)
    for echo in echoes:
        assert echo.team == RodTargetsMsg.AWAY
        written = echo.header.stamp.sec + echo.header.stamp.nanosec * 1e-9
        assert published[echo.step] <= written <= time.time()  # left after it came
        assert echo.slide[0] == pytest.approx(0.1 * np.sin(echo.step / 10))
    assert emulator.events('targets'), 'no SET_TARGETS frame reached the emulator'
    bridge.terminate()
    output = bridge.communicate(timeout=20)[0]
    assert 'Traceback' not in output, output
