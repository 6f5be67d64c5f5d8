"""Train the learned ball detector (foosball_vision.ball_net) on synthetic and real frames.

`foosball train config/train/ball_detector.yaml` (docs/vision.md). CleanRL's layout: the
hyperparameters in one dataclass, then the data, the network, the loop, top to bottom.

Data: 48 x 48 patches at the network's scale (the ball `ball_diameter` px across, jittered),
cut from
- the simulator's camera (foosball_sim.camera: top-down, flat colours), balls of random colour;
- the independent footage (foosball_evaluation.footage: perspective, lens, lamp, glare, blur,
  JPEG), its camera pose, lens, light and ball colour drawn at random per clip;
- labelled real frames (YOLO directories, `real:`), e.g. the kickertech foosball dataset;
each patch then recoloured (hue, saturation, exposure, gamma, channel gains), blurred, noised
and JPEG-compressed at random, and flipped or turned. A ball counts as visible when at least
`min_visible` of it shows (footage and camera truth); real labels are visible balls.

Targets per output cell (CenterNet): a gaussian score map around the ball's cell, trained
with the penalty-reduced focal loss, and the centre's offset within the cell (L1) near it.
The result is written as ONNX with a YAML beside it (ball_net.BallNet's format): ONNX Runtime
or OpenCV's dnn runs it, no torch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from foosball_core.config import config_from_mapping

PATCH = 48  # network pixels a side of a training patch
PATCHES_VERSION = 2  # of the patch cutting: cached patches of another version are cut again
AUGMENTS = ('full', 'mild')  # photometric augmentation strengths (_photometric)


@dataclass(frozen=True)
class RealSource:
    """A labelled directory of real frames: images with YOLO txt labels."""

    images: str  # directory of .jpg/.png frames
    labels: str  # directory of .txt YOLO labels named like the frames
    pattern: str = '*'  # the frames' file names to take (a glob: one clip of a directory)
    ball_class: int = 0
    player_class: int = 1  # the labelled players: hard negatives
    copies: int = 4  # augmented patches per labelled ball (and as many without)
    augment: str = 'full'  # 'full': any felt and ball colour; 'mild': this camera's colours

    def __post_init__(self) -> None:
        if self.augment not in AUGMENTS:
            raise ValueError(f'real augment must be one of {AUGMENTS}, got {self.augment!r}')


@dataclass(frozen=True)
class BallDetectorTraining:
    """Hyperparameters and data of one training run."""

    algorithm: str = 'ball_detector'
    seed: int = 1
    ball_diameter: float = 8.0  # network px across the ball
    channels: tuple[int, ...] = (16, 32, 32, 32, 32)  # of the 3x3 layers: strides 2, 2, 1...
    strided: int = 2  # leading layers of stride 2: cells 2 ** strided network px apart
    dilations: tuple[int, ...] = (1, 2, 4)  # of the layers after the strided ones
    sim_frames: int = 1500  # simulator camera frames (a patch with and one without the ball)
    footage_clips: int = 24  # independent footage clips ...
    footage_frames: int = 25  # ... frames used of each
    real: tuple[RealSource, ...] = ()
    min_visible: float = 0.4  # visible share of the ball for it to count
    steps: int = 12000  # optimiser steps
    batch_size: int = 128
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    heat_sigma: float = 0.6  # cells: the gaussian of the score target
    offset_weight: float = 1.0
    validation_share: float = 0.05
    mining_every: int = 4000  # steps between rounds of hard-negative mining (0: none): ...
    mining_per_frame: int = 4  # ... the network's best false peaks in each real frame ...
    mining_copies: int = 2  # ... each cut this many times into the training patches
    threads: int = 2  # torch threads

    def __post_init__(self) -> None:
        object.__setattr__(self, 'channels', tuple(int(c) for c in self.channels))
        object.__setattr__(self, 'dilations', tuple(int(d) for d in self.dilations))
        object.__setattr__(self, 'real', tuple(
            r if isinstance(r, RealSource) else config_from_mapping(RealSource, r, 'real')
            for r in self.real))
        if self.strided not in (1, 2, 3):
            raise ValueError(f'strided must be 1, 2 or 3 (cells 2, 4 or 8 px apart), got '
                             f'{self.strided!r}')
        if len(self.channels) != self.strided + len(self.dilations):
            raise ValueError(f'channels ({self.channels}) must list {self.strided} strided '
                             f'layers and one per dilation ({self.dilations})')


# --- patches --------------------------------------------------------------------------------


@dataclass
class PatchSet:
    """Training patches (N, PATCH, PATCH, 3) uint8 BGR and their ball (u, v, visible)."""

    images: np.ndarray
    balls: np.ndarray  # (N, 3) float32: u, v in patch pixels (pixel centres), 1 visible / 0

    @classmethod
    def join(cls, parts: list[PatchSet]) -> PatchSet:
        return cls(np.concatenate([p.images for p in parts]),
                   np.concatenate([p.balls for p in parts]))


class PatchCutter:
    """Cuts augmented network-scale patches out of frames."""

    def __init__(self, ball_diameter: float, rng: np.random.Generator,
                 augment: str = 'full') -> None:
        self.ball_diameter = ball_diameter
        self.rng = rng
        self.augment = augment
        self.images: list[np.ndarray] = []
        self.balls: list[tuple[float, float, float]] = []

    def cut(self, frame: np.ndarray, centre: tuple[float, float], diameter_px: float,
            ball: tuple[float, float] | None) -> None:
        """One patch around `centre` (image px) of a frame whose ball is `diameter_px`
        across, at `ball` (image px) if visible, else None."""
        rng = self.rng
        scale = self.ball_diameter / diameter_px * math.exp(rng.uniform(-0.25, 0.25))
        half = (PATCH / 2 + 2) / scale
        height, width = frame.shape[:2]
        u0, v0 = math.floor(centre[0] - half), math.floor(centre[1] - half)
        u1, v1 = math.ceil(centre[0] + half), math.ceil(centre[1] + half)
        pad = max(0, -u0, -v0, u1 - width, v1 - height)
        if pad:
            frame = cv2.copyMakeBorder(frame, pad, pad, pad, pad, cv2.BORDER_REFLECT_101)
        crop = frame[v0 + pad:v1 + pad, u0 + pad:u1 + pad]
        size = (max(PATCH, round((u1 - u0) * scale)), max(PATCH, round((v1 - v0) * scale)))
        small = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
        sx, sy = size[0] / (u1 - u0), size[1] / (v1 - v0)
        ou = int(rng.integers(0, size[0] - PATCH + 1))
        ov = int(rng.integers(0, size[1] - PATCH + 1))
        patch = small[ov:ov + PATCH, ou:ou + PATCH]
        bu = bv = -1e3
        visible = 0.0
        if ball is not None:
            bu = (ball[0] - u0 + 0.5) * sx - 0.5 - ou
            bv = (ball[1] - v0 + 0.5) * sy - 0.5 - ov
            visible = float(-0.5 <= bu <= PATCH - 0.5 and -0.5 <= bv <= PATCH - 0.5)
        patch, bu, bv = _turn(patch, bu, bv, int(rng.integers(8)))
        self.images.append(_photometric(patch, rng, mild=self.augment == 'mild'))
        self.balls.append((bu, bv, visible))

    def result(self) -> PatchSet:
        return PatchSet(np.array(self.images, np.uint8), np.array(self.balls, np.float32))


def _turn(patch: np.ndarray, u: float, v: float, turn: int) -> tuple[np.ndarray, float, float]:
    """One of the 8 flips and quarter turns of a square patch, with the ball moved along."""
    last = PATCH - 1
    if turn & 4:
        patch, u, v = patch.transpose(1, 0, 2), v, u
    if turn & 2:
        patch, u = patch[:, ::-1], last - u
    if turn & 1:
        patch, v = patch[::-1], last - v
    return np.ascontiguousarray(patch), u, v


def _photometric(patch: np.ndarray, rng: np.random.Generator, mild: bool = False
                 ) -> np.ndarray:
    """Random colours, exposure, blur, noise and JPEG: felt, ball, light and camera vary.
    `mild` keeps the picture's own colours (a real camera's frames: the look to be learned)
    and draws exposure, gamma and white balance from a third of the range."""
    image = patch
    if not mild and rng.random() < 0.6:  # hue turned, saturation scaled: another felt, ball
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV).astype(np.int16)
        hsv[..., 0] = (hsv[..., 0] + int(rng.integers(0, 180))) % 180
        hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(0.3, 1.3), 0, 255)
        image = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2BGR)
    spread = 1 / 3 if mild else 1.0
    values = image.astype(np.float32) / 255.0
    values = values ** math.exp(rng.uniform(-0.5, 0.5) * spread)  # gamma
    exposure = rng.uniform(0.8, 1.25) if mild else rng.uniform(0.5, 1.5)
    balance = rng.uniform(0.95, 1.05, 3) if mild else rng.uniform(0.85, 1.15, 3)
    values *= exposure * balance
    values += rng.uniform(-0.08, 0.08) * spread
    if rng.random() < 0.3:  # a gradient of light across the patch (a lamp's hot spot)
        ramp = np.linspace(-1, 1, PATCH, dtype=np.float32)
        angle = rng.uniform(0, 2 * math.pi)
        values *= 1 + rng.uniform(0, 0.3) * (math.cos(angle) * ramp[None, :, None]
                                             + math.sin(angle) * ramp[:, None, None])
    if rng.random() < 0.3:
        values = cv2.GaussianBlur(values, (0, 0), rng.uniform(0.3, 1.2))
    if rng.random() < 0.2:  # motion blur along a random direction
        length = int(rng.integers(2, 6))
        kernel = np.zeros((length * 2 + 1,) * 2, np.float32)
        angle = rng.uniform(0, math.pi)
        for t in np.linspace(-length, length, 4 * length + 1):
            kernel[round(length + t * math.sin(angle)), round(length + t * math.cos(angle))] = 1
        values = cv2.filter2D(values, -1, kernel / kernel.sum())
    values += rng.normal(0, rng.uniform(0, 0.03), values.shape).astype(np.float32)
    image = np.clip(values * 255 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        quality = int(rng.integers(35, 96))
        image = cv2.imdecode(cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, quality])[1],
                             cv2.IMREAD_COLOR)
    return image


def _field_pixel(rng: np.random.Generator, calibration, length: float, width: float
                 ) -> tuple[float, float]:
    """A random pixel of the field (and 2 cm around it)."""
    point = (rng.uniform(-0.02, length + 0.02), rng.uniform(-0.02, width + 0.02))
    u, v = np.atleast_2d(calibration.table_to_pixel([point]))[0]
    return float(u), float(v)


def sim_patches(cfg: BallDetectorTraining, rng: np.random.Generator) -> PatchSet:
    """Patches of the simulator's camera, a ball of random colour, with and without it."""
    from foosball_core.table import Team, load_table
    from foosball_sim.camera import CameraConfig, SyntheticCamera
    from foosball_sim.game import Game
    from foosball_sim.policies import ScriptedPolicy, TrackingBlocker

    table = load_table()
    cutter = PatchCutter(cfg.ball_diameter, rng)
    length, width = table.field.length, table.field.width
    games = max(1, cfg.sim_frames // 300)
    for game_index in range(games):
        size = ((640, 360), (960, 540), (1280, 720))[game_index % 3]
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        if game_index % 3 == 0:  # a white ball: the hard case
            colour = tuple(int(c) for c in rng.integers(200, 256, 3))
        other = tuple(255 - c for c in colour)
        margin = round(12 * size[1] / 360)
        cameras = [SyntheticCamera(table, CameraConfig(
            width=size[0], height=size[1], margin_px=margin, motion_blur=True,
            ball_bgr=ball), seed=game_index) for ball in (colour, other)]
        calibration = cameras[0].calibration
        ends = np.atleast_2d(calibration.table_to_pixel([[0.0, 0.0], [table.ball.diameter, 0.0]]))
        diameter = float(np.linalg.norm(ends[1] - ends[0]))
        game = Game.with_limits(table, int(rng.integers(1 << 30)), time_limit=1e9,
                                goal_limit=10**6)
        policies = (ScriptedPolicy(table), TrackingBlocker(table))
        for _ in range(cfg.sim_frames // games):
            for _ in range(int(rng.integers(2, 8))):
                for team in Team:
                    game.set_targets(team, policies[team].act(game.observe(team)))
                game.step()
            frame, recoloured = (camera.render(game.physics) for camera in cameras)
            x, y = game.physics.ball_state()[:2]
            shown = np.count_nonzero(np.any(frame != recoloured, axis=2))
            visible = shown >= cfg.min_visible * math.pi * diameter**2 / 4
            u, v = np.atleast_2d(calibration.table_to_pixel([[x, y]]))[0]
            ball = (u, v) if visible else None
            jitter = rng.normal(0, 0.3 * PATCH / cfg.ball_diameter * diameter / 2, 2)
            cutter.cut(frame, (u + jitter[0], v + jitter[1]), diameter, ball)
            cutter.cut(frame, _field_pixel(rng, calibration, length, width), diameter, ball)
    return cutter.result()


def random_footage_config(size: tuple[int, int], ball_colour: str, rng: np.random.Generator):
    """An independent-footage camera, lens, lamp and exposure drawn at random."""
    from foosball_evaluation.footage import FootageConfig

    return FootageConfig(
        width=size[0], height=size[1], ball_colour=ball_colour,
        exposure=float(rng.uniform(0, 0.008)), jpeg_quality=int(rng.integers(40, 96)),
        noise_stddev=float(rng.uniform(0, 4)), camera_height=float(rng.uniform(0.8, 1.6)),
        tilt=float(rng.uniform(0, 0.4)), tilt_direction=float(rng.uniform(0, 2 * math.pi)),
        yaw=float(rng.uniform(-0.15, 0.15)), k1=float(rng.uniform(-0.25, 0.02)),
        k2=float(rng.uniform(0, 0.03)),
        lamp_offset=(float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.2, 0.2))),
        lamp_height=float(rng.uniform(0.6, 1.5)), ambient=float(rng.uniform(0.2, 0.6)),
        direct=float(rng.uniform(0.3, 0.6)), hotspot=float(rng.uniform(0, 1)),
        vignette=float(rng.uniform(0, 0.5)), glare=float(rng.uniform(0, 2)))


