"""`foosball launch` with the real nodes: sim_match plays and records a game and exits 0, a
killed node brings the launch down, SIGTERM stops it cleanly, and arguments, parameters
files and remaps reach the nodes."""

from __future__ import annotations

import os
import re
import signal
import threading
import time

import numpy as np
import pytest
import rclpy
from bringup_support import LAUNCH_DIR, foosball_command, run_foosball
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rosbags.highlevel import AnyReader

from foosball_agents.registry import load_agent_params, make_agent
from foosball_bag.bag import Bag
from foosball_bringup.bag_metrics import recorded_games
from foosball_core.table import Team, load_table
from foosball_evaluation.metrics import team_metrics
from foosball_interfaces.msg import GameState
from foosball_sim.match import run_match

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def test_node(ros_domain):
    rclpy.init(domain_id=ros_domain)
    node = rclpy.create_node('bringup_launch_test')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


class Output:
    """Collects a process's output in a thread (so its pipe never fills)."""

    def __init__(self, process) -> None:
        self.process = process
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return ''.join(self.lines)

    def finish(self, timeout: float) -> int:
        code = self.process.wait(timeout=timeout)
        self._thread.join(timeout=5)
        return code

    def has(self, *words: str) -> bool:
        """Whether every one of `words` has been printed."""
        text = self.text
        return all(word in text for word in words)

    def pids(self) -> dict[str, int]:
        return {name: int(pid) for pid, name in
                re.findall(r'process started with pid \[(\d+)\]: (\S+)', self.text)}


def start_launch(node_process, *args: str) -> Output:
    return Output(node_process([foosball_command(), 'launch', *args]))


def spin_until(node, condition, timeout: float, output: Output | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if output is not None:
            assert output.process.poll() is None, output.text
        assert time.monotonic() < deadline, 'timed out' + (f':\n{output.text}' if output
                                                            else '')
        rclpy.spin_once(node, timeout_sec=0.05)


def assert_gone(pids) -> None:
    for pid in pids:
        try:
            with open(f'/proc/{pid}/status') as status:
                assert 'zombie' in status.read(), f'process {pid} still running'
        except FileNotFoundError:
            pass


def test_sim_match_plays_records_and_exits_0(ros_domain, tmp_path):
    bag = tmp_path / 'match'
    # start_delay: more time than the default for the recorder's discovery on a busy machine.
    # max_bag_size: the bag split into files of 200 kB (about 0.9 MB in all), read as one.
    result = run_foosball('launch', 'sim_match', 'home_agent:=sb', 'away_agent:=sb',
                          'time_limit:=3', f'bag:={bag}', 'start_delay:=2',
                          'max_bag_size:=200000', timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'game finished after 3.00 s' in result.stdout
    assert 'shutting down: sim_node ended (on_exit: shutdown)' in result.stdout
    assert 'died' not in result.stdout
    with Bag(bag) as reader:
        names, count = [name for name, _ in reader.info.files], reader.info.message_count
    assert len(names) > 1 and names == [f'match_{i}.mcap' for i in range(len(names))]
    with AnyReader([bag]) as independent:
        assert sum(1 for _ in independent.messages()) == count
    # The recorded game is the in-process game of the same agents and seed, step for step.
    (game,) = recorded_games(bag)
    assert game.complete and game.finished and game.last_step == 360, game
    table = load_table()
    agents = [make_agent('sb', table, load_agent_params('sb', None), seed=0) for _ in Team]
    record = run_match(*agents, seed=0, table=table, time_limit=3.0)
    assert game.record.score == record.score
    assert np.array_equal(game.record.ball_trace, record.ball_trace)
    assert game.record.names == ('sb', 'sb')
    for team in Team:
        ours = team_metrics(game.record, team).as_dict()
        theirs = team_metrics(record, team).as_dict()
        for key in ('result', 'goals_for', 'goals_against', 'average_goal_speed', 'dominance',
                    'duration'):
            assert ours[key] == pytest.approx(theirs[key]), key
    metrics = run_foosball('metrics', str(bag))
    assert metrics.returncode == 0 and 'sb (home)' in metrics.stdout


def test_a_killed_node_brings_the_launch_down(test_node, node_process):
    games: list[GameState] = []
    test_node.create_subscription(GameState, '/game/state', games.append, LATCHED)
    output = start_launch(node_process, 'sim_match', 'record:=false', 'start_delay:=0',
                          'home_agent:=sb', 'away_agent:=sb', 'time_limit:=60')
    spin_until(test_node, lambda: games and games[-1].step > 30, timeout=60, output=output)
    pids = output.pids()
    os.kill(pids['away_agent'], signal.SIGKILL)
    assert output.finish(timeout=60) == 1, output.text
    assert re.search(r'process has died \[pid \d+, exit code -9, killed by SIGKILL\]: '
                     r'away_agent', output.text), output.text
    assert 'shutting down: away_agent died' in output.text
    assert_gone(pids.values())


def test_sigterm_ends_the_launch_cleanly_and_closes_the_bag(test_node, node_process,
                                                             tmp_path):
    games: list[GameState] = []
    test_node.create_subscription(GameState, '/game/state', games.append, LATCHED)
    bag = tmp_path / 'interrupted'
    output = start_launch(node_process, 'sim_match', f'bag:={bag}', 'time_limit:=60',
                          'home_agent:=sb', 'away_agent:=ib', 'start_delay:=2')
    spin_until(test_node, lambda: games and games[-1].step > 60, timeout=60, output=output)
    pids = output.pids()
    output.process.terminate()
    assert output.finish(timeout=60) == 0, output.text
    assert 'shutting down: user interrupted with SIGTERM' in output.text
    assert_gone(pids.values())
    assert (bag / 'metadata.yaml').is_file()
    with Bag(bag) as recorded:
        counts = recorded.check()
    assert counts['/game/state'] > 0 and counts['/ball'] > 0
    # What was recorded is the game from step 0 without a gap (how far it got before the
    # signal depends on the machine's load; that nothing in between is missing does not).
    (game,) = recorded_games(bag)
    assert game.first_step == 0 and not game.finished and not game.missing_states
    assert game.record.names == ('sb', 'ib')


def test_arguments_parameter_files_and_remaps_take_effect(test_node, node_process):
    games: list[GameState] = []
    test_node.create_subscription(GameState, '/test/game_state', games.append, LATCHED)
    output = start_launch(node_process, str(LAUNCH_DIR / 'remapped_sim.launch.yaml'),
                          'limit:=7.5')
    # realtime (params file): the game runs without agents.
    spin_until(test_node, lambda: len(games) > 20, timeout=60, output=output)
    state = games[-1]
    assert state.time_limit == 7.5  # the argument, through the include
    assert state.goal_limit == 3  # the parameters file
    assert games[-1].step > games[0].step
    # Discovery of the renamed node can lag the data on a busy machine: wait for it.
    spin_until(test_node, lambda: ('test_sim', '/foosball_test')
               in test_node.get_node_names_and_namespaces(), timeout=30, output=output)
    assert test_node.count_publishers('/game/state') == 0  # remapped away
    assert '[test_sim]' in output.text and 'seed 11' in output.text
    output.process.terminate()
    assert output.finish(timeout=60) == 0, output.text
