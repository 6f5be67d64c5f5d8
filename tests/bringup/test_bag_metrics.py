"""foosball metrics: a match rebuilt from a bag's /game/state and /ball gives the metrics of
the in-process record it came from; the per-step check of `foosball metrics` and `foosball
bag info --check` names the steps a topic lacks and fails (no ROS processes: the bags are
written here)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from bringup_support import match_messages, run_foosball, stamp, write_bag

from foosball_bag.bag import BagError, local_typestore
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
    write_bag(tmp_path / 'bag', match_messages(store, record, dt, all_states=True),
              {'home_agent': 'scripted', 'away_agent': 'blocker', 'seed': str(record.seed),
               'mode': 'lockstep'})
    (game,) = recorded_games(tmp_path / 'bag')
    assert game.complete and game.finished
    assert game.steps.answers_checked and game.steps.ok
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
        assert ours.decision_p50_ms == 0.0  # every answer written with decision_time 0
    # The answers come 0.2 ms (home) and 0.4 ms (away) after /game/state, 2 us after /clock.
    teams = game_metrics(game, table.field.length)['teams']
    assert teams['home']['response_p50_ms'] == pytest.approx(0.202)
    assert teams['away']['response_p50_ms'] == pytest.approx(0.402)


def known_timing_messages(store, dt: float) -> list:
    """A four-step lockstep game as sim_match records it: per step /clock, /table/state (what
    the agents answer), /ball, /rods/state, then both answers, then /game/state; each answer
    with a known decision time. Step 3's away answer is taken by the recorder before any
    message of its state; away's answers are stamped 1 ms after their state (a node clock)."""
    header = store.types['std_msgs/msg/Header']
    time_type = store.types['builtin_interfaces/msg/Time']
    ball_type = store.types['foosball_interfaces/msg/BallState']
    game_type = store.types['foosball_interfaces/msg/GameState']
    targets_type = store.types['foosball_interfaces/msg/RodTargets']
    joints_type = store.types['sensor_msgs/msg/JointState']
    messages = []
    for step in range(5):
        state_ns = round(step * dt * 1e9)
        stamped = header(stamp=time_type(**stamp(state_ns)), frame_id='table')
        clock_ns = 10**18 + step * 10_000_000  # the /clock of the step's state
        ball = ball_type(header=stamped, x=0.3, y=0.34, vx=0.0, vy=0.0, visible=True,
                         position_stddev=0.0)
        game = game_type(header=stamped, step=step, elapsed=step * dt, home_score=0,
                         away_score=0, phase=4 if step == 4 else (0 if step == 0 else 1),
                         time_limit=4 * dt, goal_limit=10)
        messages += [
            ('/clock', 'rosgraph_msgs/msg/Clock', store.types['rosgraph_msgs/msg/Clock'](
                clock=stamped.stamp), clock_ns),
            ('/table/state', 'foosball_interfaces/msg/TableState',
             store.types['foosball_interfaces/msg/TableState'](
                 ball=ball, game=game, position=np.zeros(16), velocity=np.zeros(16)),
             clock_ns + 5_000),
            ('/ball', 'foosball_interfaces/msg/BallState', ball, clock_ns + 10_000),
            ('/rods/state', 'sensor_msgs/msg/JointState', joints_type(
                header=stamped, name=['j'], position=np.zeros(1), velocity=np.zeros(1),
                effort=np.zeros(0)), clock_ns + 20_000),
            ('/game/state', 'foosball_interfaces/msg/GameState', game, clock_ns + 900_000)]
        if step == 4:
            break
        answers = (('/home/rod_targets', 0, stamped.stamp, 0.05e-3 * (step + 1),
                    clock_ns + 110_000),
                   ('/away/rod_targets', 1, time_type(**stamp(state_ns + 1_000_000)),
                    (0.3e-3, 0.1e-3, 0.7e-3, 0.2e-3)[step],
                    clock_ns - 5_000 if step == 3 else clock_ns + 250_000))
        for topic, team, answer_stamp, decision_time, bag_ns in answers:
            messages.append((topic, 'foosball_interfaces/msg/RodTargets', targets_type(
                header=header(stamp=answer_stamp, frame_id=''), team=team, step=step,
                slide=np.zeros(4), spin=np.zeros(4), decision_time=decision_time), bag_ns))
    return messages


