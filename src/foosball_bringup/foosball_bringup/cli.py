"""The `foosball` command line: one entry point whose subcommands run the project's tools.

Each subcommand lives in its own module exposing `add_arguments(parser)` and `run(args) -> int`;
heavy imports stay inside `run` so that `foosball --help` answers at once.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help). Order is the order of `foosball --help`.
COMMANDS: dict[str, tuple[str, str]] = {
    'demo': ('foosball_bringup.demo', 'smoke demo: publish and receive every message over DDS'),
    'bench': ('foosball_bringup.bench', 'benchmarks: simulator, agents, tracker'),
}


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with one subparser per subcommand."""
    parser = argparse.ArgumentParser(
        prog='foosball',
        description='Automated foosball table: simulator, agents, evaluation and ROS 2 tools.',
    )
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        subparser = subparsers.add_parser(
            name, help=help_text, description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(subparser)
        subparser.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
