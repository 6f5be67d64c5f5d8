"""The labelled-footage reader and benchmark (foosball_evaluation.labelled_footage) and
`foosball bench tracker --footage DIR`, on directories generated here from the synthetic
camera with labels computed from its truth; the real footage's tests skip without it."""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import REPO_ROOT

from foosball_core.table import load_table
from foosball_evaluation.labelled_footage import (
    FootageError,
    benchmark_clips,
    detector_factory,
    find_clips,
    format_report,
    image_size,
    natural_key,
    run_labelled,
    write_outcomes,
)
from foosball_sim.camera import CameraConfig, SyntheticCamera
from foosball_sim.physics import TablePhysics
from foosball_vision.tracking import load_vision_config

WIDTH, HEIGHT = 640, 360
REAL = Path('/work/data/kickertech/data/leonhart/black-green/01')
# Ball positions (table m) between the rods, so no player covers the ball.
BALLS = [(0.15, 0.20), (0.30, 0.45), (0.45, 0.30), (0.60, 0.55), (0.90, 0.15), (1.05, 0.40)]
WRONG_LABEL = (0.75, 0.34)  # frame 6: the ball here, its label 60 px off
UNLABELLED_BALL = (0.30, 0.10)  # frame 7: a ball in the picture, the label says none
OUT_OF_VIEW = (-0.10, 0.34)  # frame 8: in the goal pocket, not drawn; no ball labelled


@pytest.fixture(scope='module')
def table():
    return load_table()


@pytest.fixture(scope='module')
def scene(table, tmp_path_factory):
    """Frames 0-8 of the synthetic camera (the ball alone, players lifted), their truth as
    (u, v) or None per frame, and the camera's calibration file."""
    camera = SyntheticCamera(table, CameraConfig(width=WIDTH, height=HEIGHT, margin_px=12,
                                                 noise_stddev=2.0, motion_blur=False), seed=3)
    physics = TablePhysics(table)
    for team in (0, 1):
        physics.set_joints(team, slide=np.zeros(4), spin=np.full(4, table.spin_presets.avoid))
    frames, truth = [], []
    for x, y in [*BALLS, WRONG_LABEL, UNLABELLED_BALL, OUT_OF_VIEW]:
        physics.set_ball(x, y)
        frames.append(camera.render(physics))
        truth.append(tuple(camera.calibration.table_to_pixel(np.array((x, y)))))
    folder = tmp_path_factory.mktemp('calibration')
    calibration = camera.calibration.save_yaml(folder / 'synthetic.yaml')
    diameter = 2 * table.ball.radius * math.sqrt(
        abs(np.linalg.det(camera.calibration.homography[:2, :2])))
    return frames, truth, calibration, diameter


def yolo_lines(truth, diameter: float, index: int) -> str:
    """The frame's YOLO label as a labeller would write it (frame 6 off, 7 and 8 empty)."""
    if index >= 7:
        return '1 0.5 0.5 0.02 0.1\n'  # a player's box, no ball
    u, v = truth[index]
    if index == 6:
        u += 60.0
    return (f'1 0.25 0.5 0.02 0.1\n0 {(u + 0.5) / WIDTH:.6f} {(v + 0.5) / HEIGHT:.6f} '
            f'{diameter / WIDTH:.6f} {diameter / HEIGHT:.6f}\n')


def write_kickertech(root: Path, scene) -> Path:
    frames, truth, _, diameter = scene
    (root / 'pictures').mkdir(parents=True)
    (root / 'out' / 'YOLO_darknet').mkdir(parents=True)
    for index, frame in enumerate(frames):
        name = str(index * 5)  # 0, 5, ..., 40: natural order differs from the text order
        cv2.imwrite(str(root / 'pictures' / f'{name}.png'), frame)
        (root / 'out' / 'YOLO_darknet' / f'{name}.txt').write_text(
            yolo_lines(truth, diameter, index))
    return root


@pytest.fixture
def kickertech(tmp_path, scene) -> Path:
    return write_kickertech(tmp_path / 'leonhart' / 'clip', scene)


