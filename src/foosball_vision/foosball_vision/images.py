"""Camera images as BGR arrays, checked: a malformed image is refused with the reason, never
reshaped into garbage. The fields are those of sensor_msgs/Image and CompressedImage; no
rclpy here (tracker_node hands the message's fields over).
"""

from __future__ import annotations

import cv2
import numpy as np

CHANNELS = {'bgr8': 3, 'rgb8': 3, 'mono8': 1}  # the encodings the tracker reads
MAX_SIDE = 8192  # pixels: larger images are refused (no camera of the table sends them)


class MalformedImageError(ValueError):
    """An image that cannot be tracked in; the message says what is wrong with it, `kind`
    which check it failed ('encoding', 'empty' (a side of 0), 'too large', 'step', 'data' or
    'decode')."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def raw_to_bgr(encoding: str, height: int, width: int, step: int, data) -> np.ndarray:
    """A sensor_msgs/Image's pixels as an HxWx3 BGR array (a view of `data` for bgr8)."""
    channels = CHANNELS.get(encoding)
    if channels is None:
        raise MalformedImageError('encoding', f'encoding {encoding!r} is not supported '
                             f'({", ".join(CHANNELS)} are)')
    _check_size(width, height)
    if step < width * channels:
        raise MalformedImageError('step', f'step {step} is less than width x channels '
                             f'({width} x {channels} = {width * channels})')
    if len(data) != height * step:
        raise MalformedImageError('data', f'{len(data)} bytes of data for height x step = '
                             f'{height} x {step} = {height * step}')
    rows = np.frombuffer(data, np.uint8).reshape(height, step)
    pixels = rows[:, :width * channels].reshape(height, width, channels)
    if encoding == 'rgb8':
        return cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    if encoding == 'mono8':
        return cv2.cvtColor(pixels, cv2.COLOR_GRAY2BGR)
    return pixels


def compressed_to_bgr(image_format: str, data) -> np.ndarray:
    """A sensor_msgs/CompressedImage (JPEG or PNG, as image_transport's compressed plugin
    sends them) decoded to an HxWx3 BGR array."""
    kind = image_format.lower()
    if not any(name in kind for name in ('jpeg', 'jpg', 'png')):
        raise MalformedImageError(
            'encoding', f'compressed format {image_format!r} is not supported (jpeg or png)')
    if not len(data):
        raise MalformedImageError('data', 'compressed image without data')
    frame = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if frame is None:
        raise MalformedImageError(
            'decode', f'{len(data)} bytes that do not decode as {image_format!r}')
    _check_size(frame.shape[1], frame.shape[0])
    return frame


def _check_size(width: int, height: int) -> None:
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise MalformedImageError(
            'empty' if min(width, height) <= 0 else 'too large',
            f'size {width} x {height} is outside 1..{MAX_SIDE} pixels')
