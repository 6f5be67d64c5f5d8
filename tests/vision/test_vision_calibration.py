"""Table calibration: round trips table -> pixel -> table, the corner detection of
`foosball calibrate` on synthetic frames, and the command itself."""

from __future__ import annotations

import argparse
import math

import cv2
import numpy as np
import pytest
from conftest import REPO_ROOT
from vision_support import LEONHART_FRAMES, camera, field_grid, lift_all_rods, spoiled_corner

from foosball_bringup import calibrate
from foosball_core.calibration import Calibration, field_corners
from foosball_core.table import Table, load_table
from foosball_evaluation.footage import FootageConfig, render_footage
from foosball_sim.camera import orthographic_calibration
from foosball_sim.physics import TablePhysics
from foosball_vision.field_corners import (
    SYNTHETIC_EDGE_OFFSET_PX,
    FieldNotFoundError,
    detect_field_corners,
    find_field_quadrilateral,
    order_corners,
)
from foosball_vision.tracking import load_calibration, scale_calibration

MM = 1e-3


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def round_trip_error(table: Table, to_pixel: Calibration, to_table: Calibration) -> np.ndarray:
    """Metres between field points and their image through one calibration mapped back to
    the table through another."""
    points = field_grid(table, 25, 15)
    return np.linalg.norm(to_table.pixel_to_table(to_pixel.table_to_pixel(points)) - points,
                          axis=1)


def calibration_from_frame(table: Table, frame: np.ndarray, offset: float) -> Calibration:
    corners = detect_field_corners(frame, edge_offset_px=offset)
    height, width = frame.shape[:2]
    return Calibration.from_correspondences(field_corners(table), corners, width, height,
                                            (table.field.length, table.field.width))


def test_configured_calibration_round_trip(table):
    calibration = load_calibration()  # config/camera_calibration.yaml
    assert round_trip_error(table, calibration, calibration).max() < 1e-9
    assert round_trip_error(table, calibration, camera(table).calibration).max() < 1e-9


@pytest.mark.parametrize(('width', 'height', 'margin', 'noise'), [
    (640, 360, 12, 0.0), (640, 360, 12, 4.0), (640, 360, 17, 2.0), (1280, 720, 24, 3.0),
    (800, 600, 20, 0.0)])
def test_detected_corners_give_the_synthetic_cameras_calibration(table, width, height, margin,
                                                                 noise):
    cam = camera(table, width, height, noise=noise, margin_px=margin, seed=5)
    physics = TablePhysics(table)  # feet down, ball at the centre
    detected = calibration_from_frame(table, cam.capture(physics), SYNTHETIC_EDGE_OFFSET_PX)
    assert round_trip_error(table, detected, detected).max() < 1e-9
    assert round_trip_error(table, cam.calibration, detected).max() < 1 * MM
    np.testing.assert_allclose(detected.field_corners_px, cam.calibration.field_corners_px,
                               atol=0.35)


def test_detection_on_a_tilted_view(table):
    """A camera that is not straight above the table: the synthetic frame warped by a
    perspective homography (corners moved by up to 15 px)."""
    cam = camera(table, noise=2.0)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    frame = cam.capture(physics)
    source = cam.calibration.field_corners_px.astype(np.float32)
    target = source + np.array([(9, -4), (-15, 6), (-6, 12), (12, 3)], np.float32)
    warp = cv2.getPerspectiveTransform(source, target)
    tilted = cv2.warpPerspective(frame, warp, (640, 360), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REPLICATE)
    truth = Calibration(warp @ cam.calibration.homography, 640, 360, (1.2, 0.68))
    detected = calibration_from_frame(table, tilted, SYNTHETIC_EDGE_OFFSET_PX)
    assert round_trip_error(table, truth, detected).max() < 1 * MM


def test_rough_quadrilateral_and_corner_order(table):
    cam = camera(table)
    rough = find_field_quadrilateral(cam.capture(TablePhysics(table)))
    np.testing.assert_allclose(rough, cam.calibration.field_corners_px, atol=1.5)
    shuffled = rough[[2, 0, 3, 1]]
    np.testing.assert_array_equal(order_corners(shuffled), rough)


