"""recorder_node: records topics into a rosbag2 bag with MCAP storage, as `ros2 bag record`.

Parameters:
  output       bag directory; '' makes rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory
  topics       topics to record (a list, or one string of names separated by spaces or
               commas); empty: every topic of the topic table (foosball_core.topics:
               the design brief's /ball, /ball/truth, /rods/state, /home/rod_targets,
               /away/rod_targets, /game/state, /camera/image_raw, /camera/camera_info,
               /clock; /diagnostics (lockstep timeouts, overruns), /table/state,
               /camera/image_raw/compressed and viewer_node's /table/markers; not
               /table/view, a viewer feed)
  all_topics   also record every other topic that appears (not /rosout, /parameter_events)
  custom_data  KEY=VALUE strings stored in metadata.yaml's custom_data (e.g. the agents)
  max_bag_size      bytes: start the next file once the open one holds this much (0: never)
  max_bag_duration  seconds: start the next file before a message more than this after the
                    open file's first (0: never). As rosbag2's: the files are NAME_0.mcap,
                    NAME_1.mcap ... (NAME.mcap when not splitting), each complete, all listed
                    in metadata.yaml, which is also rewritten at each split

Messages are taken serialized (raw CDR) and written as they arrived, stamped with the time
of arrival. The topic table's topics are subscribed to at once with the QoS their publishers offer
(reliable, keep all: a lockstep game is recorded completely); other topics once they appear
in the graph, with QoS matching their publishers. Each publisher matched (DDS-level) is logged
(`matched 2 publishers on /home/rod_targets`), and so is the first message of each topic
(`recording /ball [foosball_interfaces/msg/BallState]`).

Crash safety (bag_storage): messages go into chunks closed every 0.25 s (of arrival time; a
timer closes an idle one) or 1 MiB, each written whole and fsync'ed with its CRC, so a
recorder killed with SIGKILL loses the last 0.25 s at most, plus what it had not yet taken
from DDS; `foosball bag recover DIR` then rebuilds the summary and metadata.yaml. On Ctrl-C
or SIGTERM the messages already delivered are written, then the bag is closed (summary,
metadata.yaml).

Disk space: at start a warning when the bag's file system has under LOW_SPACE_BYTES (1 GiB,
about 79 min of a match) free, or under one max_bag_size. A chunk is written only once the
free space holds it; a hidden reserve file keeps the room for the file's summary and
metadata.yaml. When the disk is full the recorder closes the bag (readable as it is), logs
one error line (the file system, the bag, what it holds, what was not written) and exits 1.
"""

from __future__ import annotations

import datetime
import signal
import sys
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from foosball_bag.bag import (
    HIDDEN_TOPICS,
    RECORDED_TOPICS,
    BagError,
    local_typestore,
    message_definition,
)
from foosball_bag.bag_storage import (
    DiskFullError,
    SplitLimits,
    bag_writer,
    format_size,
    free_bytes,
    mount_point,
)
from foosball_core.config import parse_key_values
from foosball_core.node_runner import LeanExecutor, MessageTypeError, message_class, qos_profile
from foosball_core.topics import TOPICS, QosSpec, Topic

DISCOVERY_PERIOD = 0.5  # seconds between looks at the graph for topics not yet subscribed
# Seconds at most to write what is queued once asked to stop: within the launcher's SIGINT
# timeout (5 s), so that a recorder that lagged under load still writes the game's end.
DRAIN_LIMIT = 4.0
# The recorder closes its chunks more often than the file format's default: what a SIGKILL
# loses is the open chunk plus what DDS delivered but a loaded recorder had not yet taken.
RECORDER_CHUNK_PERIOD_NS = 250_000_000
ADAPTED_DEPTH = 100  # queue of a topic outside the table whose publishers are not all reliable
# Below this much free space on the bag's file system the recorder warns at start (or below
# one file of max_bag_size): about 79 min of a match at MATCH_BYTES_PER_MINUTE.
LOW_SPACE_BYTES = 1 << 30
# A match's bag per minute of game at 120 Hz, camera images not recorded (measured: a 3 s
# lockstep game, every default topic, 664 KiB, 1.8 KiB a step).
MATCH_BYTES_PER_MINUTE = 13 << 20
FLUSH_PERIOD = 0.1  # seconds between looks at the open chunk (closed once CHUNK_PERIOD old)


