"""tracker_node: the ball's table-frame state from camera images, on /ball.

Subscribes to /camera/image_raw (sensor_msgs/Image, bgr8, rgb8 or mono8; from camera_node or
sim_node's synthetic camera) or, with `image_transport: compressed`, to
/camera/image_raw/compressed (sensor_msgs/CompressedImage, JPEG or PNG, as camera drivers
publish it through image_transport) and publishes foosball_interfaces/BallState on /ball for every
image: the filtered position and velocity, `visible` when the ball was seen in that image,
and a position_stddev that grows while it is hidden. The header stamp is the image's
capture stamp. Detection, calibration and filtering are foosball_vision.tracking's
BallTracker (no ROS); parameters in config/vision.yaml, docs/vision.md.

Images arriving faster than they are processed are dropped, never queued: the subscription
is best effort with a queue of one, so each callback gets the newest image. An image that takes
longer than one frame period (1 / `frame_rate`) to process is an overrun: counted, warned about
(throttled) and, with the achieved rate, published on /diagnostics every `diagnostics_period`.

No message stops the node: a malformed image (data not height x step, step < width x
channels, 0 x 0 or absurd sizes, an unsupported encoding, undecodable JPEG), a stamp not after
the previous image's (more than RESTART_JUMP back starts the track over instead; the same
stamp again, a lockstep state republished, gets the previous result again) or a tracker
failure drops that frame with a throttled warning naming the problem; the next good frame is
tracked. Dropped frames are counted on /diagnostics.
"""

from __future__ import annotations

import logging
import time

import cv2
import numpy as np
from sensor_msgs.msg import CompressedImage, Image

from foosball_core.loop_monitor import LoopMonitor
from foosball_core.messages import ball_state_msg, stamp_seconds
from foosball_core.node_runner import (
    OK,
    WARN,
    FoosballNode,
    diagnostic_status,
    loop_status,
    qos_profile,
    run_node,
)
from foosball_core.table import load_table
from foosball_core.topics import BALL, CAMERA_COMPRESSED, CAMERA_IMAGE
from foosball_interfaces.msg import BallState
from foosball_vision.images import MalformedImageError, compressed_to_bgr, raw_to_bgr
from foosball_vision.tracking import (
    BallTracker,
    load_calibration,
    load_vision_config,
    scale_calibration,
)

# Sensor data with a queue of one: only the newest image is ever processed.
IMAGE_QOS = qos_profile(CAMERA_IMAGE, depth=1)
RESTART_JUMP = 0.5  # seconds an image stamp may go back before the tracker starts over


class NodeLogHandler(logging.Handler):
    """Python logging records (warnings and up) of the core modules (foosball_vision's
    tracker, occluders, ...) on a node's ROS log, where a node's user looks."""

    def __init__(self, node) -> None:
        super().__init__(logging.WARNING)
        self._node = node

    def emit(self, record: logging.LogRecord) -> None:
        text = f'{record.name}: {record.getMessage()}'
        # rclpy wants one severity per call site.
        if record.levelno >= logging.ERROR:
            self._node.get_logger().error(text)
        else:
            self._node.get_logger().warning(text)


