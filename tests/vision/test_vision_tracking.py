"""The tracker pipeline (detector + calibration + filter) on synthetic footage, its
configuration file, and the benchmark that measures it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml
from vision_support import camera, lift_all_rods

from foosball_core.table import Table, config_dir, load_table
from foosball_evaluation.tracker_benchmark import benchmark_tracker, target_lines
from foosball_sim.physics import TablePhysics
from foosball_vision.tracking import (
    BallTracker,
    CameraTiming,
    VisionConfig,
    load_vision_config,
    scale_calibration,
)

DT = 1 / 120


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


def test_vision_yaml_holds_the_defaults():
    assert load_vision_config() == VisionConfig()


def test_vision_yaml_errors(tmp_path):
    path = tmp_path / 'vision.yaml'
    path.write_text(yaml.safe_dump({'detector': {'ball_hsv_low': [5, 150, 120], 'hue': 3}}))
    with pytest.raises(ValueError, match='hue'):
        load_vision_config(path)
    path.write_text(yaml.safe_dump({'tracker': {}}))
    with pytest.raises(ValueError, match='tracker'):
        load_vision_config(path)
    path.write_text(yaml.safe_dump({'filter': {'gate_sigma': 3.0}}))
    assert load_vision_config(path).filter.gate_sigma == 3.0


def test_tracks_a_rolling_ball_then_loses_and_finds_it(table):
    cam = camera(table, noise=3.0, blur=True)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    tracker = BallTracker(cam.calibration, None, table)
    physics.set_ball(0.2, 0.2, 2.0, 1.0)
    results = []
    for k in range(40):
        physics.step()
        results.append(tracker.process(cam.capture(physics), k * DT))
        x, y, vx, vy = physics.ball_state()
        assert results[-1].visible
        assert np.hypot(results[-1].x - x, results[-1].y - y) < 0.002
    assert results[0].search == 'full'
    assert all(r.search == 'roi' for r in results[1:])
    assert np.hypot(results[-1].vx - vx, results[-1].vy - vy) < 0.1
    # A republished frame (same stamp) changes nothing.
    assert tracker.process(cam.capture(physics), 39 * DT) is results[-1]

    physics.set_ball(-1.0, -1.0)  # gone: hidden, with a growing uncertainty
    hidden = [tracker.process(cam.capture(physics), (40 + k) * DT) for k in range(10)]
    assert not any(r.visible for r in hidden)
    assert all(r.search == 'none' for r in hidden)
    stddevs = [r.position_stddev for r in hidden]
    assert stddevs == sorted(stddevs) and stddevs[0] > results[-1].position_stddev

    physics.set_ball(0.9, 0.5)  # back somewhere else: found by the whole-image search
    found = tracker.process(cam.capture(physics), 50 * DT)
    assert found.visible and found.search == 'full' and found.reinitialised
    assert np.hypot(found.x - 0.9, found.y - 0.5) < 0.002


def test_before_any_ball_the_state_is_unknown(table):
    cam = camera(table)
    physics = TablePhysics(table)
    physics.set_ball(-1.0, -1.0)
    tracker = BallTracker(cam.calibration, None, table)
    result = tracker.process(cam.capture(physics), 0.0)
    assert not result.visible
    assert result.position_stddev == tracker.config.filter.max_position_stddev
    assert (result.x, result.y) == table.field.centre


def test_a_calibration_for_another_size_is_scaled(table):
    large = camera(table, 1280, 720, noise=2.0)
    small_calibration = camera(table).calibration
    tracker = BallTracker(scale_calibration(small_calibration, 1280, 720), None, table)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.31, 0.47)
    result = tracker.process(large.capture(physics), 0.0)
    assert result.visible and np.hypot(result.x - 0.31, result.y - 0.47) < 0.001


def test_benchmark_meets_the_targets_on_noisy_blurred_occluded_footage(table):
    """The accuracy targets of the issue on a short game (timing is reported, not tested)."""
    result, = benchmark_tracker(table, seconds=4.0, seed=1, noise_stddev=4.0,
                                occlusions_per_second=3.0, sizes=[(640, 360)])
    assert result.frames == 480 and result.occlusions >= 3 and result.hidden_frames > 0
    assert result.percentile('position_error_mm', 50) <= 3.0
    assert result.detection_rate >= 0.99
    assert result.false_detections == 0
    assert result.percentile('steady_velocity_error', 50) < 0.05
    assert result.p99_ms > 0


def test_benchmark_judges_each_size_by_its_frame_budget(table):
    """The report's verdicts: 3 ms p99 at 640 x 360 (with the accuracy targets), 5 ms at
    1280 x 720 (issue 25), each met or missed by its own run's p99."""
    small, large = benchmark_tracker(table, seconds=1.0, seed=2)
    assert (small.width, large.width) == (640, 1280)

    def verdicts(small_p99: float, large_p99: float) -> list[str]:
        return target_lines([dataclasses.replace(small, p99_ms=small_p99),
                             dataclasses.replace(large, p99_ms=large_p99)])

    first, second = verdicts(2.9, 5.1)
    assert first.startswith('targets at 640x360: p99 per frame <= 3 ms: met')
    assert second == 'target at 1280x720: p99 per frame <= 5 ms: MISSED'
    first, second = verdicts(3.1, 4.9)
    assert 'p99 per frame <= 3 ms: MISSED' in first
    assert second == 'target at 1280x720: p99 per frame <= 5 ms: met'


