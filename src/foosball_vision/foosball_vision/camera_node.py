"""camera_node: frames of a V4L2 camera or of a video file on /camera/image_raw.

Publishes sensor_msgs/Image (bgr8) and sensor_msgs/CameraInfo (image size) with sensor-data
QoS, stamped with the capture time. A V4L2 device is opened with OpenCV at the requested
size, pixel format and frame rate; what the driver really gives is logged at once, and the
frame rate really achieved every `report_period` seconds. A video file (recorded footage)
is played at its own frame rate, from the start again at its end when `loop` is set.

A source that cannot be opened, stops delivering frames or vanishes (an unplugged camera,
a deleted file) is reported and reopened every `reopen_period` seconds; the node keeps
running. Capture runs in a thread of its own, since reading a device blocks until its next
frame; the thread publishes each frame as soon as it has it.
"""

from __future__ import annotations

import threading
import time

import cv2
import rclpy
from sensor_msgs.msg import CameraInfo, Image

from foosball_core.messages import stamp_from_seconds
from foosball_core.node_runner import FoosballNode, qos_profile, run_node
from foosball_core.topics import CAMERA_IMAGE, CAMERA_INFO


class FrameSource:
    """An OpenCV capture of a device or a file, opened on demand (no ROS in here).

    `read()` returns a BGR frame, or None when there is none (not open, lost, ended); the
    caller decides when to `open()` again. A file is paced at its frame rate.
    """

    def __init__(self, device: str, video_file: str, width: int, height: int, fps: float,
                 fourcc: str) -> None:
        self.device, self.video_file = device, video_file
        self.width, self.height, self.fps, self.fourcc = width, height, fps, fourcc
        self.capture: cv2.VideoCapture | None = None
        self.rate = fps  # frames per second of the open source (the driver's or the file's)
        self.ended = False  # a file reached its end (as opposed to failing)
        self._next = 0.0  # monotonic time of the next frame of a file
        self._frames = 0  # frames read since opening

    @property
    def name(self) -> str:
        return f'video file {self.video_file}' if self.video_file else f'camera {self.device}'

    @property
    def is_open(self) -> bool:
        return self.capture is not None

    def open(self) -> str | None:
        """Open the source; a description of what it gives, or None when it cannot."""
        self.close()
        if self.video_file:
            capture = cv2.VideoCapture(self.video_file)
        else:
            device = int(self.device) if self.device.isdigit() else self.device
            capture = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not capture.isOpened():
            capture.release()
            return None
        if self.video_file:
            rate = capture.get(cv2.CAP_PROP_FPS)
            self.rate = rate if rate and rate > 0 else self.fps
            frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
            description = f'{frames} frames at {self.rate:g} fps'
        else:
            if self.fourcc:
                capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*self.fourcc[:4]))
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
            capture.set(cv2.CAP_PROP_FPS, self.fps)
            capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not a queue of old ones
            self.rate = capture.get(cv2.CAP_PROP_FPS) or self.fps
            code = int(capture.get(cv2.CAP_PROP_FOURCC))
            fourcc = ''.join(chr((code >> 8 * k) & 0xFF) for k in range(4)).strip('\0')
            description = (
                f'requested {self.width} x {self.height} at {self.fps:g} fps '
                f'{self.fourcc or "(default format)"}, the driver gives '
                f'{int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))} x '
                f'{int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))} at {self.rate:g} fps {fourcc}')
        self.capture = capture
        self.ended = False
        self._frames = 0
        self._next = time.monotonic()
        return description

    def read(self, stop: threading.Event):
        """The next frame (paced for a file; waits that can be cut short by `stop`), or None:
        then the source is closed, and `ended` tells a file's end from a failure."""
        if self.capture is None:
            return None
        if self.video_file:
            delay = self._next - time.monotonic()
            if delay > 0 and stop.wait(delay):
                return None
            self._next = max(self._next + 1.0 / self.rate, time.monotonic() - 1.0 / self.rate)
        ok, frame = self.capture.read()
        if not ok or frame is None:
            # A file that gave frames and then none has ended; one that gave none is broken.
            self.ended = bool(self.video_file) and self._frames > 0
            self.close()
            return None
        self._frames += 1
        return frame

    def close(self) -> None:
        if self.capture is not None:
            self.capture.release()
            self.capture = None


