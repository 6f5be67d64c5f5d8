"""The independent footage generator (foosball_evaluation.footage): seeded, its ground truth
agrees with its pixels, its corners lie on the field's border, its frames are JPEG round trips,
and both sizes and both ball colours render. Short clips (at most 180 frames each)."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from foosball_core.calibration import field_corners
from foosball_core.table import Table, load_table
from foosball_evaluation.footage import (
    BALL_BGR,
    FELT_BGR,
    FootageConfig,
    GameMotion,
    render_footage,
    simulate_game,
)

SEED = 0
SECONDS = 1.5  # 180 frames; with seed 0 the ball is fully hidden in two of them
CLEAN = FootageConfig(noise_stddev=0.0, shot_noise=0.0, jpeg_quality=None)


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


@pytest.fixture(scope='module')
def motion(table: Table) -> GameMotion:
    return simulate_game(table, SECONDS, SEED)


def chromaticity(bgr) -> np.ndarray:
    colour = np.asarray(bgr, float)
    return colour / max(colour.sum(), 1e-9)


def disc_mask(shape, u: float, v: float, radius: float) -> np.ndarray:
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    return (cols - u) ** 2 + (rows - v) ** 2 <= radius**2


def ball_radius_px(footage, truth) -> float:
    """Apparent ball radius at the truth's position (the projected offset of a radius)."""
    radius = footage.table.ball.radius
    centre = footage.ball_pixel(truth.x, truth.y)
    side = footage.project(np.array([[truth.x, truth.y + radius, radius]]))[0]
    return float(np.hypot(*(side - centre)))


@pytest.mark.slow
def test_same_seed_same_frames_other_seed_other_frames(table, motion):
    footage = render_footage(table, FootageConfig(), 0.5, SEED, motion)
    first = list(footage)
    again = list(render_footage(table, FootageConfig(), 0.5, SEED))  # game played anew
    assert len(first) == len(again) == 60
    for (frame_a, truth_a), (frame_b, truth_b) in zip(first, again, strict=True):
        assert frame_a.dtype == np.uint8 and frame_a.shape == (360, 640, 3)
        assert np.array_equal(frame_a, frame_b)
        assert truth_a == truth_b
    assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(first, list(footage), strict=True))
    other = next(iter(render_footage(table, FootageConfig(), 0.5, SEED + 1)))[0]
    assert not np.array_equal(first[0][0], other)


@pytest.mark.slow
def test_truth_is_at_the_exposure_middle(table, motion):
    config = FootageConfig(exposure=0.004)
    dt = table.physics.dt
    for frame_count, (_, truth) in enumerate(render_footage(table, config, SECONDS, SEED,
                                                            motion), start=1):
        assert truth.index == frame_count - 1
        assert truth.time == pytest.approx(frame_count * dt - 0.002)
        if motion.kickoff[frame_count]:
            continue
        before, after = motion.ball[frame_count - 1, :2], motion.ball[frame_count, :2]
        expected = before + (1 - 0.002 / dt) * (after - before)
        assert (truth.x, truth.y) == pytest.approx(tuple(expected), abs=1e-12)
        assert (truth.vx, truth.vy) == pytest.approx(tuple((after - before) / dt))
        assert truth.visible == (truth.visible_fraction >= 0.5 and truth.on_field)
        rods = np.unique(table.rod_x_table)
        assert truth.rod_distance == pytest.approx(np.abs(rods - truth.x).min())


@pytest.mark.slow
@pytest.mark.parametrize('colour', ['orange', 'white'])
def test_the_ball_is_where_the_truth_says(table, motion, colour):
    """Visible frames: around the true ball pixel the colour is the ball's, not the felt's
    (chromaticity: light and shadow change brightness). Fully hidden frames: those pixels are
    exactly what the same footage without a ball shows there (before JPEG, which spreads a
    visible part's colour over its 8 x 8 block)."""
    config = replace(CLEAN, ball_colour=colour, noise_stddev=2.0, shot_noise=0.04)
    with_ball = list(render_footage(table, config, SECONDS, SEED, motion))
    without = list(render_footage(table, replace(config, draw_ball=False), SECONDS, SEED,
                                  motion))
    footage = render_footage(table, config, SECONDS, SEED, motion)
    ball, felt = chromaticity(BALL_BGR[colour]), chromaticity(FELT_BGR)
    visible = hidden = 0
    for (frame, truth), (empty, empty_truth) in zip(with_ball, without, strict=True):
        assert empty_truth == truth  # the truth does not depend on drawing the ball
        assert np.allclose(footage.ball_pixel(truth.x, truth.y), (truth.u, truth.v))
        mask = disc_mask(frame.shape, truth.u, truth.v, 0.4 * ball_radius_px(footage, truth))
        if truth.visible:
            visible += 1
            mean = chromaticity(frame[mask].mean(axis=0))
            assert np.linalg.norm(mean - ball) < np.linalg.norm(mean - felt), truth
            assert not np.array_equal(frame[mask], empty[mask])
        elif truth.visible_fraction == 0.0:
            hidden += 1
            assert np.array_equal(frame[mask], empty[mask]), truth
            mean = chromaticity(frame[mask].mean(axis=0))
            assert np.linalg.norm(mean - ball) > 0.05
    assert visible > 100 and hidden >= 2


