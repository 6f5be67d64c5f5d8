"""Lens distortion without a checkerboard: the field's straight features made straight.

The felt's four edges, the eight rods and the centre line are straight in the world, so they
are straight in an ideal (pinhole) picture; a barrel lens bows them. From one frame and the
field's four corners (given or detected), points are sampled along each feature:

- edges: the felt/wall step (field_detection.edge_step_points) along short pieces of each
  edge, placed where the current calibration (corners + lens so far) puts the edge;
- rods: the picture warped into the table frame through that calibration
  (calibration_check.warp_to_table), the rods placed as the self-check places them (their
  height above the felt through an elevation scale about the camera's nadir), then per strip
  across the field the least felt-like column near the rod, mapped back to the picture;
- the centre line, the same way, when it stands out.

Then OpenCV's radial model (k1, and k2 where it is well determined) with the principal point
at the image centre and the focal length the image diagonal is fitted so that, undistorted,
each feature's points lie on a line: scipy.optimize.least_squares on the points' distances to
their own fitted lines (each scaled back to picture pixels), soft_l1 loss as players and glare
give outliers. The sampling is repeated with the new lens (the rods are found better once the
edges are straight). k1 and the focal length trade off: only the mapping matters, and it is
what the tests compare.

No rclpy, no simulator: `foosball calibrate --lens plumb-line` and the tests call it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import pairwise

import cv2
import numpy as np
from scipy.optimize import least_squares

from foosball_core.calibration import Calibration, LensDistortion, field_corners
from foosball_core.table import Table
from foosball_vision.calibration_check import rod_profile, warp_to_table
from foosball_vision.field_detection import edge_step_points, felt_distance

EDGE_PIECES = 10  # short pieces per edge the step is sought along (a bowed edge)
FIRST_SEARCH = 0.03  # of the image diagonal: the step sought this far off the first guess
LATER_SEARCH = 0.008  # the same once a lens is known
EDGE_THRESHOLD = 40.0  # felt distance (field_detection units) of the edges' felt test
WARP_STEP = 0.002  # m per pixel of the table-frame warp the rods are found in
ROD_STRIPS = 24  # strips across the field, one point per rod and strip
ROD_WINDOW_PITCH = 0.15  # a rod's line sought this many rod pitches about its place
ROD_CONTRAST = 3.0  # a strip's peak, in robust spreads above the felt, at least
MAX_ELEVATION_SCALE = 1.3  # as calibration_check
MIN_FEATURE_POINTS = 8
ROBUST_SCALE_PX = 1.0  # soft_l1's f_scale: residuals beyond a pixel count less
PASSES = 3
K2_GAIN = 0.03  # k2 is kept when it lowers the rms this much (share) ...
K2_SIGMA = 3.0  # ... and is this many standard errors from 0
MIN_GAIN = 0.2  # share of the rms a lens must take off to be worth using
K1_BOUNDS = (-3.0, 3.0)  # with f the diagonal: a fisheye-ish k1 of -0.6 at f = w/2 is -2.4


@dataclass(frozen=True)
class PlumbLineEstimate:
    """The lens found, and how straight the features are without and with it (rms px of the
    points' distances to their lines, outliers beyond 5 median deviations left out)."""

    lens: LensDistortion
    rms_before_px: float
    rms_after_px: float
    features: int
    points: int
    k2_fitted: bool

    @property
    def k1(self) -> float:
        return self.lens.coefficients[0]

    @property
    def k2(self) -> float:
        return self.lens.coefficients[1]

    def summary(self) -> str:
        return (f'k1 {self.k1:.4f}, k2 {self.k2:.4f}'
                f'{"" if self.k2_fitted else " (not determined: 0)"}, f {self.focal:.0f} px; '
                f'{self.features} straight features ({self.points} points): '
                f'{self.rms_before_px:.2f} px rms off their lines without the lens, '
                f'{self.rms_after_px:.2f} px with it')

    @property
    def significant(self) -> bool:
        """Whether the lens straightens the features clearly (by MIN_GAIN): a picture whose
        lens bends them less than their own noise gives no trustworthy k1."""
        return self.rms_after_px <= (1 - MIN_GAIN) * self.rms_before_px

    @property
    def at_bound(self) -> bool:
        """Whether k1 ran to K1_BOUNDS: the features found do not determine the lens (too
        few, or not the field's straight lines: on a real wide-lens camera whose felt stops
        short of the walls the fit took k1 = 3 for a 3 % gain), so it is no estimate."""
        return min(abs(self.k1 - bound) for bound in K1_BOUNDS) < 1e-6

    @property
    def focal(self) -> float:
        return float(self.lens.camera_matrix[0, 0])


def default_camera_matrix(width: int, height: int) -> np.ndarray:
    """K with the principal point at the image centre and the focal length the diagonal."""
    focal = math.hypot(width, height)
    return np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2],
                     [0.0, 0.0, 1.0]])