def footage_patches(cfg: BallDetectorTraining, rng: np.random.Generator) -> PatchSet:
    """Patches of the independent footage, camera, lens, light and ball drawn per clip."""
    from foosball_core.table import load_table
    from foosball_evaluation.footage import render_footage

    table = load_table()
    cutter = PatchCutter(cfg.ball_diameter, rng)
    radius = table.ball.radius
    for clip in range(cfg.footage_clips):
        size = ((640, 360), (960, 540), (1280, 720))[clip % 3]
        seconds = cfg.footage_frames * 4 / table.physics.rate
        while True:  # a lens that folds the picture over is drawn again
            config = random_footage_config(size, ('white', 'orange')[clip % 2], rng)
            try:
                footage = render_footage(table, config, seconds=seconds, seed=10_000 + clip)
                break
            except ValueError:
                continue
        for index, (frame, truth) in enumerate(footage):
            if index % 4:
                continue
            left = footage.ball_pixel(truth.x - radius, truth.y)
            right = footage.ball_pixel(truth.x + radius, truth.y)
            diameter = float(np.linalg.norm(right - left))
            visible = truth.visible_fraction >= cfg.min_visible and truth.on_field
            ball = (truth.u, truth.v) if visible else None
            jitter = rng.normal(0, 0.3 * PATCH / cfg.ball_diameter * diameter / 2, 2)
            cutter.cut(frame, (truth.u + jitter[0], truth.v + jitter[1]), diameter, ball)
            corners = footage.corners_px
            weights = rng.dirichlet(np.ones(4))
            cutter.cut(frame, tuple(weights @ corners), diameter, ball)
    return cutter.result()


