"""Bags split into files as rosbag2 splits them (max_bag_size, max_bag_duration): NAME_0.mcap,
NAME_1.mcap ... listed in metadata.yaml's relative_file_paths and files, each file complete
on its own, and read as one bag by rosbags' Reader (independent of this project), by
foosball_bag.bag.Bag (with its CRC checks and the per-step check) and by recover. Every
message is counted against what the test itself handed to the writer: each once, in order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from foosball_bag.bag import Bag, format_info, local_typestore, message_definition
from foosball_bag.bag_recover import recover
from foosball_bag.bag_storage import SplitLimits, bag_writer, read_index

START_NS = 1_700_000_000 * 10**9
STEP_NS = 10_000_000  # 100 Hz of bag time


def write_numbered(path: Path, count: int, limits: SplitLimits, close: bool = True):
    """`count` std_msgs/String messages 'message <i>' on /test/numbered, one every STEP_NS;
    returns the (unclosed, if not `close`) writer and what was handed to it."""
    store = local_typestore()
    msgtype = 'std_msgs/msg/String'
    msgdef, digest = message_definition(store, msgtype)
    string = store.types[msgtype]
    writer = bag_writer(path, limits=limits, fsync=False)
    writer.set_custom_data('purpose', 'split test')
    writer.open()
    connection = writer.add_connection('/test/numbered', msgtype, msgdef=msgdef, rihs01=digest)
    sent = []
    for i in range(count):
        text = f'message {i} ' + 'x' * 200
        writer.write(connection, START_NS + i * STEP_NS,
                     store.serialize_cdr(string(data=text), msgtype))
        sent.append(text)
    if close:
        writer.close()
    return writer, sent


def rosbags_texts(path: Path) -> list[str]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        stamps = []
        texts = []
        for connection, stamp, data in reader.messages():
            stamps.append(stamp)
            texts.append(store.deserialize_cdr(data, connection.msgtype).data)
    assert stamps == sorted(stamps)
    return texts


def project_texts(path: Path) -> list[str]:
    with Bag(path) as bag:
        bag.check()
        return [msg.data for _, _, msg in bag.decoded(['/test/numbered'])]


@pytest.mark.parametrize('limits, files', [
    (SplitLimits(max_bag_duration=1.0), 5),  # 4.99 s of messages: a file per second
    (SplitLimits(max_bag_size=40_000), None),
])
def test_a_split_bag_lists_its_files_as_rosbag2_and_reads_as_one_bag(tmp_path, limits, files):
    bag = tmp_path / 'match'
    _, sent = write_numbered(bag, 500, limits)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = info['relative_file_paths']
    assert len(names) > 1 and (files is None or len(names) == files)
    assert names == [f'match_{i}.mcap' for i in range(len(names))]
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(names)
    assert [f['path'] for f in info['files']] == names
    assert sum(f['message_count'] for f in info['files']) == len(sent) == info['message_count']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['custom_data'] == {'purpose': 'split test'}
    for entry in info['files']:  # each file is complete on its own: footer, summary, CRCs
        index = read_index(bag / entry['path'])
        assert index.crcs and index.chunks
        assert entry['starting_time']['nanoseconds_since_epoch'] == index.chunks[0].start_ns
    if limits.max_bag_size:
        sizes = [(bag / name).stat().st_size for name in names]
        assert all(size < limits.max_bag_size + 20_000 for size in sizes), sizes
    else:
        spans = [f['duration']['nanoseconds'] for f in info['files']]
        assert all(span <= 1e9 for span in spans), spans
    assert rosbags_texts(bag) == sent
    assert project_texts(bag) == sent
    with Bag(bag) as reader:
        assert reader.info.message_count == len(sent)
        assert [n for n, _ in reader.info.files] == names
        assert f'match_{len(names) - 1}.mcap' in format_info(reader.info)


def test_an_unsplit_bag_keeps_one_file_named_after_the_bag(tmp_path):
    bag = tmp_path / 'run'
    write_numbered(bag, 50, SplitLimits())
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run.mcap']


def write_game(path: Path, steps: int, skip_ball: int | None = None) -> int:
    """The state messages sim_node publishes for steps 0..`steps` (a 120 Hz game), in a bag
    split every 0.5 s of bag time; without the /ball of step `skip_ball`. Returns the files."""
    store = local_typestore()
    types = {'/clock': 'rosgraph_msgs/msg/Clock',
             '/game/state': 'foosball_interfaces/msg/GameState',
             '/ball': 'foosball_interfaces/msg/BallState',
             '/rods/state': 'sensor_msgs/msg/JointState'}
    writer = bag_writer(path, limits=SplitLimits(max_bag_duration=0.5), fsync=False)
    writer.open()
    connections = {}
    for topic, msgtype in types.items():
        msgdef, digest = message_definition(store, msgtype)
        connections[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest)
    time_type = store.types['builtin_interfaces/msg/Time']
    header_type = store.types['std_msgs/msg/Header']
    for step in range(steps + 1):
        stamp = time_type(sec=step // 120, nanosec=(step % 120) * 1_000_000_000 // 120)
        header = header_type(stamp=stamp, frame_id='table')
        messages = {
            '/clock': store.types[types['/clock']](clock=stamp),
            '/game/state': store.types[types['/game/state']](
                header=header, step=step, elapsed=step / 120, home_score=0, away_score=0,
                phase=1, time_limit=steps / 120, goal_limit=10),
            '/ball': store.types[types['/ball']](
                header=header, x=0.6, y=0.34, vx=0.0, vy=0.0, visible=True,
                position_stddev=0.0),
            '/rods/state': store.types[types['/rods/state']](
                header=header, name=[], position=np.zeros(0), velocity=np.zeros(0),
                effort=np.zeros(0)),
        }
        bag_ns = START_NS + step * 8_333_333
        for topic, msg in messages.items():
            if topic == '/ball' and step == skip_ball:
                continue
            writer.write(connections[topic], bag_ns, store.serialize_cdr(msg, types[topic]))
    writer.close()
    return len(writer.files)


def test_the_per_step_check_reads_a_split_bag_as_one_game(tmp_path):
    assert write_game(tmp_path / 'game', 240) == 4  # 2 s of bag time, a file per 0.5 s
    with Bag(tmp_path / 'game') as bag:
        bag.check()
        (game,) = bag.steps(lockstep=False)
    assert game.ok, game.summary()
    assert (game.first_step, game.last_step) == (0, 240)
    # One /ball missing in the third file: found there, and only that step.
    write_game(tmp_path / 'gap', 240, skip_ball=150)
    with Bag(tmp_path / 'gap') as bag:
        (game,) = bag.steps(lockstep=False)
    assert not game.ok
    assert game.missing['/ball'] == [150], game.summary()


def test_a_dead_recorder_leaves_its_closed_files_readable_and_recover_adds_the_last(tmp_path):
    bag = tmp_path / 'dead'
    writer, sent = write_numbered(bag, 500, SplitLimits(max_bag_duration=1.0), close=False)
    writer.storage.flush()  # what a recorder had written when it was killed
    writer.storage.abort()  # no footer, no summary
    closed = sum(f.message_count for f in writer.files)
    assert len(writer.files) == 4 and 0 < closed < len(sent)
    # Without recover: metadata.yaml (written at each split) lists the closed files.
    assert project_texts(bag) == sent[:closed]
    assert rosbags_texts(bag) == sent[:closed]
    with Bag(bag) as reader:
        assert reader.info.unlisted == ['dead_4.mcap']
        assert 'Not in the bag:    dead_4.mcap' in format_info(reader.info)
    report = recover(bag)
    assert report.messages == len(sent) and not report.dropped
    assert 'dead_4.mcap: rebuilt (summary, index, CRCs)' in report.files
    assert not any('dead_0.mcap' in item for item in report.files)  # whole: untouched
    assert not (bag / '.foosball.reserve').exists()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [f'dead_{i}.mcap' for i in range(5)]
    assert info['custom_data'] == {'purpose': 'split test'}
    assert project_texts(bag) == sent
    assert rosbags_texts(bag) == sent
    again = recover(bag)
    assert not again.changed
