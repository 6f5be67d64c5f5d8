"""`foosball tournament`: play every entrant against every entrant (thesis Figure 5.1).

A run directory holds games.jsonl, run.yaml and the figures (tournament heatmaps, ball-position
heatmaps per pairing); re-running on the same directory plays only the games that are missing.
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
    print_tournament,
    run_directory,
)

EXAMPLES = """examples:
  foosball tournament --entrants sb ib rs ea rhea --games 10 -o runs/figure_5_1
  foosball tournament --config config/experiments/figure_5_1.yaml
  foosball tournament --entrants ib 'fast=ea:look_ahead=0.05' 'slow=ea:look_ahead=0.25'
  foosball tournament --entrants sb ib 'mine=dqn:checkpoint=runs/train/x/checkpoints/final.pt'
  foosball tournament --config config/experiments/figure_5_1.yaml --backend ray \\
      --address 10.0.0.5:6379          (on a cluster node; docs/cluster.md)
  foosball tournament --entrants sb ib --backend ray --address ray://head:10001"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `foosball tournament`."""
    parser.epilog = EXAMPLES
    parser.add_argument('--entrants', nargs='+', default=None,
                        help="entrants: AGENT, AGENT:key=value,... or LABEL=AGENT:key=value "
                             '(default: sb ib rs ea rhea)')
    parser.add_argument('--games', type=int, default=None,
                        help='games per ordered pair of entrants (default: 10)')
    add_execution_arguments(parser)



def run(args: argparse.Namespace) -> int:
    """`foosball tournament`."""
    from foosball_evaluation.analysis import tournament_matrices
    from foosball_evaluation.game import Entrant
    from foosball_evaluation.tournament import round_robin

    config = load_run_config(args, 'tournament')
    entrants = [Entrant.from_dict(raw) for raw in config['entrants']]
    check_agents(entrants)
    directory = run_directory(args, config, 'tournament')
    specs = round_robin(entrants, int(config['games']), int(config['seed']),
                        float(config['time_limit']), int(config['goal_limit']))
    print(f'{len(entrants)} entrants, {config["games"]} games per ordered pair: '
          f'{len(specs)} games -> {directory / "games.jsonl"}', file=sys.stderr)
    rows = play_missing(specs, directory, args)
    print_tournament(tournament_matrices(rows))
    if not args.no_plots:
        plot_run(directory, rows, args.table)
    return 0
