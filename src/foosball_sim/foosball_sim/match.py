"""In-process match runner (no ROS): two policies play one seeded game in synchronous mode.

As in the thesis, each policy decides every step, right before the step it answers; the
runner times every decision.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from foosball_sim.game import Game
from foosball_sim.table import Table, Team, load_table
from foosball_sim.types import Policy


@dataclass
class MatchRecord:
    """Everything the evaluation needs from one game."""

    seed: int
    time_limit: float
    goal_limit: int
    score: tuple[int, int]  # (home, away)
    goal_times: tuple[list[float], list[float]]  # seconds of each goal, (home's, away's)
    ball_trace: np.ndarray  # (steps, 2) float32 table-frame ball position after each step
    decision_times: np.ndarray  # (2, steps) float64 seconds per decision, [home, away]
    duration: float  # game seconds played
    names: tuple[str, str] = ('home', 'away')
    stall_resets: int = 0
    extras: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.ball_trace)


def run_match(home: Policy, away: Policy, seed: int, table: Table | None = None,
              time_limit: float | None = None, goal_limit: int | None = None,
              names: tuple[str, str] = ('home', 'away')) -> MatchRecord:
    """Play one game to its time or goal limit and return its record."""
    table = table or load_table()
    game = Game.with_limits(table, seed, time_limit, goal_limit)
    max_steps = round(game.rules.time_limit / game.dt)
    trace = np.empty((max_steps, 2), dtype=np.float32)
    decision_times = np.empty((2, max_steps))
    goal_times: tuple[list[float], list[float]] = ([], [])
    policies = (home, away)
    stall_resets = 0
    clock = time.perf_counter
    physics = game.physics
    steps = 0
    while not game.finished and steps < max_steps:
        for team in Team:
            observation = game.observe(team)
            started = clock()
            targets = policies[team].act(observation)
            decision_times[team, steps] = clock() - started
            game.set_targets(team, targets)
        result = game.step()
        x, y, _, _ = physics.ball_state()
        trace[steps] = (x, y)
        steps += 1
        if result.scorer is not None:
            goal_times[result.scorer].append(game.elapsed)
        elif result.phase == result.phase.STALL_RESET:
            stall_resets += 1
    return MatchRecord(
        seed=seed,
        time_limit=game.rules.time_limit,
        goal_limit=game.rules.goal_limit,
        score=(game.score[Team.HOME], game.score[Team.AWAY]),
        goal_times=goal_times,
        ball_trace=trace[:steps].copy(),
        decision_times=decision_times[:, :steps].copy(),
        duration=game.elapsed,
        names=names,
        stall_resets=stall_resets,
    )
