"""camera_node over ROS: plays a video file (looping or not), and a source that is missing,
ends or vanishes is reported and retried without the node dying."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import spin_until
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from vision_support import ProcessOutput, spin_for

pytestmark = pytest.mark.ros

FRAMES = 24




def write_video(path, frames: int):
    """An MJPG recording at 120 fps whose frames carry their index in a grey level."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 120.0, (320, 180))
    for index in range(frames):
        writer.write(np.full((180, 320, 3), (10 * index) % 250, np.uint8))
    writer.release()
    return path


@pytest.fixture
def video(tmp_path):
    return write_video(tmp_path / 'recording.avi', FRAMES)


def subscribe(node) -> tuple[list[Image], list[CameraInfo]]:
    images: list[Image] = []
    infos: list[CameraInfo] = []
    node.create_subscription(Image, '/camera/image_raw', images.append, qos_profile_sensor_data)
    node.create_subscription(CameraInfo, '/camera/camera_info', infos.append,
                             qos_profile_sensor_data)
    return images, infos


def seconds(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_missing_device_is_reported_and_retried(test_node, ros_node):
    output = ProcessOutput(ros_node('foosball_vision', 'camera_node',
                                    device='/dev/video_missing_42', reopen_period=0.2))
    images, _ = subscribe(test_node)
    output.wait_for('cannot open camera /dev/video_missing_42; retrying every 0.2 s', 30,
                    test_node)
    spin_for(test_node, 1.0)  # a few more attempts
    assert not images
    text = output.finish()
    assert 'Traceback' not in text


def test_video_plays_in_a_loop_and_a_vanished_file_is_retried(test_node, ros_node, video):
    output = ProcessOutput(ros_node('foosball_vision', 'camera_node', video_file=str(video),
                                    loop=True, reopen_period=0.2, frame_id='overhead'))
    images, infos = subscribe(test_node)
    spin_until(test_node, lambda: len(images) >= FRAMES + 12, timeout=30,
               processes=(output.process,))
    first = images[0]
    assert (first.width, first.height, first.encoding, first.step) == (320, 180, 'bgr8', 960)
    assert first.header.frame_id == 'overhead'
    assert infos and (infos[0].width, infos[0].height) == (320, 180)
    stamps = [seconds(image) for image in images]
    assert stamps == sorted(stamps)
    # Played at the file's 120 fps, not as fast as it can be read.
    assert stamps[-1] - stamps[0] > 0.7 * (len(stamps) - 1) / 120
    levels = [int(np.frombuffer(image.data, np.uint8)[0]) for image in images]
    assert max(levels) > 200 and min(levels[FRAMES // 2:]) < 20  # it started over

    video.unlink()  # the recording vanishes: the node keeps running and retries
    output.wait_for(f'cannot open video file {video}', 30, test_node)
    # Frames sent before the file vanished may still be on their way when the log line comes
    # (a stress run saw one arrive after it): let them in, then nothing more may come.
    spin_for(test_node, 1.0)
    count = len(images)
    spin_for(test_node, 1.5)
    assert len(images) == count
    assert 'Traceback' not in output.finish()


def test_video_without_loop_ends_and_the_node_stays_up(test_node, ros_node, video):
    output = ProcessOutput(ros_node('foosball_vision', 'camera_node', video_file=str(video),
                                    loop=False))
    images, _ = subscribe(test_node)
    output.wait_for('ended; no more frames', 30, test_node)
    # The last frames may still be on their way when the log line comes (a stress run saw
    # one arrive after it): let them in, then nothing more may come.
    spin_for(test_node, 1.0)
    count = len(images)  # frames sent before the subscription matched are gone
    assert count <= FRAMES
    spin_for(test_node, 1.5)
    assert len(images) == count
    text = output.finish()
    assert text.count('opened video file') == 1 and 'Traceback' not in text
