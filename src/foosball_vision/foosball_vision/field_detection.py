"""The field found in a picture, whatever the felt's colour, the resolution or the view.

The felt is the dominant colour around the image centre, not a fixed green band:

1. its colour is the median chromaticity (B, G, R) / (B + G + R) of a central window: a
   shadow or a lamp's hot spot changes the brightness, not the chromaticity;
2. "felt" is every pixel within a distance of that colour; the threshold is found by growing
   the felt region over rising thresholds (its area grows slowly while the felt fills in and
   jumps when it leaks into the surroundings: a grey floor beside pale felt; of the regions
   before that, the most convex, as a leak that does not jump still bulges), else Otsu's
   threshold of the distance histogram, never a fixed number;
3. a morphological closing with a kernel proportional to the image (rods, players and lines
   cut a 1080p felt into strips: a fixed 7 x 7 kernel does not join them), then the
   connected region containing the centre, its outline's convex hull;
4. four lines fitted to the hull's outline (its points split among the sides of the
   quadrilateral approxPolyDP finds, with an epsilon scaled to the perimeter), intersected
   and ordered in calibration order (`order_field_corners`; `detect_field_corners` settles
   which way the table lies by its rods);
5. each edge refined on the actual felt/wall step nearest the rough line (the half-way
   point of the felt distance across it, points off the line dropped), as
   field_corners.refine_field_corners does on the green synthetic field, here on the felt
   distance. An edge without a clear step (hidden behind a rod) keeps the rough line;
6. where not every edge shows that step (pale, nearly neutral felt: the Leonhart table's),
   the rough edges are first moved to the strongest straight line brightening outward near
   each (refine_edges_by_contrast: local contrast, not colour distance), an end edge found
   on the end rod moved past it to the wall (past_end_rods), each corner then placed where
   its two edges meet next to it (refine_corners_locally: a lens bows long edges), then
   step 5 again.

A felt end hidden behind the near wall (a camera above one goal end, the real Leonhart
footage) is found where the felt shows: its visible end, the wall's top edge, with the side
edges' lines extended to it. That is a few centimetres inside the felt's true end.

No rclpy, no simulator: `foosball calibrate` and the tests call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from foosball_vision.field_corners import (
    FieldNotFoundError,
    hull_quadrilateral,
    intersect_lines,
    line_through,
)

if TYPE_CHECKING:
    from foosball_vision.calibration_check import CalibrationCheck

CHROMA_SCALE = 300.0  # chromaticity differences to about Lab units
DARK_SHARE = 0.2  # of the felt's brightness: darker pixels are not felt (a goal mouth)
DARK_PENALTY = 100.0  # added to their distance
# The second felt model (detect_field_corners tries it where the check refuses the first): a
# pixel brighter than the felt is that much further from it per e-fold of brightness. The
# walls, rails and end panels of every table seen are brighter than its felt, and may share its
# chromaticity (StudentCV's teal felt and blue-grey walls); a shadow, darker, stays felt.
LIGHTNESS_WEIGHT = 80.0
FELT_MODELS = {'colour': 0.0, 'colour and lightness': LIGHTNESS_WEIGHT}
SECOND_MODEL_RODS_MISSED = 1  # rods the check may miss in the second model's field
CENTRE_WINDOW = 0.2  # of the image's width and height: where the felt's colour is sampled
THRESHOLD_RANGE = (3.0, 40.0)  # distance units: the felt threshold is kept within
THRESHOLD_STEP = 1.0  # between the thresholds the felt region is grown over
LEAK_GROWTH = 1.5  # the region's area growing this much in one step: it leaked
MASK_WIDTH = 640  # pixels across the picture the felt mask is made at
CLOSE_KERNEL = 0.03  # of the image's shorter side: joins felt strips cut by rods and players
MIN_FIELD_AREA = 0.08  # of the image: a smaller felt region is not the field
POLY_EPSILONS = (0.01, 0.02, 0.03, 0.05, 0.08)  # of the hull's perimeter, tried in turn
OUTLINE_SAMPLES = 60  # outline points lines are tried through; stretches of a side they cover
OUTLINE_INLIER = 0.0015  # of the image diagonal: outline points this near a line are on it
OUTLINE_BAND = 0.15  # of a side's length: the outline this near the hull's side is its own
OUTLINE_TANGENT = 3  # outline points either side its direction at a point is taken over
OUTLINE_SLOPE = 0.35  # tan of the angle to its side an outline point may run at (about 20 deg)
SIDE_TRIM = 0.1  # of each side's length, at each end: hull points near corners not fitted
EDGE_SEARCH = 0.006  # of the image diagonal: how far across the rough edge the step is sought
EDGE_SAMPLES = 120  # profiles across each edge
EDGE_WINDOW_PX = 1.5  # the windows either side of a step compared
MIN_EDGE_POINTS = 12
MIN_STEP = 6.0  # distance units: the least felt/wall step an edge point is taken from
STEP_SHARE = 0.4  # of the felt threshold: the same, relative
HOME_ENDS = ('left', 'right', 'top', 'bottom')
# Contrast refinement (real felt too pale for a colour step: the Leonhart table's):
CONTRAST_SEARCHES = (0.018, 0.003)  # of the image diagonal: the band searched, coarse then fine
CONTRAST_SAMPLES = 160  # points along each candidate line
CONTRAST_TRIM = 0.1  # of the edge's length at each end: corners (walls, goals) not scored
CONTRAST_CAP = 60.0  # grey levels per pixel: one glint does not make a line
# Corners from each edge's end next to them (a lens bows long edges: straight lines through
# whole edges miss the corners by the bow):
CORNER_SPAN = (0.03, 0.2)  # of an edge's length from a corner: the part fitted for it
CORNER_SEARCH = 0.006  # of the image diagonal: how far across the edge its step is sought
STRAIGHT_SIDE_SEARCH = 0.02  # the same, from straight_sides' lines (StudentCV's table: its
# wrong runs lie 20-30 px of 2121 off; at 0.03 the search reaches lit felt 65 px inside)
CORNER_SAMPLES = 40  # profiles across each edge end
CORNER_MIN_STEP = 6.0  # grey levels per pixel: the least brightening taken for the edge
CORNER_STEP_SHARE = 0.5  # of a profile's strongest brightening: a step counted as strong
CORNER_INLIER_PX = 1.0  # off the line: a step point counted on it
CORNER_MIN_POINTS = 8
# A fixed camera's frames (detect_field_over_frames): the median is trusted where
FRAMES_MIN_ACCEPTED = 0.5  # at least this share of the frames passes the self-check
FRAMES_MAX_SPREAD = 0.01  # of the diagonal: and their corners agree this well (the median)
# An end edge found on the end rod (the felt between it and the wall darker in the wall's
# shadow, left out of the felt region): a thin bright line with felt beyond it. Of the image
# diagonal unless said:
ROD_PROFILE_SPAN = (-0.01, 0.04)  # the median grey profile across an end edge
ROD_PEAK_NEAR = 0.006  # the line's brightening peaks within this of it
ROD_PEAK_SHARE = 1.5  # times the felt's grey: a peak that bright is a rod or a wall
FELT_AGAIN = (0.75, 1.35)  # times the felt's grey inside: felt again beyond the line
FELT_AGAIN_RUN = 0.004  # for at least this far
ROD_WIDTH = 0.012  # felt again within this of the line: the line was a rod
PAST_ROD_SEARCH = 0.009  # the wall's line is sought this far either side, beyond the rod


@dataclass(frozen=True)
class FieldDetection:
    """The field found: corners (4, 2) in calibration order (0,0), (L,0), (L,W), (0,W), the
    felt's colour (chromaticity B, G, R and brightness), the felt threshold and mask."""

    corners: np.ndarray
    felt_colour: np.ndarray
    threshold: float
    mask: np.ndarray
    rough_corners: np.ndarray
    edge_points: int  # felt/wall step points the refined edges were fitted through
    refined_edges: tuple[bool, ...] = ()  # per edge (0,0)-(L,0), ...: refined on its step
    check: CalibrationCheck | None = None  # detect_field_corners': its self-check
    felt_model: str = 'colour'  # FELT_MODELS: the felt distance the region was grown on


