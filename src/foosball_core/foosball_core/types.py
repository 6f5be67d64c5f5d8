"""The data every part exchanges: rod targets, observations and the policy interface.

The same types are used by the in-process match runner and by agent_node, which builds an
Observation from /ball, /rods/state and /game/state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol

import numpy as np

from foosball_core.table import ROD_COUNT, Team


class Phase(IntEnum):
    """Game phase; values match foosball_interfaces/GameState.PHASE_*."""

    KICKOFF = 0
    PLAYING = 1
    GOAL = 2
    STALL_RESET = 3
    FINISHED = 4


@dataclass(slots=True)
class RodTargets:
    """Requested joint positions of one team's four rods (team-relative joints, rod order)."""

    slide: np.ndarray  # (4,) metres
    spin: np.ndarray  # (4,) radians

    @classmethod
    def hold(cls, slide: np.ndarray | None = None, spin: float = 0.0) -> RodTargets:
        """Targets that keep the rods where they are (centred by default) at one spin."""
        slide = np.zeros(ROD_COUNT) if slide is None else np.array(slide, dtype=float)
        return cls(slide=slide, spin=np.full(ROD_COUNT, float(spin)))

    def copy(self) -> RodTargets:
        return RodTargets(self.slide.copy(), self.spin.copy())


@dataclass(slots=True)
class JointState:
    """Positions and velocities of one team's eight joints (team-relative)."""

    slide: np.ndarray  # (4,) m
    spin: np.ndarray  # (4,) rad
    slide_velocity: np.ndarray  # (4,) m/s
    spin_velocity: np.ndarray  # (4,) rad/s

    @classmethod
    def zeros(cls) -> JointState:
        return cls(*(np.zeros(ROD_COUNT) for _ in range(4)))


@dataclass(slots=True)
class Observation:
    """What a policy sees each step, in its own team frame (see table.ball_to_team_frame)."""

    team: Team
    step: int
    elapsed: float
    ball_position: np.ndarray  # (2,) m, team frame
    ball_velocity: np.ndarray  # (2,) m/s, team frame
    ball_visible: bool
    own: JointState
    opponent: JointState  # the opponent's joints in the opponent's own convention
    targets: RodTargets  # the team's currently requested targets
    own_score: int
    opponent_score: int
    phase: Phase = Phase.PLAYING
    extras: dict = field(default_factory=dict)


class Policy(Protocol):
    """An agent: maps an observation to rod targets. One call per simulation step."""

    def act(self, observation: Observation) -> RodTargets: ...


@dataclass
class MatchRecord:
    """Everything the evaluation needs from one game: what the in-process runner returns and
    what `foosball metrics` rebuilds from a bag (no simulator needed to read one)."""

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
