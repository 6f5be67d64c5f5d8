"""The topic table (foosball_core.topics) and the node runner (foosball_core.node_runner)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
    qos_profile_sensor_data,
)

from foosball_core import topics
from foosball_core.node_runner import MessageTypeError, message_class, qos_profile
from foosball_core.table import Team

RELIABLE = QoSReliabilityPolicy.RELIABLE
# The profiles the nodes defined for themselves before the table (agent_node's targets: 10).
STATE = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=100, reliability=RELIABLE)
TARGETS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=5, reliability=RELIABLE)
LATCHED = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10, reliability=RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
CLOCK = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1, reliability=RELIABLE)


def test_the_brief_topics_in_order_with_their_types():
    assert [(name, topic.type) for name, topic in topics.BRIEF_TOPICS.items()] == [
        ('/ball', 'foosball_interfaces/msg/BallState'),
        ('/ball/truth', 'foosball_interfaces/msg/BallState'),
        ('/rods/state', 'sensor_msgs/msg/JointState'),
        ('/home/rod_targets', 'foosball_interfaces/msg/RodTargets'),
        ('/away/rod_targets', 'foosball_interfaces/msg/RodTargets'),
        ('/game/state', 'foosball_interfaces/msg/GameState'),
        ('/camera/image_raw', 'sensor_msgs/msg/Image'),
        ('/camera/camera_info', 'sensor_msgs/msg/CameraInfo'),
        ('/clock', 'rosgraph_msgs/msg/Clock'),
    ]
    assert set(topics.TOPICS) == {*topics.BRIEF_TOPICS, '/diagnostics', '/table/state',
                                  '/camera/image_raw/compressed', '/table/markers',
                                  '/table/view'}
    # /table/view is a viewer feed: recording it would make sim_node publish it all game.
    from foosball_bag.bag import RECORDED_TOPICS

    assert set(RECORDED_TOPICS) == set(topics.TOPICS) - {'/table/view'}
    with pytest.raises(TypeError):
        topics.BRIEF_TOPICS['/x'] = topics.BALL  # type: ignore[index]


@pytest.mark.parametrize(('topic', 'profile'), [
    (topics.BALL, STATE), (topics.BALL_TRUTH, STATE), (topics.RODS_STATE, STATE),
    (topics.HOME_ROD_TARGETS, TARGETS), (topics.AWAY_ROD_TARGETS, TARGETS),
    (topics.GAME_STATE, LATCHED), (topics.CLOCK, CLOCK),
    (topics.CAMERA_IMAGE, qos_profile_sensor_data), (topics.CAMERA_INFO, qos_profile_sensor_data),
    (topics.DIAGNOSTICS, QoSProfile(depth=10)),
])
def test_qos_profile_is_the_one_the_nodes_used(topic, profile):
    assert qos_profile(topic) == profile
    assert qos_profile(topic.qos) == profile


def test_qos_profile_overrides():
    only_newest = qos_profile(topics.CAMERA_IMAGE, depth=1)
    assert only_newest.depth == 1 and only_newest.reliability == QoSReliabilityPolicy.BEST_EFFORT
    everything = qos_profile(topics.GAME_STATE, keep_all=True)
    assert everything.history == QoSHistoryPolicy.KEEP_ALL
    assert everything.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL


def test_rod_targets_topic_per_team():
    assert topics.rod_targets_topic(Team.HOME).name == '/home/rod_targets'
    assert topics.rod_targets_topic(Team.AWAY) is topics.AWAY_ROD_TARGETS


def test_message_class_of_every_topic():
    for topic in topics.TOPICS.values():
        cls = message_class(topic)
        assert cls is message_class(topic.type)
        assert cls.__name__ == topic.type.rsplit('/', 1)[1]
    with pytest.raises(MessageTypeError, match='no_such_pkg/msg/Nothing is not installed'):
        message_class('no_such_pkg/msg/Nothing')
    with pytest.raises(MessageTypeError, match='sensor_msgs/msg/Nothing'):
        message_class('sensor_msgs/msg/Nothing')


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=60)


def test_the_topic_table_loads_without_rclpy():
    result = run_python("""
        import sys
        import foosball_core.topics
        assert 'rclpy' not in sys.modules, 'foosball_core.topics loaded rclpy'
    """)
    assert result.returncode == 0, result.stderr


def test_run_node_spins_tears_down_and_tells_errors_from_shutdown(ros_domain):
    # A subprocess: run_node installs signal handlers, which must not touch pytest's.
    result = run_python("""
        import rclpy
        from foosball_core.node_runner import FoosballNode, run_node, spin_until

        events = []

        class Quiet(FoosballNode):
            WARN_PERIOD = 60.0

            def __init__(self):
                super().__init__('runner_test')
                self.declare_parameter('answer', 42)
                events.append(('param', self._param('answer')))
                self.done = False
                self.create_timer(0.01, self.finish)

            def finish(self):
                self.done = True

            def destroy_node(self):
                events.append('destroy')
                super().destroy_node()

        # spin_until: ends once done, after lingering.
        run_node(Quiet, spin=spin_until(lambda node: node.done, linger=0.2),
                 before_destroy=lambda node: events.append('before'))
        assert events == [('param', 42), 'before', 'destroy'], events
        assert not rclpy.ok()

        # Throttled warnings: one per key and period.
        rclpy.init()
        node = Quiet()
        node._warn('k', 'first')
        assert node._throttle.admit('k') is None
        node.destroy_node()
        rclpy.shutdown()

        # Ctrl-C ends quietly.
        def interrupted(node):
            raise KeyboardInterrupt
        run_node(Quiet, spin=interrupted)

        # A real error (no shutdown signal) is raised, after the teardown.
        def broken(node):
            raise ValueError('broken')
        events.clear()
        try:
            run_node(Quiet, spin=broken)
        except ValueError:
            assert events[-1] == 'destroy' and not rclpy.ok()
        else:
            raise AssertionError('the error was swallowed')
        print('ok')
    """)
    assert result.returncode == 0 and 'ok' in result.stdout, result.stdout + result.stderr
