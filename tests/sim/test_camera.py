"""The synthetic camera: calibration, what it draws and where, latency, noise, motion blur."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import yaml

from foosball_core.calibration import CALIBRATION_FILE, Calibration, field_corners
from foosball_core.table import ROD_COUNT, Table, Team, config_dir, load_table
from foosball_sim.camera import (
    FIELD_BGR,
    TEAM_BGR,
    CameraConfig,
    SyntheticCamera,
    load_camera_config,
    orthographic_calibration,
    write_calibration,
)
from foosball_sim.physics import TablePhysics

# HSV band of the orange ball (OpenCV hue 0-180); the feet, field and lines fall outside it.
BALL_HSV_LOW = (8, 150, 150)
BALL_HSV_HIGH = (25, 255, 255)


@pytest.fixture(scope='module')
def table() -> Table:
    return load_table()


@pytest.fixture
def physics(table: Table) -> TablePhysics:
    """Rods centred, all feet down (BLOCK), ball at the centre."""
    return TablePhysics(table)


def lift_all_rods(table: Table, physics: TablePhysics) -> None:
    for team in Team:
        physics.set_joints(
            team, slide=np.zeros(ROD_COUNT), spin=np.full(ROD_COUNT, table.spin_presets.avoid)
        )


def ball_mask(frame: np.ndarray) -> np.ndarray:
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    return cv2.inRange(hsv, BALL_HSV_LOW, BALL_HSV_HIGH)


def centroid(mask: np.ndarray) -> np.ndarray:
    moments = cv2.moments(mask, binaryImage=True)
    assert moments['m00'] > 0, 'no ball pixels'
    return np.array([moments['m10'] / moments['m00'], moments['m01'] / moments['m00']])


def extent(mask: np.ndarray) -> tuple[int, int]:
    """(width, height) in pixels of the bounding box of a mask."""
    rows, cols = np.nonzero(mask)
    return int(cols.max() - cols.min() + 1), int(rows.max() - rows.min() + 1)


def changed(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Mask of the pixels where a frame differs visibly from a reference."""
    return (np.abs(frame.astype(int) - reference.astype(int)).max(axis=2) > 8).astype(np.uint8)


def grid(table: Table, steps: int = 7) -> np.ndarray:
    """Table-frame points covering the field, its corners included."""
    xs = np.linspace(0.0, table.field.length, steps)
    ys = np.linspace(0.0, table.field.width, steps)
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)


# --- configuration -------------------------------------------------------------------------


def test_config_file_holds_the_defaults():
    assert load_camera_config() == CameraConfig()
    assert load_camera_config(config_dir() / 'camera.yaml').width == 640


def test_config_from_dict_overrides_and_rejects_unknown_or_bad_values(tmp_path):
    config = CameraConfig.from_dict({'noise_stddev': 3, 'ball_bgr': [1, 2, 3]})
    assert config.noise_stddev == 3.0 and config.ball_bgr == (1, 2, 3)
    assert config.width == CameraConfig().width
    assert CameraConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match='unknown'):
        CameraConfig.from_dict({'fps': 60})
    for bad in (
        {'width': 0},
        {'width': 640.5},
        {'latency_frames': -1},
        {'noise_stddev': -1.0},
        {'ball_bgr': [0, 0, 300]},
        {'margin_px': 180},
    ):
        with pytest.raises(ValueError):
            CameraConfig.from_dict(bad)
    path = tmp_path / 'camera.yaml'
    path.write_text('latency_frames: 2\nmotion_blur: true\n')
    assert load_camera_config(path) == CameraConfig(latency_frames=2, motion_blur=True)
    path.write_text('latency: 2\n')
    with pytest.raises(ValueError, match=str(path)):
        load_camera_config(path)


def test_exposure_longer_than_a_frame_is_refused(table):
    with pytest.raises(ValueError, match='exposure'):
        SyntheticCamera(table, CameraConfig(exposure=2 * table.physics.dt))


# --- calibration ----------------------------------------------------------------------------


def test_calibration_round_trip_within_a_millimetre(table):
    calibration = SyntheticCamera(table).calibration
    points = grid(table)
    back = calibration.pixel_to_table(calibration.table_to_pixel(points))
    assert np.abs(back - points).max() < 1e-3
    single = calibration.table_to_pixel(points[3])
    assert single.shape == (2,)
    np.testing.assert_allclose(calibration.pixel_to_table(single), points[3], atol=1e-9)
    with pytest.raises(ValueError):
        calibration.table_to_pixel(np.zeros((4, 3)))


