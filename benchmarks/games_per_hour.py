"""Games per hour of 120 s games (no goal limit) for SB vs IB and EA vs IB, serial and on the
local process pool: the throughput line of the evaluation issue. A benchmark, not a test.

usage: python benchmarks/games_per_hour.py [GAMES]
"""

import os
import sys
import tempfile
import time
from pathlib import Path

from foosball_evaluation.execution import ResultStore, run_games
from foosball_evaluation.tournament import Entrant, GameSpec, derive_seed


def main() -> int:
    games = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    cores = len(os.sched_getaffinity(0))
    print(f'{games} games of 120 s per line (goal limit off), {cores} cores')
    for home in ('sb', 'ea'):
        specs = [GameSpec(Entrant(home), Entrant('ib'), index, derive_seed(9, home, index),
                          120.0, 10_000) for index in range(games)]
        for backend in ('serial', 'process'):
            with tempfile.TemporaryDirectory() as tmp:
                started = time.perf_counter()
                run_games(specs, ResultStore(Path(tmp) / 'games.jsonl'), backend,
                          progress=False)
                seconds = time.perf_counter() - started
            print(f'{home} vs ib  {backend:<8} {games / seconds * 3600:8.0f} games/hour '
                  f'({seconds / games:.2f} s per game)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
