"""The ball detector on rendered frames: many positions and speeds, clean and noisy, small and
large images; nothing found where there is no ball; a configurable colour."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from vision_support import camera, field_grid, lift_all_rods

from foosball_core.table import Table, Team, load_table
from foosball_sim.physics import TablePhysics
from foosball_vision.detector import BallDetector, DetectorConfig
from foosball_vision.tracking import pixels_per_metre


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def detector_for(table: Table, cam, config: DetectorConfig | None = None) -> BallDetector:
    radius = table.ball.radius * pixels_per_metre(cam.calibration, table.field.centre)
    return BallDetector(config, radius)


def pixel_error(cam, detection, x: float, y: float) -> float:
    u, v = cam.calibration.table_to_pixel((x, y))
    return math.hypot(detection.u - u, detection.v - v)


@pytest.mark.parametrize(('width', 'height', 'noise', 'blur'), [
    (640, 360, 0.0, False), (640, 360, 4.0, True), (1280, 720, 3.0, True)])
@pytest.mark.slow
def test_finds_the_ball_at_many_positions_and_speeds(table, width, height, noise, blur):
    cam = camera(table, width, height, noise=noise, blur=blur, seed=2)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)  # outlined feet only: the whole field is open
    detector = detector_for(table, cam)
    rng = np.random.default_rng(1)
    errors = []
    for x, y in field_grid(table, 11, 7, inset=table.ball.radius + 0.001):
        for speed in (0.0, 1.5, 4.0, 8.0):
            angle = rng.uniform(0, 2 * math.pi)
            physics.set_ball(x, y, speed * math.cos(angle), speed * math.sin(angle))
            frame = cam.capture(physics)
            found = detector.detect(frame)
            assert found is not None, (x, y, speed)
            errors.append(pixel_error(cam, found, x, y))
            u, v = cam.calibration.table_to_pixel((x, y))
            half = 3 * detector.radius_px
            local = detector.detect_in(frame, (u - half, v - half, u + half, v + half), (u, v))
            assert local is not None and pixel_error(cam, local, x, y) < 1.0
    errors = np.array(errors)
    assert errors.max() < 1.0, errors.max()  # pixels (2 mm at 640 x 360, 1 mm at 1280 x 720)
    assert np.median(errors) < 0.25


def test_finds_the_ball_beside_lowered_feet(table):
    cam = camera(table, noise=3.0, blur=True)
    physics = TablePhysics(table)  # all feet down
    detector = detector_for(table, cam)
    gap = table.ball.radius + table.player.thickness / 2 + 0.001
    for team in Team:
        for rod in range(4):
            for fx, fy in physics.foot_positions(team, rod):
                for side in (-1, 1):
                    x = fx + side * gap
                    if not table.ball.radius < x < table.field.length - table.ball.radius:
                        continue
                    physics.set_ball(x, fy, side * 1.0, 0.0)
                    found = detector.detect(cam.capture(physics))
                    assert found is not None, (team, rod, x, fy)
                    assert pixel_error(cam, found, x, fy) < 1.0


@pytest.mark.parametrize('lifted', [False, True])
@pytest.mark.parametrize('noise', [0.0, 6.0])
def test_no_ball_no_detection(table, lifted, noise):
    cam = camera(table, noise=noise, blur=True, seed=3)
    physics = TablePhysics(table)
    if lifted:
        lift_all_rods(table, physics)
    detector = detector_for(table, cam)
    centre_y = table.field.width / 2
    # Off the table, and deep in each goal pocket (past the goal line: out of view).
    for x, y in ((-1.0, -1.0), (-table.ball.diameter, centre_y),
                 (table.field.length + table.ball.diameter, centre_y)):
        physics.set_ball(x, y, 0.0, 0.0)
        for _ in range(5):
            frame = cam.capture(physics)
            assert detector.detect(frame) is None
            # Regions of interest over feet and field lines find nothing either.
            for fx, fy in physics.foot_positions(Team.HOME, 2):
                u, v = cam.calibration.table_to_pixel((fx, fy))
                assert detector.detect_in(frame, (u - 30, v - 30, u + 30, v + 30)) is None


def test_the_ball_colour_is_configurable(table):
    white = camera(table, noise=3.0, ball_bgr=(250, 250, 250))
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    config = DetectorConfig(ball_hsv_low=(0, 0, 200), ball_hsv_high=(180, 50, 255))
    white_detector = detector_for(table, white, config)
    orange_detector = detector_for(table, white)
    centre_x = table.field.centre[0]
    for x, y in ((centre_x, 0.3), (0.3, 0.5), (centre_x + 0.005, 0.1), (1.0, 0.2)):
        physics.set_ball(x, y)
        frame = white.capture(physics)
        found = white_detector.detect(frame)
        assert found is not None and pixel_error(white, found, x, y) < 1.0
        assert orange_detector.detect(frame) is None


def test_hue_band_may_wrap_through_zero():
    config = DetectorConfig(ball_hsv_low=(170, 150, 120), ball_hsv_high=(10, 255, 255),
                            open_kernel_px=0)  # a 1 x 4 image: no opening
    detector = BallDetector(config, 5.0)
    hsv = np.zeros((1, 4, 3), np.uint8)
    hsv[0, :, 0] = (175, 5, 90, 160)
    hsv[0, :, 1:] = 230
    mask = detector.mask(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR))
    assert mask[0].tolist() == [255, 255, 0, 0]


def test_blob_checks_reject_wrong_sizes_and_shapes(table):
    detector = BallDetector(None, 8.0)
    frame = np.zeros((120, 200, 3), np.uint8)
    frame[:] = (40, 130, 40)
    orange = (0, 140, 255)
    cv2.rectangle(frame, (10, 10), (12, 100), orange, -1)  # a thin stripe
    cv2.circle(frame, (60, 60), 3, orange, -1)  # far too small
    cv2.circle(frame, (130, 60), 30, orange, -1)  # far too large
    assert detector.detect(frame) is None
    cv2.circle(frame, (180, 30), 8, orange, -1, cv2.LINE_AA)
    found = detector.detect(frame)
    assert found is not None and math.hypot(found.u - 180, found.v - 30) < 0.5


@pytest.mark.parametrize('values', [
    {'ball_hsv_low': (200, 0, 0)}, {'ball_hsv_low': (5, 200, 0), 'ball_hsv_high': (9, 100, 9)},
    {'min_area_ratio': 4.0}, {'min_circularity': -1}, {'open_kernel_px': 1.5},
    {'colour': 'red'}])
def test_bad_detector_config_is_an_error(values):
    with pytest.raises(ValueError):
        DetectorConfig.from_dict(values)


def _felt_with_ball(colour, centre=(40.3, 30.6), radius=8.0, size=(60, 80)):
    """Green felt with a ball disc drawn anti-aliased (1/16 px), BGR."""
    frame = np.zeros((*size, 3), np.uint8)
    frame[:] = (40, 140, 40)
    cv2.circle(frame, (round(centre[0] * 16), round(centre[1] * 16)), round(radius * 16),
               colour, -1, cv2.LINE_AA, 4)
    return frame


def test_a_ball_half_under_a_rod_is_fitted_through_its_felt_edge():
    # A grey rod hides the left 40 % of an orange ball: the visible part's centroid is
    # 2-3 px off, the circle through the edge against the felt is not.
    centre, radius = (40.3, 30.6), 8.0
    frame = _felt_with_ball((0, 140, 255), centre, radius)
    frame[:, 30:38] = (150, 150, 150)
    detector = BallDetector(DetectorConfig(), radius)
    found = detector.detect_in(frame, (0, 0, 80, 60), centre)
    assert found is not None
    assert math.hypot(found.u - centre[0], found.v - centre[1]) < 0.6
    assert found.edge_residual > 0  # it was fitted, not the centroid


def test_rods_are_cut_out_of_a_white_mask():
    # A white ball touching a long grey rod (as grey as the ball's shaded side): without the
    # rod cut the blob is the rod's length and no ball; with it the ball is found.
    centre, radius = (40.3, 30.6), 8.0
    frame = _felt_with_ball((235, 235, 235), centre, radius, size=(120, 80))
    frame[:, 48:55] = (170, 170, 170)
    white = {'ball_hsv_low': (0, 0, 100), 'ball_hsv_high': (180, 55, 255)}
    plain = BallDetector(DetectorConfig(**white), radius)
    assert plain.detect(frame) is None
    cut = BallDetector(DetectorConfig(**white, rod_run_diameters=1.5), radius)
    cut.set_field_mask(np.full(frame.shape[:2], 255, np.uint8), math.pi / 2)
    found = cut.detect(frame)
    assert found is not None and math.hypot(found.u - centre[0], found.v - centre[1]) < 1.0


def test_nothing_is_found_off_the_field_mask():
    frame = _felt_with_ball((0, 140, 255))
    detector = BallDetector(DetectorConfig(), 8.0)
    assert detector.detect(frame) is not None
    field = np.full(frame.shape[:2], 255, np.uint8)
    field[:, 25:] = 0  # the ball lies outside
    detector.set_field_mask(field)
    assert detector.detect(frame) is None


def _notched_ball(radius: float, spot: float, offset: float, angle: float = 0.6,
                  centre=(80.3, 60.6), size=(120, 160)) -> np.ndarray:
    """An orange ball on felt whose specular highlight (a pale disc `spot` radii wide,
    `offset` radii from the centre towards `angle`) opens a notch into its outline."""
    def disc(canvas, at, r, colour):
        cv2.circle(canvas, (round(at[0] * 16), round(at[1] * 16)), round(r * 16), colour, -1,
                   cv2.LINE_AA, 4)

    ball = np.zeros((*size, 3), np.uint8)
    ball[:] = (40, 140, 40)
    disc(ball, centre, radius, (0, 140, 255))
    disc(ball, (centre[0] + offset * radius * math.cos(angle),
                centre[1] + offset * radius * math.sin(angle)), spot * radius, (235, 240, 250))
    inside = np.zeros(size, np.uint8)
    disc(inside, centre, radius, 255)  # the highlight is on the ball, never on the felt
    felt = np.full_like(ball, (40, 140, 40))
    return np.where(inside[..., None] > 127, ball, felt)


@pytest.mark.parametrize('radius', [8.0, 16.6])  # 640 x 360 and 1280 x 720 (coarse by 2, 4)
@pytest.mark.parametrize(('spot', 'offset'), [(0.4, 0.75), (0.5, 0.7), (0.6, 0.6)])
def test_a_ball_whose_highlight_opens_onto_its_outline_is_found(radius, spot, offset):
    # The notch makes the outline far less round (4 pi A / P^2 0.54-0.68) and, in the
    # reduced whole-image search, thinner than a 5 px opening; the convex hull is round.
    centre = (80.3, 60.6)
    frame = _notched_ball(radius, spot, offset, centre=centre)
    detector = BallDetector(DetectorConfig(), radius)
    found = detector.detect(frame)
    assert found is not None
    assert math.hypot(found.u - centre[0], found.v - centre[1]) < 0.2 * radius
    assert found.circularity > 0.85  # the hull's


def test_crescents_and_bent_edges_are_no_ball():
    # Solidity: a ring's arc and an L of two fringes have round hulls, little area (the
    # outline's own circularity, measured before, is far lower still).
    detector = BallDetector(DetectorConfig(open_kernel_px=0), 8.0)
    for draw in (lambda f: cv2.ellipse(f, (50, 50), (12, 12), 0, 0, 270, (0, 140, 255), 2),
                 lambda f: cv2.polylines(f, [np.array([(90, 30), (90, 48), (108, 48)])],
                                         False, (0, 140, 255), 3)):
        frame = np.full((100, 140, 3), (40, 140, 40), np.uint8)
        draw(frame)
        assert detector.detect(frame) is None


# Red players, BGR: the footage generator's red, the synthetic camera's crimson, a red under a
# warm lamp (hue 4), and two as red-orange (hue 6, 7) as the orange band's old low end.
RED_PLAYERS = {
    'footage red': (46, 50, 176),
    'crimson': (90, 30, 200),
    'warm red': (40, 60, 200),
    'hue 6': (30, 68, 215),
    'red-orange': (35, 75, 210),
}


@pytest.mark.parametrize('red', RED_PLAYERS)
@pytest.mark.parametrize('blur', [0.0, 1.5, 4.0])
def test_red_feet_next_to_the_felt_are_no_ball(red, blur):
    # Feet seen from above (20 x 25 mm at 1280 x 720's ~950 px/m), sharp or defocused, JPEG:
    # red blurred into green is orange, so a foot's edge is a ring of ball colour around
    # red (max_foreign), and a red-orange foot is a rectangle (max_corner_fill).
    radius = 16.6
    frame = np.full((180, 240, 3), (50, 122, 44), np.uint8)
    for u, v in ((60, 60), (150, 100)):
        cv2.rectangle(frame, (u, v), (u + 19, v + 24), RED_PLAYERS[red], -1)
    if blur:
        frame = cv2.GaussianBlur(frame, (0, 0), blur)
    frame = cv2.imdecode(cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, 70])[1], 1)
    detector = BallDetector(DetectorConfig(), radius)
    assert detector.detect(frame) is None
    assert detector.detect_in(frame, (40, 40, 100, 110), (70, 72)) is None
    # A ball beside them is found, and nothing else.
    centre = (200.3, 40.6)
    cv2.circle(frame, (round(centre[0] * 16), round(centre[1] * 16)), round(radius * 16),
               (0, 140, 255), -1, cv2.LINE_AA, 4)
    found = detector.detect(frame)
    assert found is not None and math.hypot(found.u - centre[0], found.v - centre[1]) < 1.0