def test_natural_sort_puts_numbers_in_numeric_order():
    names = ['10.jpg', '2.jpg', '1.jpg', 'vid-1-2.jpg', 'vid-0-10.jpg', 'vid-0-9.jpg']
    assert sorted(names, key=natural_key) == ['1.jpg', '2.jpg', '10.jpg', 'vid-0-9.jpg',
                                              'vid-0-10.jpg', 'vid-1-2.jpg']


def test_image_size_reads_png_and_jpeg_headers(tmp_path):
    image = np.zeros((37, 53, 3), np.uint8)
    for suffix in ('.png', '.jpg'):
        cv2.imwrite(str(tmp_path / f'a{suffix}'), image)
        assert image_size(tmp_path / f'a{suffix}') == (53, 37)


def test_reader_gives_the_labels_in_pixels_in_natural_order(kickertech, scene):
    _, truth, _, diameter = scene
    (clip,) = find_clips([kickertech.parent])
    assert clip.name == 'clip'
    assert [frame.index for frame in clip.frames] == [5 * k for k in range(9)]
    assert [frame.visible for frame in clip.frames] == [True] * 7 + [False] * 2
    for frame, (u, v) in zip(clip.frames[:6], truth[:6], strict=True):
        assert frame.ball == pytest.approx((u, v), abs=1e-3)
        assert frame.ball_size == pytest.approx((diameter, diameter), abs=1e-3)
        assert (frame.width, frame.height) == (WIDTH, HEIGHT)
    assert clip.frames[6].ball[0] == pytest.approx(truth[6][0] + 60.0, abs=1e-3)
    assert [len(frame.players) for frame in clip.frames] == [1] * 9
    assert clip.frames[0].players[0].u == pytest.approx(0.25 * WIDTH - 0.5)


def test_reader_finds_the_yolo_layouts_and_skips_unlabelled_images(tmp_path, kickertech):
    images = tmp_path / 'common' / 'images' / 'val'
    labels = tmp_path / 'common' / 'labels' / 'val'
    beside = tmp_path / 'beside'
    for folder in (images, labels, beside):
        folder.mkdir(parents=True)
    for picture in (kickertech / 'pictures').iterdir():
        label = kickertech / 'out' / 'YOLO_darknet' / f'{picture.stem}.txt'
        for image_dir, label_dir in ((images, labels), (beside, beside)):
            shutil.copy(picture, image_dir)
            if picture.stem != '40':  # one image left without a label
                shutil.copy(label, label_dir)
    clips = {clip.name: clip for clip in find_clips([tmp_path])}
    assert set(clips) == {'beside', 'common', 'leonhart/clip'}
    for name in ('beside', 'common'):
        assert len(clips[name].frames) == 8
        assert clips[name].unlabelled == 1
        assert [f.ball for f in clips[name].frames] == \
            [f.ball for f in clips['leonhart/clip'].frames[:8]]


def test_ball_class_is_configurable(kickertech):
    (clip,) = find_clips([kickertech], ball_class=1, player_class=None)
    assert all(frame.visible for frame in clip.frames)  # the player boxes taken as the ball
    assert clip.frames[0].ball[0] == pytest.approx(0.25 * WIDTH - 0.5)


def test_benchmark_counts_found_missed_and_false_detections(kickertech, scene, table):
    calibration_file = scene[2]
    from foosball_core.calibration import Calibration

    calibration = Calibration.load_yaml(calibration_file)
    clips = find_clips([kickertech])
    config = load_vision_config()
    result = benchmark_clips(clips, detector_factory(config, table, calibration, None), table,
                             calibration=calibration, config=config)
    outcomes = result.outcomes
    assert [o.found for o in outcomes] == [True] * 6 + [False] * 3
    assert [o.false for o in outcomes] == [False] * 6 + [True, True, False]
    for outcome in outcomes[:6]:
        assert outcome.pixel_error < 1.0
        assert outcome.mm_error == pytest.approx(outcome.pixel_error * 1000 / (
            (WIDTH - 24) / table.field.length), rel=0.05)
    # The wrong label's detection is the ball 60 px from it: a miss and a false detection.
    assert outcomes[6].pixel_error == pytest.approx(60.0, abs=1.5)
    assert outcomes[8].detection is None
    assert all(o.ball_near_rod is False for o in outcomes[:6])  # all between the rods
    report = format_report(result)
    assert 'visible balls found >= 95 %' in report
    assert '85.7 %' in report  # 6 of 7 visible found
    assert '22.2 %' in report  # 2 of 9 frames false


