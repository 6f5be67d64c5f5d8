"""The ball tracker's pipeline: detector, calibration and filter, one frame at a time.

No rclpy: tracker_node wraps a BallTracker, the benchmark and the tests drive it directly.
Per frame (`BallTracker.process(frame, stamp)`):

1. predict the filter to the frame's capture time;
2. look for the ball in a region of interest around the predicted pixel (sized by the
   prediction's uncertainty), and over the whole image (at reduced resolution) when it is not
   there or there is no track;
3. map the blob's centroid to the table frame with the calibration's homography; blobs
   off the field are ignored;
4. update the filter with it, or count a miss; the result is the filtered state, `visible`
   when this frame had a detection, with the filter's growing position uncertainty when not.

docs/vision.md describes the parameters (config/vision.yaml).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from foosball_core.calibration import CALIBRATION_FILE, Calibration
from foosball_core.config import config_from_file, config_from_mapping
from foosball_core.table import Table, config_dir, load_table
from foosball_vision.ball_net import NetDetector, NetDetectorConfig
from foosball_vision.detector import BallDetector, Detection, DetectorConfig
from foosball_vision.kalman import BallFilter, FilterConfig
from foosball_vision.occluders import rod_mask

VISION_CONFIG_FILE = 'vision.yaml'


# --- configuration --------------------------------------------------------------------------


STAMP_INSTANTS = {'start': 0.5, 'middle': 0.0, 'end': -0.5}  # exposure from stamp to middle


@dataclass(frozen=True)
class CameraTiming:
    """When an image's pixels were taken (`camera:` in config/vision.yaml): the exposure
    time, which instant of it the image's stamp is (camera drivers differ), and whether the
    images are one camera's uncut stream."""

    exposure: float = 0.0  # s the shutter is open; a moving ball is a streak that long
    stamp: str = 'middle'  # the stamp's instant: 'start', 'middle' or 'end' of the exposure
    # One fixed camera without cuts: between two images the ball moves at most
    # filter.max_speed, so a lost ball is searched for only where it can have gone
    # (BallTracker.reach). False for edited footage (a tournament video's cuts).
    continuous: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.exposure, bool) or not isinstance(self.exposure, int | float) or \
                not (math.isfinite(self.exposure) and 0 <= self.exposure < 1):
            raise ValueError(f'camera exposure must be seconds in [0, 1), got {self.exposure!r}')
        object.__setattr__(self, 'exposure', float(self.exposure))
        if not isinstance(self.continuous, bool):
            raise ValueError(f'camera continuous must be true or false, got '
                             f'{self.continuous!r}')
        if self.stamp not in STAMP_INSTANTS:
            raise ValueError(f"camera stamp must be 'start', 'middle' or 'end', not "
                             f'{self.stamp!r}')

    @property
    def middle_after_stamp(self) -> float:
        """Seconds from the stamp to the exposure's middle, where a streak's centroid is."""
        return STAMP_INSTANTS[self.stamp] * self.exposure

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, where: str = 'camera') -> CameraTiming:
        return config_from_mapping(cls, raw or {}, where)


BALL_DETECTORS = ('net', 'colour')


@dataclass(frozen=True)
class VisionConfig:
    """config/vision.yaml: which ball detector, its `net:` or `detector:` (colour) section,
    `filter:` and `camera:`."""

    ball_detector: str = 'colour'  # 'net': the learned detector; 'colour': the HSV band
    net: NetDetectorConfig = field(default_factory=NetDetectorConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    camera: CameraTiming = field(default_factory=CameraTiming)

    def __post_init__(self) -> None:
        if self.ball_detector not in BALL_DETECTORS:
            raise ValueError(f"ball_detector must be 'net' or 'colour', not "
                             f'{self.ball_detector!r}')

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, where: str = 'vision') -> VisionConfig:
        """From a mapping of sections (missing ones keep the defaults); bad: ConfigError."""
        return config_from_mapping(cls, raw or {}, where)

    def with_detector(self, detector: str | None = None,
                      model: str | Path | None = None) -> VisionConfig:
        """This config with another ball detector ('net', 'colour') or net model file, where
        given (a benchmark's --detector and --model); a model alone means the net."""
        config = self
        if detector is None and model is not None:
            detector = 'net'
        if detector is not None:
            config = replace(config, ball_detector=detector)
        if model is not None:
            config = replace(config, net=replace(config.net, model=str(model)))
        return config


def load_vision_config(path: str | Path | None = None) -> VisionConfig:
    """Tracker parameters (default: config/vision.yaml; missing keys keep the defaults)."""
    path = Path(path) if path is not None else config_dir() / VISION_CONFIG_FILE
    return config_from_file(VisionConfig, path)


def load_calibration(path: str | Path | None = None) -> Calibration:
    """A calibration file (default: config/camera_calibration.yaml, the synthetic camera's)."""
    return Calibration.load_yaml(Path(path) if path else config_dir() / CALIBRATION_FILE)


# --- calibration helpers --------------------------------------------------------------------


