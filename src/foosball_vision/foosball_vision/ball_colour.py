"""The ball's look, learned from a short clip (`foosball calibrate --ball CLIP`).

Plain numpy and OpenCV, no rclpy. The clip (a video, or a directory of frames) is filmed by
the tracker's camera with the ball rolling on the table. Its per-pixel median is the table
without the ball (the ball moves, the table does not); in each frame the ball is the compact
blob that differs from that background (or, for one frame, the blob around a clicked pixel).
Its pixels' HSV over the frames give the colour band (robust percentiles; the hue band wraps
through 0 for a red ball, and spans every hue for a white or grey one). The background's
pixels are sorted into felt (the dominant colour, whose band is fitted too), lines (bright,
unsaturated) and players (the rest of the field), and each class's share inside the ball's
band says how well the ball separates: the tracker's colour detector finds the ball only where
the felt and the players stay out of its band.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')
MAX_FRAMES = 300  # frames of a clip read at most (evenly spread over a longer one)
MIN_BALL_FRAMES = 3  # frames a moving ball must be found in (without --click)
MIN_BALL_DIAMETER_PX = 12.0  # the least the tracker is set up for (docs/vision.md, step 1)
MAX_OVERLAP = 0.03  # felt or players inside the ball's band above this share: a warning
HUE_MARGIN = 2  # OpenCV hue units added on both sides of the ball's hue percentiles
SATURATION_MARGIN = 15
VALUE_MARGIN = 20
UNSATURATED = 60  # a ball whose median saturation is below this: any hue (white, grey)
GREY_SATURATION = 50  # line pixels: saturation below this ...
CLASSES = ('ball', 'felt', 'lines', 'players')
BALL_SIZE_RANGE = (0.5, 1.6)  # of the calibration's ball radius: a moving blob's radius
HUE_BIN = 12  # hue units: moving blobs are grouped by colour, hues a bin apart are one
HUE_BINS = 180 // HUE_BIN


class ClipError(ValueError):
    """A clip that cannot be read, or in which the ball cannot be found."""


@dataclass(frozen=True)
class ColourBand:
    """An HSV band on OpenCV's scales (hue 0-180, saturation and value 0-255), as the
    detector's `ball_hsv_low`/`ball_hsv_high`: a low hue above the high one wraps through 0."""

    low: tuple[int, int, int]
    high: tuple[int, int, int]

    @property
    def wraps(self) -> bool:
        return self.low[0] > self.high[0]

    def contains(self, hsv: np.ndarray) -> np.ndarray:
        """Boolean mask of the (..., 3) HSV pixels inside the band."""
        hsv = np.asarray(hsv)
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        hue = (h >= self.low[0]) | (h <= self.high[0]) if self.wraps else \
            (h >= self.low[0]) & (h <= self.high[0])
        return hue & (s >= self.low[1]) & (s <= self.high[1]) & (v >= self.low[2]) & \
            (v <= self.high[2])


@dataclass(frozen=True)
class BallLook:
    """What a clip says about the ball: its band, the felt's, and how they separate."""

    band: ColourBand
    felt_band: ColourBand
    frames: int  # frames read
    ball_frames: int  # frames in which the ball was found
    ball_pixels: int  # its pixels, over those frames
    radius_px: float  # the ball's median radius in the image
    median_hsv: tuple[int, int, int]  # of the ball's pixels
    felt_median_hsv: tuple[int, int, int]
    inside: dict[str, float]  # per class (CLASSES): share of its pixels inside the band
    class_pixels: dict[str, int]
    warnings: list[str] = field(default_factory=list)


# --- reading ----------------------------------------------------------------------------------


