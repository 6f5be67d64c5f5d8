"""The tracker's inputs at their worst: the ball filter stays positive definite whatever the gaps
and stamps (hypothesis drives it), and image decoding refuses every malformed image with a
reason instead of raising anything else."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foosball_vision.images import MalformedImageError, compressed_to_bgr, raw_to_bgr
from foosball_vision.kalman import BallFilter


def assert_positive_definite(ball: BallFilter) -> None:
    assert ball.p00 > 0 and ball.p11 > 0, (ball.p00, ball.p01, ball.p11)
    assert ball.p00 * ball.p11 - ball.p01 ** 2 > 0, (ball.p00, ball.p01, ball.p11)
    assert all(math.isfinite(v) for v in (ball.x, ball.y, ball.vx, ball.vy))
    assert math.isfinite(ball.position_stddev) and math.isfinite(ball.innovation_stddev)


@pytest.mark.parametrize('gap', [0.6, 0.7, 0.8, 1.0, 0.3])
def test_the_filter_survives_a_camera_stall(gap):
    """The reported crash: 30 updates at 120 Hz, a long gap, one update, predict."""
    ball = BallFilter()
    for k in range(30):
        ball.update(0.3 + 0.01 * k, 0.3, k / 120)
    t = 29 / 120 + gap
    ball.update(0.6, 0.31, t)
    ball.predict(t + 1 / 120)
    assert_positive_definite(ball)
    ball.update(0.605, 0.31, t + 1 / 120)
    assert_positive_definite(ball)
    assert abs(ball.x - 0.605) < 0.01


# One frame: the time to the next (any gap, also 0 and backwards) and a measurement or a miss.
frames = st.lists(
    st.tuples(st.one_of(st.floats(-0.2, 0.02), st.floats(0.0, 3.0), st.just(1 / 120)),
              st.one_of(st.none(), st.tuples(st.floats(-0.1, 1.3), st.floats(-0.1, 0.8)))),
    min_size=1, max_size=80)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frames, st.booleans())
def test_the_filter_stays_positive_definite_for_any_gaps_and_stamps(sequence, bounded):
    ball = BallFilter(bounds=(0.0, 1.2, 0.0, 0.68) if bounded else None)
    t = 100.0
    for step, measurement in sequence:
        t += step
        ball.predict(t)
        if measurement is None:
            ball.miss()
        else:
            ball.update(*measurement, t)
        assert_positive_definite(ball)


# --- images -----------------------------------------------------------------------------------

GOOD = dict(encoding='bgr8', height=4, width=5, step=15)


@pytest.mark.parametrize(('change', 'reason'), [
    (dict(data=bytes(59)), '59 bytes of data'),  # shorter than height x step
    (dict(data=bytes(61)), '61 bytes of data'),  # longer
    (dict(step=14, data=bytes(56)), 'step 14 is less than width x channels'),
    (dict(height=0, width=0, step=0, data=b''), 'size 0 x 0'),
    (dict(height=100_000, width=100_000, step=300_000, data=b'x'), 'size 100000 x 100000'),
    (dict(encoding='yuv422'), "encoding 'yuv422' is not supported"),
    (dict(encoding='16UC1'), "encoding '16UC1' is not supported"),
])
def test_a_malformed_raw_image_is_refused_with_its_reason(change, reason):
    fields = {**GOOD, 'data': bytes(60), **change}
    with pytest.raises(MalformedImageError, match=reason):
        raw_to_bgr(fields['encoding'], fields['height'], fields['width'], fields['step'],
                   fields['data'])


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(['bgr8', 'rgb8', 'mono8', 'bayer_rggb8', '']),
       st.integers(-2, 40), st.integers(-2, 40), st.integers(-2, 130), st.integers(0, 5000))
def test_any_raw_image_decodes_or_is_refused(encoding, height, width, step, size):
    try:
        frame = raw_to_bgr(encoding, height, width, step, bytes(size))
    except MalformedImageError:
        return
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8


def test_compressed_images_decode_and_garbage_is_refused():
    bgr = np.zeros((36, 64, 3), np.uint8)
    cv2.circle(bgr, (20, 18), 6, (255, 255, 255), -1)
    ok, jpeg = cv2.imencode('.jpg', bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    frame = compressed_to_bgr('jpeg', jpeg.tobytes())
    assert frame.shape == (36, 64, 3) and abs(int(frame[18, 20, 0]) - 255) < 30
    assert compressed_to_bgr('bgr8; jpeg compressed bgr8', jpeg.tobytes()).shape == bgr.shape
    with pytest.raises(MalformedImageError, match='do not decode'):
        compressed_to_bgr('jpeg', jpeg.tobytes()[:40] + bytes(10))
    with pytest.raises(MalformedImageError, match='without data'):
        compressed_to_bgr('jpeg', b'')
    with pytest.raises(MalformedImageError, match='not supported'):
        compressed_to_bgr('theora', jpeg.tobytes())
