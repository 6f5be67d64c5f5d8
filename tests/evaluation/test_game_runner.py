"""The one game runner (foosball_evaluation.game): its seed convention, and the same spec
giving the same row whether `foosball match` or a tournament plays it."""

from __future__ import annotations

import argparse
import re
import subprocess

import pytest

from foosball_bringup import match
from foosball_core.table import Team
from foosball_evaluation.execution import ResultStore, run_games
from foosball_evaluation.game import (
    Entrant,
    GameSpec,
    agent_seed,
    derive_seed,
    play_game,
    row_metrics,
    series,
)
from foosball_evaluation.tournament import round_robin

SB, RS = Entrant('sb'), Entrant('rs')  # rs draws from its seed: the agent seeds matter


def reproducible(row: dict) -> dict:
    """A row without its wall-clock timing, the one field that differs between runs."""
    return {key: value for key, value in row.items() if key != 'timing'}


def match_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    match.add_arguments(parser)
    return parser.parse_args(argv)


def test_agent_seeds_derive_from_the_game_seed_by_side():
    assert agent_seed(7, Team.HOME) == derive_seed(7, 'home')
    assert agent_seed(7, Team.AWAY) == derive_seed(7, 'away')
    assert len({agent_seed(7, Team.HOME), agent_seed(7, Team.AWAY), agent_seed(8, Team.HOME),
                7}) == 4


def test_a_series_numbers_seeds_from_the_first_and_swap_alternates_sides():
    specs = series(SB, RS, 4, seed=100, swap=True, time_limit=3.0, goal_limit=5)
    assert [spec.seed for spec in specs] == [100, 101, 102, 103]
    assert [spec.index for spec in specs] == [0, 1, 2, 3]
    assert [(spec.home, spec.away) for spec in specs] == [(SB, RS), (RS, SB)] * 2
    assert {(spec.time_limit, spec.goal_limit) for spec in specs} == {(3.0, 5)}
    assert [spec.home for spec in series(SB, RS, 2, seed=0)] == [SB, SB]


def test_match_limits_default_to_the_tables_rules():
    (spec,) = match.game_specs(match_args('sb', 'ib'))
    assert spec == GameSpec(SB, Entrant('ib'), 0, 0, 120.0, 10)


@pytest.mark.slow
def test_foosball_match_and_the_tournament_play_a_spec_alike(tmp_path):
    (spec,) = [spec for spec in round_robin([SB, RS], 1, run_seed=4, time_limit=2.0)
               if spec.home == SB and spec.away == RS]
    args = match_args('sb', 'rs', '--seed', str(spec.seed), '--time-limit', '2')
    assert match.game_specs(args) == [spec]
    (tournament_row,) = run_games([spec], ResultStore(tmp_path / 'games.jsonl'),
                                  backend='serial', progress=False)
    match_row = play_game(match.game_specs(args)[0])
    assert reproducible(match_row) == reproducible(tournament_row)
    assert row_metrics(match_row, Team.HOME).decision_p99_ms == (
        match_row['timing']['home_decision_p99_ms'])

    printed = subprocess.run(['foosball', 'match', 'sb', 'rs', '--seed', str(spec.seed),
                              '--time-limit', '2'], check=True, capture_output=True, text=True)
    line = re.search(rf'game   1 seed {spec.seed}: sb (\d+):(\d+) rs .*dominance ([\d.]+)',
                     printed.stdout)
    assert line, printed.stdout
    home = row_metrics(tournament_row, Team.HOME)
    assert [int(line[1]), int(line[2])] == tournament_row['score']
    assert line[3] == f'{home.dominance:.2f}'


def test_drawn_seeds_never_land_on_the_held_out_games():
    from foosball_evaluation.game import HELD_OUT_SEEDS, outside_held_out

    assert outside_held_out(HELD_OUT_SEEDS.start - 1) == HELD_OUT_SEEDS.start - 1
    moved = [outside_held_out(seed) for seed in HELD_OUT_SEEDS]
    assert not set(moved) & set(HELD_OUT_SEEDS) and len(set(moved)) == len(HELD_OUT_SEEDS)
    assert outside_held_out(12_345) == 12_345
