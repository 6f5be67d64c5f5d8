"""The learned ball detector: a small fully convolutional network, run by ONNX Runtime or OpenCV.

The network sees the image rescaled so that the ball is `ball_diameter` pixels across (from
the calibration's scale), whatever the camera's resolution, and gives per cell of a grid
`stride` pixels apart a ball score (logit) and the ball centre's offset within the cell. The
best cell over `threshold` is the ball: no colour band, so a white ball on pale felt, glare,
blur and a ball half under a rod or a foot are learned from examples, not tuned
(foosball_learning.ball_detector trains it; docs/vision.md).

Inference needs no torch: the network is an ONNX file (models/ball_detector.onnx) with a YAML
beside it (models/ball_detector.yaml: the ball's size and the input scaling the network was
trained with, and how it was trained). ONNX Runtime runs it, 1.6 to 2 times faster on one core
than OpenCV's dnn (docs/vision.md, "Runtime"); OpenCV's dnn where ONNX Runtime is not
installed, with the same results to 1e-5.

`NetDetector` has BallDetector's interface (set_field_mask, detect, detect_in), so BallTracker
and the benchmarks use either. With a proposal model (models/ball_proposals.onnx, a cheaper
network of the same kind) the whole-image search checks only where it proposes: the 120 fps
budget (config/vision_net_120fps.yaml).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from foosball_core.config import load_yaml_mapping
from foosball_core.share import data_file
from foosball_vision.detector import Detection

MODEL_FILE = 'ball_detector.onnx'


def default_model_path() -> Path:
    """models/ball_detector.onnx of the checkout, else of share/foosball_vision."""
    return data_file(Path('models') / MODEL_FILE, 'foosball_vision')


RUNTIMES = ('auto', 'onnxruntime', 'opencv')  # BallNet's runtime; auto: the first installed


class BallNet:
    """The network's forward pass on BGR uint8 images already at the network's scale.

    `runtime` 'onnxruntime' or 'opencv' (its dnn module); 'auto' takes ONNX Runtime where it is
    installed. `threads`: the runtime's worker threads (None: OpenCV's cv2.getNumThreads(),
    which the tracker node and the benchmarks set to 1: one core).
    """

    def __init__(self, path: str | Path | None = None, runtime: str = 'auto',
                 threads: int | None = None) -> None:
        path = Path(path) if path is not None else default_model_path()
        about = path.with_suffix('.yaml')
        if not path.is_file() or not about.is_file():
            raise FileNotFoundError(f'ball detector model {path} (and {about.name} beside it) '
                                    f'not found: train one with '
                                    f'`foosball train config/train/ball_detector.yaml`')
        meta = load_yaml_mapping(about)
        try:
            self.ball_diameter = float(meta['ball_diameter'])
            self.stride = int(meta['stride'])
            self.mean = float(meta['input_mean'])
            self.scale = float(meta['input_scale'])
            # Network px a cell sees across (models before it was recorded: 63).
            self.receptive_field = float(meta.get('receptive_field', 63))
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f'{about}: needs ball_diameter, stride, input_mean and '
                             f'input_scale ({error})') from error
        if runtime not in RUNTIMES:
            raise ValueError(f'ball detector runtime must be one of {RUNTIMES}, got {runtime!r}')
        self.runtime = resolved_runtime(runtime)
        if self.runtime == 'onnxruntime':
            threads = max(1, cv2.getNumThreads()) if threads is None else int(threads)
            self._session = _onnxruntime_session(path, threads)
            self._input = self._session.get_inputs()[0].name
        else:
            self.net = cv2.dnn.readNetFromONNX(str(path))
        self.path = path

    def __call__(self, image: np.ndarray, flips: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(score logits, du, dv), each (rows, cols) for an (H, W, 3) BGR uint8 image: cell
        (i, j) is centred on image pixel (stride * j, stride * i); du, dv are the ball
        centre's offset from there in cells.

        `flips` > 0 averages the network over the image and its mirror images (1: left-right;
        2: and upside down; 3: and both), as it was trained on all of them: scores as
        probabilities, offsets mirrored back. The image is first padded (edge pixels repeated)
        to stride * n + 1 pixels a side, so that every mirrored cell lands on a cell."""
        if flips not in FLIPS:
            raise ValueError(f'flips must be one of {FLIPS}, got {flips!r}')
        if not flips:
            return self._forward(image)
        height, width = image.shape[:2]
        stride = self.stride
        padded = cv2.copyMakeBorder(image, 0, -(height - 1) % stride, 0, -(width - 1) % stride,
                                    cv2.BORDER_REPLICATE)
        probability = du_sum = dv_sum = 0.0
        for vertical, horizontal in _MIRRORS[:flips + 1]:
            view = padded[::-1 if vertical else 1, ::-1 if horizontal else 1]
            score, du, dv = self._forward(np.ascontiguousarray(view))
            back = (slice(None, None, -1 if vertical else 1),
                    slice(None, None, -1 if horizontal else 1))
            probability = probability + 1.0 / (1.0 + np.exp(-np.clip(score[back], -30, 30)))
            du_sum = du_sum + (-du if horizontal else du)[back]
            dv_sum = dv_sum + (-dv if vertical else dv)[back]
        count = flips + 1
        probability = np.clip(probability / count, 1e-7, 1 - 1e-7)
        rows, cols = (height - 1) // stride + 1, (width - 1) // stride + 1
        logits = np.log(probability / (1.0 - probability)).astype(np.float32)
        return (logits[:rows, :cols], (du_sum / count)[:rows, :cols],
                (dv_sum / count)[:rows, :cols])

    def batch(self, images: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(score logits, du, dv), each (n, rows, cols), for n images of one size in one pass
        (no mirror averaging)."""
        blob = cv2.dnn.blobFromImages(images, self.scale, mean=(self.mean,) * 3)
        if self.runtime == 'onnxruntime':
            out = self._session.run(None, {self._input: blob})[0]
        else:
            self.net.setInput(blob)
            out = self.net.forward()
        return out[:, 0], out[:, 1], out[:, 2]

    def _forward(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        blob = _blob(image, self.mean, self.scale)
        if self.runtime == 'onnxruntime':
            score, du, dv = self._session.run(None, {self._input: blob})[0][0]
        else:
            self.net.setInput(blob)
            score, du, dv = self.net.forward()[0]
        return score, du, dv


def resolved_runtime(runtime: str) -> str:
    """The runtime BallNet(runtime=...) uses: 'auto' is onnxruntime where it is installed."""
    if runtime != 'auto':
        return runtime
    return 'onnxruntime' if importlib.util.find_spec('onnxruntime') is not None else 'opencv'


def _onnxruntime_session(path: Path, threads: int):
    """An ONNX Runtime session on `threads` threads of this process."""
    try:
        import onnxruntime
    except ImportError as error:
        raise RuntimeError('ball detector runtime onnxruntime: the onnxruntime package is '
                           'not installed (pip install onnxruntime, or runtime: opencv)'
                           ) from error
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3  # errors only
    return onnxruntime.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])


FLIPS = (0, 1, 2, 3)  # mirror images averaged (BallNet.__call__)
_MIRRORS = ((False, False), (False, True), (True, False), (True, True))  # (up-down, left-right)


@dataclass(frozen=True)
class NetDetectorConfig:
    """`detector: {kind: net, ...}` in a vision config."""

    model: str = ''  # the .onnx file; '' is models/ball_detector.onnx
    threshold: float = 0.5  # ball score (probability) at least this ...
    tracked_threshold: float = 0.0  # ... next to a live track's prediction; 0: threshold
    roi_margin_px: int = 6  # pixels added around the tracker's region of interest
    context_diameters: float = 2.0  # ball diameters of picture around a region searched
    search_parts: int = 1  # the whole-image search in this many bands, one per call
    flips: int = 0  # mirror images averaged with the image (BallNet): 1, 2 or 3 more passes
    runtime: str = 'auto'  # onnxruntime, opencv (dnn), or auto: onnxruntime where installed
    # A cheaper network that proposes where the whole-image search looks ('': none): its best
    # `proposals` peaks over `proposal_threshold` are checked by the model, each in a window
    # of the ball and `context_diameters` around it, and the best over `threshold` is the ball.
    proposal_model: str = ''
    proposal_threshold: float = 0.2
    proposals: int = 3

    def __post_init__(self) -> None:
        for name in ('threshold', 'tracked_threshold'):
            value = getattr(self, name)
            if not 0.0 < value < 1.0 and not (name == 'tracked_threshold' and value == 0):
                raise ValueError(f'net {name} must be a probability in (0, 1), got {value!r}')
        if self.roi_margin_px < 0 or self.context_diameters < 0:
            raise ValueError('net roi_margin_px and context_diameters must be >= 0')
        if self.flips not in FLIPS:
            raise ValueError(f'net flips must be one of {FLIPS} (mirror images averaged), got '
                             f'{self.flips!r}')
        if self.runtime not in RUNTIMES:
            raise ValueError(f'net runtime must be one of {RUNTIMES}, got {self.runtime!r}')
        if not 0.0 < self.proposal_threshold < 1.0:
            raise ValueError(f'net proposal_threshold must be a probability in (0, 1), got '
                             f'{self.proposal_threshold!r}')
        if not (isinstance(self.proposals, int) and 1 <= self.proposals <= 16):
            raise ValueError(f'net proposals must be an integer from 1 to 16, got '
                             f'{self.proposals!r}')
        if self.proposal_model and self.flips:
            raise ValueError('net proposal_model checks its proposals in one pass without '
                             'mirror images: set flips 0 or proposal_model \'\'')
        if self.proposal_model and self.search_parts != 1:
            raise ValueError('net proposal_model and search_parts > 1 are two ways to bound '
                             'the whole-image search: choose one')
        if not (isinstance(self.search_parts, int) and 1 <= self.search_parts <= 16):
            raise ValueError(f'net search_parts must be an integer from 1 to 16, got '
                             f'{self.search_parts!r}')


class NetDetector:
    """Finds the ball with BallNet in BGR images of one size (BallDetector's interface).

    `ball_radius_px` is the ball's radius in the image (from the calibration): the image is
    rescaled by ball_diameter / (2 * ball_radius_px) before the network sees it.
    """

    uses_reach = True  # its whole-image searches keep `within` the tracker's reach

    def __init__(self, config: NetDetectorConfig | None, ball_radius_px: float,
                 net: BallNet | None = None) -> None:
        self.config = config if config is not None else NetDetectorConfig()
        if not ball_radius_px > 0:
            raise ValueError(f'ball radius must be positive, got {ball_radius_px!r} px')
        self.net = (net if net is not None else
                    BallNet(self.config.model or None, runtime=self.config.runtime))
        self.radius_px = float(ball_radius_px)
        self.factor = self.net.ball_diameter / (2.0 * self.radius_px)  # network px per px
        self._logit = _logit(self.config.threshold)
        self._tracked_logit = _logit(self.config.tracked_threshold or self.config.threshold)
        self._context = math.ceil(self.config.context_diameters * 2.0 * self.radius_px)
        # A band's edges get half the network's receptive field of picture: a ball next to
        # one then scores as in the whole search.
        self._band_context = max(self._context,
                                 math.ceil(self.net.receptive_field / 2 / self.factor))
        self._field: np.ndarray | None = None
        # The cells inside the box and on the field, per whole-image search's (or band's) key.
        self._inside: dict[tuple, np.ndarray] = {}
        self._box: tuple[int, int, int, int] | None = None  # the field's bounding box
        self._part = 0  # the band of the whole-image search the next detect() looks at
        self.proposer: BallNet | None = None
        if self.config.proposal_model:
            self.proposer = BallNet(_model_path(self.config.proposal_model),
                                    runtime=self.config.runtime)
            self._proposer_factor = self.proposer.ball_diameter / (2.0 * self.radius_px)
            self._proposal_logit = _logit(self.config.proposal_threshold)
            # A proposal's window: the ball's radius and half a proposal cell around it, and
            # the context; its network picture `size` a side, and the cells inside the first.
            half = math.ceil(self.radius_px + self.proposer.stride / self._proposer_factor / 2)
            side = 2 * (half + self._context)
            size = max(4, round(side * self.factor))
            cell = (np.arange((size - 1) // self.net.stride + 1) * self.net.stride + 0.5) \
                * side / size - 0.5
            inside = np.nonzero((cell >= self._context) & (cell < side - self._context))[0]
            keep = slice(int(inside[0]), int(inside[-1]) + 1)
            self._window = ProposalWindow(half + self._context, side, size, keep, cell[keep])
            # A region of interest larger than this (px^2) is left to the proposals.
            self._roi_limit = side**2
        self._proposed_frame: np.ndarray | None = None
        self._missed = False  # the last frame searched ended without the ball

    def set_field_mask(self, field: np.ndarray | None, rod_angle: float | None = None,
                       rods: np.ndarray | None = None) -> None:
        """Limit the search to `field` (uint8, 255 where a ball centre can be). The rods'
        direction and mask are not needed: the network learned what a rod over a ball is."""
        del rod_angle, rods
        self._field = field
        self._box = None
        self._inside = {}
        if field is not None and field.any():
            rows, cols = np.nonzero(field)
            self._box = (int(cols.min()), int(rows.min()), int(cols.max()) + 1,
                         int(rows.max()) + 1)

    def detect(self, frame: np.ndarray, within: tuple[int, int, int, int] | None = None
               ) -> Detection | None:
        """Search the whole image (the field's bounding box when a field is set), or its
        part `within` (u0, v0, u1, v1): the box the ball can be in (the tracker's reach): with
        a `proposal_model`, where it proposes; with `search_parts` > 1 the next of that many
        bands across it (a lost ball then costs a bounded share of the frame time, and is
        found again within search_parts frames; `within` is not used then)."""
        if self.proposer is not None and frame is self._proposed_frame:
            self._proposed_frame = None  # detect_in searched it all
            return None
        whole = self._whole(frame)
        parts = self.config.search_parts
        if parts > 1:  # no proposal model then (NetDetectorConfig)
            band = _band(whole, self._part, parts)
            self._part = (self._part + 1) % parts
            found = self._search(frame, band, None, context=self._band_context, whole=True)
        else:
            box = _overlap(whole, within)
            if box is None:  # the reach is off the field
                found = None
            elif self.proposer is not None:
                found = self._search_proposals(frame, box, whole=box == whole)
            else:
                found = self._search(frame, box, None, whole=box == whole)
        self._missed = found is None
        return found

    def detect_in(self, frame: np.ndarray, roi: tuple[int, int, int, int],
                  near: tuple[float, float] | None = None,
                  within: tuple[int, int, int, int] | None = None) -> Detection | None:
        """The ball inside roi = (u0, v0, u1, v1) (half-open), or None; among cells over the
        threshold the best scored wins (`near` breaks no ties: the score is calibrated).
        With a proposal model, a region larger than a proposal's window, and any region
        after a frame without the ball (a coasting track: the ball is likely still hidden), is
        left to the proposals over the whole image (its part `within`, the tracker's reach)
        and the window at `near` (the prediction): a frame then never pays for a failed
        region and the whole-image search both."""
        margin = self.config.roi_margin_px
        u0, v0, u1, v1 = roi
        box = (u0 - margin, v0 - margin, u1 + margin, v1 + margin)
        if self.proposer is not None and near is not None and (
                self._missed or (box[2] - box[0]) * (box[3] - box[1]) > self._roi_limit):
            # A region of interest costlier than the proposals, or likely to fail: they cover
            # the whole image, with the prediction's window checked beside them; detect() on
            # this frame then has nothing left to do.
            self._proposed_frame = frame
            whole = self._whole(frame)
            box = _overlap(whole, within)
            found = (self._confirm(frame, [near], self._tracked_logit) if box is None else
                     self._search_proposals(frame, box, near, self._tracked_logit,
                                            whole=box == whole))
        else:
            found = self._search(frame, box, near, self._tracked_logit)
        self._missed = found is None
        return found

    def _search(self, frame: np.ndarray, box: tuple[int, int, int, int],
                near: tuple[float, float] | None, least: float | None = None,
                context: int | None = None, whole: bool = False) -> Detection | None:
        c = self._context if context is None else context
        cells = self._cells(frame, box, c, self.net, self.factor, self.config.flips, whole=whole)
        if cells is None:
            return None
        scores, du, dv, to_image = cells
        index = int(np.argmax(scores))
        row, col = divmod(index, scores.shape[1])
        best = float(scores[row, col])
        if not best >= (self._logit if least is None else least):
            return None
        return self._detection(*to_image(col + du[row, col], row + dv[row, col]), best)

    def _whole(self, frame: np.ndarray) -> tuple[int, int, int, int]:
        """The whole-image search's box: the field's bounding box, else the image."""
        if self._box is not None:
            return self._box
        height, width = frame.shape[:2]
        return (0, 0, width, height)

    def _search_proposals(self, frame: np.ndarray, box: tuple[int, int, int, int],
                          near: tuple[float, float] | None = None, least: float | None = None,
                          whole: bool = True) -> Detection | None:
        """The proposer's best peaks over its threshold (cells at least their 8 neighbours),
        checked together by the model in windows of one size around them (the ball's radius
        and half a proposal cell, and `context_diameters` of picture around, as in a region
        of interest); the best cell over `threshold` is the ball. `whole`: `box` is the
        whole-image search's (its cells' mask is kept)."""
        cells = self._cells(frame, box, self._context, self.proposer, self._proposer_factor, 0,
                            cheap=True, whole=whole)
        if cells is None:
            return None
        scores, du, dv, to_image = cells
        peaks = (scores >= self._proposal_logit) & (scores >= cv2.dilate(scores, _NEIGHBOURS))
        rows, cols = np.nonzero(peaks)
        order = np.argsort(-scores[rows, cols])[:self.config.proposals]
        centres = [to_image(col + du[row, col], row + dv[row, col])
                   for row, col in zip(rows[order], cols[order], strict=True)]
        if near is not None:
            centres.insert(0, near)
        if not centres:
            return None
        return self._confirm(frame, centres, least)

    def _confirm(self, frame: np.ndarray, centres: list[tuple[float, float]],
                 least: float | None = None) -> Detection | None:
        """The model's best cell over `threshold` in windows around `centres`, in one pass."""
        half, side, size, keep, centres_px = self._window
        corners, windows = [], []
        for u, v in centres:
            u0, v0 = round(u) - half, round(v) - half
            corners.append((u0, v0))
            window = _window(frame, u0, v0, side)
            windows.append(cv2.resize(window, (size, size), interpolation=cv2.INTER_AREA))
        logits, du, dv = self.net.batch(windows)
        scale = side / size  # image px per network px
        best_score, best = -math.inf, None
        for index, (u0, v0) in enumerate(corners):
            window_scores = logits[index, keep, keep]
            on_field = self._on_field(u0 + centres_px, v0 + centres_px)
            if on_field is not None:
                window_scores = np.where(on_field, window_scores, -np.inf)
            flat = int(np.argmax(window_scores))
            row, col = divmod(flat, window_scores.shape[1])
            if window_scores[row, col] > best_score:
                best_score = float(window_scores[row, col])
                r, c = row + keep.start, col + keep.start
                best = (u0 + ((c + du[index, r, c]) * self.net.stride + 0.5) * scale - 0.5,
                        v0 + ((r + dv[index, r, c]) * self.net.stride + 0.5) * scale - 0.5)
        if best is None or not best_score >= (self._logit if least is None else least):
            return None
        return self._detection(*best, best_score)

    def _on_field(self, us: np.ndarray, vs: np.ndarray) -> np.ndarray | None:
        """(len(vs), len(us)) bools: the field mask at pixels `us` x `vs` (clipped to the
        image); None without a field."""
        if self._field is None:
            return None
        height, width = self._field.shape[:2]
        ui = np.clip(np.rint(us).astype(int), 0, width - 1)
        vi = np.clip(np.rint(vs).astype(int), 0, height - 1)
        return self._field[vi[:, None], ui[None, :]] > 0

    def _detection(self, u: float, v: float, logit: float) -> Detection:
        return Detection(float(u), float(v), math.pi * self.radius_px**2, 1.0,
                         score=1.0 / (1.0 + math.exp(-logit)))

    def _cells(self, frame: np.ndarray, box: tuple[int, int, int, int], context: int,
               net: BallNet, factor: float, flips: int, cheap: bool = False,
               whole: bool = False):
        """`net`'s scores over `box` of the frame (-inf at cells outside it or off the field),
        its offsets, and the map from (column, row) in cells to image pixels; None for a box
        too small. `cheap`: the picture rescaled by halvings and a bilinear rest (several
        times faster than by area, as the network was trained: for proposals). `whole`: a
        box of the whole-image search, the same each time: its cells' mask is kept."""
        height, width = frame.shape[:2]
        u0, v0, u1, v1 = box
        # The picture around the box too: the network needs context at the box's edges.
        cu0, cv0 = max(0, int(u0) - context), max(0, int(v0) - context)
        cu1, cv1 = min(width, int(u1) + context), min(height, int(v1) + context)
        if cu1 - cu0 < 4 or cv1 - cv0 < 4:
            return None
        crop = frame[cv0:cv1, cu0:cu1]
        if crop.ndim == 2:
            crop = cv2.cvtColor(crop, cv2.COLOR_GRAY2BGR)
        size = (max(4, round((cu1 - cu0) * factor)), max(4, round((cv1 - cv0) * factor)))
        if cheap:
            small = _shrink_fast(crop, size)
        else:
            small = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
        sx, sy = size[0] / (cu1 - cu0), size[1] / (cv1 - cv0)  # network px per image px
        logits, du, dv = net(small, flips)
        stride = net.stride

        def to_image(col: float, row: float) -> tuple[float, float]:
            # cv2.resize: x_small + 0.5 = (x + 0.5) * s.
            return (float(cu0 + (col * stride + 0.5) / sx - 0.5),
                    float(cv0 + (row * stride + 0.5) / sy - 0.5))

        key = (box, cu0, cv0, cu1, cv1, logits.shape, stride) if whole else None
        inside = self._inside.get(key) if whole else None
        if inside is None:
            us = cu0 + (np.arange(logits.shape[1]) * stride + 0.5) / sx - 0.5
            vs = cv0 + (np.arange(logits.shape[0]) * stride + 0.5) / sy - 0.5
            inside = ((us >= u0) & (us < u1))[None, :] & ((vs >= v0) & (vs < v1))[:, None]
            on_field = self._on_field(us, vs)
            if on_field is not None:
                inside &= on_field
            if whole:
                self._inside[key] = inside
        return np.where(inside, logits, -np.inf), du, dv, to_image


class ProposalWindow(NamedTuple):
    """Where the model checks a proposal: `half` px from the proposal to the window's edge
    (`side` px a side), `size` network px a side, its cells `keep` x `keep` inside the part
    the proposal may be in (the rest is context), their centres at `centres` px from the
    window's corner (along either axis)."""

    half: int
    side: int
    size: int
    keep: slice
    centres: np.ndarray


# From this many pixels on, an image's planes split and scaled one by one become the network's
# input faster than by cv2.dnn.blobFromImage (one core: 45 against 153 us at 160 x 160, 120
# against 165 us at 280 x 280; 16 against 10 us at 60 x 60).
_SPLIT_BLOB_PIXELS = 128 * 128


def _blob(image: np.ndarray, mean: float, scale: float) -> np.ndarray:
    """cv2.dnn.blobFromImage(image, scale, mean=(mean,) * 3) to the bit: (x - mean) * scale in
    float32, (1, 3, H, W), for an (H, W, 3) uint8 image."""
    height, width = image.shape[:2]
    if height * width < _SPLIT_BLOB_PIXELS:
        return cv2.dnn.blobFromImage(image, scale, mean=(mean,) * 3)
    blob = np.empty((1, 3, height, width), np.float32)
    for channel, plane in enumerate(cv2.split(image)):
        np.subtract(plane, np.float32(mean), out=blob[0, channel], dtype=np.float32)
    blob *= np.float32(scale)
    return blob


_NEIGHBOURS = np.ones((3, 3), np.uint8)  # a cell and its 8 neighbours (peaks of a score map)


def _window(frame: np.ndarray, u0: int, v0: int, side: int) -> np.ndarray:
    """The frame's side x side pixels from (u0, v0), edge pixels repeated beyond the image
    (the window's centre is in the image); grey frames come back BGR."""
    height, width = frame.shape[:2]
    x0, y0, x1, y1 = max(0, u0), max(0, v0), min(width, u0 + side), min(height, v0 + side)
    window = frame[y0:y1, x0:x1]
    if x1 - x0 != side or y1 - y0 != side:
        window = cv2.copyMakeBorder(window, y0 - v0, v0 + side - y1, x0 - u0, u0 + side - x1,
                                    cv2.BORDER_REPLICATE)
    if window.ndim == 2:
        window = cv2.cvtColor(window, cv2.COLOR_GRAY2BGR)
    return window


def _shrink_fast(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`image` at `size` (w, h) by area halvings while the rest is at most 1/2, then bilinear:
    cv2.resize's pixel mapping of the whole step (x' + 0.5 = (x + 0.5) * s) up to the odd
    pixel a halving drops at the far edges."""
    while image.shape[1] >= 2 * size[0] and image.shape[0] >= 2 * size[1]:
        height, width = image.shape[:2]
        image = cv2.resize(image[:height // 2 * 2, :width // 2 * 2], (width // 2, height // 2),
                           interpolation=cv2.INTER_AREA)
    return cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)


def _model_path(name: str) -> Path:
    """`name` as given where it is a file, else looked up as the checkout's or the installed
    share's (models/ball_proposals.onnx)."""
    path = Path(name)
    if path.is_file() or path.is_absolute():
        return path
    try:
        return data_file(path, 'foosball_vision')
    except FileNotFoundError:
        return path  # BallNet says it is missing


def _overlap(box: tuple[int, int, int, int], within: tuple[int, int, int, int] | None
             ) -> tuple[int, int, int, int] | None:
    """The part of `box` inside `within` (None: all of it); None where they do not meet."""
    if within is None:
        return box
    u0, v0 = max(box[0], within[0]), max(box[1], within[1])
    u1, v1 = min(box[2], within[2]), min(box[3], within[3])
    return (u0, v0, u1, v1) if u0 < u1 and v0 < v1 else None


def _band(box: tuple[int, int, int, int], index: int, parts: int) -> tuple[int, int, int, int]:
    """Band `index` of `parts` equal bands across the box's longer side."""
    u0, v0, u1, v1 = box
    if u1 - u0 >= v1 - v0:
        return (u0 + (u1 - u0) * index // parts, v0, u0 + (u1 - u0) * (index + 1) // parts, v1)
    return (u0, v0 + (v1 - v0) * index // parts, u1, v0 + (v1 - v0) * (index + 1) // parts)


def _logit(probability: float) -> float:
    return math.log(probability / (1.0 - probability))
