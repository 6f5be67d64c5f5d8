"""Finding the ball in camera images: an HSV colour blob.

Plain numpy and OpenCV, no rclpy. Pixels follow OpenCV (u right, v down, integers at pixel
centres), as in foosball_sim.camera; docs/vision.md explains the method and every parameter.

Threshold the image in HSV around the ball's colour, open the mask (removes one or two pixel
wide anti-aliased edges of the feet and the lines), and keep the blob whose area is near the
expected ball area and whose outline is round enough; its centroid is the detection. A search
is either in a region of interest around where the ball should be (cheap: a few thousand
pixels), or over the whole image at a reduced resolution followed by a full resolution look
in a small window around the coarse hit. The field's corners, for the calibration, are
foosball_vision.field_corners' and foosball_vision.field_detection's job.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from foosball_core.config import config_from_mapping

COARSE_CANDIDATES = 3  # coarse blobs looked at again at full resolution, best first


@dataclass(frozen=True)
class DetectorConfig:
    """Ball detector parameters (`detector:` in config/vision.yaml, docs/vision.md).

    Hues are on OpenCV's 0-180 scale; a low hue above the high hue wraps through 0 (a red
    ball). The defaults match the synthetic camera's orange ball (BGR (0, 140, 255), hue 16).
    """

    ball_hsv_low: tuple[int, int, int] = (8, 120, 45)
    ball_hsv_high: tuple[int, int, int] = (32, 255, 255)
    min_area_ratio: float = 0.2  # blob area over the expected ball area, lower bound ...
    max_area_ratio: float = 3.0  # ... and upper bound (a motion-blurred ball is longer)
    # Lower bound near a live track's prediction (the region of interest): a ball the track
    # expects there may show less of itself (cut by a rod); 0: min_area_ratio.
    tracked_min_area_ratio: float = 0.0
    # 4 pi area / perimeter^2 of the blob's convex hull (disc: ~0.9; a line or thin edge far
    # below): a ball whose highlight opens a notch into its outline is still round.
    min_circularity: float = 0.45
    # The blob's area over its convex hull's, at least: a notched disc passes (0.75 and up),
    # a crescent, an L of two fringes (0.6) or a bent edge does not.
    min_solidity: float = 0.7
    # Share of the area a blob's outline encloses that is of another vivid colour (hue
    # outside the band or saturation above it; saturation >= half the band's lower bound
    # and 40, value in the band), at most: a ball's holes are its pale highlight or dark
    # print, a ring of orange fringe around a red foot (red blurred into green is orange)
    # encloses red.
    max_foreign: float = 0.03
    # How far the blob fills the corners of its smallest enclosing rectangle, at most: 0 is
    # the stadium that fits it (a disc, or a motion streak with round ends), 1 the rectangle
    # (a foot seen from above, whatever its length). Full resolution only (a ball in the
    # reduced search is too few pixels to tell). >= 1: off.
    max_corner_fill: float = 0.5
    open_kernel_px: int = 5  # morphological opening of the mask; 0 or 1 switches it off
    # > 0: also an opening this many ball radii wide, of which only the finely opened mask's
    # pixels near what it keeps stay (the reduced whole-image search opens at this size
    # alone): a line thinner than that through the ball (a 5 mm field line at 1280 x 720) is
    # taken off it at any resolution, the ball's ragged shaded edge is kept. 0: off.
    open_kernel_radii: float = 0.0
    coarse_radius_px: float = 4.0  # whole-image search: reduce until the ball is this big
    roi_margin_px: int = 6  # extra pixels around the region of interest
    field_margin: float = 0.01  # m: detections farther outside the field are ignored
    # Felt colour band: a blob's edge against the felt is the ball's own edge, elsewhere it
    # is cut by an occluder (rod, player, line); an occluded blob's centre is fitted as the
    # circle through its felt edge rather than taken as the visible part's centroid.
    felt_hsv_low: tuple[int, int, int] = (35, 40, 15)
    felt_hsv_high: tuple[int, int, int] = (95, 255, 255)
    min_felt_edge: float = 0.9  # share of a blob's edge against the felt: unoccluded
    # Straight runs of ball colour along the rods' direction longer than this many ball
    # diameters are rods, not the ball, and are cut out of the mask (a grey-white ball: the
    # steel rods are as grey); 0 switches it off (an orange ball: rods are not orange).
    rod_run_diameters: float = 0.0
    max_edge_residual: float = 1.0  # rms of that circle fit over the ball radius, at most
    # Rods placed in the image from the camera's pose (the calibration's homography and its
    # lens' camera matrix, foosball_vision.occluders) and masked out as occluders: a ball
    # pixel is never a rod pixel, and a blob's edge against a rod is cut, not the ball's own.
    # Needs a calibration with a lens (without one: off). rod_diameter in m.
    rod_mask: bool = False
    rod_diameter: float = 0.016
    rod_mask_margin_px: float = 1.0  # the rods' silhouettes grown by this much

    def __post_init__(self) -> None:
        for name in ('ball_hsv_low', 'ball_hsv_high', 'felt_hsv_low', 'felt_hsv_high'):
            value = tuple(getattr(self, name))
            limits = (180, 255, 255)
            if len(value) != 3 or not all(
                isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= top
                for c, top in zip(value, limits, strict=False)
            ):
                raise ValueError(
                    f'detector {name} must be [hue 0-180, saturation 0-255, value 0-255], '
                    f'got {getattr(self, name)!r}'
                )
            object.__setattr__(self, name, value)
        for index, channel in ((1, 'saturation'), (2, 'value')):
            if self.ball_hsv_low[index] > self.ball_hsv_high[index]:
                raise ValueError(f'detector {channel} range is empty')
        for name in ('min_area_ratio', 'max_area_ratio', 'tracked_min_area_ratio',
                     'min_circularity', 'min_solidity', 'max_foreign',
                     'max_corner_fill', 'coarse_radius_px',
                     'field_margin', 'min_felt_edge', 'rod_run_diameters',
                     'max_edge_residual', 'rod_diameter', 'rod_mask_margin_px',
                     'open_kernel_radii'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value) and value >= 0
            ):
                raise ValueError(f'detector {name} must be a number >= 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        if not isinstance(self.rod_mask, bool):
            raise ValueError(f'detector rod_mask must be true or false, got {self.rod_mask!r}')
        for name in ('min_solidity', 'max_foreign', 'min_circularity'):
            if getattr(self, name) > 1:
                raise ValueError(f'detector {name} must be at most 1, got {getattr(self, name)}')
        if not self.min_area_ratio < self.max_area_ratio:
            raise ValueError('detector min_area_ratio must be below max_area_ratio')
        for name in ('open_kernel_px', 'roi_margin_px'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f'detector {name} must be an integer >= 0, got {value!r}')

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, where: str = 'detector') -> DetectorConfig:
        """From a mapping (missing keys keep the defaults); bad ones: ConfigError."""
        return config_from_mapping(cls, raw or {}, where)


@dataclass(frozen=True, slots=True)
class Detection:
    """A ball blob: its centre (u, v) in full-image pixels (the centroid, or for a blob cut
    by an occluder the circle through its felt edge), its area (pixels, at full resolution)
    and the circularity of its outline."""

    u: float
    v: float
    area: float
    circularity: float
    edge_residual: float = 0.0  # px: rms of the circle fitted to an occluded blob's felt edge
    score: float = 1.0  # the learned detector's ball probability (the colour detector: 1)


class BallDetector:
    """Finds the ball blob in BGR images of one size.

    `ball_radius_px` is the ball's expected radius in the image (from the calibration); it
    sets the area bounds, the reduction of the whole-image search and the refinement window.
    """

    # The tracker's reach (BallTracker.reach) is not needed: the whole-image search is cheap
    # (about 0.4 ms at 640 x 360), so the tracker does not compute it for this detector.
    uses_reach = False

    def __init__(self, config: DetectorConfig | None, ball_radius_px: float) -> None:
        self.config = config if config is not None else DetectorConfig()
        if not ball_radius_px > 0:
            raise ValueError(f'ball radius must be positive, got {ball_radius_px!r} px')
        cfg = self.config
        self.radius_px = float(ball_radius_px)
        self._low = np.array(cfg.ball_hsv_low, np.uint8)
        self._high = np.array(cfg.ball_hsv_high, np.uint8)
        self._vivid_saturation = max(40, cfg.ball_hsv_low[1] // 2)  # for max_foreign
        self._wraps = cfg.ball_hsv_low[0] > cfg.ball_hsv_high[0]
        if self._wraps:  # hue from low to 180, and from 0 to high
            self._ranges = (
                (self._low, np.array((180, *cfg.ball_hsv_high[1:]), np.uint8)),
                (np.array((0, *cfg.ball_hsv_low[1:]), np.uint8), self._high),
            )
        self.coarse_factor = max(1, int(self.radius_px // max(cfg.coarse_radius_px, 1.0)))
        # The reduced search's ball is ~2 coarse_radius_px across: an opening of 5 there would
        # erase a ball with a notch; 3 still takes the sparse fringe pixels out.
        size, coarse_size = cfg.open_kernel_px, min(cfg.open_kernel_px, 3)
        wide = 0
        if cfg.open_kernel_radii > 0:
            wide = round(cfg.open_kernel_radii * self.radius_px)
            coarse_size = round(cfg.open_kernel_radii * self.radius_px / self.coarse_factor)
        self._kernel, self._coarse_kernel, self._wide_kernel, self._near_kernel = (
            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (px, px)) if px > 1 else None
            for px in (size, coarse_size, wide if wide > size else 0, wide // 4 * 2 + 1))
        area = math.pi * self.radius_px**2
        self._min_area = cfg.min_area_ratio * area
        self._tracked_min_area = (cfg.tracked_min_area_ratio or cfg.min_area_ratio) * area
        self._max_area = cfg.max_area_ratio * area
        # A window around a coarse hit, at full resolution: the ball and its smear.
        self._refine_half = (math.ceil(2.5 * self.radius_px) + self.coarse_factor
                             + cfg.roi_margin_px)
        self._felt_low = np.array(cfg.felt_hsv_low, np.uint8)
        self._felt_high = np.array(cfg.felt_hsv_high, np.uint8)
        self._rod_kernels: tuple[np.ndarray, np.ndarray] | None = None  # full, coarse
        self._field: np.ndarray | None = None  # where the ball can be (255), full resolution
        self._field_small: np.ndarray | None = None  # the same for the whole-image search

    def set_field_mask(self, field: np.ndarray | None, rod_angle: float | None = None,
                       rods: np.ndarray | None = None) -> None:
        """Restrict the search to `field` (uint8, 255 where a ball pixel can be: the field
        from the calibration); colours outside it (the walls' wood, the floor) are ignored.
        `rod_angle` (radians, image u towards v) is the rods' direction in the image, for
        `rod_run_diameters`. `rods` (uint8, 255 where a rod covers the felt: the occluder
        mask, foosball_vision.occluders) is taken out of the search: never ball pixels."""
        if rods is not None:
            field = ~rods if field is None else field & ~rods
        self._field = field
        self._field_small = None
        factor = self.coarse_factor
        if field is not None and factor > 1:
            height, width = field.shape[:2]
            small = (width // factor, height // factor)
            if rods is None:
                self._field_small = cv2.resize(field, small, interpolation=cv2.INTER_NEAREST)
            else:  # a reduced pixel any part of which is a rod is a rod
                self._field_small = np.where(
                    cv2.resize(field, small, interpolation=cv2.INTER_AREA) == 255,
                    255, 0).astype(np.uint8)
        self._rod_kernels = None
        if rod_angle is not None and self.config.rod_run_diameters > 0:
            run = self.config.rod_run_diameters * 2 * self.radius_px
            self._rod_kernels = (_line_kernel(run, rod_angle),
                                 _line_kernel(run / factor, rod_angle))

    # --- public ---------------------------------------------------------------------------

    def mask(self, image: np.ndarray, field: np.ndarray | None = None) -> np.ndarray:
        """The opened ball-colour mask of a BGR image (uint8, 255 where ball-coloured),
        limited to `field` (the same size, 255 where the ball may be) if given."""
        return self._colour(image, field)[1]

    def _colour(self, image: np.ndarray, field: np.ndarray | None,
                coarse: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(HSV image, opened ball-colour mask, rods cut out)."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        if self._wraps:
            (low_a, high_a), (low_b, high_b) = self._ranges
            mask = cv2.inRange(hsv, low_a, high_a) | cv2.inRange(hsv, low_b, high_b)
        else:
            mask = cv2.inRange(hsv, self._low, self._high)
        if field is not None:
            mask &= field
        if self._rod_kernels is not None:
            rods = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._rod_kernels[int(coarse)])
            mask &= ~rods
        kernel = self._coarse_kernel if coarse else self._kernel
        if kernel is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        if not coarse and self._wide_kernel is not None:
            # What the wide opening keeps, and the finely opened mask's pixels near it: thin
            # lines through the ball go, its ragged shaded edge stays (the centroid's).
            core = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._wide_kernel)
            mask &= cv2.dilate(core, self._near_kernel)
        return hsv, mask

    def detect_in(self, frame: np.ndarray, roi: tuple[int, int, int, int],
                  near: tuple[float, float] | None = None,
                  within: tuple[int, int, int, int] | None = None) -> Detection | None:
        """The ball inside roi = (u0, v0, u1, v1) (half-open, clipped to the image), or None.
        Among several blobs the one nearest `near` (pixels) wins, else the best sized.
        `within` is not used (`uses_reach`)."""
        del within
        height, width = frame.shape[:2]
        u0, v0, u1, v1 = roi
        u0, v0 = max(0, int(u0)), max(0, int(v0))
        u1, v1 = min(width, int(u1)), min(height, int(v1))
        if u1 - u0 < 3 or v1 - v0 < 3:
            return None
        field = None if self._field is None else self._field[v0:v1, u0:u1]
        hsv, mask = self._colour(frame[v0:v1, u0:u1], field)
        return self._best(mask, 1, u0, v0, near, hsv=hsv)

    def detect(self, frame: np.ndarray, within: tuple[int, int, int, int] | None = None
               ) -> Detection | None:
        """Search the whole image: at reduced resolution, then refined at full resolution
        around the best coarse blobs (the best few: a foot the reduced picture cannot tell
        from a ball must not hide the ball). `within` is not used (`uses_reach`)."""
        del within
        factor = self.coarse_factor
        if factor == 1:
            hsv, mask = self._colour(frame, self._field)
            return self._best(mask, 1, 0, 0, None, hsv=hsv)
        height, width = frame.shape[:2]
        small = cv2.resize(frame, (width // factor, height // factor),
                           interpolation=cv2.INTER_NEAREST)
        candidates = self._blobs(self._colour(small, self._field_small, True)[1], factor, 0, 0,
                                 None, coarse=True)
        half = self._refine_half
        for _, coarse in sorted(candidates, key=lambda pair: pair[0])[:COARSE_CANDIDATES]:
            u, v = round(coarse.u), round(coarse.v)
            found = self.detect_in(frame, (u - half, v - half, u + half + 1, v + half + 1),
                                   (coarse.u, coarse.v))
            if found is not None:
                return found
        return None

    # --- blobs ----------------------------------------------------------------------------

    def _best(self, mask: np.ndarray, scale: int, u0: int, v0: int,
              near: tuple[float, float] | None, coarse: bool = False,
              hsv: np.ndarray | None = None) -> Detection | None:
        """The best ball-like blob of a mask (see _blobs): nearest `near`, else best sized."""
        blobs = self._blobs(mask, scale, u0, v0, near, coarse, hsv)
        return min(blobs, key=lambda pair: pair[0])[1] if blobs else None

    def _blobs(self, mask: np.ndarray, scale: int, u0: int, v0: int,
               near: tuple[float, float] | None, coarse: bool = False,
               hsv: np.ndarray | None = None) -> list[tuple[float, Detection]]:
        """(score, detection) of every ball-like blob of a mask whose pixel (0, 0) is image
        pixel (u0, v0) and whose pixels are `scale` image pixels wide; lower scores are
        better (squared distance to `near`, else the log area ratio). With `hsv` (the
        masked image, full resolution) an occluded blob's centre is fitted to its edge
        against the felt, and blobs around foreign colour are refused."""
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        blobs: list[tuple[float, Detection]] = []
        area_scale = scale * scale
        # Outline polygons through the boundary pixels' centres enclose about half a pixel
        # less all round than the blob covers; compare areas on the covered size.
        min_area = (self._min_area if near is None else self._tracked_min_area) / area_scale
        max_area = self._max_area / area_scale
        if coarse:  # nearest-neighbour reduction: sizes are rough
            min_area *= 0.5
            max_area *= 1.5
        expected = math.pi * (self.radius_px / scale) ** 2
        for contour in contours:
            if len(contour) < 4:
                continue
            moments = cv2.moments(contour)
            polygon = moments['m00']
            perimeter = cv2.arcLength(contour, True)
            if polygon <= 0 or perimeter <= 0:
                continue
            covered = polygon + 0.5 * perimeter + math.pi / 4
            if not min_area <= covered <= max_area:
                continue
            circularity = self._round_enough(contour, covered, coarse)
            if circularity is None:
                continue
            if hsv is not None and self._foreign_share(contour, mask, hsv) > \
                    self.config.max_foreign:
                continue
            cu = moments['m10'] / polygon
            cv = moments['m01'] / polygon
            residual = 0.0
            if hsv is not None:  # full resolution: the ball is round where it meets the felt
                fitted = self._felt_centre(contour, hsv, cu, cv, covered >= expected)
                if fitted is not None:
                    cu, cv, residual = fitted
                elif near is None:  # no track to vouch for it: not a ball
                    continue
            u = u0 + cu * scale + (scale - 1) / 2
            v = v0 + cv * scale + (scale - 1) / 2
            if near is not None:
                score = (u - near[0]) ** 2 + (v - near[1]) ** 2
            else:
                score = abs(math.log(covered / expected))
            blobs.append((score, Detection(u, v, covered * area_scale, circularity, residual)))
        return blobs

    def _round_enough(self, contour: np.ndarray, covered: float,
                      coarse: bool) -> float | None:
        """The circularity of a blob of `covered` pixels, or None when its shape is not a
        ball's. Measured on the convex hull: a highlight that opens a notch into the
        outline does not make a ball less round. Solidity (area / hull area) keeps
        crescents and bent edges out, corner fill (full resolution) feet seen from above.
        Areas are covered ones: a polygon through boundary pixel centres, grown by half a
        pixel all round."""
        cfg = self.config
        hull = cv2.convexHull(contour)
        hull_perimeter = cv2.arcLength(hull, True)
        hull_covered = cv2.contourArea(hull) + 0.5 * hull_perimeter + math.pi / 4
        circularity = 4 * math.pi * hull_covered / (hull_perimeter + math.pi) ** 2
        if circularity < cfg.min_circularity or covered < cfg.min_solidity * hull_covered:
            return None
        if not coarse and cfg.max_corner_fill < 1:
            (_, _), sides, _ = cv2.minAreaRect(contour)
            short, long = sorted(side + 1 for side in sides)
            rectangle = short * long
            stadium = rectangle - (1 - math.pi / 4) * short * short  # round ends
            if covered > stadium + cfg.max_corner_fill * (rectangle - stadium):
                return None
        return circularity

    def _foreign_share(self, contour: np.ndarray, mask: np.ndarray, hsv: np.ndarray) -> float:
        """Share of the area a blob's outline encloses that is of another vivid colour (see
        max_foreign): a ball's holes are its highlight (pale) or print (dark), a ring of orange
        fringe around a red foot (red blurred into green felt is orange) encloses red."""
        u, v, width, height = cv2.boundingRect(contour)
        inside = np.zeros((height, width), np.uint8)
        cv2.drawContours(inside, [contour], -1, 255, -1, offset=(-u, -v))
        holes = inside & ~mask[v:v + height, u:u + width]
        if not holes.any():
            return 0.0
        pixels = hsv[v:v + height, u:u + width][holes > 0].astype(np.int16)
        hue, saturation = pixels[:, 0], pixels[:, 1]
        low, high = self.config.ball_hsv_low[0], self.config.ball_hsv_high[0]
        in_hue = (hue >= low) | (hue <= high) if self._wraps else (hue >= low) & (hue <= high)
        foreign = (saturation >= self._vivid_saturation) & (pixels[:, 2] >= self._low[2]) & (
            ~in_hue | (saturation > self._high[1]))
        return float(foreign.sum()) / max(1, int(np.count_nonzero(inside)))

    def _felt_centre(self, contour: np.ndarray, hsv: np.ndarray, cu: float, cv: float,
                     whole: bool) -> tuple[float, float, float] | None:
        """(u, v, rms residual px) of a blob's centre in the hsv image's pixels, or None when
        the blob is not a ball. Outline points whose outside is felt are the ball's own edge;
        the rest is cut by an occluder (rod, player, line, wall). A blob against the felt all
        round (`min_felt_edge`), or one as large as a ball (`whole`: beside a wall or a rod,
        not under it), is a whole ball (also a blur streak): its centroid (cu, cv).
        Otherwise a circle of the ball's radius is fitted through the felt edge (Gauss-Newton
        from the centroid); too little of it, or a poor fit (a rod stub), is no ball."""
        points = contour.reshape(-1, 2).astype(np.float64)
        out = points - (cu, cv)
        norm = np.hypot(out[:, 0], out[:, 1])
        norm[norm == 0] = 1.0
        out /= norm[:, None]
        step = max(2.0, 0.2 * self.radius_px)
        height, width = hsv.shape[:2]
        qu = np.clip(np.rint(points[:, 0] + step * out[:, 0]).astype(np.intp), 0, width - 1)
        qv = np.clip(np.rint(points[:, 1] + step * out[:, 1]).astype(np.intp), 0, height - 1)
        outside = hsv[qv, qu]
        felt = np.all((outside >= self._felt_low) & (outside <= self._felt_high), axis=1)
        if whole or felt.mean() >= self.config.min_felt_edge:
            return cu, cv, 0.0
        edge = points[felt]
        if len(edge) < max(6, 0.15 * len(points)):
            return None
        angles = np.arctan2(out[felt, 1], out[felt, 0])
        if _angular_span(angles) < math.radians(90):
            return None
        radius = self.radius_px - 0.5  # outline points are boundary pixel centres
        c = np.array((cu, cv))
        for _ in range(8):
            d = edge - c
            dist = np.hypot(d[:, 0], d[:, 1])
            dist[dist == 0] = 1e-9
            jac = -d / dist[:, None]
            jtj = jac.T @ jac
            if abs(np.linalg.det(jtj)) < 1e-9:
                return None
            delta = np.linalg.solve(jtj, -jac.T @ (dist - radius))
            c = c + delta
            if abs(delta[0]) + abs(delta[1]) < 1e-3:
                break
        d = edge - c
        rms = float(np.sqrt(np.mean((np.hypot(d[:, 0], d[:, 1]) - radius) ** 2)))
        if rms > self.config.max_edge_residual * self.radius_px or \
                math.hypot(c[0] - cu, c[1] - cv) > self.radius_px:
            return None
        return float(c[0]), float(c[1]), rms


def _line_kernel(length: float, angle: float) -> np.ndarray:
    """A structuring element: a one-pixel line `length` px long at `angle` (radians)."""
    half = max(1, round(length / 2))
    kernel = np.zeros((2 * half + 1, 2 * half + 1), np.uint8)
    du, dv = half * math.cos(angle), half * math.sin(angle)
    cv2.line(kernel, (round(half - du), round(half - dv)), (round(half + du), round(half + dv)),
             1, 1)
    return kernel


def _angular_span(angles: np.ndarray) -> float:
    """The arc (radians) that a set of directions covers: 2 pi less the widest gap."""
    if len(angles) < 2:
        return 0.0
    ordered = np.sort(angles)
    gaps = np.diff(np.concatenate((ordered, ordered[:1] + 2 * math.pi)))
    return float(2 * math.pi - gaps.max())
