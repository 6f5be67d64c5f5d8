"""tracker_node: the ball's table-frame state from camera images, on /ball.

Subscribes to /camera/image_raw (sensor_msgs/Image, bgr8 or rgb8; from camera_node or
sim_node's synthetic camera) and publishes foosball_interfaces/BallState on /ball for every
image: the filtered position and velocity, `visible` when the ball was seen in that image,
and a position_stddev that grows while it is hidden. The header stamp is the image's
capture stamp. Detection, calibration and filtering are foosball_vision.tracking's
BallTracker (no ROS); parameters in config/vision.yaml, docs/vision.md.

Images arriving faster than they are processed are dropped, never queued: the subscription
is best effort with a queue of one, so each callback gets the newest image. An image that takes
longer than one frame period (1 / `frame_rate`) to process is an overrun: counted, warned about
(throttled) and, with the achieved rate, published on /diagnostics every `diagnostics_period`.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
from sensor_msgs.msg import Image

from foosball_core.loop_monitor import LoopMonitor
from foosball_core.messages import ball_state_msg
from foosball_core.node_runner import FoosballNode, loop_status, qos_profile, run_node
from foosball_core.table import load_table
from foosball_core.topics import BALL, CAMERA_IMAGE
from foosball_interfaces.msg import BallState
from foosball_vision.tracking import (
    BallTracker,
    load_calibration,
    load_vision_config,
    scale_calibration,
)

# Sensor data with a queue of one: only the newest image is ever processed.
IMAGE_QOS = qos_profile(CAMERA_IMAGE, depth=1)
RESTART_JUMP = 0.5  # seconds an image stamp may go back before the tracker starts over


def image_to_bgr(msg: Image) -> np.ndarray | None:
    """The image as an HxWx3 BGR array (a view of the message for bgr8), None when its
    encoding is not bgr8, rgb8 or mono8."""
    if msg.encoding not in ('bgr8', 'rgb8', 'mono8'):
        return None
    channels = 1 if msg.encoding == 'mono8' else 3
    rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)
    pixels = rows[:, :msg.width * channels].reshape(msg.height, msg.width, channels)
    if msg.encoding == 'rgb8':
        return cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    if msg.encoding == 'mono8':
        return cv2.cvtColor(pixels, cv2.COLOR_GRAY2BGR)
    return pixels


class TrackerNode(FoosballNode):
    """Runs a BallTracker on every image it gets and publishes the ball."""

    def __init__(self) -> None:
        super().__init__('tracker_node')
        self.declare_parameter('vision_config', '')
        self.declare_parameter('calibration_file', '')
        self.declare_parameter('table_config', '')
        self.declare_parameter('opencv_threads', 1)
        self.declare_parameter('stats_period', 10.0)
        self.declare_parameter('frame_rate', 120.0)  # Hz of the camera: the processing budget
        self.declare_parameter('diagnostics_period', 1.0)  # s; 0: no /diagnostics

        cv2.setNumThreads(int(self._param('opencv_threads')))
        self.table = load_table(self._param('table_config') or None)
        self.config = load_vision_config(self._param('vision_config') or None)
        self.calibration = load_calibration(self._param('calibration_file') or None)
        self.tracker: BallTracker | None = None  # made for the size of the first image
        self._times: list[float] = []  # processing seconds per image since the last report
        self._visible = 0
        self._last_stamp: float | None = None
        self._gaps: list[float] = []  # seconds between consecutive stamps, since the report
        frame_rate = float(self._param('frame_rate'))
        if not frame_rate > 0.0:
            raise ValueError(f'parameter frame_rate must be positive, not {frame_rate}')
        self.loop = LoopMonitor(1.0 / frame_rate)  # one run per image, overrun: > 1 frame

        self.ball_pub = self.create_publisher(BallState, BALL.name, qos_profile(BALL))
        self.create_subscription(Image, CAMERA_IMAGE.name, self._on_image, IMAGE_QOS)
        self.create_timer(float(self._param('stats_period')), self._report)
        if float(self._param('diagnostics_period')) > 0.0:
            self.create_timer(float(self._param('diagnostics_period')), self._on_diagnostics)
        self.get_logger().info(
            f'tracking the ball in {CAMERA_IMAGE.name} with a {self.calibration.width} x '
            f'{self.calibration.height} calibration; publishing {BALL.name}')

    def _on_image(self, msg: Image) -> None:
        started = time.perf_counter()
        frame = image_to_bgr(msg)
        if frame is None:
            self._warn('encoding', f'cannot track in {msg.encoding!r} images '
                                   '(bgr8, rgb8 or mono8 expected)')
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        tracker = self._tracker_for(frame.shape[1], frame.shape[0])
        self._count_gap(stamp, tracker)
        result = tracker.process(frame, stamp)
        self.ball_pub.publish(ball_state_msg(result.x, result.y, result.vx, result.vy,
                                             msg.header.stamp, result.visible,
                                             result.position_stddev))
        self._visible += result.visible
        finished = time.perf_counter()
        self._times.append(finished - started)
        if self.loop.ran(finished, finished - started):
            self._warn('overrun', self.loop.overrun_text('processing an image'))

    def _on_diagnostics(self) -> None:
        self._publish_diagnostics([loop_status(f'{self.get_name()}: loop',
                                               self.loop.report(time.perf_counter()))])

    def _tracker_for(self, width: int, height: int) -> BallTracker:
        tracker = self.tracker
        if tracker is None or (tracker.width, tracker.height) != (width, height):
            calibration = self.calibration
            if (width, height) != (calibration.width, calibration.height):
                self.get_logger().warning(
                    f'images are {width} x {height}, the calibration is for '
                    f'{calibration.width} x {calibration.height}: scaling it')
                calibration = scale_calibration(calibration, width, height)
            tracker = self.tracker = BallTracker(calibration, self.config, self.table)
        return tracker

    def _count_gap(self, stamp: float, tracker: BallTracker) -> None:
        last = self._last_stamp
        if last is not None and stamp < last - RESTART_JUMP:
            self._warn('restart', f'image stamps went back {last - stamp:.2f} s: '
                                  'starting the track over')
            tracker.reset()
        elif last is not None and stamp > last:
            self._gaps.append(stamp - last)
        self._last_stamp = stamp

    def _report(self) -> None:
        times = self._times
        if not times:
            self.get_logger().info(f'no images yet on {CAMERA_IMAGE.name}')
            return
        ms = np.array(times) * 1000.0
        skipped = 0  # images missing between consecutive stamps, at the typical interval
        if self._gaps:
            gaps = np.array(self._gaps)
            skipped = int(np.maximum(np.rint(gaps / np.median(gaps)) - 1, 0).sum())
        self.get_logger().info(
            f'{len(ms)} images ({skipped} skipped by stamp), ball seen in '
            f'{self._visible / len(ms):.0%}; processing p50 {np.percentile(ms, 50):.2f} ms, '
            f'p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms')
        self._times, self._visible, self._gaps = [], 0, []


def main(args=None) -> None:
    run_node(TrackerNode, args=args)


if __name__ == '__main__':
    main()