def lens_of(k1: float, k2: float, width: int, height: int) -> LensDistortion:
    return LensDistortion(default_camera_matrix(width, height), (k1, k2, 0.0, 0.0, 0.0))


def edge_features(image: np.ndarray, calibration: Calibration, table: Table,
                  search_px: float, distance: np.ndarray) -> list[np.ndarray]:
    """Per felt edge, picture pixels of its felt/wall step."""
    length, width = table.field.length, table.field.width
    centre = calibration.table_to_pixel(np.array([length / 2, width / 2]))
    corners = field_corners(table)
    features = []
    for index in range(4):
        a, b = corners[index], corners[(index + 1) % 4]
        stops = calibration.table_to_pixel(
            a + np.linspace(0.04, 0.96, EDGE_PIECES + 1)[:, None] * (b - a))
        points = [edge_step_points(distance, p, q, centre, search_px, EDGE_THRESHOLD,
                                   samples=12, trim=0.0)
                  for p, q in pairwise(stops)]
        features.append(np.concatenate(points))
    return features


def rod_features(image: np.ndarray, calibration: Calibration,
                 table: Table) -> list[np.ndarray]:
    """Per rod (and the centre line) that stands out, picture pixels along its line."""
    length, width = table.field.length, table.field.width
    view = warp_to_table(image, calibration, table, step=WARP_STEP, x_margin=0.3 * length)
    profile = rod_profile(view, table)
    rod_xs = np.array(sorted({float(x) for x in np.asarray(table.rod_x_table).ravel()}))
    scale, nadir = _rod_placement(view, profile, rod_xs, length)
    lines = [(nadir + scale * (x - nadir)) for x in rod_xs] + [length / 2]
    window = max(2, round(ROD_WINDOW_PITCH * table.rod_x_pitch / view.step))
    strips = np.linspace(0.06 * width, 0.94 * width, ROD_STRIPS + 1)
    first, last = max(round(view.column(0.0)), 0), round(view.column(length))
    felt = view.distance[:, first:last]
    felt = felt[~np.isnan(felt)]
    level = float(np.median(felt))
    spread = max(1.4826 * float(np.median(np.abs(felt - level))), 0.5)
    features = []
    for x in lines:
        centre = round(view.column(x))
        low, high = max(centre - window, 0), min(centre + window + 1, view.distance.shape[1])
        if high - low < window:
            continue
        points = []
        for y0, y1 in pairwise(strips):
            rows = slice(max(round(view.row(y0)), 0), round(view.row(y1)))
            with warnings.catch_warnings():  # a strip off the picture: all NaN
                warnings.simplefilter('ignore', RuntimeWarning)
                column = np.nanmedian(view.distance[rows, low:high], axis=0)
            if np.all(np.isnan(column)):
                continue
            column = np.nan_to_num(column, nan=-np.inf)
            peak = int(np.argmax(column))
            if not 0 < peak < len(column) - 1 or column[peak] < level + ROD_CONTRAST * spread:
                continue
            a, b, c = column[peak - 1], column[peak], column[peak + 1]
            curved = np.isfinite(a) and np.isfinite(c) and a - 2 * b + c < 0
            at = low + peak + (0.5 * (a - c) / (a - 2 * b + c) if curved else 0.0)
            points.append((view.x0 + at * view.step, 0.5 * (y0 + y1)))
        if len(points) >= MIN_FEATURE_POINTS:
            features.append(calibration.table_to_pixel(np.array(points)))
    return features


def _rod_placement(view, profile: np.ndarray, rod_xs: np.ndarray,
                   length: float) -> tuple[float, float]:
    """(elevation scale m, nadir x) putting the rods on the profile's peaks, as the self-check
    fits them (calibration_check: a rod at x is seen at nadir + m (x - nadir))."""
    capped = np.nan_to_num(np.clip(profile, 0.0, 6.0), nan=0.0)
    smooth = cv2.GaussianBlur(capped.reshape(1, -1).astype(np.float32), (0, 0), 1.5).ravel()
    m, cx = np.meshgrid(np.linspace(1.0, MAX_ELEVATION_SCALE, 61),
                        np.linspace(-0.6, 1.6, 89) * length, indexing='ij')
    seen = cx[..., None] + m[..., None] * (rod_xs - cx[..., None])
    columns = (seen - view.x0) / view.step
    index = np.clip(np.rint(columns).astype(int), 0, len(smooth) - 1)
    score = np.where((columns >= 0) & (columns <= len(smooth) - 1), smooth[index], 0.0).sum(-1)
    best = np.unravel_index(np.argmax(score - 1e-3 * (m - 1)), score.shape)
    return float(m[best]), float(cx[best])


