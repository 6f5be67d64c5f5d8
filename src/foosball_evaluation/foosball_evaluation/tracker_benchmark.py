"""Tracker benchmark (`foosball bench tracker`): speed and accuracy against the simulator.

A simulated game (ScriptedPolicy against TrackingBlocker) is filmed by the synthetic camera
with sensor noise and motion blur; on top, players' shadows occlude the ball now and then:
a player-coloured square over the ball for a few frames (17 to 100 ms), as when the ball
rolls under a player seen from above. Every frame goes through BallTracker.process, timed
alone (rendering is not timed), and its estimate is compared with the physics' truth:

- time per frame, p50 / p99 / max (one core: `foosball bench` pins the process, and OpenCV
  runs single-threaded);
- position error of the published estimate (mm), median / p95 / max, over the frames where
  the ball is visible and was detected; the raw detection's error alongside;
- velocity error (m/s), median / p95, over those frames, and over the "steady" ones (no
  contact with a player or wall within the last 50 ms);
- detection rate over the frames where the ball is visible (its centre on the field and not
  occluded), false detections over the frames where it is not (occluded, or in a goal);
- position error while occluded (the filter's prediction).

The same game is also filmed by the independent footage generator (foosball_evaluation.footage:
perspective and a barrel lens, uneven light, shadows, rods and players over the ball, exposure
blur, noise, JPEG), at both sizes with a white and an orange ball, and measured against its
ground truth at the exposure middle, with the tracker calibrated from the four corner pixels
as `foosball calibrate --corners` fits them (benchmark_footage).

Benchmarks report; they never fail because a machine is slow.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from foosball_core.table import Table, Team, config_dir
from foosball_evaluation.footage import FootageConfig, GameMotion, render_footage, simulate_game
from foosball_sim.camera import TEAM_BGR, CameraConfig, SyntheticCamera
from foosball_sim.game import Game
from foosball_sim.policies import ScriptedPolicy, TrackingBlocker
from foosball_vision.ball_net import resolved_runtime
from foosball_vision.tracking import BallTracker, VisionConfig, load_vision_config

# Issue 25's target p99 per frame, by image size: the 120 fps budget, everything included.
FRAME_BUDGETS_MS = {(640, 360): 3.0, (1280, 720): 5.0}
SIZES = ((640, 360), (1280, 720))
_STEADY_FRAMES = 6  # frames after a velocity jump that do not count as "steady"
_JUMP = 0.3  # m/s change between frames taken as a contact
FOOTAGE_KINDS = ('sim', 'independent', 'both')
BALL_COLOURS = ('white', 'orange')
CORNER_PLANES = ('ball', 'field')
NEAR_ROD = 0.010  # m: "near a rod", along x from the ball centre
# docs/vision.md's (and config/vision.yaml's) colour band for a white ball; the orange ball
# keeps the tracker's configured band.
WHITE_BALL_CONFIG = 'vision_white_ball.yaml'  # in config/: the tracker for a white ball


@dataclass(frozen=True)
class RunFigures:
    """What every tracker run measures (errors in mm, m/s; times in ms), on either footage."""

    width: int
    height: int
    frames: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    visible_frames: int
    hidden_frames: int
    detected_visible: int
    false_detections: int
    position_error_mm: np.ndarray  # per visible, detected frame
    detection_error_mm: np.ndarray  # raw blob (before the filter), same frames
    velocity_error: np.ndarray  # m/s, same frames

    @property
    def detection_rate(self) -> float:
        return self.detected_visible / max(1, self.visible_frames)

    def percentile(self, name: str, q: float) -> float:
        values = getattr(self, name)
        return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass(frozen=True)
class TrackerBenchmark(RunFigures):
    """A run on the simulator's camera."""

    steady_velocity_error: np.ndarray  # m/s, frames with no contact in the last 50 ms
    occluded_error_mm: np.ndarray  # prediction error while occluded (short occlusions)
    occlusions: int
    full_search_ms: np.ndarray  # times of the frames that searched the whole image


