"""Does a calibration fit the picture? The table's known geometry checked in the table frame.

A homography from four corners always exists, whatever quadrilateral was found: the strip
between two rods fits as well as the field. So the picture is warped into the table frame
through the calibration (its lens included), at TABLE_MM_PER_PX, and checked there against
what the table is (config/table.yaml), whatever the view (top-down, tilted, end-on, wide lens):

- orientation: a camera above the table sees the corners (0,0), (L,0), (L,W), (0,W) go round
  the other way from a mirror image; a mirrored order is refused;
- size: the field covers at least MIN_COVERAGE of the image;
- felt: the felt's colour is the field's own dominant colour (the median Lab colour inside the
  fitted field, not a fixed green); "not felt" is a Lab distance from it (lightness counted
  half, as light varies over a table) beyond a threshold set from the felt's own spread.
  Inside each edge the warped strip is mostly felt, outside it (the walls, the goals) mostly
  not: a field fitted too small, too large or shifted has felt on both sides of an edge;
- rods: each rod is a straight line across the field that is not felt (steel, its players).
  Per column of the warp, the median of the not-felt distance over the field's width is the
  rod profile (tolerant of players, lines, glare and white or grey felt). The rods are above
  the felt (player axis height): seen from a camera at height H over the table point
  (cx, cy), a rod at x appears on the felt plane at cx + m (x - cx), m = H / (H - h) >= 1.
  The (m, cx) that puts all rods on profile peaks is found, then each rod's peak near its
  place; its distance in mm is that rod's error. The nadir cx is the camera pose's, from the
  homography, where it gives one: with cx free, a shift of the whole field is the same as
  the parallax of a camera far off the table's centre, and a field shifted by part of a rod
  pitch fits. A rod whose line does not stand out, or lies more than MAX_ROD_ERROR_PITCH rod
  pitches away, is not found; MIN_RODS_FOUND must be.

No rclpy, no simulator: the calibration CLI and the tests call it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from foosball_core.calibration import Calibration
from foosball_core.table import Table

TABLE_MM_PER_PX = 2.0  # resolution of the table-frame warp
MIN_COVERAGE = 0.10  # of the image's area
WARP_END_MARGIN = 0.3  # of the field length, warped beyond each end (rods seen past the ends)
PROFILE_ROWS = (0.1, 0.9)  # share of the field width the rod profile takes its median over
MAX_ELEVATION_SCALE = 1.3  # m = H / (H - h): a camera at least ~4 rod heights above the felt
CAMERA_X_RANGE = (-0.6, 1.6)  # field lengths: the nadir's range where the homography says none
AFFINE_LIMIT = 0.01  # a homography whose depth changes less over the field: straight above
NEAR_AFFINE_LIMIT = 0.03  # ...less than this, and no focal length fits: straight above too
FOCAL_AGREEMENT = 1.5  # the two focal-length conditions must agree this well (ratio)
NADIR_TOLERANCE = 0.08  # field lengths: the camera's nadir (from the homography) is this sure
ROD_REFINE_PITCH = 0.15  # a rod's peak is looked for this many pitches about its fitted place
FIT_CANDIDATES = 40  # best-scoring (elevation, nadir) fits whose rods are counted
MAX_ROD_ERROR_PITCH = 0.06  # a rod this far (9 mm at 150 mm pitch) from its place: not found
MIN_ROD_CONTRAST = 3.0  # a rod's profile peak, in robust spreads of the profile above its level
MIN_RODS_FOUND = 0.75  # fraction of the table's rods
FELT_THRESHOLD_FLOOR = 10.0  # Lab units: never call closer colours not felt
FELT_THRESHOLD_SPREAD = 4.0  # robust spreads of the felt's own distances
EDGE_BAND = (0.012, 0.035)  # m, the strips inside and outside each edge that are compared
MIN_FELT_INSIDE = 0.5  # share of felt in the strip inside an edge
MAX_FELT_OUTSIDE = 0.5  # share of felt in the strip outside an edge
LIGHTNESS_WEIGHT = 0.5  # in the Lab distance from the felt


@dataclass(frozen=True)
class CalibrationCheck:
    """What the picture says about a calibration."""

    coverage: float  # fraction of the image inside the fitted field
    rod_errors_mm: dict[float, float] = field(default_factory=dict)  # rod x: error, found rods
    rod_errors_px: dict[float, float] = field(default_factory=dict)  # the same in image pixels
    rods: int = 0  # rods of the table
    elevation_scale: float = 1.0  # m of the rods' fit (1: seen from straight above, far away)
    edges_ok: int = 0  # of the 4 field edges, those with felt inside and none outside
    felt_share: float = 0.0  # of the fitted field that is felt
    problems: tuple[str, ...] = ()
    nadir_x: float | None = None  # the camera's table x the rods were fitted with; None:
    # unknown (fitted with the rods), so a field shifted along the table can pass too

    @property
    def shift_decided(self) -> bool:
        """Whether the camera's place is known (camera_nadir_x): without it a field shifted
        along the table by half a rod pitch can pass (with it, on the real pictures, half a
        pitch was refused, a quarter on an oblique view not always)."""
        return self.nadir_x is not None

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def reprojection_error_mm(self) -> float:
        """Median distance of the found rod lines from where the calibration puts them."""
        values = list(self.rod_errors_mm.values())
        return float(np.median(values)) if values else float('nan')

    @property
    def reprojection_error_px(self) -> float:
        values = list(self.rod_errors_px.values())
        return float(np.median(values)) if values else float('nan')

    def summary(self) -> str:
        found = len(self.rod_errors_mm)
        text = (f'{self.coverage:.0%} of the image, felt {self.felt_share:.0%} of the field, '
                f'edges {self.edges_ok} of 4, rod lines found {found} of {self.rods}')
        if found:
            text += (f', reprojection error {self.reprojection_error_mm:.1f} mm '
                     f'({self.reprojection_error_px:.2f} px, median)')
        return text


@dataclass(frozen=True)
class TableView:
    """The picture warped into the table frame: pixel (i, j) is table point
    (x0 + j * step, y0 + i * step); `distance` is each pixel's Lab distance from the felt
    (NaN where the warp leaves the image)."""

    image: np.ndarray
    distance: np.ndarray
    x0: float
    y0: float
    step: float
    felt_lab: np.ndarray
    threshold: float

    def column(self, x: float) -> float:
        return (x - self.x0) / self.step

    def row(self, y: float) -> float:
        return (y - self.y0) / self.step


def warp_to_table(image: np.ndarray, calibration: Calibration, table: Table,
                  step: float = TABLE_MM_PER_PX / 1000, x_margin: float = 0.0,
                  y_margin: float = 0.0) -> TableView:
    """The picture in the table frame at `step` metres per pixel, over the field and margins
    (metres) beyond its ends and sides, with the felt colour taken inside the field."""
    length, width = table.field.length, table.field.width
    xs = np.arange(-x_margin, length + x_margin + step / 2, step)
    ys = np.arange(-y_margin, width + y_margin + step / 2, step)
    grid_x, grid_y = np.meshgrid(xs, ys)
    pixels = calibration.table_to_pixel(np.stack((grid_x.ravel(), grid_y.ravel()), axis=1))
    map_u = pixels[:, 0].reshape(grid_x.shape).astype(np.float32)
    map_v = pixels[:, 1].reshape(grid_x.shape).astype(np.float32)
    height, width_px = image.shape[:2]
    outside = ((map_u < 0) | (map_u > width_px - 1) | (map_v < 0) | (map_v > height - 1))
    warped = cv2.remap(image, map_u, map_v, cv2.INTER_AREA if step > 0.003 else cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    lab = cv2.cvtColor(warped, cv2.COLOR_BGR2LAB).astype(np.float32)
    inside = ((grid_x >= 0) & (grid_x <= length) & (grid_y >= 0) & (grid_y <= width)
              & ~outside)
    felt = np.median(lab[inside], axis=0) if inside.any() else np.full(3, 128.0)
    weights = np.array([LIGHTNESS_WEIGHT, 1.0, 1.0], np.float32)
    distance = np.sqrt((((lab - felt) * weights) ** 2).sum(axis=2))
    distance[outside] = np.nan
    inner = distance[inside]
    spread = 1.4826 * float(np.median(np.abs(inner - np.median(inner)))) if inner.size else 0.0
    threshold = max(FELT_THRESHOLD_FLOOR,
                    float(np.median(inner)) + FELT_THRESHOLD_SPREAD * spread if inner.size
                    else FELT_THRESHOLD_FLOOR)
    return TableView(warped, distance, -x_margin, -y_margin, step, felt, threshold)


def check_calibration(image: np.ndarray, calibration: Calibration,
                      table: Table) -> CalibrationCheck:
    """Check `calibration` against `image` (BGR, the picture the calibration maps) and the
    table's geometry, in the table frame."""
    length, width = table.field.length, table.field.width
    corners = calibration.table_to_pixel(
        np.array([(0.0, 0.0), (length, 0.0), (length, width), (0.0, width)]))
    coverage = float(abs(cv2.contourArea(corners.astype(np.float32)))
                     / (image.shape[0] * image.shape[1]))
    problems = []
    if _orientation(calibration, length, width) > 0:
        problems.append('the corners go round the wrong way (a mirror image): list them '
                        '(0,0), (L,0), (L,W), (0,W) as a camera above the table sees them')
    if not coverage >= MIN_COVERAGE:
        problems.append(f'the field found covers {coverage:.0%} of the image (under '
                        f'{MIN_COVERAGE:.0%})')
    margin = WARP_END_MARGIN * length
    view = warp_to_table(image, calibration, table, x_margin=margin,
                         y_margin=EDGE_BAND[1] + 0.005)
    felt = view.distance <= view.threshold
    in_field = _table_mask(view, 0.0, length, 0.0, width)
    felt_share = float(felt[in_field].mean()) if in_field.any() else 0.0
    edges_ok, _ = _check_edges(view, felt, length, width)  # reported, not judged: pale felt
    nadir = camera_nadir_x(calibration, image.shape[1], image.shape[0], length)
    errors_mm, scale = _rod_errors(view, table, nadir)
    rod_xs = sorted({float(x) for x in np.asarray(table.rod_x_table).ravel()})
    if len(errors_mm) < MIN_RODS_FOUND * len(rod_xs):
        problems.append(f'only {len(errors_mm)} of the {len(rod_xs)} rods are lines where the '
                        'calibration puts them')
    errors_px = {}
    for rod_x, error in errors_mm.items():
        at = calibration.table_to_pixel(np.array([(rod_x, width / 2),
                                                  (rod_x + error / 1000, width / 2)]))
        errors_px[rod_x] = float(np.linalg.norm(at[1] - at[0]))
    return CalibrationCheck(coverage, errors_mm, errors_px, len(rod_xs), scale, edges_ok,
                            felt_share, tuple(problems), nadir)


