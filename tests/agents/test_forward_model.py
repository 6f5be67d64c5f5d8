"""The planners' forward model agrees with the pymunk simulator."""

from __future__ import annotations

import numpy as np
import pytest

from foosball_agents.forward_model import ForwardModel
from foosball_core.table import Team, load_table
from foosball_evaluation.fidelity import position_errors, sample_states


@pytest.fixture(scope='module')
def table():
    return load_table()


def test_forward_model_follows_the_simulator_over_a_quarter_second(table):
    errors = position_errors(table, count=200, horizon=0.25, seed=1)
    # Measured: 99% of states within 1 cm, median 0 (free rolls agree to the bit);
    # the rest are collisions resolved in a different order (docs/physics.md).
    assert np.mean(errors <= 0.01) >= 0.95, f'only {np.mean(errors <= 0.01):.0%} within 1 cm'
    assert np.median(errors) < 1e-6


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