def benchmark_tracker(table: Table, seconds: float = 20.0, seed: int = 0,
                      noise_stddev: float = 3.0, motion_blur: bool = True,
                      occlusions_per_second: float = 1.0,
                      sizes: Sequence[tuple[int, int]] = SIZES,
                      config: VisionConfig | None = None) -> list[TrackerBenchmark]:
    """One benchmark per image size, each on the same seeded game."""
    cv2.setNumThreads(1)
    return [_run(table, seconds, seed, noise_stddev, motion_blur, occlusions_per_second,
                 width, height, config) for width, height in sizes]


def _run(table: Table, seconds: float, seed: int, noise_stddev: float, motion_blur: bool,
         occlusions_per_second: float, width: int, height: int,
         config: VisionConfig | None) -> TrackerBenchmark:
    margin = round(12 * height / 360)
    camera = SyntheticCamera(table, CameraConfig(width=width, height=height, margin_px=margin,
                                                 noise_stddev=noise_stddev,
                                                 motion_blur=motion_blur), seed=seed)
    tracker = BallTracker(camera.calibration, config, table)
    game = Game.with_limits(table, seed, time_limit=seconds, goal_limit=10**6)
    policies = (ScriptedPolicy(table), TrackingBlocker(table))
    occluder = _Occluder(table, camera, np.random.default_rng(seed + 1), occlusions_per_second)
    length = table.field.length
    times, truth, estimates, full = [], [], [], []
    clock = time.perf_counter_ns
    while not game.finished:
        for team in Team:
            game.set_targets(team, policies[team].act(game.observe(team)))
        game.step()
        frame = camera.capture(game.physics)
        x, y, vx, vy = game.physics.ball_state()
        occluded = occluder.apply(frame, x, y)
        on_field = 0.0 <= x <= length
        out_of_view = x < -table.ball.radius or x > length + table.ball.radius
        started = clock()
        result = tracker.process(frame, game.elapsed)
        times.append(clock() - started)
        full.append(result.search != 'roi')
        measured = result.measured or (math.nan, math.nan)
        truth.append((x, y, vx, vy, on_field and not occluded, occluded or out_of_view,
                      occluded))
        estimates.append((result.x, result.y, result.vx, result.vy, result.visible,
                          *measured))
    times_ms = np.array(times) / 1e6
    truth = np.array(truth)
    estimates = np.array(estimates)
    visible, hidden, occluded = (truth[:, k].astype(bool) for k in (4, 5, 6))
    detected = estimates[:, 4].astype(bool)
    both = visible & detected
    position = np.hypot(*(estimates[:, :2] - truth[:, :2]).T) * 1000
    raw = np.hypot(*(estimates[:, 5:7] - truth[:, :2]).T) * 1000
    velocity = np.hypot(*(estimates[:, 2:4] - truth[:, 2:4]).T)
    jumps = np.hypot(*np.diff(truth[:, 2:4], axis=0).T) > _JUMP
    recent = np.zeros(len(truth), bool)
    for index in np.nonzero(jumps)[0] + 1:
        recent[index:index + _STEADY_FRAMES] = True
    return TrackerBenchmark(
        width=width, height=height, frames=len(times_ms),
        p50_ms=float(np.percentile(times_ms, 50)), p99_ms=float(np.percentile(times_ms, 99)),
        max_ms=float(times_ms.max()),
        visible_frames=int(visible.sum()), hidden_frames=int(hidden.sum()),
        detected_visible=int(both.sum()), false_detections=int((hidden & detected).sum()),
        position_error_mm=position[both], detection_error_mm=raw[both],
        velocity_error=velocity[both], steady_velocity_error=velocity[both & ~recent],
        occluded_error_mm=position[occluded], occlusions=occluder.count,
        full_search_ms=times_ms[np.array(full, bool)],
    )


