"""The simulator's synthetic camera: a top-down BGR image of the table, and its calibration.

A camera above the table looks straight down (orthographic): table x runs to the right with
the home goal on the left, table y runs up the image. Each frame shows the field, the feet of
every rod whose players reach the ball plane, and the ball; optionally with gaussian sensor
noise, motion blur of the ball and a latency of whole frames, the imperfections of the real
table's 120 fps camera that the thesis' simulator left out. The `Calibration` (a homography
from table metres to pixels) is what a tracker needs to map detections back to the table; the
simulator writes its own to config/camera_calibration.yaml (`python -m foosball_sim.camera`).

Pixel coordinates (u, v) follow OpenCV: u to the right, v down, integer values at pixel
centres, so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5]. docs/camera.md
describes the picture, the options and the calibration file.
"""

from __future__ import annotations

import argparse
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from foosball_core.calibration import CALIBRATION_FILE, Calibration
from foosball_core.config import config_from_file, config_from_mapping
from foosball_core.table import ROD_COUNT, Table, Team, config_dir, load_table
from foosball_sim.physics import TablePhysics

# --- palette (BGR) --------------------------------------------------------------------------
# Chosen so that an HSV threshold separates them: the orange ball (hue ~16 on OpenCV's 0-180
# scale) is far from the green field (60), the crimson home feet (~170) and the blue away feet
# (~110); lines, rods, walls and pockets are unsaturated.
FIELD_BGR = (40, 130, 40)
LINE_BGR = (235, 235, 235)
ROD_BGR = (150, 150, 150)
WALL_BGR = (45, 50, 60)
POCKET_BGR = (15, 15, 15)
TEAM_BGR = ((90, 30, 200), (200, 90, 30))  # indexed by Team: home crimson, away blue

CAMERA_CONFIG_FILE = 'camera.yaml'

_SHIFT = 8  # fractional bits of the sub-pixel coordinates given to OpenCV's drawing calls
_ONE = 1 << _SHIFT
_NOISE_BANK_FRAMES = 4  # pre-generated noise fields ...
_NOISE_PAD = 32  # ... each this many pixels larger than the image, cut at a random offset
_BLUR_SAMPLE_SPACING_PX = 1.0  # ball copies along a smear are at most this far apart
_MAX_BLUR_SAMPLES = 32


# --- configuration --------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraConfig:
    """Parameters of the synthetic camera (defaults: config/camera.yaml, docs/camera.md).

    The frame rate is the physics rate (table.physics.rate): one capture() per step.
    """

    width: int = 640
    height: int = 360
    margin_px: int = 12  # border around the field, where the walls are drawn
    noise_stddev: float = 0.0  # gaussian sensor noise, intensity units (0-255)
    motion_blur: bool = False  # smear the ball along its motion during the exposure
    exposure: float = 1 / 240  # seconds the shutter is open (for motion blur)
    latency_frames: int = 0  # capture() returns the image from this many frames earlier
    ball_bgr: tuple[int, int, int] = (0, 140, 255)  # orange ball

    def __post_init__(self) -> None:
        for name in ('width', 'height', 'margin_px', 'latency_frames'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f'camera {name} must be an integer, got {value!r}')
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f'camera image size must be positive, got {self.width} x {self.height}'
            )
        if self.margin_px < 0 or 2 * self.margin_px >= min(self.width, self.height):
            raise ValueError(f'camera margin_px {self.margin_px} leaves no room for the field')
        if self.latency_frames < 0:
            raise ValueError(f'camera latency_frames must be >= 0, got {self.latency_frames}')
        if not isinstance(self.motion_blur, bool):
            raise ValueError(f'camera motion_blur must be true or false, got {self.motion_blur!r}')
        for name in ('noise_stddev', 'exposure'):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
                or value < 0
            ):
                raise ValueError(f'camera {name} must be a number >= 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        colour = tuple(self.ball_bgr)
        if len(colour) != 3 or not all(isinstance(c, int) and 0 <= c <= 255 for c in colour):
            raise ValueError(
                f'camera ball_bgr must be three integers 0-255, got {self.ball_bgr!r}'
            )
        object.__setattr__(self, 'ball_bgr', colour)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, where: str = 'camera') -> CameraConfig:
        """A config from a mapping of parameter names (missing ones keep their defaults);
        unknown or ill-typed ones are a ConfigError (a ValueError) naming `where` and them."""
        return config_from_mapping(cls, raw or {}, where)

    def to_dict(self) -> dict[str, Any]:
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in fields(self)
        }