def read_clip(path: str | Path, max_frames: int = MAX_FRAMES) -> list[np.ndarray]:
    """The BGR frames of a video file or of a directory of images (in the order of the
    numbers in their names, else by name), at most `max_frames` spread evenly over it;
    frames of another size than the first are refused."""
    path = Path(path)
    if path.is_dir():
        files = [p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
        if not files:
            raise ClipError(f'{path}: no images ({", ".join(IMAGE_SUFFIXES)}) in the directory')
        files.sort(key=_natural_key)
        picks = _spread(len(files), max_frames)
        frames = []
        for index in picks:
            frame = cv2.imread(str(files[index]), cv2.IMREAD_COLOR)
            if frame is None:
                raise ClipError(f'{files[index]}: not an image OpenCV can read')
            frames.append(frame)
    elif path.is_file():
        frames = _video_frames(path, max_frames)
        if not frames:
            raise ClipError(f'{path}: not a video (or a directory of frames) OpenCV can read')
    else:
        raise ClipError(f'{path}: no such file or directory')
    shape = frames[0].shape
    for frame in frames:
        if frame.shape != shape:
            raise ClipError(f'{path}: frames of different sizes ({shape[1]} x {shape[0]} and '
                            f'{frame.shape[1]} x {frame.shape[0]})')
    return frames


def _video_frames(path: Path, max_frames: int) -> list[np.ndarray]:
    """At most max_frames frames spread evenly over a video, decoded in one pass and only
    the picked ones kept (a long 1080p clip does not fit in memory whole); a video that
    does not say its length is read whole first."""
    capture = cv2.VideoCapture(str(path))
    try:
        total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        if total <= 0:  # the length unknown: every frame, then the spread
            every = []
            ok, frame = capture.read()
            while ok:
                every.append(frame)
                ok, frame = capture.read()
            return [every[index] for index in _spread(len(every), max_frames)]
        picks = set(_spread(total, max_frames))
        frames = []
        for index in range(max(picks) + 1):
            if not capture.grab():
                break
            if index in picks:
                ok, frame = capture.retrieve()
                if ok:
                    frames.append(frame)
        return frames
    finally:
        capture.release()


def _natural_key(path: Path) -> tuple:
    digits = ''.join(c if c.isdigit() else ' ' for c in path.stem).split()
    return (int(digits[-1]) if digits else math.inf, path.name)


def _spread(count: int, at_most: int) -> list[int]:
    if count <= at_most:
        return list(range(count))
    return sorted({round(i * (count - 1) / (at_most - 1)) for i in range(at_most)})


# --- finding the ball -------------------------------------------------------------------------


def background(frames: Sequence[np.ndarray]) -> np.ndarray:
    """The per-pixel median of (up to 60 of) the frames: the table without the moving ball.
    As np.median(..., axis=0) gives it (the two middle values averaged, then truncated), with
    each pixel's values stacked last, contiguous (a third faster at 1080p)."""
    picks = _spread(len(frames), 60)
    stack = np.stack([frames[i] for i in picks], axis=-1)
    middle = len(picks) // 2
    if len(picks) % 2:
        return np.partition(stack, middle, axis=-1)[..., middle]
    parted = np.partition(stack, (middle - 1, middle), axis=-1)
    return ((parted[..., middle - 1].astype(np.float64) + parted[..., middle]) / 2
            ).astype(np.uint8)


def moving_ball_masks(frames: Sequence[np.ndarray], still: np.ndarray,
                      min_radius_px: float = 3.0, field: np.ndarray | None = None,
                      ball_radius_px: float | None = None) -> list[np.ndarray | None]:
    """Per frame, the mask (uint8, 255) of the ball, or None: among the blobs that differ
    from the background `still` and are round (convex hull circularity >= 0.8, solid, not
    a rectangle: players seen from above are boxes), the ball is the colour that shows up
    once in a frame in the most frames (players of a team come several to a frame); of it,
    the blob of the size the frames agree on. With a calibration's `field` (uint8 mask, 255
    on the field) and `ball_radius_px`, only blobs centred on the field and of about the
    ball's size count: the people around a table move too."""
    size_range = None if ball_radius_px is None else \
        tuple(math.pi * (f * ball_radius_px) ** 2 for f in BALL_SIZE_RANGE)
    # per frame: (colour key, area, circularity, (u, v, mask in its box), median HSV)
    candidates: list[list[tuple[tuple, float, float, tuple, np.ndarray]]] = []
    for frame in frames:
        difference = cv2.absdiff(frame, still).max(axis=2)
        threshold = max(25.0, 6.0 * float(np.median(difference)))
        mask = (difference > threshold).astype(np.uint8) * 255
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        hsv = None
        blobs = []
        for contour in contours:
            area = cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1
            if area < math.pi * min_radius_px ** 2:
                continue
            if size_range is not None and not size_range[0] <= area <= size_range[1]:
                continue
            if field is not None:
                col, row = (int(c) for c in np.rint(contour.reshape(-1, 2).mean(axis=0)))
                if not (0 <= row < field.shape[0] and 0 <= col < field.shape[1]
                        and field[row, col]):
                    continue
            hull = cv2.convexHull(contour)
            hull_perimeter = cv2.arcLength(hull, True)
            hull_area = cv2.contourArea(hull) + 0.5 * hull_perimeter + 1
            circularity = 4 * math.pi * hull_area / (hull_perimeter + math.pi) ** 2
            (_, _), sides, _ = cv2.minAreaRect(contour)
            short, long = sorted(side + 1 for side in sides)
            stadium = short * long - (1 - math.pi / 4) * short * short
            if circularity < 0.8 or area < 0.8 * hull_area or \
                    area > stadium + 0.5 * (short * long - stadium):
                continue
            # The blob within its hull's bounding box (a whole-frame mask per blob took
            # 30 of the 47 s of a 1080p clip of 85 frames); the frame's mask at the end.
            u, v, width, height = cv2.boundingRect(hull)
            blob = np.zeros((height, width), np.uint8)
            cv2.drawContours(blob, [hull], -1, 255, -1, offset=(-u, -v))
            blob &= mask[v:v + height, u:u + width]
            if hsv is None:
                hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
            median = np.median(hsv[v:v + height, u:u + width][blob > 0], axis=0)
            key = ('grey', 0) if median[1] < UNSATURATED else ('hue', int(median[0]) // HUE_BIN)
            blobs.append((key, area, circularity, (u, v, blob), median))
        candidates.append(blobs)
    keys = {blob[0] for blobs in candidates for blob in blobs}
    if not keys:
        return [None] * len(frames)

    def alike(key, other) -> bool:  # one colour: grey, or hues a bin apart at most
        return key[0] == other[0] and (
            key[0] == 'grey' or min((key[1] - other[1]) % HUE_BINS,
                                    (other[1] - key[1]) % HUE_BINS) <= 1)

    def alone(key) -> int:  # frames with one blob of this colour, less those with several
        counts = [sum(alike(key, k) for k, *_ in blobs) for blobs in candidates]
        return sum(c == 1 for c in counts) - sum(c > 1 for c in counts)

    ball = max(sorted(keys), key=alone)
    ours = [(area, median) for blobs in candidates for key, area, _, _, median in blobs
            if alike(ball, key)]
    size = float(np.median([area for area, _ in ours]))
    colour = np.median([median for _, median in ours], axis=0)

    def close(median: np.ndarray) -> bool:  # the ball's colour, not a player's of a near hue
        hue = abs(float(median[0]) - colour[0])
        hue = min(hue, 180 - hue) if colour[1] >= UNSATURATED else 0.0
        return hue <= 6 and abs(float(median[1]) - colour[1]) <= 50 and \
            abs(float(median[2]) - colour[2]) <= 80

    masks: list[np.ndarray | None] = []
    for frame, blobs in zip(frames, candidates, strict=True):
        fitting = [(-circularity, blob) for key, area, circularity, blob, median in blobs
                   if alike(ball, key) and abs(math.log(area / size)) < 0.7 and close(median)]
        if len(fitting) != 1:
            masks.append(None)
            continue
        u, v, blob = fitting[0][1]
        whole = np.zeros(frame.shape[:2], np.uint8)
        whole[v:v + blob.shape[0], u:u + blob.shape[1]] = blob
        masks.append(whole)
    return masks


def clicked_ball_mask(frame: np.ndarray, click: tuple[float, float],
                      max_radius_px: float | None = None) -> np.ndarray:
    """The mask (uint8, 255) of the ball around a clicked pixel: the region of similar
    colour grown from it (flood fill), its holes and notches filled (convex hull)."""
    height, width = frame.shape[:2]
    u, v = round(click[0]), round(click[1])
    if not (0 <= u < width and 0 <= v < height):
        raise ClipError(f'--click {click[0]:g},{click[1]:g} is outside the {width} x {height} '
                        'frame')
    limit = max_radius_px or 0.1 * max(width, height)
    filled = np.zeros((height + 2, width + 2), np.uint8)
    flags = 4 | cv2.FLOODFILL_MASK_ONLY | cv2.FLOODFILL_FIXED_RANGE | (255 << 8)
    seed = cv2.GaussianBlur(frame, (5, 5), 0)
    cv2.floodFill(seed, filled, (u, v), 0, (40, 40, 40), (40, 40, 40), flags)
    region = filled[1:-1, 1:-1]
    vv, uu = np.nonzero(region)
    if len(vv) < 5 or np.hypot(uu - u, vv - v).max() > limit:
        raise ClipError(f'no ball-sized region of one colour around --click {u},{v} (the '
                        'pixel must be on the ball, in the middle of it)')
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(max(contours, key=cv2.contourArea))
    mask = np.zeros((height, width), np.uint8)
    cv2.drawContours(mask, [hull], -1, 255, -1)
    return mask


# --- the band ---------------------------------------------------------------------------------


def fit_band(hsv: np.ndarray, low_percentile: float = 2.0, high_percentile: float = 98.0,
             hue_margin: int = HUE_MARGIN, saturation_margin: int = SATURATION_MARGIN,
             value_margin: int = VALUE_MARGIN, bright: bool = True) -> ColourBand:
    """The HSV band of (N, 3) pixels: robust percentiles, widened by the margins. Hue is
    circular: it is cut at the widest empty gap of its histogram, so a red ball's band
    wraps through 0; an unsaturated colour (median saturation below UNSATURATED: white,
    grey) takes every hue. With `bright`, value reaches 255 and (for a saturated colour)
    saturation too (the lit side, the highlight's edge)."""
    hsv = np.asarray(hsv).reshape(-1, 3)
    if len(hsv) == 0:
        raise ClipError('no pixels to fit a colour band to')
    h, s, v = (hsv[:, k].astype(float) for k in range(3))
    saturated = np.median(s) >= UNSATURATED
    if saturated:
        counts = np.bincount(hsv[:, 0].astype(int) % 180, minlength=180)
        # The start of the widest circular run of (nearly) empty hue bins: hue is cut there.
        empty = counts <= 0.001 * len(hsv)
        cut, best = 0, -1
        run = 0
        for index in range(360):
            if empty[index % 180]:
                run += 1
                if run > best:
                    best, cut = run, (index + 1) % 180
            else:
                run = 0
        unwrapped = (h - cut) % 180
        lo = np.percentile(unwrapped, low_percentile) - hue_margin
        hi = np.percentile(unwrapped, high_percentile) + hue_margin
        if hi - lo >= 179:
            hue = (0, 180)
        else:
            hue = (math.floor(lo + cut) % 180, math.ceil(hi + cut) % 180)
    else:
        hue = (0, 180)
    s_lo = max(0, int(np.percentile(s, low_percentile)) - saturation_margin)
    s_hi = min(255, int(np.percentile(s, high_percentile)) + saturation_margin)
    v_lo = max(0, int(np.percentile(v, low_percentile)) - value_margin)
    v_hi = min(255, int(np.percentile(v, high_percentile)) + value_margin)
    if bright:
        v_hi = 255
        if saturated:
            s_hi = 255
    return ColourBand((hue[0], s_lo, v_lo), (hue[1], s_hi, v_hi))


def felt_pixels(hsv: np.ndarray) -> np.ndarray:
    """Boolean mask of the felt in an HSV background: the dominant hue's pixels (the
    largest peak of the histogram of the moderately saturated, not dark pixels in the
    middle of the picture, +-12 hue) in the large connected regions they make there."""
    h, s, v = hsv[..., 0].astype(int), hsv[..., 1], hsv[..., 2]
    usable = (s >= 20) & (v >= 40)
    # The table fills the middle of a table camera's picture; the floor may be larger.
    height, width = h.shape
    middle = np.zeros_like(usable)
    middle[height // 4:height - height // 4, width // 4:width - width // 4] = True
    if (usable & middle).sum() < 100:
        raise ClipError('no coloured felt in the picture (nearly every pixel is grey or dark)')
    counts = np.bincount(h[usable & middle], minlength=180).astype(float)
    smooth = np.convolve(np.concatenate((counts[-5:], counts, counts[:5])), np.ones(11),
                         'valid')
    peak = int(np.argmax(smooth))
    distance = np.minimum(np.abs(h - peak), 180 - np.abs(h - peak))
    felt = (usable & (distance <= 12)).astype(np.uint8)
    felt = cv2.morphologyEx(felt, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, labels = cv2.connectedComponents(felt, connectivity=8)
    if count <= 1:
        raise ClipError('no felt region in the picture')
    # The rods and lines cut the felt into strips: every region a tenth of the largest's
    # (counted in the middle of the picture), that reaches into the middle.
    inner = np.bincount(labels[middle], minlength=count)[1:]
    keep = np.concatenate(([False], (inner > 0) & (inner >= 0.1 * inner.max())))
    return keep[labels]


def field_classes(still: np.ndarray, ball_band: ColourBand | None = None
                  ) -> dict[str, np.ndarray]:
    """Boolean masks of the background's felt, lines (bright, unsaturated: saturation below
    GREY_SATURATION and value above the felt's 90th percentile) and players (the rest of
    the field: the felt's convex hull, less felt and lines)."""
    hsv = cv2.cvtColor(still, cv2.COLOR_BGR2HSV)
    felt = felt_pixels(hsv)
    contours, _ = cv2.findContours(felt.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    field_mask = np.zeros(felt.shape, np.uint8)
    cv2.drawContours(field_mask, [cv2.convexHull(np.concatenate(contours))], -1, 1, -1)
    # Shrink the field a little: its rim is the walls' edge.
    inset = max(1, round(0.01 * max(felt.shape)))
    field_region = cv2.erode(field_mask, np.ones((2 * inset + 1,) * 2, np.uint8)) > 0
    felt_value = np.percentile(hsv[..., 2][felt], 90)
    lines = field_region & ~felt & (hsv[..., 1] < GREY_SATURATION) & (hsv[..., 2] > felt_value)
    players = field_region & ~felt & ~lines
    return {'felt': felt & field_region, 'lines': lines, 'players': players}


def learn_ball_look(frames: Sequence[np.ndarray], click: tuple[float, float] | None = None,
                    click_frame: int = 0, field: np.ndarray | None = None,
                    ball_radius_px: float | None = None) -> BallLook:
    """The ball's band from a clip (the moving compact blob; on the `field` mask and of about
    `ball_radius_px` where a calibration gives them), or from one frame's clicked pixel; the
    felt's band; how each class's pixels fall inside the ball's band."""
    if not frames:
        raise ClipError('the clip has no frames')
    still = background(frames)
    if click is not None:
        if not 0 <= click_frame < len(frames):
            raise ClipError(f'frame {click_frame} is not in the clip ({len(frames)} frames)')
        masks: list[np.ndarray | None] = [None] * len(frames)
        masks[click_frame] = clicked_ball_mask(frames[click_frame], click)
    else:
        if len(frames) < 3:
            raise ClipError(f'{len(frames)} frames are too few to tell the moving ball from '
                            'the table: give a longer clip, or --click U,V on the ball')
        masks = moving_ball_masks(frames, still, field=field, ball_radius_px=ball_radius_px)
        if sum(mask is not None for mask in masks) < MIN_BALL_FRAMES:
            masks = [None] * len(frames)  # a speck or two of noise is no ball
    samples, areas = [], []
    for frame, mask in zip(frames, masks, strict=True):
        if mask is None:
            continue
        area = float(np.count_nonzero(mask))
        areas.append(area)
        # The inner part only: the rim is blended with the felt (blur, JPEG), and a moving
        # ball's difference blob may carry a bit of its shadow.
        depth = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
        core = depth >= 0.35 * math.sqrt(area / math.pi)
        if np.count_nonzero(core) < 5:
            core = mask > 0
        samples.append(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)[core])
    if not samples:
        raise ClipError('no moving ball found in the clip (a compact blob that differs from '
                        'the still table): roll the ball through the picture, or give '
                        '--click U,V on the ball')
    ball = np.concatenate(samples)
    band = fit_band(ball)
    hsv_still = cv2.cvtColor(still, cv2.COLOR_BGR2HSV)
    if click is not None:  # one frame's background shows the ball: leave it out
        ball_area = cv2.dilate(masks[click_frame], np.ones((9, 9), np.uint8)) > 0
        hsv_still[ball_area] = 0  # black: no class takes it
    classes = field_classes(cv2.cvtColor(hsv_still, cv2.COLOR_HSV2BGR))
    felt_hsv = hsv_still[classes['felt']]
    felt_band = fit_band(felt_hsv, 0.5, 99.5, hue_margin=5, saturation_margin=10,
                         value_margin=30, bright=True)
    inside = {'ball': float(band.contains(ball).mean())}
    counts = {'ball': len(ball)}
    for name, mask in classes.items():
        pixels = hsv_still[mask]
        counts[name] = len(pixels)
        inside[name] = float(band.contains(pixels).mean()) if len(pixels) else math.nan
    warnings = [f'{share:.1%} of the {name} is inside the ball\'s band (more than '
                f'{MAX_OVERLAP:.0%}): the colour detector will take {name} for the ball'
                for name, share in inside.items()
                if name in ('felt', 'players') and share > MAX_OVERLAP]
    if inside['lines'] > MAX_OVERLAP:
        warnings.append(f'{inside["lines"]:.1%} of the lines are inside the ball\'s band: a '
                        'ball on a line is one blob with it (open_kernel_radii takes thin '
                        'lines off)')
    radius = math.sqrt(float(np.median(areas)) / math.pi)
    if 2 * radius < MIN_BALL_DIAMETER_PX:
        # The moving blobs found on real clips that were not the ball were all this small
        # (a hand's shadow, a spinning player's part): say so, as nothing else would.
        warnings.append(f'the ball found is {2 * radius:.0f} px across, under the '
                        f'{MIN_BALL_DIAMETER_PX:.0f} px the tracker needs: if it is not the '
                        'ball, give --click U,V on the ball or --calibration; if it is, '
                        'move the camera closer or raise its resolution')
    return BallLook(
        band=band, felt_band=felt_band, frames=len(frames),
        ball_frames=sum(mask is not None for mask in masks), ball_pixels=len(ball),
        radius_px=radius,
        median_hsv=tuple(int(c) for c in np.median(ball, axis=0)),
        felt_median_hsv=tuple(int(c) for c in np.median(felt_hsv, axis=0)),
        inside=inside, class_pixels=counts, warnings=warnings)


# --- the vision config ------------------------------------------------------------------------


def vision_config(look: BallLook, base: dict[str, Any]) -> dict[str, Any]:
    """`base` (a vision config mapping: config/vision.yaml's, or the white ball's for an
    unsaturated ball) with the learned ball and felt bands and the colour detector."""
    config = {key: dict(value) if isinstance(value, dict) else value
              for key, value in base.items()}
    detector = dict(config.get('detector') or {})
    detector['ball_hsv_low'] = list(look.band.low)
    detector['ball_hsv_high'] = list(look.band.high)
    detector['felt_hsv_low'] = list(look.felt_band.low)
    detector['felt_hsv_high'] = list(look.felt_band.high)
    config['detector'] = detector
    config['ball_detector'] = 'colour'
    return config


def report_lines(look: BallLook) -> list[str]:
    """What `foosball calibrate --ball` prints: the bands and the separation."""
    def band(b: ColourBand) -> str:
        wrap = ' (hue wraps through 0)' if b.wraps else ''
        return f'HSV {list(b.low)} to {list(b.high)}{wrap}'

    lines = [
        f'ball found in {look.ball_frames} of {look.frames} frames, {look.ball_pixels} pixels, '
        f'radius ~{look.radius_px:.1f} px; median HSV {list(look.median_hsv)}',
        f'ball band: {band(look.band)}',
        f'felt band: {band(look.felt_band)} (median HSV {list(look.felt_median_hsv)})',
        'share of each class\'s pixels inside the ball band (ball: should be near 100 %; '
        'the others near 0):',
    ]
    labels = {'players': 'players (and rods: the rest of the field)'}
    for name in CLASSES:
        share = look.inside[name]
        lines.append(f'  {name:<8} {share:7.2%}  of {look.class_pixels[name]} pixels'
                     + (f'  {labels[name]}' if name in labels else ''))
    return lines