def test_tracker_mode_counts_the_same_frames(kickertech, scene, table):
    _, _, calibration_file, _ = scene
    result = run_labelled([kickertech], table, mode='tracker', calibration=calibration_file,
                          fps=120.0)
    assert [o.found for o in result.outcomes] == [True] * 6 + [False] * 3
    assert [o.false for o in result.outcomes] == [False] * 6 + [True, True, False]
    with pytest.raises(FootageError, match='--fps'):
        run_labelled([kickertech], table, mode='tracker', calibration=calibration_file)


def test_colour_detector_needs_the_ball_size(kickertech, table):
    with pytest.raises(FootageError, match='--ball-diameter-px'):
        run_labelled([kickertech], table)


def test_video_with_a_csv_of_frame_x_y(tmp_path, scene, table):
    frames, truth, _, diameter = scene
    video = tmp_path / 'game.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 30.0,
                             (WIDTH, HEIGHT))
    for frame in frames:
        writer.write(frame)
    writer.release()
    # A comment line first (where the labels came from), then kickercam's header: the frame
    # number in an unnamed first column.
    rows = ['# labels: the synthetic camera\'s truth, frame 6 moved 60 px', ',x,y']
    for index in range(9):
        if index == 0:
            continue  # frame 0 not labelled at all
        if index >= 7:
            rows.append(f'{index},,' if index == 7 else f'{index},-1,-1')
        else:
            u, v = truth[index]
            rows.append(f'{index},{u + (60.0 if index == 6 else 0.0):.2f},{v:.2f}')
        if index == 4:
            rows.append('# frame 5: a comment between the rows')
    Path(f'{video}.csv').write_text('\n'.join(rows) + '\n')
    (clip,) = find_clips([tmp_path])
    assert clip.kind == 'csv'
    assert [frame.index for frame in clip.frames] == list(range(1, 9))
    assert [frame.visible for frame in clip.frames] == [True] * 6 + [False] * 2
    result = run_labelled([video], table, ball_diameter_px=diameter * 1080 / HEIGHT)
    assert [o.frame.index for o in result.outcomes] == list(range(1, 9))
    assert [o.found for o in result.outcomes] == [True] * 5 + [False] * 3
    assert [o.false for o in result.outcomes] == [False] * 5 + [True, True, False]
    assert all(o.pixel_error < 2.0 for o in result.outcomes[:5])  # through JPEG
    # Per frame as CSV, read back with the standard reader.
    with write_outcomes(result, tmp_path / 'outcomes.csv').open(newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [row['frame'] for row in rows] == [f'game.avi#{i}' for i in range(1, 9)]
    assert [row['found'] for row in rows] == ['1'] * 5 + ['0'] * 3
    assert [row['false'] for row in rows] == ['0'] * 5 + ['1', '1', '0']
    assert rows[7]['label_u'] == rows[7]['detection_u'] == rows[7]['error_px'] == ''
    assert float(rows[5]['label_u']) - float(rows[5]['detection_u']) == pytest.approx(60, abs=2)
    assert rows[0]['near_rod'] == ''  # no calibration: not known


def test_bad_label_lines_name_the_file_and_line(kickertech):
    (kickertech / 'out' / 'YOLO_darknet' / '5.txt').write_text('0 0.5 0.5 0.1\n')
    with pytest.raises(FootageError, match=r'5\.txt:1: expected a YOLO line'):
        find_clips([kickertech])


def foosball(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'foosball_bringup.cli', 'bench', 'tracker',
                           *args], capture_output=True, text=True, timeout=120, check=False)


