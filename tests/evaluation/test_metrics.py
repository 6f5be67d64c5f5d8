"""Metrics computed by hand on small synthetic match records."""

from __future__ import annotations

import numpy as np
import pytest

from foosball_core.table import Team
from foosball_evaluation.metrics import average_goal_speed, team_metrics
from foosball_sim.match import MatchRecord


def record(goals_home, goals_away, trace_x, time_limit=120.0) -> MatchRecord:
    trace = np.column_stack([trace_x, np.full(len(trace_x), 0.34)]).astype(np.float32)
    return MatchRecord(seed=0, time_limit=time_limit, goal_limit=10,
                       score=(len(goals_home), len(goals_away)),
                       goal_times=(list(goals_home), list(goals_away)), ball_trace=trace,
                       decision_times=np.array([[0.001, 0.002, 0.003, 0.004]] * 2),
                       duration=time_limit)


def test_average_goal_speed_by_hand():
    # Scored at 20 s and 100 s, received at 60 s, in a 120 s game:
    # (120 - 20) + (120 - 100) - (120 - 60) = 100 + 20 - 60 = 60.
    assert average_goal_speed([20.0, 100.0], [60.0], 120.0) == pytest.approx(60.0)
    assert average_goal_speed([], [], 120.0) == 0.0


def test_metrics_from_each_side_of_a_record():
    game = record([20.0, 100.0], [60.0], trace_x=[0.3, 0.6, 0.9, 1.2])
    home = team_metrics(game, Team.HOME)
    away = team_metrics(game, Team.AWAY)
    assert (home.result, home.goals_for, home.goals_against) == ('win', 2, 1)
    assert (away.result, away.goals_for, away.goals_against) == ('loss', 1, 2)
    assert home.average_goal_speed == pytest.approx(60.0)
    assert away.average_goal_speed == pytest.approx(-60.0)
    # Mean x = 0.75 m of 1.2 m: 0.625 for home, 0.375 for away.
    assert home.dominance == pytest.approx(0.625)
    assert away.dominance == pytest.approx(0.375)
    assert home.decision_max_ms == pytest.approx(4.0)
    assert home.decision_p50_ms == pytest.approx(2.5)


def test_a_goalless_game_is_a_draw():
    game = record([], [], trace_x=[0.6, 0.6])
    assert team_metrics(game, Team.HOME).result == 'draw'
    assert team_metrics(game, Team.HOME).dominance == pytest.approx(0.5)
