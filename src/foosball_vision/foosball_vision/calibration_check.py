"""Does a calibration fit the picture? The table's known geometry checked in the image.

A homography from four corners always exists, whatever quadrilateral was found: the strip
between two rods fits as well as the field. So the fitted field is checked against what the
table is (config/table.yaml):

- shape: the field's aspect in the image (mean length of the long edges over the short ones)
  against length / width, within ASPECT_TOLERANCE (perspective shortens a side by less);
- size: the field covers at least MIN_COVERAGE of the image;
- rod lines, the reprojection error: across the field, each rod is a line that is not felt
  (steel or its drawing, players on it). Where the calibration puts each rod, the least green
  line within ROD_SEARCH of it is found (greenness G - (R + B) / 2, averaged along the rod);
  its distance from the predicted line, in pixels, is that rod's reprojection error. A rod
  whose line does not stand out from the felt beside it, or lies more than MAX_ROD_ERROR_PX
  away, is not found; at least MIN_RODS_FOUND of them must be.

No rclpy, no simulator: the tracker's calibration CLI and tests call it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from foosball_core.calibration import Calibration
from foosball_core.table import Table

ASPECT_TOLERANCE = 0.25  # relative: tilt and lens shorten an edge by less than this
MIN_COVERAGE = 0.15  # of the image's area
ROD_SEARCH = 0.035  # m either side of a rod's predicted line (under half the rod pitch)
ROD_STEP = 0.0005  # m between samples across a rod
MAX_ROD_ERROR_PX = 3.0  # a rod's line this far from its predicted place is not that rod
MIN_ROD_CONTRAST = 6.0  # greenness: a rod's line is this much less green than the felt by it
MIN_RODS_FOUND = 0.75  # fraction of the table's rods


@dataclass(frozen=True)
class CalibrationCheck:
    """What the picture says about a calibration."""

    aspect: float  # the fitted field's in the image
    expected_aspect: float  # the table's: length / width
    coverage: float  # fraction of the image inside the fitted field
    rod_errors_px: dict[float, float] = field(default_factory=dict)  # rod x: error, found rods
    rods: int = 0  # rods of the table
    problems: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def reprojection_error_px(self) -> float:
        """Median distance of the found rod lines from where the calibration puts them."""
        return float(np.median(list(self.rod_errors_px.values()))) if self.rod_errors_px \
            else float('nan')

    def summary(self) -> str:
        found = len(self.rod_errors_px)
        text = (f'field aspect {self.aspect:.2f} (the table: {self.expected_aspect:.2f}), '
                f'{self.coverage:.0%} of the image, rod lines found {found} of {self.rods}')
        if found:
            text += f', reprojection error {self.reprojection_error_px:.2f} px (median)'
        return text


def check_calibration(image: np.ndarray, calibration: Calibration,
                      table: Table) -> CalibrationCheck:
    """Check `calibration` against `image` (BGR) and the table's geometry."""
    length, width = table.field.length, table.field.width
    corners = calibration.table_to_pixel(
        np.array([(0.0, 0.0), (length, 0.0), (length, width), (0.0, width)]))
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    long_edges, short_edges = (sides[0] + sides[2]) / 2, (sides[1] + sides[3]) / 2
    aspect = float(long_edges / max(short_edges, 1e-9))
    expected = length / width
    coverage = float(cv2.contourArea(corners.astype(np.float32))
                     / (image.shape[0] * image.shape[1]))
    problems = []
    if not abs(aspect / expected - 1.0) <= ASPECT_TOLERANCE:
        problems.append(f'the field found is {aspect:.2f} times as long as wide, the table '
                        f'{expected:.2f}')
    if not coverage >= MIN_COVERAGE:
        problems.append(f'the field found covers {coverage:.0%} of the image (under '
                        f'{MIN_COVERAGE:.0%})')
    rod_xs = sorted({float(x) for x in np.asarray(table.rod_x_table).ravel()})
    errors = {}
    greenness = _greenness(image)
    for rod_x in rod_xs:
        error = _rod_error_px(greenness, calibration, rod_x, width)
        if error is not None:
            errors[rod_x] = error
    if len(errors) < MIN_RODS_FOUND * len(rod_xs):
        problems.append(f'only {len(errors)} of the {len(rod_xs)} rods are lines where the '
                        'calibration puts them')
    return CalibrationCheck(aspect, expected, coverage, errors, len(rod_xs), tuple(problems))


def _greenness(image: np.ndarray) -> np.ndarray:
    bgr = image.astype(np.float32)
    return bgr[:, :, 1] - 0.5 * (bgr[:, :, 0] + bgr[:, :, 2])


def _rod_error_px(greenness: np.ndarray, calibration: Calibration, rod_x: float,
                  width: float) -> float | None:
    """Pixels between the rod's predicted line and the least green line near it, or None
    when no line stands out there."""
    offsets = np.arange(-ROD_SEARCH, ROD_SEARCH + ROD_STEP / 2, ROD_STEP)
    ys = np.linspace(0.1 * width, 0.9 * width, 48)
    xs, yy = np.meshgrid(rod_x + offsets, ys)
    pixels = calibration.table_to_pixel(np.stack((xs.ravel(), yy.ravel()), axis=1))
    inside = ((pixels[:, 0] >= 0) & (pixels[:, 0] <= greenness.shape[1] - 1)
              & (pixels[:, 1] >= 0) & (pixels[:, 1] <= greenness.shape[0] - 1))
    if inside.mean() < 0.9:
        return None  # the rod's place is (mostly) outside the image
    map_u = pixels[:, 0].reshape(xs.shape).astype(np.float32)
    map_v = pixels[:, 1].reshape(xs.shape).astype(np.float32)
    samples = cv2.remap(greenness, map_u, map_v, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
    # Per row the least green offset; a player's foot darkens a stretch of rows, the rod all.
    profile = np.median(samples, axis=0)
    lowest = int(np.argmin(profile))
    contrast = float(np.median(profile) - profile[lowest])
    if contrast < MIN_ROD_CONTRAST:
        return None
    at = calibration.table_to_pixel(np.array([(rod_x, width / 2),
                                              (rod_x + offsets[lowest], width / 2)]))
    error = float(np.linalg.norm(at[1] - at[0]))
    return error if error <= MAX_ROD_ERROR_PX else None
