"""Figures from result rows: the six tournament heatmaps (Figure 5.1), ball-position heatmaps
(Figure 2.5) and experiment box plots (Figures 3.5 to 3.8, 3.11 to 3.13). PNG, headless."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from foosball_core.table import Table
from foosball_evaluation.analysis import (
    EXPERIMENT_METRICS,
    TOURNAMENT_METRICS,
    ExperimentGroup,
    TournamentMatrices,
)


def plot_tournament(result: TournamentMatrices, out_dir: str | Path) -> list[Path]:
    """One heatmap PNG per Figure 5.1 metric: row agent against column agent."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    labels = result.labels
    for key, title in TOURNAMENT_METRICS:
        matrix = result.matrices[key]
        figure, axes = plt.subplots(figsize=(1.2 * len(labels) + 2.5, len(labels) + 1.5))
        centred = key == 'average_goal_speed'
        limit = np.nanmax(np.abs(matrix)) if centred else None
        image = axes.imshow(matrix, cmap='RdBu' if centred else 'viridis',
                            vmin=-limit if centred else None, vmax=limit)
        axes.set_xticks(range(len(labels)), labels, rotation=30, ha='right')
        axes.set_yticks(range(len(labels)), labels)
        axes.set_xlabel('opponent')
        axes.set_ylabel('agent')
        axes.set_title(f'{title} (mean over {int(result.games.max())} games per cell)')
        for (i, j), value in np.ndenumerate(matrix):
            if np.isfinite(value):
                axes.text(j, i, _format(key, value), ha='center', va='center', fontsize=9,
                          color='white' if not centred else 'black')
        figure.colorbar(image, ax=axes)
        figure.tight_layout()
        path = out_dir / f'tournament_{key}.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths


def _format(key: str, value: float) -> str:
    if key in ('win_rate', 'draw_rate'):
        return f'{value:.0%}'
    if key == 'dominance':
        return f'{value:.2f}'
    if key == 'average_goal_speed':
        return f'{value:.0f}'
    return f'{value:.1f}'


def plot_ball_heatmap(histogram: np.ndarray, table: Table, path: str | Path,
                      home_name: str, away_name: str, games: int) -> Path:
    """Where the ball was (share of time per cell), with the table outline, rods and goals."""
    length, width = table.field.length, table.field.width
    share = histogram / max(histogram.sum(), 1)
    figure, axes = plt.subplots(figsize=(9, 5.6))
    image = axes.imshow(share.T, origin='lower', extent=(0, length, 0, width), cmap='magma',
                        aspect='equal', interpolation='nearest')
    axes.add_patch(Rectangle((0, 0), length, width, fill=False, edgecolor='white', lw=2))
    y0, y1 = table.field.goal_y_range
    for x in (0.0, length):
        axes.plot([x, x], [y0, y1], color='lime', lw=5, solid_capstyle='butt')
    for team_rods, colour in ((table.rod_x_table[0], 'tab:red'),
                              (table.rod_x_table[1], 'tab:blue')):
        for x in team_rods:
            axes.axvline(x, color=colour, lw=0.8, alpha=0.6)
    axes.set_xlim(-0.03, length + 0.03)
    axes.set_ylim(-0.03, width + 0.03)
    axes.set_xlabel('x (m)')
    axes.set_ylabel('y (m)')
    axes.set_title(f'ball position over {games} games: {home_name} (left, home) vs '
                   f'{away_name} (right, away)')
    figure.colorbar(image, ax=axes, label='share of time', fraction=0.03)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def plot_experiment(parameter: str, groups: list[ExperimentGroup], opponent: str,
                    out_dir: str | Path) -> list[Path]:
    """Box plots per parameter value of AGS, dominance, goals scored and decision time."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    values = [group.name.split('=', 1)[1] for group in groups]
    paths = []
    for key, title in EXPERIMENT_METRICS:
        figure, axes = plt.subplots(figsize=(max(5, 1.1 * len(groups) + 2), 4))
        axes.boxplot([group.samples[key] for group in groups], tick_labels=values)
        axes.set_xlabel(parameter)
        axes.set_ylabel(title)
        games = len(groups[0].samples[key]) if groups else 0
        axes.set_title(f'{title} vs {opponent}, {games} games per value')
        if key == 'decision_p50_ms':
            axes.axhline(1000 / 120, color='tab:red', ls='--', lw=1, label='8.3 ms budget')
            axes.legend()
        figure.tight_layout()
        path = out_dir / f'experiment_{parameter}_{key}.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths
