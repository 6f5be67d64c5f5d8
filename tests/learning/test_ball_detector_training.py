"""Training the learned ball detector: patches carry their ball where it is drawn, and a tiny
run through `foosball train` writes a model the tracker's detector loads."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from foosball_bringup.train import train
from foosball_learning.ball_detector import (
    PATCH,
    PatchCutter,
    RealSource,
    real_patches,
    yolo_frames,
)
from foosball_vision.ball_net import BallNet


def test_a_patch_carries_its_ball_where_it_is_drawn():
    """Under every flip, turn, scale and colour change, the label is the drawn disc's centre."""
    rng = np.random.default_rng(5)
    cutter = PatchCutter(8.0, rng)
    for _ in range(40):
        frame = np.zeros((360, 640, 3), np.uint8)
        centre = (rng.uniform(100, 540), rng.uniform(100, 260))
        cv2.circle(frame, (round(centre[0] * 16), round(centre[1] * 16)), 8 * 16,
                   (255, 255, 255), -1, cv2.LINE_AA, 4)
        cutter.cut(frame, (centre[0] + rng.uniform(-20, 20), centre[1] + rng.uniform(-20, 20)),
                   16.0, centre)
    patches = cutter.result()
    assert patches.images.shape == (40, PATCH, PATCH, 3)
    checked = 0
    for image, (u, v, visible) in zip(patches.images, patches.balls, strict=True):
        grey = image.astype(float).max(axis=2)
        weights = np.clip(grey - np.median(grey) - 40, 0, None)
        if not visible or not 6 <= u <= PATCH - 7 or not 6 <= v <= PATCH - 7:
            continue
        rows, cols = np.indices(grey.shape)
        cu, cv = (weights * cols).sum() / weights.sum(), (weights * rows).sum() / weights.sum()
        assert math.hypot(cu - u, cv - v) < 0.6, (cu, cv, u, v)
        checked += 1
    assert checked >= 20


def test_mild_augmentation_keeps_the_cameras_colours():
    """'mild' (a real camera's own frames): the felt's hue stays, where 'full' turns it."""
    felt = np.zeros((200, 200, 3), np.uint8)
    felt[:] = (60, 140, 40)  # green felt, BGR

    def hue_spread(augment: str) -> float:
        cutter = PatchCutter(8.0, np.random.default_rng(3), augment)
        for _ in range(30):
            cutter.cut(felt, (100.0, 100.0), 16.0, None)
        hsv = cv2.cvtColor(cutter.result().images.reshape(-1, PATCH, 3), cv2.COLOR_BGR2HSV)
        hues = hsv[..., 0].reshape(30, -1).mean(axis=1)
        felt_hue = cv2.cvtColor(felt[:1, :1], cv2.COLOR_BGR2HSV)[0, 0, 0]
        return float(np.abs(hues - felt_hue).max())

    assert hue_spread('mild') < 6 < hue_spread('full')
    with pytest.raises(ValueError, match='augment'):
        RealSource(images='a', labels='b', augment='heavy')


def _labelled_frame(tmp_path) -> RealSource:
    """A directory with one frame: a white ball at (150, 80) and a player box."""
    images, labels = tmp_path / 'pictures', tmp_path / 'labels'
    images.mkdir()
    labels.mkdir()
    frame = np.full((200, 300, 3), 60, np.uint8)
    cv2.circle(frame, (150, 80), 10, (255, 255, 255), -1)
    cv2.imwrite(str(images / '7.png'), frame)
    (labels / '7.txt').write_text(f'1 0.2 0.2 0.05 0.05\n0 {150.5 / 300} {80.5 / 200} '
                                  f'{20 / 300} {20 / 200}\n')
    return RealSource(str(images), str(labels), copies=3)


def test_real_labels_are_read_as_pixels(tmp_path):
    """A YOLO label's normalised centre becomes the patch ball's position (scale included);
    per copy a patch on the ball, one at random and one on the player."""
    patches = real_patches(_tiny(), _labelled_frame(tmp_path), np.random.default_rng(0))
    assert len(patches.images) == 9 and patches.balls[::3, 2].all()


def test_a_pattern_takes_one_clip_of_a_directory(tmp_path):
    """`pattern` picks the frames by name: a directory holding two clips gives one to train
    on and keeps the other out; a pattern matching nothing says so."""
    source = _labelled_frame(tmp_path)
    other = np.full((200, 300, 3), 60, np.uint8)
    cv2.imwrite(str(Path(source.images) / 'held_3.png'), other)
    (Path(source.labels) / 'held_3.txt').write_text('0 0.5 0.5 0.05 0.05\n')
    everything = yolo_frames(source)
    assert len(everything) == 2
    only = yolo_frames(replace(source, pattern='[0-9]*'))
    assert len(only) == 1 and only[0][1][0][:2] == pytest.approx((150.0, 80.0))
    with pytest.raises(FileNotFoundError, match='nothing_'):
        yolo_frames(replace(source, pattern='nothing_*'))


@pytest.mark.slow
def test_foosball_train_writes_a_model_the_detector_loads(tmp_path, one_torch_thread):
    run_dir = tmp_path / 'run'
    source = _labelled_frame(tmp_path)
    model = train({'algorithm': 'ball_detector', 'sim_frames': 30, 'footage_clips': 1,
                   'footage_frames': 2, 'steps': 4, 'batch_size': 8, 'mining_every': 2,
                   'real': [{'images': source.images, 'labels': source.labels, 'copies': 1}]},
                  run_dir, progress=False)
    assert model == run_dir / 'ball_detector.onnx'
    net = BallNet(model)
    score, du, dv = net(np.zeros((64, 80, 3), np.uint8))
    assert score.shape == du.shape == dv.shape == (16, 20)
    log = (run_dir / 'log.csv').read_text().splitlines()
    assert log[0].startswith('step,') and log[-1].startswith('4,')
    assert {p.name for p in run_dir.glob('patches_*.npz')} == {
        'patches_sim.npz', 'patches_footage.npz', 'patches_real0.npz'}


def _tiny():
    from foosball_learning.ball_detector import BallDetectorTraining

    return BallDetectorTraining(sim_frames=0, footage_clips=0)


def test_foosball_train_help_names_every_trainer():
    """`foosball train --help` (the module's docstring) lists each algorithm it accepts."""
    from foosball_bringup import train as train_command

    for algorithm, module in train_command.TRAINERS.items():
        assert f"'{algorithm}'" in train_command.__doc__ and module in train_command.__doc__