class _Occluder:
    """Now and then hides the ball under a player-coloured square for 2 to 12 frames."""

    def __init__(self, table: Table, camera: SyntheticCamera, rng: np.random.Generator,
                 per_second: float) -> None:
        self._camera = camera
        self._rng = rng
        self._chance = per_second / table.physics.rate
        self._half = 0.9 * table.ball.diameter  # square of 1.8 ball diameters
        self._length = table.field.length
        self._left = 0  # frames of the current occlusion still to come
        self._colour = TEAM_BGR[0]
        self._noise = camera.config.noise_stddev
        self.count = 0

    def apply(self, frame: np.ndarray, x: float, y: float) -> bool:
        """Draw the occluder if one is on; True when the ball is hidden by it."""
        if self._left == 0:
            if not (0.05 <= x <= self._length - 0.05) or self._rng.random() >= self._chance:
                return False
            self._left = int(self._rng.integers(2, 13))
            self._colour = TEAM_BGR[int(self._rng.integers(2))]
            self._offset = self._rng.uniform(-0.2, 0.2, 2) * self._half
            self.count += 1
        self._left -= 1
        half = self._half
        cx, cy = x + self._offset[0], y + self._offset[1]
        square = np.array([(cx - half, cy - half), (cx + half, cy - half),
                           (cx + half, cy + half), (cx - half, cy + half)])
        pixels = np.rint(self._camera.calibration.table_to_pixel(square) * 256).astype(np.int32)
        cv2.fillConvexPoly(frame, pixels, self._colour, cv2.LINE_AA, 8)
        if self._noise > 0:
            u0, v0 = np.floor(pixels.min(axis=0) / 256).astype(int) - 1
            u1, v1 = np.ceil(pixels.max(axis=0) / 256).astype(int) + 2
            region = frame[max(0, v0):v1, max(0, u0):u1]
            noise = self._rng.normal(0.0, self._noise, region.shape)
            region[...] = np.clip(region + noise, 0, 255).astype(np.uint8)
        return True


# --- independent footage ------------------------------------------------------------------


@dataclass(frozen=True)
class FootageBenchmark(RunFigures):
    """One run on independent footage (errors at the exposure middle). Visible: at least
    half of the ball's disc in view and its centre on the field; hidden: none of it in view."""

    ball_colour: str
    corner_plane: str  # the corners the tracker was calibrated from: 'ball' or 'field'
    near_rod_frames: int  # visible frames with the ball within NEAR_ROD of a rod (along x)
    detected_near_rod: int
    pixel_error_px: np.ndarray  # the raw blob's centroid from the true ball pixel, same frames
    calibration_error_mm: np.ndarray  # the true ball pixel through the calibration, visible
    field_calibration_error_mm: np.ndarray  # the same through the felt corners' calibration

    @property
    def near_rod_rate(self) -> float:
        return self.detected_near_rod / max(1, self.near_rod_frames)


def tracker_config_for(colour: str, config: VisionConfig | None = None) -> VisionConfig:
    """The tracker's config for a ball colour: `config` if given, else config/vision.yaml's
    for an orange ball and config/vision_white_ball.yaml's for a white one."""
    if config is not None:
        return config
    if colour == 'white':
        return load_vision_config(config_dir() / WHITE_BALL_CONFIG)
    return load_vision_config()


def benchmark_footage(table: Table, seconds: float = 20.0, seed: int = 0,
                      sizes: Sequence[tuple[int, int]] = SIZES,
                      colours: Sequence[str] = BALL_COLOURS, corner_plane: str = 'ball',
                      config: VisionConfig | None = None,
                      footage: FootageConfig | None = None,
                      lens: bool = True) -> list[FootageBenchmark]:
    """One benchmark per image size and ball colour on independent footage of one seeded
    game (`footage` sets the other parameters of the generator). The tracker's calibration:
    the 4 corners (`corner_plane`) and, with `lens`, the camera's lens (as a checkerboard
    calibration gives it), else the corners' homography alone."""
    if corner_plane not in CORNER_PLANES:
        raise ValueError(f'corner_plane must be one of {CORNER_PLANES}, got {corner_plane!r}')
    cv2.setNumThreads(1)
    motion = simulate_game(table, seconds, seed)
    base = footage if footage is not None else FootageConfig()
    return [_run_footage(table, replace(base, width=width, height=height, ball_colour=colour),
                         seconds, seed, motion, corner_plane, config, lens)
            for width, height in sizes for colour in colours]


