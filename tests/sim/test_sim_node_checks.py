"""sim_node's checks: targets only for the step they answer (others dropped, counted on
/diagnostics, never moving a rod), realtime overruns counted, and the start held back until
every `wait_for` participant is on the graph (or a clear error and exit code 1)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from conftest import spin_until
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from foosball_core.table import ROD_COUNT
from foosball_interfaces.msg import BallState, GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg
from foosball_sim.sim_node import Participant, parse_wait_for

pytestmark = pytest.mark.ros

ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
TARGETS = QoSProfile(depth=5, reliability=QoSReliabilityPolicy.RELIABLE)
FAR = [0.1, 0.1, 0.1, 0.1]  # slides the dropped targets ask for


class Graph:
    """The test's view of sim_node: game states, rod states, diagnostics; publishes home
    targets."""

    def __init__(self, node) -> None:
        self.games: list[GameState] = []
        self.rods: list[JointState] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.levels: dict[str, int] = {}
        node.create_subscription(GameState, '/game/state', self.games.append, LATCHED)
        node.create_subscription(JointState, '/rods/state', self.rods.append, ALL)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.home = node.create_publisher(RodTargetsMsg, '/home/rod_targets', TARGETS)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            self.levels[status.name] = status.level[0]

    def value(self, status: str, key: str, default: str = '') -> str:
        return self.diagnostics.get(status, {}).get(key, default)

    def count(self, status: str, key: str) -> int:
        return int(self.value(status, key, '0'))

    def step(self) -> int:
        return self.games[-1].step if self.games else -1

    def send_home(self, step: int, slide=(0.0, 0.0, 0.0, 0.0)) -> None:
        msg = RodTargetsMsg(team=RodTargetsMsg.HOME, step=step)
        msg.slide = list(slide)
        self.home.publish(msg)

    def home_slides(self) -> np.ndarray:
        """(n, 4) home slide positions of every /rods/state received."""
        return np.array([list(m.position[:ROD_COUNT]) for m in self.rods])


def rods_step(msg: JointState) -> int:
    """The step of a /rods/state message, from its stamp (sim time, 120 steps per second)."""
    return round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) * 120)


def dropped(graph: Graph, kind: str) -> int:
    return graph.count('sim_node: targets', f'home dropped {kind} step')


def finish(process) -> str:
    process.terminate()
    return process.communicate(timeout=30)[0]


def test_wait_for_entries_parse():
    assert parse_wait_for(['a subscribes /x /y', 'b publishes /z', '']) == [
        Participant('a', False, '/x'), Participant('a', False, '/y'),
        Participant('b', True, '/z')]
    assert parse_wait_for('a subscribes /x; b publishes /z') == [
        Participant('a', False, '/x'), Participant('b', True, '/z')]
    assert parse_wait_for([]) == []
    assert str(Participant('recorder', False, '/ball')) == 'recorder subscribed to /ball'
    with pytest.raises(ValueError, match='NODE subscribes TOPIC'):
        parse_wait_for(['a listens /x'])


def test_lockstep_drops_targets_for_another_step_and_they_move_no_rod(test_node, ros_node):
    graph = Graph(test_node)
    # Only home is waited for; it is left silent after step 0, so every later step is taken
    # at the lockstep deadline with home's last valid targets (the centre).
    sim = ros_node('foosball_sim', 'sim_node', mode='lockstep', active_teams=['home'],
                   lockstep_timeout=0.2, diagnostics_period=0.1, time_limit=60.0)
    spin_until(test_node, lambda: graph.games and graph.home.get_subscription_count() > 0,
               timeout=30, processes=(sim,))
    graph.send_home(0)  # step 0 answered: the game steps at once
    spin_until(test_node, lambda: graph.step() >= 1, timeout=30, processes=(sim,))
    current = graph.step()
    graph.send_home(current + 10**9, FAR)  # from the future
    graph.send_home(0, FAR)  # from the past
    spin_until(test_node, lambda: dropped(graph, 'future') and dropped(graph, 'past'),
               timeout=30, processes=(sim,))
    assert dropped(graph, 'future') == 1 and dropped(graph, 'past') == 1
    # Home then misses deadlines: the game steps, with the centre, never with FAR.
    after = graph.step()
    spin_until(test_node, lambda: graph.rods and rods_step(graph.rods[-1]) >= after + 3,
               timeout=30, processes=(sim,))
    assert np.array_equal(graph.home_slides(), np.zeros((len(graph.rods), ROD_COUNT)))
    assert graph.count('sim_node: targets', 'home lockstep timeouts') >= 1
    assert graph.count('sim_node: targets', 'last timeout step') >= 1
    assert graph.value('sim_node: targets', 'last timeout teams') == 'home'
    output = finish(sim)
    assert f'dropped home targets for step {current + 10**9} (future)' in output, output
    assert 'dropped home targets for step 0 (past)' in output, output
    assert 'the game waits for step' in output


def test_realtime_drops_future_and_stale_targets(test_node, ros_node):
    graph = Graph(test_node)
    sim = ros_node('foosball_sim', 'sim_node', mode='realtime', diagnostics_period=0.1,
                   time_limit=60.0)
    spin_until(test_node, lambda: graph.step() >= 2 and graph.home.get_subscription_count() > 0,
               timeout=30, processes=(sim,))
    current = graph.step()
    graph.send_home(current)  # applied: home's newest targets answer `current`
    graph.send_home(current + 10**9, FAR)  # a step not published yet
    graph.send_home(current - 1, FAR)  # older than the targets applied
    spin_until(test_node, lambda: dropped(graph, 'future') and dropped(graph, 'past'),
               timeout=30, processes=(sim,))
    assert dropped(graph, 'future') == 1 and dropped(graph, 'past') == 1
    after = graph.step()
    spin_until(test_node, lambda: graph.rods and rods_step(graph.rods[-1]) >= after + 10,
               timeout=30, processes=(sim,))
    assert np.array_equal(graph.home_slides(), np.zeros((len(graph.rods), ROD_COUNT)))
    output = finish(sim)
    assert f'dropped home targets for step {current - 1} (past)' in output, output
    assert f'targets of step {current} were applied already' in output, output


def test_realtime_overruns_are_counted_and_published(test_node, ros_node):
    graph = Graph(test_node)
    # 10,000 x real time: a period of 0.83 us, which no step can keep, so every step overruns.
    sim = ros_node('foosball_sim', 'sim_node', mode='realtime', real_time_factor=10000.0,
                   diagnostics_period=0.2, time_limit=100000.0)
    spin_until(test_node, lambda: graph.count('sim_node: loop', 'overruns') > 0,
               timeout=30, processes=(sim,))
    assert graph.levels['sim_node: loop'] == 1  # WARN
    assert float(graph.value('sim_node: loop', 'expected rate Hz')) == pytest.approx(1.2e6)
    assert graph.count('sim_node: loop', 'missed periods') >= graph.count('sim_node: loop',
                                                                          'overruns')
    assert float(graph.value('sim_node: loop', 'rate Hz')) > 0.0
    output = finish(sim)
    assert 'the realtime loop overran' in output, output


def test_lockstep_publishes_steps_and_no_overruns(test_node, ros_node):
    graph = Graph(test_node)
    sim = ros_node('foosball_sim', 'sim_node', mode='lockstep', diagnostics_period=0.1)
    spin_until(test_node, lambda: 'sim_node: loop' in graph.diagnostics, timeout=30,
               processes=(sim,))
    assert graph.value('sim_node: loop', 'expected rate Hz') == 'n/a'
    assert graph.value('sim_node: loop', 'overruns') == '0'
    assert graph.value('sim_node: targets', 'home dropped future step') == '0'
    finish(sim)


def test_the_game_waits_for_every_participant(test_node, ros_node):
    graph = Graph(test_node)
    sim = ros_node('foosball_sim', 'sim_node', mode='lockstep', active_teams=['home'],
                   diagnostics_period=0.1,
                   wait_for=['fake_agent subscribes /ball /rods/state /game/state',
                             'fake_agent publishes /home/rod_targets'])
    executor = SingleThreadedExecutor()
    executor.add_node(test_node)

    def spin(condition, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert sim.poll() is None, sim.stdout.read()
            assert time.monotonic() < deadline, 'timed out'
            executor.spin_once(timeout_sec=0.05)

    spin(lambda: 'sim_node: targets' in graph.diagnostics)
    # Half the participant: subscribed, not publishing. The game must not start.
    agent = rclpy.create_node('fake_agent')
    executor.add_node(agent)
    balls: list[BallState] = []
    agent.create_subscription(BallState, '/ball', balls.append, ALL)
    agent.create_subscription(JointState, '/rods/state', lambda msg: None, ALL)
    agent.create_subscription(GameState, '/game/state', lambda msg: None, LATCHED)
    waiting: list[str] = []
    agent_seen = time.monotonic()
    while len(waiting) < 5:  # five diagnostics (0.5 s) after the subscriptions exist
        spin(lambda: graph.diagnostics.get('sim_node: targets') is not None)
        waiting.append(graph.value('sim_node: targets', 'started'))
        graph.diagnostics.clear()
    assert waiting == ['False'] * 5 and not graph.games and not balls, (
        waiting, time.monotonic() - agent_seen)
    # The rest of it: the first state is step 0, and answering it takes the game on.
    targets = agent.create_publisher(RodTargetsMsg, '/home/rod_targets', TARGETS)
    spin(lambda: graph.games and balls)
    assert graph.games[0].step == 0
    spin(lambda: targets.get_subscription_count() > 0)
    msg = RodTargetsMsg(team=RodTargetsMsg.HOME, step=0)
    targets.publish(msg)
    spin(lambda: graph.step() >= 1)
    spin(lambda: graph.value('sim_node: targets', 'started') == 'True')
    executor.remove_node(agent)
    agent.destroy_node()
    output = finish(sim)
    assert 'every participant is on the graph after' in output, output


def test_a_missing_participant_ends_the_node_with_a_clear_error(ros_node):
    sim = ros_node('foosball_sim', 'sim_node', mode='lockstep', startup_timeout=1.0,
                   wait_for=['recorder subscribes /ball /home/rod_targets'])
    output = sim.communicate(timeout=60)[0]
    assert sim.returncode == 1, output
    assert ('startup_timeout: after 1 s still missing (wait_for): recorder subscribed to '
            '/ball; recorder subscribed to /home/rod_targets') in output, output
    assert 'every participant is on the graph' not in output
