"""The handicap wrapper delays observations by a fixed number of frames."""

from __future__ import annotations

import numpy as np

from foosball_agents.handicap import Handicap
from foosball_core.table import Team, load_table
from foosball_sim.game import Game
from foosball_sim.policies import HoldPolicy


class Recorder:
    def __init__(self) -> None:
        self.seen = []

    def act(self, observation):
        self.seen.append(observation)
        return HoldPolicy().act(observation)


def test_policy_sees_observations_n_frames_old():
    game = Game(load_table(), seed=0)
    recorder = Recorder()
    agent = Handicap(recorder, frames=3)
    live = []
    for _ in range(10):
        observation = game.observe(Team.HOME)
        live.append(observation)
        game.set_targets(Team.HOME, agent.act(observation))
        game.step()
    steps = [seen.step for seen in recorder.seen]
    assert steps == [0, 0, 0, 0, 1, 2, 3, 4, 5, 6]
    np.testing.assert_array_equal(recorder.seen[-1].ball_position, live[6].ball_position)
    assert recorder.seen[-1].targets is live[-1].targets


def test_zero_frames_is_transparent():
    game = Game(load_table(), seed=0)
    recorder = Recorder()
    observation = game.observe(Team.AWAY)
    Handicap(recorder, frames=0).act(observation)
    assert recorder.seen == [observation]
