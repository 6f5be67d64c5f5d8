"""Labelled real footage (`foosball bench tracker --footage DIR`): reader and benchmark.

Reads directories of frames labelled by people and measures a ball detector on them against
the labels: visible balls found, false detections, pixel and millimetre error, all of it by
distance to a rod, time per frame, and the issue's targets met or missed (docs/vision.md,
"Real footage"). No rclpy and no simulator: it runs on the table computer.

Layouts read (several may sit under one directory; it is searched recursively):
- images (jpg, png) with YOLO darknet labels (`class cx cy w h`, normalised to the image):
  the kickertech foosball-dataset's CLIP/pictures/N.jpg + CLIP/out/YOLO_darknet/N.txt, the
  common DIR/images/... + DIR/labels/... (the same relative paths), or a .txt beside each
  image. An image without a label file is not labelled (skipped, counted); an empty label
  file, or one without a line of the ball's class, is a frame without a visible ball.
- a video file with a CSV of frame,x,y in pixels beside it (VIDEO.csv or VIDEO.mp4.csv, as
  kickercam's dataset/v1.mp4.csv: an unnamed first column is the frame number): an empty or
  negative x or y is a frame without a visible ball; frames not in the CSV are not labelled;
  lines starting with `#` are comments (where the labels came from, how they were made).
Frames are taken in natural order of their file names (2.jpg before 10.jpg).
"""

from __future__ import annotations

import csv
import math
import re
import struct
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from foosball_core.calibration import Calibration
from foosball_core.table import Table, config_dir
from foosball_vision.ball_net import resolved_runtime
from foosball_vision.tracking import BallTracker, VisionConfig, scale_calibration

IMAGE_SUFFIXES = ('.jpg', '.jpeg', '.png')
VIDEO_SUFFIXES = ('.mp4', '.avi', '.mkv', '.mov', '.webm', '.h264', '.h265', '.hevc')
MODES = ('detector', 'tracker')
DETECTORS = ('colour', 'net')
NEAR_ROD = 0.010  # m: a ball "near a rod" has its table x this close to a rod's
REFERENCE_LINES = 1080  # the pixel targets are stated for 1080-line images
MATCH_FLOOR_PX = 8.0  # at 1080 lines: the least distance a detection may be off and count
FootageKind = str  # 'yolo' or 'csv'


class FootageError(ValueError):
    """A footage directory that cannot be read: missing, malformed, or without labels."""


# --- labelled frames ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Box:
    """A labelled box in pixels: centre (u, v), width and height."""

    u: float
    v: float
    width: float
    height: float


@dataclass(frozen=True, slots=True)
class LabelledFrame:
    """One labelled frame: where it is (an image file, or frame `index` of a video), its
    size, the ball's pixel (None: no visible ball) and box size, and the players' boxes."""

    source: Path  # the image file, or the video file
    index: int  # the frame number: the video's, or the last number in the image's name
    width: int
    height: int
    ball: tuple[float, float] | None
    ball_size: tuple[float, float] | None = None  # box width, height px (YOLO labels only)
    players: tuple[Box, ...] = ()
    balls_labelled: int = 0  # lines of the ball's class (the first is `ball`)

    @property
    def visible(self) -> bool:
        return self.ball is not None

    @property
    def name(self) -> str:
        return self.source.name if self.source.suffix.lower() in IMAGE_SUFFIXES else \
            f'{self.source.name}#{self.index}'


@dataclass(frozen=True)
class LabelledClip:
    """The labelled frames of one directory (or video), in order."""

    name: str  # where it is, relative to the directory given
    kind: FootageKind
    frames: tuple[LabelledFrame, ...]
    unlabelled: int = 0  # images without a label file, skipped

    def images(self) -> Iterator[tuple[LabelledFrame, np.ndarray]]:
        """Each frame with its BGR image, in order (a video is read through once)."""
        if self.kind == 'csv':
            yield from _video_frames(self.frames)
            return
        for frame in self.frames:
            image = cv2.imread(str(frame.source), cv2.IMREAD_COLOR)
            if image is None:
                raise FootageError(f'{frame.source}: not a readable image')
            if image.shape[:2] != (frame.height, frame.width):
                raise FootageError(f'{frame.source}: {image.shape[1]}x{image.shape[0]} px, its '
                                   f'header said {frame.width}x{frame.height}')
            yield frame, image