def low_space_warning(output: Path, limits: SplitLimits) -> str:
    """The start-up warning when the bag's file system has little room (LOW_SPACE_BYTES, or
    less than one file of max_bag_size); '' when it has enough."""
    free = free_bytes(output)
    low = max(LOW_SPACE_BYTES, limits.max_bag_size)
    if free >= low:
        return ''
    minutes = free / MATCH_BYTES_PER_MINUTE
    return (f'low disk space: {format_size(free)} free on the file system at '
            f'{mount_point(output)} (under {format_size(low)}): about {minutes:.1f} min of a '
            f'match at {format_size(MATCH_BYTES_PER_MINUTE)}/min; recording stops with an '
            'error when it is full')


def disk_full_line(writer, mount: Path, torn: str | None) -> str:
    """The one line that says the disk is full, where, and what the bag holds."""
    written = [f for f in writer.files if f.message_count]
    duration = (max(f.end_ns for f in written) - min(f.start_ns for f in written)) * 1e-9 \
        if written else 0.0
    names = ', '.join(f.name for f in writer.files) or 'no file'
    line = (f'disk full: the file system at {mount} ({format_size(free_bytes(mount))} free) '
            f'has no room for more of bag {writer.path}: recording stopped; the bag holds '
            f'{writer.message_count} messages, {duration:.3f} s, in {names} (closed, readable)')
    if writer.lost:
        line += f'; {writer.lost} messages received were not written'
    if torn:
        line += (f'; {torn} could not be finished (`foosball bag recover {writer.path}` '
                 'rebuilds what it holds)')
    return line


def default_output() -> str:
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def topic_list(value) -> list[str]:
    """A list parameter, or one string of names separated by spaces or commas."""
    if value is None:
        return []
    if isinstance(value, str):
        value = value.replace(',', ' ').split()
    return [str(v).strip() for v in value if str(v).strip()]


def subscription_qos(topic: Topic) -> QoSProfile:
    """QoS compatible with the publishers of a table topic; of a reliable one, keep all."""
    return qos_profile(topic, keep_all=topic.qos.reliable)


def adapted_qos(profiles: list[QoSProfile]) -> QoSProfile:
    """As ros2 bag: reliable (and keep all) if every publisher is, transient local if every
    publisher is; otherwise best effort, keep the last ADAPTED_DEPTH."""
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE
                                      for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                     for p in profiles)
    return qos_profile(QosSpec(reliable=reliable, transient_local=latched, depth=ADAPTED_DEPTH),
                       keep_all=reliable)


