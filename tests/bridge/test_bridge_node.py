"""bridge_node as a real process, driving the microcontroller emulator over a real pty.

The emulator runs as a subprocess (`python -m foosball_bridge.emulator`, what `foosball
mcu-emulator` runs) owning the pty's master side and logging every command it receives as JSON
lines; bridge_node opens the slave device through a symlink, as it would /dev/ttyACM0.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from foosball_bridge.calibration import load_hardware
from foosball_core.table import ROD_COUNT, Team, config_dir
from foosball_core.types import RodTargets
from foosball_interfaces.msg import RodTargets as RodTargetsMsg

pytestmark = pytest.mark.ros

RELIABLE = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=20,
                      reliability=QoSReliabilityPolicy.RELIABLE)
SLIDE = [0.1, -0.05, 0.02, 0.5]  # the attack rod's 0.5 m is beyond its travel: clamped
SPIN = [0.5, -0.3, 0.0, 1.0]
# Short timeouts and modest rates: the machine is shared and has two cores.
FAST = dict(send_rate=50.0, publish_rate=20.0, heartbeat_rate=10.0, diagnostics_period=0.2,
            target_timeout=0.4, hold_timeout=0.4, reply_timeout=0.3, reconnect_min=0.05,
            reconnect_max=0.3, firmware_watchdog=1.0)


@pytest.fixture
def test_node(ros_domain):
    rclpy.init(domain_id=ros_domain)
    node = rclpy.create_node('bridge_node_test')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


class Emulator:
    def __init__(self, node_process, tmp_path: Path, *options: str) -> None:
        self.link = tmp_path / 'tty'
        self.log = tmp_path / 'emulator.jsonl'
        self.process = node_process([
            sys.executable, '-m', 'foosball_bridge.emulator', '--link', str(self.link),
            '--log', str(self.log), '--quiet', '--homing-time', '0.2', '--seed', '3', *options])
        wait(lambda: self.link.exists(), 20, processes=[self.process])

    def events(self, kind: str | None = None) -> list[dict]:
        if not self.log.exists():
            return []
        events = [json.loads(line) for line in self.log.read_text().splitlines() if line]
        return [e for e in events if kind is None or e['event'] == kind]

    def latest_targets(self, after: float = -1.0) -> dict[int, tuple[int, int]]:
        latest = {}
        for event in self.events('targets'):
            if event['t'] > after:
                latest.update({int(c): tuple(v) for c, v in event['targets'].items()})
        return latest

    def signal(self, signum: int) -> None:
        os.kill(self.process.pid, signum)


class Graph:
    """The test's view of the topics: publishes away targets, collects state and diagnostics."""

    def __init__(self, node) -> None:
        self.node = node
        self.rods: list[JointState] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.levels: dict[str, int] = {}
        node.create_subscription(JointState, '/rods/state', self.rods.append, RELIABLE)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.away = node.create_publisher(RodTargetsMsg, '/away/rod_targets', RELIABLE)
        self.home = node.create_publisher(RodTargetsMsg, '/home/rod_targets', RELIABLE)
        self.publishing = True

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            self.levels[status.name] = status.level[0]

    def link(self, key: str) -> str:
        return self.diagnostics.get('bridge_node: link', {}).get(key, '')

    def motors(self, key: str) -> str:
        return self.diagnostics.get('bridge_node: motors', {}).get(key, '')

    def spin(self, seconds: float = 0.02) -> None:
        if self.publishing:
            msg = RodTargetsMsg(team=RodTargetsMsg.AWAY)
            msg.slide, msg.spin = SLIDE, SPIN
            self.away.publish(msg)
        rclpy.spin_once(self.node, timeout_sec=seconds)


def wait(condition, timeout: float, graph: Graph | None = None, processes=()) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        for process in processes:
            assert process.poll() is None, process.stdout.read()
        assert time.monotonic() < deadline, 'timed out'
        if graph is not None:
            graph.spin()
        else:
            time.sleep(0.02)


def expected_steps() -> dict[int, tuple[int, int]]:
    hardware = load_hardware().with_driven(['away'])
    return hardware.targets_to_steps(Team.AWAY, RodTargets(np.array(SLIDE), np.array(SPIN)))


