"""The calibration self-check judged in the table frame (foosball_vision.calibration_check):
per kind of view (top-down, tilted, end-on, wide lens; 640x360 and 1280x720) the exact field
corners are accepted, and wrong ones (the strip between two rods, a rotated or mirrored
corner order, the field shifted by half a rod pitch) are refused. On the real Leonhart frames
and of DarwinsBuddy's table (a fixed camera straight above, wide lens; not committable: data/)
the hand-picked corners are accepted and the wrong ones refused when the footage is there
(on Leonhart's, the shifted field is not decided); so on StudentCV's table (a committed
picture)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from conftest import REPO_ROOT
from vision_support import LEONHART_FRAMES, LEONHART_HAND_CORNERS, camera

from foosball_core.calibration import Calibration, field_corners
from foosball_core.table import Table, load_table
from foosball_evaluation.footage import FootageConfig, render_footage
from foosball_sim.physics import TablePhysics
from foosball_vision.calibration_check import camera_nadir_x, check_calibration

# DarwinsBuddy/foosball-ai's goal5.mp4 where docs/vision.md ("Real footage") puts it.
GOAL5 = REPO_ROOT / 'data' / 'darwinsbuddy' / 'goal5.mp4'

VIEWS = {
    'tilted': {'tilt': 0.3, 'tilt_direction': 1.0},
    # Camera above one goal end looking along the table: x runs up the picture.
    'end-on': {'tilt': 0.45, 'tilt_direction': math.pi, 'yaw': math.pi / 2,
               'camera_height': 0.9},
    'wide lens': {'k1': -0.25, 'k2': 0.05, 'camera_height': 0.7},
}


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def with_corners(table: Table, corners: np.ndarray, width: int, height: int,
                 lens=None) -> Calibration:
    return Calibration.from_correspondences(field_corners(table), corners, width, height,
                                            (table.field.length, table.field.width), lens)


def wrong_calibrations(table: Table, right: Calibration) -> dict[str, Calibration]:
    """The mistakes the check must catch, all with the picture's size and lens."""
    corners = right.field_corners_px
    width = table.field.width
    shifted = right.table_to_pixel(np.add(field_corners(table), (table.rod_x_pitch / 2, 0.0)))
    strip = right.table_to_pixel(np.array([(0.09, 0.0), (0.21, 0.0), (0.21, width),
                                           (0.09, width)]))
    assert table.rod_x_first < 0.09 and table.rod_x_first + table.rod_x_pitch > 0.21
    return {name: with_corners(table, pixels, right.width, right.height, right.lens)
            for name, pixels in {'rotated': corners[[1, 2, 3, 0]],
                                 'mirrored': corners[[3, 2, 1, 0]],
                                 'half a rod pitch': shifted,
                                 'strip between two rods': strip}.items()}


def assert_right_and_wrong(table: Table, frame: np.ndarray, right: Calibration) -> None:
    check = check_calibration(frame, right, table)
    assert check.ok, check.problems
    assert len(check.rod_errors_mm) >= 0.75 * check.rods
    assert check.reprojection_error_mm < 0.06 * table.rod_x_pitch * 1000
    for name, wrong in wrong_calibrations(table, right).items():
        refused = check_calibration(frame, wrong, table)
        assert not refused.ok, f'{name} accepted: {refused.summary()}'


@pytest.mark.slow
@pytest.mark.parametrize(('width', 'height'), [(640, 360), (1280, 720)])
def test_top_down_synthetic_camera(table, width, height):
    cam = camera(table, width, height, noise=3.0)
    assert_right_and_wrong(table, cam.capture(TablePhysics(table)), cam.calibration)


@pytest.mark.slow
@pytest.mark.parametrize('view', sorted(VIEWS))
@pytest.mark.parametrize(('width', 'height'), [(640, 360), (1280, 720)])
def test_views_of_the_independent_camera(table, view, width, height):
    """Through the pinhole camera of the independent footage; the wide lens needs its lens
    in the calibration (without it the rods are curves, not lines)."""
    footage = render_footage(table, FootageConfig(width=width, height=height, **VIEWS[view]),
                             seconds=0.02, seed=3)
    frame, _ = next(iter(footage))
    lens = view == 'wide lens'
    assert_right_and_wrong(table, frame, footage.calibration(lens=lens))


@pytest.mark.slow
def test_the_nadir_from_the_homography_is_the_cameras(table):
    footage = render_footage(table, FootageConfig(**VIEWS['end-on']), seconds=0.02, seed=3)
    calibration = footage.calibration(lens=True)
    nadir = camera_nadir_x(calibration, calibration.width, calibration.height)
    assert nadir == pytest.approx(footage.camera.centre[0], abs=0.01)


def pinhole_calibration(table: Table, centre, target, focal: float = 5000.0,
                        size=(1920, 1080)) -> Calibration:
    """The calibration of an ideal camera at `centre` (table metres) looking at `target`."""
    forward = np.subtract(target, centre) / np.linalg.norm(np.subtract(target, centre))
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.array([right, down, forward])
    matrix = np.array([[focal, 0.0, (size[0] - 1) / 2], [0.0, focal, (size[1] - 1) / 2],
                       [0.0, 0.0, 1.0]])
    corners = field_corners(table)
    camera = (np.column_stack((corners, np.zeros(len(corners)))) - centre) @ rotation.T
    pixels = camera @ matrix.T
    return with_corners(table, pixels[:, :2] / pixels[:, 2:], *size)


