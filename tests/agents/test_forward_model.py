"""The planners' forward model agrees with the pymunk simulator."""

from __future__ import annotations

import numpy as np
import pytest

from foosball_agents.forward_model import (
    P_FREE_X0,
    P_FREE_X1,
    P_FREE_Y1,
    ForwardModel,
    free_box,
)
from foosball_core.table import Team, load_table
from foosball_evaluation.fidelity import position_errors, sample_states


@pytest.fixture(scope='module')
def table():
    return load_table()


def test_forward_model_follows_the_simulator_over_a_quarter_second(table):
    errors = position_errors(table, count=200, horizon=0.25, seed=1)
    # Measured (2026-12-24): 95.5 % of these states within 1 cm, 90 % within 1 mm, median
    # 1.9 um (free rolls differ only by the rounding of other substep counts: the model's rule
    # skips rods out of the ball's reach); the rest are collisions, resolved in fewer substeps
    # and in another order (docs/physics.md).
    assert np.mean(errors <= 0.01) >= 0.95, f'only {np.mean(errors <= 0.01):.0%} within 1 cm'
    assert np.median(errors) < 1e-5


def test_rollout_candidates_are_independent(table):
    model = ForwardModel(table)
    observation = sample_states(table, 1, seed=4)[0]
    rng = np.random.default_rng(0)
    targets = np.concatenate([rng.uniform(-0.1, 0.1, (5, 4)),
                              rng.choice(table.spin_presets.as_array(), (5, 4))], axis=1)
    together = model.rollout(observation, targets[:, None, :], 30).ball
    alone = np.array([model.rollout(observation, t[None, None, :], 30).ball[0]
                      for t in targets])
    np.testing.assert_array_equal(together, alone)


def test_candidates_share_the_reference_future_until_the_ball_nears_a_rod_they_change(table):
    """The kernel rolls the last candidate first and shares its future with the others up to
    the frame the ball nears a rod where they differ (all of it where it never does): rolled
    one by one (each its own reference, nothing shared), every future must be the same to the
    bit."""
    model = ForwardModel(table)
    rng = np.random.default_rng(7)
    low, high = model.bounds
    for index, observation in enumerate(sample_states(table, 120, seed=8)):
        targets = np.repeat(rng.uniform(low, high, (1, 3, 8)), 9, axis=0)
        for row in range(8):  # one rod changed (slide and spin, at a random step on)
            rod, step = row % 4, rng.integers(0, 3)
            for joint in (rod, 4 + rod):
                targets[row, step:, joint] = rng.uniform(low[joint], high[joint])
        opponent = None if index % 2 else np.zeros(8)
        together = model.rollout(observation, targets, 30, opponent)
        for row in range(len(targets)):
            alone = model.rollout(observation, targets[row:row + 1], 30, opponent)
            np.testing.assert_array_equal(together.ball[row], alone.ball[0])
            assert together.goals_for[row] == alone.goals_for[0]
            assert together.goals_against[row] == alone.goals_against[0]


def test_a_free_ball_heading_into_the_goal_counts_as_scored(table):
    model = ForwardModel(table)
    observation = sample_states(table, 1, seed=2)[0]
    observation.ball_position = np.array([1.1, table.field.width / 2])
    observation.ball_velocity = np.array([3.0, 0.0])
    observation.opponent.spin[:] = table.spin_presets.avoid  # the keeper lifted
    hold = np.concatenate([observation.own.slide, np.full(4, table.spin_presets.avoid)])
    result = model.rollout(observation, hold[None, None, :], 30)
    assert result.goals_for[0] == 1 and result.goals_against[0] == 0
    observation.ball_velocity = np.array([-3.0, 0.0])
    observation.ball_position = np.array([0.1, table.field.width / 2])
    result = model.rollout(observation, hold[None, None, :], 30)
    assert result.goals_against[0] == 1


def test_opponent_feet_sit_at_the_opponent_rods_in_the_team_frame(table):
    model = ForwardModel(table)
    observation = sample_states(table, 1, seed=3)[0]
    observation.opponent.spin[:] = 0.0
    observation.opponent.slide[:] = 0.0
    feet, down = model.opponent_feet(observation)
    assert set(np.round(feet[:, 0], 6)) == set(np.round(table.rod_x_table[Team.AWAY], 6))
    assert down.all()