def at_targets(state: JointState) -> bool:
    """The away rods at the (clamped) targets, to a step; the home rods centred."""
    away = np.array(state.position[2 * ROD_COUNT:])
    return (np.allclose(away[:ROD_COUNT], [0.1, -0.05, 0.02, 0.1275], atol=1e-4)
            and np.allclose(away[ROD_COUNT:], SPIN, atol=2e-3)
            and np.allclose(state.position[:2 * ROD_COUNT], 0.0))


def start_bridge(ros_node, emulator: Emulator, **parameters):
    return ros_node('foosball_bridge', 'bridge_node', port=str(emulator.link),
                    driven=['away'], **{**FAST, **parameters})


def test_targets_arrive_as_steps_and_stale_targets_disable_the_motors(
        test_node, ros_node, node_process, tmp_path):
    emulator = Emulator(node_process, tmp_path, '--positions')
    graph = Graph(test_node)
    bridge = start_bridge(ros_node, emulator)
    running = [bridge, emulator.process]
    expected = expected_steps()
    assert expected[4] == (4650, -255)  # 6650 - 20000 * 0.1; -509.3 * 0.5, by hand
    # Bad targets in between the good ones are rejected, never applied.
    nan = RodTargetsMsg(team=RodTargetsMsg.AWAY)
    nan.slide = [float('nan'), 0.0, 0.0, 0.0]
    inf = RodTargetsMsg(team=RodTargetsMsg.AWAY)
    inf.spin = [float('inf'), 0.0, 0.0, 0.0]
    wrong_team = RodTargetsMsg(team=RodTargetsMsg.HOME)

    def spin_with_garbage() -> None:
        for msg in (nan, inf, wrong_team):
            graph.away.publish(msg)
        graph.spin()

    deadline = time.monotonic() + 60
    while emulator.latest_targets() != expected:
        assert time.monotonic() < deadline, (emulator.latest_targets(), expected)
        for process in running:
            assert process.poll() is None, process.stdout.read()
        spin_with_garbage()
    # Only the driven channels are homed (a HOME not acknowledged in time, on a loaded
    # machine, is sent again: the same channels).
    assert {e['mask'] for e in emulator.events('home')} == {0xF0}
    assert emulator.events('enable')[-1]['mask'] == 0xF0
    configured = {e['channel']: e['slide'] for e in emulator.events('configure')}
    assert sorted(configured) == [4, 5, 6, 7] and configured[4][:2] == [100, 13200]

    # /rods/state: 16 joints, the away rods where the emulator's encoders say once they
    # stopped moving (the motor model follows the setpoints with a lag).
    wait(lambda: graph.rods and at_targets(graph.rods[-1]), 20, graph, running)
    state = graph.rods[-1]
    assert len(state.name) == 16 and state.name[8] == 'away_goalkeeper_slide'
    np.testing.assert_allclose(state.position[:2 * ROD_COUNT], 0.0)  # home: not driven
    wait(lambda: graph.motors('positions') == 'measured', 10, graph, running)
    assert graph.link('state') == 'up' and graph.motors('away state') == 'active'

    # The agent stops: the rods hold, then the motors are disabled.
    graph.publishing = False
    stopped = time.monotonic()
    wait(lambda: emulator.events('enable')[-1]['mask'] == 0, 20, graph, running)
    assert time.monotonic() - stopped >= 0.7  # target_timeout + hold_timeout
    wait(lambda: graph.motors('away state') == 'disabled', 10, graph, running)
    # And targets again resume.
    graph.publishing = True
    wait(lambda: emulator.events('enable')[-1]['mask'] == 0xF0, 20, graph, running)

    bridge.send_signal(signal.SIGTERM)
    output = bridge.communicate(timeout=20)[0]
    assert bridge.returncode == 0, output
    assert emulator.events('estop'), 'no emergency stop at shutdown'
    assert 'motors stopped (emergency stop acknowledged)' in output
    assert 'rejected away targets' in output and 'non-finite' in output
    assert 'arrived on the away topic' in output
    assert 'away targets clamped' in output
    assert 'Traceback' not in output


