"""viewer_node: the running game, live, in Foxglove (WebSocket) and RViz (/table/markers).

Parameters:
  host           address the Foxglove WebSocket server binds to (default 127.0.0.1)
  port           its port (default 8765; 0 picks a free one, logged)
  allow_remote   bind to a non-loopback host (default false: such a host is refused)
  rate           scene updates per second of wall time (default 30)
  forward_topics offer every ROS topic of the graph to Foxglove clients as it is (CDR with
                 its ros2msg schema) (default true)
  trail          seconds of ball path the scene shows (default 1.5)
  niceness       the viewer's scheduling niceness (default 10: it yields the CPU to the game
                 and the agents, whose latency matters; 0 leaves it as started)

Foxglove: open ws://HOST:PORT; the scene is /table/scene (foxglove.SceneUpdate), and every
topic of the graph is there under its own name. ROS: /table/markers
(visualization_msgs/MarkerArray, frame `table`) carries the same scene, so RViz shows it and a
recorded bag replays it.

Cost: the viewer reads nothing while nobody looks. It subscribes to the game's state only
while a Foxglove client subscribes to the scene or anyone subscribes to /table/markers, and
to a forwarded topic only while a client subscribes to it. With a simulator the state is
sim_node's /table/view: the newest step, at most `view_rate` times a second of wall time
(sim_node's parameter), with the agents' decision times, so however fast a lockstep game
runs the viewer adds no reader to its per-step messages. Without one (the real table, a
replay) it reads /ball, /rods/state, /game/state and the targets. These subscriptions keep
only the newest message (best effort, depth 1) on a node no executor waits on: the render
timer takes and decodes them at most `rate` times a second, with no callback per message.
"""

from __future__ import annotations

import contextlib
import os
import time

import foxglove
from foxglove.channels import SceneUpdateChannel
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from foosball_bag.bag import HIDDEN_TOPICS, local_typestore, message_definition
from foosball_core.addresses import is_loopback
from foosball_core.node_runner import (
    FoosballNode,
    NodeExitError,
    message_class,
    qos_profile,
    run_node,
)
from foosball_core.table import load_table
from foosball_core.topics import (
    AWAY_ROD_TARGETS,
    BALL,
    BALL_TRUTH,
    DIAGNOSTICS,
    GAME_STATE,
    HOME_ROD_TARGETS,
    RODS_STATE,
    TABLE_MARKERS,
    TABLE_VIEW,
    VIEW_LATCHED_QOS,
    VIEW_QOS,
)
from foosball_viewer.scene import SNAPSHOT_TOPICS, SnapshotReader, TableScene
from foosball_viewer.scene_messages import SCENE_CHANNEL, MarkerArrayBuilder, scene_update

INTEREST_PERIOD = 0.25  # s between looks at who watches (clients, marker subscribers, graph)
TRACKER_STATUS = 'tracker_node: frames'  # the tracker's /diagnostics status the scene shows


def _never_called(_message) -> None:
    """The callback of a polled subscription (its node is in no executor)."""


def lower_priority(niceness: int) -> None:
    """Every thread of this process (DDS's included) to at least `niceness`. On Linux nice is
    per thread, and threads started later inherit it from the thread that starts them."""
    for thread in os.listdir('/proc/self/task'):
        thread_id = int(thread)
        if os.getpriority(os.PRIO_PROCESS, thread_id) < niceness:
            os.setpriority(os.PRIO_PROCESS, thread_id, niceness)


def restore_priority(niceness: int) -> None:
    """Every thread of this process back to `niceness` where the system allows it (root, or
    an RLIMIT_NICE that permits; otherwise they stay lowered): the shutdown of a lowered
    viewer on a busy machine took over 5 s, ten times as long as at the normal priority."""
    with contextlib.suppress(OSError):
        for thread in os.listdir('/proc/self/task'):
            with contextlib.suppress(OSError):  # a thread gone, or no permission
                os.setpriority(os.PRIO_PROCESS, int(thread), niceness)


def latest_qos(latched: bool = False) -> QoSProfile:
    """The newest message only, never holding a publisher up (best effort; latched topics
    reliable and transient local, to get their current value at once)."""
    return qos_profile(VIEW_LATCHED_QOS if latched else VIEW_QOS)