def _video_frames(frames: Sequence[LabelledFrame]) -> Iterator[tuple[LabelledFrame, np.ndarray]]:
    if not frames:
        return
    capture = cv2.VideoCapture(str(frames[0].source))
    if not capture.isOpened():
        raise FootageError(f'{frames[0].source}: OpenCV cannot open this video')
    try:
        wanted = iter(frames)
        frame = next(wanted)
        index = 0
        while frame is not None:
            ok, image = capture.read()
            if not ok:
                return  # the video ends before the labels do: the rest is not read
            if index == frame.index:
                yield frame, image
                frame = next(wanted, None)
            index += 1
    finally:
        capture.release()


def natural_key(name: str) -> tuple:
    """Sort key putting numbers in names in numeric order: 2.jpg before 10.jpg."""
    return tuple((0, int(part), '') if part.isdigit() else (1, 0, part.lower())
                 for part in re.split(r'(\d+)', name) if part)


def find_clips(paths: Sequence[str | Path], ball_class: int = 0,
               player_class: int | None = 1) -> list[LabelledClip]:
    """Every labelled clip under `paths` (directories, searched recursively, or videos with
    their CSV). Raises FootageError for a path that does not exist or when none of them holds
    a labelled frame, saying what was looked for."""
    clips: list[LabelledClip] = []
    orphans: list[Path] = []
    for raw in paths:
        root = Path(raw)
        if not root.exists():
            raise FootageError(f'{root}: no such file or directory')
        if root.is_file():
            if root.suffix.lower() not in VIDEO_SUFFIXES:
                raise FootageError(f'{root}: give a directory of labelled frames or a video '
                                   f'({", ".join(VIDEO_SUFFIXES)}) with a CSV beside it')
            label = _csv_for(root)
            if label is None:
                raise FootageError(f'{root}: no label CSV beside it ({root.name}.csv or '
                                   f'{root.stem}.csv)')
            clips.append(_csv_clip(root, label, root.name))
            continue
        clips += _clips_under(root, root, ball_class, player_class, orphans)
    clips = [clip for clip in clips if clip.frames]
    if not clips:
        hint = ''
        if orphans:
            hint = ('; CSV labels without their video: '
                    + ', '.join(str(path) for path in orphans[:3]))
        raise FootageError(
            f'{", ".join(str(p) for p in paths)}: no labelled frames found (looked for '
            'DIR/pictures + DIR/out/YOLO_darknet, DIR/images + DIR/labels, images with a .txt '
            f'beside them, and videos with a VIDEO.csv of frame,x,y{hint})')
    return clips


