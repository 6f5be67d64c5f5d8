"""The constant-velocity filter: convergence on a straight roll, recovery after a bounce, a
kick and an occlusion, a growing uncertainty while the ball is hidden."""

from __future__ import annotations

import math

import numpy as np
import pytest

from foosball_vision.kalman import BallFilter, FilterConfig

DT = 1 / 120
NOISE = 0.0005  # m, measurement noise per axis (a quarter pixel at 640 x 360)


def roll(x0, y0, vx, vy, frames, deceleration=0.2):
    """(frames, 4) true states of a ball rolling straight and slowing down."""
    speed0 = math.hypot(vx, vy)
    ux, uy = vx / speed0, vy / speed0
    t = np.arange(frames) * DT
    speed = np.maximum(speed0 - deceleration * t, 0.0)
    travelled = speed0 * t - 0.5 * deceleration * t**2
    return np.stack([x0 + ux * travelled, y0 + uy * travelled, ux * speed, uy * speed], axis=1)


def feed(kalman: BallFilter, states: np.ndarray, rng, start: float = 0.0,
         hidden: range = range(0)) -> list[tuple[float, float, float, float, float, bool]]:
    """Run the filter over true states; returns per frame (x, y, vx, vy, stddev, reinit)."""
    out = []
    for k, (x, y, _, _) in enumerate(states):
        t = start + k * DT
        kalman.predict(t)
        if k in hidden:
            kalman.miss()
        else:
            kalman.update(x + rng.normal(0, NOISE), y + rng.normal(0, NOISE), t=t)
        out.append((kalman.x, kalman.y, kalman.vx, kalman.vy, kalman.position_stddev,
                    kalman.reinitialised))
    return out


def test_velocity_converges_on_a_straight_roll():
    rng = np.random.default_rng(0)
    truth = roll(0.2, 0.5, 1.5, -0.4, 90)
    out = np.array(feed(BallFilter(), truth, rng))
    error_v = np.hypot(*(out[:, 2:4] - truth[:, 2:4]).T)
    error_p = np.hypot(*(out[:, :2] - truth[:, :2]).T)
    assert error_v[0] > 1.0  # the first measurement says nothing of the velocity ...
    assert error_v[30:].max() < 0.1  # ... a quarter of a second later it is known
    assert np.median(error_v[30:]) < 0.04
    assert error_p[10:].max() < 0.0015
    # Smoother than the measurements (their median 2-D error is 1.18 NOISE).
    assert np.median(error_p[10:]) < 0.95 * 1.18 * NOISE
    assert not out[1:, 5].any()  # never mistaken for a bounce


def test_recovers_after_a_bounce_off_a_wall():
    rng = np.random.default_rng(1)
    restitution, wall = 0.7, 1.2 - 0.0175
    truth = []
    x, y, vx, vy = 0.9, 0.3, 3.0, 0.8
    for _ in range(60):
        truth.append((x, y, vx, vy))
        x, y = x + vx * DT, y + vy * DT
        if x > wall:
            x, vx = wall - restitution * (x - wall), -restitution * vx
    truth = np.array(truth)
    bounce = int(np.argmax(truth[:, 2] < 0))
    out = np.array(feed(BallFilter(), truth, rng))
    assert out[bounce:bounce + 2, 5].any()  # the gate saw it
    error_v = np.hypot(*(out[:, 2:4] - truth[:, 2:4]).T)
    assert error_v[bounce - 5:bounce].max() < 0.1  # converged before
    assert error_v[bounce + 3:].max() < 0.15  # and a few frames after
    assert np.hypot(*(out[bounce:, :2] - truth[bounce:, :2]).T).max() < 0.003


def test_recovers_after_a_kick_and_a_ball_put_back():
    rng = np.random.default_rng(2)
    slow = roll(0.3, 0.3, 0.3, 0.0, 30)
    kicked = roll(slow[-1, 0] + 5.0 * DT, 0.3, 5.0, 1.0, 30)
    kalman = BallFilter()
    feed(kalman, slow, rng)
    out = np.array(feed(kalman, kicked, rng, start=30 * DT))
    assert out[0, 5]
    assert np.hypot(*(out[3:, 2:4] - kicked[3:, 2:4]).T).max() < 0.15
    # Kickoff: the ball reappears at the centre at once; an implausible jump has no velocity.
    kalman.predict(61 * DT)
    kalman.update(0.6, 0.34, t=61 * DT)
    assert kalman.reinitialised and (kalman.x, kalman.y) == (0.6, 0.34)
    assert (kalman.vx, kalman.vy) == (0.0, 0.0)


def test_predicts_through_a_short_occlusion():
    rng = np.random.default_rng(3)
    truth = roll(0.2, 0.2, 2.0, 1.0, 80)
    hidden = range(40, 52)  # 100 ms under a player
    out = np.array(feed(BallFilter(), truth, rng, hidden=hidden))
    error_p = np.hypot(*(out[:, :2] - truth[:, :2]).T)
    stddev = out[:, 4]
    assert np.all(np.diff(stddev[hidden.start - 1:hidden.stop]) > 0)  # growing while hidden
    assert error_p[hidden.start:hidden.stop].max() < 0.004
    assert not out[hidden.stop:, 5].any()  # picked up again without a restart
    assert error_p[hidden.stop + 5:].max() < 0.0015
    assert stddev[-1] < stddev[hidden.stop - 1]


def test_long_hidden_ball_stops_and_is_finally_dropped():
    config = FilterConfig(coast_time=0.1, lost_time=0.5, max_position_stddev=0.5)
    kalman = BallFilter(config, bounds=(0.0, 1.2, 0.0, 0.68))
    rng = np.random.default_rng(4)
    feed(kalman, roll(0.5, 0.3, 2.0, 0.0, 20), rng)
    last_fix = kalman.last_fix
    previous = kalman.position_stddev
    for k in range(1, 50):
        kalman.predict(last_fix + k * DT)
        kalman.miss()
        assert kalman.position_stddev >= previous
        previous = kalman.position_stddev
        if k * DT > config.coast_time:
            assert (kalman.vx, kalman.vy) == (0.0, 0.0)
        assert 0.0 <= kalman.x <= 1.2
    kalman.predict(last_fix + 0.6)
    assert not kalman.initialised
    assert kalman.position_stddev == pytest.approx(0.5)
    kalman.update(0.1, 0.1, t=last_fix + 0.61)  # a new track
    assert kalman.initialised and not kalman.reinitialised
    assert (kalman.x, kalman.y, kalman.vx, kalman.vy) == (0.1, 0.1, 0.0, 0.0)


def test_bounds_stop_a_coasting_prediction_at_the_wall():
    kalman = BallFilter(FilterConfig(coast_time=1.0), bounds=(0.0, 1.2, 0.0, 0.68))
    kalman.update(1.19, 0.3, t=0.0)
    kalman.predict(DT)
    kalman.update(1.195, 0.3)
    for k in range(2, 30):
        kalman.predict(k * DT)
        kalman.miss()
    assert kalman.x == 1.2 and kalman.vx == 0.0


@pytest.mark.parametrize('values', [{'gate_sigma': 0}, {'max_speed': float('inf')},
                                    {'measurement_stddev': 'small'}, {'q': 1.0}])
def test_bad_filter_config_is_an_error(values):
    with pytest.raises(ValueError):
        FilterConfig.from_dict(values)