def test_the_reach_boxes_skip_only_walls_the_ball_cannot_touch(table):
    """Each wall's reach box and the free box (cheap tests before the exact one) change no
    rollout: the same rollouts with the reach boxes infinite and no free box, from states with
    the ball near the walls."""
    model, unboxed = ForwardModel(table), ForwardModel(table)
    unboxed._walls[:, [5, 7]] = -np.inf
    unboxed._walls[:, [6, 8]] = np.inf
    unboxed._params[P_FREE_X0:P_FREE_Y1 + 1] = [1.0, -1.0, 1.0, -1.0]  # empty
    assert model._params[P_FREE_X0] < model._params[P_FREE_X1]  # this table has one
    rng = np.random.default_rng(5)
    low, high = model.bounds
    targets = rng.uniform(low, high, (12, 1, 8))
    radius, field = table.ball.radius, table.field
    for observation in sample_states(table, 20, seed=6):
        # along a side wall, into a corner or a goal mouth, fast
        observation.ball_position = np.array(
            [rng.uniform(0, field.length), rng.choice([radius, field.width - radius])])
        observation.ball_velocity = rng.uniform(-4, 4, 2)
        boxed, exact = model.rollout(observation, targets, 30), unboxed.rollout(
            observation, targets, 30)
        np.testing.assert_array_equal(boxed.ball, exact.ball)
        np.testing.assert_array_equal(boxed.goals_for, exact.goals_for)
        np.testing.assert_array_equal(boxed.goals_against, exact.goals_against)


def test_the_free_box_meets_no_wall_and_reaches_each_wall_it_faces(table):
    """A ball strictly inside the free box is out of every wall's reach box, and each side of
    the box lies on a reach box's edge (it could not be pushed out: the box is not needlessly
    small); where the walls leave no room it holds nothing."""
    model = ForwardModel(table)
    boxes = model._walls[:, 5:9]
    x0, x1, y0, y1 = model._params[P_FREE_X0:P_FREE_Y1 + 1]
    assert x0 < x1 and y0 < y1
    meets = (boxes[:, 1] > x0) & (boxes[:, 0] < x1) & (boxes[:, 3] > y0) & (boxes[:, 2] < y1)
    assert not meets.any()
    for side, edge in ((0, x0), (1, x1), (2, y0), (3, y1)):
        grown = [x0, x1, y0, y1]
        grown[side] += -1e-6 if side in (0, 2) else 1e-6
        gx0, gx1, gy0, gy1 = grown
        assert ((boxes[:, 1] > gx0) & (boxes[:, 0] < gx1) & (boxes[:, 3] > gy0)
                & (boxes[:, 2] < gy1)).any(), f'side {side} at {edge} could move out'
    # this table's walls lie outside the field: the band is a ball radius, not the reach
    radius = table.ball.radius
    np.testing.assert_allclose([x0, y0], [radius, radius], atol=1e-12)
    everywhere = np.array([[-1.0, 2.0, 0.2, 0.5], [-1.0, 2.0, -1.0, 0.3], [-1.0, 2.0, 0.4, 2.0]])
    assert list(free_box(everywhere, 1.2, 0.68)) == [1.0, -1.0, 1.0, -1.0]


def test_an_opponent_held_at_its_targets_is_the_static_opponent(table):
    model = ForwardModel(table)
    rng = np.random.default_rng(7)
    low, high = model.bounds
    targets = rng.uniform(low, high, (8, 1, 8))
    for observation in sample_states(table, 10, seed=8):
        observation.opponent.slide_velocity[:] = 0.0
        observation.opponent.spin_velocity[:] = 0.0
        opponent = observation.opponent
        still = model.rollout(observation, targets, 30)
        held = model.rollout(observation, targets, 30,
                             np.concatenate([opponent.slide, opponent.spin]))
        np.testing.assert_array_equal(still.ball, held.ball)
        np.testing.assert_array_equal(still.goals_for, held.goals_for)


def test_an_opponent_that_moves_to_its_targets_blocks_a_shot_the_static_one_lets_in(table):
    model = ForwardModel(table)
    observation = sample_states(table, 1, seed=2)[0]
    length, width = table.field.length, table.field.width
    observation.ball_position = np.array([length - 0.4, width / 2])
    observation.ball_velocity = np.array([1.5, 0.0])  # straight at the opponent's goal
    opponent = observation.opponent
    opponent.slide[:] = table.slide_travel  # every rod pushed to one side, feet down
    opponent.spin[:] = 0.0
    opponent.slide_velocity[:] = 0.0
    opponent.spin_velocity[:] = 0.0
    hold = np.concatenate([observation.own.slide, np.full(4, table.spin_presets.avoid)])
    static = model.rollout(observation, hold[None, None, :], 60)
    assert static.goals_for[0] == 1
    centred = model.rollout(observation, hold[None, None, :], 60, np.zeros(8))
    assert centred.goals_for[0] == 0 and centred.ball[0, 2] < 0  # sent back
    motion = model.opponent_motion(observation, np.zeros(8), 60)
    feet_y = motion.y[:, 0]  # the goalkeeper's foot, from one side to the centre (the
    assert feet_y[0] < width / 2 - 0.3  # joint law overshoots by 7 mm, then settles)
    assert abs(feet_y[-1] - width / 2) < 1e-6 and feet_y.max() < width / 2 + 0.01
