"""foosball record writes what ros2 bag play and Foxglove read (checked with rosbags' reader
and with mcap's reader and ROS 2 decoder), and foosball replay republishes it: the same
messages, in the same order, to a second subscriber."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import rclpy
import yaml
from bringup_support import foosball_command, run_foosball
from conftest import next_domain
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from foosball_bag.bag import Bag
from foosball_interfaces.msg import BallState, GameState

pytestmark = pytest.mark.ros

COUNT = 40
STATE = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)
# topic -> (type, publisher QoS); /test/chatter is not a brief topic: found in the graph.
TOPICS = {
    '/ball': (BallState, STATE),
    '/game/state': (GameState, LATCHED),
    '/rods/state': (JointState, STATE),
    '/test/chatter': (String, STATE),
}


@dataclass
class Recording:
    node: object  # the test's rclpy node, in the recording's domain
    bag: Path
    published: dict[str, list]


@pytest.fixture(scope='module')
def recording(tmp_path_factory) -> Iterator[Recording]:
    """One recording for the tests of this module (discovery of a process that joins late
    takes seconds here), in a ROS domain of its own as the ros_domain fixture gives."""
    domain = next_domain()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', str(domain))
        rclpy.init(domain_id=domain)
        node = rclpy.create_node('bringup_bag_test')
        try:
            bag = tmp_path_factory.mktemp('recording') / 'bag'
            yield Recording(node, bag, record_messages(node, bag))
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


def spin_until(node, condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        rclpy.spin_once(node, timeout_sec=0.02)


def make_message(topic: str, i: int):
    if topic == '/ball':
        msg = BallState(x=0.01 * i, y=0.34 - 0.001 * i, vx=1.5, vy=-0.5, visible=i % 3 != 0,
                        position_stddev=0.001 * i)
        msg.header.frame_id = 'table'
    elif topic == '/game/state':
        msg = GameState(step=i, elapsed=i / 120, home_score=i // 20, away_score=1,
                        phase=GameState.PHASE_PLAYING, time_limit=120.0, goal_limit=10)
    elif topic == '/rods/state':
        msg = JointState(name=[f'j{k}' for k in range(16)], position=[0.01 * i] * 16)
    else:
        return String(data=f'message {i}')
    msg.header.stamp.sec = i
    msg.header.stamp.nanosec = 1000 * i
    return msg


def record_messages(node, bag) -> dict[str, list]:
    """Record COUNT messages per topic with `foosball record`, stopped by SIGINT; return what
    was published."""
    recorder = subprocess.Popen([foosball_command(), 'record', '-o', str(bag), '--custom-data',
                                 'purpose=test', *TOPICS], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    publishers = {t: node.create_publisher(cls, t, qos) for t, (cls, qos) in TOPICS.items()}
    spin_until(node, lambda: all(p.get_subscription_count() for p in publishers.values()),
               timeout=30, what='the recorder to subscribe')
    published: dict[str, list] = {t: [] for t in TOPICS}
    for i in range(COUNT):
        for topic, publisher in publishers.items():
            msg = make_message(topic, i)
            publisher.publish(msg)
            published[topic].append(msg)
        time.sleep(0.005)
    for publisher in publishers.values():
        publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        node.destroy_publisher(publisher)
    recorder.send_signal(signal.SIGINT)
    try:
        output = recorder.communicate(timeout=30)[0]
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, output
    assert f'closed: {4 * COUNT} messages' in output, output
    return published


def decoded(raw: dict[str, list[bytes]]) -> dict[str, list]:
    """rclpy's messages of serialized data (bytes compare unequal: CDR padding is not
    initialised by the serializer)."""
    return {t: [deserialize_message(d, TOPICS[t][0]) for d in data] for t, data in raw.items()}


def bag_data(bag) -> dict[str, list[bytes]]:
    from rosbags.rosbag2 import Reader

    raw: dict[str, list[bytes]] = {t: [] for t in TOPICS}
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            raw[connection.topic].append(bytes(data))
    return raw


def test_the_bag_reads_back_with_rosbags_and_mcap(recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    bag, published = recording.bag, recording.published
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['storage_identifier'] == 'mcap' and metadata['message_count'] == 4 * COUNT
    assert metadata['relative_file_paths'] == ['bag.mcap']
    assert metadata['custom_data'] == {'purpose': 'test'}
    latched = next(t for t in metadata['topics_with_message_count']
                   if t['topic_metadata']['name'] == '/game/state')
    assert latched['topic_metadata']['offered_qos_profiles'][0]['durability'] == \
        'transient_local'

    # rosbags, decoding with nothing but the definitions embedded in the bag.
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {'/ball': 'foosball_interfaces/msg/BallState',
                         '/game/state': 'foosball_interfaces/msg/GameState',
                         '/rods/state': 'sensor_msgs/msg/JointState',
                         '/test/chatter': 'std_msgs/msg/String'}
        store = get_typestore(Stores.EMPTY)
        for connection in reader.connections:
            assert connection.msgdef.format.name == 'MSG'
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        raw: dict[str, list[bytes]] = {t: [] for t in TOPICS}
        balls = []
        for connection, _, data in reader.messages():
            raw[connection.topic].append(bytes(data))
            if connection.topic == '/ball':
                balls.append(store.deserialize_cdr(data, connection.msgtype))
    assert decoded(raw) == published  # every message, in order
    assert [b.x for b in balls] == pytest.approx([0.01 * i for i in range(COUNT)])
    assert [b.visible for b in balls] == [i % 3 != 0 for i in range(COUNT)]

    # mcap, as Foxglove reads it: schemas are ros2msg with the definitions embedded.
    with (bag / 'bag.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 4 * COUNT
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            'foosball_interfaces/msg/BallState': 'ros2msg',
            'foosball_interfaces/msg/GameState': 'ros2msg',
            'sensor_msgs/msg/JointState': 'ros2msg', 'std_msgs/msg/String': 'ros2msg'}
        assert all(c.message_encoding == 'cdr' for c in summary.channels.values())
        messages: dict[str, list] = {t: [] for t in TOPICS}
        for _, channel, _, message in reader.iter_decoded_messages():
            messages[channel.topic].append(message)
    assert [g.step for g in messages['/game/state']] == list(range(COUNT))
    assert [g.home_score for g in messages['/game/state']] == [i // 20 for i in range(COUNT)]
    assert [b.position_stddev for b in messages['/ball']] == pytest.approx(
        [0.001 * i for i in range(COUNT)])
    assert messages['/ball'][5].header.stamp.sec == 5
    assert [s.data for s in messages['/test/chatter']] == [f'message {i}' for i in range(COUNT)]

    info = run_foosball('bag', 'info', str(bag))
    assert info.returncode == 0, info.stderr
    assert 'foosball_interfaces/msg/GameState' in info.stdout and f'{COUNT} msgs' in info.stdout


def test_the_recorded_bag_has_crcs_and_the_project_reader_checks_them(recording):
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    bag = recording.bag
    # The mcap library checks every chunk CRC and the data section CRC as it reads ...
    records = list(StreamReader(str(bag / 'bag.mcap'), emit_chunks=True,
                                validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc for c in chunks)
    assert all(r.data_section_crc for r in records if isinstance(r, DataEnd))
    assert all(r.summary_crc for r in records if isinstance(r, Footer))
    # ... and so does the project's reader (and the summary's).
    with Bag(bag) as reader:
        assert reader.info.crcs and reader.info.chunks == len(chunks)
        assert reader.verify() == len(chunks)
    check = run_foosball('bag', 'info', str(bag), '--check')
    assert check.returncode == 0, check.stderr
    assert f'CRCs of {len(chunks)} chunks, the data section and the summary match' in \
        check.stdout


def test_replay_reproduces_the_recorded_messages(recording):
    test_node, bag, published = recording.node, recording.bag, recording.published
    received: dict[str, list[bytes]] = {t: [] for t in TOPICS}
    clocks: list[Clock] = []
    for topic, (cls, _) in TOPICS.items():
        test_node.create_subscription(cls, topic, received[topic].append, ALL, raw=True)
    test_node.create_subscription(Clock, '/clock', clocks.append, 10)
    arrivals: list[float] = []  # the replay's publication times (DDS source timestamps)
    test_node.create_subscription(
        BallState, '/ball', lambda _, info: arrivals.append(info['source_timestamp'] * 1e-9),
        ALL, raw=True)
    # In the recording's domain (not the ros_domain fixture's).
    replay = subprocess.Popen([foosball_command(), 'replay', str(bag), '--rate', '2', '--clock',
                               '50', '--wait-for-subscribers'], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        spin_until(test_node, lambda: replay.poll() is not None, timeout=60, what='the replay')
        spin_until(test_node, lambda: all(len(received[t]) >= COUNT for t in TOPICS),
                   timeout=10, what='the replayed messages')
    finally:
        if replay.poll() is None:
            replay.kill()
    output = replay.stdout.read()
    assert replay.returncode == 0, output
    assert f'replayed {4 * COUNT} messages' in output
    assert received == bag_data(bag)  # count, order and content: the bag's bytes as they are
    assert decoded(received) == published
    assert clocks, 'no /clock published'
    with_clock = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks]
    assert with_clock == sorted(with_clock) and with_clock[0] > 1e9  # the bag's time
    # The original timing at twice the speed: the replay publishes no message before its
    # time (its DDS source timestamps span at least the recorded span / 2). Later is what a
    # busy machine does, so there is no upper bound.
    with Bag(bag) as recorded:
        ball_times = [t for c, t, _ in recorded.messages(['/ball'])]
    expected = (ball_times[-1] - ball_times[0]) * 1e-9 / 2
    assert arrivals[-1] - arrivals[0] >= 0.9 * expected - 0.002, (arrivals, expected)

    only_ball = run_foosball('replay', str(bag), '--topics', '/ball', '/nope')
    assert only_ball.returncode == 1 and 'no topic /nope in the bag' in only_ball.stderr
