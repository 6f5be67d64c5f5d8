"""Independent footage: a second, harder synthetic camera for the tracker's tests and benchmarks.

The simulator's own camera (foosball_sim.camera) draws the table flat from straight above, the
way the tracker was built for. This module films the same kind of game in another way, as a
real overhead camera on a retail table would see it (GitHub issue 15), and shares no drawing
code with it:

- a pinhole camera (intrinsics, pose) a metre or so up, tilted a few degrees off the vertical
  and turned about its axis, so the field is a trapezoid, behind a barrel lens (radial k1, k2;
  points go through cv2.projectPoints, pixels back to rays by inverting the same model);
- the static scene is ray-cast once per clip, supersampled: green felt with a procedural noise
  texture (fixed per clip) and faint mowing stripes, white lines (centre line and circle,
  goal and penalty boxes), the walls' inner faces and tops in wood, dark goal mouths, and the
  eight steel rods (cylinders across the whole table) with their highlights;
- light from one lamp over the table: a broad gaussian hot spot, soft shadows of the rods on
  the felt (a lamp of finite size), the lens' vignette, a warm tint;
- per frame the ball, ray-cast in a small window: a shaded sphere at ball-centre height with
  a specular glare spot offset towards the lamp (white: it notches an orange ball's colour
  blob), its soft shadow and contact shadow on the felt, the shadows of rods and players on
  it, clipped at the goal lines (the end boards cover the goal pockets), averaged over
  sub-frame samples of its motion during the exposure (fast balls are streaks);
- then the players (per team red-ish and blue-ish cuboid figures: head, torso, leg and foot),
  hanging from their rods at the slide and swung by the spin, flat-shaded by the lamp, drawn
  OVER the ball, with soft shadows on the felt (and, above, on the ball);
- sensor noise (gaussian read noise plus signal-dependent shot noise), then JPEG compression
  and decoding (chroma subsampling and block artefacts included).

The motion is a real simulated game, ScriptedPolicy against TrackingBlocker on
foosball_sim.game.Game, as `foosball bench tracker` plays it; only the pictures are new.

Timing: frame k (k = 1, 2, ...) is exposed during [t_k - exposure, t_k], t_k = k / rate the
game time after the k-th physics step. The ball is drawn at sub-frame samples on the straight
line between its positions after steps k-1 and k; the players at their joint positions
interpolated to the exposure middle. The ground truth of a frame (FootageTruth) refers to the
EXPOSURE MIDDLE, t_k - exposure / 2: the ball position interpolated there, and the velocity of
that line (the step's displacement over dt); after a kickoff (goal, stall reset) the ball is
drawn still at its new place with the physics' velocity.

Same table, config, seconds and seed: the same frames, bit for bit. docs/vision.md
("Independent footage") describes the picture and the config.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, fields
from itertools import pairwise
from statistics import NormalDist

import cv2
import numpy as np

from foosball_core.calibration import Calibration, LensDistortion, field_corners
from foosball_core.table import ROD_COUNT, Table, Team, forward_sign_x, slide_sign_y
from foosball_core.types import Phase
from foosball_sim.game import Game
from foosball_sim.policies import ScriptedPolicy, TrackingBlocker

__all__ = [
    'BALL_BGR',
    'FELT_BGR',
    'SIZES',
    'Footage',
    'FootageCamera',
    'FootageConfig',
    'FootageTruth',
    'GameMotion',
    'render_footage',
    'simulate_game',
]

# --- palette (BGR albedos, before light) ----------------------------------------------------
BALL_BGR = {'white': (228, 232, 235), 'orange': (28, 108, 242)}
FELT_BGR = (50, 122, 44)
_LINE_BGR = (212, 218, 220)
_WOOD_FACE_BGR = (40, 66, 104)
_WOOD_TOP_BGR = (66, 108, 158)
_GOAL_BGR = (13, 13, 15)
_OUTSIDE_BGR = (34, 34, 38)
_STEEL_BGR = (168, 168, 172)
_PLAYER_BGR = ((46, 50, 176), (172, 98, 36))  # indexed by Team: home red-ish, away blue-ish
_TINT_BGR = (0.93, 1.0, 1.05)  # a warm lamp and an imperfect white balance

SIZES = ((640, 360), (1280, 720))  # the benchmark's image sizes

# --- fixed choices of the renderer (not table numbers: those come from the Table) -----------
_STRIPES = 12  # mowing stripes across the field's length
_STRIPE_CONTRAST = 0.03
_TEXTURE_OCTAVES = ((0.0015, 0.06), (0.005, 0.045), (0.02, 0.03), (0.09, 0.05))  # cell m, amp
_CIRCLE_RADIUS = 0.15  # centre circle, as a fraction of the field width
_GOAL_BOX = (0.05, 0.75)  # depth (fraction of the field length), half width (of goal widths)
_PENALTY_BOX = (0.13, 1.25)
_ROD_OVERHANG = 0.3  # m of rod visible outside the walls (handles, bumpers)
_MOUTH_HEIGHT = 0.8  # goal mouth height as a fraction of the wall height
_BALL_SHININESS = 35.0
_ROD_SHININESS = 40.0
_AO_STRENGTH = 0.45  # contact shadow under the ball (share of the ambient light it takes)
_SUBSAMPLE_SPACING_PX = 0.5  # ball samples along a streak at most this far apart
_LAMP_SAMPLES = 5  # points of the lamp for the players' shadows on the ball
_SHIFT = 4  # fractional bits of the polygon coordinates given to OpenCV
_CHUNK_ROWS = 48  # rows of pixels ray-cast at a time for the static scene
_UNDISTORT_ITERATIONS = 12

# Player figure: boxes hanging from the rod axis, in units of the table's player sizes.
# (along the spin's forward direction u, along the rod v, down from the axis s), each a range;
# u and v in player thicknesses / widths, s in reaches. The foot is the table's footprint.
_PARTS = (
    ('foot', (-0.5, 0.5), (-0.5, 0.5), (0.35, 1.0), 0.72),
    ('torso', (-0.65, 0.65), (-0.7, 0.7), (-0.2, 0.35), 1.0),
    ('head', (-0.45, 0.45), (-0.4, 0.4), (-0.5, -0.2), 1.25),
)


# --- configuration --------------------------------------------------------------------------


@dataclass(frozen=True)
class FootageConfig:
    """How the independent camera films (lengths in metres, angles in radians).

    The defaults make a hard but plausible picture: 640 x 360, an orange ball, 3 ms exposure,
    JPEG quality 70. The frame rate is the physics rate (table.physics.rate).
    """

    width: int = 640
    height: int = 360
    ball_colour: str = 'orange'  # 'orange' or 'white' (BALL_BGR)
    exposure: float = 0.003  # s the shutter is open (<= one frame)
    jpeg_quality: int | None = 70  # None: no compression (the render before it)
    noise_stddev: float = 2.0  # gaussian read noise, intensity units (0-255)
    shot_noise: float = 0.04  # shot noise: variance per intensity unit (sigma^2 += this * I)
    camera_height: float = 1.0  # lens above the felt, on the optical axis through the centre
    tilt: float = 0.075  # optical axis from the vertical (4.3 degrees)
    tilt_direction: float = 2.2  # table-frame azimuth the axis leans towards
    yaw: float = 0.03  # image turned about the optical axis against table x
    k1: float = -0.06  # radial distortion (OpenCV's model; negative: barrel)
    k2: float = 0.012
    margin: float = 0.02  # share of the image left around the walls' inner top edges
    lamp_offset: tuple[float, float] = (-0.22, 0.09)  # lamp from the field centre, x and y
    lamp_height: float = 0.9  # above the felt
    lamp_radius: float = 0.08  # size of the lamp: the softness of every shadow
    ambient: float = 0.4  # light that no shadow takes (room, reflections)
    direct: float = 0.45  # the lamp's light on the felt away from the hot spot
    hotspot: float = 0.5  # extra lamp light at the hot spot's centre, relative to direct
    hotspot_sigma: float = 0.35  # m: spread of the hot spot on the table
    vignette: float = 0.3  # light lost in the image corners
    glare: float = 1.3  # strength of the ball's specular highlight
    wall_height: float = 0.09  # walls above the felt (their inner faces are in view)
    wall_thickness: float = 0.035
    rod_diameter: float = 0.016
    line_width: float = 0.005  # the field's white lines
    max_blur_samples: int = 24  # sub-frame samples of a fast ball at most
    draw_ball: bool = True  # False: the same footage without the ball (an empty table)

    def __post_init__(self) -> None:
        for name in ('width', 'height', 'max_blur_samples'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f'footage {name} must be a positive integer, got {value!r}')
        if self.width < 160 or self.height < 90:
            raise ValueError(f'footage image too small: {self.width} x {self.height}')
        if self.ball_colour not in BALL_BGR:
            raise ValueError(f'footage ball_colour must be one of {sorted(BALL_BGR)}, '
                             f'got {self.ball_colour!r}')
        quality = self.jpeg_quality
        if quality is not None and (not isinstance(quality, int) or isinstance(quality, bool)
                                    or not 1 <= quality <= 100):
            raise ValueError(f'footage jpeg_quality must be 1-100 or None, got {quality!r}')
        if not isinstance(self.draw_ball, bool):
            raise ValueError(f'footage draw_ball must be true or false, got {self.draw_ball!r}')
        lamp = tuple(self.lamp_offset)
        if len(lamp) != 2:
            raise ValueError(f'footage lamp_offset must be (x, y), got {self.lamp_offset!r}')
        object.__setattr__(self, 'lamp_offset', tuple(_number(v, 'lamp_offset') for v in lamp))
        positive = ('camera_height', 'lamp_height', 'lamp_radius', 'hotspot_sigma',
                    'wall_height', 'wall_thickness', 'rod_diameter', 'line_width')
        non_negative = ('exposure', 'noise_stddev', 'shot_noise', 'tilt', 'margin', 'ambient',
                        'direct', 'hotspot', 'vignette', 'glare')
        for name in positive + non_negative + ('tilt_direction', 'yaw', 'k1', 'k2'):
            value = _number(getattr(self, name), name)
            if name in positive and value <= 0:
                raise ValueError(f'footage {name} must be > 0, got {value!r}')
            if name in non_negative and value < 0:
                raise ValueError(f'footage {name} must be >= 0, got {value!r}')
            object.__setattr__(self, name, value)
        if self.tilt >= 0.5:
            raise ValueError(f'footage tilt must be below 0.5 rad, got {self.tilt}')
        if self.margin >= 0.3:
            raise ValueError(f'footage margin must be below 0.3, got {self.margin}')
        if self.vignette >= 1:
            raise ValueError(f'footage vignette must be below 1, got {self.vignette}')
        if self.ambient + self.direct <= 0:
            raise ValueError('footage ambient + direct light must be > 0')

    @property
    def ball_bgr(self) -> tuple[int, int, int]:
        return BALL_BGR[self.ball_colour]


def _number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f'footage {name} must be a finite number, got {value!r}')
    return float(value)


# --- ground truth ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class FootageTruth:
    """What a frame shows, at the EXPOSURE MIDDLE (`time`). Table frame, SI units."""

    index: int  # frame number from 0
    time: float  # s, game time of the exposure middle
    x: float  # m, ball centre
    y: float
    vx: float  # m/s
    vy: float
    u: float  # px, the ball centre (at ball-centre height) in the image, lens included
    v: float
    visible_fraction: float  # share of the ball's disc not covered by rods, players, boards
    visible: bool  # visible_fraction >= 0.5 and the centre on the field
    on_field: bool  # 0 <= x <= field length (not in a goal)
    rod_distance: float  # m along x from the ball centre to the nearest rod


# --- the game -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GameMotion:
    """A simulated game, step by step: index 0 is the state before the first step.

    ball: (n + 1, 4) x, y, vx, vy; joints: (n + 1, 2, 8) per team slide (4) and spin (4);
    kickoff: (n + 1,) the ball was put back at the centre in that step (a goal, a stall reset).
    """

    ball: np.ndarray
    joints: np.ndarray
    kickoff: np.ndarray
    dt: float

    @property
    def steps(self) -> int:
        return len(self.ball) - 1


def simulate_game(table: Table, seconds: float, seed: int) -> GameMotion:
    """ScriptedPolicy (home) against TrackingBlocker (away) for `seconds`, as `foosball bench
    tracker` plays it (no goal limit)."""
    if not (isinstance(seconds, int | float) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f'seconds must be a positive number, got {seconds!r}')
    game = Game.with_limits(table, seed, time_limit=seconds, goal_limit=10**6)
    policies = (ScriptedPolicy(table), TrackingBlocker(table))
    centre = table.field.centre
    ball = [game.physics.ball_state()]
    joints = [game.physics.joint_position.copy()]
    kickoff = [False]
    while not game.finished:
        for team in Team:
            game.set_targets(team, policies[team].act(game.observe(team)))
        result = game.step()
        state = game.physics.ball_state()
        ball.append(state)
        joints.append(game.physics.joint_position.copy())
        kickoff.append(result.scorer is not None or result.phase == Phase.STALL_RESET
                       or (state[0], state[1]) == centre)
    return GameMotion(np.array(ball), np.array(joints), np.array(kickoff), table.physics.dt)


# --- the camera -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FootageCamera:
    """The pinhole camera of a clip: OpenCV's model, world = table frame (z up, metres).

    camera_matrix K, distortion (k1, k2, p1, p2, k3) = (k1, k2, 0, 0, 0), and the pose as
    rotation (world to camera) and centre, or rvec / tvec for cv2.projectPoints.
    """

    camera_matrix: np.ndarray
    distortion: np.ndarray
    rotation: np.ndarray
    centre: np.ndarray
    width: int
    height: int

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(self.rotation)[0].ravel()

    @property
    def tvec(self) -> np.ndarray:
        return -self.rotation @ self.centre

    @property
    def focal(self) -> float:
        return float(self.camera_matrix[0, 0])

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of (N, 3) table-frame points (cv2.projectPoints, lens included)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros((0, 2))
        pixels, _ = cv2.projectPoints(points, self.rvec, self.tvec, self.camera_matrix,
                                      self.distortion)
        return pixels.reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 3) unit table-frame directions of the rays through (N, 2) pixels: the inverse
        of project (radial model inverted by Newton's method)."""
        pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
        k = self.camera_matrix
        xd = (pixels[:, 0] - k[0, 2]) / k[0, 0]
        yd = (pixels[:, 1] - k[1, 2]) / k[1, 1]
        rd = np.hypot(xd, yd)
        k1, k2 = self.distortion[:2]
        ru = rd.copy()
        for _ in range(_UNDISTORT_ITERATIONS):
            r2 = ru * ru
            step = (ru * (1 + k1 * r2 + k2 * r2 * r2) - rd) / (1 + 3 * k1 * r2 + 5 * k2 * r2 * r2)
            ru -= step
            if np.abs(step).max() < 1e-13:
                break
        scale = np.divide(ru, rd, out=np.ones_like(rd), where=rd > 0)
        camera = np.stack((xd * scale, yd * scale, np.ones_like(rd)), axis=1)
        world = camera @ self.rotation
        return world / np.linalg.norm(world, axis=1, keepdims=True)


