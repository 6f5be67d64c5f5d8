"""tracker_node over ROS: fed by sim_node's synthetic camera, its /ball follows /ball/truth;
fed by camera_node playing recorded footage, it finds the ball where it was filmed."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest
import rclpy
from conftest import spin_until
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from vision_support import camera, lift_all_rods

from foosball_core.table import load_table
from foosball_interfaces.msg import BallState
from foosball_sim.physics import TablePhysics

pytestmark = pytest.mark.ros

ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)




def stamp_key(msg) -> int:
    """Nanoseconds of a message's (or a header's) stamp."""
    stamp = msg.stamp if hasattr(msg, 'stamp') else msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def sim_pipeline(ros_node):
    """sim_node (realtime, synthetic camera on) and tracker_node, as the sim pipeline runs
    them; returns both processes."""

    def start(**sim_parameters):
        sim = ros_node('foosball_sim', 'sim_node', mode='realtime', camera_enabled=True,
                       **sim_parameters)
        tracker = ros_node('foosball_vision', 'tracker_node', stats_period=2.0)
        return sim, tracker

    return start


def test_ball_from_the_synthetic_camera_follows_the_truth(test_node, sim_pipeline):
    truth: dict[int, BallState] = {}
    measured: list[BallState] = []
    test_node.create_subscription(BallState, '/ball/truth',
                                  lambda m: truth.__setitem__(stamp_key(m), m), ALL)
    test_node.create_subscription(BallState, '/ball', measured.append, ALL)
    sim, tracker = sim_pipeline(seed=3, time_limit=120.0)
    processes = (sim, tracker)
    # Both subscriptions matched (discovery may take a while), then 300 estimates.
    spin_until(test_node, lambda: len(measured) >= 5 and len(truth) >= 5, timeout=60,
               processes=processes)
    start = len(measured)
    spin_until(test_node, lambda: len(measured) >= start + 300, timeout=60,
               processes=processes)
    pairs = [(m, truth[stamp_key(m)]) for m in measured[start:] if stamp_key(m) in truth]
    assert len(pairs) >= 200  # /ball carries the image (= truth) stamps
    seen = [(m, t) for m, t in pairs if m.visible]
    assert len(seen) >= 0.95 * len(pairs)
    errors = np.array([np.hypot(m.x - t.x, m.y - t.y) for m, t in seen])
    assert np.median(errors) < 0.003
    assert np.percentile(errors, 95) < 0.010
    speed_errors = np.array([np.hypot(m.vx - t.vx, m.vy - t.vy) for m, t in seen])
    assert np.median(speed_errors) < 0.2
    assert all(m.header.frame_id == 'table' for m, _ in pairs)
    tracker.terminate()
    output = tracker.communicate(timeout=10)[0]
    assert 'processing p50' in output


def test_recorded_footage_through_camera_node(test_node, ros_node, tmp_path):
    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.42, 0.23)
    video = tmp_path / 'footage.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 120.0, (640, 360))
    for _ in range(60):
        writer.write(cam.capture(physics))
    writer.release()
    balls: list[BallState] = []
    test_node.create_subscription(BallState, '/ball', balls.append, ALL)
    player = ros_node('foosball_vision', 'camera_node', video_file=str(video))
    tracker = ros_node('foosball_vision', 'tracker_node')
    spin_until(test_node, lambda: sum(b.visible for b in balls) >= 30, timeout=60,
               processes=(player, tracker))
    seen = [b for b in balls if b.visible]
    errors = [np.hypot(b.x - 0.42, b.y - 0.23) for b in seen]
    assert max(errors) < 0.002  # JPEG compressed, still within a pixel
    stamps = [stamp_key(b) for b in seen]
    assert stamps == sorted(stamps)


def test_images_are_read_newest_first_and_any_encoding_is_converted():
    from rclpy.qos import QoSReliabilityPolicy as Reliability
    from sensor_msgs.msg import Image

    from foosball_vision.images import MalformedImageError
    from foosball_vision.tracker_node import IMAGE_QOS, image_to_bgr

    assert IMAGE_QOS.depth == 1 and IMAGE_QOS.reliability == Reliability.BEST_EFFORT
    bgr = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), np.uint8)
    padded[:, :9] = bgr.reshape(2, 9)
    msg = Image(height=2, width=3, encoding='bgr8', step=12, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_bgr(msg), bgr)
    msg = Image(height=2, width=3, encoding='rgb8', step=9, data=bgr[:, :, ::-1].tobytes())
    np.testing.assert_array_equal(image_to_bgr(msg), bgr)
    grey = np.array([[1, 2, 3], [4, 5, 6]], np.uint8)
    msg = Image(height=2, width=3, encoding='mono8', step=3, data=grey.tobytes())
    np.testing.assert_array_equal(image_to_bgr(msg), np.repeat(grey[:, :, None], 3, axis=2))
    with pytest.raises(MalformedImageError, match="encoding 'yuv422' is not supported"):
        image_to_bgr(Image(height=1, width=1, encoding='yuv422', step=2, data=b'ab'))


def test_a_burst_of_images_leaves_no_lag(test_node, ros_node):
    """Images published faster than they are processed: the newest is tracked at once (best
    effort may lose any image of a burst, so the last one is sent again until it is seen),
    and there is at most one estimate per image."""
    import time

    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from foosball_core.messages import stamp_from_seconds

    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    balls: list[BallState] = []
    test_node.create_subscription(BallState, '/ball', balls.append, ALL)
    publisher = test_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    tracker = ros_node('foosball_vision', 'tracker_node')

    def image(k: int) -> Image:
        physics.set_ball(0.2 + 0.004 * k, 0.3)
        msg = Image(height=360, width=640, encoding='bgr8', step=1920,
                    data=cam.capture(physics).tobytes())
        msg.header.stamp = stamp_from_seconds(100.0 + k / 120)
        return msg

    frames = [image(k) for k in range(200)]
    k = 0
    while not balls:  # until the tracker is up and matched
        assert tracker.poll() is None and k < 600, 'no /ball from tracker_node'
        publisher.publish(frames[k % 10])
        k += 1
        rclpy.spin_once(test_node, timeout_sec=0.1)
    balls.clear()
    for msg in frames[10:]:
        publisher.publish(msg)
    last = stamp_key(frames[-1].header)
    sent = time.monotonic()
    while not balls or stamp_key(balls[-1]) != last:
        assert time.monotonic() - sent < 15.0, (
            'the newest image was not tracked; last estimates for frames',
            [round((stamp_key(b) * 1e-9 - 100.0) * 120) for b in balls[-5:]])
        rclpy.spin_once(test_node, timeout_sec=0.05)
        if not balls or stamp_key(balls[-1]) != last:
            publisher.publish(frames[-1])
    stamps = [stamp_key(ball) for ball in balls]
    assert stamps == sorted(stamps)  # oldest first, each image once: no queue replayed
    assert len(set(stamps)) <= 190
    assert abs(balls[-1].x - (0.2 + 0.004 * 199)) < 0.002 and balls[-1].visible


def test_images_slower_than_the_frame_rate_are_overruns_on_diagnostics(test_node, ros_node):
    # frame_rate 1 MHz: no image is processed within 1 us, so every one is an overrun.
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    msg = Image(height=360, width=640, encoding='bgr8', step=1920,
                data=cam.capture(physics).tobytes())
    loop: dict[str, str] = {}
    levels: list[int] = []

    def on_diagnostics(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == 'tracker_node: loop':
                loop.update({kv.key: kv.value for kv in status.values})
                levels.append(status.level[0])

    test_node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    publisher = test_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    tracker = ros_node('foosball_vision', 'tracker_node', frame_rate=1000000.0,
                       diagnostics_period=0.2)
    deadline = time.monotonic() + 60
    while int(loop.get('overruns', 0)) == 0:  # best effort: images until one is reported
        assert tracker.poll() is None, tracker.stdout.read()
        assert time.monotonic() < deadline, 'no overrun on /diagnostics'
        publisher.publish(msg)
        rclpy.spin_once(test_node, timeout_sec=0.05)
    assert levels[-1] == 1  # WARN, in the window of the overrun
    assert float(loop['expected rate Hz']) == 1000000.0
    tracker.terminate()
    output = tracker.communicate(timeout=20)[0]
    assert 'processing an image overran' in output, output


def test_malformed_images_and_stamps_out_of_order_are_dropped_and_tracking_goes_on(
        test_node, ros_node):
    """Every malformed case of the report, published at a running tracker_node: each frame is
    dropped with a warning (counted on /diagnostics), the node keeps running, and the next
    good frames are tracked."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from foosball_core.messages import stamp_from_seconds

    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.5, 0.3)
    pixels = cam.capture(physics).tobytes()
    balls: list[BallState] = []
    dropped: dict[str, int] = {}

    def on_diagnostics(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == 'tracker_node: frames':
                dropped.update({kv.key: int(kv.value) for kv in status.values})

    test_node.create_subscription(BallState, '/ball', balls.append, ALL)
    test_node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    publisher = test_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    tracker = ros_node('foosball_vision', 'tracker_node', diagnostics_period=0.2)

    def image(seconds: float, **fields) -> Image:
        msg = Image(**{'height': 360, 'width': 640, 'encoding': 'bgr8', 'step': 1920,
                       'data': pixels, **fields})
        msg.header.stamp = stamp_from_seconds(seconds)
        return msg

    def publish_until(condition, make, what: str) -> None:
        deadline = time.monotonic() + 30
        while not condition():
            assert tracker.poll() is None, f'tracker_node died ({what}):\n' + \
                tracker.communicate()[0]
            assert time.monotonic() < deadline, f'timed out: {what}'
            publisher.publish(make())
            rclpy.spin_once(test_node, timeout_sec=0.05)

    stamp = [100.0]

    def good() -> Image:
        stamp[0] += 1 / 120
        return image(stamp[0])

    publish_until(lambda: any(b.visible for b in balls), good, 'the first good frame')
    malformed = {
        'short data': dict(data=pixels[:1000]),
        'long data': dict(data=pixels + bytes(1920)),
        'step too small': dict(step=1000),
        '0 x 0': dict(height=0, width=0, step=0, data=b''),
        'absurd size': dict(height=1_000_000, width=1_000_000, step=3_000_000),
        'unsupported encoding': dict(encoding='yuv422'),
    }
    def bad(fields: dict) -> Image:
        stamp[0] += 1 / 120
        return image(stamp[0], **fields)

    for case, fields in malformed.items():
        count = len(balls)
        # Best-effort frames can be lost on a busy machine: send until one counts as dropped.
        before = dropped.get('dropped malformed', 0)
        publish_until(lambda b=before: dropped.get('dropped malformed', 0) > b,
                      lambda f=fields: bad(f), f'{case} dropped on /diagnostics')
        publish_until(lambda c=count: len(balls) > c and balls[-1].visible, good,
                      f'a good frame after {case}')
    # The same stamp again (sim_node republishing a lockstep state nobody answered): the
    # same estimate again. A stamp 0.1 s back: dropped, no estimate for it.
    stamp[0] += 1 / 120
    repeated = stamp_from_seconds(stamp[0])
    key = repeated.sec * 1_000_000_000 + repeated.nanosec
    publish_until(lambda: stamp_key(balls[-1]) == key, lambda: image(stamp[0]),
                  'the frame of one stamp')
    first = balls[-1]
    later = len(balls)
    publish_until(lambda: len(balls) > later, lambda: image(stamp[0]), 'the frame again')
    assert all((stamp_key(b), b.x, b.y) == (key, first.x, first.y) for b in balls[later:])
    estimates = len(balls)
    publish_until(lambda: dropped.get('dropped stamp', 0) > 0, lambda: image(stamp[0] - 0.1),
                  'a stamp out of order dropped on /diagnostics')
    assert all(stamp_key(b) == key for b in balls[estimates:])  # none for those frames
    publish_until(lambda: stamp_key(balls[-1]) > key, good,
                  'a good frame after stamps out of order')
    assert all(stamp_key(a) <= stamp_key(b) for a, b in itertools.pairwise(balls))
    assert abs(balls[-1].x - 0.5) < 0.003 and balls[-1].visible
    tracker.terminate()
    output = tracker.communicate(timeout=10)[0]
    for reason in ('bytes of data for height x step', 'is less than width x channels',
                   'size 0 x 0', "encoding 'yuv422' is not supported",
                   'is not after the previous'):
        assert reason in output, (reason, output[-3000:])


def test_compressed_images_are_tracked(test_node, ros_node):
    """image_transport: compressed: JPEG frames on /camera/image_raw/compressed, as camera
    drivers publish them, are tracked like raw ones."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage

    from foosball_core.messages import stamp_from_seconds

    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.61, 0.27)
    ok, jpeg = cv2.imencode('.jpg', cam.capture(physics), [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    balls: list[BallState] = []
    test_node.create_subscription(BallState, '/ball', balls.append, ALL)
    publisher = test_node.create_publisher(CompressedImage, '/camera/image_raw/compressed',
                                           qos_profile_sensor_data)
    tracker = ros_node('foosball_vision', 'tracker_node', image_transport='compressed')
    k = 0
    while sum(b.visible for b in balls) < 10:
        assert tracker.poll() is None and k < 2000, 'no /ball from compressed images'
        msg = CompressedImage(format='jpeg', data=jpeg.tobytes())
        msg.header.stamp = stamp_from_seconds(50.0 + k / 120)
        publisher.publish(msg)
        k += 1
        rclpy.spin_once(test_node, timeout_sec=0.02)
    seen = [b for b in balls if b.visible]
    assert max(np.hypot(b.x - 0.61, b.y - 0.27) for b in seen) < 0.003


def test_each_problem_is_warned_about_under_its_own_key(test_node, ros_node):
    """Problems throttled apart: a 0 x 0 image and a 100000 px wide one are both logged (the
    wide one was once counted under the 0 x 0 frame's key and never shown), and a vision
    config that masks the rods with a calibration without a lens says the rod mask is off
    (foosball_vision.occluders' logging warning, on the node's log)."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from foosball_core.calibration import Calibration
    from foosball_core.messages import stamp_from_seconds
    from foosball_core.table import config_dir

    assert Calibration.load_yaml(config_dir() / 'camera_calibration.yaml').lens is None
    table = load_table()
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    pixels = cam.capture(physics).tobytes()
    dropped: dict[str, int] = {}
    balls: list[BallState] = []

    def on_diagnostics(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == 'tracker_node: frames':
                dropped.update({kv.key: int(kv.value) for kv in status.values})

    test_node.create_subscription(BallState, '/ball', balls.append, ALL)
    test_node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    publisher = test_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    tracker = ros_node('foosball_vision', 'tracker_node', diagnostics_period=0.2,
                       vision_config=str(config_dir() / 'vision_white_ball.yaml'))
    stamp = [10.0]

    def publish_until(condition, fields: dict, what: str) -> None:
        deadline = time.monotonic() + 30
        while not condition():
            assert tracker.poll() is None, f'tracker_node died ({what}):\n' + \
                tracker.communicate()[0]
            assert time.monotonic() < deadline, f'timed out: {what}'
            stamp[0] += 1 / 120
            msg = Image(**{'height': 360, 'width': 640, 'encoding': 'bgr8', 'step': 1920,
                           'data': pixels, **fields})
            msg.header.stamp = stamp_from_seconds(stamp[0])
            publisher.publish(msg)
            rclpy.spin_once(test_node, timeout_sec=0.05)

    publish_until(lambda: balls, {}, 'a tracked frame')
    publish_until(lambda: dropped.get('dropped malformed', 0) >= 1,
                  dict(height=0, width=0, step=0, data=b''), 'the 0 x 0 image dropped')
    # Right after it (well within the throttle period): the too-wide image.
    before = dropped['dropped malformed']
    publish_until(lambda: dropped.get('dropped malformed', 0) > before,
                  dict(width=100000, step=300000, data=b''), 'the wide image dropped')
    tracker.terminate()
    output = tracker.communicate(timeout=10)[0]
    assert 'size 0 x 0 is outside' in output, output[-3000:]
    assert 'size 100000 x 360 is outside' in output, output[-3000:]
    assert 'rod mask off' in output and '--lens plumb-line' in output, output[-3000:]
