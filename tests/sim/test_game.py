"""Game rules (kickoff, goals, stall reset, limits), determinism and mirror symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from foosball_core.table import ROD_COUNT, Team, ball_to_team_frame, load_table
from foosball_core.types import Observation, Phase, RodTargets
from foosball_sim.game import Game
from foosball_sim.match import run_match
from foosball_sim.policies import HoldPolicy, ScriptedPolicy, TrackingBlocker


@pytest.fixture(scope='module')
def table():
    return load_table()


def lifted(table) -> RodTargets:
    return RodTargets.hold(spin=table.spin_presets.avoid)


def lift_everything(game: Game) -> None:
    for team in Team:
        game.physics.set_joints(team, np.zeros(ROD_COUNT),
                                np.full(ROD_COUNT, game.table.spin_presets.avoid))
        game.set_targets(team, lifted(game.table))


def test_kickoff_pushes_the_ball_from_the_centre_in_a_seeded_direction(table):
    directions = set()
    for seed in range(5):
        game = Game(table, seed)
        x, y, vx, vy = game.physics.ball_state()
        assert (x, y) == table.field.centre
        assert math.hypot(vx, vy) == pytest.approx(table.rules.kickoff_speed)
        assert game.phase == Phase.KICKOFF
        directions.add(round(math.atan2(vy, vx), 6))
        assert Game(table, seed).physics.ball_state() == (x, y, vx, vy)
    assert len(directions) == 5


@pytest.mark.parametrize(('goal_x', 'scorer'), [(0.05, Team.AWAY), (1.15, Team.HOME)])
def test_a_goal_counts_once_and_restarts_from_kickoff(table, goal_x, scorer):
    game = Game(table, seed=1)
    lift_everything(game)
    towards = -1.0 if goal_x < 0.6 else 1.0
    game.physics.set_ball(goal_x, table.field.width / 2, towards * 1.5, 0.0)
    phases = [game.step().phase for _ in range(120)]
    assert game.score[scorer] == 1 and game.score[scorer.opponent] == 0
    assert phases.count(Phase.GOAL) == 1
    # The whole ball had to cross: not before its trailing edge passed the line.
    goal_step = phases.index(Phase.GOAL)
    assert goal_step >= round((abs(goal_x - (0 if towards < 0 else table.field.length))
                               + table.ball.radius) / 1.5 / game.dt) - 2


def test_a_ball_against_the_wall_beside_the_mouth_is_no_goal(table):
    game = Game(table, seed=1)
    lift_everything(game)
    y0, _ = table.field.goal_y_range
    game.physics.set_ball(0.1, y0 - 2 * table.ball.radius, -2.0, 0.0)
    for _ in range(240):
        game.step()
    assert game.score == [0, 0]


def test_stall_resets_to_kickoff_after_the_configured_time(table):
    game = Game(table, seed=2)
    lift_everything(game)
    game.physics.set_ball(0.3, 0.3, 0.0, 0.0)
    stall_steps = round(table.rules.stall_time / game.dt)
    phases = [game.step().phase for _ in range(stall_steps + 5)]
    # The first step re-anchors the stall detector at the placed ball; stall_steps later it
    # fires.
    assert Phase.STALL_RESET not in phases[:stall_steps]
    assert phases.index(Phase.STALL_RESET) == stall_steps
    x, y, vx, vy = game.physics.ball_state()
    assert math.hypot(x - 0.6, y - 0.34) < 0.05 and math.hypot(vx, vy) > 0.5


def test_time_limit_ends_the_game(table):
    record = run_match(HoldPolicy(), HoldPolicy(), seed=3, table=table, time_limit=2.0)
    assert record.steps == 240 and record.duration == pytest.approx(2.0)


def test_goal_limit_ends_the_game(table):
    game = Game.with_limits(table, seed=1, goal_limit=1)
    lift_everything(game)
    game.physics.set_ball(1.15, table.field.width / 2, 1.5, 0.0)
    for _ in range(120):
        game.step()
    assert game.finished and game.score == [1, 0]
    assert game.step().phase == Phase.FINISHED


def test_same_seed_same_game_bit_for_bit(table):
    def play(seed):
        return run_match(ScriptedPolicy(table), TrackingBlocker(table), seed=seed, table=table,
                         time_limit=20.0)

    first, second, other = play(5), play(5), play(6)
    assert np.array_equal(first.ball_trace, second.ball_trace)
    assert first.score == second.score and first.goal_times == second.goal_times
    assert not np.array_equal(first.ball_trace[:600], other.ball_trace[:600])


class Shooter:
    """Aligns the attack rod's middle player with the ball, then swings it to SHOOT."""

    def __init__(self, table, wind_up_steps: int = 30) -> None:
        self.table = table
        self.wind_up_steps = wind_up_steps

    def act(self, observation: Observation) -> RodTargets:
        presets = self.table.spin_presets
        spin = np.full(ROD_COUNT, presets.avoid)
        spin[3] = presets.block if observation.step < self.wind_up_steps else presets.shoot
        slide = np.zeros(ROD_COUNT)
        slide[3] = observation.ball_position[1] - self.table.field.width / 2
        return RodTargets(slide, spin)


def play_shot(table, shooter: Team, ball_own_frame):
    """The shooter's team kicks a still ball placed in its own frame; the other team lifts."""
    game = Game(table, seed=0)
    lift_everything(game)
    x, y, vx, vy = ball_to_team_frame(table, shooter, *ball_own_frame)
    game.physics.set_ball(x, y, vx, vy)
    policies = {shooter: Shooter(table), shooter.opponent: HoldPolicy(table.spin_presets.avoid)}
    trace = []
    for _ in range(180):
        for team in Team:
            game.set_targets(team, policies[team].act(game.observe(team)))
        game.step()
        trace.append(ball_to_team_frame(table, shooter, *game.physics.ball_state()))
        if sum(game.score):
            break
    return game, np.array(trace)


def test_mirrored_shot_scores_for_either_team(table):
    rod_x = table.rod_x_own[3]
    ball = (rod_x + 0.035, 0.31, 0.0, 0.0)
    home_game, home_trace = play_shot(table, Team.HOME, ball)
    away_game, away_trace = play_shot(table, Team.AWAY, ball)
    assert home_game.score == [1, 0]
    assert away_game.score == [0, 1]
    # The same game seen from each shooter's own frame.
    assert len(home_trace) == len(away_trace)
    np.testing.assert_allclose(home_trace[:-1], away_trace[:-1], atol=1e-6)
