"""Damaged bags: every tool names the problem and exits non-zero, never with a traceback
(the bags are written here, no ROS processes)."""

from __future__ import annotations

import shutil

import pytest
from bringup_support import run_foosball, write_bag

from foosball_bringup.bag import Bag, BagError, format_info, local_typestore


@pytest.fixture
def good_bag(tmp_path):
    store = local_typestore()
    ball = store.types['foosball_interfaces/msg/BallState']
    game = store.types['foosball_interfaces/msg/GameState']
    header = store.types['std_msgs/msg/Header']
    time = store.types['builtin_interfaces/msg/Time']
    messages = []
    for i in range(400):
        stamp = time(sec=i // 120, nanosec=(i % 120) * 8_333_333)
        messages.append(('/ball', 'foosball_interfaces/msg/BallState', ball(
            header=header(stamp=stamp, frame_id='table'), x=0.001 * i, y=0.34, vx=1.0, vy=0.0,
            visible=True, position_stddev=0.0), 10**18 + i * 8_333_333))
        messages.append(('/game/state', 'foosball_interfaces/msg/GameState', game(
            header=header(stamp=stamp, frame_id='table'), step=i, elapsed=i / 120,
            home_score=0, away_score=0, phase=1, time_limit=120.0, goal_limit=10),
            10**18 + i * 8_333_333 + 1000))
    path = tmp_path / 'good'
    write_bag(path, messages, {'home_agent': 'sb'})
    return path


def damaged_copy(good_bag, tmp_path, name: str):
    path = tmp_path / name
    shutil.copytree(good_bag, path)
    return path, path / 'good.mcap'


def assert_refused(path, words: str, *commands) -> None:
    for command in commands or (('bag', 'info'), ('replay',), ('metrics',)):
        result = run_foosball(*command, str(path))
        assert result.returncode == 1, (command, result.stdout, result.stderr)
        assert words in result.stderr, (command, result.stderr)
        assert 'Traceback' not in result.stderr + result.stdout, result.stderr


def test_a_good_bag_is_described(good_bag):
    with Bag(good_bag) as bag:
        info = bag.info
        assert bag.check() == {'/ball': 400, '/game/state': 400}
    assert info.storage == 'mcap' and info.message_count == 800
    assert info.custom_data == {'home_agent': 'sb'}
    assert info.duration == pytest.approx(399 * 8_333_333e-9 + 1e-6)
    text = format_info(info)
    assert 'foosball_interfaces/msg/BallState' in text and '400 msgs' in text
    result = run_foosball('bag', 'info', str(good_bag), '--check')
    assert result.returncode == 0, result.stderr
    assert '/game/state' in result.stdout and 'all 800 messages decode' in result.stdout


def test_a_truncated_bag_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'truncated')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:
        stream.truncate(size * 2 // 3)
    with pytest.raises(BagError, match='truncated'):
        Bag(path).open()
    assert_refused(path, 'truncated')


def test_a_bag_without_metadata_is_refused(good_bag, tmp_path):
    path, _ = damaged_copy(good_bag, tmp_path, 'no_metadata')
    (path / 'metadata.yaml').unlink()
    assert_refused(path, 'no metadata.yaml; good.mcap is there: the recording did not end '
                         'cleanly')


def test_garbage_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'garbage')
    mcap.write_bytes(b'this is not a bag' * 100)
    assert_refused(path, 'not an MCAP file')
    (path / 'metadata.yaml').write_text('- just\n- a list\n')
    assert_refused(path, 'metadata.yaml is not rosbag2 metadata')
    assert_refused(tmp_path / 'missing', 'no such bag')


def test_corrupted_data_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'corrupted')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:  # scribble over the middle of the data chunk
        stream.seek(size // 3)
        stream.write(b'\xff' * 64)
    assert_refused(path, 'corrupted', ('bag', 'info', '--check'), ('replay', '--check'),
                   ('metrics',))


def test_a_damaged_index_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'index')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:  # scribble over the summary section before the footer
        stream.seek(size - 200)
        stream.write(b'\xff' * 64)
    assert_refused(path, 'damaged')
