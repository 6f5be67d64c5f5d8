"""Per-game metrics of thesis section 2.2.4, computed from a match record alone.

All metrics are from one team's view: win/draw/loss, goals for and against, Average Goal
Speed (eq. 2.2), dominance (mean ball x normalised so 1 is the opponent's goal line),
duration and decision-time statistics.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from foosball_core.table import Team
from foosball_core.types import MatchRecord


def average_goal_speed(goals_for: list[float], goals_against: list[float],
                       time_limit: float) -> float:
    """Eq. 2.2: sum of (t_max - t) over goals scored minus the same over goals received."""
    return (sum(time_limit - t for t in goals_for)
            - sum(time_limit - t for t in goals_against))


def dominance(ball_x: np.ndarray, field_length: float, team: Team) -> float:
    """Mean ball x from the team's own view, 0 at its own goal line and 1 at the opponent's."""
    if len(ball_x) == 0:
        return 0.5
    mean_x = float(np.mean(ball_x, dtype=np.float64)) / field_length
    return mean_x if team == Team.HOME else 1.0 - mean_x


@dataclass(frozen=True)
class TeamMetrics:
    """One team's metrics of one game."""

    result: str  # 'win', 'draw' or 'loss'
    goals_for: int
    goals_against: int
    average_goal_speed: float
    dominance: float
    duration: float
    decision_p50_ms: float
    decision_p99_ms: float
    decision_max_ms: float

    def as_dict(self) -> dict:
        return asdict(self)


def team_metrics(record: MatchRecord, team: Team, field_length: float = 1.2) -> TeamMetrics:
    """The thesis' metrics of a recorded game from `team`'s view."""
    own, other = record.score[team], record.score[team.opponent]
    result = 'win' if own > other else 'loss' if own < other else 'draw'
    times_ms = np.asarray(record.decision_times[team]) * 1000.0
    if times_ms.size:
        p50, p99, top = np.percentile(times_ms, 50), np.percentile(times_ms, 99), times_ms.max()
    else:
        p50 = p99 = top = float('nan')
    return TeamMetrics(
        result=result,
        goals_for=own,
        goals_against=other,
        average_goal_speed=average_goal_speed(record.goal_times[team],
                                              record.goal_times[team.opponent],
                                              record.time_limit),
        dominance=dominance(record.ball_trace[:, 0], field_length, team),
        duration=record.duration,
        decision_p50_ms=float(p50),
        decision_p99_ms=float(p99),
        decision_max_ms=float(top),
    )
