"""The recorder on a lockstep game over ROS: the bag has every step on every topic and every
answer (checked against what the test node itself received, and by `foosball bag info
--check` and `foosball metrics`), and a recorder killed with SIGKILL mid-game leaves a file
that `foosball bag recover` makes readable again, with at most 1 s of messages lost."""

from __future__ import annotations

import os
import signal
import time

import pytest
from bringup_support import run_foosball
from conftest import spin_until
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message
from test_launch_ros import Output as Lines

from foosball_bag.bag import Bag
from foosball_bringup.bag_metrics import recorded_games
from foosball_interfaces.msg import BallState, GameState, RodTargets

pytestmark = pytest.mark.ros

ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)
STATE_TOPICS = ('/ball', '/rods/state', '/game/state', '/clock')
RATE = 120


def start_recorder(ros_node, test_node, bag) -> Lines:
    recorder = Lines(ros_node('foosball_bag', 'recorder_node', output=str(bag),
                              custom_data=['mode=lockstep', 'home_agent=sb',
                                           'away_agent=ib']))
    spin_until(test_node, lambda: recorder.has('recording to'), timeout=60,
               processes=(recorder.process,))
    return recorder


# sim_node takes step 0 once these are on its graph, its own endpoints matched with them (the
# test's own node too: the agents answer step 0 at once).
WAIT_FOR = ['recorder subscribes /ball /rods/state /game/state /clock',
            'test_observer subscribes /ball /game/state',
            'home_agent subscribes /ball /rods/state /game/state',
            'home_agent publishes /home/rod_targets',
            'away_agent subscribes /ball /rods/state /game/state',
            'away_agent publishes /away/rod_targets']


def start_game(lockstep_game, test_node, recorder, agent_node, seed: int, time_limit: float):
    """The agents first, then sim_node in lockstep, once the recorder is matched with the
    agents' publishers (sim_node cannot see that: a first answer published before would be
    lost to the bag). sim_node itself waits (wait_for) for the recorder and the agents."""
    home = agent_node('home_agent', agent='sb', team='home')
    away = agent_node('away_agent', agent='ib', team='away', seed=seed)
    spin_until(test_node, lambda: recorder.has('on /home/rod_targets', 'on /away/rod_targets'),
               timeout=60, processes=(recorder.process, home, away))
    sim, balls, games = lockstep_game(seed, time_limit, wait_for=WAIT_FOR)
    return sim, balls, games, (home, away)


def bag_topic(bag, topic: str, msgtype) -> list:
    with Bag(bag) as reader:
        return [deserialize_message(bytes(data), msgtype)
                for _, _, data in reader.messages([topic])]


def step_of(msg) -> int:
    return round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) * RATE)


def test_a_recorded_lockstep_game_has_every_step_on_every_topic(
        test_node, ros_node, lockstep_game, agent_node, tmp_path):
    bag = tmp_path / 'lockstep'
    recorder = start_recorder(ros_node, test_node, bag)
    sim, balls, games, agents = start_game(lockstep_game, test_node, recorder, agent_node,
                                           seed=1, time_limit=3.0)
    steps = 3 * RATE
    spin_until(test_node, lambda: games and games[-1].phase == GameState.PHASE_FINISHED
               and len(balls) == steps + 1, timeout=120, processes=(sim, *agents))
    recorder.process.send_signal(signal.SIGINT)
    assert recorder.finish(timeout=30) == 0, recorder.text
    assert 'closed:' in recorder.text, recorder.text
    assert all(f'recording {topic} [' in recorder.text for topic in STATE_TOPICS)

    # What the bag holds, step by step, against what the test node received itself.
    recorded_balls = {step_of(m): (m.x, m.y) for m in bag_topic(bag, '/ball', BallState)}
    assert recorded_balls == balls  # every step 0..360, the same positions
    assert sorted(balls) == list(range(steps + 1))
    assert {g.step for g in bag_topic(bag, '/game/state', GameState)} == set(range(steps + 1))
    for team in ('home', 'away'):
        answered = {t.step for t in bag_topic(bag, f'/{team}/rod_targets', RodTargets)}
        assert set(range(steps)) <= answered <= set(range(steps + 1)), team

    # The per-step check of the tools, from the data.
    check = run_foosball('bag', 'info', str(bag), '--check')
    assert check.returncode == 0, check.stdout + check.stderr
    assert (f'Steps:             game 1 (steps 0-{steps}): every step on /game/state, /ball, '
            '/rods/state, /clock, /home/rod_targets, /away/rod_targets') in check.stdout
    (game,) = recorded_games(bag)
    assert game.complete and game.finished and game.last_step == steps
    assert game.steps.answers_checked and not any(game.steps.missing.values())
    assert game.steps.expected == {'/game/state': steps + 1, '/ball': steps + 1,
                                   '/rods/state': steps + 1, '/clock': steps + 1,
                                   '/home/rod_targets': steps, '/away/rod_targets': steps}
    metrics = run_foosball('metrics', str(bag))
    assert metrics.returncode == 0, metrics.stderr
    assert '[complete]' in metrics.stdout


