"""The rods as occluders (foosball_vision.occluders): the camera pose decomposed from the
calibration's homography and lens places points above the ball plane where the independent
footage's own camera sees them, the projected rod mask lies on the rods of a rendered frame,
and with it the white ball's wide colour band finds the ball on a short clip and nothing on
an empty table. Also the ball-sized opening that takes a white field line off a white ball."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from foosball_core.calibration import Calibration
from foosball_core.table import Table, config_dir, load_table
from foosball_evaluation.footage import FootageConfig, render_footage, simulate_game
from foosball_vision.detector import BallDetector, DetectorConfig
from foosball_vision.occluders import plane_pose, rod_mask
from foosball_vision.tracking import BallTracker, VisionConfig, load_vision_config

SEED = 0
SECONDS = 1.5


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


@pytest.fixture(scope='module')
def footage(table):
    motion = simulate_game(table, SECONDS, SEED)
    config = FootageConfig(ball_colour='white')
    return (render_footage(table, config, SECONDS, SEED, motion),
            render_footage(table, replace(config, draw_ball=False), SECONDS, SEED, motion))


@pytest.mark.slow
def test_the_pose_from_the_calibration_is_the_cameras(table, footage):
    clip, _ = footage
    calibration = clip.calibration('ball', lens=True)
    pose = plane_pose(calibration)
    radius = table.ball.radius
    assert pose.orthogonality < 1e-6 and pose.aspect < 1e-6
    # Heights above the calibration plane (the ball-centre plane), the camera's in table z.
    assert np.allclose(pose.centre, clip.camera.centre - np.array((0.0, 0.0, radius)),
                       atol=1e-6)
    points = np.array([(x, y, h) for x in (0.075, 0.6, 1.125) for y in (0.0, 0.34, 0.68)
                       for h in (0.0, table.player.axis_height - radius, 0.2)])
    expected = clip.camera.project(points + np.array((0.0, 0.0, radius)))
    assert np.abs(pose.project(points, calibration) - expected).max() < 1e-6
    # Without a lens there is no camera matrix and so no pose.
    assert plane_pose(clip.calibration('ball', lens=False)) is None


def test_the_rod_mask_lies_on_the_rods_of_a_rendered_frame(table, footage):
    _, empty = footage
    frame = next(iter(empty))[0]
    calibration = empty.calibration('ball', lens=True)
    mask = rod_mask(table, calibration, 0.016, table.ball.radius)
    field = BallTracker(calibration, None, table).detector._field
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)[:, :, 1] < 60  # steel, not felt

    def greyness(shift: int) -> float:
        inside = (np.roll(mask, shift, axis=1) > 0) & (field > 0)
        return float(grey[inside].mean())

    on_rods = greyness(0)
    assert on_rods > 0.45  # the rest: players hanging over the rods, JPEG fringes
    for shift in (-6, -4, 4, 6):  # a rod is about 7 px wide here
        assert greyness(shift) < 0.7 * on_rods, shift
    # Eight rods across the field, each a band about the rod's apparent width.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    assert len(contours) == 8
    # Without a lens there is no mask (and the tracker searches without one), and it says so
    # (test_rod_mask_without_a_lens_is_a_warning).
    assert rod_mask(table, empty.calibration('ball', lens=False), 0.016, 0.0175) is None
    config = load_vision_config(config_dir() / 'vision_white_ball.yaml')
    assert BallTracker(empty.calibration('ball', lens=False), config, table).rod_mask is None


def test_rod_mask_without_a_lens_is_a_warning(table, caplog):
    # A tracker told to mask the rods, on a calibration without a lens: once, a warning that
    # names the fixes; with a lens, none.
    footage = render_footage(table, FootageConfig(), 0.02, SEED, simulate_game(table, 0.02, SEED))
    config = load_vision_config(config_dir() / 'vision_white_ball.yaml')
    assert config.detector.rod_mask
    with caplog.at_level('WARNING', logger='foosball_vision'):
        BallTracker(footage.calibration('ball', lens=True), config, table)
        assert not caplog.records
        tracker = BallTracker(footage.calibration('ball', lens=False), config, table)
    assert tracker.rod_mask is None
    warnings = [r for r in caplog.records if r.name == 'foosball_vision.occluders']
    assert len(warnings) == 1 and warnings[0].levelname == 'WARNING'
    text = warnings[0].getMessage()
    assert 'rod mask off' in text and 'no lens' in text
    assert '--camera-info' in text and '--lens plumb-line' in text


def track(clip, config: VisionConfig, table: Table) -> tuple[int, int, int]:
    """(visible frames, of them detected, detections where no ball is in view)."""
    tracker = BallTracker(clip.calibration('ball', lens=True), config, table)
    visible = detected = false = 0
    for frame, truth in clip:
        result = tracker.process(frame, truth.time)
        if truth.visible:
            visible += 1
            detected += result.visible
        elif truth.visible_fraction == 0.0 or not clip.config.draw_ball:
            false += result.visible
    return visible, detected, false


@pytest.mark.slow
def test_the_white_ball_is_found_with_the_rods_masked_and_an_empty_table_is_empty(table,
                                                                                  footage):
    clip, empty = footage
    config = load_vision_config(config_dir() / 'vision_white_ball.yaml')
    assert config.detector.rod_mask
    visible, detected, false = track(clip, config, table)
    assert visible > 100 and detected >= 0.95 * visible and false == 0  # benchmark: 99+ %
    assert track(empty, config, table)[2] == 0
    # The same wide band without the rod mask takes rod pieces for balls.
    unmasked = replace(config, detector=replace(config.detector, rod_mask=False))
    assert track(empty, unmasked, table)[2] > 0


def test_a_ball_sized_opening_takes_a_white_line_off_a_white_ball():
    # 1280 x 720: a ball of radius 15.6 px on a 5 px white line is one blob with the line
    # under the fixed 5 px opening; the opening of 0.65 ball radii (10 px) removes the line
    # and keeps the ball's edge (its centroid within a fraction of a pixel).
    radius, centre = 15.6, (80.4, 60.3)
    frame = np.zeros((120, 160, 3), np.uint8)
    frame[:] = (40, 140, 40)
    frame[:, 78:83] = (225, 225, 225)
    cv2.circle(frame, (round(centre[0] * 16), round(centre[1] * 16)), round(radius * 16),
               (230, 230, 230), -1, cv2.LINE_AA, 4)
    white = {'ball_hsv_low': (0, 0, 70), 'ball_hsv_high': (180, 80, 255),
             'min_circularity': 0.55}
    box = (0, 0, 160, 120)
    assert BallDetector(DetectorConfig(**white), radius).detect_in(frame, box, centre) is None
    wide = BallDetector(DetectorConfig(**white, open_kernel_radii=0.65), radius)
    found = wide.detect_in(frame, box, centre)
    assert found is not None
    assert math.hypot(found.u - centre[0], found.v - centre[1]) < 0.5


def test_rod_mask_settings_are_checked():
    with pytest.raises(ValueError, match='rod_mask'):
        DetectorConfig(rod_mask='yes')
    with pytest.raises(ValueError, match='rod_diameter'):
        DetectorConfig(rod_diameter=-0.016)
    with pytest.raises(ValueError, match='open_kernel_radii'):
        DetectorConfig(open_kernel_radii=math.nan)
    identity = Calibration(np.eye(3), 640, 360)
    assert plane_pose(identity, np.diag((500.0, 500.0, 1.0))) is not None