def test_a_pose_beyond_the_searched_range_leaves_the_nadir_unknown(table):
    """A tournament camera's pose from the visible felt put it 4.4 m behind the table: a
    nadir past CAMERA_X_RANGE is not trusted (the rods are then fitted with it free)."""
    length, width = table.field.length, table.field.width
    middle = (length / 2, width / 2, 0.0)
    near = pinhole_calibration(table, (-0.3, width / 2, 1.5), middle, focal=1500.0)
    assert camera_nadir_x(near, near.width, near.height, length) == pytest.approx(-0.3,
                                                                                  abs=0.01)
    far = pinhole_calibration(table, (-4.4, width / 2, 3.1), middle)
    assert camera_nadir_x(far, far.width, far.height, length) is None


def test_the_rods_above_the_felt_are_found_where_the_camera_sees_them(table):
    """Seen from 0.9 m, a rod 8 cm up lies on the felt 9 % further from the nadir: the fitted
    elevation scale is that camera's H / (H - h)."""
    footage = render_footage(table, FootageConfig(**VIEWS['end-on']), seconds=0.02, seed=3)
    frame, _ = next(iter(footage))
    check = check_calibration(frame, footage.calibration(lens=True), table)
    height = footage.camera.centre[2]
    expected = height / (height - table.player.axis_height)
    assert check.elevation_scale == pytest.approx(expected, abs=0.02)


@pytest.mark.skipif(not LEONHART_FRAMES.is_dir(), reason='real Leonhart footage not on this '
                    'machine (/work/data/kickertech: public but not committable)')
@pytest.mark.parametrize('number', sorted(LEONHART_HAND_CORNERS))
def test_hand_corners_of_the_real_leonhart_table(table, number):
    """Each camera position's hand corners pass; rotated, mirrored and the strip between two
    rods are refused."""
    frame = cv2.imread(str(LEONHART_FRAMES / f'{number}.jpg'))
    height, width = frame.shape[:2]
    right = with_corners(table, np.array(LEONHART_HAND_CORNERS[number], float), width, height)
    check = check_calibration(frame, right, table)
    assert check.ok, check.problems
    for name, wrong in wrong_calibrations(table, right).items():
        if name == 'half a rod pitch':
            continue  # this picture gives no camera pose (see the report): not decided here
        assert not check_calibration(frame, wrong, table).ok, name


@pytest.mark.skipif(not GOAL5.is_file(), reason='DarwinsBuddy goal5.mp4 not on this machine '
                    '(public but not committable: docs/vision.md says how to fetch it)')
def test_hand_corners_of_the_real_darwinsbuddy_table(table):
    """The shipped calibration of goal5.mp4 (hand corners, no lens, though the wide lens bows
    the walls) passes; rotated, mirrored, the strip between two rods and the field shifted by
    half a rod pitch are refused. White lines cross this field (five more lines in the rod
    profile than rods) and the low camera spreads the rods by parallax (elevation 1.1), so
    the shift is refused only by the camera's place: straight above the picture's centre."""
    capture = cv2.VideoCapture(str(GOAL5))
    ok, frame = capture.read()
    capture.release()
    assert ok
    right = Calibration.load_yaml(REPO_ROOT / 'config' / 'footage' / 'darwinsbuddy_goal5.yaml')
    check = check_calibration(frame, right, table)
    assert check.ok, check.problems
    for name, wrong in wrong_calibrations(table, right).items():
        assert not check_calibration(frame, wrong, table).ok, name


def tablesoccercv() -> tuple[np.ndarray, Calibration]:
    """StudentCV's picture (committed: tests/third_party/README.md) and its hand calibration."""
    frame = cv2.imread(str(REPO_ROOT / 'tests' / 'third_party' / 'tablesoccercv'
                           / 'BallCalibration_noBall.jpg'))
    return frame, Calibration.load_yaml(REPO_ROOT / 'config' / 'footage' / 'tablesoccercv.yaml')


def test_hand_corners_of_the_real_tablesoccercv_table(table):
    """StudentCV's table: the hand corners of config/footage/tablesoccercv.yaml pass, every
    rod found; rotated, mirrored, the strip between two rods and the field shifted by half or
    a quarter of a rod pitch are refused. The wall faces share the felt's colour, so no edge
    is judged (0 of 4, right or shifted): the rods and the camera's place decide."""
    frame, right = tablesoccercv()
    check = check_calibration(frame, right, table)
    assert check.ok, check.problems
    assert len(check.rod_errors_mm) == check.rods
    wrong = wrong_calibrations(table, right)
    wrong['a quarter rod pitch'] = with_corners(
        table, right.table_to_pixel(np.add(field_corners(table), (table.rod_x_pitch / 4, 0.0))),
        right.width, right.height)
    for name, calibration in wrong.items():
        refused = check_calibration(frame, calibration, table)
        assert not refused.ok, f'{name} accepted: {refused.summary()}'


def test_a_camera_looking_straight_down_is_above_the_picture_s_centre(table):
    """StudentCV's homography changes depth by 1 % over the field and no focal length makes
    it a rotation (its picture, 1835 x 1064, is likely cropped): the camera is taken to look
    straight down at the picture's centre, so the nadir is that point's table x, not
    unknown. With the nadir free, a rod fit far off the table's centre took in the field
    shifted by half a rod pitch (7 of 8 rods)."""
    frame, calibration = tablesoccercv()
    height, width = frame.shape[:2]
    centre = calibration.pixel_to_table(np.array([[(width - 1) / 2, (height - 1) / 2]]))[0]
    nadir = camera_nadir_x(calibration, width, height, table.field.length)
    assert nadir == pytest.approx(centre[0], abs=0.01)
    assert 0.4 * table.field.length < nadir < 0.6 * table.field.length
