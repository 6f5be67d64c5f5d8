"""The real recorder_node on a file system that fills: a warning at start (little space), then,
when the disk is full, one error line naming the file system, the bag and what it holds, no
traceback, exit code 1, and a bag readable as it is (no recover), holding the first K
messages the test published, each once and in order, K as the line says. With splitting
(max_bag_size) every file is complete. The file system is a 2 MiB tmpfs (or a loop-mounted
ext4 image); the test is skipped, saying why, where neither can be mounted."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from std_msgs.msg import String

from foosball_bag.bag import Bag

pytestmark = pytest.mark.ros

TOPIC = '/test/filler'
PAYLOAD = 'y' * 20_000  # 2 MiB hold about 100 of these


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=False)


@pytest.fixture
def tiny_fs(tmp_path) -> Path:
    """A 2 MiB file system of its own, unmounted afterwards."""
    mount = tmp_path / 'fs'
    mount.mkdir()
    tried = _run('mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount))
    if tried.returncode != 0:
        image = tmp_path / 'fs.img'
        with image.open('wb') as stream:
            stream.truncate(3 << 20)
        made = _run('mkfs.ext4', '-q', '-F', str(image)) if shutil.which('mkfs.ext4') else None
        looped = _run('mount', '-o', 'loop', str(image), str(mount)) if made and \
            made.returncode == 0 else None
        if looped is None or looped.returncode != 0:
            pytest.skip('cannot mount a small file system here: tmpfs: '
                        f'{tried.stderr.strip()}; loop image: '
                        f'{(looped or made).stderr.strip() if (looped or made) else "no mkfs"}')
    yield mount
    _run('umount', '-l', str(mount))


def fill_the_disk(test_node, recorder, limit_s: float = 90.0) -> tuple[list[str], str]:
    """Publish numbered messages until the recorder ends; (what was published, its output)."""
    qos = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)
    publisher = test_node.create_publisher(String, TOPIC, qos)
    deadline = time.monotonic() + 60
    while publisher.get_subscription_count() == 0:
        assert recorder.poll() is None, recorder.stdout.read()
        assert time.monotonic() < deadline, 'the recorder did not subscribe'
        rclpy.spin_once(test_node, timeout_sec=0.05)
    published = []
    deadline = time.monotonic() + limit_s
    while recorder.poll() is None:
        assert time.monotonic() < deadline, 'the recorder did not stop on the full disk'
        text = f'{len(published):06d} {PAYLOAD}'
        publisher.publish(String(data=text))
        published.append(text)
        rclpy.spin_once(test_node, timeout_sec=0.01)
    output = recorder.stdout.read()
    test_node.destroy_publisher(publisher)
    return published, output


def rosbags_texts(bag: Path) -> list[str]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        return [store.deserialize_cdr(data, connection.msgtype).data
                for connection, _, data in reader.messages()]


@pytest.mark.parametrize('max_bag_size', [0, 400_000])
def test_a_full_disk_closes_the_bag_with_one_error_line(test_node, ros_node, tiny_fs,
                                                        max_bag_size):
    bag = tiny_fs / 'match'
    recorder = ros_node('foosball_bag', 'recorder_node', output=str(bag), topics=[TOPIC],
                        max_bag_size=max_bag_size)
    published, output = fill_the_disk(test_node, recorder)
    assert recorder.returncode == 1, output
    assert 'Traceback' not in output, output
    assert re.search(rf'low disk space: .* free on the file system at {tiny_fs}', output), output
    errors = [line for line in output.splitlines() if 'disk full' in line]
    assert len(errors) == 1, output
    line = errors[0]
    assert f'the file system at {tiny_fs} ' in line and f'bag {bag}:' in line, line
    held = int(re.search(r'the bag holds (\d+) messages', line).group(1))
    assert 0 < held < len(published), line
    assert 'could not be finished' not in line, line

    # Readable as it is: metadata.yaml, every listed file with footer, summary and CRCs.
    with Bag(bag) as reader:
        reader.check()
        info = reader.info
        texts = [msg.data for _, _, msg in reader.decoded([TOPIC])]
    assert info.message_count == held and not info.unlisted
    assert texts == published[:held]  # the first `held` published, each once, in order
    assert rosbags_texts(bag) == texts  # and so says an independent reader
    names = [name for name, _ in info.files]
    if max_bag_size:
        assert len(names) > 1 and names == [f'match_{i}.mcap' for i in range(len(names))]
    else:
        assert names == ['match.mcap']
    assert f'in {", ".join(names)} (closed, readable)' in line, line
    assert not (bag / '.foosball.reserve').exists()
    print(line)