def _run_footage(table: Table, footage_config: FootageConfig, seconds: float, seed: int,
                 motion: GameMotion, corner_plane: str,
                 config: VisionConfig | None, lens: bool) -> FootageBenchmark:
    footage = render_footage(table, footage_config, seconds, seed, motion)
    calibration = footage.calibration(corner_plane, lens)
    tracker = BallTracker(calibration, tracker_config_for(footage_config.ball_colour, config),
                          table)
    times, truth, estimates = [], [], []
    clock = time.perf_counter_ns
    for frame, state in footage:
        started = clock()
        result = tracker.process(frame, state.time)
        times.append(clock() - started)
        truth.append((state.x, state.y, state.vx, state.vy, state.u, state.v, state.visible,
                      state.visible_fraction == 0.0, state.rod_distance <= NEAR_ROD))
        measured = result.measured or (math.nan, math.nan)
        blob = (result.detection.u, result.detection.v) if result.detection else (math.nan,) * 2
        estimates.append((result.x, result.y, result.vx, result.vy, result.visible, *measured,
                          *blob))
    times_ms = np.array(times) / 1e6
    truth = np.array(truth, float)
    estimates = np.array(estimates, float)
    visible, hidden, near = (truth[:, k].astype(bool) for k in (6, 7, 8))
    near &= visible
    detected = estimates[:, 4].astype(bool)
    both = visible & detected
    position = np.hypot(*(estimates[:, :2] - truth[:, :2]).T) * 1000
    raw = np.hypot(*(estimates[:, 5:7] - truth[:, :2]).T) * 1000
    velocity = np.hypot(*(estimates[:, 2:4] - truth[:, 2:4]).T)
    pixel = np.hypot(*(estimates[:, 7:9] - truth[:, 4:6]).T)

    def calibration_error(plane_calibration) -> np.ndarray:
        mapped = plane_calibration.pixel_to_table(truth[visible, 4:6])
        return np.hypot(*(mapped - truth[visible, :2]).T) * 1000

    return FootageBenchmark(
        width=footage_config.width, height=footage_config.height,
        ball_colour=footage_config.ball_colour, corner_plane=corner_plane,
        frames=len(times_ms), p50_ms=float(np.percentile(times_ms, 50)),
        p99_ms=float(np.percentile(times_ms, 99)), max_ms=float(times_ms.max()),
        visible_frames=int(visible.sum()), hidden_frames=int(hidden.sum()),
        detected_visible=int(both.sum()), false_detections=int((hidden & detected).sum()),
        near_rod_frames=int(near.sum()), detected_near_rod=int((near & detected).sum()),
        position_error_mm=position[both], detection_error_mm=raw[both],
        pixel_error_px=pixel[both], velocity_error=velocity[both],
        calibration_error_mm=calibration_error(calibration),
        field_calibration_error_mm=calibration_error(footage.calibration('field', lens)),
    )


# --- report ---------------------------------------------------------------------------------

TARGETS = {  # the targets, checked on the 640 x 360 run
    'p99 per frame': f'<= {FRAME_BUDGETS_MS[(640, 360)]:g} ms',
    'median position error': '<= 3 mm',
    'detection of visible frames': '>= 99 %',
    'false detections while hidden': '0',
}


def print_report(table: Table, seconds: float = 30.0, seed: int = 0, noise_stddev: float = 3.0,
                 occlusions_per_second: float = 1.0, footage: str = 'both',
                 corner_plane: str = 'ball', lens: bool = True,
                 config: VisionConfig | None = None
                 ) -> list[TrackerBenchmark | FootageBenchmark]:
    """Run the benchmarks and print them (what `foosball bench tracker` shows): footage 'sim'
    (the simulator's camera), 'independent' (foosball_evaluation.footage) or 'both';
    `config`: the tracker's (default: config/vision.yaml, for a white ball
    config/vision_white_ball.yaml)."""
    if footage not in FOOTAGE_KINDS:
        raise ValueError(f'footage must be one of {FOOTAGE_KINDS}, got {footage!r}')
    results: list[TrackerBenchmark | FootageBenchmark] = []
    if footage in ('sim', 'both'):
        results += print_sim_report(table, seconds, seed, noise_stddev, occlusions_per_second,
                                    config)
    if footage in ('independent', 'both'):
        results += print_footage_report(table, seconds, seed, corner_plane, lens, config)
    return results