def test_decision_and_response_times_are_those_recorded(tmp_path, table):
    """decision: the answers' decision_time; response: from the first recording of the
    answered state's stamp (its /clock) to the answer, 0 for an answer taken first."""
    write_bag(tmp_path / 'bag', known_timing_messages(local_typestore(), 1.0 / table.physics.rate),
              {'mode': 'lockstep'})
    (game,) = recorded_games(tmp_path / 'bag')
    assert game.complete
    record = game.record
    assert record.decision_times.tolist() == [[0.05e-3, 0.1e-3, 0.05e-3 * 3, 0.2e-3],
                                              [0.3e-3, 0.1e-3, 0.7e-3, 0.2e-3]]
    # Steps 1-3 (step 0 waits for the agents): home 110 us after /clock, away 250 us, and 0
    # for step 3's away answer, recorded 5 us before its state's /clock.
    assert record.extras['response_times'].tolist() == [[110e-6, 110e-6, 110e-6],
                                                        [250e-6, 250e-6, 0.0]]
    metrics = game_metrics(game, table.field.length)
    home, away = metrics['teams']['home'], metrics['teams']['away']
    assert (home['answers_before_state'], away['answers_before_state']) == (0, 1)
    assert (home['decision_max_ms'], away['decision_max_ms']) == (0.2, 0.7)
    assert home['decision_p50_ms'] == pytest.approx(0.125)
    assert away['decision_p50_ms'] == pytest.approx(0.25)
    assert (home['response_p50_ms'], home['response_max_ms']) == pytest.approx((0.11, 0.11))
    assert (away['response_p50_ms'], away['response_max_ms']) == pytest.approx((0.25, 0.25))
    assert away['response_p99_ms'] == pytest.approx(float(np.percentile([250, 250, 0], 99))
                                                    / 1000)
    text = run_foosball('metrics', str(tmp_path / 'bag'))
    assert text.returncode == 0, text.stderr
    rows = {line[:22].strip(): line[22:].split() for line in text.stdout.splitlines()[2:]}
    assert rows['decision p50 ms'] == ['0.125', '0.250']
    assert rows['decision max ms'] == ['0.200', '0.700']
    assert rows['response p50 ms'] == ['0.110', '0.250']
    assert rows['response max ms'] == ['0.110', '0.250']


@pytest.mark.slow
def test_the_cli_prints_a_table_and_json(tmp_path, table, record):
    write_bag(tmp_path / 'bag', match_messages(local_typestore(), record,
                                               1.0 / table.physics.rate, all_states=True),
              {'mode': 'lockstep'})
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


def without(messages, topic: str, steps) -> list:
    """The messages less those of `topic` for `steps` (by their step, or their stamp's)."""
    steps = set(steps)

    def step_of(msg) -> int:
        if hasattr(msg, 'step'):
            return int(msg.step)
        stamp = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
        return round((stamp.sec + stamp.nanosec * 1e-9) * 120)

    return [m for m in messages if m[0] != topic or step_of(m[2]) not in steps]


@pytest.fixture
def lockstep_messages(table, record):
    return match_messages(local_typestore(), record, 1.0 / table.physics.rate, all_states=True)


