"""No compile in a decision: a made agent has its numba kernels loaded, every registered agent's
decisions then compile nothing, and the warm-up changes no seeded game."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from foosball_agents import forward_model
from foosball_agents.forward_model import ForwardModel
from foosball_agents.registry import AGENT_NAMES, make_agent
from foosball_core.table import load_table
from foosball_sim.match import run_match

# In a fresh process (in this one, earlier tests compiled the kernels already): EA's
# construction alone gives the kernel its signature, and nothing any agent decides afterwards
# on a game's observations adds one (a new signature is a compile inside a decision).
FRESH_PROCESS_CHECK = textwrap.dedent("""
    import numba
    from foosball_agents import forward_model
    from foosball_agents.registry import AGENT_NAMES, make_agent
    from foosball_core.table import Team, load_table
    from foosball_sim.game import Game

    def signatures():
        return {name: list(value.signatures) for name, value in vars(forward_model).items()
                if isinstance(value, numba.core.registry.CPUDispatcher)}

    assert not forward_model._rollout.signatures, 'compiled before any agent was made'
    table = load_table()
    make_agent('ea', table, seed=0)
    made = signatures()
    assert len(made['_rollout']) == 1, made
    for name in AGENT_NAMES:
        agent = make_agent(name, table, seed=1)
        game = Game(table, 3)
        for _ in range(30):
            for team in Team:
                game.set_targets(team, agent.act(game.observe(team)))
            game.step()
        assert signatures() == made, (name, signatures(), made)
    print('no compile in any decision')
""")


@pytest.mark.slow
def test_no_agent_compiles_in_a_decision_once_made():
    result = subprocess.run([sys.executable, '-c', FRESH_PROCESS_CHECK], capture_output=True,
                            text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'no compile in any decision' in result.stdout


def test_a_made_forward_model_has_its_kernel_compiled():
    ForwardModel(load_table())
    assert forward_model._rollout.signatures


@pytest.mark.parametrize('name', AGENT_NAMES)
def test_the_warm_up_leaves_a_seeded_game_bit_identical(name, monkeypatch):
    table = load_table()

    def game():
        return run_match(make_agent(name, table, seed=7), make_agent('ib', table, seed=0),
                         seed=11, table=table, time_limit=1.5)

    warmed = game()
    monkeypatch.setattr(ForwardModel, 'warm_up', lambda self: None)
    cold = game()
    assert warmed.score == cold.score
    np.testing.assert_array_equal(warmed.ball_trace, cold.ball_trace)