def yolo_frames(source: RealSource) -> list[tuple[np.ndarray, list[tuple[float, ...]],
                                                  list[tuple[float, ...]]]]:
    """(frame, ball boxes, player boxes) of a labelled directory, each box (u, v, w, h) in
    pixels, frames in natural order (foosball_evaluation.labelled_footage reads them)."""
    from foosball_evaluation.labelled_footage import yolo_clip

    images = Path(source.images)
    clip = yolo_clip(images, Path(source.labels), str(images), source.ball_class,
                     source.player_class, recursive=False, pattern=source.pattern)
    if not clip.frames:
        raise FileNotFoundError(f'no labelled .jpg or .png frames {source.pattern!r} in '
                                f'{images}')
    return [(image, [(*frame.ball, *frame.ball_size)] if frame.ball is not None else [],
             [(box.u, box.v, box.width, box.height) for box in frame.players])
            for frame, image in clip.images()]


def ball_sizes(frames: list, source: RealSource) -> list[float]:
    """The ball's diameter (px) in each labelled frame: its own box's, else the nearest
    frame's with a ball (a clip may cut between a close-up and the overhead shot, so one
    size per clip would cut the close-ups at the wrong scale; labels are training data)."""
    sizes = [math.sqrt(balls[0][2] * balls[0][3]) if balls else math.nan
             for _, balls, _ in frames]
    known = np.flatnonzero(np.isfinite(sizes))
    if not len(known):
        raise ValueError(f'no ball labels (class {source.ball_class}) in {source.labels}')
    return [sizes[known[np.abs(known - index).argmin()]] for index in range(len(sizes))]


