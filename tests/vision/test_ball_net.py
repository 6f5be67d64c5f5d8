"""The learned ball detector: numpy inference equal to the trained torch network, the
committed model on frames it was not trained on, its configuration and its training run."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch
import yaml
from vision_support import camera, lift_all_rods

from foosball_core.table import Table, config_dir, load_table
from foosball_evaluation.footage import FootageConfig, render_footage
from foosball_learning.ball_detector import (
    BallDetectorTraining,
    export_onnx,
    make_network,
    normalise,
    receptive_field,
)
from foosball_sim.physics import TablePhysics
from foosball_vision import ball_net
from foosball_vision.ball_net import BallNet, NetDetector, NetDetectorConfig
from foosball_vision.tracking import BallTracker, VisionConfig, load_vision_config

NET = load_vision_config(config_dir() / 'vision_net.yaml')


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


# The default layers (cells 4 px apart) and a narrower, cheaper trunk with a third stride-2
# layer (cells 8 px apart).
LAYOUTS = {'stride 4': {}, 'stride 8': {'strided': 3, 'channels': (16, 24, 32, 32, 32),
                                        'dilations': (1, 2)}}


@pytest.mark.slow
@pytest.mark.parametrize('layout', LAYOUTS)
@pytest.mark.parametrize('runtime', ['onnxruntime', 'opencv'])
def test_exported_network_runs_the_same_in_each_runtime(tmp_path, one_torch_thread, layout,
                                                          runtime):
    """The ONNX file ONNX Runtime and OpenCV's dnn run computes what the trained torch network
    does, at any size."""
    cfg = BallDetectorTraining(**LAYOUTS[layout])
    stride = 2**cfg.strided
    network = make_network(cfg)
    path = export_onnx(network, cfg, tmp_path / 'net.onnx', {'trained': 'not at all'})
    net = BallNet(path, runtime=runtime)
    assert net.runtime == runtime
    assert net.stride == stride and net.ball_diameter == cfg.ball_diameter
    for shape in ((37, 52, 3), (48, 48, 3), (161, 290, 3)):
        image = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
        score, du, dv = net(image)
        with torch.no_grad():
            expected = network(normalise(torch.from_numpy(image).permute(2, 0, 1)[None]))[0]
        assert score.shape == (math.ceil(shape[0] / stride), math.ceil(shape[1] / stride))
        np.testing.assert_allclose(np.stack((score, du, dv)), expected.numpy(), atol=1e-4)


def test_auto_runtime_is_onnxruntime_where_installed_and_a_wrong_one_is_refused():
    assert BallNet().runtime == 'onnxruntime'  # requirements.lock pins it
    with pytest.raises(ValueError, match='runtime'):
        BallNet(runtime='tensorflow')
    with pytest.raises(ValueError, match='runtime'):
        NetDetectorConfig(runtime='tensorflow')


@pytest.mark.parametrize('layout', LAYOUTS)
def test_the_recorded_receptive_field_is_the_networks(one_torch_thread, layout):
    """A pixel changes a cell's output only within receptive_field / 2 of the cell centre."""
    cfg = BallDetectorTraining(**LAYOUTS[layout])
    network = make_network(cfg).eval()
    field = receptive_field(cfg)
    cell = 20
    centre = cell * 2**cfg.strided  # the cell at row 20, col 20: image pixel (centre, centre)
    size = 2 * centre
    base = torch.zeros(1, 3, size, size)
    with torch.no_grad():
        reference = network(base)[0, :, cell, cell]
        for offset, seen in ((field // 2, True), (field // 2 + 1, False)):
            changed = base.clone()
            changed[0, :, centre, centre + offset] = 50.0
            moved = not torch.allclose(network(changed)[0, :, cell, cell], reference)
            assert moved == seen, (offset, field)
    with pytest.raises(ValueError, match='strided'):
        BallDetectorTraining(strided=4, channels=(8,) * 7)


def test_the_network_input_is_opencvs_blob_to_the_bit():
    """The planes-split input of large images is cv2.dnn.blobFromImage's, value for value."""
    rng = np.random.default_rng(3)
    for height, width in ((60, 60), (208, 370), (333, 129)):
        image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        for mean, scale in ((127.5, 0.015625), (101.3, 1 / 57.0)):
            reference = cv2.dnn.blobFromImage(image, scale, mean=(mean,) * 3)
            blob = ball_net._blob(image, mean, scale)
            assert blob.dtype == np.float32 and blob.flags.c_contiguous
            assert np.array_equal(blob, reference), (height, width, mean, scale)


def test_a_missing_model_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match='foosball train config/train/ball_detector'):
        BallNet(tmp_path / 'absent.onnx')


def test_vision_net_yaml_picks_the_learned_detector(table):
    assert NET.ball_detector == 'net'
    assert isinstance(BallTracker(camera(table).calibration, NET, table).detector, NetDetector)


def test_vision_net_120fps_yaml_adds_the_proposal_cascade(table):
    fast = load_vision_config(config_dir() / 'vision_net_120fps.yaml')
    assert fast.net == replace(NET.net, proposal_model='models/ball_proposals.onnx')
    detector = BallTracker(camera(table).calibration, fast, table).detector
    assert detector.proposer is not None and detector.proposer.stride == 8


def test_config_is_checked(tmp_path):
    with pytest.raises(ValueError, match='threshold'):
        NetDetectorConfig(threshold=1.5)
    with pytest.raises(ValueError, match='tracked_threshold'):
        NetDetectorConfig(tracked_threshold=-0.1)
    assert NetDetectorConfig(tracked_threshold=0.0).tracked_threshold == 0.0  # 0: threshold
    with pytest.raises(ValueError, match='ball_detector'):
        VisionConfig(ball_detector='magic')
    path = tmp_path / 'vision.yaml'
    path.write_text(yaml.safe_dump({'ball_detector': 'net', 'net': {'threshold': 0.7}}))
    assert load_vision_config(path).net.threshold == 0.7


def test_finds_the_ball_on_the_simulator_camera(table):
    """Balls of three colours at points over the whole field (seeds never trained on): the
    best cell is the ball's. (Without a ball the network may still fire: docs/vision.md.)"""
    cam_colours = {'orange': (0, 140, 255), 'white': (235, 235, 235), 'yellow': (60, 220, 230)}
    rng = np.random.default_rng(900_001)
    for colour in cam_colours.values():
        cam = camera(table, noise=3.0, ball_bgr=colour, seed=900_002)
        physics = TablePhysics(table)
        lift_all_rods(table, physics)
        detector = NetDetector(None, BallTracker(cam.calibration, NET, table).ball_radius_px)
        errors = []
        for _ in range(12):
            x = rng.uniform(0.05, table.field.length - 0.05)
            y = rng.uniform(0.05, table.field.width - 0.05)
            physics.set_ball(x, y)
            detection = detector.detect(cam.capture(physics))
            assert detection is not None, (colour, x, y)
            u, v = cam.calibration.table_to_pixel([[x, y]])[0]
            errors.append(math.hypot(detection.u - u, detection.v - v))
        assert np.median(errors) < 1.5, (colour, errors)  # px: 2.6 mm at 640 x 360


def scene_with_detector(table, seed: int, config: NetDetectorConfig):
    """A noisy simulator camera over the table with every rod lifted, the tracker of
    config/vision_net.yaml on it, and a NetDetector of `config` on the same field."""
    cam = camera(table, noise=3.0, seed=seed)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    tracker = BallTracker(cam.calibration, NET, table)
    detector = NetDetector(config, tracker.ball_radius_px)
    detector.set_field_mask(tracker.field_mask())
    return cam, physics, tracker, detector


def frames_with_the_ball(table, cam, physics, seed: int, count: int):
    """(x, y, frame): the ball at `count` random points of the field, filmed."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        x = rng.uniform(0.05, table.field.length - 0.05)
        y = rng.uniform(0.05, table.field.width - 0.05)
        physics.set_ball(x, y)
        yield x, y, cam.capture(physics)


CASCADE = NetDetectorConfig(proposal_model='models/ball_proposals.onnx')


def test_the_banded_search_sweeps_the_whole_field_one_band_per_call(table):
    """search_parts=3: each detect() looks at the next band, and a sweep of three calls finds
    every ball the whole-image search finds, in the band that holds it, at its place."""
    cam, physics, tracker, banded = scene_with_detector(table, 900_004,
                                                        NetDetectorConfig(search_parts=3))
    whole = tracker.detector
    found_whole = found_banded = 0
    for x, y, frame in frames_with_the_ball(table, cam, physics, 900_005, 6):
        u, v = cam.calibration.table_to_pixel([[x, y]])[0]

        def on_ball(detection, u=u, v=v) -> bool:
            return detection is not None and math.hypot(detection.u - u, detection.v - v) < 2

        found_whole += on_ball(whole.detect(frame))
        hits = [on_ball(banded.detect(frame)) for _ in range(3)]
        assert sum(hits) <= 1  # the bands do not overlap
        found_banded += any(hits)
    assert found_whole >= 4 and found_banded >= found_whole, (found_whole, found_banded)
    with pytest.raises(ValueError, match='search_parts'):
        NetDetectorConfig(search_parts=0)


def test_the_proposal_cascade_finds_what_the_whole_image_search_finds(table):
    """net.proposal_model: the cheap network's best cells, checked by the model, give the
    whole-image search's ball at its place, and nothing where the model finds nothing."""
    cam, physics, tracker, cascade = scene_with_detector(table, 900_007, CASCADE)
    whole = tracker.detector
    assert cascade.proposer is not None and cascade.proposer.stride == 8
    found_whole = found_cascade = 0
    for x, y, frame in frames_with_the_ball(table, cam, physics, 900_008, 10):
        reference, proposed = whole.detect(frame), cascade.detect(frame)
        found_whole += reference is not None
        if proposed is not None:
            found_cascade += 1
            assert reference is not None, (x, y, proposed)  # nothing the model did not find
            # Not to the digit: a window's picture is resampled from its own corner, so its
            # cells fall elsewhere on the ball than the whole search's (1.3 px seen).
            assert math.hypot(proposed.u - reference.u, proposed.v - reference.v) < 2.0
    # The proposer is weaker than the model: it may rank the ball below its 3 best peaks.
    assert found_whole >= 8 and found_cascade >= found_whole - 1, (found_whole, found_cascade)
    with pytest.raises(FileNotFoundError, match=r'absent\.onnx'):
        NetDetector(NetDetectorConfig(proposal_model='models/absent.onnx'), 8.0)
    with pytest.raises(ValueError, match='proposals'):
        NetDetectorConfig(proposals=0)
    with pytest.raises(ValueError, match='proposal_threshold'):
        NetDetectorConfig(proposal_threshold=1.0)
    with pytest.raises(ValueError, match='flips 0'):
        NetDetectorConfig(proposal_model='models/ball_proposals.onnx', flips=3)
    with pytest.raises(ValueError, match='choose one'):
        NetDetectorConfig(proposal_model='models/ball_proposals.onnx', search_parts=2)


def test_a_large_region_of_interest_is_left_to_the_proposals(table):
    """With a proposal model, a region of interest larger than a proposal window is searched
    by the proposals and the prediction's window (over the whole image, once per frame):
    the ball is found though the prediction is off, and detect() on that frame adds nothing."""
    cam, physics, _, cascade = scene_with_detector(table, 900_009, CASCADE)
    physics.set_ball(0.52, 0.31)
    frame = cam.capture(physics)
    u, v = cam.calibration.table_to_pixel([[0.52, 0.31]])[0]
    near = (u + 25.0, v - 20.0)  # a prediction 32 px off, its region 160 px a side
    roi = (round(near[0]) - 80, round(near[1]) - 80, round(near[0]) + 80, round(near[1]) + 80)
    found = cascade.detect_in(frame, roi, near)
    assert found is not None and math.hypot(found.u - u, found.v - v) < 2.0, found
    assert cascade.detect(frame) is None  # this frame was searched whole already
    assert cascade.detect(frame.copy()) is not None  # a new frame is searched
    small = (round(u) - 10, round(v) - 10, round(u) + 10, round(v) + 10)
    assert cascade.detect_in(frame, small, (u, v)) is not None  # the model's own search
    assert cascade.detect(frame) is not None


def test_after_a_frame_without_the_ball_the_region_is_left_to_the_proposals(table):
    """A coasting track (the last frame searched ended without the ball) does not pay for a
    region of interest and the whole-image search both: its small region goes to the
    proposals, which find the ball outside it; a live track's region is the model's own."""
    cam, physics, _, cascade = scene_with_detector(table, 900_010, CASCADE)
    physics.set_ball(0.52, 0.31)
    frame = cam.capture(physics)
    u, v = cam.calibration.table_to_pixel([[0.52, 0.31]])[0]
    far = (u + 60.0, v + 40.0)  # a prediction well off the ball, its region small
    roi = (round(far[0]) - 10, round(far[1]) - 10, round(far[0]) + 10, round(far[1]) + 10)
    assert cascade.detect(frame) is not None  # a live track
    assert cascade.detect_in(frame, roi, far) is None  # its region alone is searched
    assert cascade.detect(np.zeros_like(frame)) is None  # then a frame without the ball
    found = cascade.detect_in(frame, roi, far)
    assert found is not None and math.hypot(found.u - u, found.v - v) < 2.0, found
    assert cascade.detect(frame) is None  # this frame was searched whole already
    assert cascade.detect_in(frame, roi, far) is None  # the track is live again


@pytest.mark.parametrize('config', [CASCADE, NET.net], ids=['proposals', 'whole search'])
def test_the_search_keeps_within_the_box_it_is_given(table, config):
    """detect(frame, within) and the proposals of detect_in search only the part of the
    field inside `within` (the tracker's reach): the ball outside it is not found, inside it
    is; a box off the field finds nothing."""
    cam, physics, _, detector = scene_with_detector(table, 900_011, config)
    physics.set_ball(0.52, 0.31)
    frame = cam.capture(physics)
    u, v = cam.calibration.table_to_pixel([[0.52, 0.31]])[0]
    around = (round(u) - 40, round(v) - 40, round(u) + 40, round(v) + 40)
    beside = (round(u) + 30, round(v) - 40, round(u) + 110, round(v) + 40)
    found = detector.detect(frame, around)
    assert found is not None and math.hypot(found.u - u, found.v - v) < 2.0, found
    assert detector.detect(frame.copy(), beside) is None
    assert detector.detect(frame.copy(), (-200, -200, -100, -100)) is None
    assert detector.detect(frame.copy()) is not None
    if config.proposal_model:  # after a frame without the ball: the proposals, within
        far = (u + 60.0, v + 40.0)
        roi = (round(far[0]) - 10, round(far[1]) - 10, round(far[0]) + 10, round(far[1]) + 10)
        assert detector.detect(np.zeros_like(frame)) is None
        assert detector.detect_in(frame, roi, far, beside) is None
        found = detector.detect_in(frame.copy(), roi, far, around)
        assert found is not None and math.hypot(found.u - u, found.v - v) < 2.0, found


def test_the_tracker_searches_where_the_ball_can_have_gone(table):
    """BallTracker.reach: after a measurement, the pixel box of the field within
    filter.max_speed of it (and a ball diameter), growing with the time since; None before
    the first measurement and once it covers the field. A ball put down out of that reach in
    one frame is found once the reach has grown to it, not before."""
    cam = camera(table, noise=3.0, seed=900_012)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    tracker = BallTracker(cam.calibration, load_vision_config(
        config_dir() / 'vision_net_120fps.yaml'), table)
    dt = 1.0 / 120
    assert tracker.reach(0.0) is None
    start, jump = (0.45, 0.2), (1.05, 0.31)
    physics.set_ball(*start)
    assert tracker.process(cam.capture(physics), 0.0).visible
    speed = tracker.config.filter.max_speed
    for frames in (1, 3):
        u0, v0, u1, v1 = tracker.reach(frames * dt)
        radius = speed * frames * dt + 2 * table.ball.radius
        x, y = start
        inside = [(x + radius * 0.95, y), (x - radius * 0.95, y + radius * 0.9)]
        outside = [(x + radius * 1.3, y), (x - radius * 1.3, y + radius * 0.5)]
        for (px, py), expected in [(point, True) for point in inside] + [
                (point, False) for point in outside]:
            pu, pv = tracker.to_pixel(px, py)
            assert (u0 <= pu < u1 and v0 <= pv < v1) == expected, (frames, px, py)
    assert tracker.reach(1.0) is None  # 15 m in a second: anywhere
    edited = replace(tracker.config, camera=replace(tracker.config.camera, continuous=False))
    cut = BallTracker(cam.calibration, edited, table)  # edited footage: a cut, anywhere
    assert cut.process(cam.capture(physics), 0.0).visible and cut.reach(dt) is None
    physics.set_ball(*jump)  # 0.6 m away in one frame (a restart, a hand)
    needed = math.ceil((jump[0] - start[0] - 2 * table.ball.radius) / (speed * dt))
    found_at = next(k for k in range(1, 30)
                    if tracker.process(cam.capture(physics), k * dt).visible)
    assert needed - 1 <= found_at <= needed + 3, (found_at, needed)


def test_mirror_averaging_is_exactly_mirror_symmetric_and_finds_the_ball(table):
    """flips=1 on a picture stride * n + 1 pixels a side (no padding): the scores of the
    mirrored picture are the mirrored scores, cell for cell (a grid off by one cell would break
    this), and the offsets mirror with them; flips=0-3 find the ball on a frame of another
    size (padded inside)."""
    cam = camera(table, noise=3.0, seed=900_006)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.41, 0.23)
    net = BallNet()
    frame = cam.capture(physics)[5:298, 7:400]  # 393 x 293 = stride * (98, 73) + 1
    score, du, dv = net(frame, flips=1)
    mirrored, mirrored_du, mirrored_dv = net(np.ascontiguousarray(frame[:, ::-1]), flips=1)
    plain = net(frame)[0]
    assert score.shape == plain.shape == mirrored.shape
    np.testing.assert_allclose(mirrored, score[:, ::-1], atol=1e-4)
    np.testing.assert_allclose(mirrored_du, -du[:, ::-1], atol=1e-5)
    np.testing.assert_allclose(mirrored_dv, dv[:, ::-1], atol=1e-5)
    assert not np.allclose(score, plain, atol=1e-3)  # the mirror's pass did change them
    radius = BallTracker(cam.calibration, NET, table).ball_radius_px
    u, v = cam.calibration.table_to_pixel([[0.41, 0.23]])[0]
    for flips in (0, 1, 2, 3):
        found = NetDetector(NetDetectorConfig(flips=flips), radius).detect(cam.capture(physics))
        assert found is not None and math.hypot(found.u - u, found.v - v) < 1.5, (flips, found)
    with pytest.raises(ValueError, match='flips'):
        NetDetectorConfig(flips=4)


@pytest.mark.slow
def test_tracks_the_ball_through_independent_footage(table):
    """A clip of the independent renderer at a seed and pose never trained on: nearly every
    visible ball found (within a ball diameter), rarely anything else, millimetre errors."""
    footage = render_footage(table, FootageConfig(ball_colour='white', tilt=0.15), seconds=1.0,
                             seed=900_003)
    tracker = BallTracker(footage.calibration('ball'), NET, table)
    found = visible = wrong = 0
    errors = []
    for frame, truth in footage:
        result = tracker.process(frame, truth.time)
        error = (1000 * math.hypot(result.measured[0] - truth.x, result.measured[1] - truth.y)
                 if result.visible else math.inf)
        if result.visible and not (truth.visible_fraction > 0 and error < 35):
            wrong += 1  # a detection that is not the ball
        if truth.visible:
            visible += 1
            if error < 35:
                found += 1
                errors.append(error)
    assert visible > 60
    assert found / visible >= 0.9, (found, visible)
    assert wrong <= 0.1 * len(footage), wrong  # 7 of 120 measured: a first wrong lock
    assert np.median(errors) < 6.0, np.median(errors)