def test_a_recorder_killed_mid_game_is_recovered_with_at_most_1_s_lost(
        test_node, ros_node, lockstep_game, agent_node, tmp_path):
    bag = tmp_path / 'killed'
    arrivals: dict[int, int] = {}  # step -> wall time the test node received its /ball
    received: dict[int, tuple[float, float]] = {}

    def on_ball(msg) -> None:
        step = step_of(msg)
        arrivals.setdefault(step, time.time_ns())
        received.setdefault(step, (msg.x, msg.y))

    test_node.create_subscription(BallState, '/ball', on_ball, ALL)
    recorder = start_recorder(ros_node, test_node, bag)
    sim, _, games, agents = start_game(lockstep_game, test_node, recorder, agent_node, seed=2,
                                       time_limit=60.0)
    spin_until(test_node, lambda: games and games[-1].step >= 5 * RATE, timeout=120,
               processes=(sim, *agents))
    os.kill(recorder.process.pid, signal.SIGKILL)
    killed = time.time_ns()
    assert recorder.finish(timeout=10) == -signal.SIGKILL
    before = {step: t for step, t in arrivals.items() if t < killed}
    assert not (bag / 'metadata.yaml').exists()
    refused = run_foosball('bag', 'info', str(bag))
    assert refused.returncode == 1 and 'foosball bag recover' in refused.stderr

    result = run_foosball('bag', 'recover', str(bag))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Recovered:' in result.stdout and '/ball ' in result.stdout, result.stdout
    assert (bag / 'metadata.yaml').is_file()
    assert (bag / f'{bag.name}.mcap.damaged').is_file()  # the original, kept

    with Bag(bag) as recovered:
        counts = recovered.check()  # every CRC, every message decodes, counts as listed
    messages = bag_topic(bag, '/ball', BallState)  # step 0 more than once: republished
    recorded = {step_of(m): (m.x, m.y) for m in messages}
    assert sorted(recorded) == list(range(len(recorded)))  # a prefix of the game, no hole
    assert all(received[step] == xy for step, xy in recorded.items())  # as published
    assert counts['/ball'] == len(messages)
    lost = [step for step in before if step not in recorded]
    loss = (killed - min(before[s] for s in lost)) * 1e-9 if lost else 0.0
    print(f'SIGKILL at step {max(before)}: {len(recorded)} /ball steps recovered, '
          f'{len(lost)} lost, the oldest received {loss:.3f} s before the kill')
    assert loss <= 1.0, (loss, len(lost))
    # Seconds of the game, not only a first chunk. (What is lost is bounded above in arrival
    # time; in steps it depends on how far behind a starved recorder ran.)
    assert len(recorded) >= 2 * RATE

    # The recovered bag is what the writer would have written: other readers read it too.
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        assert sum(1 for c, _, _ in reader.messages() if c.topic == '/ball') == len(messages)
    with (bag / f'{bag.name}.mcap').open('rb') as stream:
        mcap = make_reader(stream, validate_crcs=True)
        topics = [channel.topic for _, channel, _ in mcap.iter_messages()]
    assert topics.count('/ball') == len(messages)
    assert recorded_games(bag)[0].first_step == 0
