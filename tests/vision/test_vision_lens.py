"""A real lens: `foosball calibrate --intrinsics` recovers a known lens from checkerboard
pictures rendered through it (ray by ray, not by the code under test), writes it as ROS
camera_info YAML, and a calibration that carries the lens maps pixels of the distorted picture
to the table exactly."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest
import yaml

from foosball_bringup import calibrate
from foosball_core.calibration import Calibration, LensDistortion, field_corners, load_camera_info
from foosball_core.table import load_table
from foosball_vision.tracking import BallTracker, scale_calibration

WIDTH, HEIGHT = 640, 360
TRUE_LENS = LensDistortion(np.array([[520.0, 0.0, 326.0], [0.0, 522.0, 178.0], [0, 0, 1]]),
                           (-0.28, 0.09, 0.0008, -0.0006, 0.0))
COLS, ROWS, SQUARE = 9, 6, 0.03


def render_board(rvec, tvec, supersample: int = 3) -> np.ndarray:
    """The checkerboard seen through TRUE_LENS: every (supersampled) pixel's ray, undistorted
    with OpenCV, is intersected with the board's plane and coloured by its square."""
    k = TRUE_LENS.camera_matrix
    us, vs = np.meshgrid((np.arange(WIDTH * supersample) + 0.5) / supersample - 0.5,
                         (np.arange(HEIGHT * supersample) + 0.5) / supersample - 0.5)
    pixels = np.stack((us.ravel(), vs.ravel()), axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels, k, np.array(TRUE_LENS.coefficients)).reshape(-1, 2)
    rotation, _ = cv2.Rodrigues(np.asarray(rvec, float))
    plane = np.column_stack((rotation[:, 0], rotation[:, 1], np.asarray(tvec, float)))
    board = np.c_[rays, np.ones(len(rays))] @ np.linalg.inv(plane).T
    x, y = board[:, 0] / board[:, 2], board[:, 1] / board[:, 2]
    # Squares from (-1, -1) to (COLS, ROWS) in units of SQUARE: COLS x ROWS inner corners.
    i, j = np.floor(x / SQUARE), np.floor(y / SQUARE)
    on_board = (i >= -1) & (i <= COLS - 1) & (j >= -1) & (j <= ROWS - 1) & (board[:, 2] > 0)
    value = np.where(on_board & ((i + j) % 2 == 0), 20.0, 235.0)
    image = value.reshape(HEIGHT * supersample, WIDTH * supersample).astype(np.float32)
    image = cv2.resize(image, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(np.clip(image, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def poses():
    rng = np.random.default_rng(7)
    centre = np.array([(COLS - 1) * SQUARE / 2, (ROWS - 1) * SQUARE / 2, 0.0])
    for _ in range(16):
        rvec = rng.uniform(-0.45, 0.45, 3) * (1, 1, 0.3)
        rotation, _ = cv2.Rodrigues(rvec)
        offset = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1),
                           rng.uniform(0.42, 0.6)])
        yield rvec, offset - rotation @ centre


