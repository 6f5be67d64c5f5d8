"""Tables from result rows alone (no replaying): tournament matrices (thesis Figure 5.1) and
hyperparameter experiment statistics with Mann-Whitney U tests (section 3.2)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

# The six metrics of Figure 5.1, as (key, title).
TOURNAMENT_METRICS = (
    ('win_rate', 'win rate'),
    ('goals_scored', 'goals scored'),
    ('goals_received', 'goals received'),
    ('average_goal_speed', 'average goal speed'),
    ('dominance', 'dominance'),
    ('draw_rate', 'draw rate'),
)
# The metrics of the experiment box plots (Figures 3.5 to 3.8, 3.11 to 3.13).
EXPERIMENT_METRICS = (
    ('average_goal_speed', 'average goal speed'),
    ('dominance', 'dominance'),
    ('goals_for', 'goals scored'),
    ('decision_p50_ms', 'decision time (median per game, ms)'),
)


def load_rows(path: str | Path) -> list[dict]:
    """Rows of a games.jsonl (or of the games.jsonl inside a run directory)."""
    path = Path(path)
    if path.is_dir():
        path = path / 'games.jsonl'
    with open(path) as stream:
        return [json.loads(line) for line in stream if line.strip()]


def team_views(row: dict):
    """(own label, opponent label, own metrics, own timing) for both sides of a game."""
    timing = row.get('timing', {})
    for side, other in (('home', 'away'), ('away', 'home')):
        own_timing = {k[len(side) + 1:]: v for k, v in timing.items() if k.startswith(side)}
        yield row[side]['label'], row[other]['label'], row[f'{side}_metrics'], own_timing


def entrant_labels(rows: list[dict]) -> list[str]:
    """Entrant labels in order of first appearance."""
    labels: dict[str, None] = {}
    for row in rows:
        labels.setdefault(row['home']['label'])
        labels.setdefault(row['away']['label'])
    return list(labels)


@dataclass
class TournamentMatrices:
    """matrices[metric][i, j]: entrant i's mean against entrant j over all their games."""

    labels: list[str]
    matrices: dict[str, np.ndarray]
    games: np.ndarray  # games behind each cell


def tournament_matrices(rows: list[dict]) -> TournamentMatrices:
    labels = entrant_labels(rows)
    index = {label: i for i, label in enumerate(labels)}
    size = len(labels)
    sums = {key: np.zeros((size, size)) for key, _ in TOURNAMENT_METRICS}
    counts = np.zeros((size, size))
    for row in rows:
        for own, other, metrics, _ in team_views(row):
            i, j = index[own], index[other]
            counts[i, j] += 1
            sums['win_rate'][i, j] += metrics['result'] == 'win'
            sums['draw_rate'][i, j] += metrics['result'] == 'draw'
            sums['goals_scored'][i, j] += metrics['goals_for']
            sums['goals_received'][i, j] += metrics['goals_against']
            sums['average_goal_speed'][i, j] += metrics['average_goal_speed']
            sums['dominance'][i, j] += metrics['dominance']
    with np.errstate(invalid='ignore'):
        matrices = {key: total / counts for key, total in sums.items()}
    return TournamentMatrices(labels, matrices, counts)


@dataclass
class ExperimentGroup:
    """One parameter value of an experiment: the variant's per-game metric samples."""

    name: str  # 'parameter=value'
    samples: dict[str, np.ndarray]


def experiment_groups(rows: list[dict]) -> dict[str, list[ExperimentGroup]]:
    """Groups per varied parameter, values in order of first appearance."""
    by_group: dict[str, dict[str, list[float]]] = {}
    for row in rows:
        group = row.get('group')
        if not group:
            continue
        side = row['variant']
        metrics = row[f'{side}_metrics']
        timing = {k[len(side) + 1:]: v for k, v in row.get('timing', {}).items()
                  if k.startswith(side)}
        samples = by_group.setdefault(group, {key: [] for key, _ in EXPERIMENT_METRICS})
        for key, _ in EXPERIMENT_METRICS:
            samples[key].append(float(metrics[key] if key in metrics else timing[key]))
    experiments: dict[str, list[ExperimentGroup]] = {}
    for group, samples in by_group.items():
        parameter = group.split('=', 1)[0]
        experiments.setdefault(parameter, []).append(
            ExperimentGroup(group, {k: np.array(v) for k, v in samples.items()}))
    return experiments


def experiment_table(groups: list[ExperimentGroup]) -> list[dict]:
    """Per value: mean and median of each metric, and the two-sided Mann-Whitney U p-value
    against the previous value (None for the first)."""
    table = []
    for position, group in enumerate(groups):
        row = {'value': group.name, 'games': len(group.samples['dominance'])}
        for key, _ in EXPERIMENT_METRICS:
            values = group.samples[key]
            row[f'{key}_mean'] = float(np.mean(values))
            row[f'{key}_median'] = float(np.median(values))
            p_value = None
            if position > 0:
                previous = groups[position - 1].samples[key]
                if np.ptp(np.concatenate([values, previous])) > 0:
                    p_value = float(mannwhitneyu(previous, values,
                                                 alternative='two-sided').pvalue)
                else:
                    p_value = 1.0
            row[f'{key}_p_vs_previous'] = p_value
        table.append(row)
    return table
