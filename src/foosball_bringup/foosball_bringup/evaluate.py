"""Evaluation commands: round-robin tournaments, hyperparameter experiments and their figures.

  foosball tournament    play every entrant against every entrant (thesis Figure 5.1)
  foosball experiment    vary one hyperparameter against a fixed opponent (thesis 3.2)
  foosball heatmap       ball-position heatmap of many games (thesis Figure 2.5)
  foosball plot          re-make every figure of a run from its games.jsonl alone

A run directory holds games.jsonl (one row per finished game, appended as games finish),
run.yaml (the run's configuration) and the figures. Re-running a command on the same
directory plays only the games that are missing.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import yaml

from foosball_core.config import load_yaml_mapping, yaml_value

EXAMPLES = {
    'tournament': """examples:
  foosball tournament --entrants sb ib rs ea rhea --games 10 -o runs/figure_5_1
  foosball tournament --config config/experiments/figure_5_1.yaml
  foosball tournament --entrants ib 'fast=ea:look_ahead=0.05' 'slow=ea:look_ahead=0.25'
  foosball tournament --entrants sb ib 'mine=dqn:checkpoint=runs/train/x/checkpoints/final.pt'
  foosball tournament --config config/experiments/figure_5_1.yaml --backend ray \\
      --address 10.0.0.5:6379          (on a cluster node; docs/cluster.md)
  foosball tournament --entrants sb ib --backend ray --address ray://head:10001""",
    'experiment': """examples:
  foosball experiment --agent ea --parameter population --values 10 20 30 40 50 \\
      --opponent ib --games 20 -o runs/ea_population
  foosball experiment --config config/experiments/ea_table_3_1.yaml""",
}