def straightness_residuals(features: list[np.ndarray], lens: LensDistortion | None
                           ) -> np.ndarray:
    """Per point, its distance (picture pixels) to the line fitted through its feature's
    undistorted points: the ideal distance scaled by the feature's length in the picture
    over its length undistorted (so that shrinking the picture gains nothing)."""
    residuals = []
    for points in features:
        ideal = points if lens is None else lens.undistort(points)
        centre = ideal.mean(axis=0)
        _, _, vt = np.linalg.svd(ideal - centre, full_matrices=False)
        distances = (ideal - centre) @ vt[1]
        extent_ideal = np.ptp((ideal - centre) @ vt[0])
        extent_raw = np.ptp((points - points.mean(axis=0)) @ vt[0])
        residuals.append(distances * (extent_raw / max(extent_ideal, 1e-9)))
    return np.concatenate(residuals) if residuals else np.zeros(0)


def fit_radial(features: list[np.ndarray], width: int, height: int,
               with_k2: bool) -> tuple[np.ndarray, np.ndarray]:
    """(k (k1[, k2]), standard errors) making the features straight."""
    def residual(k: np.ndarray) -> np.ndarray:
        k1, k2 = (k[0], k[1]) if with_k2 else (k[0], 0.0)
        return straightness_residuals(features, lens_of(k1, k2, width, height))

    start = np.zeros(2 if with_k2 else 1)
    bounds = ([K1_BOUNDS[0], -10.0], [K1_BOUNDS[1], 10.0]) if with_k2 else K1_BOUNDS
    result = least_squares(residual, start, loss='soft_l1', f_scale=ROBUST_SCALE_PX,
                           bounds=bounds, x_scale=0.1)
    jacobian = result.jac
    dof = max(len(result.fun) - len(start), 1)
    variance = float(np.median(result.fun ** 2)) * len(result.fun) / dof
    try:
        errors = np.sqrt(np.diag(np.linalg.inv(jacobian.T @ jacobian)) * variance)
    except np.linalg.LinAlgError:
        errors = np.full(len(start), np.inf)
    return result.x, errors


def _rms(residuals: np.ndarray) -> float:
    """Robust rms: of the points within 5 median deviations (players, glare left out)."""
    if residuals.size == 0:
        return float('nan')
    limit = 5 * 1.4826 * float(np.median(np.abs(residuals))) + 1e-9
    inliers = residuals[np.abs(residuals) <= limit]
    return float(np.sqrt(np.mean(inliers ** 2)))


def estimate_lens(image: np.ndarray, corners: np.ndarray, table: Table,
                  passes: int = PASSES) -> PlumbLineEstimate:
    """The lens of the camera that took `image` (BGR) from its straight features, the
    field's corners (picture pixels, calibration order) placing them. Raises ValueError when
    too few features are found."""
    height, width = image.shape[:2]
    corners = np.asarray(corners, float).reshape(4, 2)
    size = (table.field.length, table.field.width)
    diagonal = math.hypot(width, height)
    distance, _ = felt_distance(image)
    lens, features, k2_fitted = None, [], False
    for number in range(passes):
        calibration = Calibration.from_correspondences(field_corners(table), corners, width,
                                                       height, size, lens)
        search = (FIRST_SEARCH if lens is None else LATER_SEARCH) * diagonal
        features = [f for f in edge_features(image, calibration, table, search, distance)
                    if len(f) >= MIN_FEATURE_POINTS]
        if number > 0:
            features += rod_features(image, calibration, table)
        if len(features) < 2:
            raise ValueError(f'only {len(features)} straight features of the field found: '
                             'are the corners right?')
        try:
            k, _ = fit_radial(features, width, height, with_k2=False)
        except np.linalg.LinAlgError as error:
            raise ValueError(f'the straight features do not fit ({error}): are the corners '
                             'right?') from error
        k1, k2 = float(k[0]), 0.0
        k2_fitted = False
        if number == passes - 1 and len(features) >= 3:
            both, both_errors = fit_radial(features, width, height, with_k2=True)
            one = _rms(straightness_residuals(features, lens_of(k1, 0.0, width, height)))
            two = _rms(straightness_residuals(features, lens_of(*both, width, height)))
            if two < (1 - K2_GAIN) * one and abs(both[1]) > K2_SIGMA * both_errors[1]:
                k1, k2, k2_fitted = float(both[0]), float(both[1]), True
        lens = lens_of(k1, k2, width, height)
    before = _rms(straightness_residuals(features, None))
    after = _rms(straightness_residuals(features, lens))
    return PlumbLineEstimate(lens, before, after, len(features),
                             int(sum(len(f) for f in features)), k2_fitted)