def bag_qos(profile: QoSProfile):
    """rclpy QoS as rosbags records it in offered_qos_profiles."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def duration(value) -> QosTime:
        ns = value.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def member(enum, value, fallback):
        try:
            return enum(int(value))
        except ValueError:
            return fallback

    return Qos(
        history=member(QosHistory, profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=member(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        durability=member(QosDurability, profile.durability, QosDurability.UNKNOWN),
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=member(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class RecorderNode(Node):
    """Subscribes raw to the chosen topics and writes every message into an MCAP bag."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        dynamic = ParameterDescriptor(dynamic_typing=True)
        self.declare_parameter('output', '')
        self.declare_parameter('topics', '', dynamic)
        self.declare_parameter('all_topics', False)
        self.declare_parameter('custom_data', '', dynamic)
        self.declare_parameter('max_bag_size', 0)
        self.declare_parameter('max_bag_duration', 0.0, dynamic)

        self.output = Path(self.get_parameter('output').value or default_output())
        requested = topic_list(self.get_parameter('topics').value)
        self.wanted = requested or list(RECORDED_TOPICS)
        self.all_topics = bool(self.get_parameter('all_topics').value)
        self._open = False
        self._types: dict[str, str] = {}
        self._profiles: dict[str, QoSProfile] = {}
        self._connections: dict = {}
        self.counts: dict[str, int] = {}  # messages received, per topic
        self.total = 0
        self.unwritten = 0  # received after the disk was full
        # Subscribe first, before the slower set-up below: from here on, DDS keeps every
        # message of the reliable topics for us until we spin.
        for topic in self.wanted:
            if topic in TOPICS:
                known = TOPICS[topic]
                self._subscribe(topic, known.type, subscription_qos(known))
        self.create_timer(DISCOVERY_PERIOD, self._discover)
        self.create_timer(FLUSH_PERIOD, self._flush_due)

        from rosbags.rosbag2 import WriterError

        self.store = local_typestore()
        try:
            limits = SplitLimits(int(self.get_parameter('max_bag_size').value or 0),
                                 float(self.get_parameter('max_bag_duration').value or 0))
            custom_data = parse_key_values(
                topic_list(self.get_parameter('custom_data').value), read_value=str.strip,
                invalid=lambda item: f'parameter custom_data: {item!r} is not KEY=VALUE')
        except (TypeError, ValueError) as error:  # ConfigError is a ValueError
            raise ValueError(f'cannot record: {error}') from None
        self.disk_full: str | None = None  # the error line, once the disk was full
        self.writer = bag_writer(self.output, chunk_period_ns=RECORDER_CHUNK_PERIOD_NS,
                                 limits=limits)
        for key, value in custom_data:
            self.writer.set_custom_data(key, value)
        try:  # last: nothing below can fail and leave a bag without metadata.yaml
            self.writer.open()
        except WriterError as error:
            raise ValueError(f'cannot record: {error}') from None
        except DiskFullError as error:
            self._open = True
            self._on_disk_full(error, log=False)
            raise ValueError(self.disk_full) from None
        self._open = True
        split = []
        if limits.max_bag_size:
            split.append(f'{format_size(limits.max_bag_size)}')
        if limits.max_bag_duration:
            split.append(f'{limits.max_bag_duration:g} s')
        self.get_logger().info(f'recording to {self.output}: {" ".join(self.wanted)}'
                               + (' and every other topic' if self.all_topics else '')
                               + (f' (a new file every {" or ".join(split)})' if split else ''))
        low = low_space_warning(self.output, limits)
        if low:
            self.get_logger().warning(low)

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        events = SubscriptionEventCallbacks(
            matched=lambda info, topic=topic: self._on_matched(topic, info))
        self.create_subscription(message_class(msgtype), topic,
                                 lambda data, topic=topic: self._on_message(topic, data),
                                 qos, raw=True, event_callbacks=events)
        self._types[topic] = msgtype
        self._profiles[topic] = qos

    def _on_matched(self, topic: str, info) -> None:
        """Log each publisher matched (DDS-level): from then on its messages reach us."""
        if info.current_count_change > 0:
            count = info.current_count
            self.get_logger().info(f'matched {count} publisher{"s" if count != 1 else ""} '
                                   f'on {topic}')

    def _discover(self) -> None:
        """Subscribe to wanted topics (or, with all_topics, any topic) once they appear."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._types:
                continue
            if topic not in self.wanted and not (self.all_topics
                                                 and topic not in HIDDEN_TOPICS):
                continue
            msgtype = types[0]
            if len(types) > 1:
                self.get_logger().warning(f'{topic} has several types {types}: recording '
                                          f'{msgtype}')
            try:
                self._subscribe(topic, msgtype, adapted_qos(
                    [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]))
            except (BagError, MessageTypeError) as error:
                self._types[topic] = msgtype  # do not try again
                self.get_logger().error(f'not recording {topic}: {error}')
                continue
            self.get_logger().info(f'subscribed to {topic} [{msgtype}]')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.total += 1
        if not self._open:
            self.unwritten += 1  # the disk was full: the bag is closed
            return
        stamp = time.time_ns()
        connection = self._connections.get(topic)
        try:
            if connection is None:
                connection = self._add_connection(topic)
            self.writer.write(connection, stamp, data)
        except DiskFullError as error:
            self._on_disk_full(error)

    def _on_disk_full(self, error: DiskFullError, log: bool = True) -> None:
        """Close what the disk still takes, then say once, in one line, what the bag holds;
        the node then stops (main exits 1)."""
        torn = error.torn
        self._open = False
        try:
            self.writer.close()
        except DiskFullError as closing:
            torn = torn or closing.torn
        self.disk_full = disk_full_line(self.writer, error.mount, torn)
        if log:
            self.get_logger().error(self.disk_full)

    def _add_connection(self, topic: str):
        """The bag's connection of a topic, made at its first message, with the QoS its
        publishers offer (as `ros2 bag record` stores them for `ros2 bag play`)."""
        msgtype = self._types[topic]
        msgdef, digest = message_definition(self.store, msgtype)
        offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        profiles = [bag_qos(p) for p in offered] or [bag_qos(self._profiles[topic])]
        connection = self.writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest,
                                                offered_qos_profiles=profiles)
        self._connections[topic] = connection
        self.get_logger().info(f'recording {topic} [{msgtype}]')
        return connection

    def _flush_due(self) -> None:
        """Close the open chunk once it is CHUNK_PERIOD old, even while no message comes."""
        if self._open:
            try:
                self.writer.flush_due(time.time_ns())
            except DiskFullError as error:
                self._on_disk_full(error)

    def close(self) -> None:
        """Finish the bag: index, summary, metadata.yaml. Safe to call twice."""
        if not self._open:
            return
        self._open = False
        try:
            self.writer.close()
        except DiskFullError as error:
            self._open = True
            self._on_disk_full(error)
            return
        total = sum(self.counts.values())
        summary = ', '.join(f'{t} {n}' for t, n in sorted(self.counts.items())) or 'nothing'
        files = self.writer.files
        where = f' in {len(files)} files' if len(files) > 1 else ''
        self.get_logger().info(f'bag {self.output} closed: {total} messages{where} ({summary})')


class StopRequest:
    """SIGINT and SIGTERM ask the recording to end at the next spin. rclpy's own handlers are
    not used: they would shut the context down at once, and the messages DDS has already
    delivered to us could no longer be taken and written."""

    def __init__(self) -> None:
        self.signum: int | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum, _frame) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None


def record(node: RecorderNode, stop: StopRequest, duration: float | None = None) -> None:
    """Spin until a stop request (or `duration` seconds), then write what is still queued.

    A LeanExecutor takes the messages: a lockstep game publishes thousands a second, more than
    rclpy's stock executor hands over on a busy core."""
    executor = LeanExecutor(context=node.context)
    executor.add_node(node)
    try:
        end = None if duration is None else time.monotonic() + duration
        while not stop and rclpy.ok() and (end is None or time.monotonic() < end) \
                and not node.disk_full:
            executor.spin_once(timeout_sec=0.1)
        if node.disk_full:
            return
        deadline = time.monotonic() + DRAIN_LIMIT
        idle = 0
        while rclpy.ok() and idle < 2 and time.monotonic() < deadline:
            before = node.total
            executor.spin_once(timeout_sec=0.05)
            idle = idle + 1 if node.total == before else 0
        if idle < 2:
            node.get_logger().warning(
                f'stopped writing after {DRAIN_LIMIT:g} s with messages still arriving: the '
                'bag may lack the last ones')
    finally:
        executor.remove_node(node)


def ignore_signals() -> None:
    """While the bag is closed, a second Ctrl-C or SIGTERM must not cut it short."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)


def main(args=None) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    node = None
    failed = False
    try:
        node = RecorderNode()
        record(node, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:  # cannot record (the bag exists, the disk is full): one line
        print(f'[recorder_node] error: {error}', file=sys.stderr, flush=True)
        failed = True
    except Exception:
        if rclpy.ok():
            raise  # a real error; otherwise a callback raced the shutdown signal
    finally:
        if node is not None:
            ignore_signals()
            node.close()
            failed = failed or bool(node.disk_full)
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        sys.exit(1)


if __name__ == '__main__':
    main()