def test_calibration_conventions(table):
    config = CameraConfig()
    calibration = SyntheticCamera(table, config).calibration
    corners = calibration.table_to_pixel(field_corners(table))
    (u0, v0), (u1, _), (_, v2), _ = corners
    assert u1 > u0, 'home goal (x = 0) on the left'
    assert v2 < v0, 'y grows up the image'
    # Inside the margins, touching them in one direction (aspect kept), centred.
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    inner_lo = np.array([config.margin_px, config.margin_px]) - 0.5
    inner_hi = np.array([config.width, config.height]) - config.margin_px - 0.5
    assert (lo >= inner_lo - 1e-9).all() and (hi <= inner_hi + 1e-9).all()
    assert np.isclose(lo, inner_lo).any() and np.isclose(hi, inner_hi).any()
    np.testing.assert_allclose((lo + hi) / 2, [(config.width - 1) / 2, (config.height - 1) / 2])
    size = hi - lo
    assert size[0] / size[1] == pytest.approx(table.field.length / table.field.width)


def test_calibration_from_field_corners_reproduces_the_homography(table):
    synthetic = SyntheticCamera(table).calibration
    corners = field_corners(table)
    fitted = Calibration.from_correspondences(
        corners, synthetic.table_to_pixel(corners), synthetic.width, synthetic.height
    )
    np.testing.assert_allclose(fitted.homography, synthetic.homography, rtol=1e-6, atol=1e-6)
    # A perspective view (a tilted camera) is recovered as well.
    tilted = np.array([[400.0, 30.0, 40.0], [10.0, -380.0, 330.0], [0.05, 0.2, 1.0]])
    truth = Calibration(tilted, 640, 360)
    fitted = Calibration.from_correspondences(corners, truth.table_to_pixel(corners), 640, 360)
    points = grid(table)
    assert np.abs(fitted.table_to_pixel(points) - truth.table_to_pixel(points)).max() < 1e-3
    with pytest.raises(ValueError):
        Calibration.from_correspondences(corners[:3], corners[:3], 640, 360)


def test_calibration_yaml_round_trip(table, tmp_path):
    calibration = SyntheticCamera(table).calibration
    path = calibration.save_yaml(tmp_path / 'calibration.yaml', header='a comment')
    raw = yaml.safe_load(path.read_text())
    assert path.read_text().startswith('# a comment\n')
    assert raw['frame'] == 'table'
    assert (raw['image_width'], raw['image_height']) == (640, 360)
    assert np.array(raw['homography']).shape == (3, 3)
    np.testing.assert_allclose(
        raw['field_corners_px'], calibration.table_to_pixel(field_corners(table))
    )
    loaded = Calibration.load_yaml(path)
    np.testing.assert_array_equal(loaded.homography, calibration.homography)
    assert (loaded.width, loaded.height) == (calibration.width, calibration.height)
    assert loaded.field_size == (table.field.length, table.field.width)


def test_calibration_from_corners_only_and_inconsistent_files(table, tmp_path):
    data = SyntheticCamera(table).calibration.to_dict()
    corners_only = {k: v for k, v in data.items() if k != 'homography'}
    np.testing.assert_allclose(
        Calibration.from_dict(corners_only).homography, data['homography'], rtol=1e-6, atol=1e-6
    )
    shifted = dict(data, field_corners_px=(np.array(data['field_corners_px']) + 3).tolist())
    with pytest.raises(ValueError, match='disagree'):
        Calibration.from_dict(shifted)
    with pytest.raises(ValueError, match='frame'):
        Calibration.from_dict(dict(data, frame='camera'))
    path = tmp_path / 'bad.yaml'
    path.write_text('image_width: 640\nimage_height: 360\n')
    with pytest.raises(ValueError, match=str(path)):
        Calibration.load_yaml(path)
    with pytest.raises(ValueError, match='degenerate'):
        Calibration(np.zeros((3, 3)), 640, 360)


def test_written_calibration_file_matches_the_camera(table, tmp_path):
    config = CameraConfig(width=320, height=240)
    path = write_calibration(table, config, tmp_path / 'calibration.yaml')
    loaded = Calibration.load_yaml(path)
    expected = orthographic_calibration(table, 320, 240, config.margin_px)
    np.testing.assert_array_equal(loaded.homography, expected.homography)
    np.testing.assert_array_equal(
        loaded.homography, SyntheticCamera(table, config).calibration.homography
    )
    # The file kept in config/ is up to date with table.yaml and camera.yaml.
    shipped = Calibration.load_yaml(config_dir() / CALIBRATION_FILE)
    current = SyntheticCamera(table, load_camera_config()).calibration
    np.testing.assert_allclose(shipped.homography, current.homography, rtol=1e-9, atol=1e-9)
    assert (shipped.width, shipped.height) == (current.width, current.height)


