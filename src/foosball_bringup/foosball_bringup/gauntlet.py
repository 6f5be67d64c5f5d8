"""Play an agent or a trained checkpoint against the standard gauntlet on held-out seeds, and
print the table: so that a claim about an agent is one command to check.

examples:
  foosball evaluate learned --seed 900100             the learned agent, 100 games each
  foosball evaluate models/learned.pt                 its network alone (as the 'dqn' agent)
  foosball evaluate runs/train/x/checkpoints/final.pt --games 20 --opponents sb ib
  foosball evaluate 'ea:look_ahead=0.25' --games 10 --time-limit 60 -o runs/eval_ea

The candidate is an entrant (AGENT or AGENT:key=value,...) or a checkpoint file (played by
the 'dqn' agent: dqn:checkpoint=PATH). Against each opponent (default SB, IB, RS, EA, RHEA, CS)
it plays GAMES games with sides swapped every other game (the candidate at home in the even
games), game k on seed SEED + k. The default SEED, 900000, starts the held-out range
900000-900999 (foosball_evaluation.game.HELD_OUT_SEEDS): no training, evaluation during
training or selection plays it (training runs are seeded by their config, below 1,000; the
DQN's evaluation games are SEED + k from there, DAgger's 10,000 + 1,000 x iteration + k; a
collection game's drawn seed that would land in the range is moved past it), so the table is
measured on games the candidate has never seen. Games run on a local
process pool (`--workers`); with `-o DIR` every finished game is kept in DIR/games.jsonl and
running the command again plays only the missing ones.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from foosball_evaluation.game import HELD_OUT_SEEDS

GAUNTLET = ('sb', 'ib', 'rs', 'ea', 'rhea', 'cs')
HELD_OUT_SEED = HELD_OUT_SEEDS.start  # game 0's seed by default


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('candidate',
                        help='AGENT, AGENT:key=value,... or a checkpoint file (.pt)')
    parser.add_argument('--opponents', nargs='+', default=list(GAUNTLET), metavar='AGENT',
                        help=f'opponents (default: {" ".join(GAUNTLET)})')
    parser.add_argument('--games', type=int, default=100,
                        help='games per opponent, sides swapped (default: 100)')
    parser.add_argument('--seed', type=int, default=HELD_OUT_SEED,
                        help=f'seed of game 0 (default: {HELD_OUT_SEED}, the held-out range)')
    parser.add_argument('--time-limit', type=float, default=None,
                        help="seconds per game (default: the table's, 120)")
    parser.add_argument('--workers', type=int, default=None,
                        help='processes (default: the cores this process may use)')
    parser.add_argument('-o', '--output', default=None, metavar='DIR',
                        help='keep the games in DIR/games.jsonl (resumable)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def candidate_entrant(text: str):
    """The candidate as an Entrant: a checkpoint file is played by the 'dqn' agent."""
    from foosball_evaluation.game import Entrant

    if text.endswith('.pt') or Path(text).is_file():
        if not Path(text).is_file():
            raise ValueError(f'no checkpoint file {text}')
        return Entrant('dqn', {'checkpoint': str(Path(text).resolve())}, f'dqn({Path(text).name})')
    return Entrant.parse(text)


def run(args: argparse.Namespace) -> int:
    import sys
    import tempfile

    from foosball_agents.registry import AGENT_NAMES
    from foosball_core.table import Team, load_table
    from foosball_evaluation.execution import ResultStore, run_games
    from foosball_evaluation.game import Entrant, row_metrics, series, summarize

    if args.games < 1:
        print('foosball evaluate: --games must be at least 1', file=sys.stderr)
        return 2
    try:
        candidate = candidate_entrant(args.candidate)
        opponents = [Entrant.parse(name) for name in args.opponents]
        unknown = [e.agent for e in (candidate, *opponents) if e.agent not in AGENT_NAMES]
        if unknown:
            raise ValueError(f'unknown agent {unknown[0]!r}; valid agents: '
                             f'{", ".join(AGENT_NAMES)}')
    except ValueError as error:
        print(f'foosball evaluate: {error}', file=sys.stderr)
        return 2
    rules = load_table(args.table).rules
    time_limit = rules.time_limit if args.time_limit is None else args.time_limit
    specs = {opponent.label: series(candidate, opponent, args.games, args.seed, True,
                                    time_limit, rules.goal_limit) for opponent in opponents}
    print(f'{candidate.label} against {", ".join(specs)}: {args.games} games each, sides '
          f'swapped, seeds {args.seed}-{args.seed + args.games - 1}, {time_limit:g} s games')
    with tempfile.TemporaryDirectory(prefix='foosball-evaluate-') as scratch:
        directory = Path(args.output) if args.output else Path(scratch)
        store = ResultStore(directory / 'games.jsonl')
        every = [spec for group in specs.values() for spec in group]
        rows = dict(zip((spec.key for spec in every),
                        run_games(every, store, 'process', args.workers, None, args.table),
                        strict=True))
    print(f'\n{"opponent":<12}{"W-D-L":>11}{"win %":>8}{"goals":>8}{"against":>9}'
          f'{"dominance":>11}{"AGS":>8}{"p99 ms":>9}')
    for label, group in specs.items():
        views = [row_metrics(rows[spec.key], Team.HOME if spec.home is candidate else Team.AWAY)
                 for spec in group]
        summary = summarize(views)
        print(f'{label:<12}{summary.record:>11}{100 * summary.win_rate:>8.1f}'
              f'{summary.goals_for:>8.2f}{summary.goals_against:>9.2f}'
              f'{summary.dominance:>11.3f}{summary.average_goal_speed:>8.1f}'
              f'{summary.decision_p99_max_ms:>9.2f}')
    print("(p99 ms: the candidate's decision time, the worst game's p99)")
    return 0
