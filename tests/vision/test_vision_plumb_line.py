"""The lens from the field's straight features (foosball_vision.plumb_line): footage filmed
through a known barrel lens (k1 -0.06, -0.15, -0.25) is undistorted as the true lens does it
(compared on mapped field points, not on k1: k1 and the focal length trade off), the table
positions through it agree with the truth, and the wide lens' exact corners pass the
self-check with the estimated lens where they fail without. `foosball calibrate --lens
plumb-line` stores the lens."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from foosball_core.calibration import Calibration, LensDistortion, field_corners
from foosball_core.table import Table, load_table
from foosball_evaluation.footage import FootageConfig, render_footage
from foosball_vision.calibration_check import check_calibration
from foosball_vision.plumb_line import (
    K1_BOUNDS,
    PlumbLineEstimate,
    estimate_lens,
    fit_radial,
    lens_of,
)

# name: (view, size, px the undistorted field points may differ from the true lens', mm of
# table position error at most)
LENSES = {
    'mild (k1 -0.06)': ({'k1': -0.06, 'k2': 0.0}, (640, 360), 1.5, 1.5),
    'medium (k1 -0.15)': ({'k1': -0.15, 'k2': 0.02, 'camera_height': 0.9}, (640, 360),
                          2.0, 1.5),
    'wide (k1 -0.25)': ({'k1': -0.25, 'k2': 0.05, 'camera_height': 0.7}, (1280, 720),
                        3.0, 2.5),
}


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def field_points(table: Table) -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(0, table.field.length, 13),
                         np.linspace(0, table.field.width, 9))
    return np.stack((xs.ravel(), ys.ravel()), axis=1)


def filmed(table: Table, view: dict, size: tuple[int, int]):
    footage = render_footage(table, FootageConfig(width=size[0], height=size[1], **view),
                             seconds=0.02, seed=3)
    frame, _ = next(iter(footage))
    return frame, footage


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(LENSES))
def test_the_lens_is_recovered_from_one_frame(table, name):
    view, size, pixel_tolerance, mm_tolerance = LENSES[name]
    frame, footage = filmed(table, view, size)
    truth = footage.calibration(lens=True)
    true_lens = truth.lens
    estimate = estimate_lens(frame, footage.corners_px, table)
    assert estimate.rms_after_px < estimate.rms_before_px
    seen = truth.table_to_pixel(field_points(table))
    difference = np.linalg.norm(estimate.lens.undistort(seen) - true_lens.undistort(seen),
                                axis=1)
    assert difference.max() < pixel_tolerance, difference.max()
    width, height = size
    fitted = Calibration.from_correspondences(field_corners(table), footage.corners_px, width,
                                              height, truth.field_size, estimate.lens)
    without = Calibration.from_correspondences(field_corners(table), footage.corners_px,
                                               width, height, truth.field_size)
    points = field_points(table)
    error_mm = np.linalg.norm(fitted.pixel_to_table(seen) - points, axis=1) * 1000
    without_mm = np.linalg.norm(without.pixel_to_table(seen) - points, axis=1) * 1000
    assert error_mm.max() < mm_tolerance
    assert without_mm.max() > 3 * error_mm.max()


@pytest.mark.slow
def test_a_lens_free_camera_gets_no_distortion(table):
    frame, footage = filmed(table, {'k1': 0.0, 'k2': 0.0}, (640, 360))
    estimate = estimate_lens(frame, footage.corners_px, table)
    seen = footage.calibration().table_to_pixel(field_points(table))
    assert np.abs(estimate.lens.undistort(seen) - seen).max() < 0.5
    assert not estimate.significant


@pytest.mark.slow
def test_the_wide_lens_view_passes_the_check_with_the_estimated_lens(table):
    view, size, _, _ = LENSES['wide (k1 -0.25)']
    frame, footage = filmed(table, view, size)
    width, height = size
    plain = footage.calibration()
    assert not check_calibration(frame, plain, table).ok
    estimate = estimate_lens(frame, footage.corners_px, table)
    fitted = Calibration.from_correspondences(field_corners(table), footage.corners_px, width,
                                              height, plain.field_size, estimate.lens)
    check = check_calibration(frame, fitted, table)
    assert check.ok, check.problems


@pytest.mark.slow
def test_wrong_corners_give_no_lens(table):
    frame, _ = filmed(table, {'k1': -0.06, 'k2': 0.0}, (640, 360))
    strip = np.array([(300.0, 200.0), (310.0, 200.0), (310.0, 190.0), (300.0, 190.0)])
    with pytest.raises(ValueError):
        estimate_lens(frame, strip, table)


def test_a_fit_at_its_bound_is_no_estimate():
    """A k1 at either of K1_BOUNDS is where the fit stopped, not a lens (calibrate stores
    none); one inside them, from lines a known lens bent, is an estimate of that lens."""
    width, height = 640, 360

    def estimate(k1: float) -> PlumbLineEstimate:
        return PlumbLineEstimate(lens_of(k1, 0.0, width, height), 1.0, 0.5, 4, 120, False)

    assert estimate(K1_BOUNDS[0]).at_bound and estimate(K1_BOUNDS[1]).at_bound
    lens = lens_of(-0.15, 0.0, width, height)
    features = [lens.distort(np.stack((np.linspace(40, 600, 30), np.full(30, v)), axis=1))
                for v in (30.0, 330.0)]
    features += [lens.distort(np.stack((np.full(30, u), np.linspace(20, 340, 30)), axis=1))
                 for u in (40.0, 600.0)]
    (k1,), _ = fit_radial(features, width, height, with_k2=False)
    assert k1 == pytest.approx(-0.15, abs=0.01)
    assert not estimate(float(k1)).at_bound


@pytest.mark.slow
def test_calibrate_lens_plumb_line_stores_the_lens(table, tmp_path, capsys):
    import argparse

    import cv2

    from foosball_bringup import calibrate

    frame, footage = filmed(table, {'k1': -0.15, 'k2': 0.02, 'camera_height': 0.9},
                            (640, 360))
    picture = tmp_path / 'frame.png'
    cv2.imwrite(str(picture), frame)
    output = tmp_path / 'calibration.yaml'
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    corners = [f'{u:.3f},{v:.3f}' for u, v in footage.corners_px]
    args = parser.parse_args([str(picture), '--lens', 'plumb-line', '--corners', *corners,
                              '-o', str(output)])
    assert calibrate.run(args) == 0
    printed = capsys.readouterr().out
    assert 'lens (plumb-line): k1 ' in printed and 'px rms off their lines' in printed
    written = Calibration.load_yaml(output)
    assert isinstance(written.lens, LensDistortion)
    assert yaml.safe_load(output.read_text())['lens']['distortion_coefficients'][0] < 0
    seen = footage.calibration(lens=True).table_to_pixel(field_points(table))
    error = np.linalg.norm(written.pixel_to_table(seen) - field_points(table), axis=1)
    assert error.max() < 0.0015
    args = parser.parse_args([str(picture), '--lens', 'plumb-line', '--camera-info',
                              str(output), '-o', str(output)])
    assert calibrate.run(args) == 2
    assert 'not both' in capsys.readouterr().err
