"""In-process match runner (no ROS): two policies play one seeded game in synchronous mode.

As in the thesis, each policy decides every step, right before the step it answers; the
runner times every decision.
"""

from __future__ import annotations

import time

import numpy as np

from foosball_core.table import Table, Team, load_table
from foosball_core.types import MatchRecord, Phase, Policy
from foosball_sim.game import Game

_TEAMS = tuple(Team)  # iterating the enum itself costs more per step


def run_match(home: Policy, away: Policy, seed: int, table: Table | None = None,
              time_limit: float | None = None, goal_limit: int | None = None,
              names: tuple[str, str] = ('home', 'away')) -> MatchRecord:
    """Play one game to its time or goal limit and return its record."""
    table = table or load_table()
    game = Game.with_limits(table, seed, time_limit, goal_limit)
    max_steps = round(game.rules.time_limit / game.dt)
    # The per-step records are Python lists while playing (cheaper to append to than numpy
    # rows are to fill) and become arrays at the end.
    trace: list[tuple[float, float]] = []
    decision_times: tuple[list[float], list[float]] = ([], [])
    goal_times: tuple[list[float], list[float]] = ([], [])
    acts = (home.act, away.act)
    record_decision = tuple(times.append for times in decision_times)
    stall_resets = 0
    clock = time.perf_counter
    physics = game.physics
    observe, set_targets, step = game.observe, game.set_targets, game.step
    steps = 0
    while not game.finished and steps < max_steps:
        for team in _TEAMS:
            observation = observe(team)
            started = clock()
            targets = acts[team](observation)
            record_decision[team](clock() - started)
            set_targets(team, targets)
        result = step()
        x, y, _, _ = physics.ball_state()
        trace.append((x, y))
        steps += 1
        if result.scorer is not None:
            goal_times[result.scorer].append(game.elapsed)
        elif result.phase == Phase.STALL_RESET:
            stall_resets += 1
    return MatchRecord(
        seed=seed,
        time_limit=game.rules.time_limit,
        goal_limit=game.rules.goal_limit,
        score=(game.score[Team.HOME], game.score[Team.AWAY]),
        goal_times=goal_times,
        ball_trace=np.array(trace, dtype=np.float32).reshape(steps, 2),
        decision_times=np.array(decision_times, dtype=np.float64).reshape(2, steps),
        duration=game.elapsed,
        names=names,
        stall_resets=stall_resets,
    )
