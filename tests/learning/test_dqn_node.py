"""agent_node with `agent: dqn` and a networks checkpoint plays a lockstep game against sim_node
over ROS exactly as the in-process runner plays it (the pattern of
tests/agents/test_agent_node.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import every_step, spin_until

from foosball_agents.networks import NetworkConfig, QNetworks, save_checkpoint
from foosball_agents.reference import SimpleBlock
from foosball_agents.registry import make_agent
from foosball_core.table import load_table
from foosball_interfaces.msg import GameState
from foosball_sim.match import run_match

pytestmark = pytest.mark.ros



@pytest.fixture
def checkpoint(tmp_path):
    """Untrained two-frame networks with non-trivial batch norm statistics, so that their
    choices vary with the state (and the frame stack matters)."""
    torch.manual_seed(3)
    table = load_table()
    networks = QNetworks.for_table(NetworkConfig(layers=(48, 32), frames=2), table)
    networks.train()
    with torch.no_grad():
        networks(torch.randn(64, networks.config.input_size) * 0.5)
    path = save_checkpoint(tmp_path / 'dqn.pt', networks, {'algorithm': 'dqn', 'step': 0})
    config = tmp_path / 'dqn.yaml'
    config.write_text(f'agent: dqn\nparams: {{checkpoint: {path}}}\n')
    return path, config


def test_dqn_agent_node_plays_the_in_process_game(test_node, lockstep_game, agent_node,
                                                  checkpoint):
    path, agent_config = checkpoint
    seed, time_limit = 5, 3.0
    sim, balls, games = lockstep_game(seed, time_limit)
    home = agent_node('home_agent', agent='dqn', team='home', agent_config=str(agent_config))
    away = agent_node('away_agent', agent='sb', team='away', seed=seed)
    spin_until(test_node, lambda: games and games[-1].phase == GameState.PHASE_FINISHED,
               timeout=120, processes=(sim, home, away))
    spin_until(test_node, lambda: every_step(balls, round(time_limit * 120)), timeout=10)

    table = load_table()
    record = run_match(make_agent('dqn', table, {'checkpoint': str(path)}), SimpleBlock(table),
                       seed, table=table, time_limit=time_limit)
    final = games[-1]
    assert final.step == round(time_limit * 120) == record.steps
    assert (final.home_score, final.away_score) == record.score
    over_ros = np.array([balls[step] for step in range(1, record.steps + 1)], dtype=np.float32)
    assert np.array_equal(over_ros, record.ball_trace)
    outputs = {}
    for team, process in (('home', home), ('away', away)):
        process.terminate()
        outputs[team] = process.communicate(timeout=10)[0]
        assert 'Traceback' not in outputs[team], outputs[team]
    assert "agent 'dqn' playing home" in outputs['home']
    assert str(path) in outputs['home']  # the checkpoint it was configured with


def test_the_learned_agent_node_plays_the_in_process_game(test_node, lockstep_game,
                                                          agent_node):
    """`learned` (the committed network checked on the forward model) over ROS, with its
    default config/agents/learned.yaml, plays the game the in-process runner plays."""
    seed, time_limit = 6, 3.0
    sim, balls, games = lockstep_game(seed, time_limit)
    home = agent_node('home_agent', agent='sb', team='home', seed=seed)
    away = agent_node('away_agent', agent='learned', team='away')
    spin_until(test_node, lambda: games and games[-1].phase == GameState.PHASE_FINISHED,
               timeout=120, processes=(sim, home, away))
    spin_until(test_node, lambda: every_step(balls, round(time_limit * 120)), timeout=10)

    table = load_table()
    record = run_match(SimpleBlock(table), make_agent('learned', table), seed, table=table,
                       time_limit=time_limit)
    final = games[-1]
    assert (final.home_score, final.away_score) == record.score
    over_ros = np.array([balls[step] for step in range(1, record.steps + 1)], dtype=np.float32)
    assert np.array_equal(over_ros, record.ball_trace)
    away.terminate()
    output = away.communicate(timeout=10)[0]
    assert 'Traceback' not in output, output
    assert "agent 'learned' playing away" in output