def real_patches(cfg: BallDetectorTraining, source: RealSource,
                 rng: np.random.Generator) -> PatchSet:
    """Patches of labelled real frames: each ball `copies` times, as many at random places
    and as many on the labelled players (the hard look-alikes: heads, feet)."""
    frames = list(yolo_frames(source))
    cutter = PatchCutter(cfg.ball_diameter, rng, source.augment)
    for (frame, balls, others), diameter in zip(frames, ball_sizes(frames, source),
                                                strict=True):
        height, width = frame.shape[:2]
        ball = balls[0][:2] if balls else None
        spread = 0.3 * PATCH / cfg.ball_diameter * diameter / 2
        for _ in range(source.copies):
            if ball is not None:
                jitter = rng.normal(0, spread, 2)
                cutter.cut(frame, (ball[0] + jitter[0], ball[1] + jitter[1]), diameter, ball)
            cutter.cut(frame, (rng.uniform(0, width), rng.uniform(0, height)), diameter, ball)
            if others:
                u, v, w, h = others[int(rng.integers(len(others)))]
                cutter.cut(frame, (u + rng.uniform(-w, w) / 2, v + rng.uniform(-h, h) / 2),
                           diameter, ball)
    return cutter.result()


# --- the network ----------------------------------------------------------------------------