def felt_distance(image: np.ndarray, felt_colour: np.ndarray | None = None,
                  window: float = CENTRE_WINDOW,
                  lightness: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(per-pixel distance from the felt's colour, the felt's colour). The colour is the
    pixel's chromaticity (B, G, R) / (B + G + R), which a shadow does not change (the felt in
    a wall's shadow is still felt), scaled by CHROMA_SCALE to about Lab units; pixels darker
    than DARK_SHARE of the felt are not felt whatever their chromaticity (a black goal mouth).
    With `lightness` (FELT_MODELS) a pixel brighter than the felt is also that much further
    per e-fold of brightness. The felt's colour (chromaticity and brightness) is the median
    over the central window unless given."""
    bgr = image.astype(np.float32)
    brightness = bgr.sum(axis=2)
    chroma = bgr / np.maximum(brightness, 1.0)[..., None]
    if felt_colour is None:
        height, width = bgr.shape[:2]
        dv, du = round(height * window / 2), round(width * window / 2)
        rows = slice(height // 2 - dv, height // 2 + dv + 1)
        columns = slice(width // 2 - du, width // 2 + du + 1)
        felt_colour = np.append(np.median(chroma[rows, columns].reshape(-1, 3), axis=0),
                                np.median(brightness[rows, columns]))
    felt_colour = np.asarray(felt_colour, np.float32)
    distance = CHROMA_SCALE * np.sqrt(((chroma - felt_colour[:3]) ** 2).sum(axis=2))
    distance[brightness < DARK_SHARE * felt_colour[3]] += DARK_PENALTY
    if lightness > 0:
        brighter = np.log(np.maximum(brightness, 1.0) / max(float(felt_colour[3]), 1.0))
        distance += lightness * np.maximum(brighter, 0.0)
    return distance, felt_colour


def otsu_threshold(values: np.ndarray, top: float = THRESHOLD_RANGE[1]) -> float:
    """Otsu's threshold of values (felt distances) on a 0..top histogram, kept in
    THRESHOLD_RANGE."""
    scaled = np.clip(values / top * 255.0, 0, 255).astype(np.uint8)
    level, _ = cv2.threshold(scaled.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return float(np.clip(level / 255.0 * top, *THRESHOLD_RANGE))


def felt_mask(image: np.ndarray,
              lightness: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """(mask of the felt region containing the image centre (uint8, 0/255), felt colour,
    threshold for the edges' felt test). The region is grown over rising thresholds (at
    MASK_WIDTH pixels across, closed with a kernel proportional to the image): its area
    grows slowly while the felt fills in and jumps when it leaks into the surroundings.
    The threshold is Otsu's unless that region runs out of the picture over two of its
    borders: then, up to the last before the largest jump, the one whose region is most
    convex (a leak along a rod into a shirt, or into a lit bumper, bulges without a jump).
    `lightness`: felt_distance's."""
    height, width = image.shape[:2]
    scale = min(1.0, MASK_WIDTH / width)
    small = cv2.resize(image, (max(1, round(width * scale)), max(1, round(height * scale))),
                       interpolation=cv2.INTER_AREA) if scale < 1 else image
    distance, felt_colour = felt_distance(small, lightness=lightness)
    otsu = otsu_threshold(distance[distance < DARK_PENALTY])
    size = max(3, round(CLOSE_KERNEL * min(small.shape[:2])) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    thresholds = np.arange(THRESHOLD_RANGE[0], THRESHOLD_RANGE[1] + 1e-9, THRESHOLD_STEP)
    chosen = int(np.argmin(np.abs(thresholds - otsu)))
    regions = [_centre_region(distance <= t, kernel) for t in thresholds[:chosen + 1]]
    areas = np.array([region.sum() for region in regions], float)
    final, leaked = regions[chosen], False
    borders = int(final[0].any()) + int(final[-1].any()) + int(final[:, 0].any()) \
        + int(final[:, -1].any())
    if len(areas) > 1 and borders >= 2:  # leaked out of the picture: the last step before
        # the largest jump of a region already the field's size at least
        growth = np.where(areas[:-1] >= MIN_FIELD_AREA * distance.size,
                          areas[1:] / np.maximum(areas[:-1], 1.0), 0.0)
        jump = int(np.argmax(growth))
        if growth[jump] > LEAK_GROWTH:
            chosen = jump
            leaked = True
        # A leak that does not jump (into a lit bumper, along a rod into a shirt) still
        # bulges: the most convex region up to the chosen threshold is taken.
        convex = _most_convex(regions[:chosen + 1], MIN_FIELD_AREA * distance.size)
        if convex is not None and convex < chosen:
            chosen, leaked = convex, True
    mask = regions[chosen].astype(np.uint8) * 255
    if scale < 1:
        mask = cv2.resize(mask, (width, height), interpolation=cv2.INTER_LINEAR)
        mask = np.where(mask >= 128, 255, 0).astype(np.uint8)
    # The edges' felt test: the threshold that kept the region in, else the loosest (a felt
    # end in a wall's shadow is still felt; the step itself is judged by its contrast).
    return mask, felt_colour, float(thresholds[chosen] if leaked else THRESHOLD_RANGE[1])


def _most_convex(regions: list[np.ndarray], least_area: float) -> int | None:
    """Index of the region of at least `least_area` pixels whose outline fills most of its
    convex hull (of equals the later: the looser threshold); None if none is that large."""
    best, best_solidity = None, -1.0
    for index, region in enumerate(regions):
        if region.sum() < least_area:
            continue
        contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_SIMPLE)
        outline = max(contours, key=cv2.contourArea)
        solidity = cv2.contourArea(outline) / max(cv2.contourArea(cv2.convexHull(outline)), 1.0)
        if solidity >= best_solidity:
            best, best_solidity = index, solidity
    return best


def _centre_region(felt: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """The closed felt region holding most of the central window."""
    height, width = felt.shape
    closed = cv2.morphologyEx(felt.astype(np.uint8), cv2.MORPH_CLOSE, kernel)
    count, labels = cv2.connectedComponents(closed, connectivity=8)
    dv, du = round(height * CENTRE_WINDOW / 2), round(width * CENTRE_WINDOW / 2)
    window = labels[height // 2 - dv:height // 2 + dv + 1, width // 2 - du:width // 2 + du + 1]
    found = np.bincount(window.ravel(), minlength=count)
    found[0] = 0
    if found.max() == 0:
        return np.zeros_like(felt, bool)
    return labels == int(np.argmax(found))


def rough_quadrilateral(mask: np.ndarray) -> np.ndarray:
    """(4, 2) corners (in hull order) of four lines fitted to the felt region's hull."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise FieldNotFoundError('no felt-coloured region around the image centre')
    contour = max(contours, key=cv2.contourArea)
    if cv2.contourArea(contour) < MIN_FIELD_AREA * mask.size:
        raise FieldNotFoundError(f'the felt region around the centre covers under '
                                 f'{MIN_FIELD_AREA:.0%} of the image')
    hull = cv2.convexHull(contour)
    quad = hull_quadrilateral(hull, POLY_EPSILONS)
    if quad is None:
        raise FieldNotFoundError('the felt region is not a quadrilateral')
    # The hull densely (a point every pixel), each point given to the side it lies on.
    vertices = hull.reshape(-1, 2).astype(float)
    dense = np.concatenate([a + np.linspace(0, 1, max(2, int(np.linalg.norm(b - a))),
                                            endpoint=False)[:, None] * (b - a)
                            for a, b in zip(vertices, np.roll(vertices, -1, axis=0),
                                            strict=True)])
    lines = []
    for index in range(4):
        a, b = quad[index], quad[(index + 1) % 4]
        length, direction, normal = _side_axes(a, b)
        along = (dense - a) @ direction
        off = np.abs((dense - a) @ normal)
        near = ((along > SIDE_TRIM * length) & (along < (1 - SIDE_TRIM) * length)
                & (off < max(3.0, 0.02 * length)))
        points = dense[near] if near.sum() >= 2 else np.array([a, b])
        lines.append(line_through(points))
    return _corners_of(lines)


def _side_axes(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(length, unit direction, unit normal) of the side from a to b."""
    length = float(np.linalg.norm(b - a))
    direction = (b - a) / length
    return length, direction, np.array((-direction[1], direction[0]))


def straight_sides(mask: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Corners of four lines, each along the straight felt edge in its side's outline, not its
    hull: a bulge of the felt region (a goal mouth, the rings round a wall's rod holes) pulls
    the hull's side out, and a lit patch of felt cut out of the region makes a second, shorter
    straight run. Only outline running along the side counts (within OUTLINE_SLOPE: a ring's
    flanks would meet any line). Per side, of the lines through pairs of OUTLINE_SAMPLES such
    outline points, the one that holds most of the outline along the side (_covering_line:
    points within OUTLINE_INLIER of it, per OUTLINE_SAMPLES stretches), refitted through those
    points; a side without such a line keeps its own."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(float)
    tangent = np.roll(outline, -OUTLINE_TANGENT, axis=0) - np.roll(outline, OUTLINE_TANGENT,
                                                                     axis=0)
    inlier = OUTLINE_INLIER * math.hypot(*mask.shape[:2])
    corners = np.asarray(corners, float).reshape(4, 2)
    lines = []
    for index in range(4):
        a, b = corners[index], corners[(index + 1) % 4]
        length, direction, normal = _side_axes(a, b)
        along, off = (outline - a) @ direction, (outline - a) @ normal
        inside = ((along > SIDE_TRIM * length) & (along < (1 - SIDE_TRIM) * length)
                  & (np.abs(off) < OUTLINE_BAND * length)
                  & (np.abs(tangent @ normal) <= OUTLINE_SLOPE * np.abs(tangent @ direction)))
        line = _covering_line(outline[inside], along[inside] / length, inlier)
        lines.append(line if line is not None else (a, direction))
    return _corners_of(lines)


def _covering_line(points: np.ndarray, position: np.ndarray, inlier_px: float
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """straight_sides' line for one side (`position`: each point's share of the way along
    it): the one that holds most of the outline of most stretches (the sum over stretches of
    the share of the stretch's points on it), so that a line crossing from one straight run
    to another, holding a few points of each stretch, loses to the run that fills them. None
    where that sum is under a third of the stretches."""
    if len(points) < 2:
        return None
    span = 1 - 2 * SIDE_TRIM
    stretch = np.clip(((position - SIDE_TRIM) / span * OUTLINE_SAMPLES).astype(int),
                      0, OUTLINE_SAMPLES - 1)
    share = 1.0 / np.bincount(stretch, minlength=OUTLINE_SAMPLES)[stretch]
    sampled = points[np.linspace(0, len(points) - 1, min(OUTLINE_SAMPLES, len(points)))
                     .astype(int)]
    first, second = np.triu_indices(len(sampled), 1)
    direction = sampled[second] - sampled[first]
    length = np.linalg.norm(direction, axis=1)
    keep = length > inlier_px
    if not keep.any():
        return None
    first, direction, length = first[keep], direction[keep], length[keep]
    normal = np.column_stack((-direction[:, 1], direction[:, 0])) / length[:, None]
    offsets = np.abs(normal @ points.T - np.einsum('lk,lk->l', normal, sampled[first])[:, None])
    on_line = offsets <= inlier_px
    held = on_line.astype(np.float32) @ share.astype(np.float32)
    best = int(np.argmax(held))
    if held[best] < OUTLINE_SAMPLES / 3:
        return None
    return line_through(points[on_line[best]])


def _corners_of(lines: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    corners = []
    for index in range(4):
        point = intersect_lines(lines[index - 1], lines[index])
        if point is None:
            raise FieldNotFoundError('two field edges are parallel')
        corners.append(point)
    return np.array(corners)


def order_field_corners(corners: np.ndarray, length_sides: int,
                        home_end: str | None = None) -> np.ndarray:
    """The quadrilateral's corners in calibration order (0,0), (L,0), (L,W), (0,W).

    `length_sides` (0 or 1) says which pair of opposite sides runs along the table: sides
    (0-1, 2-3) or (1-2, 3-0) of the corners as given. The home end (x = 0) is `home_end` of
    the picture; by default the left end when the table lies across the picture, the bottom
    end when it runs up it (a camera above a goal end is taken to be above the home end). A
    camera above the table sees (0,0), (L,0), (L,W) turn anticlockwise on the screen."""
    corners = np.asarray(corners, float).reshape(4, 2)
    if length_sides not in (0, 1):
        raise ValueError(f'length_sides must be 0 or 1, got {length_sides!r}')
    start = 1 if length_sides == 0 else 0  # the ends: sides start-(start+1) and the opposite
    ends = [corners[[start, (start + 1) % 4]], corners[[(start + 2) % 4, (start + 3) % 4]]]
    middles = [end.mean(axis=0) for end in ends]
    along = middles[1] - middles[0]
    if home_end is None:
        home_end = 'left' if abs(along[0]) >= abs(along[1]) else 'bottom'
    if home_end not in HOME_ENDS:
        raise ValueError(f'home_end must be one of {HOME_ENDS}, got {home_end!r}')
    key = {'left': lambda m: m[0], 'right': lambda m: -m[0],
           'top': lambda m: m[1], 'bottom': lambda m: -m[1]}[home_end]
    home, away = ends if key(middles[0]) <= key(middles[1]) else ends[::-1]
    x_axis = away.mean(axis=0) - home.mean(axis=0)
    origin, far_side = home[0], home[1]
    y_axis = far_side - origin
    if x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] > 0:  # a mirror image: the other one
        origin, far_side = far_side, origin
    distances = np.linalg.norm(away - origin, axis=1)
    length_end, width_end = away[np.argmin(distances)], away[np.argmax(distances)]
    return np.array([origin, length_end, width_end, far_side])


def refine_edges(distance: np.ndarray, corners: np.ndarray, threshold: float,
                 search_px: float, edge_offset_px: float = 0.0
                 ) -> tuple[np.ndarray, int, tuple[bool, ...]]:
    """Corners to a fraction of a pixel from the felt/wall step across each edge of the
    quadrilateral (felt distance, felt inside), each line moved `edge_offset_px` into the
    field (a picture whose felt is drawn larger than it is: SYNTHETIC_EDGE_OFFSET_PX):
    (corners, points fitted, per edge whether it was refined). An edge that shows no clear
    step (hidden behind a rod or a wall) keeps the rough line."""
    corners = np.asarray(corners, float).reshape(4, 2)
    centre = corners.mean(axis=0)
    lines, used, refined_edges = [], 0, []
    for index in range(4):
        a, b = corners[index], corners[(index + 1) % 4]
        fitted = _fit_edge(distance, a, b, centre, search_px, threshold)
        if fitted is None:
            lines.append((a, (b - a) / np.linalg.norm(b - a)))
            refined_edges.append(False)
            continue
        point, unit, count = fitted
        outward = np.array((-unit[1], unit[0]))
        if np.dot(outward, point - centre) < 0:
            outward = -outward
        lines.append((point - edge_offset_px * outward, unit))
        used += count
        refined_edges.append(True)
    refined = _corners_of(lines)
    if np.abs(refined - corners).max() > 4 * search_px:
        raise FieldNotFoundError('refined field corners moved too far from the rough ones')
    return refined, used, tuple(refined_edges)


@dataclass(frozen=True)
class GreyContrast:
    """A picture's grey levels smoothed over a pixel and their slopes (d/du, d/dv, grey
    levels per pixel): what the contrast steps read, made once per picture (grey_contrast)."""

    smooth: np.ndarray
    du: np.ndarray
    dv: np.ndarray


def grey_contrast(image: np.ndarray) -> GreyContrast:
    """The GreyContrast of a BGR picture."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 1.0)
    return GreyContrast(smooth, cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3) / 8.0,
                        cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3) / 8.0)


def _contrast_line(contrast: GreyContrast, a: np.ndarray, b: np.ndarray,
                   outward: np.ndarray, search_px: float
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """The strongest line (its end points) within search_px of the segment a-b: every line
    through a + d0 n and b + d1 n (d0, d1 over the band, a pixel
    apart) scored by the mean brightening towards `outward` n along it (the felt is darker
    than the white wall face, the wall's lit top edge and the rod over the near end); None
    where nothing brightens outward."""
    length = float(np.linalg.norm(b - a))
    direction = (b - a) / length
    t = np.linspace(CONTRAST_TRIM, 1 - CONTRAST_TRIM, CONTRAST_SAMPLES)
    across = np.arange(-search_px, search_px + 1e-9, 1.0)
    points = a + (t * length)[:, None, None] * direction + across[None, :, None] * outward
    u, v = points[..., 0].astype(np.float32), points[..., 1].astype(np.float32)
    brightening = (cv2.remap(contrast.du, u, v, cv2.INTER_LINEAR) * outward[0]
                   + cv2.remap(contrast.dv, u, v, cv2.INTER_LINEAR) * outward[1])
    profile = np.clip(brightening, 0.0, CONTRAST_CAP)
    count = len(across)
    start, end = np.arange(count)[:, None, None], np.arange(count)[None, :, None]
    index = np.rint(start + (end - start) * t[None, None, :]).astype(int)
    score = profile[np.arange(len(t))[None, None, :], index].mean(axis=2)
    i0, i1 = np.unravel_index(int(np.argmax(score)), score.shape)
    if score[i0, i1] <= 0:
        return None
    return a + across[i0] * outward, b + across[i1] * outward


def _edge_axes(a: np.ndarray, b: np.ndarray,
               centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit direction from a to b, unit normal pointing away from `centre`) of a field edge."""
    direction = (b - a) / np.linalg.norm(b - a)
    outward = np.array((-direction[1], direction[0]))
    if np.dot(outward, (a + b) / 2 - centre) < 0:
        outward = -outward
    return direction, outward


def refine_edges_by_contrast(contrast: GreyContrast, corners: np.ndarray) -> np.ndarray:
    """Corners from the field's edges found as lines of local contrast, not colour distance
    (a pale, nearly neutral felt differs from white walls and a grey floor by its own noise):
    per edge the strongest straight line brightening outward within a band about it
    (_contrast_line), over a band of CONTRAST_SEARCHES[0] of the diagonal, then again over
    CONTRAST_SEARCHES[1] about the lines found. An edge with no such line keeps its line."""
    corners = np.asarray(corners, float).reshape(4, 2)
    diagonal = math.hypot(*contrast.smooth.shape)
    for share in CONTRAST_SEARCHES:
        centre = corners.mean(axis=0)
        lines = []
        for index in range(4):
            a, b = corners[index], corners[(index + 1) % 4]
            direction, outward = _edge_axes(a, b, centre)
            found = _contrast_line(contrast, a, b, outward, max(2.0, share * diagonal))
            if found is None:
                lines.append((a, direction))
                continue
            p0, p1 = found
            lines.append((p0, (p1 - p0) / np.linalg.norm(p1 - p0)))
        corners = _corners_of(lines)
    return corners


def past_end_rods(contrast: GreyContrast, corners: np.ndarray,
                  ends: tuple[int, int]) -> np.ndarray:
    """Corners with each end edge (edge k from corner k to k + 1, k in `ends`) that lies on
    the end rod moved to the wall beyond it: where the median grey profile across the edge
    peaks at the line (ROD_PEAK_SHARE times the felt inside) and returns to the felt's grey
    (FELT_AGAIN, for FELT_AGAIN_RUN) within ROD_WIDTH, the strongest line brightening outward
    beyond (refine_edges_by_contrast's search) replaces it. A rod lies 75 mm from each end:
    the felt between it and the wall, in the wall's shadow, may be left out of the felt
    region."""
    corners = np.asarray(corners, float).reshape(4, 2)
    diagonal = math.hypot(*contrast.smooth.shape)
    step = 0.5
    across = np.arange(ROD_PROFILE_SPAN[0] * diagonal, ROD_PROFILE_SPAN[1] * diagonal, step)
    centre = corners.mean(axis=0)
    lines = []
    for index in range(4):
        a, b = corners[index], corners[(index + 1) % 4]
        direction, outward = _edge_axes(a, b, centre)
        line = (a, direction)
        if index in ends:
            beyond = _felt_beyond_rod(contrast.smooth, a, b, outward, across, diagonal)
            if beyond is not None:
                search = PAST_ROD_SEARCH * diagonal
                shift = (beyond + search) * outward
                found = _contrast_line(contrast, a + shift, b + shift, outward, search)
                if found is not None:
                    line = (found[0], (found[1] - found[0]) / np.linalg.norm(found[1] - found[0]))
        lines.append(line)
    return _corners_of(lines)


def _felt_beyond_rod(smooth: np.ndarray, a: np.ndarray, b: np.ndarray, outward: np.ndarray,
                     across: np.ndarray, diagonal: float) -> float | None:
    """Pixels outward from the edge a-b to where the felt shows again beyond a thin bright
    line on it (past_end_rods' test); None where the edge is a wall."""
    along = np.linspace(CONTRAST_TRIM, 1 - CONTRAST_TRIM, CONTRAST_SAMPLES)[:, None, None]
    points = a + along * (b - a) + across[None, :, None] * outward
    profile = np.median(cv2.remap(smooth, points[..., 0].astype(np.float32),
                                  points[..., 1].astype(np.float32), cv2.INTER_LINEAR), axis=0)
    felt = float(np.median(profile[across <= -ROD_PEAK_NEAR * diagonal / 2]))
    near = np.abs(across) <= ROD_PEAK_NEAR * diagonal
    peak = int(np.argmax(np.where(near, profile, -np.inf)))
    if not profile[peak] >= ROD_PEAK_SHARE * felt:
        return None
    felt_again = (profile >= FELT_AGAIN[0] * felt) & (profile <= FELT_AGAIN[1] * felt)
    run = max(1, round(FELT_AGAIN_RUN * diagonal / (across[1] - across[0])))
    last = min(int(np.searchsorted(across, ROD_WIDTH * diagonal)), len(profile) - run)
    for start in range(peak + 1, last):
        if felt_again[start:start + run].all():
            return float(across[start])
    return None


def refine_corners_locally(contrast: GreyContrast, corners: np.ndarray,
                           search: float = CORNER_SEARCH) -> np.ndarray:
    """Each corner where its two edges meet next to it: each edge's line fitted only on the
    CORNER_SPAN of it nearest that corner, through the felt's end found by contrast (per
    profile the innermost strong brightening outward). A lens bows long edges (the Leonhart
    far edge by 9 px), and a line through a whole bowed edge misses both its corners; near a
    corner the edge is straight. An edge end without enough steps keeps its line. `search`:
    how far across each edge the step is sought, as a share of the image diagonal."""
    corners = np.asarray(corners, float).reshape(4, 2)
    search = max(2.0, search * math.hypot(*contrast.smooth.shape))
    centre = corners.mean(axis=0)
    refined = []
    for index in range(4):
        corner = corners[index]
        lines = []
        for other in (corners[index - 1], corners[(index + 1) % 4]):
            direction, outward = _edge_axes(corner, other, centre)
            points = _corner_step_points(contrast, corner, other, outward, search)
            line = _consensus_line(points)
            lines.append(line if line is not None else (corner, direction))
        point = intersect_lines(*lines)
        refined.append(corner if point is None else point)
    return np.array(refined)


def _corner_step_points(contrast: GreyContrast, corner: np.ndarray,
                        other: np.ndarray, outward: np.ndarray, search_px: float
                        ) -> np.ndarray:
    """(N, 2) the felt's end across the edge corner-other, in its CORNER_SPAN next to the
    corner: per profile (search_px either side, half a pixel apart) the innermost local
    maximum of brightening outward within CORNER_STEP_SHARE of the profile's strongest (the
    felt's own end, not a rod or a wall edge beyond it), to a fraction of a pixel."""
    edge = other - corner
    along = np.linspace(*CORNER_SPAN, CORNER_SAMPLES) * np.linalg.norm(edge)
    bases = corner + along[:, None] * (edge / np.linalg.norm(edge))
    step = 0.5
    across = np.arange(-search_px, search_px + 1e-9, step)
    points = bases[:, None, :] + across[None, :, None] * outward
    u, v = points[..., 0].astype(np.float32), points[..., 1].astype(np.float32)
    brightening = (cv2.remap(contrast.du, u, v, cv2.INTER_LINEAR) * outward[0]
                   + cv2.remap(contrast.dv, u, v, cv2.INTER_LINEAR) * outward[1])
    found = []
    for base, profile in zip(bases, brightening, strict=True):
        top = profile.max()
        if top < CORNER_MIN_STEP:
            continue
        inner = profile[1:-1]
        peaks = np.nonzero((inner >= CORNER_STEP_SHARE * top) & (inner >= profile[:-2])
                           & (inner >= profile[2:]))[0]
        if not len(peaks):
            continue
        k = int(peaks[0]) + 1
        before, at, after = profile[k - 1], profile[k], profile[k + 1]
        curvature = before - 2 * at + after
        shift = 0.5 * (before - after) / curvature if curvature != 0 else 0.0
        found.append(base + (across[k] + shift * step) * outward)
    return np.array(found).reshape(-1, 2)


def _consensus_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The line through the most points within CORNER_INLIER_PX (every pair tried: a rod's
    or a player's steps are outliers), refitted through them; None under CORNER_MIN_POINTS."""
    if len(points) < CORNER_MIN_POINTS:
        return None
    first, second = np.triu_indices(len(points), 1)
    direction = points[second] - points[first]
    length = np.hypot(direction[:, 0], direction[:, 1])
    usable = length > 1e-9
    first, direction, length = first[usable], direction[usable], length[usable]
    normal = np.column_stack((-direction[:, 1], direction[:, 0])) / length[:, None]
    offsets = np.abs(np.einsum('pk,pnk->pn', normal,
                               points[None, :, :] - points[first][:, None, :]))
    inliers = offsets <= CORNER_INLIER_PX
    best = int(np.argmax(inliers.sum(axis=1)))
    if inliers[best].sum() < CORNER_MIN_POINTS:
        return None
    return line_through(points[inliers[best]])


def edge_step_points(distance: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray,
                     search_px: float, threshold: float, samples: int = EDGE_SAMPLES,
                     trim: float = 0.08) -> np.ndarray:
    """(N, 2) pixels of the felt/wall step across the segment a-b (felt on the `centre` side):
    per profile across it, of the clear felt-to-not-felt steps the one nearest the segment,
    at the half-way level between the felt inside and the wall outside; profiles with no
    clear step (a player, a goal mouth, felt on both sides) give none."""
    direction = (b - a) / np.linalg.norm(b - a)
    normal = np.array((-direction[1], direction[0]))
    if np.dot(normal, (a + b) / 2 - centre) < 0:
        normal = -normal  # pointing out of the field
    length = float(np.linalg.norm(b - a))
    along = np.linspace(trim * length, (1 - trim) * length, samples)
    step = max(0.25, search_px / 40)
    across = np.arange(-search_px, search_px + 1e-9, step)
    points = a + along[:, None, None] * direction + across[None, :, None] * normal
    profiles = cv2.remap(distance, points[:, :, 0].astype(np.float32),
                         points[:, :, 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    window = max(2, round(EDGE_WINDOW_PX / step))
    kernel = np.ones(window) / window
    least = max(MIN_STEP, STEP_SHARE * threshold)
    found = []
    for row, profile in enumerate(profiles):
        means = np.convolve(profile, kernel, mode='valid')  # means[i]: profile[i:i + window]
        contrast = means[window:] - means[:-window]  # a step at k = i + window
        best = None
        for k in np.nonzero(contrast >= least)[0]:
            if 0 < k < len(contrast) - 1 and not (contrast[k] >= contrast[k - 1]
                                                  and contrast[k] >= contrast[k + 1]):
                continue
            at = k + window
            inner = float(np.median(profile[at - window:at]))
            outer = float(np.median(profile[at:at + window]))
            # The step nearest the rough edge: the hull holds the felt that a rod along an
            # end hides but for a thin strip.
            if inner <= threshold < outer and (best is None
                                               or abs(across[at]) < abs(across[best[0]])):
                best = (at, inner, outer)
        if best is None:
            continue
        at, inner, outer = best
        level = 0.5 * (inner + outer)
        crossing = None
        for k in range(max(at - window, 1), min(at + window, len(across) - 1)):
            if profile[k - 1] <= level < profile[k] and (
                    crossing is None or abs(k - at) < abs(crossing - at)):
                crossing = k
        if crossing is None:
            continue
        p0, p1 = profile[crossing - 1], profile[crossing]
        offset = across[crossing - 1] + (level - p0) / (p1 - p0) * step
        found.append(a + along[row] * direction + offset * normal)
    return np.array(found).reshape(-1, 2)


def _fit_edge(distance: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray,
              search_px: float, threshold: float
              ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(point, unit direction, points kept) of the line through the edge's step points
    (points off it dropped: players, goal mouths); None without enough of them."""
    edges = edge_step_points(distance, a, b, centre, search_px, threshold)
    if len(edges) < MIN_EDGE_POINTS:
        return None
    keep = np.ones(len(edges), bool)
    for _ in range(4):  # fit, drop points far off the line, refit
        point, unit = line_through(edges[keep])
        residual = np.abs((edges - point) @ np.array((-unit[1], unit[0])))
        limit = max(0.3, 3.0 * 1.4826 * float(np.median(residual[keep])))
        keep = residual <= limit
        if keep.sum() < MIN_EDGE_POINTS:
            return None
    point, unit = line_through(edges[keep])
    return point, unit, int(keep.sum())


def detect_field(image: np.ndarray, length_sides: int | None = None,
                 home_end: str | None = None, refine: bool = True,
                 edge_offset_px: float = 0.0, contrast: bool = True,
                 felt_model: str = 'colour') -> FieldDetection:
    """The field in a BGR picture: corners in calibration order (the module's steps).

    `length_sides` (0 or 1, order_field_corners) says which pair of the quadrilateral's
    sides runs along the table; None: the longer pair (detect_field_corners asks the rods).
    `felt_model` (FELT_MODELS): with 'colour and lightness' the felt region is grown on
    felt_distance with lightness, its sides are the straight parts of its outline
    (straight_sides), and each corner is then placed where the felt's end by contrast meets
    next to it (refine_corners_locally, within STRAIGHT_SIDE_SEARCH, then CORNER_SEARCH): the
    colour step is not sought, as the region may hold the wall faces."""
    found = _find_field(image, length_sides, refine, edge_offset_px, contrast, felt_model)
    return _in_calibration_order(found, length_sides, home_end)


@dataclass(frozen=True)
class _FoundField:
    """A field found, its corners not yet in calibration order (detect_field's two halves:
    the finding is the costly one, and the same for both ways the table may lie unless the
    end edges were moved past the end rods, which needs to know the ends: `sides_assumed`)."""

    corners: np.ndarray
    rough_corners: np.ndarray
    felt_colour: np.ndarray
    threshold: float
    mask: np.ndarray
    edge_points: int
    refined_edges: tuple[bool, ...]
    felt_model: str
    sides_assumed: int | None  # the length_sides the corners depend on; None: on neither


def _find_field(image: np.ndarray, length_sides: int | None, refine: bool,
                edge_offset_px: float, contrast: bool, felt_model: str) -> _FoundField:
    if image is None or image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 32:
        raise FieldNotFoundError('expected a BGR colour image of at least 32 x 32 pixels')
    if felt_model not in FELT_MODELS:
        raise ValueError(f'felt_model must be one of {list(FELT_MODELS)}, not {felt_model!r}')
    lightness = FELT_MODELS[felt_model]
    mask, felt_colour, threshold = felt_mask(image, lightness)
    if not mask.any():
        raise FieldNotFoundError('no felt-coloured region around the image centre')
    rough = rough_quadrilateral(mask)
    height, width = image.shape[:2]
    corners, used, refined, assumed = rough, 0, (False,) * 4, None
    if lightness > 0:  # the region's edge is not the felt's: its straight sides, then the
        # felt's own end by contrast next to each corner, sought wide, then near
        rough = straight_sides(mask, rough)
        corners = rough
        if refine:
            grey = grey_contrast(image)
            corners = refine_corners_locally(grey, rough, STRAIGHT_SIDE_SEARCH)
            corners = refine_corners_locally(grey, corners)
    elif refine:
        distance, _ = felt_distance(image, felt_colour)
        search = EDGE_SEARCH * math.hypot(width, height)
        corners, used, refined = refine_edges(distance, rough, threshold, search,
                                              edge_offset_px)
        if contrast and not all(refined):  # a felt too pale for its colour step: by contrast
            assumed = length_sides if length_sides is not None else _length_sides(rough)
            grey = grey_contrast(image)
            rough = refine_edges_by_contrast(grey, rough)
            rough = past_end_rods(grey, rough, (1, 3) if assumed == 0 else (0, 2))
            rough = refine_corners_locally(grey, rough)
            corners, used, refined = refine_edges(distance, rough, threshold, search,
                                                  edge_offset_px)
    return _FoundField(corners, rough, felt_colour, threshold, mask, used, refined, felt_model,
                       assumed)


def _in_calibration_order(found: _FoundField, length_sides: int | None,
                          home_end: str | None) -> FieldDetection:
    """The found field's corners (and its edges' refinement) in calibration order."""
    corners, refined = found.corners, found.refined_edges
    if length_sides is None:
        length_sides = _length_sides(corners)
    ordered = order_field_corners(corners, length_sides, home_end)
    index = [int(np.argmin(np.linalg.norm(corners - corner, axis=1))) for corner in ordered]
    # Ordered edge k (ordered[k] to ordered[k + 1]) is the found edge between index[k] and
    # index[k + 1], numbered by the lower end of the pair (mod 4).
    edges = tuple(refined[index[k]] if (index[k] + 1) % 4 == index[(k + 1) % 4]
                  else refined[index[(k + 1) % 4]] for k in range(4))
    return FieldDetection(ordered, found.felt_colour, found.threshold, found.mask,
                          found.rough_corners[index], found.edge_points, edges,
                          felt_model=found.felt_model)


def _length_sides(corners: np.ndarray) -> int:
    """Which pair of opposite sides is the longer (order_field_corners' `length_sides`)."""
    sides = [np.linalg.norm(corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    return 0 if sides[0] + sides[2] >= sides[1] + sides[3] else 1


def detect_field_corners(image: np.ndarray, table, home_end: str | None = None,
                         lens=None, edge_offset_px: float = 0.0) -> FieldDetection:
    """detect_field with the table's orientation settled by its rods: both ways the table
    could lie along the quadrilateral are checked (foosball_vision.calibration_check), and
    the one whose rods are found is kept (a quadrilateral seen end-on is nearly square).
    Where the check refuses that field (or none is found), the second felt model
    (FELT_MODELS) is tried the same way, and its field kept only where the check accepts it
    with at most SECOND_MODEL_RODS_MISSED rods not found (_sure): a fallback must be surer
    than the check's minimum (on the Leonhart frames the colour model refused, the second
    model's fields, 44 px off where lit felt fell out of the region, found 6 of 8 rods).

    With a `lens` (foosball_core.calibration.LensDistortion) the field is found in the
    undistorted picture: the corners returned are ideal (undistorted) pixels."""
    first_model, second_model = FELT_MODELS
    ideal, to_lens = undistorted_view(image, lens) if lens is not None else (image, None)

    def oriented(felt_model: str) -> FieldDetection:
        return _oriented_field(image, ideal, to_lens, table, home_end, lens, edge_offset_px,
                               felt_model)

    try:
        best = oriented(first_model)
    except FieldNotFoundError as error:
        try:
            second = oriented(second_model)
        except FieldNotFoundError:
            raise error from None
        return second if _sure(second) else _refused_as_fallback(second)
    if best.check.ok:
        return best
    try:
        second = oriented(second_model)
    except FieldNotFoundError:
        return best
    return second if _sure(second) else best


def _sure(detection: FieldDetection) -> bool:
    """The check accepts the field and finds all its rods but SECOND_MODEL_RODS_MISSED."""
    check = detection.check
    return check.ok and len(check.rod_errors_mm) >= check.rods - SECOND_MODEL_RODS_MISSED


def _refused_as_fallback(detection: FieldDetection) -> FieldDetection:
    """The second model's field with its check refusing it, if the check alone did not."""
    check = detection.check
    if not check.ok:
        return detection
    problem = (f'the second felt model\'s field has {len(check.rod_errors_mm)} of the '
               f'{check.rods} rods where the calibration puts them (a fallback needs '
               f'{check.rods - SECOND_MODEL_RODS_MISSED})')
    return replace(detection, check=replace(check, problems=(*check.problems, problem)))


def _oriented_field(image: np.ndarray, ideal: np.ndarray, to_lens: np.ndarray | None, table,
                    home_end: str | None, lens, edge_offset_px: float,
                    felt_model: str) -> FieldDetection:
    """detect_field_corners for one felt model: of the two ways the table could lie, the one
    whose rods the check finds most of. `ideal`, `to_lens`: undistorted_view's of `image`
    through `lens` (the image itself and None without one)."""
    from foosball_core.calibration import Calibration, field_corners
    from foosball_vision.calibration_check import check_calibration

    height, width = image.shape[:2]
    size = (table.field.length, table.field.width)
    best, best_key, found = None, None, None
    for length_sides in (0, 1):
        if found is None or found.sides_assumed is not None:  # else found for either way
            found = _find_field(ideal, length_sides, True, edge_offset_px, True, felt_model)
        detection = _in_calibration_order(found, length_sides, home_end)
        if to_lens is not None:
            detection = replace(detection, corners=_apply(to_lens, detection.corners),
                                rough_corners=_apply(to_lens, detection.rough_corners))
        calibration = Calibration.from_correspondences(field_corners(table), detection.corners,
                                                       width, height, size)
        if lens is not None:
            calibration = Calibration(calibration.homography, width, height, size, lens)
        check = check_calibration(image, calibration, table)
        corners = detection.corners
        sides = [np.linalg.norm(corners[(i + 1) % 4] - corners[i]) for i in range(4)]
        along = sides[0] + sides[2] - sides[1] - sides[3]  # (0,0)-(L,0) and (L,W)-(0,W)
        key = (len(check.rod_errors_mm), along)
        if best_key is None or key > best_key:
            best, best_key = replace(detection, check=check), key
    return best


@dataclass(frozen=True)
class FieldFromFrames:
    """The field found over several frames of one fixed camera (detect_field_over_frames)."""

    corners: np.ndarray  # (4, 2) calibration order: per corner the median of the accepted
    frame_index: int  # the accepted frame whose corners lie nearest the median
    accepted: int  # frames whose corners the self-check accepted
    tried: int
    spread_px: float  # median over the accepted of their corners' largest distance from it


def detect_field_over_frames(frames, table, home_end: str | None = None, lens=None,
                             edge_offset_px: float = 0.0) -> FieldFromFrames:
    """detect_field_corners on each frame of one fixed camera, the frames whose corners the
    self-check accepts kept, each corner their median: a player's arm, the ball or a leak
    spoils a frame's corner or two, not the same in every frame (Leonhart clip 01, tuned on:
    49-60 % of single frames within 5 px of the hand corners, every median of 15 frames
    within 2.9 px; held-out clip 02: 40 %, and 16 of 18 medians written within 5 px).
    FieldNotFoundError where the check accepts under FRAMES_MIN_ACCEPTED of the frames, or
    their corners lie a median over FRAMES_MAX_SPREAD of the diagonal from the median: then
    the frames do not agree on a field."""
    found, problems = [], []
    for index, frame in enumerate(frames):
        try:
            detection = detect_field_corners(frame, table, home_end, lens, edge_offset_px)
        except FieldNotFoundError as error:
            problems.append(str(error))
            continue
        if detection.check.ok:
            found.append((index, detection.corners))
        else:
            problems.append('; '.join(detection.check.problems))
    if not found:
        detail = f' (last: {problems[-1]})' if problems else ''
        raise FieldNotFoundError(f'no field the self-check accepts in any of {len(frames)} '
                                 f'frames{detail}')
    stacked = np.array([corners for _, corners in found])
    median = np.median(stacked, axis=0)
    distances = np.linalg.norm(stacked - median, axis=2).max(axis=1)
    nearest = int(np.argmin(distances))
    result = FieldFromFrames(median, found[nearest][0], len(found), len(frames),
                             float(np.median(distances)))
    height, width = frames[0].shape[:2]
    if len(found) < FRAMES_MIN_ACCEPTED * len(frames):
        raise FieldNotFoundError(f'the self-check accepts the field of only {len(found)} of '
                                 f'{len(frames)} frames')
    limit = FRAMES_MAX_SPREAD * math.hypot(width, height)
    if result.spread_px > limit:
        raise FieldNotFoundError(f'the frames disagree on the field: the accepted frames\' '
                                 f'corners lie a median {result.spread_px:.0f} px from their '
                                 f'median (over {limit:.0f} px)')
    return result


def undistorted_view(image: np.ndarray, lens) -> tuple[np.ndarray, np.ndarray]:
    """(the picture undistorted, scaled down about its centre so that all of it stays in
    view (a barrel lens' picture grows when undistorted), the 3x3 matrix from that view's
    pixels to the lens' ideal pixels)."""
    height, width = image.shape[:2]
    k = lens.camera_matrix
    border = np.concatenate([np.stack((np.linspace(0, width - 1, 50), np.full(50, v)), 1)
                             for v in (0, height - 1)]
                            + [np.stack((np.full(50, u), np.linspace(0, height - 1, 50)), 1)
                               for u in (0, width - 1)])
    ideal = lens.undistort(border) - k[:2, 2]
    scale = min(1.0, float(np.min(np.abs(np.array([width, height]) / 2
                                         / np.maximum(np.abs(ideal).max(axis=0), 1e-9)))))
    view = k.copy()
    view[0, 0] *= scale
    view[1, 1] *= scale
    view[0, 1] *= scale
    picture = cv2.undistort(image, k, np.array(lens.coefficients), None, view)
    return picture, k @ np.linalg.inv(view)


def _apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    mapped = np.column_stack((points, np.ones(len(points)))) @ matrix.T
    return mapped[:, :2] / mapped[:, 2:]