# --- what is drawn --------------------------------------------------------------------------


def test_frame_format(table, physics):
    config = CameraConfig(width=320, height=200, noise_stddev=2.0, motion_blur=True)
    for frame in (
        SyntheticCamera(table, config).capture(physics),
        SyntheticCamera(table).render(physics),
    ):
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        assert frame.flags.c_contiguous
    assert SyntheticCamera(table, config).render(physics).shape == (200, 320, 3)


@pytest.mark.parametrize(
    'position',
    [(0.60, 0.34), (0.03, 0.05), (1.17, 0.64), (0.30, 0.50), (0.95, 0.12), (0.451, 0.2777)],
)
def test_ball_is_drawn_where_it_is(table, physics, position):
    lift_all_rods(table, physics)
    physics.set_ball(*position)
    camera = SyntheticCamera(table)
    mask = ball_mask(camera.render(physics))
    found = camera.calibration.pixel_to_table(centroid(mask))
    assert np.abs(found - position).max() < 3e-3
    radius_px = table.ball.radius * camera.calibration.homography[0, 0]
    assert np.count_nonzero(mask) == pytest.approx(np.pi * radius_px**2, rel=0.2)


def test_ball_next_to_lowered_feet_is_found(table, physics):
    """Rods in their default BLOCK position: a ball between players is not hidden by them."""
    physics.set_ball(table.rod_x(Team.HOME, 2) + 0.04, table.field.width / 2 + 0.06)
    camera = SyntheticCamera(table)
    found = camera.calibration.pixel_to_table(centroid(ball_mask(camera.render(physics))))
    assert np.abs(found - physics.ball_state()[:2]).max() < 3e-3


@pytest.mark.parametrize('position', [(-0.05, 0.34), (1.25, 0.34), (5.0, -3.0), (-40.0, 9.0)])
def test_ball_out_of_view_leaves_no_blob(table, physics, position):
    """A ball in a goal pocket (under the end board) or far off the table is not drawn."""
    lift_all_rods(table, physics)
    physics.set_ball(*position, 3.0, 1.0)
    for config in (CameraConfig(), CameraConfig(motion_blur=True)):
        assert np.count_nonzero(ball_mask(SyntheticCamera(table, config).render(physics))) == 0


def foot_pixels(camera: SyntheticCamera, physics: TablePhysics, team: Team, rod: int):
    centres = camera.calibration.table_to_pixel(physics.foot_positions(team, rod))
    return np.rint(centres).astype(int)


def test_lowered_feet_are_drawn_and_lifted_feet_are_not_filled(table, physics):
    camera = SyntheticCamera(table)
    physics.set_ball(-1.0, -1.0)  # out of view
    frame = camera.render(physics)
    for team in Team:
        for rod in range(ROD_COUNT):
            for u, v in foot_pixels(camera, physics, team, rod):
                assert tuple(frame[v, u]) == TEAM_BGR[team]
    physics.set_joints(
        Team.HOME, np.zeros(ROD_COUNT), np.full(ROD_COUNT, table.spin_presets.avoid)
    )
    assert not physics.feet_down()[Team.HOME].any() and physics.feet_down()[Team.AWAY].all()
    frame = camera.render(physics)
    for rod in range(ROD_COUNT):
        for u, v in foot_pixels(camera, physics, Team.HOME, rod):
            assert tuple(frame[v, u]) == FIELD_BGR
        for u, v in foot_pixels(camera, physics, Team.AWAY, rod):
            assert tuple(frame[v, u]) == TEAM_BGR[Team.AWAY]


def test_lifted_feet_never_hide_the_ball(table, physics):
    lift_all_rods(table, physics)
    camera = SyntheticCamera(table)
    foot = physics.foot_positions(Team.HOME, 2)[1]
    physics.set_ball(*foot)
    mask = ball_mask(camera.render(physics))
    assert np.abs(camera.calibration.pixel_to_table(centroid(mask)) - foot).max() < 3e-3
    radius_px = table.ball.radius * camera.calibration.homography[0, 0]
    assert np.count_nonzero(mask) == pytest.approx(np.pi * radius_px**2, rel=0.2)


# --- latency, noise, blur -------------------------------------------------------------------