def _make_camera(table: Table, cfg: FootageConfig) -> FootageCamera:
    """The camera over the field centre, tilted and turned as configured, its focal length
    chosen so that the walls' inner top edges fill the image less the margin."""
    length, width = table.field.length, table.field.width
    target = np.array([length / 2, width / 2, 0.0])
    axis = np.array([math.sin(cfg.tilt) * math.cos(cfg.tilt_direction),
                     math.sin(cfg.tilt) * math.sin(cfg.tilt_direction), -math.cos(cfg.tilt)])
    centre = target - cfg.camera_height / math.cos(cfg.tilt) * axis
    if not (0 < centre[0] < length and 0 < centre[1] < width):
        raise ValueError('footage camera must be above the field: lower tilt or camera_height')
    if cfg.camera_height <= cfg.wall_height + table.player.axis_height:
        raise ValueError('footage camera_height must be well above the rods and walls')
    reference = np.array([math.cos(cfg.yaw), math.sin(cfg.yaw), 0.0])
    x_axis = reference - (reference @ axis) * axis
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(axis, x_axis)  # image v down: table y runs up the image
    rotation = np.stack((x_axis, y_axis, axis))
    outline = _rectangle_outline(length, width, cfg.wall_height, 64)
    local = (outline - centre) @ rotation.T
    xn, yn = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
    r2 = xn * xn + yn * yn
    radial = 1 + cfg.k1 * r2 + cfg.k2 * r2 * r2
    cx, cy = (cfg.width - 1) / 2, (cfg.height - 1) / 2
    focal = min((cx - cfg.margin * cfg.width) / np.abs(xn * radial).max(),
                (cy - cfg.margin * cfg.height) / np.abs(yn * radial).max())
    # The lens model must be invertible over the whole picture (and a bit beyond).
    corner = math.hypot(cx + 1, cy + 1) / focal
    radii = np.linspace(0.0, 1.5 * corner, 400)
    slope = 1 + 3 * cfg.k1 * radii**2 + 5 * cfg.k2 * radii**4
    if slope.min() <= 0.2:
        raise ValueError(f'footage lens k1={cfg.k1}, k2={cfg.k2} folds the picture over')
    matrix = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
    distortion = np.array([cfg.k1, cfg.k2, 0.0, 0.0, 0.0])
    return FootageCamera(matrix, distortion, rotation, centre, cfg.width, cfg.height)