def scale_calibration(calibration: Calibration, width: int, height: int) -> Calibration:
    """The same camera at another resolution (a sensor mode that scales the whole picture):
    pixel centres map as u' = (u + 0.5) * sx - 0.5."""
    if (width, height) == (calibration.width, calibration.height):
        return calibration
    sx, sy = width / calibration.width, height / calibration.height
    scale = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    lens = None if calibration.lens is None else calibration.lens.scaled(sx, sy)
    return Calibration(scale @ calibration.homography, width, height, calibration.field_size,
                       lens)


def pixels_per_metre(calibration: Calibration, point: tuple[float, float]) -> float:
    """Local image scale at a table point: square root of the homography's Jacobian
    determinant there."""
    x, y = point
    step = 0.01
    pixels = calibration.table_to_pixel(np.array([(x, y), (x + step, y), (x, y + step)]))
    du, dv = pixels[1] - pixels[0], pixels[2] - pixels[0]
    return math.sqrt(abs(du[0] * dv[1] - du[1] * dv[0])) / step


# --- the tracker ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TrackResult:
    """One frame's estimate, table frame, SI units. `visible` is true when the ball was
    detected in this frame; otherwise the position is the filter's prediction and
    position_stddev (per axis, metres) grows with the time hidden."""

    stamp: float
    x: float
    y: float
    vx: float
    vy: float
    visible: bool
    position_stddev: float
    detection: Detection | None = None  # the blob, in pixels
    measured: tuple[float, float] | None = None  # the blob's table-frame position
    search: str = 'none'  # where the ball was found: 'roi', 'full' or 'none'
    reinitialised: bool = False  # the filter restarted on this frame (bounce, kick, new track)