def _clips_under(directory: Path, root: Path, ball_class: int, player_class: int | None,
                 orphans: list[Path]) -> list[LabelledClip]:
    name = str(directory.relative_to(root)) if directory != root else \
        '/'.join(directory.resolve().parts[-3:])
    kickertech = directory / 'out' / 'YOLO_darknet'
    if (directory / 'pictures').is_dir() and kickertech.is_dir():
        return [yolo_clip(directory / 'pictures', kickertech, name, ball_class, player_class)]
    if (directory / 'images').is_dir() and (directory / 'labels').is_dir():
        return [yolo_clip(directory / 'images', directory / 'labels', name, ball_class,
                           player_class)]
    clips = []
    entries = sorted(directory.iterdir(), key=lambda p: natural_key(p.name))
    images = [p for p in entries if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    if any(p.with_suffix('.txt').is_file() for p in images):
        clips.append(yolo_clip(directory, directory, name, ball_class, player_class,
                                recursive=False))
    for path in entries:
        if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES:
            label = _csv_for(path)
            if label is not None:
                clips.append(_csv_clip(path, label, str(path.relative_to(root))
                                       if path != root else path.name))
        elif path.is_file() and path.suffix.lower() == '.csv':
            video = path.with_suffix('')
            if video.suffix.lower() in VIDEO_SUFFIXES and not video.exists():
                orphans.append(path)
    for path in entries:
        if path.is_dir() and not path.name.startswith('.'):
            clips += _clips_under(path, root, ball_class, player_class, orphans)
    return clips


def _csv_for(video: Path) -> Path | None:
    for label in (video.with_name(video.name + '.csv'), video.with_suffix('.csv')):
        if label.is_file():
            return label
    return None


# --- YOLO -------------------------------------------------------------------------------------


def yolo_clip(images: Path, labels: Path, name: str, ball_class: int,
              player_class: int | None, recursive: bool = True,
              pattern: str = '*') -> LabelledClip:
    """The frames under `images` (their names matching the glob `pattern`) whose YOLO label
    lies at the same relative path under `labels` (.txt), in natural order."""
    found = images.rglob(pattern) if recursive else images.glob(pattern)
    files = sorted((p for p in found if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
                   key=lambda p: natural_key(str(p.relative_to(images))))
    frames, unlabelled = [], 0
    for position, image in enumerate(files):
        label = (labels / image.relative_to(images)).with_suffix('.txt')
        if not label.is_file():
            unlabelled += 1
            continue
        width, height = image_size(image)
        numbers = re.findall(r'\d+', image.stem)
        index = int(numbers[-1]) if numbers else position
        frames.append(_yolo_frame(image, label, index, width, height, ball_class,
                                  player_class))
    return LabelledClip(name, 'yolo', tuple(frames), unlabelled)


def _yolo_frame(image: Path, label: Path, index: int, width: int, height: int,
                ball_class: int, player_class: int | None) -> LabelledFrame:
    balls: list[Box] = []
    players: list[Box] = []
    for number, line in enumerate(label.read_text().splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        try:
            kind = int(fields[0])
            cx, cy, w, h = (float(value) for value in fields[1:5])
            if len(fields) < 5 or not all(math.isfinite(v) for v in (cx, cy, w, h)):
                raise ValueError
        except ValueError:
            raise FootageError(f'{label}:{number}: expected a YOLO line "class cx cy w h", '
                               f'got {line.strip()!r}') from None
        box = Box(cx * width - 0.5, cy * height - 0.5, w * width, h * height)
        if kind == ball_class:
            balls.append(box)
        elif kind == player_class:
            players.append(box)
    ball = balls[0] if balls else None
    return LabelledFrame(image, index, width, height,
                         None if ball is None else (ball.u, ball.v),
                         None if ball is None else (ball.width, ball.height),
                         tuple(players), len(balls))


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG or JPEG file from its header (the whole image if that is
    not understood)."""
    with open(path, 'rb') as stream:
        head = stream.read(32)
        if head[:8] == b'\x89PNG\r\n\x1a\n' and head[12:16] == b'IHDR':
            return struct.unpack('>II', head[16:24])
        if head[:2] == b'\xff\xd8':
            stream.seek(2)
            while True:
                marker = stream.read(2)
                if len(marker) < 2 or marker[0] != 0xFF:
                    break
                if marker[1] in (0xD8, 0x01) or 0xD0 <= marker[1] <= 0xD7:
                    continue
                size = struct.unpack('>H', stream.read(2))[0]
                if 0xC0 <= marker[1] <= 0xCF and marker[1] not in (0xC4, 0xC8, 0xCC):
                    height, width = struct.unpack('>xHH', stream.read(5))
                    return width, height
                stream.seek(size - 2, 1)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise FootageError(f'{path}: not a readable image')
    return image.shape[1], image.shape[0]


# --- video + CSV ------------------------------------------------------------------------------


def _csv_clip(video: Path, label: Path, name: str) -> LabelledClip:
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise FootageError(f'{video}: OpenCV cannot open this video')
    width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
    height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    capture.release()
    with open(label, newline='') as stream:
        rows = [row for row in csv.reader(stream)
                if not (row and row[0].lstrip().startswith('#'))]
    if not rows:
        raise FootageError(f'{label}: empty label CSV')
    header = [cell.strip().lower() for cell in rows[0]]
    try:
        x_column, y_column = header.index('x'), header.index('y')
    except ValueError:
        raise FootageError(f'{label}: the header needs columns x and y, got {rows[0]}') from None
    frame_column = header.index('frame') if 'frame' in header else 0
    labelled: dict[int, tuple[float, float] | None] = {}
    for number, row in enumerate(rows[1:], 2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            index = int(float(row[frame_column]))
            x, y = (_pixel(row[column]) if column < len(row) else None
                    for column in (x_column, y_column))
        except ValueError:
            raise FootageError(f'{label}:{number}: expected frame,x,y numbers, got {row}') \
                from None
        labelled[index] = None if x is None or y is None else (x, y)
    frames = tuple(LabelledFrame(video, index, width, height, labelled[index])
                   for index in sorted(labelled) if index >= 0)
    return LabelledClip(name, 'csv', frames)


def _pixel(cell: str) -> float | None:
    """A CSV pixel coordinate; empty, NaN or negative: not visible."""
    cell = cell.strip()
    if not cell:
        return None
    value = float(cell)
    return value if math.isfinite(value) and value >= 0 else None


# --- detectors --------------------------------------------------------------------------------


class Detected(Protocol):
    """What a detector returns: the ball's centre in full-image pixels."""

    @property
    def u(self) -> float: ...

    @property
    def v(self) -> float: ...


class BallFinder(Protocol):
    """A ball detector for images of one size (foosball_vision.detector.BallDetector, or
    the learned foosball_vision.ball_net): a whole-image search and a search in a region,
    each kept `within` the box the tracker's reach gives (BallTracker.reach) where it uses
    one (`uses_reach`)."""

    uses_reach: bool

    def detect(self, frame: np.ndarray, within: tuple[int, int, int, int] | None = None
               ) -> Detected | None: ...

    def detect_in(self, frame: np.ndarray, roi: tuple[int, int, int, int],
                  near: tuple[float, float] | None = None,
                  within: tuple[int, int, int, int] | None = None) -> Detected | None: ...


FinderFactory = Callable[[int, int], BallFinder]  # (width, height) -> a detector for that size


def detector_factory(config: VisionConfig, table: Table, calibration: Calibration | None,
                     ball_diameter_px: float | None) -> FinderFactory:
    """The detector the config names (`ball_detector`: 'colour', the HSV band of
    foosball_vision.detector, or 'net', the learned foosball_vision.ball_net) for each image
    size: with a calibration the tracker's own (ball radius, field and rod masks from the
    calibration), else with the ball's diameter given in pixels at REFERENCE_LINES (scaled
    with the image height) and no field mask."""
    if calibration is None and ball_diameter_px is None:
        raise FootageError('the detector needs the ball size in the image: give '
                           '--calibration FILE or --ball-diameter-px')
    if calibration is not None and ball_diameter_px is not None:
        raise FootageError('give --calibration or --ball-diameter-px, not both (the '
                           "calibration sets the ball's size)")
    if config.ball_detector == 'net':
        try:
            from foosball_vision.ball_net import NetDetector
        except ImportError as error:
            raise FootageError('--detector net needs the learned ball detector, '
                               'foosball_vision.ball_net, which is not available here '
                               f'({error})') from None
    else:
        from foosball_vision.detector import BallDetector
    made: dict[tuple[int, int], BallFinder] = {}

    def make(width: int, height: int) -> BallFinder:
        if (width, height) in made:
            return made[width, height]
        if calibration is not None:
            finder = BallTracker(scale_calibration(calibration, width, height), config,
                                 table).detector
        else:
            radius = ball_diameter_px / 2 * height / REFERENCE_LINES
            finder = NetDetector(config.net, radius) if config.ball_detector == 'net' else \
                BallDetector(config.detector, radius)
        made[width, height] = finder
        return finder

    return make


# --- the benchmark ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class FrameOutcome:
    """A frame's label against the detection (pixels, and table metres with a calibration)."""

    frame: LabelledFrame
    detection: tuple[float, float] | None
    seconds: float  # the detector's (or tracker's) time on this frame
    match_radius_px: float
    ball_table: tuple[float, float] | None = None  # the label through the calibration
    detection_table: tuple[float, float] | None = None
    ball_near_rod: bool | None = None  # None: no calibration, or no ball
    detection_near_rod: bool | None = None

    @property
    def pixel_error(self) -> float:
        if self.frame.ball is None or self.detection is None:
            return math.nan
        return math.dist(self.frame.ball, self.detection)

    @property
    def found(self) -> bool:
        return self.pixel_error <= self.match_radius_px

    @property
    def false(self) -> bool:
        """A detection where there is no ball, or away from it."""
        return self.detection is not None and not self.found

    @property
    def mm_error(self) -> float:
        if self.ball_table is None or self.detection_table is None:
            return math.nan
        return 1000.0 * math.dist(self.ball_table, self.detection_table)


def match_radius(frame: LabelledFrame, diameter_px: float | None) -> float:
    """How far a detection may be from the label and count as the ball: the ball's diameter
    (its labelled box's larger side, else `diameter_px`), at least MATCH_FLOOR_PX at 1080
    lines (scaled with the image height)."""
    floor = MATCH_FLOOR_PX * frame.height / REFERENCE_LINES
    if frame.ball_size is not None:
        diameter = max(frame.ball_size)
    else:
        diameter = diameter_px if diameter_px is not None else 0.0
    return max(diameter, floor)


@dataclass(frozen=True)
class Summary:
    """Figures over a set of frames (a clip, all of them, or those near rods)."""

    frames: int
    visible: int
    found: int
    false: int
    pixel_errors: np.ndarray  # px, of the found balls
    pixel_errors_1080: np.ndarray  # the same scaled to 1080 lines
    mm_errors: np.ndarray  # mm, of the found balls (empty without a calibration)

    @classmethod
    def of(cls, outcomes: Sequence[FrameOutcome]) -> Summary:
        found = [o for o in outcomes if o.found]
        pixel = np.array([o.pixel_error for o in found], float)
        scale = np.array([REFERENCE_LINES / o.frame.height for o in found], float)
        mm = np.array([o.mm_error for o in found], float)
        return cls(len(outcomes), sum(o.frame.visible for o in outcomes), len(found),
                   sum(o.false for o in outcomes), pixel, pixel * scale, mm[np.isfinite(mm)])

    @property
    def found_rate(self) -> float:
        return self.found / self.visible if self.visible else math.nan

    @property
    def false_rate(self) -> float:
        return self.false / self.frames if self.frames else math.nan


def percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass(frozen=True)
class ClipBenchmark:
    """One clip's outcomes per frame."""

    clip: LabelledClip
    outcomes: tuple[FrameOutcome, ...]


@dataclass(frozen=True)
class FootageBenchmark:
    """A labelled-footage run: what was run and the outcomes per clip."""

    clips: tuple[ClipBenchmark, ...]
    mode: str
    detector: str
    calibrated: bool
    notes: tuple[str, ...] = field(default=())

    @property
    def outcomes(self) -> list[FrameOutcome]:
        return [o for clip in self.clips for o in clip.outcomes]

    def times_ms(self) -> np.ndarray:
        return np.array([o.seconds for o in self.outcomes], float) * 1000.0


def benchmark_clips(clips: Sequence[LabelledClip], finders: FinderFactory, table: Table,
                    mode: str = 'detector', calibration: Calibration | None = None,
                    config: VisionConfig | None = None, fps: float | None = None,
                    ball_diameter_px: float | None = None, detector: str = 'colour',
                    max_frames: int | None = None) -> FootageBenchmark:
    """Run the detector over every clip's frames and compare with the labels. Mode
    'detector': each frame on its own, the detector's whole-image search (footage that pans
    and cuts); 'tracker': a BallTracker per clip (needs the calibration and the clip's frame
    rate `fps`), frames in order, stamped index / fps, with `finders`' detector in it."""
    if mode not in MODES:
        raise FootageError(f'mode must be one of {MODES}, got {mode!r}')
    if mode == 'tracker' and (calibration is None or fps is None or not fps > 0):
        raise FootageError('--mode tracker needs --calibration FILE and the clip\'s frame '
                           'rate --fps')
    cv2.setNumThreads(1)
    rods = np.sort(table.rod_x_table.ravel())
    results = []
    for clip in clips:
        outcomes = []
        finder_by_size: dict[tuple[int, int], BallFinder] = {}
        tracker: BallTracker | None = None
        previous = None
        for count, (frame, image) in enumerate(clip.images()):
            if max_frames is not None and count >= max_frames:
                break
            size = (frame.width, frame.height)
            local = None if calibration is None else scale_calibration(calibration, *size)
            clock = time.perf_counter
            if mode == 'tracker':
                if tracker is None or (tracker.width, tracker.height) != size:
                    tracker = BallTracker(local, config, table)
                    tracker.detector = finders(*size)
                    previous = None
                index = frame.index if previous is None or frame.index > previous else \
                    previous + 1
                previous = index
                started = clock()
                result = tracker.process(image, index / fps)
                seconds = clock() - started
                found = result.detection if result.visible else None
            else:
                finder = finder_by_size.get(size)
                if finder is None:
                    finder = finder_by_size[size] = finders(*size)
                started = clock()
                found = finder.detect(image)
                seconds = clock() - started
            pixel = None if found is None else (float(found.u), float(found.v))
            diameter = ball_diameter_px
            if diameter is not None:
                diameter *= frame.height / REFERENCE_LINES
            elif local is not None:
                diameter = _ball_diameter_px(local, table)
            outcomes.append(_outcome(frame, pixel, seconds, match_radius(frame, diameter),
                                     local, rods))
        results.append(ClipBenchmark(clip, tuple(outcomes)))
    return FootageBenchmark(tuple(results), mode, detector, calibration is not None)


def _ball_diameter_px(calibration: Calibration, table: Table) -> float:
    from foosball_vision.tracking import pixels_per_metre

    return table.ball.diameter * pixels_per_metre(calibration, table.field.centre)


def _outcome(frame: LabelledFrame, detection: tuple[float, float] | None, seconds: float,
             radius: float, calibration: Calibration | None, rods: np.ndarray) -> FrameOutcome:
    if calibration is None:
        return FrameOutcome(frame, detection, seconds, radius)

    def table_point(pixel: tuple[float, float] | None) -> tuple[float, float] | None:
        if pixel is None:
            return None
        x, y = calibration.pixel_to_table(np.array(pixel, float))
        return float(x), float(y)

    def near(point: tuple[float, float] | None) -> bool | None:
        return None if point is None else bool(np.abs(rods - point[0]).min() <= NEAR_ROD)

    ball, found = table_point(frame.ball), table_point(detection)
    return FrameOutcome(frame, detection, seconds, radius, ball, found, near(ball), near(found))


# --- report -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """One of issue 25's targets on real footage: its text and the value it is checked on."""

    name: str
    limit: float
    unit: str
    at_least: bool  # True: value >= limit; False: value <= limit


TARGETS = (
    Target('visible balls found', 95.0, '%', True),
    Target('false detections, of all frames', 1.0, '%', False),
    Target('median error at 1080 lines', 3.0, 'px', False),
    Target('p95 error at 1080 lines', 8.0, 'px', False),
    Target('median error', 2.0, 'mm', False),
    Target('visible balls found within 10 mm of a rod', 85.0, '%', True),
)


OUTCOME_COLUMNS = ('clip', 'frame', 'label_u', 'label_v', 'detection_u', 'detection_v',
                   'found', 'false', 'error_px', 'error_mm', 'near_rod', 'ms')


def write_outcomes(result: FootageBenchmark, path: str | Path) -> Path:
    """One CSV row per labelled frame (OUTCOME_COLUMNS): where the label and the detection
    are, whether it counted as found or false, the errors, whether the ball is near a rod
    (empty without a calibration or a ball), the detector's time; a look at what was missed.
    Empty cells: nothing there (no ball labelled, no detection)."""
    def cell(value) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return ''
        if isinstance(value, bool):
            return str(int(value))
        return f'{value:.2f}' if isinstance(value, float) else str(value)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(OUTCOME_COLUMNS)
        for clip in result.clips:
            for outcome in clip.outcomes:
                frame = outcome.frame
                label = frame.ball or (None, None)
                detection = outcome.detection or (None, None)
                writer.writerow([cell(v) for v in (
                    clip.clip.name, frame.name, *label, *detection, outcome.found,
                    outcome.false, outcome.pixel_error, outcome.mm_error,
                    outcome.ball_near_rod, outcome.seconds * 1000.0)])
    return path


def target_values(result: FootageBenchmark) -> list[float | None]:
    """The value of each of TARGETS: None where it needs a calibration that was not given,
    NaN where there was nothing to measure (no ball found)."""
    outcomes = result.outcomes
    every = Summary.of(outcomes)
    near = Summary.of([o for o in outcomes if o.ball_near_rod])
    return [100.0 * every.found_rate, 100.0 * every.false_rate,
            percentile(every.pixel_errors_1080, 50), percentile(every.pixel_errors_1080, 95),
            percentile(every.mm_errors, 50) if result.calibrated else None,
            100.0 * near.found_rate if result.calibrated else None]


def _pair(values: np.ndarray, digits: int = 1) -> str:
    if not len(values):
        return 'n/a'
    return f'{percentile(values, 50):.{digits}f} / {percentile(values, 95):.{digits}f}'


def _rate(count: int, total: int) -> str:
    return f'{count} ({100.0 * count / total:.1f} %)' if total else f'{count}'


def _row(label: str, summary: Summary, calibrated: bool) -> str:
    mm = _pair(summary.mm_errors) if calibrated else 'n/a'
    return (f'{label:<28}{summary.frames:>7}{summary.visible:>8}'
            f'{_rate(summary.found, summary.visible):>16}'
            f'{_rate(summary.false, summary.frames):>15}{_pair(summary.pixel_errors):>15}'
            f'{mm:>15}')


def format_report(result: FootageBenchmark) -> str:
    """The benchmark's printed report: per clip, by distance to a rod, time, TARGETS."""
    outcomes = result.outcomes
    lines = list(result.notes)
    radii = np.array([o.match_radius_px for o in outcomes], float)
    lines.append(
        f'found: a detection within max(the ball diameter, {MATCH_FLOOR_PX:g} px at 1080 '
        'lines) of the label, the diameter being the labelled box\'s larger side where it has '
        "one, else the calibration's or --ball-diameter-px (here median "
        f'{percentile(radii, 50):.1f} px); false: a detection on a frame without a ball, or '
        'farther from the ball than that')
    header = (f'{"clip":<28}{"frames":>7}{"visible":>8}{"found":>16}{"false":>15}'
              f'{"px med / p95":>15}{"mm med / p95":>15}')
    lines.append(header)
    for clip in result.clips:
        lines.append(_row(clip.clip.name[-27:], Summary.of(clip.outcomes), result.calibrated))
    if len(result.clips) > 1:
        lines.append(_row('all clips', Summary.of(outcomes), result.calibrated))
    lines.append(f'by distance to a rod (the label\'s table x within {NEAR_ROD * 1000:g} mm of '
                 "a rod's; false detections by where the detection is):")
    if result.calibrated:
        near = [o for o in outcomes
                if o.ball_near_rod or (o.frame.ball is None and o.detection_near_rod)]
        away = [o for o in outcomes if o not in near]
        lines.append(_row(f'near rods (<= {NEAR_ROD * 1000:g} mm)', Summary.of(near), True))
        lines.append(_row('away from rods', Summary.of(away), True))
    else:
        lines.append('  n/a: needs --calibration (table x of the label)')
    times = result.times_ms()
    sizes = sorted({(o.frame.width, o.frame.height) for o in outcomes})
    what = 'BallTracker.process' if result.mode == 'tracker' else 'detector.detect'
    lines.append(f'time per frame ({what}, reading and decoding excluded; '
                 f'{", ".join(f"{w}x{h}" for w, h in sizes)}): p50 {percentile(times, 50):.2f} '
                 f'ms, p99 {percentile(times, 99):.2f} ms, max '
                 f'{times.max() if len(times) else math.nan:.2f} ms')
    lines.append('TARGETS (issue 25, real footage; px targets at 1080 lines, errors scaled to '
                 'it)')
    lines.append(f'  {"target":<52}{"value":>10}  verdict')
    for target, value in zip(TARGETS, target_values(result), strict=True):
        sign = '>=' if target.at_least else '<='
        text = f'{target.name} {sign} {target.limit:g} {target.unit}'
        if value is None:
            shown, verdict = 'n/a', 'n/a (needs --calibration)'
        elif math.isnan(value):
            shown, verdict = 'none', 'missed'
        else:
            shown = f'{value:.1f} {target.unit}'
            met = value >= target.limit if target.at_least else value <= target.limit
            verdict = 'met' if met else 'missed'
        lines.append(f'  {text:<52}{shown:>10}  {verdict}')
    return '\n'.join(lines)


def run_labelled(paths: Sequence[str | Path], table: Table, mode: str = 'detector',
                 detector: str | None = None, vision_config: str | Path | None = None,
                 calibration: str | Path | None = None, ball_diameter_px: float | None = None,
                 ball_class: int = 0, player_class: int | None = 1, fps: float | None = None,
                 model: str | None = None, max_frames: int | None = None) -> FootageBenchmark:
    """Everything `foosball bench tracker --footage DIR` does but printing: find the clips,
    build the detector (`detector`: 'colour' or 'net'; None: the vision config's
    `ball_detector`; `model`: the net's model file), run it. Bad input: FootageError (or a
    calibration's ValueError, a missing model's FileNotFoundError)."""
    from foosball_vision.tracking import load_calibration, load_vision_config

    if detector is not None and detector not in DETECTORS:
        raise FootageError(f'detector must be one of {DETECTORS}, got {detector!r}')
    if mode not in MODES:
        raise FootageError(f'mode must be one of {MODES}, got {mode!r}')
    if ball_diameter_px is not None and not ball_diameter_px > 0:
        raise FootageError(f'--ball-diameter-px must be positive, got {ball_diameter_px:g}')
    if max_frames is not None and max_frames < 1:
        raise FootageError(f'--max-frames must be at least 1, got {max_frames}')
    if mode == 'tracker' and (calibration is None or fps is None or not fps > 0):
        raise FootageError("--mode tracker needs --calibration FILE and the clip's frame rate "
                           '--fps (frames in order, stamped N / fps)')
    if calibration is not None and not Path(calibration).is_file():
        raise FootageError(f'{calibration}: no such calibration file')
    clips = find_clips(paths, ball_class, player_class)
    config_path = Path(vision_config) if vision_config is not None else \
        config_dir() / 'vision.yaml'
    config = load_vision_config(config_path).with_detector(detector, model)
    if mode == 'detector':  # each frame stands alone: its detect() searches all of it
        config = replace(config, net=replace(config.net, search_parts=1))
    camera = load_calibration(calibration) if calibration is not None else None
    finders = detector_factory(config, table, camera, ball_diameter_px)
    first = clips[0].frames[0]
    finders(first.width, first.height)  # a missing model fails here, before any frame
    size = ('radius from the calibration' if camera is not None else
            f'diameter {ball_diameter_px:g} px at 1080 lines')
    source = (f'foosball_vision.ball_net, model {config.net.model or "models/ball_detector.onnx"}'
              f' run by {resolved_runtime(config.net.runtime)}'
              if config.ball_detector == 'net' else 'foosball_vision.detector')
    what = f'{config.ball_detector} ({source}; {config_path}; ball {size})'
    frames = sum(len(clip.frames) for clip in clips)
    visible = sum(frame.visible for clip in clips for frame in clip.frames)
    skipped = sum(clip.unlabelled for clip in clips)
    search = ('each frame on its own, whole-image search' if mode == 'detector' else
              f'BallTracker (filter), frames in order at {fps:g} fps')
    notes = (
        f'labelled footage: {len(clips)} clip{"s" if len(clips) != 1 else ""}, {frames} '
        f'labelled frames ({visible} with a visible ball)'
        + (f', {skipped} images without labels skipped' if skipped else '')
        + (f'; at most {max_frames} frames per clip' if max_frames else ''),
        f'detector: {what}; mode {mode}: {search}; calibration: '
        f'{calibration if calibration is not None else "none (no mm, no rods)"}; one core, '
        'OpenCV single-threaded',
    )
    result = benchmark_clips(clips, finders, table, mode, camera, config, fps,
                             ball_diameter_px, config.ball_detector, max_frames)
    return FootageBenchmark(result.clips, mode, config.ball_detector, result.calibrated, notes)