def load_camera_config(path: str | Path | None = None) -> CameraConfig:
    """Load camera parameters (default: config/camera.yaml; an empty file gives defaults)."""
    path = Path(path) if path is not None else config_dir() / CAMERA_CONFIG_FILE
    return config_from_file(CameraConfig, path)


# --- calibration ----------------------------------------------------------------------------


def orthographic_calibration(table: Table, width: int, height: int, margin_px: int) -> Calibration:
    """The synthetic camera's calibration: straight down onto the table, the field scaled to
    fit inside the margins with its aspect kept, centred; table x -> u (home goal on the
    left), table y -> up the image (v decreases as y grows)."""
    length, field_width = table.field.length, table.field.width
    scale = min((width - 2 * margin_px) / length, (height - 2 * margin_px) / field_width)
    centre_u, centre_v = (width - 1) / 2, (height - 1) / 2
    matrix = np.array(
        [
            [scale, 0.0, centre_u - scale * length / 2],
            [0.0, -scale, centre_v + scale * field_width / 2],
            [0.0, 0.0, 1.0],
        ]
    )
    return Calibration(matrix, width, height, (length, field_width))


# --- the camera -----------------------------------------------------------------------------


class SyntheticCamera:
    """Renders TablePhysics as the camera above the table would see it.

    capture() is meant to be called once per physics step (the camera runs at the physics
    rate, table.physics.rate); each call returns a new HxWx3 uint8 BGR C-contiguous array
    that the camera keeps no reference to once returned.
    """

    def __init__(self, table: Table, config: CameraConfig | None = None, seed: int = 0) -> None:
        self.table = table
        self.config = config if config is not None else CameraConfig()
        if self.config.exposure > table.physics.dt:
            raise ValueError(
                f'camera exposure {self.config.exposure:g} s is longer than a '
                f'frame ({table.physics.dt:g} s)'
            )
        cfg = self.config
        self.calibration = orthographic_calibration(table, cfg.width, cfg.height, cfg.margin_px)
        matrix = self.calibration.homography
        self._px_per_m = math.sqrt(abs(np.linalg.det(matrix[:2, :2])))
        self._ball_radius_px = table.ball.radius * self._px_per_m
        # Pixel rows/columns whose centres lie on the field: the ball is drawn only there (a
        # ball past the goal line drops into the pocket under the end board, out of view).
        corners = self.calibration.field_corners_px
        low, high = np.ceil(corners.min(axis=0)), np.floor(corners.max(axis=0))
        self._field_cols = (max(0, int(low[0])), min(cfg.width, int(high[0]) + 1))
        self._field_rows = (max(0, int(low[1])), min(cfg.height, int(high[1]) + 1))
        half_x, half_y = table.player.thickness / 2, table.player.width / 2
        self._foot_outline = np.array(
            [(-half_x, -half_y), (half_x, -half_y), (half_x, half_y), (-half_x, half_y)]
        )
        self._background = self._render_background()
        self._queue: deque[np.ndarray] = deque()
        self._seed_noise(seed)

    @property
    def frame_rate(self) -> float:
        """Frames per second: one per physics step."""
        return float(self.table.physics.rate)

    @property
    def latency(self) -> float:
        """Seconds between a scene and the capture() that returns its image."""
        return self.config.latency_frames / self.frame_rate

    def reset(self, seed: int | None = None) -> None:
        """Forget the frames in the latency queue (a new game); with a seed, also restart the
        noise sequence as a camera built with that seed."""
        self._queue.clear()
        if seed is not None:
            self._seed_noise(seed)

    def capture(self, physics: TablePhysics) -> np.ndarray:
        """The image the camera delivers now: that of latency_frames frames ago (or the oldest
        one there is, right after a reset)."""
        self._queue.append(self.render(physics))
        if len(self._queue) > self.config.latency_frames:
            return self._queue.popleft()
        return self._queue[0].copy()

    def render(self, physics: TablePhysics) -> np.ndarray:
        """The current scene, with noise and blur as configured but no latency."""
        frame = self._background.copy()
        feet_down = physics.feet_down()
        lowered: list[list[np.ndarray]] = [[], []]
        lifted: list[list[np.ndarray]] = [[], []]
        for team in Team:
            for rod in range(ROD_COUNT):
                polygons = self._foot_polygons(physics.foot_positions(team, rod))
                (lowered if feet_down[team, rod] else lifted)[team].append(polygons)
        # Lifted players are swung up out of the ball plane: seen from above only as an
        # outline, drawn under the ball so that they never hide it.
        for team in Team:
            if lifted[team]:
                cv2.polylines(
                    frame,
                    list(np.concatenate(lifted[team])),
                    True,
                    TEAM_BGR[team],
                    1,
                    cv2.LINE_AA,
                    _SHIFT,
                )
        x, y, vx, vy = physics.ball_state()
        self._draw_ball(frame, x, y, vx, vy)
        for team in Team:
            if lowered[team]:
                cv2.fillPoly(
                    frame, list(np.concatenate(lowered[team])), TEAM_BGR[team], cv2.LINE_AA, _SHIFT
                )
        if self._noise_bank is not None:
            frame = self._add_noise(frame)
        return frame

    # --- drawing --------------------------------------------------------------------------

    def _fixed(self, pixels: np.ndarray) -> np.ndarray:
        """Sub-pixel coordinates as OpenCV's fixed-point integers."""
        return np.rint(pixels * _ONE).astype(np.int32)

    def _foot_polygons(self, centres: np.ndarray) -> np.ndarray:
        """(players, 4, 2) fixed-point pixel corners of the footprints around these centres."""
        corners = centres[:, None, :] + self._foot_outline[None, :, :]
        return self._fixed(self.calibration.table_to_pixel(corners))

    def _render_background(self) -> np.ndarray:
        """The static picture: walls in the margin, goal pockets, field, centre line, rods."""
        cfg, table = self.config, self.table
        field = table.field
        frame = np.empty((cfg.height, cfg.width, 3), np.uint8)
        frame[:] = WALL_BGR
        y0, y1 = field.goal_y_range
        for x0, x1 in ((-field.goal_depth, 0.0), (field.length, field.length + field.goal_depth)):
            pocket = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            cv2.fillConvexPoly(
                frame,
                self._fixed(self.calibration.table_to_pixel(pocket)),
                POCKET_BGR,
                cv2.LINE_AA,
                _SHIFT,
            )
        cv2.fillConvexPoly(
            frame, self._fixed(self.calibration.field_corners_px), FIELD_BGR, cv2.LINE_AA, _SHIFT
        )
        centre_x = field.centre[0]
        self._line(frame, (centre_x, 0.0), (centre_x, field.width), LINE_BGR)
        # The rods span the table from wall to wall, over the margins.
        overhang = 2 * cfg.margin_px / self._px_per_m
        for rod_x in np.unique(table.rod_x_table):
            self._line(frame, (rod_x, -overhang), (rod_x, field.width + overhang), ROD_BGR)
        return frame

    def _line(
        self,
        frame: np.ndarray,
        start: tuple[float, float],
        end: tuple[float, float],
        colour: tuple[int, int, int],
    ) -> None:
        a, b = self._fixed(self.calibration.table_to_pixel(np.array([start, end])))
        cv2.line(frame, tuple(a.tolist()), tuple(b.tolist()), colour, 1, cv2.LINE_AA, _SHIFT)

    def _draw_ball(self, frame: np.ndarray, x: float, y: float, vx: float, vy: float) -> None:
        """An anti-aliased disc at the ball; with motion blur the average of copies spread
        along the distance the ball travels while the shutter is open, centred on it."""
        cfg = self.config
        half = 0.5 * cfg.exposure if cfg.motion_blur else 0.0
        ends = self.calibration.table_to_pixel(
            np.array([(x - vx * half, y - vy * half), (x + vx * half, y + vy * half)])
        )
        smear = float(np.hypot(*(ends[1] - ends[0])))
        samples = min(_MAX_BLUR_SAMPLES, math.ceil(smear / _BLUR_SAMPLE_SPACING_PX) + 1)
        if smear < _BLUR_SAMPLE_SPACING_PX / 2:
            samples = 1
        centres = (
            np.linspace(ends[0], ends[1], samples)
            if samples > 1
            else self.calibration.table_to_pixel(np.array([(x, y)]))
        )
        if not np.isfinite(centres).all():
            return
        reach = self._ball_radius_px + 2
        col0 = max(self._field_cols[0], math.floor(centres[:, 0].min() - reach))
        col1 = min(self._field_cols[1], math.ceil(centres[:, 0].max() + reach) + 1)
        row0 = max(self._field_rows[0], math.floor(centres[:, 1].min() - reach))
        row1 = min(self._field_rows[1], math.ceil(centres[:, 1].max() + reach) + 1)
        if col0 >= col1 or row0 >= row1:
            return  # out of view
        # Drawing into the view clips the ball to the field rectangle.
        region = frame[row0:row1, col0:col1]
        fixed = self._fixed(centres - (col0, row0))
        radius = round(self._ball_radius_px * _ONE)
        if samples == 1:
            cv2.circle(
                region, tuple(fixed[0].tolist()), radius, cfg.ball_bgr, -1, cv2.LINE_AA, _SHIFT
            )
            return
        base = region.copy()
        total = np.zeros(region.shape, np.uint16)
        for centre in fixed.tolist():
            layer = base.copy()
            cv2.circle(layer, tuple(centre), radius, cfg.ball_bgr, -1, cv2.LINE_AA, _SHIFT)
            total += layer
        total += samples // 2
        total //= samples
        region[...] = total

    # --- noise ----------------------------------------------------------------------------

    def _seed_noise(self, seed: int) -> None:
        """A small bank of gaussian noise fields and the generator that picks one per frame:
        each frame adds one field, cut at a random offset (cheap at 120 fps)."""
        self._rng = np.random.default_rng(seed)
        self._noise_bank: np.ndarray | None = None
        stddev = self.config.noise_stddev
        if stddev <= 0:
            return
        shape = (
            _NOISE_BANK_FRAMES,
            self.config.height + _NOISE_PAD,
            self.config.width + _NOISE_PAD,
            3,
        )
        bank = self._rng.standard_normal(shape, dtype=np.float32)
        bank *= stddev
        np.rint(bank, out=bank)
        np.clip(bank, -255, 255, out=bank)
        self._noise_bank = bank.astype(np.int16)

    def _add_noise(self, frame: np.ndarray) -> np.ndarray:
        index, row, col = self._rng.integers(
            (0, 0, 0), (_NOISE_BANK_FRAMES, _NOISE_PAD + 1, _NOISE_PAD + 1)
        )
        noise = self._noise_bank[
            index, row : row + self.config.height, col : col + self.config.width
        ]
        return cv2.add(frame, noise, dtype=cv2.CV_8U)