def run_calibrate(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    return calibrate.run(parser.parse_args(list(argv)))


@pytest.mark.slow
def test_intrinsics_from_checkerboards_recover_the_lens(tmp_path, capsys):
    paths = []
    for index, (rvec, tvec) in enumerate(poses()):
        path = tmp_path / f'board{index:02d}.png'
        cv2.imwrite(str(path), render_board(rvec, tvec))
        paths.append(str(path))
    blank = tmp_path / 'blank.png'
    cv2.imwrite(str(blank), np.full((HEIGHT, WIDTH, 3), 128, np.uint8))
    output = tmp_path / 'camera_info.yaml'
    assert run_calibrate('--intrinsics', *paths, str(blank), '--board', f'{COLS}x{ROWS}',
                         '--square', str(SQUARE), '-o', str(output)) == 0
    out = capsys.readouterr().out
    assert f'skipped {blank}' in out and 'RMS reprojection error' in out
    # The standard camera_info layout, readable without the project.
    info = yaml.safe_load(output.read_text())
    assert (info['image_width'], info['image_height']) == (WIDTH, HEIGHT)
    assert info['distortion_model'] == 'plumb_bob'
    assert len(info['camera_matrix']['data']) == 9 and info['camera_matrix']['rows'] == 3
    assert len(info['projection_matrix']['data']) == 12
    lens, _, _ = load_camera_info(output)
    # What matters is where the lens puts pixels: compare undistortion over the part of the
    # image the boards covered (beyond it a fit extrapolates).
    covered = np.zeros((HEIGHT, WIDTH), np.uint8)
    board = np.array([(x, y, 0.0) for x in (-SQUARE, COLS * SQUARE)
                      for y in (-SQUARE, ROWS * SQUARE)])
    for rvec, tvec in poses():
        seen, _ = cv2.projectPoints(board, rvec, tvec, TRUE_LENS.camera_matrix,
                                    np.array(TRUE_LENS.coefficients))
        cv2.fillConvexPoly(covered, cv2.convexHull(seen.reshape(-1, 2).astype(np.int32)), 1)
    grid = np.stack(np.meshgrid(np.arange(10, WIDTH, 20), np.arange(10, HEIGHT, 20)),
                    axis=-1).reshape(-1, 2)
    grid = grid[covered[grid[:, 1], grid[:, 0]] == 1].astype(float)
    assert len(grid) > 300
    error = np.linalg.norm(lens.undistort(grid) - TRUE_LENS.undistort(grid), axis=1)
    assert error.max() < 0.5, error.max()
    # Without a lens model the same pixels are off by many pixels at the edges.
    assert np.linalg.norm(grid - TRUE_LENS.undistort(grid), axis=1).max() > 10


def test_too_few_checkerboards_are_refused(tmp_path, capsys):
    blank = tmp_path / 'blank.png'
    cv2.imwrite(str(blank), np.full((HEIGHT, WIDTH, 3), 128, np.uint8))
    assert run_calibrate('--intrinsics', str(blank), '-o', str(tmp_path / 'x.yaml')) == 2
    assert 'at least 3' in capsys.readouterr().err
    assert not (tmp_path / 'x.yaml').exists()


def test_a_calibration_with_a_lens_maps_distorted_pixels_to_the_table(tmp_path):
    table = load_table()
    corners_ideal = np.array([(40.0, 330.0), (600.0, 334.0), (596.0, 28.0), (44.0, 24.0)])
    corners_real = TRUE_LENS.distort(corners_ideal)
    size = (table.field.length, table.field.width)
    calibration = Calibration.from_correspondences(field_corners(table), corners_real, WIDTH,
                                                   HEIGHT, size, TRUE_LENS)
    np.testing.assert_allclose(calibration.field_corners_px, corners_real, atol=1e-6)
    points = np.array([(0.1, 0.1), (0.6, 0.34), (1.15, 0.6), (0.3, 0.65)])
    np.testing.assert_allclose(calibration.pixel_to_table(calibration.table_to_pixel(points)),
                               points, atol=1e-9)
    # The file keeps the lens; the tracker uses it, also scaled to another image size.
    path = calibration.save_yaml(tmp_path / 'calibration.yaml')
    loaded = Calibration.load_yaml(path)
    np.testing.assert_allclose(loaded.table_to_pixel(points), calibration.table_to_pixel(points))
    for scaled in (loaded, scale_calibration(loaded, 1280, 720)):
        tracker = BallTracker(scaled, table=table)
        for x, y in points:
            u, v = scaled.table_to_pixel((x, y))
            assert np.allclose(tracker.to_table(u, v), (x, y), atol=1e-9)
            assert np.allclose(tracker.to_pixel(x, y), (u, v), atol=1e-6)
    lens_free = Calibration(calibration.homography, WIDTH, HEIGHT, size)
    off = np.linalg.norm(lens_free.pixel_to_table(calibration.table_to_pixel(points)) - points,
                         axis=1)
    assert off.max() > 0.005  # ignoring the lens would cost millimetres