def test_the_reach_is_computed_only_for_a_detector_that_uses_it(table, monkeypatch):
    """The colour detector does not limit its search to the tracker's reach, so the tracker
    does not compute it on that path (the 120 Hz loop); the learned detector gets it."""
    cam = camera(table, noise=3.0, seed=31)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    physics.set_ball(0.4, 0.3)
    asked = []
    monkeypatch.setattr(BallTracker, 'reach', lambda self, t: asked.append(t))
    colour = BallTracker(cam.calibration, VisionConfig(), table)
    for k in range(3):
        colour.process(cam.capture(physics), k / 120)
    assert asked == []
    net = BallTracker(cam.calibration, load_vision_config(config_dir() / 'vision_net.yaml'),
                      table)
    net.process(cam.capture(physics), 0.0)
    assert len(asked) == 1


def test_config_changes_reach_the_pipeline(table):
    config = VisionConfig()
    config = dataclasses.replace(
        config, detector=dataclasses.replace(config.detector, min_area_ratio=2.5))
    cam = camera(table)
    physics = TablePhysics(table)
    physics.set_ball(0.6, 0.2)
    assert BallTracker(cam.calibration, config, table).process(
        cam.capture(physics), 0.0).visible is False  # the ball is now "too small"
    assert (config_dir() / 'vision.yaml').is_file()


def test_positions_are_carried_from_the_exposure_middle_to_the_stamp(table):
    """The pixels show the ball at the exposure's middle; with the camera's timing set
    (stamps at the exposure start, 4 ms exposure) /ball's position is where the ball was at
    the stamp, without it the position is late by half the exposure."""
    cam = camera(table)
    physics = TablePhysics(table)
    lift_all_rods(table, physics)
    speed, exposure = 2.0, 0.004

    def errors(config: VisionConfig) -> np.ndarray:
        tracker = BallTracker(cam.calibration, config, table)
        out = []
        for k in range(40):
            stamp = k / 120
            physics.set_ball(0.3 + speed * (stamp + exposure / 2), 0.34)  # at the middle
            result = tracker.process(cam.capture(physics), stamp)
            out.append(result.x - (0.3 + speed * stamp))  # the truth at the stamp
        return np.abs(out[20:])

    timed = dataclasses.replace(VisionConfig(), camera=CameraTiming(exposure, 'start'))
    assert np.median(errors(timed)) < 0.0005
    assert np.median(errors(VisionConfig())) > 0.8 * speed * exposure / 2
