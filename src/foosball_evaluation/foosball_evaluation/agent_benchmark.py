"""Decision-time benchmark of the agents (`foosball bench agents`): one process, one core.

Each agent plays seeded games against IB (or `--opponent`) at its default hyperparameters;
every decision is timed. The agents compile their kernels when made (ForwardModel.warm_up),
and the heap is then settled as agent_node settles it once its node is made
(foosball_core.heap.settle_heap: the start-up's objects frozen out of the collector's reach),
so that a decision is timed as the node makes it: over the 3,600 recorded states of a 30 s
game against CS, guided's p99 was 0.79 and 0.69 ms with every start-up object left to the
collector, 0.61 and 0.63 ms settled.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from foosball_core.heap import settle_heap
from foosball_core.table import Table, Team
from foosball_sim.match import run_match

FRAME_BUDGET_MS = 1000.0 / 120  # one camera frame at 120 fps


@dataclass(frozen=True)
class DecisionTimes:
    agent: str
    decisions: int
    p50_ms: float
    p99_ms: float
    max_ms: float

    @property
    def within_budget(self) -> bool:
        """Every decision within the frame: the maximum, not a percentile (issue 27)."""
        return self.max_ms <= FRAME_BUDGET_MS


def benchmark_agent(name: str, table: Table, seconds: float = 30.0, games: int = 1,
                    seed: int = 0, opponent: str = 'ib',
                    params: dict | None = None) -> DecisionTimes:
    """Time every decision of `name` (home, with `params`) over `games` games against
    `opponent`."""
    from foosball_agents.registry import make_agent

    times = []
    for game_index in range(games):
        agent = make_agent(name, table, params, seed=seed + game_index)
        opponent_policy = make_agent(opponent, table, seed=seed)
        # No warm-up call: agents compile their kernels when made (ForwardModel.warm_up), and
        # an extra decision would consume the agent's random stream before the seeded game.
        settle_heap()
        record = run_match(agent, opponent_policy, seed=seed + game_index, table=table,
                           time_limit=seconds)
        times.append(record.decision_times[Team.HOME])
    times_ms = np.concatenate(times) * 1000.0
    return DecisionTimes(name, len(times_ms), float(np.percentile(times_ms, 50)),
                         float(np.percentile(times_ms, 99)), float(times_ms.max()))


def time_call(function, repeats: int) -> float:
    """Seconds per call of a no-argument function, best of three batches."""
    best = float('inf')
    for _ in range(3):
        started = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - started) / repeats)
    return best