def print_sim_report(table: Table, seconds: float = 30.0, seed: int = 0,
                     noise_stddev: float = 3.0,
                     occlusions_per_second: float = 1.0,
                     config: VisionConfig | None = None) -> list[TrackerBenchmark]:
    """The benchmark on the simulator's camera at both sizes, printed."""
    print(f'tracker: {seconds:g} s of a simulated game per image size (ScriptedPolicy vs '
          f'TrackingBlocker, seed {seed}), synthetic camera with noise {noise_stddev:g}, '
          f'motion blur, {occlusions_per_second:g} occlusions/s of 2-12 frames; one core, '
          'OpenCV single-threaded')
    results = benchmark_tracker(table, seconds, seed, noise_stddev, True, occlusions_per_second,
                                config=config)
    vision = config or load_vision_config()
    runtime = (f' (run by {resolved_runtime(vision.net.runtime)})'
               if vision.ball_detector == 'net' else '')
    print(f'ball detector: {vision.ball_detector}{runtime}')
    print(f'{"image":<10}{"frames":>7}{"p50 ms":>9}{"p99 ms":>9}{"max ms":>9}'
          '   whole-image searches: frames, p50 ms')
    for r in results:
        full = r.percentile('full_search_ms', 50)
        print(f'{f"{r.width}x{r.height}":<10}{r.frames:>7}{r.p50_ms:>9.3f}{r.p99_ms:>9.3f}'
              f'{r.max_ms:>9.3f}{len(r.full_search_ms):>25}{full:>9.3f}')
    print('accuracy against truth (median / p95; position and velocity over the frames where '
          'the ball is visible and detected):')
    for r in results:
        def pair(name: str, digits: int, r=r) -> str:
            return f'{r.percentile(name, 50):.{digits}f} / {r.percentile(name, 95):.{digits}f}'

        worst = r.position_error_mm.max() if len(r.position_error_mm) else math.nan
        indent = ' ' * (len(f'{r.width}x{r.height}') + 2)
        print(f'{r.width}x{r.height}: position {pair("position_error_mm", 2)} mm (max '
              f'{worst:.1f}; raw detection {pair("detection_error_mm", 2)}), velocity '
              f'{pair("velocity_error", 3)} m/s (steady {pair("steady_velocity_error", 3)})')
        print(f'{indent}detected {r.detected_visible} of {r.visible_frames} visible frames '
              f'({r.detection_rate:.2%}), {r.false_detections} false detections in '
              f'{r.hidden_frames} hidden frames; {r.occlusions} occlusions, predicted through '
              f'with {pair("occluded_error_mm", 1)} mm error')
    for line in target_lines(results):
        print(line)
    return results


def target_lines(results: Sequence[TrackerBenchmark]) -> list[str]:
    """The verdicts on the targets: TARGETS on the first (640 x 360) run, the p99 frame
    budget of FRAME_BUDGETS_MS on each other run of a size it names."""
    small = results[0]
    checks = (
        small.p99_ms <= FRAME_BUDGETS_MS[(640, 360)],
        small.percentile('position_error_mm', 50) <= 3.0,
        small.detection_rate >= 0.99,
        small.false_detections == 0,
    )
    verdicts = ', '.join(f'{name} {target}: {"met" if ok else "MISSED"}'
                         for (name, target), ok in zip(TARGETS.items(), checks, strict=True))
    lines = [f'targets at {small.width}x{small.height}: {verdicts}']
    for result in results[1:]:
        budget = FRAME_BUDGETS_MS.get((result.width, result.height))
        if budget is not None:
            verdict = 'met' if result.p99_ms <= budget else 'MISSED'
            lines.append(f'target at {result.width}x{result.height}: p99 per frame <= '
                         f'{budget:g} ms: {verdict}')
    return lines


# Issue 15's targets on independent footage: (what, target, check of one run).
FOOTAGE_TARGETS = (
    ('detection of visible frames', '>= 98 %', lambda r: r.detection_rate >= 0.98),
    ('within 10 mm of a rod', '>= 90 %', lambda r: r.near_rod_rate >= 0.90),
    ('false detections while hidden', '0', lambda r: r.false_detections == 0),
    ('median position error', '<= 2 mm at 640x360, <= 1 mm at 1280x720',
     lambda r: r.percentile('position_error_mm', 50) <= (2.0 if r.width <= 640 else 1.0)),
    ('p95 position error', '<= 6 mm', lambda r: r.percentile('position_error_mm', 95) <= 6.0),
    ('median velocity error', '<= 0.05 m/s', lambda r: r.percentile('velocity_error', 50) <= 0.05),
    ('p99 per frame at 640x360', f'<= {FRAME_BUDGETS_MS[(640, 360)]:g} ms',
     lambda r: r.width > 640 or r.p99_ms <= FRAME_BUDGETS_MS[(640, 360)]),
)