class BallTracker:
    """Detector + calibration + filter for images of one camera.

    `calibration` maps table metres to this camera's pixels; images of another size are
    handled through `scale_calibration` by the caller (tracker_node does). The table gives
    the ball's size and the field bounds.
    """

    def __init__(self, calibration: Calibration, config: VisionConfig | None = None,
                 table: Table | None = None) -> None:
        self.config = config if config is not None else VisionConfig()
        self.table = table if table is not None else load_table()
        self.calibration = calibration
        field_spec = self.table.field
        centre = field_spec.centre
        self.px_per_m = pixels_per_metre(calibration, centre)
        self.ball_radius_px = self.table.ball.radius * self.px_per_m
        self.detector: BallDetector | NetDetector = (
            NetDetector(self.config.net, self.ball_radius_px)
            if self.config.ball_detector == 'net'
            else BallDetector(self.config.detector, self.ball_radius_px))
        self.filter = BallFilter(self.config.filter,
                                 bounds=(0.0, field_spec.length, 0.0, field_spec.width))
        margin = self.config.detector.field_margin
        self._field = (-margin, field_spec.length + margin, -margin, field_spec.width + margin)
        self._centre = centre
        self._h = calibration.homography.tolist()
        inverse = np.linalg.inv(calibration.homography)
        self._inv = (inverse / inverse[2, 2]).tolist()
        self._gate = self.config.filter.gate_sigma
        self._max_speed = self.config.filter.max_speed  # m/s: how far the ball can have gone
        self._roi_base = 2.0 * self.ball_radius_px + self.config.detector.roi_margin_px
        self._roi_max = max(calibration.width, calibration.height) / 4
        self._lens = calibration.lens  # None: the homography alone maps pixels
        # The detection is the ball at the exposure's middle; results are at the stamp.
        self._middle = self.config.camera.middle_after_stamp
        cx, cy = centre
        a, b = self.to_pixel(cx, cy - 0.05), self.to_pixel(cx, cy + 0.05)
        # The rods as occluders, placed from the camera's pose at their height above the
        # calibration's plane (the ball-centre plane); None without a lens to give the pose.
        detector_config = self.config.detector
        self.rod_mask = None if not detector_config.rod_mask else rod_mask(
            self.table, calibration, detector_config.rod_diameter, self.table.ball.radius,
            detector_config.rod_mask_margin_px)
        self.detector.set_field_mask(self.field_mask(),
                                     math.atan2(b[1] - a[1], b[0] - a[0]), self.rod_mask)
        self.last: TrackResult | None = None

    def field_mask(self) -> np.ndarray:
        """255 over the pixels of the field (at ball-centre height, `field_margin` wider,
        through the lens): the only place a ball pixel can be."""
        x0, x1, y0, y1 = self._field
        steps = np.linspace(0.0, 1.0, 33)[:-1]
        outline = [(x0 + (x1 - x0) * s, y0) for s in steps]
        outline += [(x1, y0 + (y1 - y0) * s) for s in steps]
        outline += [(x1 - (x1 - x0) * s, y1) for s in steps]
        outline += [(x0, y1 - (y1 - y0) * s) for s in steps]
        pixels = np.array([self.to_pixel(x, y) for x, y in outline])
        mask = np.zeros((self.calibration.height, self.calibration.width), np.uint8)
        if np.isfinite(pixels).all():
            cv2.fillPoly(mask, [np.rint(pixels * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
        else:  # a calibration that maps the field off to infinity: no restriction
            mask[:] = 255
        return mask

    @property
    def width(self) -> int:
        return self.calibration.width

    @property
    def height(self) -> int:
        return self.calibration.height

    def reset(self) -> None:
        """Forget the ball (a new game, a camera that was reopened)."""
        self.filter.reset()
        self.last = None

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        h = self._h
        w = h[2][0] * x + h[2][1] * y + h[2][2]
        u, v = ((h[0][0] * x + h[0][1] * y + h[0][2]) / w,
                (h[1][0] * x + h[1][1] * y + h[1][2]) / w)
        if self._lens is not None:
            u, v = self._lens.distort_point(u, v)
        return u, v

    def to_table(self, u: float, v: float) -> tuple[float, float]:
        if self._lens is not None:
            u, v = self._lens.undistort_point(u, v)
        h = self._inv
        w = h[2][0] * u + h[2][1] * v + h[2][2]
        return ((h[0][0] * u + h[0][1] * v + h[0][2]) / w,
                (h[1][0] * u + h[1][1] * v + h[1][2]) / w)

    def process(self, frame: np.ndarray, stamp: float) -> TrackResult:
        """Track the ball in one BGR frame captured at `stamp` seconds. A frame not newer
        than the last one (a republished image) returns the last result unchanged."""
        if self.last is not None and stamp <= self.last.stamp:
            return self.last
        kalman = self.filter
        taken = stamp + self._middle  # the instant the pixels show the ball at
        kalman.predict(taken)
        found, search = None, 'none'
        # Where the ball can be, for a detector that limits its search to it.
        reach = self.reach(taken) if self.detector.uses_reach else None
        if kalman.initialised and kalman.t == taken:
            u, v = self.to_pixel(kalman.x, kalman.y)
            half = self._roi_base + self._gate * kalman.innovation_stddev * self.px_per_m
            if half <= self._roi_max and math.isfinite(u) and math.isfinite(v):
                roi = (math.floor(u - half), math.floor(v - half),
                       math.ceil(u + half) + 1, math.ceil(v + half) + 1)
                found = self._locate(self.detector.detect_in(frame, roi, (u, v), reach))
                search = 'roi'
        if found is None:
            found = self._locate(self.detector.detect(frame, reach))
            search = 'full'
        detection = measured = None
        if found is not None:
            detection, measured = found
            kalman.update(*measured, t=taken)
        else:
            search = 'none'
            kalman.miss()
        if kalman.initialised:
            back = stamp - taken  # from the exposure's middle to the stamp's instant
            result = TrackResult(stamp, kalman.x + kalman.vx * back, kalman.y + kalman.vy * back,
                                 kalman.vx, kalman.vy,
                                 detection is not None, kalman.position_stddev, detection,
                                 measured, search, kalman.reinitialised)
        else:  # no track: nothing known beyond "on the table"
            x, y = self._centre if self.last is None else (self.last.x, self.last.y)
            result = TrackResult(stamp, x, y, 0.0, 0.0, False,
                                 self.config.filter.max_position_stddev)
        self.last = result
        return result

    def reach(self, t: float) -> tuple[int, int, int, int] | None:
        """The pixel box (u0, v0, u1, v1) the ball's centre can be in at time `t`: within
        filter.max_speed of its last measurement, on the field; None where that is the whole
        field (no measurement yet, or long enough ago) or the images are not one uncut stream
        (camera.continuous false). A detector searches no farther."""
        last = self.filter.last_measurement
        if last is None or not t >= last[0] or not self.config.camera.continuous:
            return None
        fix_t, x, y = last
        radius = self._max_speed * (t - fix_t) + 2.0 * self.table.ball.radius
        x_min, x_max, y_min, y_max = self._field
        x0, x1 = max(x_min, x - radius), min(x_max, x + radius)
        y0, y1 = max(y_min, y - radius), min(y_max, y + radius)
        if x0 == x_min and x1 == x_max and y0 == y_min and y1 == y_max:
            return None
        # A homography maps the box's edges to straight lines; a lens bows them: midpoints.
        steps = (x0, x1) if self._lens is None else (x0, (x0 + x1) / 2, x1)
        points = [self.to_pixel(px, py) for px in steps
                  for py in ((y0, y1) if self._lens is None else (y0, (y0 + y1) / 2, y1))]
        us, vs = [point[0] for point in points], [point[1] for point in points]
        edges = (min(us), min(vs), max(us), max(vs))
        if not all(math.isfinite(edge) for edge in edges):
            return None
        margin = self.ball_radius_px
        return (math.floor(edges[0] - margin), math.floor(edges[1] - margin),
                math.ceil(edges[2] + margin) + 1, math.ceil(edges[3] + margin) + 1)

    def _locate(self, detection: Detection | None
                ) -> tuple[Detection, tuple[float, float]] | None:
        """The detection and its table-frame position, or None when it lies off the field."""
        if detection is None:
            return None
        x, y = self.to_table(detection.u, detection.v)
        x_min, x_max, y_min, y_max = self._field
        if x_min <= x <= x_max and y_min <= y <= y_max:
            return detection, (x, y)
        return None