def test_no_field_is_an_error():
    grey = np.full((360, 640, 3), 90, np.uint8)
    with pytest.raises(FieldNotFoundError):
        detect_field_corners(grey)


def test_scaled_calibration_is_the_same_camera_at_another_size(table):
    small = orthographic_calibration(table, 640, 360, 12)
    large = orthographic_calibration(table, 1280, 720, 24)
    np.testing.assert_allclose(scale_calibration(small, 1280, 720).homography,
                               large.homography, atol=1e-9)
    assert scale_calibration(small, 640, 360) is small


# --- foosball calibrate -----------------------------------------------------------------------


def run_calibrate(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    return calibrate.run(parser.parse_args(list(argv)))


def test_calibrate_synthetic_writes_the_camera_calibration(table, tmp_path, capsys):
    output = tmp_path / 'calibration.yaml'
    assert run_calibrate('--synthetic', '-o', str(output)) == 0
    assert 'wrote' in capsys.readouterr().out
    written = Calibration.load_yaml(output)
    assert (written.width, written.height) == (640, 360)
    assert round_trip_error(table, camera(table).calibration, written).max() < 1 * MM
    assert 'foosball calibrate' in output.read_text().splitlines()[0]


@pytest.mark.slow
def test_calibrate_warns_where_the_check_cannot_refuse_a_shifted_field(table, tmp_path,
                                                                       capsys):
    """The independent footage's end-on view stretched 1.6 times across (non-square pixels:
    no focal length fits) gives no camera pose: its corners are accepted, with a warning
    that a field shifted along the table would pass too. StudentCV's straight-down picture
    (its camera above the picture's centre) gets no warning."""
    footage = render_footage(table, FootageConfig(tilt=0.45, tilt_direction=math.pi,
                                                  yaw=math.pi / 2, camera_height=0.9),
                             seconds=0.02, seed=3)
    frame, _ = next(iter(footage))
    height, width = frame.shape[:2]
    picture = tmp_path / 'stretched.png'
    cv2.imwrite(str(picture), cv2.resize(frame, (round(1.6 * width), height)))
    corners = footage.calibration().field_corners_px * (1.6, 1.0)
    output = tmp_path / 'stretched.yaml'
    assert run_calibrate(str(picture), '--corners', *(f'{u},{v}' for u, v in corners),
                         '-o', str(output)) == 0
    assert 'shifted along the table' in capsys.readouterr().out
    hand = Calibration.load_yaml(REPO_ROOT / 'config' / 'footage' / 'tablesoccercv.yaml')
    straight_down = REPO_ROOT / 'tests' / 'third_party' / 'tablesoccercv' / \
        'BallCalibration_noBall.jpg'
    assert run_calibrate(str(straight_down), '--corners',
                         *(f'{u},{v}' for u, v in hand.field_corners_px),
                         '-o', str(tmp_path / 'tablesoccercv.yaml')) == 0
    out = capsys.readouterr().out
    assert 'wrote' in out and 'shifted along the table' not in out


def test_calibrate_says_which_felt_model_found_the_field(tmp_path, capsys):
    """StudentCV's picture (committed), found by the second felt model: written without
    --force, within 5 px of the hand corners, and the output names the model."""
    picture = REPO_ROOT / 'tests' / 'third_party' / 'tablesoccercv' / 'BallCalibration_noBall.jpg'
    output = tmp_path / 'tablesoccercv.yaml'
    assert run_calibrate(str(picture), '-o', str(output)) == 0
    assert 'felt model: colour and lightness' in capsys.readouterr().out
    hand = Calibration.load_yaml(REPO_ROOT / 'config' / 'footage' / 'tablesoccercv.yaml')
    written = Calibration.load_yaml(output)
    error = np.linalg.norm(np.subtract(written.field_corners_px, hand.field_corners_px), axis=1)
    assert error.max() < 5.0


def test_no_lens_is_invented_for_a_real_camera_without_visible_distortion(tmp_path, capsys):
    """StudentCV's camera (straight above, its walls and lines straight to the eye): the
    plumb-line estimate straightens them by under MIN_GAIN, so no lens is stored."""
    picture = REPO_ROOT / 'tests' / 'third_party' / 'tablesoccercv' / 'BallCalibration_noBall.jpg'
    output = tmp_path / 'tablesoccercv.yaml'
    assert run_calibrate(str(picture), '--lens', 'plumb-line', '-o', str(output)) == 0
    assert 'no measurable distortion' in capsys.readouterr().out
    assert Calibration.load_yaml(output).lens is None


@pytest.mark.skipif(not (LEONHART_FRAMES / '386.jpg').is_file(),
                    reason='real Leonhart footage not on this machine (/work/data/kickertech)')
def test_calibrate_refuses_a_fallback_field_with_rods_missing(tmp_path, capsys):
    """Leonhart frame 386: the colour model finds no field; the second felt model's passes
    the check's minimum (6 of 8 rods) but not a fallback's, so nothing is written."""
    output = tmp_path / 'refused.yaml'
    assert run_calibrate(str(LEONHART_FRAMES / '386.jpg'), '--home-end', 'bottom',
                         '-o', str(output)) == 2
    assert 'a fallback needs' in capsys.readouterr().err
    assert not output.exists()


def test_calibrate_an_image_file(table, tmp_path):
    cam = camera(table, noise=3.0)
    image = tmp_path / 'table.png'
    cv2.imwrite(str(image), cam.capture(TablePhysics(table)))
    truth = cam.calibration

    detected = tmp_path / 'detected.yaml'
    assert run_calibrate(str(image), '--edge-offset', str(SYNTHETIC_EDGE_OFFSET_PX),
                         '-o', str(detected), '--debug-image', str(tmp_path / 'debug.png')) == 0
    assert round_trip_error(table, truth, Calibration.load_yaml(detected)).max() < 1 * MM
    assert cv2.imread(str(tmp_path / 'debug.png')) is not None

    given = tmp_path / 'given.yaml'
    corners = [f'{u},{v}' for u, v in truth.field_corners_px]
    assert run_calibrate(str(image), '--corners', *corners, '-o', str(given)) == 0
    assert round_trip_error(table, truth, Calibration.load_yaml(given)).max() < 1e-6

    refined = tmp_path / 'refined.yaml'
    shifted = truth.field_corners_px + np.array((1.0, -1.0))
    rough = [f'{round(u)},{round(v)}' for u, v in shifted]
    assert run_calibrate(str(image), '--corners', *rough, '--refine', '--edge-offset',
                         str(SYNTHETIC_EDGE_OFFSET_PX), '-o', str(refined)) == 0
    assert round_trip_error(table, truth, Calibration.load_yaml(refined)).max() < 1 * MM


def test_calibrate_a_directory_of_frames_takes_the_median(table, tmp_path, capsys):
    cam = camera(table, noise=3.0)
    clean = cam.capture(TablePhysics(table))
    truth = cam.calibration
    clip = tmp_path / 'clip'
    clip.mkdir()
    for number, frame in enumerate((clean, spoiled_corner(clean, truth.field_corners_px, 1),
                                    clean)):
        cv2.imwrite(str(clip / f'{number}.png'), frame)
    output = tmp_path / 'calibration.yaml'
    assert run_calibrate(str(clip), '--edge-offset', str(SYNTHETIC_EDGE_OFFSET_PX),
                         '-o', str(output)) == 0
    assert 'frames: ' in capsys.readouterr().out
    assert round_trip_error(table, truth, Calibration.load_yaml(output)).max() < 1 * MM
    assert run_calibrate(str(clip), '--frames', '0', '-o', str(output)) == 2


def test_calibrate_reports_bad_input(tmp_path, capsys):
    output = tmp_path / 'never.yaml'
    assert run_calibrate(str(tmp_path / 'missing.png'), '-o', str(output)) == 2
    assert 'cannot read' in capsys.readouterr().err
    blank = tmp_path / 'blank.png'
    cv2.imwrite(str(blank), np.full((360, 640, 3), 90, np.uint8))
    assert run_calibrate(str(blank), '-o', str(output)) == 2
    assert '--corners' in capsys.readouterr().err
    assert run_calibrate(str(blank), '--corners', '1,2', '3,4', '5', '7,8', '-o',
                         str(output)) == 2
    assert 'U,V' in capsys.readouterr().err
    assert run_calibrate('-o', str(output)) == 2
    assert not output.exists()


def test_calibrate_and_bench_tracker_are_foosball_commands():
    from foosball_bringup import bench
    from foosball_bringup.cli import COMMANDS

    assert COMMANDS['calibrate'][0] == 'foosball_bringup.calibrate'
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(['tracker', '--seconds', '2'])
    assert args.bench is bench.bench_tracker and args.seconds == 2.0


# --- the calibration checks itself -------------------------------------------------------------


def strip_frame(table, cam) -> np.ndarray:
    """A frame in which the only felt-green region is the strip between the first two rods: a
    quadrilateral that a corner finder takes for the field, though it is not."""
    frame = cam.capture(TablePhysics(table))
    strip = cam.calibration.table_to_pixel(np.array(
        [(0.09, 0.02), (0.21, 0.02), (0.21, table.field.width - 0.02),
         (0.09, table.field.width - 0.02)]))
    keep = np.zeros(frame.shape[:2], np.uint8)
    cv2.fillConvexPoly(keep, np.rint(strip).astype(np.int32), 255)
    frame[keep == 0] = (90, 90, 90)
    return frame


def test_the_check_measures_the_reprojection_error_and_refuses_a_wrong_field(table):
    from foosball_core.calibration import field_corners
    from foosball_vision.calibration_check import check_calibration

    cam = camera(table, noise=3.0)
    frame = cam.capture(TablePhysics(table))
    right = check_calibration(frame, cam.calibration, table)
    assert right.ok, right.problems
    assert len(right.rod_errors_mm) == right.rods and right.reprojection_error_mm < 1.0
    size = (table.field.length, table.field.width)
    strip = cam.calibration.table_to_pixel(np.array(
        [(0.09, 0.0), (0.21, 0.0), (0.21, table.field.width), (0.09, table.field.width)]))
    wrong = Calibration.from_correspondences(field_corners(table), strip, 640, 360, size)
    check = check_calibration(frame, wrong, table)
    assert not check.ok and len(check.rod_errors_mm) < check.rods / 2
    assert any('rods are lines' in problem for problem in check.problems)


@pytest.mark.slow
def test_automatic_calibration_refuses_a_field_that_is_not_the_table(table, tmp_path, capsys):
    cam = camera(table, noise=3.0)
    image = tmp_path / 'strip.png'
    cv2.imwrite(str(image), strip_frame(table, cam))
    output = tmp_path / 'calibration.yaml'
    debug = tmp_path / 'debug.png'
    assert run_calibrate(str(image), '-o', str(output), '--debug-image', str(debug)) == 2
    error = capsys.readouterr().err
    assert 'do not fit the table' in error and 'rods are lines' in error, error
    assert '--corners' in error and not output.exists()
    assert cv2.imread(str(debug)) is not None  # the fitted field, to see what went wrong
    assert run_calibrate(str(image), '-o', str(output), '--force') == 0
    assert output.exists() and 'written anyway' in capsys.readouterr().out
    # Where the field is visible, the automatic mode finds it and the check passes.
    good = tmp_path / 'table.png'
    cv2.imwrite(str(good), cam.capture(TablePhysics(table)))
    assert run_calibrate(str(good), '--edge-offset', str(SYNTHETIC_EDGE_OFFSET_PX),
                         '-o', str(output)) == 0
    rods = len({float(x) for x in np.asarray(table.rod_x_table).ravel()})
    assert f'rod lines found {rods} of {rods}' in capsys.readouterr().out
