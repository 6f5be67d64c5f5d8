"""Play seeded games in this process (no ROS) and print the score and the thesis' metrics.

examples:
  foosball match ea ib                      one 120 s game, EA (home) vs IB (away)
  foosball match ib sb --games 20 --swap    20 games, sides swapped every other game
  foosball match 'ea:look_ahead=0.25' ib --time-limit 30 --seed 7
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('home', help='home entrant: AGENT or AGENT:key=value,...')
    parser.add_argument('away', help='away entrant')
    parser.add_argument('--games', type=int, default=1, help='games to play (default: 1)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the first game (default: 0)')
    parser.add_argument('--swap', action='store_true',
                        help='swap sides every other game (metrics stay per entrant)')
    parser.add_argument('--time-limit', type=float, default=None, help='seconds (default: 120)')
    parser.add_argument('--goal-limit', type=int, default=None, help='goals (default: 10)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from foosball_agents.registry import make_agent
    from foosball_core.table import Team, load_table
    from foosball_evaluation.metrics import team_metrics
    from foosball_evaluation.tournament import Entrant
    from foosball_sim.match import run_match

    table = load_table(args.table)
    first, second = Entrant.parse(args.home), Entrant.parse(args.away)
    totals = {first.label: [], second.label: []}
    for game in range(args.games):
        seed = args.seed + game
        home, away = (second, first) if args.swap and game % 2 else (first, second)
        record = run_match(make_agent(home.agent, table, home.params, seed),
                           make_agent(away.agent, table, away.params, seed + 1), seed, table,
                           args.time_limit, args.goal_limit, (home.label, away.label))
        views = {home.label: team_metrics(record, Team.HOME),
                 away.label: team_metrics(record, Team.AWAY)}
        for label, metrics in views.items():
            totals[label].append(metrics)
        mine = views[first.label]
        print(f'game {game + 1:>3} seed {seed:>4}: {home.label} {record.score[0]}:'
              f'{record.score[1]} {away.label}  ({first.label}: {mine.result}, dominance '
              f'{mine.dominance:.2f}, AGS {mine.average_goal_speed:.0f}, decision p99 '
              f'{mine.decision_p99_ms:.2f} ms)')
    print(f'\n{"entrant":<24}{"W-D-L":>10}{"goals":>8}{"against":>9}{"dominance":>11}'
          f'{"AGS":>9}{"p99 ms":>9}')
    for label, games in totals.items():
        results = [g.result for g in games]
        wdl = f'{results.count("win")}-{results.count("draw")}-{results.count("loss")}'
        print(f'{label:<24}{wdl:>10}{np.mean([g.goals_for for g in games]):>8.2f}'
              f'{np.mean([g.goals_against for g in games]):>9.2f}'
              f'{np.mean([g.dominance for g in games]):>11.3f}'
              f'{np.mean([g.average_goal_speed for g in games]):>9.1f}'
              f'{np.mean([g.decision_p99_ms for g in games]):>9.2f}')
    return 0
