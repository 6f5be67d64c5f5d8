"""Simulator throughput: in-process steps per second and real-time factor (`foosball bench sim`).

A benchmark, not a test: it reports what this machine does and asserts nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from foosball_core.table import Table
from foosball_sim.match import run_match
from foosball_sim.policies import HoldPolicy, TrackingBlocker


@dataclass(frozen=True)
class SimBenchmark:
    scenario: str
    games: int
    steps: int
    seconds: float

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.seconds

    def real_time_factor(self, rate: int) -> float:
        return self.steps_per_second / rate


def benchmark_sim(table: Table, games: int = 3, game_seconds: float = 120.0,
                  seed: int = 0) -> list[SimBenchmark]:
    """Play `games` games per scenario (idle rods; two trivial blockers) and time them."""
    scenarios = {
        'idle policies': lambda: (HoldPolicy(), HoldPolicy()),
        'two trivial blockers': lambda: (TrackingBlocker(table), TrackingBlocker(table)),
    }
    # Untimed warm-up: loads the compiled joint controller (numba's on-disk cache) once.
    run_match(TrackingBlocker(table), TrackingBlocker(table), seed=seed, table=table,
              time_limit=1.0)
    results = []
    for name, make in scenarios.items():
        steps, elapsed = 0, 0.0
        for game in range(games):
            home, away = make()
            started = time.perf_counter()
            record = run_match(home, away, seed=seed + game, table=table,
                               time_limit=game_seconds)
            elapsed += time.perf_counter() - started
            steps += record.steps
        results.append(SimBenchmark(name, games, steps, elapsed))
    return results
