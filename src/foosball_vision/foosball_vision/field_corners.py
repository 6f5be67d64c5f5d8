"""The green field's corners in a picture, and the line geometry both field finders share.

Plain numpy and OpenCV, no rclpy. Pixels follow OpenCV (u right, v down, integers at pixel
centres), as in foosball_sim.camera. The green field's quadrilateral (largest green contour,
convex hull, approxPolyDP), then every edge refined to a fraction of a pixel from the colour
step across it, and the corners intersected from the four fitted lines: the synthetic
camera's field, and given corners refined (`foosball calibrate --corners ... --refine`).
Felt of any colour, resolution or view: foosball_vision.field_detection, which fits its
lines with line_through, intersect_lines and hull_quadrilateral from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np


@dataclass(frozen=True)
class FieldColour:
    """HSV band of the field (the synthetic camera's green: hue 60)."""

    hsv_low: tuple[int, int, int] = (40, 60, 40)
    hsv_high: tuple[int, int, int] = (85, 255, 255)


# The synthetic camera fills the field with OpenCV's anti-aliased polygon fill, which draws it
# 0.6 to 1.0 px (0.77 px on average) larger all round than its calibration says; the ball
# (an anti-aliased circle) is drawn centred where the calibration puts it.
SYNTHETIC_EDGE_OFFSET_PX = 0.77


class FieldNotFoundError(ValueError):
    """No field quadrilateral in the image."""


def find_field_quadrilateral(image: np.ndarray, colour: FieldColour | None = None) -> np.ndarray:
    """(4, 2) rough pixels of the field's corners (to about a pixel), in calibration order
    (0,0), (L,0), (L,W), (0,W), assuming the synthetic camera's orientation: the home goal
    end on the left of the image, table y up the image."""
    colour = colour or FieldColour()
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, np.array(colour.hsv_low, np.uint8),
                       np.array(colour.hsv_high, np.uint8))
    # Close the gaps of the one-pixel lines and rods across the field, and the feet.
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (7, 7))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        raise FieldNotFoundError('no field-coloured region in the image')
    contour = max(contours, key=cv2.contourArea)
    image_area = image.shape[0] * image.shape[1]
    if cv2.contourArea(contour) < 0.05 * image_area:
        raise FieldNotFoundError(
            'the largest field-coloured region covers under 5 % of the image')
    quad = hull_quadrilateral(cv2.convexHull(contour), (0.01, 0.02, 0.03, 0.05, 0.08))
    if quad is None:
        raise FieldNotFoundError('the field region is not a quadrilateral')
    return order_corners(quad)


def hull_quadrilateral(hull: np.ndarray, fractions: tuple[float, ...]) -> np.ndarray | None:
    """(4, 2) corners of a convex hull simplified (approxPolyDP) with the first tolerance,
    as a share of its perimeter, that leaves four; None if none does."""
    perimeter = cv2.arcLength(hull, True)
    for fraction in fractions:
        approx = cv2.approxPolyDP(hull, fraction * perimeter, True)
        if len(approx) == 4:
            return approx.reshape(4, 2).astype(float)
    return None


def order_corners(points: Any) -> np.ndarray:
    """Four pixels in calibration order: (0,0) bottom-left, (L,0) bottom-right, (L,W)
    top-right, (0,W) top-left of the image (home goal end on the left)."""
    points = np.asarray(points, dtype=float).reshape(4, 2)
    by_u = points[np.argsort(points[:, 0], kind='stable')]
    left, right = by_u[:2], by_u[2:]
    bottom_left, top_left = left[np.argsort(-left[:, 1], kind='stable')]
    bottom_right, top_right = right[np.argsort(-right[:, 1], kind='stable')]
    return np.array([bottom_left, bottom_right, top_right, top_left])


