"""Play seeded games in this process (no ROS) and print the score and the thesis' metrics.

examples:
  foosball match ea ib                      one 120 s game, EA (home) vs IB (away)
  foosball match ib sb --games 20 --swap    20 games, sides swapped every other game
  foosball match 'ea:look_ahead=0.25' ib --time-limit 30 --seed 7
  foosball match dqn:checkpoint=runs/train/x/checkpoints/final.pt ib --games 10 --swap
                                            a trained network (default: models/learned.pt)
  foosball match learned ea --games 10 --swap
                                            the learned agent: that network, checked on the
                                            forward model ('learned:checkpoint=PATH')

Game k (from 0) has seed SEED + k; each agent's seed derives from the game's seed and its
side (foosball_evaluation.game), so a tournament game of the same seed plays the same.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from foosball_evaluation.game import GameSpec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('home', help='home entrant: AGENT or AGENT:key=value,... (a '
                                     'checkpoint: dqn:checkpoint=PATH, or checked on the '
                                     'forward model: learned:checkpoint=PATH)')
    parser.add_argument('away', help='away entrant')
    parser.add_argument('--games', type=int, default=1, help='games to play (default: 1)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the first game (default: 0)')
    parser.add_argument('--swap', action='store_true',
                        help='swap sides every other game (metrics stay per entrant)')
    parser.add_argument('--time-limit', type=float, default=None, help='seconds (default: 120)')
    parser.add_argument('--goal-limit', type=int, default=None, help='goals (default: 10)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def game_specs(args: argparse.Namespace) -> list[GameSpec]:
    """The games the arguments ask for (limits not given: the table's rules)."""
    from foosball_core.table import load_table
    from foosball_evaluation.game import Entrant, series

    rules = load_table(args.table).rules
    time_limit = rules.time_limit if args.time_limit is None else args.time_limit
    goal_limit = rules.goal_limit if args.goal_limit is None else args.goal_limit
    return series(Entrant.parse(args.home), Entrant.parse(args.away), args.games, args.seed,
                  args.swap, time_limit, goal_limit)


def run(args: argparse.Namespace) -> int:

    from foosball_core.table import Team
    from foosball_evaluation.game import Entrant, play_game, row_metrics, summarize

    specs = game_specs(args)
    first, second = Entrant.parse(args.home), Entrant.parse(args.away)
    totals = {first.label: [], second.label: []}
    for spec in specs:
        row = play_game(spec, args.table)
        home, away = spec.home, spec.away
        views = {home.label: row_metrics(row, Team.HOME), away.label: row_metrics(row, Team.AWAY)}
        for label, metrics in views.items():
            totals[label].append(metrics)
        mine = views[first.label]
        print(f'game {spec.index + 1:>3} seed {spec.seed:>4}: {home.label} {row["score"][0]}:'
              f'{row["score"][1]} {away.label}  ({first.label}: {mine.result}, dominance '
              f'{mine.dominance:.2f}, AGS {mine.average_goal_speed:.0f}, decision p99 '
              f'{mine.decision_p99_ms:.2f} ms)')
    print(f'\n{"entrant":<24}{"W-D-L":>10}{"goals":>8}{"against":>9}{"dominance":>11}'
          f'{"AGS":>9}{"p99 ms":>9}')
    for label, games in totals.items():
        summary = summarize(games)
        print(f'{label:<24}{summary.record:>10}{summary.goals_for:>8.2f}'
              f'{summary.goals_against:>9.2f}{summary.dominance:>11.3f}'
              f'{summary.average_goal_speed:>9.1f}{summary.decision_p99_mean_ms:>9.2f}')
    return 0