class CameraNode(FoosballNode):
    """Publishes the frames of a FrameSource, reopening it whenever it is lost."""

    WARN_PERIOD = 10.0  # seconds between repeats of the same warning

    def __init__(self) -> None:
        super().__init__('camera_node')
        self.declare_parameter('device', '/dev/video0')
        self.declare_parameter('video_file', '')
        self.declare_parameter('width', 640)
        self.declare_parameter('height', 360)
        self.declare_parameter('fps', 120.0)
        self.declare_parameter('fourcc', 'MJPG')
        self.declare_parameter('frame_id', 'camera')
        self.declare_parameter('loop', True)
        self.declare_parameter('reopen_period', 1.0)
        self.declare_parameter('capture_latency', 0.0)
        self.declare_parameter('report_period', 10.0)

        param = self._param
        self.source = FrameSource(str(param('device')), param('video_file'), param('width'),
                                  param('height'), float(param('fps')), param('fourcc'))
        self.frame_id = param('frame_id')
        self.loop = param('loop')
        self.reopen_period = float(param('reopen_period'))
        self.capture_latency = float(param('capture_latency'))
        self._frames = 0  # frames published since the last report
        self._reported_at = time.monotonic()
        self._idle = False  # a file ended without loop: nothing more to publish
        self._replaying = False  # the source is reopened because a file ended (loop)
        # The node reports what goes wrong itself; OpenCV's own warnings would repeat it.
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)

        self.image_pub = self.create_publisher(Image, CAMERA_IMAGE.name,
                                               qos_profile(CAMERA_IMAGE))
        self.info_pub = self.create_publisher(CameraInfo, CAMERA_INFO.name,
                                              qos_profile(CAMERA_INFO))
        self.create_timer(float(param('report_period')), self._report)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._capture_loop, name='capture', daemon=True)
        self._thread.start()
        self.get_logger().info(f'capturing from {self.source.name}')

    def _report(self) -> None:
        now = time.monotonic()
        if self.source.is_open:
            rate = self._frames / (now - self._reported_at)
            self.get_logger().info(f'{self.source.name}: {rate:.1f} fps '
                                   f'(source rate {self.source.rate:g} fps)')
        self._frames, self._reported_at = 0, now

    # --- the capture thread ---------------------------------------------------------------

    def _capture_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._capture_once()
            except Exception as error:  # the camera must never take the node down
                if self._stop.is_set() or not rclpy.ok():
                    break
                self._warn('error', f'{self.source.name}: {error!r}; reopening')
                self.source.close()
                self._stop.wait(self.reopen_period)

    def _capture_once(self) -> None:
        source = self.source
        if self._idle:
            self._stop.wait(1.0)
            return
        if not source.is_open:
            description = source.open()
            if description is None:
                self._replaying = False
                self._warn('open', f'cannot open {source.name}; retrying every '
                                   f'{self.reopen_period:g} s')
                self._stop.wait(self.reopen_period)
                return
            if self._replaying:
                self.get_logger().debug(f'{source.name} started over')
            else:
                self.get_logger().info(f'opened {source.name}: {description}')
            self._replaying = False
        frame = source.read(self._stop)
        if frame is not None:
            self._publish(frame)
        elif self._stop.is_set():
            return
        elif source.ended and self.loop:
            self._replaying = True
        elif source.ended:
            self.get_logger().info(f'{source.name} ended; no more frames (loop is off)')
            self._idle = True
        else:
            self._warn('lost', f'{source.name} delivers no frames; reopening it every '
                               f'{self.reopen_period:g} s')
            self._stop.wait(self.reopen_period)

    def _publish(self, frame) -> None:
        stamp = stamp_from_seconds(
            self.get_clock().now().nanoseconds * 1e-9 - self.capture_latency)
        height, width = frame.shape[:2]
        if frame.ndim == 2:
            encoding, step = 'mono8', width
        else:
            encoding, step = 'bgr8', width * 3
        image = Image(height=height, width=width, encoding=encoding, is_bigendian=0,
                      step=step, data=frame.tobytes())
        image.header.stamp = stamp
        image.header.frame_id = self.frame_id
        info = CameraInfo(height=height, width=width)
        info.header = image.header
        self.image_pub.publish(image)
        self.info_pub.publish(info)
        self._frames += 1

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():  # never release a capture another thread reads
            self.source.close()
        super().destroy_node()


def main(args=None) -> None:
    run_node(CameraNode, args=args)


if __name__ == '__main__':
    main()
