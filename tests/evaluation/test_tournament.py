"""Tournaments and experiments: row counts, reproducibility, resuming, Ray, plots."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest

from foosball_evaluation.analysis import experiment_groups, experiment_table, tournament_matrices
from foosball_evaluation.execution import ResultStore, run_games
from foosball_evaluation.game import Entrant, derive_seed
from foosball_evaluation.tournament import parameter_sweep, round_robin

CHEAP = [Entrant('sb'), Entrant('ib')]


def reproducible(rows):
    """Rows without their wall-clock timing, the one field that differs between runs."""
    return [{k: v for k, v in row.items() if k != 'timing'} for row in rows]


def test_entrant_parsing_and_labels():
    assert Entrant.parse('ea').label == 'ea'
    variant = Entrant.parse('ea:population=30,look_ahead=0.25')
    assert variant.params == {'population': 30, 'look_ahead': 0.25}
    assert variant.label == 'ea(look_ahead=0.25,population=30)'
    assert Entrant.parse('fast=ea:look_ahead=0.05').label == 'fast'
    with pytest.raises(ValueError):
        Entrant.parse('ea:population')


def test_seeds_derive_from_the_run_seed_and_the_game_identity():
    assert derive_seed(1, 'a', 'b', 0) == derive_seed(1, 'a', 'b', 0)
    assert len({derive_seed(1, 'a', 'b', 0), derive_seed(2, 'a', 'b', 0),
                derive_seed(1, 'b', 'a', 0), derive_seed(1, 'a', 'b', 1)}) == 4


def test_tournament_rows_and_identical_rerun(tmp_path):
    specs = round_robin(CHEAP, games_per_pair=2, run_seed=3, time_limit=4.0)
    rows = run_games(specs, ResultStore(tmp_path / 'a.jsonl'), backend='serial',
                     progress=False)
    assert len(rows) == 2 * 2 * 2  # ordered pairs, the diagonal included, 2 games each
    assert len({row['key'] for row in rows}) == len(rows)
    again = run_games(specs, ResultStore(tmp_path / 'b.jsonl'), backend='process',
                      workers=2, progress=False)
    assert reproducible(again) == reproducible(rows)
    result = tournament_matrices(rows)
    assert result.labels == ['sb', 'ib'] and result.games.min() == 4
    diagonal_wins = result.matrices['win_rate'][0, 0]
    assert diagonal_wins == pytest.approx(
        (1 - result.matrices['draw_rate'][0, 0]) / 2)  # against itself wins equal losses


@pytest.mark.slow
def test_a_killed_run_resumes_without_duplicates_or_gaps(tmp_path):
    out = tmp_path / 'run'
    command = ['foosball', 'tournament', '--entrants', 'sb', 'ib', '--games', '3',
               '--time-limit', '3', '--backend', 'serial', '--no-plots', '-o', str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    games = out / 'games.jsonl'
    deadline = time.monotonic() + 120
    while not (games.exists() and games.read_text().count('\n') >= 3):
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    before = [json.loads(line) for line in games.read_text().splitlines() if line.strip()]
    with open(games, 'a') as stream:
        stream.write('{"key": "half a row')  # as if killed mid-write
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = ResultStore(games).load()
    keys = [json.loads(line)['key'] for line in games.read_text().splitlines() if line.strip()]
    assert len(keys) == len(set(keys)) == 12
    for row in before:
        assert after[row['key']] == row


@pytest.mark.slow
def test_ray_backend_gives_the_local_rows(tmp_path):
    ray = pytest.importorskip('ray')
    specs = round_robin(CHEAP, games_per_pair=1, run_seed=5, time_limit=3.0)
    local = run_games(specs, ResultStore(tmp_path / 'local.jsonl'), backend='process',
                      workers=2, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_games(specs, ResultStore(tmp_path / 'ray.jsonl'), backend='ray',
                           progress=False)
    finally:
        ray.shutdown()
    assert reproducible(remote) == reproducible(local)


def test_experiment_table_has_mann_whitney_p_values(tmp_path):
    specs = parameter_sweep('sb', 'rottmax', [0.03, 0.09], Entrant('ib'), games_per_value=4,
                            run_seed=1, time_limit=4.0)
    rows = run_games(specs, ResultStore(tmp_path / 'e.jsonl'), backend='serial',
                     progress=False)
    assert {row['variant'] for row in rows} == {'home', 'away'}
    groups = experiment_groups(rows)['rottmax']
    assert [group.name for group in groups] == ['rottmax=0.03', 'rottmax=0.09']
    table = experiment_table(groups)
    assert table[0]['dominance_p_vs_previous'] is None
    assert 0.0 <= table[1]['dominance_p_vs_previous'] <= 1.0


@pytest.mark.slow
def test_plot_draws_every_figure_from_the_jsonl_alone(tmp_path):
    specs = round_robin(CHEAP, games_per_pair=1, run_seed=2, time_limit=3.0)
    run_games(specs, ResultStore(tmp_path / 'games.jsonl'), backend='serial', progress=False)
    subprocess.run(['foosball', 'plot', str(tmp_path)], check=True, capture_output=True)
    for metric in ('win_rate', 'goals_scored', 'goals_received', 'average_goal_speed',
                   'dominance', 'draw_rate'):
        assert (tmp_path / f'tournament_{metric}.png').stat().st_size > 5000
    assert (tmp_path / 'heatmaps' / 'ib_vs_sb.png').is_file()


@pytest.mark.slow
def test_more_games_extend_a_run_and_another_config_is_refused(tmp_path):
    out = tmp_path / 'run'
    base = ['foosball', 'tournament', '--entrants', 'sb', 'ib', '--time-limit', '2',
            '--backend', 'serial', '--no-plots', '-o', str(out)]
    subprocess.run([*base, '--games', '1'], check=True, capture_output=True)
    first = ResultStore(out / 'games.jsonl').load()
    subprocess.run([*base, '--games', '2'], check=True, capture_output=True)
    extended = ResultStore(out / 'games.jsonl').load()
    assert len(first) == 4 and len(extended) == 8
    assert all(extended[key] == row for key, row in first.items())
    refused = subprocess.run([*base, '--games', '2', '--seed', '9'], capture_output=True,
                             text=True)
    assert refused.returncode != 0 and 'another configuration' in refused.stderr