def _orientation(calibration: Calibration, length: float, width: float) -> float:
    """Sign of the table-to-image Jacobian at the field centre: negative for a camera above."""
    step = 0.01
    points = calibration.table_to_pixel(np.array([(length / 2, width / 2),
                                                  (length / 2 + step, width / 2),
                                                  (length / 2, width / 2 + step)]))
    du, dv = points[1] - points[0], points[2] - points[0]
    return float(du[0] * dv[1] - du[1] * dv[0])


def _table_mask(view: TableView, x_low: float, x_high: float, y_low: float,
                y_high: float) -> np.ndarray:
    rows, cols = view.distance.shape
    xs = view.x0 + view.step * np.arange(cols)
    ys = view.y0 + view.step * np.arange(rows)
    inside_x = (xs >= x_low) & (xs <= x_high)
    inside_y = (ys >= y_low) & (ys <= y_high)
    return (inside_y[:, None] & inside_x[None, :]) & ~np.isnan(view.distance)


def _check_edges(view: TableView, felt: np.ndarray, length: float,
                 width: float) -> tuple[int, list[str]]:
    """Per edge: felt in the strip inside, not felt in the strip outside (where the picture
    shows it)."""
    near, far = EDGE_BAND
    strips = {
        'x = 0 (home end)': ((near, far, 0.1 * width, 0.9 * width),
                             (-far, -near, 0.1 * width, 0.9 * width)),
        'x = L (away end)': ((length - far, length - near, 0.1 * width, 0.9 * width),
                             (length + near, length + far, 0.1 * width, 0.9 * width)),
        'y = 0 side': ((0.05 * length, 0.95 * length, near, far),
                       (0.05 * length, 0.95 * length, -far, -near)),
        'y = W side': ((0.05 * length, 0.95 * length, width - far, width - near),
                       (0.05 * length, 0.95 * length, width + near, width + far)),
    }
    good, problems = 0, []
    for name, (inner, outer) in strips.items():
        inner_mask, outer_mask = _table_mask(view, *inner), _table_mask(view, *outer)
        inside = float(felt[inner_mask].mean()) if inner_mask.sum() > 20 else 1.0
        outside = float(felt[outer_mask].mean()) if outer_mask.sum() > 20 else 0.0
        if inside < MIN_FELT_INSIDE:
            problems.append(f'the field edge {name} has little felt inside it ({inside:.0%})')
        elif outside > MAX_FELT_OUTSIDE:
            problems.append(f'the felt goes on beyond the field edge {name} ({outside:.0%} of '
                            'the strip outside it is felt)')
        else:
            good += 1
    return good, problems