def image_to_bgr(msg: Image) -> np.ndarray:
    """The image as an HxWx3 BGR array (a view of the message for bgr8); MalformedImageError
    says why it cannot be had."""
    return raw_to_bgr(msg.encoding, msg.height, msg.width, msg.step, msg.data)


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
        self.declare_parameter('image_transport', 'raw')  # or 'compressed'

        cv2.setNumThreads(int(self._param('opencv_threads')))
        self._log_handler = NodeLogHandler(self)
        logging.getLogger('foosball_vision').addHandler(self._log_handler)
        self.table = load_table(self._param('table_config') or None)
        self.config = load_vision_config(self._param('vision_config') or None)
        self.calibration = load_calibration(self._param('calibration_file') or None)
        self.tracker: BallTracker | None = None  # made for the size of the first image
        self._times: list[float] = []  # processing seconds per image since the last report
        self._visible = 0
        self._last_stamp: float | None = None
        self._last_ball = None  # the BallState of the latest tracked frame
        self._gaps: list[float] = []  # seconds between consecutive stamps, since the report
        self.dropped: dict[str, int] = {}  # frames dropped, by problem
        transport = self._param('image_transport')
        if transport not in ('raw', 'compressed'):
            raise ValueError("parameter image_transport must be 'raw' or 'compressed', not "
                             f'{transport!r}')
        frame_rate = float(self._param('frame_rate'))
        if not frame_rate > 0.0:
            raise ValueError(f'parameter frame_rate must be positive, not {frame_rate}')
        self.loop = LoopMonitor(1.0 / frame_rate)  # one run per image, overrun: > 1 frame

        self.ball_pub = self.create_publisher(BallState, BALL.name, qos_profile(BALL))
        if transport == 'raw':
            self.image_topic = CAMERA_IMAGE.name
            self.create_subscription(Image, CAMERA_IMAGE.name, self._on_image, IMAGE_QOS)
        else:
            self.image_topic = CAMERA_COMPRESSED.name
            self.create_subscription(CompressedImage, CAMERA_COMPRESSED.name,
                                     self._on_compressed, IMAGE_QOS)
        self.create_timer(float(self._param('stats_period')), self._report)
        if float(self._param('diagnostics_period')) > 0.0:
            self.create_timer(float(self._param('diagnostics_period')), self._on_diagnostics)
        self.get_logger().info(
            f'tracking the ball in {self.image_topic} with a {self.calibration.width} x '
            f'{self.calibration.height} calibration; publishing {BALL.name}')

    def destroy_node(self) -> None:
        logging.getLogger('foosball_vision').removeHandler(self._log_handler)
        super().destroy_node()

    def _on_image(self, msg: Image) -> None:
        started = time.perf_counter()
        try:
            frame = image_to_bgr(msg)
        except MalformedImageError as problem:
            self._drop('malformed', f'malformed image on {self.image_topic}: {problem}',
                       problem.kind)
            return
        self._track(frame, msg.header.stamp, started)

    def _on_compressed(self, msg: CompressedImage) -> None:
        started = time.perf_counter()  # the decoding counts in the frame's time
        try:
            frame = compressed_to_bgr(msg.format, msg.data)
        except MalformedImageError as problem:
            self._drop('malformed', f'malformed image on {self.image_topic}: {problem}',
                       problem.kind)
            return
        self._track(frame, msg.header.stamp, started)

    def _drop(self, problem: str, text: str, kind: str = '') -> None:
        """A frame that cannot be tracked: counted by problem, warned about (throttled per
        problem and kind, whatever numbers the text carries: a 0 x 0 image and a 100000 px
        wide one are two kinds, 'empty' and 'too large') and dropped."""
        self.dropped[problem] = self.dropped.get(problem, 0) + 1
        self._warn((problem, kind), f'{text}: frame dropped')

    def _track(self, frame: np.ndarray, header_stamp, started: float) -> None:
        stamp = stamp_seconds(header_stamp)
        tracker = self._tracker_for(frame.shape[1], frame.shape[0])
        if self._last_ball is not None and stamp == self._last_stamp:
            # The same frame again (sim_node republishes a lockstep state that nobody has
            # answered yet): its result again, so that an agent that missed it can answer.
            self.ball_pub.publish(self._last_ball)
            return
        if not self._check_stamp(stamp, tracker):
            return
        try:
            result = tracker.process(frame, stamp)
        except Exception as error:  # a frame must never stop the node
            tracker.reset()
            self._drop('tracker', f'the tracker failed on a frame ({error!r}); track reset',
                       type(error).__name__)
            return
        self._last_ball = ball_state_msg(result.x, result.y, result.vx, result.vy,
                                         header_stamp, result.visible, result.position_stddev)
        self.ball_pub.publish(self._last_ball)
        self._visible += result.visible
        finished = time.perf_counter()
        self._times.append(finished - started)
        if self.loop.ran(finished, finished - started):
            self._warn('overrun', self.loop.overrun_text('processing an image'))

    def _on_diagnostics(self) -> None:
        name = self.get_name()
        dropped = sum(self.dropped.values())
        self._publish_diagnostics([
            loop_status(f'{name}: loop', self.loop.report(time.perf_counter())),
            diagnostic_status(f'{name}: frames', WARN if dropped else OK,
                              f'{dropped} frames dropped',
                              {f'dropped {problem}': count
                               for problem, count in sorted(self.dropped.items())})])

    def _tracker_for(self, width: int, height: int) -> BallTracker:
        tracker = self.tracker
        if tracker is None or (tracker.width, tracker.height) != (width, height):
            calibration = self.calibration
            if (width, height) != (calibration.width, calibration.height):
                self.get_logger().warning(
                    f'images are {width} x {height}, the calibration is for '
                    f'{calibration.width} x {calibration.height}: scaling it')
                calibration = scale_calibration(calibration, width, height)
            # (A rod mask without a lens to place it: foosball_vision.occluders warns.)
            tracker = self.tracker = BallTracker(calibration, self.config, self.table)
        return tracker

    def _check_stamp(self, stamp: float, tracker: BallTracker) -> bool:
        """Whether the frame's stamp comes after the previous frame's. Far back (a camera or
        simulator restarted): the track starts over. A little back or equal: dropped."""
        last = self._last_stamp
        if last is not None and stamp < last - RESTART_JUMP:
            self._warn('restart', f'image stamps went back {last - stamp:.2f} s: '
                                  'starting the track over')
            tracker.reset()
        elif last is not None and stamp <= last:
            self._drop('stamp', f'image stamp {stamp:.6f} is not after the previous one '
                                f'({last:.6f})')
            return False
        elif last is not None:
            self._gaps.append(stamp - last)
        self._last_stamp = stamp
        return True

    def _report(self) -> None:
        times = self._times
        if not times:
            self.get_logger().info(f'no images yet on {self.image_topic}')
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