def _rectangle_outline(length: float, width: float, z: float, per_edge: int) -> np.ndarray:
    corners = np.array([(0.0, 0.0), (length, 0.0), (length, width), (0.0, width), (0.0, 0.0)])
    steps = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
    points = np.concatenate([a + steps * (b - a) for a, b in pairwise(corners)])
    return np.column_stack((points, np.full(len(points), z)))


# --- the scene ------------------------------------------------------------------------------


class _Scene:
    """What stays the same for a whole clip: camera, light and the ray-cast static layers."""

    def __init__(self, table: Table, cfg: FootageConfig, seed: int) -> None:
        self.table, self.cfg = table, cfg
        self.camera = _make_camera(table, cfg)
        field = table.field
        self.length, self.width = field.length, field.width
        self.radius = table.ball.radius
        self.axis_height = table.player.axis_height
        self.rod_radius = cfg.rod_diameter / 2
        self.rod_xs = np.unique(table.rod_x_table)
        if self.axis_height - self.rod_radius <= 2 * self.radius:
            raise ValueError('footage rods must pass above the ball')
        cx, cy = field.centre
        self.lamp = np.array([cx + cfg.lamp_offset[0], cy + cfg.lamp_offset[1], cfg.lamp_height])
        if cfg.lamp_height <= self.axis_height + 2 * self.rod_radius + cfg.wall_height:
            raise ValueError('footage lamp_height must be above the rods and walls')
        self.tint = np.array(_TINT_BGR, np.float32)
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xF00]))
        self._texture = [(cell, amplitude, rng.standard_normal(
            (int(self.width / cell) + 8, int(self.length / cell) + 8)).astype(np.float32))
            for cell, amplitude in _TEXTURE_OCTAVES]
        self._grain = rng.standard_normal((256, 64)).astype(np.float32)
        self.supersample = 3 if cfg.width * cfg.height <= 640 * 360 else 2
        self.vignette = self._vignette_map()
        self._build_static()

    # --- light --------------------------------------------------------------------------

    def lamp_light(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The lamp's light on the table at (x, y) (before shadows): direct + hot spot."""
        cfg = self.cfg
        d2 = (x - self.lamp[0]) ** 2 + (y - self.lamp[1]) ** 2
        return cfg.direct * (1 + cfg.hotspot * np.exp(-d2 / (2 * cfg.hotspot_sigma**2)))

    def _vignette_map(self) -> np.ndarray:
        cfg = self.cfg
        k = self.camera.camera_matrix
        v, u = np.mgrid[0:cfg.height, 0:cfg.width].astype(np.float32)
        r2 = ((u - k[0, 2]) ** 2 + (v - k[1, 2]) ** 2) / (k[0, 2] ** 2 + k[1, 2] ** 2)
        return (1 - cfg.vignette * r2).astype(np.float32)

    def rod_blocked(self, points: np.ndarray) -> np.ndarray:
        """(N,) share of the lamp hidden from (N, 3) points by the rods (soft, exact for a
        lamp that is a segment along x: the rods run along y)."""
        z = points[:, 2]
        lift = (self.axis_height - z) / (self.lamp[2] - z)
        reach = points[:, 0] + (self.lamp[0] - points[:, 0]) * lift  # x where the ray passes
        half = self.cfg.lamp_radius * lift  # half the lamp's extent there
        lit = np.ones(len(points))
        for rod_x in self.rod_xs:
            overlap = (np.minimum(rod_x + self.rod_radius, reach + half)
                       - np.maximum(rod_x - self.rod_radius, reach - half))
            lit *= 1 - np.clip(overlap / (2 * half), 0.0, 1.0)
        return np.where(z < self.axis_height, 1 - lit, 0.0)

    # --- static layers --------------------------------------------------------------------

    def _build_static(self) -> None:
        """Ray-cast the static scene: the surfaces (felt, lines, walls, goal mouths) lit and
        shadowed by the rods, the rod layer over them, and what the players' shadows take."""
        cfg = self.cfg
        h, w, ss = cfg.height, cfg.width, self.supersample
        surface = np.empty((h, w, 3), np.float32)
        rod_alpha = np.empty((h, w), np.float32)
        rod_colour = np.empty((h, w, 3), np.float32)
        share = np.empty((h, w), np.float32)
        felt = np.empty((h, w), np.float32)
        offsets = (np.arange(ss) + 0.5) / ss - 0.5
        us = (np.arange(w)[:, None] + offsets).ravel()
        for row in range(0, h, _CHUNK_ROWS):
            end = min(h, row + _CHUNK_ROWS)
            vs = (np.arange(row, end)[:, None] + offsets).ravel()
            grid_u, grid_v = np.meshgrid(us, vs)
            rays = self.camera.rays(np.column_stack((grid_u.ravel(), grid_v.ravel())))
            layers = self._cast(rays)

            def block(values: np.ndarray, rows: int = end - row) -> np.ndarray:
                return values.reshape(rows, ss, w, ss, -1).mean(axis=(1, 3))

            surface[row:end] = block(layers[0])
            rod_alpha[row:end] = block(layers[1])[..., 0]
            rod_colour[row:end] = block(layers[2])
            share[row:end] = block(layers[3])[..., 0]
            felt[row:end] = block(layers[4])[..., 0]
        light = (self.vignette[..., None] * self.tint).astype(np.float32)
        self.surface = surface * light  # what lies under rods and ball, lit
        self.rod_alpha = rod_alpha
        self.rod_layer = rod_colour * light  # premultiplied by rod_alpha
        self.share = share  # share of a felt pixel's light that the lamp gives
        self.felt = felt  # coverage of the pixel by felt
        self.background = self.surface * (1 - rod_alpha[..., None]) + self.rod_layer
        # A player's shadow of density m takes m * shadow_depth from the background.
        self.shadow_depth = self.surface * (share * (1 - rod_alpha))[..., None]
        self.background_u8 = _to_uint8(self.background)
        self.shadow_depth_u8 = _to_uint8(self.shadow_depth)

    def _cast(self, rays: np.ndarray) -> tuple[np.ndarray, ...]:
        """Colours of a grid of rays: surface (N, 3), rod hit (N, 1), rod colour (N, 3), lamp
        share (N, 1) and felt (N, 1), before vignette and tint."""
        cfg = self.cfg
        length, width = self.length, self.width
        origin = self.camera.centre
        dx, dy, dz = rays.T
        count = len(rays)
        with np.errstate(divide='ignore', invalid='ignore'):
            tx = np.where(dx > 0, (length - origin[0]) / dx,
                          np.where(dx < 0, -origin[0] / dx, np.inf))
            ty = np.where(dy > 0, (width - origin[1]) / dy,
                          np.where(dy < 0, -origin[1] / dy, np.inf))
        t_exit = np.minimum(tx, ty)
        through_end = tx <= ty
        z_exit = origin[2] + t_exit * dz
        t_felt = -origin[2] / dz
        t_top = (cfg.wall_height - origin[2]) / dz
        is_felt = z_exit <= 0
        is_face = ~is_felt & (z_exit <= cfg.wall_height)
        top = origin + t_top[:, None] * rays
        band = cfg.wall_thickness
        is_top = (~is_felt & ~is_face & (top[:, 0] >= -band) & (top[:, 0] <= length + band)
                  & (top[:, 1] >= -band) & (top[:, 1] <= width + band))
        t_surface = np.select([is_felt, is_face, is_top], [t_felt, t_exit, t_top], np.inf)
        colour = np.empty((count, 3))
        colour[:] = _OUTSIDE_BGR
        colour *= (cfg.ambient + cfg.direct * 0.3)
        share = np.zeros(count)

        # felt and lines
        felt_points = origin + t_felt[is_felt, None] * rays[is_felt]
        fx, fy = felt_points[:, 0], felt_points[:, 1]
        albedo = self._felt_albedo(fx, fy)
        lamp = self.lamp_light(fx, fy) * (1 - self.rod_blocked(felt_points))
        light = cfg.ambient + lamp
        colour[is_felt] = albedo * light[:, None]
        share[is_felt] = lamp / light

        # the walls' inner faces, with the goal mouths in the end walls
        face = origin + t_exit[is_face, None] * rays[is_face]
        end = through_end[is_face]
        goal_low, goal_high = self.table.field.goal_y_range
        mouth = (end & (face[:, 1] >= goal_low) & (face[:, 1] <= goal_high)
                 & (face[:, 2] <= _MOUTH_HEIGHT * cfg.wall_height))
        along = np.where(end, face[:, 1], face[:, 0])
        grain = self._wood_grain(along, face[:, 2])
        face_colour = np.asarray(_WOOD_FACE_BGR) * grain[:, None]
        depth = 0.6 + 0.4 * face[:, 2] / cfg.wall_height  # darker towards the felt
        face_colour[mouth] = np.asarray(_GOAL_BGR) * depth[mouth, None]
        face_light = cfg.ambient * 0.8 + 0.35 * self.lamp_light(face[:, 0], face[:, 1])
        colour[is_face] = face_colour * (face_light * depth)[:, None]

        # the walls' tops
        top_points = top[is_top]
        inside_x = (top_points[:, 1] >= 0) & (top_points[:, 1] <= width)
        along = np.where(inside_x, top_points[:, 1], top_points[:, 0])
        across = np.where(inside_x, top_points[:, 0], top_points[:, 1])
        grain = self._wood_grain(along, across)
        top_light = cfg.ambient + self.lamp_light(top_points[:, 0], top_points[:, 1])
        colour[is_top] = np.asarray(_WOOD_TOP_BGR) * (grain * top_light)[:, None]

        # the rods, over everything they are in front of
        rod_hit, rod_colour = self._cast_rods(rays, t_surface)
        felt = is_felt.astype(np.float64)
        return colour, rod_hit[:, None], rod_colour, share[:, None], felt[:, None]

    def _cast_rods(self, rays: np.ndarray, t_surface: np.ndarray):
        origin = self.camera.centre
        dx, dy, dz = rays.T
        a = dx * dx + dz * dz
        best = np.full(len(rays), np.inf)
        which = np.full(len(rays), -1)
        for index, rod_x in enumerate(self.rod_xs):
            ox, oz = origin[0] - rod_x, origin[2] - self.axis_height
            b = 2 * (dx * ox + dz * oz)
            c = ox * ox + oz * oz - self.rod_radius**2
            disc = b * b - 4 * a * c
            t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
            y = origin[1] + t * dy
            hit = ((disc >= 0) & (t > 0) & (t < t_surface) & (t < best)
                   & (np.abs(y - self.width / 2) <= self.width / 2 + self.cfg.wall_thickness
                      + _ROD_OVERHANG))
            best = np.where(hit, t, best)
            which = np.where(hit, index, which)
        hit = which >= 0
        colour = np.zeros((len(rays), 3))
        if hit.any():
            points = origin + best[hit, None] * rays[hit]
            normal = points.copy()
            normal[:, 0] -= self.rod_xs[which[hit]]
            normal[:, 1] = 0.0
            normal[:, 2] -= self.axis_height
            normal /= self.rod_radius
            to_lamp = _unit(self.lamp - points)
            half = _unit(to_lamp - rays[hit])
            diffuse = np.clip((normal * to_lamp).sum(axis=1), 0.0, None)
            specular = np.clip((normal * half).sum(axis=1), 0.0, None) ** _ROD_SHININESS
            lamp = self.lamp_light(points[:, 0], points[:, 1])
            colour[hit] = (np.asarray(_STEEL_BGR) * (0.7 * self.cfg.ambient
                                                      + lamp * diffuse)[:, None]
                           + (200.0 * lamp * specular)[:, None])
        return hit.astype(np.float64), colour

    def _felt_albedo(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        texture = np.zeros(len(x), np.float32)
        for cell, amplitude, grid in self._texture:
            texture += amplitude * _sample(grid, x / cell + 4, y / cell + 4)
        stripe = np.where(np.floor(x / (self.length / _STRIPES)) % 2 == 0, 1.0, -1.0)
        brightness = 1 + texture + _STRIPE_CONTRAST * stripe
        albedo = np.asarray(FELT_BGR, np.float64) * brightness[:, None]
        albedo[:, 0] *= 1 + 0.5 * texture  # a little hue variation: the blue moves more
        lines = self._line_mask(x, y)
        worn = 1 + 0.5 * texture[lines]
        albedo[lines] = np.asarray(_LINE_BGR, np.float64) * worn[:, None]
        return albedo

    def _line_mask(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The white lines: centre line, centre circle and spot, goal and penalty boxes."""
        half = self.cfg.line_width / 2
        length, width = self.length, self.width
        centre_x, centre_y = length / 2, width / 2
        distance = np.hypot(x - centre_x, y - centre_y)
        circle = _CIRCLE_RADIUS * width
        lines = (np.abs(x - centre_x) <= half) | (np.abs(distance - circle) <= half)
        lines |= distance <= 2.5 * half
        goal_width = self.table.field.goal_width
        for depth_share, half_share in (_GOAL_BOX, _PENALTY_BOX):
            depth, half_width = depth_share * length, half_share * goal_width
            for end_x in (x, length - x):  # distance from each goal line
                inside_y = np.abs(y - centre_y) <= half_width + half
                lines |= inside_y & (np.abs(end_x - depth) <= half)
                lines |= ((end_x <= depth + half)
                          & (np.abs(np.abs(y - centre_y) - half_width) <= half))
        return lines

    def _wood_grain(self, along: np.ndarray, across: np.ndarray) -> np.ndarray:
        return 1 + 0.08 * _sample(self._grain, across / 0.004 % 60 + 2, along / 0.15 % 250 + 2)


def _sample(grid: np.ndarray, col: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Bilinear samples of a 2-D grid at fractional (col, row) positions."""
    rows, cols = grid.shape
    col = np.clip(col, 0, cols - 1.001)
    row = np.clip(row, 0, rows - 1.001)
    c0, r0 = col.astype(np.int64), row.astype(np.int64)
    fc, fr = (col - c0).astype(np.float32), (row - r0).astype(np.float32)
    top = grid[r0, c0] * (1 - fc) + grid[r0, c0 + 1] * fc
    bottom = grid[r0 + 1, c0] * (1 - fc) + grid[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def _gauss_lut() -> np.ndarray:
    """(1, 256) quantiles of the standard normal distribution, scaled to unit variance."""
    quantiles = np.array([NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)])
    return (quantiles / quantiles.std()).astype(np.float32).reshape(1, 256)


_GAUSS_LUT = _gauss_lut()
_SCENES: dict[tuple, _Scene] = {}  # the last few static scenes (white and orange share one)


def _scene(table: Table, cfg: FootageConfig, seed: int) -> _Scene:
    static = tuple((f.name, getattr(cfg, f.name)) for f in fields(cfg)
                   if f.name not in _DYNAMIC_FIELDS)
    key = (table, static, seed)
    scene = _SCENES.get(key)
    if scene is None:
        scene = _Scene(table, cfg, seed)
        while len(_SCENES) >= 2:
            _SCENES.pop(next(iter(_SCENES)))
        _SCENES[key] = scene
    return scene


_DYNAMIC_FIELDS = {'ball_colour', 'exposure', 'jpeg_quality', 'noise_stddev', 'shot_noise',
                   'glare', 'max_blur_samples', 'draw_ball'}


# --- the players ----------------------------------------------------------------------------

# Vertex v of a box has corner signs ((v >> 2) & 1, (v >> 1) & 1, v & 1) along its 3 axes.
_SIGNS = np.array([[(v >> 2) & 1, (v >> 1) & 1, v & 1] for v in range(8)], float) * 2 - 1
_CYCLE = ((0, 0), (0, 1), (1, 1), (1, 0))


def _face_vertices() -> np.ndarray:
    """(6, 4) vertex indices of a box's faces, in order: -axis0, +axis0, -axis1, ..."""
    faces = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for side in (0, 1):
            ring = []
            for first, second in _CYCLE:
                bits = [0, 0, 0]
                bits[axis], bits[others[0]], bits[others[1]] = side, first, second
                ring.append(bits[0] * 4 + bits[1] * 2 + bits[2])
            faces.append(ring)
    return np.array(faces)


_FACES = _face_vertices()


class _Players:
    """The 22 figures as boxes (three per player), placed from the joints."""

    def __init__(self, table: Table) -> None:
        player = table.player
        team_ids, rods, offsets, ranges, colours = [], [], [], [], []
        for team in Team:
            for rod, spec in enumerate(table.rods):
                for offset in spec.player_offsets:
                    for _, along, across, down, tone in _PARTS:
                        team_ids.append(team)
                        rods.append(rod)
                        offsets.append(offset)
                        ranges.append((np.array(along) * player.thickness,
                                       np.array(across) * player.width,
                                       np.array(down) * player.reach))
                        base = np.asarray(_PLAYER_BGR[team], float)
                        colours.append(np.clip(base * tone + (tone - 1) * 60, 0, 255))
        self.team = np.array(team_ids)
        self.rod = np.array(rods)
        self.offset = np.array(offsets)
        ranges = np.array(ranges)  # (P, 3 axes, 2)
        self.middle = ranges.mean(axis=2)
        self.half = (ranges[:, :, 1] - ranges[:, :, 0]) / 2
        self.colour = np.array(colours)
        self.rod_x = table.rod_x_table[self.team, self.rod]
        self.forward = np.array([forward_sign_x(Team(t)) for t in self.team])
        self.side = np.array([slide_sign_y(Team(t)) for t in self.team])
        self.axis_height = player.axis_height
        self.field_middle = table.field.width / 2

    def boxes(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (P, 3), axes (P, 3, 3: rows forward, along the rod, down) and vertices
        (P, 8, 3) of every box for the joints (2, 8)."""
        slide = joints[self.team, self.rod]
        spin = joints[self.team, ROD_COUNT + self.rod]
        sin, cos = np.sin(spin), np.cos(spin)
        count = len(self.team)
        axes = np.zeros((count, 3, 3))
        axes[:, 0, 0], axes[:, 0, 2] = self.forward * cos, sin
        axes[:, 1, 1] = 1.0
        axes[:, 2, 0], axes[:, 2, 2] = self.forward * sin, -cos
        pivot = np.column_stack((self.rod_x, self.field_middle + self.side * (slide + self.offset),
                                 np.full(count, self.axis_height)))
        centres = pivot + np.einsum('pa,pax->px', self.middle, axes)
        vertices = centres[:, None, :] + np.einsum('va,pa,pax->pvx', _SIGNS, self.half, axes)
        return centres, axes, vertices


# --- the footage ----------------------------------------------------------------------------


class Footage:
    """A clip of independent footage: iterate for (frame, truth) pairs, one per physics step.

    frame: HxWx3 uint8 BGR; truth: FootageTruth at the exposure middle. Iterating again gives
    the same frames. corners_px are the four field corners (table (0, 0), (L, 0), (L, W),
    (0, W), on the felt) in the image, lens distortion included: what a person would click for
    `foosball calibrate --corners`; ball_plane_corners_px the same corners at ball-centre
    height (balls placed in the corners: the calibration docs/vision.md recommends).
    """

    def __init__(self, table: Table, config: FootageConfig, seconds: float, seed: int,
                 motion: GameMotion | None = None) -> None:
        if not (isinstance(seconds, int | float) and math.isfinite(seconds) and seconds > 0):
            raise ValueError(f'seconds must be a positive number, got {seconds!r}')
        if config.exposure > table.physics.dt:
            raise ValueError(f'footage exposure {config.exposure:g} s is longer than a frame '
                             f'({table.physics.dt:g} s)')
        self.table, self.config, self.seconds, self.seed = table, config, float(seconds), seed
        # As many frames as the game has steps: it ends at the first step at or past `seconds`.
        self.frame_count = max(1, math.ceil(seconds * table.physics.rate - 1e-6))
        if motion is not None and motion.steps < self.frame_count:
            raise ValueError(f'motion has {motion.steps} steps, {self.frame_count} needed')
        self._motion = motion
        self._scene = _scene(table, config, seed)
        self.camera = self._scene.camera
        corners = field_corners(table)
        self.corners_px = self.project(np.column_stack((corners, np.zeros(4))))
        self.ball_plane_corners_px = self.project(
            np.column_stack((corners, np.full(4, table.ball.radius))))

    @property
    def motion(self) -> GameMotion:
        """The simulated game (played on first use)."""
        if self._motion is None:
            self._motion = simulate_game(self.table, self.seconds, self.seed)
        return self._motion

    def __len__(self) -> int:
        return self.frame_count

    @property
    def frame_rate(self) -> float:
        return float(self.table.physics.rate)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of (N, 3) table-frame points (x, y, z up), lens included."""
        return self.camera.project(points)

    def ball_pixel(self, x: float, y: float) -> np.ndarray:
        """(2,) pixel of a ball centred at (x, y) (at ball-centre height)."""
        return self.project(np.array([[x, y, self.table.ball.radius]]))[0]

    def calibration(self, plane: str = 'field', lens: bool = False) -> Calibration:
        """The homography through the four corners, as `foosball calibrate --corners` fits
        it: plane 'field' (the felt's corners) or 'ball' (at ball-centre height); with `lens`,
        through the camera's lens as well (what `--camera-info` from a checkerboard
        calibration, `foosball calibrate --intrinsics`, gives)."""
        if plane not in ('field', 'ball'):
            raise ValueError(f"plane must be 'field' or 'ball', got {plane!r}")
        pixels = self.corners_px if plane == 'field' else self.ball_plane_corners_px
        field = self.table.field
        distortion = (LensDistortion(self.camera.camera_matrix, self.camera.distortion)
                      if lens else None)
        return Calibration.from_correspondences(field_corners(self.table), pixels,
                                                self.config.width, self.config.height,
                                                (field.length, field.width), distortion)

    def __iter__(self) -> Iterator[tuple[np.ndarray, FootageTruth]]:
        renderer = _Renderer(self._scene, self.config, self.motion, self.seed)
        for step in range(1, self.frame_count + 1):
            yield renderer.frame(step)


def render_footage(table: Table, config: FootageConfig | None = None, seconds: float = 10.0,
                   seed: int = 0, motion: GameMotion | None = None) -> Footage:
    """Independent footage of `seconds` of a simulated game (seeded: the game, the felt's
    texture and the noise); `motion` reuses an already simulated game of that seed and at least
    that length (simulate_game: the same game filmed at another size or with another ball)."""
    return Footage(table, config if config is not None else FootageConfig(), seconds, seed,
                   motion)


class _Renderer:
    """Draws the frames of one pass through a clip (its noise generator starts at the seed)."""

    def __init__(self, scene: _Scene, cfg: FootageConfig, motion: GameMotion, seed: int) -> None:
        self.scene, self.cfg, self.motion = scene, cfg, motion
        self.table = scene.table
        self.camera = scene.camera
        self.players = _Players(self.table)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0xCA3]))
        self.albedo = np.asarray(cfg.ball_bgr, np.float64)
        self.shadow_scale = max(1, round(cfg.width / 320))
        cells = ((cfg.height + self.shadow_scale - 1) // self.shadow_scale,
                 (cfg.width + self.shadow_scale - 1) // self.shadow_scale)
        self.shadow_shape = cells
        focal = self.camera.focal
        # Penumbra of a player's shadow on the felt (from a part half the rod height up), as a
        # blur in low-res px.
        height = self.table.player.axis_height / 2
        lift = height / (scene.lamp[2] - height)
        self.shadow_sigma = max(0.7, 0.5 * scene.cfg.lamp_radius * lift * focal
                                / scene.cfg.camera_height / self.shadow_scale)
        sigma2 = cfg.noise_stddev**2 + cfg.shot_noise * np.arange(256)
        self.noise_lut = np.sqrt(sigma2).astype(np.float32).reshape(1, 256)
        angles = np.linspace(0, 2 * np.pi, _LAMP_SAMPLES - 1, endpoint=False)
        disc = 0.7 * scene.cfg.lamp_radius * np.column_stack((np.cos(angles), np.sin(angles),
                                                              np.zeros_like(angles)))
        self.lamp_points = scene.lamp + np.vstack(([0.0, 0.0, 0.0], disc))
        self.dt = motion.dt

    # --- one frame ------------------------------------------------------------------------

    def frame(self, step: int) -> tuple[np.ndarray, FootageTruth]:
        cfg, scene, motion = self.cfg, self.scene, self.motion
        fraction = cfg.exposure / self.dt  # share of the step the shutter is open
        middle = 1 - fraction / 2
        before, after = motion.ball[step - 1], motion.ball[step]
        joints = motion.joints[step - 1] + middle * (motion.joints[step] - motion.joints[step - 1])
        if motion.kickoff[step]:
            x, y, vx, vy = after
            start = end = after[:2]
        else:
            start = before[:2] + (1 - fraction) * (after[:2] - before[:2])
            end = after[:2]
            x, y = before[:2] + middle * (after[:2] - before[:2])
            vx, vy = (after[:2] - before[:2]) / self.dt
        radius = self.table.ball.radius
        ends = self.camera.project(np.array([[*start, radius], [*end, radius]]))
        streak = float(np.hypot(*(ends[1] - ends[0])))
        count = 1 if cfg.exposure == 0 else min(
            cfg.max_blur_samples, max(1, math.ceil(streak / _SUBSAMPLE_SPACING_PX) + 1))
        steps = (np.arange(count) + 0.5) / count
        samples = np.column_stack((start + steps[:, None] * (end - start),
                                   np.full(count, radius)))
        centres, axes, vertices = self.players.boxes(joints)
        frame = self._shadowed_background(vertices)
        hulls = self._hulls(vertices)
        middle_point = np.array([x, y, radius])
        fraction_seen, pixel = self._ball(frame, samples, middle_point, centres, axes, hulls)
        self._draw_players(frame, centres, axes, vertices, hulls)
        frame = self._sensor(frame)
        length = self.table.field.length
        on_field = bool(0.0 <= x <= length)
        rod_distance = float(np.abs(scene.rod_xs - x).min())
        truth = FootageTruth(
            index=step - 1, time=step * self.dt - cfg.exposure / 2, x=float(x), y=float(y),
            vx=float(vx), vy=float(vy), u=float(pixel[0]), v=float(pixel[1]),
            visible_fraction=fraction_seen, visible=bool(fraction_seen >= 0.5 and on_field),
            on_field=on_field, rod_distance=rod_distance)
        return frame, truth

    def _shadowed_background(self, vertices: np.ndarray) -> np.ndarray:
        """The static background (uint8) darkened by the players' soft shadows on the felt."""
        scene = self.scene
        self.shadow = self._player_shadow(vertices)
        density = cv2.cvtColor(self.shadow, cv2.COLOR_GRAY2BGR)
        return cv2.subtract(scene.background_u8,
                            cv2.multiply(scene.shadow_depth_u8, density, scale=1 / 255))

    def _player_shadow(self, vertices: np.ndarray) -> np.ndarray:
        """(H, W) uint8 density (255: full) of the players' shadows on the felt: each box
        projected from the lamp onto the felt, filled at reduced resolution, blurred (the
        lamp's size)."""
        lamp = self.scene.lamp
        flat = vertices.reshape(-1, 3)
        scale = lamp[2] / (lamp[2] - flat[:, 2])
        on_felt = lamp + (flat - lamp) * scale[:, None]
        on_felt[:, 2] = 0.0
        pixels = self.camera.project(on_felt).reshape(len(vertices), 8, 2)
        mask = np.zeros(self.shadow_shape, np.float32)
        fixed = np.rint((pixels + 0.5) / self.shadow_scale * (1 << _SHIFT)
                        - 0.5 * (1 << _SHIFT)).astype(np.int32)
        for points in fixed:
            cv2.fillConvexPoly(mask, cv2.convexHull(points), 1.0, cv2.LINE_8, _SHIFT)
        mask = cv2.convertScaleAbs(cv2.GaussianBlur(mask, (0, 0), self.shadow_sigma), alpha=255)
        cfg = self.cfg
        return cv2.resize(mask, (cfg.width, cfg.height), interpolation=cv2.INTER_LINEAR)

    def _hulls(self, vertices: np.ndarray) -> list[np.ndarray]:
        """Each box's outline in the image (convex hull of its projected corners, px)."""
        pixels = self.camera.project(vertices.reshape(-1, 3)).reshape(len(vertices), 8, 2)
        return [cv2.convexHull(points.astype(np.float32)).reshape(-1, 2) for points in pixels]

    # --- the ball -------------------------------------------------------------------------

    def _ball(self, image: np.ndarray, samples: np.ndarray, middle: np.ndarray,
              centres: np.ndarray, axes: np.ndarray,
              hulls: list[np.ndarray]) -> tuple[float, np.ndarray]:
        """Composite the ball (unless draw_ball is off) and return the visible share of its
        disc at the exposure middle, from the occluders' own masks, and its pixel."""
        cfg, scene, camera = self.cfg, self.scene, self.camera
        radius = self.table.ball.radius
        lamp = scene.lamp
        drop = lamp[2] / (lamp[2] - radius)
        shadows = lamp + (samples[[0, -1]] - lamp) * drop
        shadows[:, 2] = 0.0
        points = np.vstack((middle, samples, shadows))
        pixels = camera.project(points)
        pixel = pixels[0]
        depth = float(np.linalg.norm(middle - camera.centre))
        reach = 1.7 * radius * camera.focal / depth + 3
        low = np.floor(pixels.min(axis=0) - reach).astype(int)
        high = np.ceil(pixels.max(axis=0) + reach).astype(int) + 1
        u0, v0 = max(0, low[0]), max(0, low[1])
        u1, v1 = min(cfg.width, high[0]), min(cfg.height, high[1])
        inside = 0 <= pixel[0] <= cfg.width - 1 and 0 <= pixel[1] <= cfg.height - 1
        if u0 >= u1 or v0 >= v1 or not inside:
            return 0.0, pixel
        rows, cols = v1 - v0, u1 - u0
        grid_v, grid_u = np.mgrid[v0:v1, u0:u1]
        rays = camera.rays(np.column_stack((grid_u.ravel(), grid_v.ravel())).astype(float))
        origin = camera.centre
        pixel_angle = 1.0 / camera.focal  # ~ radians per pixel (the lens changes it a little)
        rod_alpha = scene.rod_alpha[v0:v1, u0:u1].ravel()
        covered = self._occluders(hulls, u0, v0, rows, cols).ravel()

        # The disc at the exposure middle, for the truth.
        coverage, clip, _, _ = self._sphere(rays, middle[None, :], pixel_angle)
        disc = coverage[:, 0]
        seen = disc * clip[:, 0] * (1 - rod_alpha) * (1 - covered)
        total = float(disc.sum())
        fraction_seen = float(np.clip(seen.sum() / total, 0.0, 1.0)) if total > 0 else 0.0

        coverage, clip, surface, normal = self._sphere(rays, samples, pixel_angle)
        alpha = coverage * clip if cfg.draw_ball else np.zeros_like(coverage)  # (P, N)
        active = np.nonzero(alpha.max(axis=1) > 0)[0]  # pixels the ball touches at all
        ball = np.zeros((len(rays), 3))
        if len(active):
            alpha_a, surface, normal = alpha[active], surface[active], normal[active]
            rays_a = rays[active]
            to_lamp = _unit(lamp - surface)
            half = _unit(to_lamp - rays_a[:, None, :])
            diffuse = np.clip((normal * to_lamp).sum(axis=2), 0.0, None)
            specular = np.clip((normal * half).sum(axis=2), 0.0, None) ** _BALL_SHININESS
            lamp_light = scene.lamp_light(surface[..., 0], surface[..., 1])
            # Lamp light reaching the ball past rods and players (at ball-centre height).
            plane = origin + ((radius - origin[2]) / rays_a[:, 2])[:, None] * rays_a
            lit = (1 - scene.rod_blocked(plane)) \
                * (1 - self._player_blocked(plane, samples, centres, axes))
            direct = lamp_light * lit[:, None]
            colour = (self.albedo * (cfg.ambient + direct * diffuse)[..., None]
                      + (255.0 * cfg.glare * direct * specular)[..., None])
            light = scene.vignette[v0:v1, u0:u1].reshape(-1, 1)[active] * scene.tint
            ball[active] = (alpha_a[..., None] * colour).mean(axis=1) * light
        ball_alpha = alpha.mean(axis=1)[:, None]

        # The felt under it: the ball's own soft shadow and its contact shadow.
        felt_points = origin + (-origin[2] / rays[:, 2])[:, None] * rays
        cast, contact = self._ball_shadow(felt_points, samples)
        if not cfg.draw_ball:
            cast[:], contact[:] = 0.0, 0.0
        share = scene.share[v0:v1, u0:u1].ravel()
        player_shadow = self.shadow[v0:v1, u0:u1].ravel() / np.float32(255)
        felt = scene.felt[v0:v1, u0:u1].ravel()
        keep = (1 - share * (1 - (1 - player_shadow) * (1 - cast))) \
            * (1 - _AO_STRENGTH * contact * felt * (1 - share))
        under = scene.surface[v0:v1, u0:u1].reshape(-1, 3) * keep[:, None]
        composed = under * (1 - ball_alpha) + ball
        rod = scene.rod_layer[v0:v1, u0:u1].reshape(-1, 3)
        composed = composed * (1 - rod_alpha[:, None]) + rod
        image[v0:v1, u0:u1] = np.clip(np.rint(composed), 0, 255).reshape(rows, cols, 3)
        return fraction_seen, pixel

    def _sphere(self, rays: np.ndarray, centres: np.ndarray, pixel_angle: float):
        """For rays (P, 3) and ball centres (N, 3): coverage (P, N) of each pixel by the disc
        (anti-aliased), the share left by the goal-line clip, the surface point (P, N, 3) the
        ray meets (or passes closest to) and the normal there."""
        radius = self.table.ball.radius
        length = self.table.field.length
        offset = self.camera.centre - centres  # (N, 3)
        along = rays @ offset.T  # (P, N): dot(offset, ray)
        distance2 = (offset * offset).sum(axis=1)[None, :]
        perpendicular = np.sqrt(np.maximum(distance2 - along * along, 0.0))
        inside = radius * radius - perpendicular * perpendicular
        t = np.where(inside >= 0, -along - np.sqrt(np.maximum(inside, 0.0)), -along)
        surface = self.camera.centre + t[..., None] * rays[:, None, :]
        normal = _unit(surface - centres[None, :, :])
        footprint = -along * pixel_angle  # m per pixel at the ball
        coverage = np.clip((radius - perpendicular) / footprint + 0.5, 0.0, 1.0)
        x = surface[..., 0]
        clip = (np.clip(x / footprint + 0.5, 0.0, 1.0)
                * np.clip((length - x) / footprint + 0.5, 0.0, 1.0))
        return coverage, clip, surface, normal

    def _ball_shadow(self, felt: np.ndarray, samples: np.ndarray):
        """(P,) density of the ball's soft shadow on felt points (P, 3), averaged over the
        samples, and of its contact shadow."""
        radius = self.table.ball.radius
        lamp = self.scene.lamp
        towards = lamp - felt
        distance = np.linalg.norm(towards, axis=1)
        towards /= distance[:, None]
        offset = samples[None, :, :] - felt[:, None, :]  # (P, N, 3)
        along = (offset * towards[:, None, :]).sum(axis=2)
        miss = np.linalg.norm(offset - along[..., None] * towards[:, None, :], axis=2)
        penumbra = np.maximum(self.cfg.lamp_radius * along / distance[:, None], 1e-4)
        cast = np.clip((radius - miss) / (2 * penumbra) + 0.5, 0.0, 1.0) * (along > 0)
        ground = np.hypot(offset[..., 0], offset[..., 1])
        contact = np.exp(-(ground / (0.8 * radius)) ** 2 / 2)
        return cast.mean(axis=1), contact.mean(axis=1)

    def _player_blocked(self, points: np.ndarray, samples: np.ndarray, centres: np.ndarray,
                        axes: np.ndarray) -> np.ndarray:
        """(P,) share of the lamp (a few points of it) that the players' boxes hide from
        points (P, 3) on the ball: a slab test of each segment point -> lamp against the boxes
        near the lamp's rays from the ball (samples: the ball centres)."""
        lamp = self.scene.lamp
        radius = self.table.ball.radius
        ball = samples.mean(axis=0)
        lift = (centres[:, 2] - radius) / (lamp[2] - radius)
        passing = ball[:2] + (lamp[:2] - ball[:2]) * lift[:, None]  # the ray at each box height
        reach = (np.linalg.norm(self.players.half, axis=1) + 1.5 * radius
                 + self.cfg.lamp_radius * lift + np.linalg.norm(samples[-1, :2] - samples[0, :2]))
        near = np.nonzero((lift > 0) & (np.hypot(*(centres[:, :2] - passing).T) < reach))[0]
        if len(near) == 0:
            return np.zeros(len(points))
        half = self.players.half[near][None]  # (1, B, 3)
        box_axes = axes[near]  # (B, 3, 3)
        start = np.einsum('bax,pbx->pba', box_axes, points[:, None, :] - centres[near][None])
        blocked = np.zeros(len(points))
        with np.errstate(divide='ignore', invalid='ignore'):
            for lamp_point in self.lamp_points:
                direction = np.einsum('bax,px->pba', box_axes, lamp_point - points)
                first = (-half - start) / direction
                second = (half - start) / direction
                enter = np.minimum(first, second).max(axis=2)
                leave = np.maximum(first, second).min(axis=2)
                hit = (leave >= np.maximum(enter, 0.0)) & (enter <= 1.0)
                blocked += hit.any(axis=1)
        return blocked / len(self.lamp_points)

    def _occluders(self, hulls: list[np.ndarray], u0: int, v0: int, rows: int,
                   cols: int) -> np.ndarray:
        """(rows, cols) coverage of a window by the players as drawn (their outlines)."""
        mask = np.zeros((rows, cols), np.uint8)
        for hull in hulls:
            low, high = hull.min(axis=0), hull.max(axis=0)
            if high[0] < u0 - 1 or high[1] < v0 - 1 or low[0] > u0 + cols or low[1] > v0 + rows:
                continue
            points = np.rint((hull - (u0, v0)) * (1 << _SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(mask, points, 255, cv2.LINE_AA, _SHIFT)
        return mask.astype(np.float32) / 255.0

    # --- players and sensor ---------------------------------------------------------------

    def _draw_players(self, frame: np.ndarray, centres: np.ndarray, axes: np.ndarray,
                      vertices: np.ndarray, hulls: list[np.ndarray]) -> None:
        """Flat-shaded boxes, far ones first: each outline anti-aliased in the mean colour of
        its faces, then the faces the camera sees."""
        scene, cfg = self.scene, self.cfg
        camera = self.camera
        pixels = camera.project(vertices.reshape(-1, 3)).reshape(len(vertices), 8, 2)
        normals = np.stack([sign * axes[:, a] for a in range(3) for sign in (-1, 1)], axis=1)
        face_centres = vertices[:, _FACES].mean(axis=2)  # (P, 6, 3)
        facing = (normals * (face_centres - camera.centre)).sum(axis=2) < 0
        to_lamp = _unit(scene.lamp - centres)
        diffuse = np.clip((normals * to_lamp[:, None, :]).sum(axis=2), 0.0, None)
        lamp = scene.lamp_light(centres[:, 0], centres[:, 1])
        shade = cfg.ambient + lamp[:, None] * (0.15 + 0.85 * diffuse)  # (P, 6)
        centre_px = camera.project(centres)
        cols = np.clip(np.rint(centre_px[:, 0]).astype(int), 0, cfg.width - 1)
        rows = np.clip(np.rint(centre_px[:, 1]).astype(int), 0, cfg.height - 1)
        vignette = scene.vignette[rows, cols]
        colours = (self.players.colour[:, None, :] * shade[..., None]
                   * (vignette[:, None, None] * scene.tint))
        colours = np.clip(colours, 0, 255)
        order = np.argsort(-np.linalg.norm(centres - camera.centre, axis=1), kind='stable')
        one = 1 << _SHIFT
        for part in order:
            seen = np.nonzero(facing[part])[0]
            if len(seen) == 0:
                continue
            mean = colours[part, seen].mean(axis=0)
            outline = np.rint(hulls[part] * one).astype(np.int32)
            cv2.fillConvexPoly(frame, outline, mean.tolist(), cv2.LINE_AA, _SHIFT)
            corners = np.rint(pixels[part] * one).astype(np.int32)
            for face in seen:
                cv2.fillConvexPoly(frame, corners[_FACES[face]], colours[part, face].tolist(),
                                   cv2.LINE_8, _SHIFT)

    def _sensor(self, frame: np.ndarray) -> np.ndarray:
        """Read and shot noise, then JPEG compression and decoding."""
        cfg = self.cfg
        if cfg.noise_stddev > 0 or cfg.shot_noise > 0:
            # A standard normal per value from one random byte (256 quantiles), scaled by the
            # noise of the pixel's intensity.
            draws = np.frombuffer(self.rng.bytes(frame.size), np.uint8).reshape(frame.shape)
            noise = cv2.multiply(cv2.LUT(draws, _GAUSS_LUT), cv2.LUT(frame, self.noise_lut))
            frame = cv2.add(noise, frame, dtype=cv2.CV_8U)
        if cfg.jpeg_quality is not None:
            ok, data = cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
            if not ok:  # pragma: no cover - OpenCV always encodes a uint8 BGR image
                raise RuntimeError('JPEG encoding failed')
            frame = cv2.imdecode(data, cv2.IMREAD_COLOR)
        return np.ascontiguousarray(frame)