def rod_profile(view: TableView, table: Table) -> np.ndarray:
    """Per warp column the median over the field's width of the not-felt distance,
    normalised: (value - level) / robust spread."""
    width = table.field.width
    low, high = (round(view.row(f * width)) for f in PROFILE_ROWS)
    band = view.distance[max(low, 0):high]
    with np.errstate(all='ignore'):
        valid = np.mean(~np.isnan(band), axis=0) > 0.6
        profile = np.where(valid, np.nanmedian(np.where(np.isnan(band), np.inf, band), axis=0),
                           np.nan)
    profile[~np.isfinite(profile)] = np.nan
    # Level and spread of the felt between the rods: the columns over the field alone.
    first, last = int(np.ceil(view.column(0.0))), int(view.column(table.field.length))
    field_columns = profile[max(first, 0):last + 1]
    level = np.nanmedian(field_columns)
    spread = 1.4826 * np.nanmedian(np.abs(field_columns - level))
    spread = max(float(spread), 0.5)
    return (profile - level) / spread


def camera_nadir_x(calibration: Calibration, width: int, height: int,
                   field_length: float = 1.0) -> float | None:
    """Table x under the camera, from the homography: the camera's pose through the focal
    length that makes the homography's columns orthonormal rotations (principal point at the
    lens' or the image's centre). An (almost) affine homography is a camera straight above
    its principal point, whatever the focal length; so is one whose depth changes by under
    NEAR_AFFINE_LIMIT over the field where no focal length fits (a cropped picture). None
    when the two conditions on the focal length disagree on a tilted view (a cropped or
    resized picture, corners off), or put the camera beyond CAMERA_X_RANGE: the nadir is
    unknown."""
    if calibration.lens is not None:
        cx, cy = calibration.lens.camera_matrix[0, 2], calibration.lens.camera_matrix[1, 2]
    else:
        cx, cy = (width - 1) / 2, (height - 1) / 2
    shift = np.array([[1.0, 0.0, -cx], [0.0, 1.0, -cy], [0.0, 0.0, 1.0]])
    h = shift @ calibration.homography
    h1, h2 = h[:, 0], h[:, 1]
    size = max(width, height)
    focal = float(size)
    perspective = max(abs(h1[2]), abs(h2[2])) * field_length  # relative depth change
    if perspective > AFFINE_LIMIT:
        focal = _focal_length(h1, h2, size)
        if focal is None:
            # No focal length makes the columns rotations (a cropped picture, a lens left
            # out): a depth that changes this little is still a camera looking straight down.
            if perspective > NEAR_AFFINE_LIMIT:
                return None
            focal = float(size)
    k = np.diag((focal, focal, 1.0))
    m = np.linalg.inv(k) @ h
    scale = 2.0 / (np.linalg.norm(m[:, 0]) + np.linalg.norm(m[:, 1]))
    r1, r2, t = m[:, 0] * scale, m[:, 1] * scale, m[:, 2] * scale
    u, _, vt = np.linalg.svd(np.column_stack((r1, r2, np.cross(r1, r2))))
    rotation = u @ vt
    nadir = float((-rotation.T @ t)[0])
    # A pose beyond the range searched without one is not trusted (the visible end of a
    # felt hidden by the near wall put a tournament camera 4.4 m behind the table): unknown.
    low, high = CAMERA_X_RANGE
    return nadir if low * field_length <= nadir <= high * field_length else None


