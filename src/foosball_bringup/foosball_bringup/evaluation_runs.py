"""What the evaluation commands share (tournament, experiment, plot): a run directory holds
games.jsonl (one row per finished game, appended as games finish), run.yaml (the run's
configuration) and the figures; re-running a command on the same directory plays only the
games that are missing."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import yaml

from foosball_core.config import load_yaml_mapping, yaml_value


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


def play_missing(specs, directory: Path, args: argparse.Namespace) -> list[dict]:
    """The run's rows, the missing games played; a cluster that cannot be reached is a
    one-line error (the games finished so far stay in games.jsonl)."""
    from foosball_evaluation.execution import ClusterError, ResultStore, run_games

    try:
        return run_games(specs, ResultStore(directory / 'games.jsonl'), args.backend,
                         args.workers, args.address, args.table)
    except ClusterError as error:
        raise SystemExit(f'foosball {args.command}: {error}') from None


# --- output -------------------------------------------------------------------------------


def check_agents(entrants) -> None:
    from foosball_agents.registry import AGENT_NAMES

    unknown = sorted({e.agent for e in entrants} - set(AGENT_NAMES))
    if unknown:
        raise SystemExit(f'unknown agent(s) {unknown}; known: {", ".join(AGENT_NAMES)}')


def print_tournament(result) -> None:
    from foosball_evaluation.analysis import TOURNAMENT_METRICS

    width = max(max(len(label) for label in result.labels), 6) + 2  # room for "100.00"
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