def test_latency_returns_the_frame_from_n_frames_earlier(table, physics):
    lift_all_rods(table, physics)
    positions = [(0.30, 0.20), (0.45, 0.30), (0.60, 0.40), (0.75, 0.50), (0.90, 0.55)]
    fresh = SyntheticCamera(table)
    lagged = SyntheticCamera(table, CameraConfig(latency_frames=2))
    truth, delayed = [], []
    for position in positions:
        physics.set_ball(*position)
        truth.append(fresh.capture(physics))
        delayed.append(lagged.capture(physics))
    # Until two frames exist the oldest one is repeated; then always two moves behind.
    for index, frame in enumerate(delayed):
        np.testing.assert_array_equal(frame, truth[max(0, index - 2)])
    found = lagged.calibration.pixel_to_table(centroid(ball_mask(delayed[3])))
    assert np.abs(found - positions[1]).max() < 3e-3
    assert len({id(frame) for frame in delayed}) == len(delayed), 'every frame a new array'
    lagged.reset()
    np.testing.assert_array_equal(lagged.capture(physics), truth[-1])
    assert lagged.latency == pytest.approx(2 / table.physics.rate)


def test_noise_is_seeded_and_has_the_configured_strength(table, physics):
    lift_all_rods(table, physics)
    physics.set_ball(0.6, 0.2)
    config = CameraConfig(noise_stddev=4.0)
    clean = SyntheticCamera(table).render(physics)
    first = [SyntheticCamera(table, config, seed=7).capture(physics) for _ in range(2)]
    np.testing.assert_array_equal(first[0], first[1])
    camera = SyntheticCamera(table, config, seed=7)
    sequence = [camera.capture(physics) for _ in range(3)]
    np.testing.assert_array_equal(sequence[0], first[0])
    assert not np.array_equal(sequence[0], sequence[1]), 'fresh noise every frame'
    other = SyntheticCamera(table, config, seed=8).capture(physics)
    assert not np.array_equal(other, first[0])
    camera.reset(seed=7)
    np.testing.assert_array_equal(camera.capture(physics), first[0])
    # Statistics on a patch of bare field (between a rod and the centre line).
    u, v = np.rint(camera.calibration.table_to_pixel((0.5625, 0.5))).astype(int)
    patch = np.s_[v - 20 : v + 20, u - 10 : u + 10]
    assert (clean[patch] == FIELD_BGR).all()
    error = sequence[2][patch].astype(float) - clean[patch]
    assert abs(error.mean()) < 0.5
    assert error.std() == pytest.approx(config.noise_stddev, rel=0.1)


def test_zero_noise_gives_the_clean_frame(table, physics):
    physics.set_ball(0.6, 0.2)
    frames = [
        SyntheticCamera(table, CameraConfig(noise_stddev=0.0), seed=s).capture(physics)
        for s in (1, 2)
    ]
    np.testing.assert_array_equal(frames[0], frames[1])
    u, v = np.rint(SyntheticCamera(table).calibration.table_to_pixel((0.6, 0.5))).astype(int)
    assert tuple(frames[0][v, u - 20]) == FIELD_BGR


@pytest.mark.parametrize(('velocity', 'axis'), [((5.0, 0.0), 0), ((0.0, -5.0), 1)])
def test_motion_blur_smears_a_fast_ball_along_its_motion(table, physics, velocity, axis):
    lift_all_rods(table, physics)
    position = (0.60, 0.20)
    blurred = SyntheticCamera(table, CameraConfig(motion_blur=True))
    physics.set_ball(-1.0, -1.0)
    empty = blurred.render(physics)

    physics.set_ball(*position)
    still = changed(blurred.render(physics), empty)
    width, height = extent(still)
    assert abs(width - height) <= 1, 'a still ball stays round'

    physics.set_ball(*position, *velocity)
    frame = blurred.render(physics)
    smear = changed(frame, empty)
    size = extent(smear)
    along, across = size[axis], size[1 - axis]
    assert along > 1.4 * across
    assert across == pytest.approx(extent(still)[1 - axis], abs=1)
    calibration = blurred.calibration
    travel_px = np.hypot(*velocity) * blurred.config.exposure * calibration.homography[0, 0]
    assert along == pytest.approx(extent(still)[axis] + travel_px, abs=3)
    # Centred on the ball's current position.
    assert np.abs(calibration.pixel_to_table(centroid(smear)) - position).max() < 3e-3
    # Without blur the same fast ball is sharp and round.
    sharp = SyntheticCamera(table, dataclasses.replace(blurred.config, motion_blur=False))
    np.testing.assert_array_equal(changed(sharp.render(physics), empty), still)
