"""The `foosball` command line: one entry point whose subcommands run the project's tools.

Each subcommand lives in its own module exposing `add_arguments(parser)` and `run(args) -> int`.
Only the module of the subcommand that runs is imported: `foosball --help` imports none, so it
answers at once and works on a table computer without the laboratory's libraries.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

# name -> (module, one-line help[, arguments function, run function]); the functions default
# to the module's add_arguments and run. Order is the order of `foosball --help`.
COMMANDS: dict[str, tuple[str, ...]] = {
    'demo': ('foosball_bringup.demo', 'the main job: a recorded, filmed match over ROS 2'),
    'video': ('foosball_bringup.video', 'MP4 of a recorded match from the synthetic camera'),
    'view': ('foosball_viewer.view', 'serve a recorded bag to Foxglove (3D table, playback)'),
    'bench': ('foosball_bringup.bench', 'benchmarks: simulator, agents, tracker'),
    'calibrate': ('foosball_bringup.calibrate', 'camera-to-table calibration (field corners)'),
    'match': ('foosball_bringup.match', 'play seeded games in-process and print the metrics'),
    'evaluate': ('foosball_bringup.gauntlet',
                 'an agent or checkpoint against SB, IB, RS, EA, RHEA, CS on held-out seeds'),
    'tournament': ('foosball_bringup.tournament', 'round-robin tournament of agents (Fig. 5.1)'),
    'experiment': ('foosball_bringup.experiment', 'one-hyperparameter experiment (thesis 3.2)'),
    'heatmap': ('foosball_bringup.heatmap', 'ball-position heatmap of many games (Fig. 2.5)'),
    'plot': ('foosball_bringup.plot', "re-make a run's figures from its games.jsonl"),
    'train': ('foosball_bringup.train',
              'train from a YAML config (DQN, DAgger, PPO, league, ball detector)'),
    'launch': ('foosball_bringup.launcher', 'run a ROS 2 YAML launch file (config/launch/)'),
    'record': ('foosball_bag.recorder', 'record topics into a rosbag2 bag (MCAP)'),
    'bag': ('foosball_bag.bag', 'inspect a recorded bag: topics, counts, duration'),
    'replay': ('foosball_bag.replay', 'republish a recorded bag with its timing'),
    'metrics': ('foosball_bringup.bag_metrics', "thesis metrics of the games in a bag"),
    'mcu-emulator': ('foosball_bridge.emulator', 'emulate the table microcontroller on a pty'),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Return the top-level parser with one subparser per subcommand; only `command`'s module
    is imported and adds its arguments (the others are listed with their one-line help)."""
    parser = argparse.ArgumentParser(
        prog='foosball',
        description='Automated foosball table: simulator, agents, evaluation and ROS 2 tools.',
    )
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, (module_name, help_text, *functions) in COMMANDS.items():
        if name != command:
            subparsers.add_parser(name, help=help_text)
            continue
        module = importlib.import_module(module_name)
        add_arguments, run = functions or ('add_arguments', 'run')
        subparser = subparsers.add_parser(
            name, help=help_text, description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter)
        getattr(module, add_arguments)(subparser)
        subparser.set_defaults(run=getattr(module, run))
    return parser


def command_of(argv: list[str]) -> str | None:
    """The subcommand named on the command line (the first word that is one), or None."""
    return next((word for word in argv if word in COMMANDS), None)


def _not_installed(module: str) -> bool:
    """Whether the top-level package of `module` is absent (not a bug inside it)."""
    try:
        return importlib.util.find_spec(module.partition('.')[0]) is None
    except (ImportError, ValueError):
        return True


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(command_of(argv)).parse_args(argv)
    try:
        return args.run(args)
    except ModuleNotFoundError as error:
        if not _not_installed(error.name or ''):
            raise
        # A table computer without the laboratory's set (requirements-table.lock).
        print(f'foosball {args.command}: needs {error.name!r}, which is not installed here '
              '(the laboratory\'s set: requirements.lock)', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `foosball ... | head`
        sys.stderr.close()
        return 0


if __name__ == '__main__':
    sys.exit(main())