def print_footage_report(table: Table, seconds: float = 30.0, seed: int = 0,
                         corner_plane: str = 'ball', lens: bool = True,
                         config: VisionConfig | None = None) -> list[FootageBenchmark]:
    """The benchmark on independent footage, per size and ball colour, printed."""
    cfg = FootageConfig()
    plane = 'at ball-centre height' if corner_plane == 'ball' else 'on the felt'
    white = tracker_config_for('white').detector
    low, high = white.ball_hsv_low, white.ball_hsv_high
    print(f'tracker on independent footage (foosball_evaluation.footage): {seconds:g} s of '
          f'the same game (seed {seed}) per image size and ball colour; camera '
          f'{cfg.camera_height:.2f} m up, tilted {math.degrees(cfg.tilt):.1f} deg, turned '
          f'{math.degrees(cfg.yaw):.1f} deg, barrel lens k1 {cfg.k1:g} k2 {cfg.k2:g}; lamp hot '
          f'spot, vignette, rod and player shadows, rods and players over the ball, '
          f'{cfg.exposure * 1000:g} ms exposure blur, read + shot noise, JPEG '
          f'{cfg.jpeg_quality}; tracker calibrated from the 4 field corners {plane} '
          f'(as foosball calibrate --corners)'
          + (" and the camera's lens (as --camera-info from a checkerboard calibration)"
             if lens else ', without the lens')
          + f'; white ball: config/{WHITE_BALL_CONFIG} (HSV {list(low)} to {list(high)}, '
          f'area >= {white.min_area_ratio:g}); one core, OpenCV single-threaded')
    results = benchmark_footage(table, seconds, seed, corner_plane=corner_plane, lens=lens,
                                config=config)
    if config is not None:
        print(f'every ball colour: the given vision config (ball detector: '
              f'{config.ball_detector})')
    print(f'{"image":<10}{"ball":<8}{"frames":>7}{"p50 ms":>9}{"p99 ms":>9}{"max ms":>9}')
    for r in results:
        print(f'{f"{r.width}x{r.height}":<10}{r.ball_colour:<8}{r.frames:>7}{r.p50_ms:>9.3f}'
              f'{r.p99_ms:>9.3f}{r.max_ms:>9.3f}')
    print('accuracy against truth at the exposure middle (median / p95; position and velocity '
          'over the frames where the ball is visible, >= 50 % of its disc in view, and '
          'detected; hidden: none of it in view):')
    for r in results:
        def pair(name: str, digits: int, r=r) -> str:
            return f'{r.percentile(name, 50):.{digits}f} / {r.percentile(name, 95):.{digits}f}'

        label = f'{r.width}x{r.height} {r.ball_colour}'
        worst = r.position_error_mm.max() if len(r.position_error_mm) else math.nan
        indent = ' ' * (len(label) + 2)
        other = 'felt' if r.corner_plane == 'ball' else 'ball-height'
        other_name = ('field_calibration_error_mm' if r.corner_plane == 'ball'
                      else 'calibration_error_mm')
        print(f'{label}: detected {r.detected_visible} of {r.visible_frames} visible frames '
              f'({r.detection_rate:.2%}), {r.detected_near_rod} of {r.near_rod_frames} within '
              f'{NEAR_ROD * 1000:g} mm of a rod ({r.near_rod_rate:.2%}); {r.false_detections} '
              f'false detections in {r.hidden_frames} hidden frames')
        print(f'{indent}position {pair("position_error_mm", 2)} mm (max {worst:.1f}; raw '
              f'detection {pair("detection_error_mm", 2)}), velocity {pair("velocity_error", 3)}'
              f' m/s')
        print(f'{indent}in the image, the raw detection is {pair("pixel_error_px", 2)} px from '
              f'the true ball centre; the calibration alone (true ball pixel -> table) is off '
              f'by {pair("calibration_error_mm", 2)} mm (with the {other} corners: '
              f'{pair(other_name, 2)} mm)')
    for r in results:
        verdicts = ', '.join(f'{name} {target}: {"met" if check(r) else "MISSED"}'
                             for name, target, check in FOOTAGE_TARGETS)
        print(f'targets, {r.width}x{r.height} {r.ball_colour}: {verdicts}')
    return results
