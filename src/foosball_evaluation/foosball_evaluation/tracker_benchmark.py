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

Benchmarks report; they never fail because a machine is slow.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosball_core.table import Table, Team
from foosball_sim.camera import TEAM_BGR, CameraConfig, SyntheticCamera
from foosball_sim.game import Game
from foosball_sim.policies import ScriptedPolicy, TrackingBlocker
from foosball_vision.tracking import BallTracker, VisionConfig

FRAME_BUDGET_MS = 3.0  # target p99 per frame at 640 x 360
SIZES = ((640, 360), (1280, 720))
_STEADY_FRAMES = 6  # frames after a velocity jump that do not count as "steady"
_JUMP = 0.3  # m/s change between frames taken as a contact


@dataclass(frozen=True)
class TrackerBenchmark:
    """What one run measured (errors in mm, m/s; times in ms)."""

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
    steady_velocity_error: np.ndarray  # m/s, frames with no contact in the last 50 ms
    occluded_error_mm: np.ndarray  # prediction error while occluded (short occlusions)
    occlusions: int
    full_search_ms: np.ndarray  # times of the frames that searched the whole image

    @property
    def detection_rate(self) -> float:
        return self.detected_visible / max(1, self.visible_frames)

    def percentile(self, name: str, q: float) -> float:
        values = getattr(self, name)
        return float(np.percentile(values, q)) if len(values) else math.nan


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


# --- report ---------------------------------------------------------------------------------

TARGETS = {  # the targets, checked on the 640 x 360 run
    'p99 per frame': '<= 3 ms',
    'median position error': '<= 3 mm',
    'detection of visible frames': '>= 99 %',
    'false detections while hidden': '0',
}


def print_report(table: Table, seconds: float = 30.0, seed: int = 0, noise_stddev: float = 3.0,
                 occlusions_per_second: float = 1.0) -> list[TrackerBenchmark]:
    """Run the benchmark at both sizes and print it (what `foosball bench tracker` shows)."""
    print(f'tracker: {seconds:g} s of a simulated game per image size (ScriptedPolicy vs '
          f'TrackingBlocker, seed {seed}), synthetic camera with noise {noise_stddev:g}, '
          f'motion blur, {occlusions_per_second:g} occlusions/s of 2-12 frames; one core, '
          'OpenCV single-threaded')
    results = benchmark_tracker(table, seconds, seed, noise_stddev, True, occlusions_per_second)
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
    small = results[0]
    checks = (
        small.p99_ms <= FRAME_BUDGET_MS,
        small.percentile('position_error_mm', 50) <= 3.0,
        small.detection_rate >= 0.99,
        small.false_detections == 0,
    )
    verdicts = ', '.join(f'{name} {target}: {"met" if ok else "MISSED"}'
                         for (name, target), ok in zip(TARGETS.items(), checks, strict=True))
    print(f'targets at {small.width}x{small.height}: {verdicts}')
    return results