class ViewerNode(FoosballNode):
    """Serves the scene and the graph's topics to Foxglove; publishes /table/markers."""

    def __init__(self) -> None:
        super().__init__('viewer_node')
        self.declare_parameter('host', '127.0.0.1')
        self.declare_parameter('port', 8765)
        self.declare_parameter('allow_remote', False)
        self.declare_parameter('rate', 30.0)
        self.declare_parameter('forward_topics', True)
        self.declare_parameter('trail', 1.5)
        self.declare_parameter('niceness', 10)

        host = str(self._param('host'))
        if not is_loopback(host) and not self._param('allow_remote'):
            self.get_logger().error(
                f'refusing to serve on {host!r}: not a loopback address. The viewer shows '
                'the game to anyone who can reach the port; set allow_remote:=true to bind '
                'there on purpose.')
            raise NodeExitError(2)
        niceness = int(self._param('niceness'))
        if niceness > 0:
            try:
                lower_priority(niceness)
            except OSError as error:  # no /proc (not Linux): run at the normal priority
                self.get_logger().warning(f'cannot lower the viewer\'s priority: {error}')
        rate = float(self._param('rate'))
        if not rate > 0:
            self.get_logger().error(f'rate must be > 0 updates per second, not {rate}')
            raise NodeExitError(2)

        self.table = load_table()
        self.scene = TableScene(self.table, float(self._param('trail')))
        self.markers = MarkerArrayBuilder()
        self.snapshots = SnapshotReader(self.table)
        self._classes = {topic.name: message_class(topic) for topic in SNAPSHOT_TOPICS}
        self.foxglove_context = foxglove.Context()
        self.scene_channel = SceneUpdateChannel(SCENE_CHANNEL, context=self.foxglove_context)
        try:
            self.server = foxglove.start_server(name='foosball', host=host,
                                                port=int(self._param('port')),
                                                context=self.foxglove_context)
        except Exception as error:  # the port taken, an address not of this machine
            self.get_logger().error(f'cannot serve Foxglove on {host}:{self._param("port")}: '
                                    f'{error}')
            raise NodeExitError(1) from None
        self.get_logger().info(f'Foxglove: open ws://{host}:{self.server.port} '
                               f'(scene {SCENE_CHANNEL}); RViz: {TABLE_MARKERS.name}')

        self.marker_pub = self.create_publisher(message_class(TABLE_MARKERS),
                                                TABLE_MARKERS.name, qos_profile(TABLE_MARKERS))
        self._latest: dict[str, bytes] = {}  # topic -> newest raw message (the scene's inputs)
        self._tracker: str | None = None
        self._state_subscriptions: list = []  # on _inputs_node, taken by _render
        self._inputs_node: Node | None = None
        self._diagnostics_subscription = None
        self._state_source: str | None = None  # 'view', 'camera_view', 'topics' or None
        self._forwarded: dict[str, tuple] = {}  # topic -> (foxglove channel, message class)
        self._forward_subscriptions: dict[str, object] = {}  # topic -> raw subscription
        self._store = local_typestore() if self._param('forward_topics') else None

        steady = Clock(clock_type=ClockType.STEADY_TIME)  # wall time, also under use_sim_time
        self.create_timer(INTEREST_PERIOD, self._look_at_interest, clock=steady)
        self.create_timer(1.0 / rate, self._render, clock=steady)

    # --- who watches -------------------------------------------------------------------------

    def _scene_wanted(self) -> bool:
        return self.scene_channel.has_sinks() or self.marker_pub.get_subscription_count() > 0

    def _look_at_interest(self) -> None:
        """Subscribe to what someone watches, unsubscribe from what nobody does."""
        source = None
        if self._scene_wanted():
            source = 'topics'
            if self.count_publishers(TABLE_VIEW.name):  # a simulator: its feed for viewers
                source = 'camera_view' if self.count_publishers(BALL_TRUTH.name) else 'view'
        if source != self._state_source:
            self._unsubscribe_state()
            if source is not None:
                self._subscribe_state(source)
        if self._store is not None:
            self._forward_topics()

    def _subscribe_state(self, source: str) -> None:
        """The scene's inputs: raw subscriptions that keep only the newest message, on a node
        of their own that no executor waits on. DDS keeps each one's newest message and the
        render timer takes it: no callback per message, however fast the game runs."""
        inputs = {'view': [TABLE_VIEW],
                  'camera_view': [TABLE_VIEW, BALL],  # the tracker's ball beside the truth
                  'topics': [BALL, RODS_STATE, GAME_STATE, BALL_TRUTH, HOME_ROD_TARGETS,
                             AWAY_ROD_TARGETS]}[source]
        if self._inputs_node is None:
            self._inputs_node = Node(f'{self.get_name()}_inputs', context=self.context)
        for topic in inputs:
            self._state_subscriptions.append(self._inputs_node.create_subscription(
                message_class(topic), topic.name, _never_called,
                latest_qos(latched=topic is GAME_STATE), raw=True))
        self._diagnostics_subscription = self.create_subscription(
            message_class(DIAGNOSTICS), DIAGNOSTICS.name, self._on_diagnostics,
            qos_profile(DIAGNOSTICS))
        self._state_source = source

    def _unsubscribe_state(self) -> None:
        for subscription in self._state_subscriptions:
            self._inputs_node.destroy_subscription(subscription)
        if self._diagnostics_subscription is not None:
            self.destroy_subscription(self._diagnostics_subscription)
            self._diagnostics_subscription = None
        self._state_subscriptions = []
        self._state_source = None
        self._latest.clear()

    def _take_latest(self) -> None:
        """The newest message of each input that has one (at most one is kept: depth 1)."""
        for subscription in self._state_subscriptions:
            newest = None
            while (taken := subscription.handle.take_message(subscription.msg_type,
                                                              True)) is not None:
                newest = taken[0]
            if newest is not None:
                self._latest[subscription.topic_name] = newest

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == TRACKER_STATUS:
                self._tracker = status.message

    def _forward_topics(self) -> None:
        """Offer each graph topic to Foxglove; subscribe while a client subscribes to it."""
        for topic, types in self.get_topic_names_and_types():
            if topic in HIDDEN_TOPICS or topic in self._forwarded or not types:
                continue
            try:
                msgdef, _ = message_definition(self._store, types[0])
                cls = message_class(types[0])
            except Exception as error:  # a type this machine lacks, a broken definition
                self._warn(('forward', topic), f'cannot offer {topic} to Foxglove: {error}')
                self._forwarded[topic] = (None, None)
                continue
            channel = foxglove.Channel(
                topic, message_encoding='cdr', context=self.foxglove_context,
                schema=foxglove.Schema(name=types[0], encoding='ros2msg',
                                       data=msgdef.encode()))
            self._forwarded[topic] = (channel, cls)
        for topic, (channel, cls) in list(self._forwarded.items()):
            if channel is None:
                continue
            subscription = self._forward_subscriptions.get(topic)
            if channel.has_sinks() and subscription is None:
                latched = topic == GAME_STATE.name
                self._forward_subscriptions[topic] = self.create_subscription(
                    cls, topic, self._forwarder(channel), latest_qos(latched), raw=True)
            elif not channel.has_sinks() and subscription is not None:
                self.destroy_subscription(subscription)
                del self._forward_subscriptions[topic]

    def _forwarder(self, channel):
        def forward(data: bytes) -> None:
            channel.log(bytes(data), log_time=time.time_ns())
        return forward

    # --- the scene -----------------------------------------------------------------------

    def _render(self) -> None:
        """The newest inputs as one scene, to Foxglove and /table/markers, if anyone looks."""
        self._take_latest()
        if not self._latest:
            return
        try:
            latest = {topic: deserialize_message(data, self._classes[topic])
                      for topic, data in list(self._latest.items())}
            snapshot = self.snapshots.snapshot(latest, self._tracker)
        except Exception as error:  # a malformed message must not stop the viewer
            self._warn(('decode', type(error).__name__), f'cannot read the game state: {error}')
            return
        if snapshot is None:
            return
        scene = self.scene.scene(snapshot)
        if self.scene_channel.has_sinks():
            # Log times are arrival (wall) times for every channel, as for the forwarded
            # topics; the scene's own stamps are the state's (simulated) time.
            self.scene_channel.log(scene_update(scene), log_time=time.time_ns())
        if self.marker_pub.get_subscription_count() > 0:
            self.marker_pub.publish(self.markers.marker_array(scene))

    def destroy_node(self) -> None:
        self.server.stop()
        if self._inputs_node is not None:
            self._inputs_node.destroy_node()
        super().destroy_node()


def main(args=None) -> None:
    # The teardown and the interpreter's exit at the priority the viewer started with, also
    # when the signal came while it was still starting: lowered, on a busy machine, they
    # outlasted the launcher's 5 s before SIGTERM (4-7 s measured; 0.6 s at nice 0).
    started = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        run_node(ViewerNode, args=args, before_destroy=lambda _node: restore_priority(started))
    finally:
        restore_priority(started)


if __name__ == '__main__':
    main()