def test_corners_lie_on_the_border_of_the_felt(table, motion):
    """Next to each corner (3.5 px along both edges that meet there: the rods are farther,
    their parallax brings them within about 7 px), across the edge, the greenness
    G - (R + B) / 2 steps from wall to felt within a pixel of the corner pixel's line."""
    footage = render_footage(table, CLEAN, 0.1, SEED, motion)
    frame = next(iter(footage))[0].astype(np.float32)
    greenness = frame[..., 1] - (frame[..., 0] + frame[..., 2]) / 2
    corners = footage.corners_px
    centre = corners.mean(axis=0)
    for index, corner in enumerate(corners):
        for neighbour in (corners[index - 1], corners[(index + 1) % 4]):
            along = (neighbour - corner) / np.linalg.norm(neighbour - corner)
            normal = np.array([-along[1], along[0]])
            if normal @ (centre - corner) < 0:
                normal = -normal  # towards the felt
            point = corner + 3.5 * along
            steps = np.arange(-5.0, 5.01, 0.25)
            samples = point + steps[:, None] * normal
            profile = np.array([cv2.getRectSubPix(greenness, (1, 1), tuple(map(float, p)))[0, 0]
                                for p in samples])
            outside, inside = profile[:6].mean(), profile[-6:].mean()
            assert inside > outside + 30, (index, outside, inside)
            half = (outside + inside) / 2
            crossing = steps[np.argmax(profile > half)]
            assert abs(crossing) <= 1.0, (index, crossing)
    calibration = footage.calibration()
    assert np.allclose(calibration.table_to_pixel(field_corners(table)), corners, atol=1e-6)
    lifted = footage.calibration('ball').table_to_pixel(field_corners(table))
    assert np.allclose(lifted, footage.ball_plane_corners_px, atol=1e-6)
    assert not np.allclose(lifted, corners, atol=1.0)  # parallax: the ball plane is higher


def test_frames_are_jpeg_round_trips_of_the_render(table, motion):
    raw = [frame for frame, _ in render_footage(table, replace(FootageConfig(), jpeg_quality=None),
                                                0.2, SEED, motion)]
    compressed = [frame for frame, _ in render_footage(table, FootageConfig(), 0.2, SEED, motion)]
    for before, after in zip(raw, compressed, strict=True):
        assert not np.array_equal(before, after)
        difference = np.abs(before.astype(int) - after.astype(int)).mean()
        assert 0.5 < difference < 10
        _, data = cv2.imencode('.jpg', before, [cv2.IMWRITE_JPEG_QUALITY, 70])
        assert np.array_equal(cv2.imdecode(data, cv2.IMREAD_COLOR), after)


@pytest.mark.slow
@pytest.mark.parametrize('size', [(640, 360), (1280, 720)])
def test_both_sizes_and_both_colours_render(table, motion, size):
    width, height = size
    for colour in ('white', 'orange'):
        config = FootageConfig(width=width, height=height, ball_colour=colour)
        footage = render_footage(table, config, 0.25, SEED, motion)
        shown = 0
        for frame, truth in footage:
            assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
            assert frame.flags['C_CONTIGUOUS']
            if truth.visible_fraction > 0.9:
                mask = disc_mask(frame.shape, truth.u, truth.v,
                                 0.4 * ball_radius_px(footage, truth))
                mean = chromaticity(frame[mask].mean(axis=0))
                ball, felt = chromaticity(BALL_BGR[colour]), chromaticity(FELT_BGR)
                assert np.linalg.norm(mean - ball) < np.linalg.norm(mean - felt)
                shown += 1
        assert shown > 10
        assert np.all((footage.corners_px >= 0) & (footage.corners_px < (width, height)))


@pytest.mark.parametrize('change', [
    {'width': 0}, {'ball_colour': 'red'}, {'jpeg_quality': 0}, {'exposure': -0.001},
    {'tilt': 0.6}, {'k1': float('nan')}, {'lamp_offset': (0.1,)}, {'draw_ball': 1},
])
def test_bad_configs_are_refused(change):
    with pytest.raises(ValueError):
        FootageConfig(**change)


def test_impossible_cameras_are_refused(table):
    with pytest.raises(ValueError, match='longer than a frame'):
        render_footage(table, FootageConfig(exposure=0.02), 0.1)
    with pytest.raises(ValueError, match='folds'):
        render_footage(table, FootageConfig(k1=-0.9), 0.1)


@pytest.mark.slow
def test_the_benchmark_runs_the_tracker_on_independent_footage(table):
    from foosball_evaluation.tracker_benchmark import benchmark_footage

    result, = benchmark_footage(table, seconds=0.5, seed=SEED, sizes=((640, 360),),
                                colours=('orange',))
    assert (result.frames, result.ball_colour, result.corner_plane) == (60, 'orange', 'ball')
    assert 0 < result.visible_frames <= 60 and 0.0 <= result.detection_rate <= 1.0
    assert result.detected_visible == len(result.position_error_mm) > 0
    # The homography through the ball-height corners misses only the lens' bending; through
    # the felt corners the ball's parallax adds to it.
    assert 0 < result.percentile('calibration_error_mm', 50) \
        < result.percentile('field_calibration_error_mm', 50)


@pytest.mark.slow
def test_the_tracker_holds_accuracy_floors_on_a_clip_of_the_independent_footage(table):
    """Floors far below the benchmark's figures (docs/vision.md: 100 % found, median 0.15-0.42
    mm for the orange ball on held-out seeds), so that only a real regression fails; seed 21
    was used neither for tuning nor for the documented figures."""
    from foosball_evaluation.tracker_benchmark import benchmark_footage

    result, = benchmark_footage(table, seconds=2.0, seed=21, sizes=((640, 360),),
                                colours=('orange',))
    assert result.visible_frames > 120
    assert result.detection_rate >= 0.9, result.detection_rate
    assert result.false_detections == 0
    assert result.percentile('position_error_mm', 50) <= 3.0
    assert result.percentile('position_error_mm', 95) <= 12.0
    assert result.percentile('velocity_error', 50) <= 0.2
