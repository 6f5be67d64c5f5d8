"""Benchmarks of the project's hot paths, on one core of this machine.

  foosball bench sim      simulator steps per second and real-time factor

Benchmarks report; they never fail because a machine is slow.
"""

from __future__ import annotations

import argparse
import os


def add_arguments(parser: argparse.ArgumentParser) -> None:
    targets = parser.add_subparsers(dest='target', metavar='TARGET', required=True)
    sim = targets.add_parser('sim', help='in-process simulator throughput')
    sim.add_argument('--games', type=int, default=3, help='games per scenario (default: 3)')
    sim.add_argument('--seconds', type=float, default=120.0,
                     help='game length in simulated seconds (default: 120)')
    sim.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    sim.set_defaults(bench=bench_sim)


def run(args: argparse.Namespace) -> int:
    pin_to_one_core()
    return args.bench(args)


def pin_to_one_core() -> None:
    """Benchmarks measure one core, as the 8.3 ms budget is stated for one."""
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench_sim(args: argparse.Namespace) -> int:
    from foosball_sim.benchmark import benchmark_sim
    from foosball_sim.table import load_table

    table = load_table(args.table)
    print(f'simulator: {args.games} games x {args.seconds:g} s per scenario, one core, '
          f'{table.physics.rate} steps per simulated second')
    print(f'{"scenario":<24}{"steps/s":>12}{"real-time factor":>20}')
    for result in benchmark_sim(table, args.games, args.seconds):
        print(f'{result.scenario:<24}{result.steps_per_second:>12,.0f}'
              f'{result.real_time_factor(table.physics.rate):>19,.0f}x')
    return 0