# --- the calibration file -------------------------------------------------------------------

_CALIBRATION_HEADER = """\
Calibration of the simulator's synthetic top-down camera (foosball_sim.camera).
Generated by `python -m foosball_sim.camera` from table.yaml and camera.yaml: regenerate it
after changing either. Format: docs/camera.md. homography maps table-frame metres (x, y, 1)
to w * (u, v, 1); pixels as in OpenCV (u right, v down, integers at pixel centres).
field_corners_px lists the corners (0,0), (L,0), (L,W), (0,W) of the field."""


def write_calibration(
    table: Table, config: CameraConfig | None = None, path: str | Path | None = None
) -> Path:
    """Save the synthetic camera's calibration as YAML (default:
    config/camera_calibration.yaml); return the path written."""
    config = config if config is not None else CameraConfig()
    path = Path(path) if path is not None else config_dir() / CALIBRATION_FILE
    calibration = orthographic_calibration(table, config.width, config.height, config.margin_px)
    return calibration.save_yaml(path, header=_CALIBRATION_HEADER)


def main(argv: Sequence[str] | None = None) -> None:
    """Write the synthetic camera's calibration file."""
    parser = argparse.ArgumentParser(
        prog='python -m foosball_sim.camera',
        description="Write the synthetic camera's table-to-image calibration as YAML.",
    )
    parser.add_argument('--table', help='table description (default: config/table.yaml)')
    parser.add_argument('--camera', help='camera parameters (default: config/camera.yaml)')
    parser.add_argument('--output', help=f'where to write (default: config/{CALIBRATION_FILE})')
    args = parser.parse_args(argv)
    path = write_calibration(load_table(args.table), load_camera_config(args.camera), args.output)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