@pytest.mark.slow
def test_a_lockstep_bag_lacking_steps_fails_naming_them(tmp_path, record, lockstep_messages):
    steps = record.steps  # 720: states 0..720, answers 0..719
    messages = without(lockstep_messages, '/home/rod_targets', range(120))
    messages = without(messages, '/clock', [17])
    messages = without(messages, '/rods/state', [300, 301, 650])
    write_bag(tmp_path / 'bag', messages, {'mode': 'lockstep'})
    (game,) = recorded_games(tmp_path / 'bag')
    assert not game.complete and game.finished
    assert game.steps.missing == {'/game/state': [], '/ball': [], '/rods/state': [300, 301, 650],
                                  '/clock': [17], '/home/rod_targets': list(range(120)),
                                  '/away/rod_targets': []}
    problems = [f'/rods/state lacks 3 of {steps + 1} steps: 300-301, 650',
                f'/clock lacks 1 of {steps + 1} steps: 17',
                f'/home/rod_targets lacks 120 of {steps} answers: 0-119']
    for command in (('metrics',), ('bag', 'info', '--check')):
        result = run_foosball(*command, str(tmp_path / 'bag'))
        assert result.returncode == 1, (command, result.stdout, result.stderr)
        assert f'game 1 (steps 0-{steps}) is incomplete: ' + '; '.join(problems) \
            in result.stderr, (command, result.stderr)
        assert 'no lockstep timeout is in the bag (/diagnostics not recorded)' in result.stderr
        assert 'Traceback' not in result.stderr
    shown = run_foosball('metrics', str(tmp_path / 'bag'), '--allow-incomplete')
    assert shown.returncode == 0 and '/home/rod_targets lacks 120: 0-119' in shown.stdout
    data = json.loads(run_foosball('metrics', str(tmp_path / 'bag'), '--json',
                                   '--allow-incomplete').stdout)
    assert data[0]['complete'] is False
    assert data[0]['step_check']['missing'] == {'/rods/state': '300-301, 650', '/clock': '17',
                                                '/home/rod_targets': '0-119'}


@pytest.mark.slow
def test_answers_are_checked_in_lockstep_only(tmp_path, lockstep_messages):
    messages = without(lockstep_messages, '/away/rod_targets', [5])
    for name, custom, flags, code in (('lockstep', {'mode': 'lockstep'}, (), 1),
                                      ('realtime', {'mode': 'realtime'}, (), 0),
                                      ('unknown', {}, (), 0),
                                      ('forced', {}, ('--lockstep',), 1),
                                      ('waived', {'mode': 'lockstep'}, ('--no-lockstep',), 0)):
        write_bag(tmp_path / name, messages, custom)
        for command in (('metrics',), ('bag', 'info', '--check')):
            result = run_foosball(*command, str(tmp_path / name), *flags)
            assert result.returncode == code, (name, command, result.stdout, result.stderr)
            if code:
                assert '/away/rod_targets lacks 1 of 720 answers: 5' in result.stderr
    unknown = run_foosball('metrics', str(tmp_path / 'unknown'))
    assert '[complete; answers not checked: the bag does not say the game was lockstep' \
        in unknown.stdout


@pytest.mark.slow
def test_a_recording_that_starts_late_or_lacks_a_topic_fails(tmp_path, lockstep_messages):
    late = [m for m in lockstep_messages if m[3] >= 10**18 + 10 * 1_000_000 - 5000]
    write_bag(tmp_path / 'late', late, {'mode': 'lockstep'})
    result = run_foosball('bag', 'info', str(tmp_path / 'late'), '--check')
    assert result.returncode == 1
    assert '/game/state lacks 10 of 721 steps: 0-9' in result.stderr
    assert '/home/rod_targets lacks 10 of 720 answers: 0-9' in result.stderr
    no_clock = [m for m in lockstep_messages if m[0] != '/clock']
    write_bag(tmp_path / 'no_clock', no_clock, {'mode': 'lockstep'})
    result = run_foosball('metrics', str(tmp_path / 'no_clock'))
    assert result.returncode == 1
    assert '/clock lacks 721 of 721 steps: 0-720 (/clock is not in the bag)' in result.stderr


