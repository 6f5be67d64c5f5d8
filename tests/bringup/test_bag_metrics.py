"""foosball metrics: a match rebuilt from a bag's /game/state and /ball gives the metrics of
the in-process record it came from (no ROS processes: the bags are written here)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from bringup_support import match_messages, run_foosball, write_bag

from foosball_bringup.bag import BagError, local_typestore
from foosball_bringup.bag_metrics import game_metrics, recorded_games
from foosball_core.table import Team, load_table
from foosball_evaluation.metrics import team_metrics
from foosball_sim.match import run_match
from foosball_sim.policies import ScriptedPolicy, TrackingBlocker

DECISION_FIELDS = ('decision_p50_ms', 'decision_p99_ms', 'decision_max_ms')


@pytest.fixture(scope='module')
def table():
    return load_table()


@pytest.fixture(scope='module')
def record(table):
    """A short game with goals: scripted attacker against a blocker."""
    for seed in range(20):
        result = run_match(ScriptedPolicy(table), TrackingBlocker(table), seed=seed, table=table,
                           time_limit=6.0)
        if sum(result.score) >= 1:
            return result
    pytest.fail('no seed gave a goal')


def without_decisions(metrics) -> dict:
    values = metrics.as_dict() if hasattr(metrics, 'as_dict') else dict(metrics)
    return {k: v for k, v in values.items() if k not in DECISION_FIELDS}


def test_metrics_from_a_bag_equal_the_in_process_record(tmp_path, table, record):
    store = local_typestore()
    dt = 1.0 / table.physics.rate
    write_bag(tmp_path / 'bag', match_messages(store, record, dt),
              {'home_agent': 'scripted', 'away_agent': 'blocker', 'seed': str(record.seed)})
    (game,) = recorded_games(tmp_path / 'bag')
    assert game.complete and game.finished
    rebuilt = game.record
    assert rebuilt.score == record.score
    assert rebuilt.time_limit == record.time_limit and rebuilt.goal_limit == record.goal_limit
    assert rebuilt.duration == pytest.approx(record.duration)
    for team in Team:
        assert rebuilt.goal_times[team] == pytest.approx(record.goal_times[team])
    assert np.array_equal(rebuilt.ball_trace, record.ball_trace)
    assert rebuilt.names == ('scripted', 'blocker') and rebuilt.seed == record.seed
    for team in Team:
        ours = team_metrics(rebuilt, team, table.field.length)
        theirs = team_metrics(record, team, table.field.length)
        assert without_decisions(ours) == pytest.approx(without_decisions(theirs))
        # Response times: 0.2 ms (home) and 0.4 ms (away) after each state, as written.
        assert ours.decision_p50_ms == pytest.approx(0.2 * (team + 1))


def test_the_cli_prints_a_table_and_json(tmp_path, table, record):
    write_bag(tmp_path / 'bag', match_messages(local_typestore(), record,
                                               1.0 / table.physics.rate))
    text = run_foosball('metrics', str(tmp_path / 'bag'))
    assert text.returncode == 0, text.stderr
    home, away = record.score
    assert f'home (home) {home}:{away} away (away)' in text.stdout
    assert 'dominance' in text.stdout and 'average goal speed' in text.stdout
    assert '[complete]' in text.stdout
    data = json.loads(run_foosball('metrics', str(tmp_path / 'bag'), '--json').stdout)
    assert len(data) == 1 and data[0]['score'] == [home, away]
    expected = team_metrics(record, Team.HOME, table.field.length)
    assert data[0]['teams']['home']['dominance'] == pytest.approx(expected.dominance)
    assert data[0]['teams']['home']['average_goal_speed'] == pytest.approx(
        expected.average_goal_speed)


def test_a_reset_starts_a_second_game_and_gaps_are_reported(tmp_path, table, record):
    store = local_typestore()
    dt = 1.0 / table.physics.rate
    short = replace(record, ball_trace=record.ball_trace[:120], goal_times=([], []),
                    score=(0, 0), duration=120 * dt)
    first = match_messages(store, short, dt, skip_ball=(5, 6))
    # After /game/reset the step restarts at 0 and the stamps go on (sim_node's clock).
    second = match_messages(store, record, dt, start_ns=2 * 10**18, step_offset=121)
    write_bag(tmp_path / 'bag', first + second)
    games = recorded_games(tmp_path / 'bag')
    assert len(games) == 2
    assert games[0].missing_ball == 2 and not games[0].complete
    assert games[0].record.score == (0, 0) and games[0].last_step == 120
    assert games[1].complete and games[1].record.score == record.score
    assert np.array_equal(games[1].record.ball_trace, record.ball_trace)
    metrics = game_metrics(games[0], table.field.length)
    assert metrics['missing_ball'] == 2 and metrics['complete'] is False


def test_a_bag_without_the_game_state_is_refused(tmp_path):
    store = local_typestore()
    ball = store.types['foosball_interfaces/msg/BallState']
    header = store.types['std_msgs/msg/Header']
    time = store.types['builtin_interfaces/msg/Time']
    write_bag(tmp_path / 'bag', [('/ball', 'foosball_interfaces/msg/BallState', ball(
        header=header(stamp=time(sec=0, nanosec=0), frame_id='table'), x=0.6, y=0.34, vx=0.0,
        vy=0.0, visible=True, position_stddev=0.0), 1)])
    with pytest.raises(BagError, match='no /game/state messages'):
        recorded_games(tmp_path / 'bag')
    result = run_foosball('metrics', str(tmp_path / 'bag'))
    assert result.returncode == 1 and 'no /game/state messages' in result.stderr
    assert 'Traceback' not in result.stderr