def _focal_length(h1: np.ndarray, h2: np.ndarray, size: int) -> float | None:
    """The focal length (px) that makes the homography's first two columns `h1`, `h2` (the
    principal point at the origin) orthogonal and of one length; None where the two
    conditions disagree by more than FOCAL_AGREEMENT or give none in 0.2-5 image sizes."""
    a = np.array([h1[0] * h2[0] + h1[1] * h2[1],
                  h1[0] ** 2 + h1[1] ** 2 - h2[0] ** 2 - h2[1] ** 2])
    b = np.array([h1[2] * h2[2], h1[2] ** 2 - h2[2] ** 2])
    estimates = [-b[i] / a[i] for i in range(2)
                 if abs(a[i]) > 1e-6 * float(np.abs(a).max())
                 and abs(b[i]) > 0.05 * float(np.abs(b).max())]
    inverse_f2 = -float(a @ b) / float(a @ a)
    if (not estimates or inverse_f2 <= 0 or min(estimates) <= 0
            or max(estimates) / min(estimates) > FOCAL_AGREEMENT ** 2):
        return None
    focal = 1.0 / np.sqrt(inverse_f2)
    return focal if 0.2 * size <= focal <= 5.0 * size else None


def _rod_errors(view: TableView, table: Table,
                nadir: float | None) -> tuple[dict[float, float], float]:
    """Rod x: mm between each found rod line and its place (the fitted elevation included),
    and the fitted elevation scale m."""
    rod_xs = np.array(sorted({float(x) for x in np.asarray(table.rod_x_table).ravel()}))
    profile = rod_profile(view, table)
    if np.all(np.isnan(profile)):
        return {}, 1.0
    capped = np.nan_to_num(np.clip(profile, 0.0, 2 * MIN_ROD_CONTRAST), nan=0.0)
    # A little blur so that the coarse search does not miss a thin peak between samples.
    smooth = cv2.GaussianBlur(capped.reshape(1, -1).astype(np.float32), (0, 0), 1.5).ravel()
    length = table.field.length
    scales = np.linspace(1.0, MAX_ELEVATION_SCALE, 61)
    if nadir is None:  # the camera's place unknown: any nadir along and beyond the table
        nadirs = np.linspace(CAMERA_X_RANGE[0], CAMERA_X_RANGE[1], 89) * length
    else:
        nadirs = nadir + np.linspace(-NADIR_TOLERANCE, NADIR_TOLERANCE, 9) * length
    m, cx = np.meshgrid(scales, nadirs, indexing='ij')
    seen = cx[..., None] + m[..., None] * (rod_xs - cx[..., None])  # (scales, nadirs, rods)
    columns = (seen - view.x0) / view.step
    index = np.clip(np.rint(columns).astype(int), 0, len(smooth) - 1)
    score = np.where((columns >= 0) & (columns <= len(smooth) - 1), smooth[index], 0.0).sum(-1)
    # Of the best-scoring fits, the one that puts most rods on their lines (a fit can score
    # by a few rods on their peaks while the rest fall off theirs); among equals the higher
    # score, then the least elevation (a flat picture gives m = 1).
    ranked = np.argsort(-(score - 1e-3 * (m - 1)), axis=None, kind='stable')[:FIT_CANDIDATES]
    best_errors, best_scale, best_key = {}, 1.0, None
    for flat in ranked:
        at = np.unravel_index(flat, score.shape)
        errors = _found_rods(view, table, profile, rod_xs, float(m[at]), float(cx[at]))
        key = (len(errors), float(score[at]))
        if best_key is None or key > best_key:
            best_errors, best_scale, best_key = errors, float(m[at]), key
    return best_errors, best_scale