def test_cli_reports_a_labelled_directory_end_to_end(kickertech, scene, tmp_path):
    _, _, calibration, _ = scene
    outcomes = tmp_path / 'per_frame' / 'outcomes.csv'
    result = foosball('--footage', str(kickertech.parent), '--calibration', str(calibration),
                      '--outcomes', str(outcomes))
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'outcomes per frame: {outcomes}' in result.stdout
    with outcomes.open(newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 9 and sum(row['found'] == '1' for row in rows) == 6
    assert {row['near_rod'] for row in rows if row['label_u']} <= {'0', '1'}  # calibrated
    lines = result.stdout.splitlines()
    header = next(n for n, line in enumerate(lines) if line.split()[:3] == ['clip', 'frames',
                                                                            'visible'])
    row = lines[header + 1]
    assert row.split()[1:6] == ['9', '7', '6', '(85.7', '%)']
    assert 'TARGETS' in result.stdout
    assert 'met' in result.stdout and 'missed' in result.stdout


@pytest.mark.slow
@pytest.mark.parametrize('case', ['missing', 'empty', 'images without labels', 'mixed'])
def test_cli_refuses_bad_footage_with_exit_code_2(tmp_path, kickertech, case):
    if case == 'missing':
        args, expected = [str(tmp_path / 'nowhere')], 'no such file or directory'
    elif case == 'empty':
        (tmp_path / 'empty').mkdir()
        args, expected = [str(tmp_path / 'empty')], 'no labelled frames found'
    elif case == 'images without labels':
        shutil.rmtree(kickertech / 'out')
        args, expected = [str(kickertech)], 'no labelled frames found'
    else:
        args, expected = ['sim', str(kickertech)], 'alone'
    result = foosball('--footage', *args, '--ball-diameter-px', '30')
    assert result.returncode == 2, result.stdout + result.stderr
    assert expected in result.stderr


def test_net_detector_runs_or_says_its_model_is_missing(tmp_path, kickertech, scene):
    _, _, calibration, _ = scene
    model = tmp_path / 'no_model.onnx'
    result = foosball('--footage', str(kickertech), '--detector', 'net', '--model', str(model),
                      '--calibration', str(calibration))
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'no_model.onnx' in result.stderr and 'not found' in result.stderr
    if not (REPO_ROOT / 'models' / 'ball_detector.onnx').is_file():
        return  # no trained model in this checkout: the refusal above is all there is
    result = foosball('--footage', str(kickertech), '--detector', 'net',
                      '--calibration', str(calibration))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'net (foosball_vision.ball_net' in result.stdout
    assert 'run by onnxruntime' in result.stdout


@pytest.mark.parametrize('footage', ['sim', 'labelled'])
def test_a_model_alone_means_the_net_on_every_kind_of_footage(tmp_path, kickertech, scene,
                                                              footage):
    """--model without --detector runs the learned detector, on the synthetic footage too
    (which once ran config/vision.yaml's colour band and ignored the model): a missing model
    is exit code 2 that names it."""
    _, _, calibration, _ = scene
    source = (['--footage', 'sim', '--seconds', '0.05'] if footage == 'sim' else
              ['--footage', str(kickertech), '--calibration', str(calibration)])
    result = foosball(*source, '--model', str(tmp_path / 'no_model.onnx'))
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'no_model.onnx' in result.stderr and 'not found' in result.stderr


@pytest.mark.skipif(not REAL.is_dir(), reason=f'real footage not on this machine ({REAL}): '
                    'git clone https://github.com/kickertech/foosball-dataset')
def test_real_footage_reader_reads_every_label():
    (clip,) = find_clips([REAL])
    labels = sorted((REAL / 'out' / 'YOLO_darknet').glob('*.txt'))
    with_ball = [p for p in labels if any(line.split()[:1] == ['0']
                                          for line in p.read_text().splitlines())]
    assert len(clip.frames) == len(labels)
    assert sum(frame.visible for frame in clip.frames) == len(with_ball)
    assert [f.index for f in clip.frames] == sorted(int(p.stem) for p in labels)
    assert {(f.width, f.height) for f in clip.frames} == {(1920, 1080)}
