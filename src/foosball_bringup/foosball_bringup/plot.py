"""`foosball plot`: re-make every figure of a run (and an experiment's tables) from its
games.jsonl alone."""

from __future__ import annotations

import argparse
from pathlib import Path

from foosball_bringup.evaluation_runs import plot_run, write_experiment_tables


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('run_dir', metavar='RUN', help='run directory (holding games.jsonl)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')



def run(args: argparse.Namespace) -> int:
    """`foosball plot`: every figure of a run, from games.jsonl alone."""
    from foosball_evaluation.analysis import load_rows

    directory = Path(args.run_dir)
    rows = load_rows(directory)
    if any(row.get('group') for row in rows):
        write_experiment_tables(directory, rows)
    for path in plot_run(directory, rows, args.table):
        print(path)
    return 0