def test_a_vanished_or_silent_device_is_reported_and_reconnected(
        test_node, ros_node, node_process, tmp_path):
    emulator = Emulator(node_process, tmp_path, '--reappear-after', '0.3')
    graph = Graph(test_node)
    bridge = start_bridge(ros_node, emulator)
    running = [bridge, emulator.process]
    wait(lambda: graph.motors('away state') == 'active' and emulator.latest_targets(),
         60, graph, running)

    # Unplugged: EIO on the pty; the device comes back as a rebooted microcontroller.
    emulator.signal(signal.SIGUSR2)
    wait(lambda: graph.link('state') not in ('', 'up'), 20, graph, running)
    assert graph.levels['bridge_node: link'] == 2
    wait(lambda: graph.link('state') == 'up' and int(graph.link('connects')) == 2,
         60, graph, running)
    reopened = emulator.events('open')[-1]['t']
    # Set up again from scratch: limits, homing, enabling, then the targets flow again.
    wait(lambda: emulator.latest_targets(after=reopened) == expected_steps(), 20, graph,
         running)
    assert any(e['t'] > reopened for e in emulator.events('home'))  # homed again
    assert int(graph.link('disconnects')) == 1

    # Silent: the pty stays, nothing answers; the bridge notices, retries and resumes.
    emulator.signal(signal.SIGUSR1)
    wait(lambda: graph.link('state') not in ('', 'up'), 20, graph, running)
    assert 'answer' in graph.link('last error')  # stopped answering / no answer to HELLO
    time.sleep(0.5)
    emulator.signal(signal.SIGUSR1)
    wait(lambda: graph.link('state') == 'up' and int(graph.link('connects')) >= 3,
         20, graph, running)
    unmuted = emulator.events('unmute')[-1]['t']
    wait(lambda: emulator.latest_targets(after=unmuted) or any(
        e['t'] > unmuted for e in emulator.events('enable')), 20, graph, running)
    assert not any(e['t'] > unmuted for e in emulator.events('home'))  # still homed
    assert bridge.poll() is None
    bridge.send_signal(signal.SIGINT)
    output = bridge.communicate(timeout=20)[0]
    assert 'lost' in output and 'reconnecting' in output
    assert 'Traceback' not in output


def test_corrupted_frames_are_counted_and_do_not_crash(test_node, ros_node, node_process,
                                                       tmp_path):
    emulator = Emulator(node_process, tmp_path, '--corrupt', '0.15', '--drop', '0.05')
    graph = Graph(test_node)
    # The driven rods from a hardware file this time, not from the `driven` parameter.
    raw = yaml.safe_load((config_dir() / 'hardware.yaml').read_text())
    raw['driven'] = ['away']
    hardware = tmp_path / 'hardware.yaml'
    hardware.write_text(yaml.safe_dump(raw))
    bridge = ros_node('foosball_bridge', 'bridge_node', port=str(emulator.link),
                      hardware_config=str(hardware), **FAST)
    running = [bridge, emulator.process]
    wait(lambda: emulator.latest_targets() == expected_steps(), 60, graph, running)
    wait(lambda: int(graph.link('crc errors') or 0) > 5
         and int(graph.link('device crc errors') or 0) > 5, 30, graph, running)
    assert int(graph.link('reply timeouts')) > 0
    # Without encoders, /rods/state is the commanded estimate: at the (clamped) targets.
    wait(lambda: graph.motors('positions') == 'commanded', 10, graph, running)
    wait(lambda: at_targets(graph.rods[-1]), 10, graph, running)
    assert graph.motors('internal errors') == '0'
    assert bridge.poll() is None
    bridge.terminate()
    output = bridge.communicate(timeout=20)[0]
    assert 'Traceback' not in output


def test_send_loop_overruns_are_counted_on_diagnostics(test_node, ros_node, tmp_path):
    # 100 kHz: a period of 10 us, which no tick can keep (no device needed: the link stays
    # down and the loop still ticks), so the loop overruns.
    graph = Graph(test_node)
    graph.publishing = False
    bridge = ros_node('foosball_bridge', 'bridge_node', port=str(tmp_path / 'no-device'),
                      driven=['away'], **{**FAST, 'send_rate': 100000.0})

    def loop(key: str) -> str:
        return graph.diagnostics.get('bridge_node: loop', {}).get(key, '')

    wait(lambda: int(loop('overruns') or 0) > 0, 30, graph, [bridge])
    assert graph.levels['bridge_node: loop'] == 1  # WARN
    assert float(loop('expected rate Hz')) == 100000.0
    assert 'bridge_node: link' in graph.diagnostics  # the existing statuses are still there
    bridge.terminate()
    output = bridge.communicate(timeout=20)[0]
    assert 'the send loop overran' in output and 'Traceback' not in output, output
