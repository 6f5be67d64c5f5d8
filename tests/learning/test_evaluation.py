"""Training evaluation (evaluate_checkpoint) plays the games `foosball match` plays: the
learner against each opponent, seeds SEED + g, the learner home in even games."""

from __future__ import annotations

import argparse

import numpy as np
from conftest import REPO_ROOT

from foosball_bringup import match
from foosball_core.table import Team
from foosball_evaluation.game import play_game, row_metrics
from foosball_learning.training import evaluate_checkpoint

LEARNED = REPO_ROOT / 'models' / 'learned.pt'


def test_evaluate_checkpoint_is_foosball_match_with_swap():
    (evaluation,) = evaluate_checkpoint(LEARNED, ('sb',), games=2, game_seconds=1.5,
                                        seed=3).values()
    parser = argparse.ArgumentParser()
    match.add_arguments(parser)
    args = parser.parse_args([f'dqn:checkpoint={LEARNED}', 'sb', '--games', '2', '--swap',
                              '--seed', '3', '--time-limit', '1.5'])
    views = [row_metrics(play_game(spec), Team.HOME if spec.index % 2 == 0 else Team.AWAY)
             for spec in match.game_specs(args)]
    assert evaluation.games == 2
    assert evaluation.win_rate == [view.result for view in views].count('win') / 2
    assert evaluation.goals_for == np.mean([view.goals_for for view in views])
    assert evaluation.goals_against == np.mean([view.goals_against for view in views])
    assert evaluation.dominance == np.mean([view.dominance for view in views])
    assert evaluation.average_goal_speed == np.mean(
        [view.average_goal_speed for view in views])
