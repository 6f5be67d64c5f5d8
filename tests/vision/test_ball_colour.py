"""The ball's look from a clip (foosball_vision.ball_colour, `foosball calibrate --ball`): on
generated clips of the synthetic camera and the independent footage (orange, white and red
balls) the fitted band holds the ball's true colour and keeps the felt out, and the colour
detector with it finds the ball; a clip may be a directory of frames or a video, and one
frame with a clicked ball pixel will do."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from vision_support import camera

from foosball_bringup import calibrate
from foosball_core.table import Table, load_table
from foosball_evaluation.footage import FootageConfig, render_footage, simulate_game
from foosball_sim.physics import TablePhysics
from foosball_vision.ball_colour import (
    ClipError,
    ColourBand,
    _spread,
    background,
    fit_band,
    learn_ball_look,
    read_clip,
)
from foosball_vision.detector import BallDetector
from foosball_vision.tracking import VisionConfig, load_vision_config, pixels_per_metre

LEONHART_01 = Path('/work/data/kickertech/data/leonhart/black-green/01/pictures')


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def rolling_clip(table: Table, ball_bgr, frames: int = 30, seed: int = 1, **options):
    """The synthetic camera (noise 3; `options` for vision_support.camera) filming a ball
    rolled diagonally over the table, the players hanging down; (frames, camera, ball
    positions)."""
    cam = camera(table, noise=3.0, ball_bgr=ball_bgr, seed=seed, **options)
    physics = TablePhysics(table)
    images, positions = [], []
    for k in range(frames):
        x, y = 0.1 + 1.0 * k / frames, 0.15 + 0.35 * k / frames
        physics.set_ball(x, y)
        images.append(cam.capture(physics))
        positions.append((x, y))
    return images, cam, positions


def hsv_of(bgr) -> np.ndarray:
    return cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV)[0, 0]


@pytest.mark.parametrize('ball_bgr', [(0, 140, 255), (245, 245, 245), (40, 40, 230)],
                         ids=['orange', 'white', 'red'])
@pytest.mark.slow
def test_band_from_a_rolling_ball_holds_it_and_not_the_felt(table, ball_bgr):
    frames, cam, positions = rolling_clip(table, ball_bgr)
    look = learn_ball_look(frames)
    assert look.ball_frames >= 0.8 * len(frames)
    assert look.band.contains(hsv_of(ball_bgr))
    assert not look.band.contains(hsv_of((40, 130, 40)))  # the synthetic felt
    assert look.band.wraps == (ball_bgr == (40, 40, 230))  # red: through hue 0
    assert look.inside['ball'] > 0.95
    assert look.inside['felt'] < 0.01 and look.inside['players'] < 0.01
    assert look.felt_band.contains(hsv_of((40, 130, 40)))
    assert not look.warnings
    # The colour detector with the learned band finds the ball, where it is.
    detector_config = replace(VisionConfig().detector, ball_hsv_low=look.band.low,
                              ball_hsv_high=look.band.high, felt_hsv_low=look.felt_band.low,
                              felt_hsv_high=look.felt_band.high)
    radius = table.ball.radius * pixels_per_metre(cam.calibration, table.field.centre)
    detector = BallDetector(detector_config, radius)
    found = 0
    for frame, (x, y) in zip(frames, positions, strict=True):
        detection = detector.detect(frame)
        u, v = cam.calibration.table_to_pixel((x, y))
        found += detection is not None and math.hypot(detection.u - u, detection.v - v) < 1.5
    assert found >= 0.9 * len(frames)


@pytest.mark.slow
@pytest.mark.parametrize('colour', ['orange', 'white'])
def test_band_on_independent_footage_separates_the_ball(table, colour):
    # Shading, a lamp's hot spot, blur, noise and JPEG: the band still holds most of the
    # ball's pixels, and the felt stays out of it.
    seconds = 0.5
    footage = render_footage(table, replace(FootageConfig(), ball_colour=colour), seconds, 3,
                             simulate_game(table, seconds, 3))
    frames = [frame for frame, _ in footage]
    look = learn_ball_look(frames)
    assert look.ball_frames >= 0.3 * len(frames)  # the rest: under a player, ambiguous
    assert look.band.contains(hsv_of(FootageConfig(ball_colour=colour).ball_bgr))
    assert look.inside['ball'] > 0.9
    if colour == 'orange':  # a white ball's band holds some shaded felt (and the rods)
        assert look.inside['felt'] < 0.01


@pytest.mark.parametrize('count', [1, 2, 5, 6, 60, 75])
def test_the_background_is_the_per_pixel_median_of_the_frames(count):
    """numpy's median across (up to 60 spread) frames, to the grey level: odd and even counts,
    middle values that differ by one (the average's .5 truncated)."""
    rng = np.random.default_rng(count)
    frames = [rng.integers(0, 256, (7, 9, 3), dtype=np.uint8) for _ in range(count)]
    picks = _spread(count, 60)  # the frames background() reads (every one up to 60)
    expected = np.median(np.stack([frames[i] for i in picks]), axis=0).astype(np.uint8)
    assert background(frames).dtype == np.uint8
    np.testing.assert_array_equal(background(frames), expected)


def test_the_hue_band_wraps_through_zero_for_red():
    rng = np.random.default_rng(0)
    hue = np.concatenate((rng.integers(172, 180, 500), rng.integers(0, 6, 500)))
    pixels = np.stack((hue, rng.integers(180, 240, 1000), rng.integers(120, 250, 1000)), 1)
    band = fit_band(pixels)
    assert band.wraps and 165 <= band.low[0] <= 172 and 5 <= band.high[0] <= 9
    grey = np.stack((rng.integers(0, 180, 500), rng.integers(0, 30, 500),
                     rng.integers(150, 250, 500)), 1)
    assert (fit_band(grey).low[0], fit_band(grey).high[0]) == (0, 180)  # any hue
    assert ColourBand((170, 100, 50), (10, 255, 255)).contains(
        np.array([[175, 200, 100], [5, 200, 100], [90, 200, 100]])).tolist() == \
        [True, True, False]


def run_calibrate(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    return calibrate.run(parser.parse_args(list(argv)))


def test_a_ball_found_smaller_than_the_tracker_needs_is_warned_about(table):
    """The moving blobs that were not the ball on real clips (Leonhart, DarwinsBuddy, a toy
    table) were 7-11 px across: a ball found under MIN_BALL_DIAMETER_PX is warned about,
    one of the usual size is not."""
    small, _, _ = rolling_clip(table, (0, 140, 255), frames=12, width=320, height=180)
    usual, _, _ = rolling_clip(table, (0, 140, 255), frames=12)
    look = learn_ball_look(small)
    assert 2 * look.radius_px < 12
    assert any('px across' in warning for warning in look.warnings), look.warnings
    look = learn_ball_look(usual)
    assert 2 * look.radius_px >= 12
    assert not any('px across' in warning for warning in look.warnings), look.warnings


def test_calibrate_ball_from_a_directory_of_frames_writes_a_vision_config(
        table, tmp_path, capsys):
    frames, _, _ = rolling_clip(table, (0, 140, 255), frames=20)
    clip = tmp_path / 'clip'
    clip.mkdir()
    for k, frame in enumerate(frames):  # numbered, not zero padded: read in number order
        cv2.imwrite(str(clip / f'frame{k}.png'), frame)
    assert len(read_clip(clip)) == 20
    output = tmp_path / 'my_vision.yaml'
    assert run_calibrate('--ball', str(clip), '-o', str(output)) == 0
    out = capsys.readouterr().out
    assert 'ball band' in out and 'felt' in out and 'players' in out and 'wrote' in out
    config = load_vision_config(output)
    assert config.ball_detector == 'colour'
    band = ColourBand(config.detector.ball_hsv_low, config.detector.ball_hsv_high)
    assert band.contains(hsv_of((0, 140, 255)))
    # The rest is config/vision.yaml's.
    assert config.filter == load_vision_config().filter
    assert config.detector.open_kernel_px == load_vision_config().detector.open_kernel_px


def test_calibrate_ball_from_a_video_and_from_a_click(table, tmp_path, capsys):
    frames, cam, positions = rolling_clip(table, (245, 245, 245), frames=20)
    video = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (640, 360))
    for frame in frames:
        writer.write(frame)
    writer.release()
    output = tmp_path / 'white.yaml'
    assert run_calibrate('--ball', str(video), '-o', str(output)) == 0
    white = load_vision_config(output).detector
    assert (white.ball_hsv_low[0], white.ball_hsv_high[0]) == (0, 180)
    assert white.rod_mask  # a white ball: the white ball config's shape settings
    # One picture and the ball's pixel.
    still = tmp_path / 'still.png'
    cv2.imwrite(str(still), frames[5])
    u, v = cam.calibration.table_to_pixel(positions[5])
    clicked = tmp_path / 'clicked.yaml'
    capsys.readouterr()
    assert run_calibrate('--ball', str(tmp_path / 'clicked_dir'), '-o', str(clicked)) == 2
    assert 'no such file' in capsys.readouterr().err
    single = tmp_path / 'single'
    single.mkdir()
    still.rename(single / 'still.png')
    assert run_calibrate('--ball', str(single), '--click', f'{u:.0f},{v:.0f}', '-o',
                         str(clicked)) == 0
    band = load_vision_config(clicked).detector
    assert ColourBand(band.ball_hsv_low, band.ball_hsv_high).contains(hsv_of((245, 245, 245)))
    assert 'ball found in 1 of 1 frames' in capsys.readouterr().out


def test_a_calibration_keeps_moving_things_off_the_field_and_of_other_sizes_out(
        table, tmp_path, capsys):
    """Around a real table people move (DarwinsBuddy's goal5.mp4: the band came out of a small
    dark blob above the table, among the players' arms): here a green disc of the ball's size
    beside the field and a blue one three times the ball's size on it move in every frame,
    the orange ball in 12 of 20. Without a calibration a distractor's colour is taken; with
    --calibration, the ball's."""
    frames, cam, _ = rolling_clip(table, (0, 140, 255), frames=20, margin_px=60)
    radius = table.ball.radius * pixels_per_metre(cam.calibration, table.field.centre)
    corner = cam.calibration.table_to_pixel([[0.0, 0.0]])[0]
    for k, frame in enumerate(frames):
        if k % 5 in (1, 3):  # the ball out of the picture: the field's felt there
            frames[k] = frames[k - 1].copy()
            cv2.circle(frames[k], np.rint(cam.calibration.table_to_pixel(
                [[0.1 + 1.0 * (k - 1) / 20, 0.15 + 0.35 * (k - 1) / 20]])[0]).astype(int),
                round(radius + 2), (60, 120, 40), -1)
        frame = frames[k]
        beside = (round(corner[0] + 4 * k), round(corner[1] + 3 * radius))  # below the field
        cv2.circle(frame, beside, round(radius), (40, 200, 40), -1)
        on_field = np.rint(cam.calibration.table_to_pixel([[0.6, 0.1 + 0.02 * k]])[0])
        cv2.circle(frame, on_field.astype(int), round(3 * radius), (220, 80, 0), -1)
    clip = tmp_path / 'clip'
    clip.mkdir()
    for k, frame in enumerate(frames):
        cv2.imwrite(str(clip / f'{k}.png'), frame)
    calibration = cam.calibration.save_yaml(tmp_path / 'calibration.yaml')
    orange = hsv_of((0, 140, 255))
    bands = {}
    for name, extra in (('without', ()), ('with', ('--calibration', str(calibration)))):
        output = tmp_path / f'{name}.yaml'
        assert run_calibrate('--ball', str(clip), *extra, '-o', str(output)) == 0
        detector = load_vision_config(output).detector
        bands[name] = ColourBand(detector.ball_hsv_low, detector.ball_hsv_high)
    capsys.readouterr()
    assert not bands['without'].contains(orange)
    assert bands['with'].contains(orange)


def test_calibrate_ball_reports_bad_input(table, tmp_path, capsys):
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert run_calibrate('--ball', str(empty)) == 2
    assert 'no images' in capsys.readouterr().err
    frames, _, _ = rolling_clip(table, (0, 140, 255), frames=3)
    clip = tmp_path / 'clip'
    clip.mkdir()
    cv2.imwrite(str(clip / '0.png'), frames[0])
    out = tmp_path / 'never.yaml'
    assert run_calibrate('--ball', str(clip), '-o', str(out)) == 2
    assert '--click' in capsys.readouterr().err  # one frame: nothing moves
    assert run_calibrate('--ball', str(clip), '--click', '5000,10', '-o', str(out)) == 2
    assert 'outside' in capsys.readouterr().err
    assert run_calibrate('--ball', str(clip), '--click', 'x', '-o', str(out)) == 2
    assert run_calibrate('--click', '1,2', '-o', str(out)) == 2
    assert not out.exists()
    with pytest.raises(ClipError):
        learn_ball_look([])


@pytest.mark.skipif(not LEONHART_01.is_dir(),
                    reason='the kickertech Leonhart footage is not on this machine')
@pytest.mark.slow
def test_leonhart_white_ball_on_pale_felt_is_reported_as_poorly_separated():
    # The real white ball on pale green felt (issue 25: the white band held 88 % of the
    # felt): the learned band may overlap, and if it does, it says so.
    files = sorted(LEONHART_01.glob('*.jpg'), key=lambda p: int(p.stem))
    frames = [cv2.imread(str(p)) for p in files if 374 <= int(p.stem) <= 459]
    look = learn_ball_look(frames)
    assert look.ball_frames > 0
    assert (look.inside['felt'] > 0.03) == any('felt' in w for w in look.warnings)