def make_network(cfg: BallDetectorTraining):
    """3x3 convolutions with batch norm: `strided` of stride 2, then dilated ones (the
    context of a few ball diameters), and a 1x1 head: score, du, dv."""
    import torch.nn as nn

    layers, width = [], 3
    for index, channels in enumerate(cfg.channels):
        stride = 2 if index < cfg.strided else 1
        dilation = 1 if index < cfg.strided else cfg.dilations[index - cfg.strided]
        layers += [nn.Conv2d(width, channels, 3, stride=stride, padding=dilation,
                             dilation=dilation, bias=False),
                   nn.BatchNorm2d(channels), nn.ReLU()]
        width = channels
    layers.append(nn.Conv2d(width, 3, 1))
    return nn.Sequential(*layers)


def receptive_field(cfg: BallDetectorTraining) -> int:
    """Network pixels a cell's output sees across: the strided 3x3 layers, then the dilated."""
    return (1 + sum(2 * 2**index for index in range(cfg.strided))
            + sum(2 * dilation * output_stride(cfg) for dilation in cfg.dilations))


def output_stride(cfg: BallDetectorTraining) -> int:
    """Network pixels between the output's cells."""
    return 2**cfg.strided


INPUT_MEAN = 127.5  # network input = (BGR - INPUT_MEAN) * INPUT_SCALE
INPUT_SCALE = 1 / 64