def _found_rods(view: TableView, table: Table, profile: np.ndarray, rod_xs: np.ndarray,
                scale: float, nadir: float) -> dict[float, float]:
    """Rod x: mm from its line, for the rods whose profile peak stands out near where the
    fit (elevation scale, nadir) puts them and lies within MAX_ROD_ERROR_PITCH of it."""
    errors = {}
    window = int(np.ceil(ROD_REFINE_PITCH * table.rod_x_pitch / view.step))
    for rod_x in rod_xs:
        place = view.column(nadir + scale * (rod_x - nadir))
        centre = round(place)
        low, high = max(centre - window, 0), min(centre + window + 1, len(profile))
        if high - low < window:
            continue
        segment = np.nan_to_num(profile[low:high], nan=-np.inf)
        peak = int(np.argmax(segment))
        if segment[peak] < MIN_ROD_CONTRAST:
            continue
        at = low + peak
        if 0 < peak < len(segment) - 1:  # parabolic sub-sample peak
            a, b, c = segment[peak - 1], segment[peak], segment[peak + 1]
            if np.isfinite(a) and np.isfinite(c) and a - 2 * b + c < 0:
                at += 0.5 * (a - c) / (a - 2 * b + c)
        error_m = abs(at - place) * view.step / scale  # in table metres at the rod
        if error_m <= MAX_ROD_ERROR_PITCH * table.rod_x_pitch:
            errors[float(rod_x)] = float(error_m * 1000)
    return errors
