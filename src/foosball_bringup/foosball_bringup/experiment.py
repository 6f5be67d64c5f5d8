"""`foosball experiment`: vary one hyperparameter against a fixed opponent (thesis 3.2).

Writes experiment_<parameter>.csv (means per value, Mann-Whitney U against the previous value)
and the box plots beside games.jsonl and run.yaml; re-running plays only the missing games.
"""

from __future__ import annotations

import argparse
import sys

from foosball_bringup.evaluation_runs import (
    add_execution_arguments,
    check_agents,
    load_run_config,
    play_missing,
    plot_run,
    run_directory,
    write_experiment_tables,
)

EXAMPLES = """examples:
  foosball experiment --agent ea --parameter population --values 10 20 30 40 50 \\
      --opponent ib --games 20 -o runs/ea_population
  foosball experiment --config config/experiments/ea_table_3_1.yaml"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXAMPLES
    parser.add_argument('--agent', default=None, help='agent whose parameter is varied')
    parser.add_argument('--parameter', default=None, help='the hyperparameter to vary')
    parser.add_argument('--values', nargs='+', default=None,
                        help='values to try (parsed as YAML scalars)')
    parser.add_argument('--opponent', default=None, help='fixed opponent (default: ib)')
    parser.add_argument('--games', type=int, default=None,
                        help='games per value (default: 20)')
    add_execution_arguments(parser)



def run(args: argparse.Namespace) -> int:
    """`foosball experiment`."""
    from foosball_evaluation.game import Entrant
    from foosball_evaluation.tournament import parameter_sweep

    config = load_run_config(args, 'experiment')
    opponent = Entrant.from_dict(config['opponent'])
    check_agents([Entrant(config['agent']), opponent])
    directory = run_directory(args, config, 'experiment')
    specs = []
    for sweep in config['sweeps']:
        specs += parameter_sweep(config['agent'], sweep['parameter'], list(sweep['values']),
                                 opponent, int(config['games']), int(config['seed']),
                                 config.get('base_params'), float(config['time_limit']),
                                 int(config['goal_limit']))
    print(f'{config["agent"]}: {len(config["sweeps"])} parameter(s), {config["games"]} games '
          f'per value vs {opponent.label}: {len(specs)} games', file=sys.stderr)
    rows = play_missing(specs, directory, args)
    write_experiment_tables(directory, rows)
    if not args.no_plots:
        plot_run(directory, rows, args.table)
    return 0