def normalise(images):
    """uint8 BGR batches (B, 3, H, W) as the network's input."""
    return (images.float() - INPUT_MEAN) * INPUT_SCALE


def export_onnx(network, cfg: BallDetectorTraining, path: Path,
                about: Mapping[str, Any] | None = None) -> Path:
    """Write the network as ONNX (any input size) and, beside it, the YAML ball_net.BallNet
    reads: the ball's size and input scaling, with `about` (how it was trained)."""
    import warnings

    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    network = network.eval()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')  # the TorchScript exporter's deprecation notice
        torch.onnx.export(network, torch.zeros(1, 3, PATCH, PATCH), str(path), dynamo=False,
                          input_names=['image'], output_names=['score_du_dv'],
                          dynamic_axes={'image': {0: 'batch', 2: 'height', 3: 'width'},
                                        'score_du_dv': {0: 'batch', 2: 'rows', 3: 'cols'}})
    meta = {'ball_diameter': cfg.ball_diameter, 'stride': output_stride(cfg),
            'input_mean': INPUT_MEAN,
            'input_scale': INPUT_SCALE, 'receptive_field': receptive_field(cfg),
            'outputs': 'score logit, du, dv (cells)',
            **dict(about or {})}
    path.with_suffix('.yaml').write_text(_yaml(meta))
    return path


def _targets(balls, cells: int, sigma: float, stride: int):
    """Score targets (B, cells, cells) and offset targets / weights (B, 2 | 1, cells, cells)."""
    import torch

    centres = torch.arange(cells, dtype=torch.float32) * stride
    cu = (balls[:, 0:1] - centres[None, :]) / stride  # (B, cells) ball - cell, in cells
    cv = (balls[:, 1:2] - centres[None, :]) / stride
    distance2 = cv[:, :, None] ** 2 + cu[:, None, :] ** 2
    visible = balls[:, 2, None, None]
    heat = torch.exp(-distance2 / (2 * sigma**2)) * visible
    offsets = torch.stack((cu[:, None, :].expand(-1, cells, -1),
                           cv[:, :, None].expand(-1, -1, cells)), dim=1)
    near = ((distance2 <= 1.0).float() * visible)[:, None]
    return heat, offsets, near


def focal_loss(logits, heat):
    """CenterNet's penalty-reduced focal loss, per visible ball (and a floor of 1)."""
    import torch

    probability = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    positive = heat >= 0.999
    # The peak cell: targets at the one cell whose centre is nearest.
    flat = heat.flatten(1)
    peak = torch.zeros_like(flat, dtype=torch.bool)
    peak[torch.arange(len(flat)), flat.argmax(1)] = flat.max(1).values > 0.3
    positive = positive | peak.view_as(heat)
    pos = -((1 - probability) ** 2) * torch.log(probability) * positive
    neg = -((1 - heat) ** 4) * probability**2 * torch.log(1 - probability) * ~positive
    return (pos.sum() + neg.sum()) / positive.sum().clamp(min=1)


