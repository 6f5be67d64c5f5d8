"""`foosball heatmap`: the ball-position heatmap of many games of a run (thesis Figure 2.5)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('run_dir', metavar='RUN', help='run directory or games.jsonl')
    parser.add_argument('--home', default=None, help='only games with this home entrant')
    parser.add_argument('--away', default=None, help='only games with this away entrant')
    parser.add_argument('-o', '--output', default=None,
                        help='PNG path (default: RUN/heatmap_<home>_vs_<away>.png)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')



def run(args: argparse.Namespace) -> int:
    """`foosball heatmap`."""
    import numpy as np

    from foosball_core.table import load_table
    from foosball_evaluation.analysis import load_rows
    from foosball_evaluation.plots import plot_ball_heatmap

    rows = [row for row in load_rows(args.run_dir)
            if (args.home is None or row['home']['label'] == args.home)
            and (args.away is None or row['away']['label'] == args.away)]
    if not rows:
        raise SystemExit('no games match the filter')
    histogram = np.sum([np.array(row['heatmap']) for row in rows], axis=0)
    home = args.home or ' / '.join(sorted({row['home']['label'] for row in rows}))
    away = args.away or ' / '.join(sorted({row['away']['label'] for row in rows}))
    run_dir = Path(args.run_dir) if Path(args.run_dir).is_dir() else Path(args.run_dir).parent
    path = args.output or run_dir / f'heatmap_{args.home or "all"}_vs_{args.away or "all"}.png'
    print(plot_ball_heatmap(histogram, load_table(args.table), path, home, away, len(rows)))
    return 0
