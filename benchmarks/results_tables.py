"""Markdown tables of a tournament run's six Figure 5.1 metrics, for docs/results.md.

usage: python benchmarks/results_tables.py RUN_DIR
"""

import sys

from foosball_evaluation.analysis import TOURNAMENT_METRICS, load_rows, tournament_matrices

FORMATS = {'win_rate': '{:.0%}', 'draw_rate': '{:.0%}', 'dominance': '{:.2f}',
           'average_goal_speed': '{:.0f}'}


def main() -> int:
    result = tournament_matrices(load_rows(sys.argv[1]))
    labels = result.labels
    print(f'{int(result.games.min())} games per cell (both sides of each pairing)')
    for key, title in TOURNAMENT_METRICS:
        cell = FORMATS.get(key, '{:.1f}')
        print(f'\n**{title}** (row agent against column agent)\n')
        print('| | ' + ' | '.join(labels) + ' |')
        print('|---' * (len(labels) + 1) + '|')
        for i, label in enumerate(labels):
            values = ' | '.join(cell.format(result.matrices[key][i, j])
                                for j in range(len(labels)))
            print(f'| **{label}** | {values} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