def train(config: Mapping[str, Any], run_dir: Path, resume: bool = False,
          progress: bool = True, address: str | None = None) -> Path:
    """The whole run: patches (cached in run_dir/patches_*.npz), training, the ONNX model."""
    import torch

    del resume, address  # a run of minutes: it starts over
    cfg = config_from_mapping(BallDetectorTraining, dict(config), 'ball_detector')
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    cv2.setNumThreads(1)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / 'config.yaml').write_text(_yaml(asdict(cfg)))
    patches = load_or_make_patches(cfg, run_dir, progress)
    rng = np.random.default_rng(cfg.seed)
    order = rng.permutation(len(patches.images))
    held = max(1, int(len(order) * cfg.validation_share))
    validation, training = order[:held], order[held:]
    images = torch.from_numpy(patches.images).permute(0, 3, 1, 2).contiguous()
    balls = torch.from_numpy(patches.balls)
    network = make_network(cfg)
    optimiser = torch.optim.AdamW(network.parameters(), lr=cfg.learning_rate,
                                  weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, cfg.learning_rate, cfg.steps)
    cells = PATCH // output_stride(cfg)
    log = (run_dir / 'log.csv').open('w')
    log.write('step,seconds,loss,val_loss,val_found,val_false,val_error_px\n')
    started = time.time()
    for step in range(1, cfg.steps + 1):
        if cfg.mining_every and step % cfg.mining_every == 0 and cfg.real:
            mined = mine_hard_negatives(network, cfg, rng)
            first = len(images)
            images = torch.cat((images, torch.from_numpy(mined.images).permute(0, 3, 1, 2)))
            balls = torch.cat((balls, torch.from_numpy(mined.balls)))
            training = np.concatenate((training, np.arange(first, len(images))))
            if progress:
                print(f'step {step}: {len(mined.images)} patches mined at false peaks',
                      flush=True)
        batch = torch.from_numpy(rng.choice(training, cfg.batch_size))
        loss = _loss(network, images[batch], balls[batch], cells, cfg)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        if step % 500 == 0 or step == cfg.steps:
            figures = evaluate_patches(network, images[validation], balls[validation], cells,
                                       cfg)
            line = (f'{step},{time.time() - started:.0f},{loss.item():.4f},'
                    f'{figures["loss"]:.4f},{figures["found"]:.4f},{figures["false"]:.4f},'
                    f'{figures["error_px"]:.3f}')
            log.write(line + '\n')
            log.flush()
            if progress:
                print(line, flush=True)
    about = {'trained': f'foosball train, {cfg.steps} steps, {len(training)} patches, '
                        f'{time.time() - started:.0f} s',
             'validation': figures, 'config': asdict(cfg)}
    return export_onnx(network, cfg, run_dir / 'ball_detector.onnx', about)


def mine_hard_negatives(network, cfg: BallDetectorTraining, rng: np.random.Generator
                        ) -> PatchSet:
    """Patches where the network, run over whole real frames, scores its best peaks away
    from the labelled ball (white spots, hands, rod ends): the look-alikes random patches
    rarely show it."""
    import torch

    cutter = PatchCutter(cfg.ball_diameter, rng)
    stride = output_stride(cfg)
    network.eval()
    for source in cfg.real:
        frames = list(yolo_frames(source))
        for (frame, balls, _), diameter in zip(frames, ball_sizes(frames, source),
                                               strict=True):
            factor = cfg.ball_diameter / diameter
            height, width = frame.shape[:2]
            size = (max(PATCH, round(width * factor)), max(PATCH, round(height * factor)))
            small = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
            with torch.no_grad():
                logits = network(normalise(torch.from_numpy(small).permute(2, 0, 1)[None]))
                logits = logits[0, 0]
                peaks = logits == torch.nn.functional.max_pool2d(
                    logits[None, None], 3, stride=1, padding=1)[0, 0]
            rows, cols = torch.nonzero(peaks & (logits > -1.5), as_tuple=True)
            order = torch.argsort(logits[rows, cols], descending=True)
            ball = balls[0][:2] if balls else None
            taken = 0
            for index in order.tolist():
                u = (int(cols[index]) * stride + 0.5) * width / size[0] - 0.5
                v = (int(rows[index]) * stride + 0.5) * height / size[1] - 0.5
                if ball is not None and math.hypot(u - ball[0], v - ball[1]) < 1.5 * diameter:
                    continue
                for _ in range(cfg.mining_copies):
                    jitter = rng.normal(0, 0.2 * PATCH / cfg.ball_diameter * diameter / 2, 2)
                    cutter.cut(frame, (u + jitter[0], v + jitter[1]), diameter, ball)
                taken += 1
                if taken == cfg.mining_per_frame:
                    break
    network.train()
    return cutter.result()