def refine_field_corners(image: np.ndarray, corners: Any, edge_offset_px: float = 0.0,
                         search_px: float = 6.0) -> np.ndarray:
    """Corners to a fraction of a pixel: along each edge of the rough quadrilateral, find the
    half-way point of the colour step across it (field greenness G - (R + B) / 2 against the
    wall), fit a line through those points (dropping outliers: rods, feet, goal mouths),
    move it `edge_offset_px` into the field (for a picture whose field is drawn larger than
    it is, as the synthetic camera's: SYNTHETIC_EDGE_OFFSET_PX) and intersect neighbouring
    edges. Raises FieldNotFoundError when an edge has no clear step."""
    corners = np.asarray(corners, dtype=float).reshape(4, 2)
    bgr = image.astype(np.float32)
    greenness = bgr[:, :, 1] - 0.5 * (bgr[:, :, 0] + bgr[:, :, 2])
    centre = corners.mean(axis=0)
    lines = []
    for index in range(4):
        a, b = corners[index], corners[(index + 1) % 4]
        point, unit, outward = _fit_edge(greenness, a, b, centre, search_px)
        lines.append((point - edge_offset_px * outward, unit))
    refined = []
    for index in range(4):
        point = intersect_lines(lines[index - 1], lines[index])
        if point is None:
            raise FieldNotFoundError('two field edges are parallel')
        refined.append(point)
    refined = np.array(refined)
    if np.abs(refined - corners).max() > 2 * search_px:
        raise FieldNotFoundError('refined field corners moved too far from the rough ones')
    return refined


def _fit_edge(greenness: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray,
              search_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point, unit direction, outward unit normal) of the field edge near the segment a-b."""
    direction = (b - a) / np.linalg.norm(b - a)
    normal = np.array((-direction[1], direction[0]))
    if np.dot(normal, (a + b) / 2 - centre) < 0:
        normal = -normal  # pointing out of the field
    length = float(np.linalg.norm(b - a))
    along = np.arange(0.08 * length, 0.92 * length, 1.0)
    across = np.arange(-search_px, search_px + 1e-9, 0.25)
    points = a + along[:, None, None] * direction + across[None, :, None] * normal
    map_x = points[:, :, 0].astype(np.float32)
    map_y = points[:, :, 1].astype(np.float32)
    profiles = cv2.remap(greenness, map_x, map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    inside = np.median(profiles[:, :8], axis=1)
    outside = np.median(profiles[:, -8:], axis=1)
    contrast = inside - outside
    edges = []
    for row in np.nonzero(contrast > 20.0)[0]:
        level = 0.5 * (inside[row] + outside[row])
        profile = profiles[row]
        below = np.nonzero(profile < level)[0]
        if len(below) == 0 or below[0] == 0:
            continue
        k = below[0]  # first sample outside the level, walking out of the field
        p0, p1 = profile[k - 1], profile[k]
        offset = across[k - 1] + (p0 - level) / (p0 - p1) * (across[k] - across[k - 1])
        edges.append(a + along[row] * direction + offset * normal)
    if len(edges) < 10:
        raise FieldNotFoundError('a field edge shows no clear colour step')
    edges = np.array(edges)
    keep = np.ones(len(edges), bool)
    for _ in range(3):  # fit, drop points far off the line, refit
        point, unit = line_through(edges[keep])
        residual = np.abs((edges - point) @ np.array((-unit[1], unit[0])))
        threshold = max(0.3, 3.0 * np.median(residual[keep]))
        keep = residual <= threshold
        if keep.sum() < 10:
            raise FieldNotFoundError('a field edge is not straight')
    return (*line_through(edges[keep]), normal)


def line_through(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The total-least-squares line through (N, 2) points: (a point on it, its unit direction)."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    return centre, vt[0]


def intersect_lines(first: tuple[np.ndarray, np.ndarray],
                    second: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    """Where two (point, direction) lines cross; None for parallel ones."""
    (p, r), (q, s) = first, second
    cross = r[0] * s[1] - r[1] * s[0]
    if abs(cross) < 1e-9:
        return None
    t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / cross
    return p + t * r


def detect_field_corners(image: np.ndarray, colour: FieldColour | None = None,
                         edge_offset_px: float = 0.0) -> np.ndarray:
    """(4, 2) sub-pixel field corners in calibration order, found automatically."""
    return refine_field_corners(image, find_field_quadrilateral(image, colour), edge_offset_px)