def add_execution_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('-o', '--output', default=None,
                        help='run directory (default: runs/<config name or command>)')
    parser.add_argument('--config', default=None,
                        help='YAML run configuration (config/experiments/); command-line '
                             'options override it')
    parser.add_argument('--seed', type=int, default=None,
                        help='run seed; every game seed derives from it (default: 0)')
    parser.add_argument('--time-limit', type=float, default=None,
                        help='seconds per game (default: 120)')
    parser.add_argument('--goal-limit', type=int, default=None,
                        help='goals that end a game (default: 10)')
    parser.add_argument('--backend', choices=('process', 'serial', 'ray'), default='process',
                        help='process: a pool over local cores (default); serial: this '
                             'process; ray: a Ray cluster (see --address)')
    parser.add_argument('--workers', type=int, default=None,
                        help='pool size, or the CPUs of a local Ray (default: the cores this '
                             'process may use); a cluster uses all its CPUs')
    parser.add_argument('--address', default=None,
                        help="with --backend ray: the cluster's head, HOST:PORT on a node of "
                             "the cluster (or 'auto'), ray://HOST:10001 from elsewhere; "
                             'default: $RAY_ADDRESS, else a local Ray started for the run')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    parser.add_argument('--no-plots', action='store_true', help='only play, do not plot')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `foosball tournament` (the module's other commands register below)."""
    parser.epilog = EXAMPLES['tournament']
    parser.add_argument('--entrants', nargs='+', default=None,
                        help="entrants: AGENT, AGENT:key=value,... or LABEL=AGENT:key=value "
                             '(default: sb ib rs ea rhea)')
    parser.add_argument('--games', type=int, default=None,
                        help='games per ordered pair of entrants (default: 10)')
    add_execution_arguments(parser)


def add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXAMPLES['experiment']
    parser.add_argument('--agent', default=None, help='agent whose parameter is varied')
    parser.add_argument('--parameter', default=None, help='the hyperparameter to vary')
    parser.add_argument('--values', nargs='+', default=None,
                        help='values to try (parsed as YAML scalars)')
    parser.add_argument('--opponent', default=None, help='fixed opponent (default: ib)')
    parser.add_argument('--games', type=int, default=None,
                        help='games per value (default: 20)')
    add_execution_arguments(parser)


def add_heatmap_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('run_dir', metavar='RUN', help='run directory or games.jsonl')
    parser.add_argument('--home', default=None, help='only games with this home entrant')
    parser.add_argument('--away', default=None, help='only games with this away entrant')
    parser.add_argument('-o', '--output', default=None,
                        help='PNG path (default: RUN/heatmap_<home>_vs_<away>.png)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def add_plot_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('run_dir', metavar='RUN', help='run directory (holding games.jsonl)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


# --- configuration ------------------------------------------------------------------------


def load_run_config(args: argparse.Namespace, kind: str) -> dict:
    """The YAML config (if any) overridden by the options given on the command line."""
    config: dict = {}
    if args.config:
        config = load_yaml_mapping(args.config)
        if config.get('kind', kind) != kind:
            raise SystemExit(f'{args.config} is a {config["kind"]} config, not a {kind}')
    overrides = {
        'seed': args.seed, 'time_limit': args.time_limit, 'goal_limit': args.goal_limit,
        'games': args.games,
    }
    if kind == 'tournament':
        overrides['entrants'] = args.entrants
    else:
        overrides.update(agent=args.agent, opponent=args.opponent)
        if args.parameter or args.values:
            if not (args.parameter and args.values):
                raise SystemExit('--parameter and --values go together')
            values = [yaml_value(value) for value in args.values]
            overrides['sweeps'] = [{'parameter': args.parameter, 'values': values}]
    config.update({key: value for key, value in overrides.items() if value is not None})
    config['kind'] = kind
    defaults = {'seed': 0, 'time_limit': 120.0, 'goal_limit': 10}
    defaults.update({'tournament': {'entrants': ['sb', 'ib', 'rs', 'ea', 'rhea'], 'games': 10},
                     'experiment': {'opponent': 'ib', 'games': 20}}[kind])
    for key, value in defaults.items():
        config.setdefault(key, value)
    if kind == 'experiment' and not (config.get('agent') and config.get('sweeps')):
        raise SystemExit('an experiment needs --agent, --parameter and --values (or --config)')
    return config


def run_directory(args: argparse.Namespace, config: dict, kind: str) -> Path:
    name = Path(args.config).stem if args.config else kind
    directory = Path(args.output or Path('runs') / name)
    directory.mkdir(parents=True, exist_ok=True)
    saved = directory / 'run.yaml'
    if saved.exists():
        previous = load_yaml_mapping(saved)
        # More games per pairing extend a run: the first games keep their keys and seeds.
        extended = ({**previous, 'games': config['games']} == config
                    and config['games'] >= previous['games'])
        if previous != config and not extended:
            raise SystemExit(f'{directory} holds a run with another configuration '
                             f'({saved}); choose another --output or delete it')
    saved.write_text(yaml.safe_dump(config, sort_keys=False))
    return directory


# --- commands -----------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    """`foosball tournament`."""
    from foosball_evaluation.analysis import tournament_matrices
    from foosball_evaluation.game import Entrant
    from foosball_evaluation.tournament import round_robin

    config = load_run_config(args, 'tournament')
    entrants = [Entrant.from_dict(raw) for raw in config['entrants']]
    _check_agents(entrants)
    directory = run_directory(args, config, 'tournament')
    specs = round_robin(entrants, int(config['games']), int(config['seed']),
                        float(config['time_limit']), int(config['goal_limit']))
    print(f'{len(entrants)} entrants, {config["games"]} games per ordered pair: '
          f'{len(specs)} games -> {directory / "games.jsonl"}', file=sys.stderr)
    rows = _play(specs, directory, args)
    print_tournament(tournament_matrices(rows))
    if not args.no_plots:
        plot_run(directory, rows, args.table)
    return 0


def run_experiment(args: argparse.Namespace) -> int:
    """`foosball experiment`."""
    from foosball_evaluation.game import Entrant
    from foosball_evaluation.tournament import parameter_sweep

    config = load_run_config(args, 'experiment')
    opponent = Entrant.from_dict(config['opponent'])
    _check_agents([Entrant(config['agent']), opponent])
    directory = run_directory(args, config, 'experiment')
    specs = []
    for sweep in config['sweeps']:
        specs += parameter_sweep(config['agent'], sweep['parameter'], list(sweep['values']),
                                 opponent, int(config['games']), int(config['seed']),
                                 config.get('base_params'), float(config['time_limit']),
                                 int(config['goal_limit']))
    print(f'{config["agent"]}: {len(config["sweeps"])} parameter(s), {config["games"]} games '
          f'per value vs {opponent.label}: {len(specs)} games', file=sys.stderr)
    rows = _play(specs, directory, args)
    write_experiment_tables(directory, rows)
    if not args.no_plots:
        plot_run(directory, rows, args.table)
    return 0


def run_heatmap(args: argparse.Namespace) -> int:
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


def run_plot(args: argparse.Namespace) -> int:
    """`foosball plot`: every figure of a run, from games.jsonl alone."""
    from foosball_evaluation.analysis import load_rows

    directory = Path(args.run_dir)
    rows = load_rows(directory)
    if any(row.get('group') for row in rows):
        write_experiment_tables(directory, rows)
    for path in plot_run(directory, rows, args.table):
        print(path)
    return 0


def _play(specs, directory: Path, args: argparse.Namespace) -> list[dict]:
    """The run's rows, the missing games played; a cluster that cannot be reached is a
    one-line error (the games finished so far stay in games.jsonl)."""
    from foosball_evaluation.execution import ClusterError, ResultStore, run_games

    try:
        return run_games(specs, ResultStore(directory / 'games.jsonl'), args.backend,
                         args.workers, args.address, args.table)
    except ClusterError as error:
        raise SystemExit(f'foosball {args.command}: {error}') from None


# --- output -------------------------------------------------------------------------------


def _check_agents(entrants) -> None:
    from foosball_agents.registry import AGENT_NAMES

    unknown = sorted({e.agent for e in entrants} - set(AGENT_NAMES))
    if unknown:
        raise SystemExit(f'unknown agent(s) {unknown}; known: {", ".join(AGENT_NAMES)}')


def print_tournament(result) -> None:
    from foosball_evaluation.analysis import TOURNAMENT_METRICS

    width = max(len(label) for label in result.labels) + 2
    for key, title in TOURNAMENT_METRICS:
        print(f'\n{title} (row agent vs column agent)')
        print(' ' * width + ''.join(f'{label:>{width}}' for label in result.labels))
        for i, label in enumerate(result.labels):
            cells = ''.join(f'{result.matrices[key][i, j]:>{width}.2f}'
                            for j in range(len(result.labels)))
            print(f'{label:<{width}}{cells}')


def write_experiment_tables(directory: Path, rows: list[dict]) -> list[Path]:
    from foosball_evaluation.analysis import experiment_groups, experiment_table

    paths = []
    for parameter, groups in experiment_groups(rows).items():
        table = experiment_table(groups)
        path = directory / f'experiment_{parameter}.csv'
        with open(path, 'w', newline='') as stream:
            writer = csv.DictWriter(stream, fieldnames=list(table[0]))
            writer.writeheader()
            writer.writerows(table)
        print(f'\n{parameter}: mean per value, Mann-Whitney U p vs the previous value')
        for entry in table:
            p = entry['average_goal_speed_p_vs_previous']
            print(f'  {entry["value"]:<24} AGS {entry["average_goal_speed_mean"]:8.1f}  '
                  f'dominance {entry["dominance_mean"]:.3f}  goals {entry["goals_for_mean"]:.2f}'
                  f'  decision {entry["decision_p50_ms_mean"]:.2f} ms  '
                  f'p(AGS) {"-" if p is None else f"{p:.3g}"}')
        paths.append(path)
    return paths


def plot_run(directory: Path, rows: list[dict], table_path: str | None) -> list[Path]:
    """Every figure a run's rows support: tournament heatmaps or experiment box plots, and
    ball-position heatmaps per pairing."""
    import numpy as np

    from foosball_core.table import load_table
    from foosball_evaluation.analysis import experiment_groups, tournament_matrices
    from foosball_evaluation.plots import plot_ball_heatmap, plot_experiment, plot_tournament

    table = load_table(table_path)
    paths = []
    experiments = experiment_groups(rows)
    if experiments:
        opponent = next(row['home' if row['variant'] == 'away' else 'away']['label']
                        for row in rows if row.get('group'))
        for parameter, groups in experiments.items():
            paths += plot_experiment(parameter, groups, opponent, directory)
    else:
        paths += plot_tournament(tournament_matrices(rows), directory)
    pairings: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        pairings.setdefault((row['home']['label'], row['away']['label']), []).append(row)
    heatmap_dir = directory / 'heatmaps'
    for (home, away), games in pairings.items():
        histogram = np.sum([np.array(row['heatmap']) for row in games], axis=0)
        paths.append(plot_ball_heatmap(histogram, table, heatmap_dir / f'{home}_vs_{away}.png',
                                       home, away, len(games)))
    return paths