def _loss(network, images, balls, cells, cfg):
    import torch

    output = network(normalise(images))
    heat, offsets, near = _targets(balls, cells, cfg.heat_sigma, output_stride(cfg))
    score = focal_loss(output[:, 0], heat)
    offset = (torch.abs(output[:, 1:] - offsets) * near).sum() / near.sum().clamp(min=1)
    return score + cfg.offset_weight * offset


def evaluate_patches(network, images, balls, cells, cfg) -> dict[str, float]:
    """On held-out patches: loss, share of visible balls found (best cell over 0.5 within
    one ball diameter), false detections on ball-less patches, median error in network px."""
    import torch

    network.eval()
    with torch.no_grad():
        output = network(normalise(images))
        stride = output_stride(cfg)
        heat = _targets(balls, cells, cfg.heat_sigma, stride)[0]
        loss = focal_loss(output[:, 0], heat).item()
        flat = output[:, 0].flatten(1)
        best, index = flat.max(1)
        rows, cols = index // cells, index % cells
        picked = torch.arange(len(index))
        u = (cols + output[picked, 1, rows, cols]) * stride
        v = (rows + output[picked, 2, rows, cols]) * stride
        error = torch.hypot(u - balls[:, 0], v - balls[:, 1])
        detected = best > 0
        visible = balls[:, 2] > 0
        found = detected & visible & (error < cfg.ball_diameter)
        network.train()
        return {'loss': loss,
                'found': found.float().sum().item() / max(1, visible.sum().item()),
                'false': (detected & ~visible).float().sum().item() / max(1, (~visible).sum()
                                                                          .item()),
                'error_px': error[found].median().item() if found.any() else math.nan}


def load_or_make_patches(cfg: BallDetectorTraining, directory: Path,
                         progress: bool) -> PatchSet:
    """The run's patches, one file per source in `directory`, each reused when a run made it
    with the same settings."""
    common = (PATCHES_VERSION, cfg.seed, cfg.ball_diameter, cfg.min_visible)
    sources = [('sim', (cfg.sim_frames,), sim_patches),
               ('footage', (cfg.footage_clips, cfg.footage_frames), footage_patches)]
    sources += [(f'real{index}', (source,),
                 lambda cfg, rng, source=source: real_patches(cfg, source, rng))
                for index, source in enumerate(cfg.real)]
    parts = []
    for index, (name, settings, make) in enumerate(sources):
        key = repr((*common, *settings))
        path = directory / f'patches_{name}.npz'
        if path.is_file():
            with np.load(path) as cached:
                if str(cached['key']) == key:
                    parts.append(PatchSet(cached['images'], cached['balls']))
                    continue
        started = time.time()
        part = make(cfg, np.random.default_rng((cfg.seed, index)))
        np.savez(path, key=key, images=part.images, balls=part.balls)
        parts.append(part)
        if progress:
            print(f'patches: {name}: {len(part.images)} ({int(part.balls[:, 2].sum())} with '
                  f'the ball) in {time.time() - started:.0f} s', flush=True)
    return PatchSet.join(parts)


def _yaml(mapping: dict) -> str:
    import yaml

    return yaml.safe_dump(mapping, sort_keys=False)


__all__ = ['BallDetectorTraining', 'PatchSet', 'RealSource', 'export_onnx', 'make_network',
           'train']