def test_answers_go_to_their_game_even_when_recorded_before_their_state(tmp_path, table,
                                                                          record):
    store = local_typestore()
    dt = 1.0 / table.physics.rate
    short = replace(record, ball_trace=record.ball_trace[:120], goal_times=([], []),
                    score=(0, 0), duration=120 * dt)
    first = match_messages(store, short, dt, all_states=True)
    second = match_messages(store, short, dt, start_ns=2 * 10**18, step_offset=121,
                            all_states=True)
    # The recorder may take an answer before the state it answers (another topic's queue).
    early = [(t, ty, m, ns - 300_000) if t.endswith('rod_targets') else (t, ty, m, ns)
             for t, ty, m, ns in first + without(second, '/home/rod_targets', [7])]
    write_bag(tmp_path / 'bag', early, {'mode': 'lockstep'})
    games = recorded_games(tmp_path / 'bag')
    assert [g.steps.ok for g in games] == [True, False]
    assert games[1].steps.missing['/home/rod_targets'] == [7]
    result = run_foosball('bag', 'info', str(tmp_path / 'bag'), '--check')
    assert result.returncode == 1
    assert 'game 1 (steps 0-120): every step on' in result.stdout
    assert 'game 2 (steps 0-120) is incomplete: /home/rod_targets lacks 1 of 120 answers: 7' \
        in result.stderr


def timeout_diagnostics(store, step: int, teams: str, bag_ns: int):
    """The /diagnostics message sim_node publishes at once when it steps on a timeout."""
    array = store.types['diagnostic_msgs/msg/DiagnosticArray']
    status = store.types['diagnostic_msgs/msg/DiagnosticStatus']
    key_value = store.types['diagnostic_msgs/msg/KeyValue']
    header = store.types['std_msgs/msg/Header']
    time_type = store.types['builtin_interfaces/msg/Time']
    values = [key_value(key='mode', value='lockstep'), key_value(key='step', value=str(step)),
              key_value(key='home lockstep timeouts', value='1'),
              key_value(key='away lockstep timeouts', value='1'),
              key_value(key='last timeout step', value=str(step)),
              key_value(key='last timeout teams', value=teams)]
    return ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', array(
        header=header(stamp=time_type(sec=0, nanosec=0), frame_id=''),
        status=[status(level=1, name='sim_node: targets', message='', hardware_id='',
                       values=values)]), bag_ns)


@pytest.mark.slow
def test_steps_that_timed_out_are_excused_when_the_bag_records_it(tmp_path, lockstep_messages):
    store = local_typestore()

    def state_ns(step: int) -> int:  # match_messages: the state of step k at 10**18 + k ms
        return 10**18 + step * 1_000_000

    messages = without(lockstep_messages, '/home/rod_targets', [50, 300])
    messages = without(messages, '/away/rod_targets', [300, 400])
    messages += [timeout_diagnostics(store, 50, 'home', state_ns(50) + 900),
                 timeout_diagnostics(store, 300, 'home away', state_ns(300) + 900)]
    messages.sort(key=lambda m: m[3])
    write_bag(tmp_path / 'bag', messages, {'mode': 'lockstep'})
    (game,) = recorded_games(tmp_path / 'bag')
    assert game.steps.timed_out == {'/home/rod_targets': [50, 300], '/away/rod_targets': [300]}
    assert game.steps.missing['/away/rod_targets'] == [400]  # no timeout recorded for it
    result = run_foosball('bag', 'info', str(tmp_path / 'bag'), '--check')
    assert result.returncode == 1
    assert '/away/rod_targets lacks 1 of 720 answers: 400' in result.stderr
    assert '/home/rod_targets: 2 steps taken on a lockstep timeout (recorded on /diagnostics): ' \
        '50, 300' in result.stderr
    assert "sim_node's /diagnostics in the bag records no timeout for these steps" in \
        result.stderr

    messages.append(timeout_diagnostics(store, 400, 'away', state_ns(400) + 900))
    write_bag(tmp_path / 'excused', sorted(messages, key=lambda m: m[3]), {'mode': 'lockstep'})
    result = run_foosball('metrics', str(tmp_path / 'excused'))
    assert result.returncode == 0, result.stderr
    check = run_foosball('bag', 'info', str(tmp_path / 'excused'), '--check')
    assert check.returncode == 0, check.stderr
    assert '/away/rod_targets: 2 steps taken on a lockstep timeout (recorded on /diagnostics): ' \
        '300, 400' in check.stdout
