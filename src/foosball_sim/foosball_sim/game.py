"""Game rules on top of the physics (thesis 2.2.2): kickoff, goals, stall reset, game end.

A Game is deterministic: the same seed and the same targets give the same game, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from foosball_core.table import ROD_COUNT, RuleSpec, Table, Team, ball_to_team_frame
from foosball_core.types import JointState, Observation, Phase, RodTargets
from foosball_sim.physics import TablePhysics


@dataclass(frozen=True)
class StepResult:
    """What happened in one step."""

    phase: Phase
    scorer: Team | None = None  # the team that scored in this step, if any


# The result of a step without a goal, one per phase (StepResult is immutable: shared).
_NO_GOAL = {phase: StepResult(phase) for phase in Phase}


class Game:
    """One game of foosball between two teams on a simulated table."""

    def __init__(self, table: Table, seed: int = 0, rules: RuleSpec | None = None) -> None:
        self.table = table
        self.rules = rules or table.rules
        self.physics = TablePhysics(table)
        self.dt = table.physics.dt
        self._stall_steps = max(1, round(self.rules.stall_time / self.dt))
        # Per-step thresholds, formed once as the rules below state them.
        radius = table.ball.radius
        self._home_goal_line, self._away_goal_line = -radius, table.field.length + radius
        self._end_time = self.rules.time_limit - 1e-9
        self.reset(seed)

    @classmethod
    def with_limits(cls, table: Table, seed: int = 0, time_limit: float | None = None,
                    goal_limit: int | None = None) -> Game:
        """A game whose time and goal limits differ from the table's defaults."""
        rules = table.rules
        if time_limit is not None:
            rules = replace(rules, time_limit=float(time_limit))
        if goal_limit is not None:
            rules = replace(rules, goal_limit=int(goal_limit))
        return cls(table, seed, rules)

    # --- state ----------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """Start a new game: score 0:0, clock 0, rods centred in BLOCK, ball at kickoff."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.step_count = 0
        self._snapshot_step = -1
        self.score = [0, 0]
        self.phase = Phase.KICKOFF
        self.targets = [RodTargets.hold(spin=self.table.spin_presets.block) for _ in Team]
        for team in Team:
            self.physics.set_joints(team, self.targets[team].slide, self.targets[team].spin)
            self.physics.set_targets(team, self.targets[team].slide, self.targets[team].spin)
        self._kickoff()

    @property
    def elapsed(self) -> float:
        return self.step_count * self.dt

    @property
    def finished(self) -> bool:
        return self.phase == Phase.FINISHED

    def _kickoff(self) -> None:
        """Ball to the centre with a push in a random direction (thesis 2.2.2)."""
        angle = self.rng.uniform(0.0, 2.0 * math.pi)
        speed = self.rules.kickoff_speed
        cx, cy = self.table.field.centre
        self.physics.set_ball(cx, cy, speed * math.cos(angle), speed * math.sin(angle))
        self._stall_box = [cx, cx, cy, cy]  # x min, x max, y min, y max since the window began
        self._stall_count = 0

    # --- stepping -------------------------------------------------------------------------

    def set_targets(self, team: Team, targets: RodTargets) -> None:
        """Request rod targets for a team (clamped to the rods' limits by the physics)."""
        self.targets[team] = targets
        self.physics.set_targets(team, targets.slide, targets.spin)

    def step(self) -> StepResult:
        """Advance one frame and apply the rules. No-op once the game has finished."""
        if self.phase == Phase.FINISHED:
            return _NO_GOAL[Phase.FINISHED]
        x, y, _, _ = self.physics.step()
        self.step_count += 1
        scorer = self._goal_scored(x, y)
        if scorer is not None:
            self.score[scorer] += 1
            if self.score[scorer] >= self.rules.goal_limit:
                self.phase = Phase.FINISHED
            else:
                self.phase = Phase.GOAL
                self._kickoff()
        elif self._stalled(x, y):
            self.phase = Phase.STALL_RESET
            self._kickoff()
        elif self.phase != Phase.PLAYING:
            self.phase = Phase.PLAYING
        if self.step_count * self.dt >= self._end_time:  # elapsed reached the time limit
            self.phase = Phase.FINISHED
        return _NO_GOAL[self.phase] if scorer is None else StepResult(self.phase, scorer)

    def _goal_scored(self, x: float, y: float) -> Team | None:
        """The scoring team once the whole ball is past a goal line (only possible through a
        mouth: the walls are closed elsewhere)."""
        if x < self._home_goal_line:
            return Team.AWAY
        if x > self._away_goal_line:
            return Team.HOME
        return None

    def _stalled(self, x: float, y: float) -> bool:
        """True when the ball has stayed inside a stall_length x stall_width box for
        stall_time: a ball at rest or pinned, and also a rally of two rods kicking it back and
        forth along one line, which the thesis' reset ends too ("stopped moving
        dynamically", 2.2.2)."""
        box = self._stall_box
        x_min, x_max, y_min, y_max = box
        box[0], box[1] = x_min, x_max = min(x_min, x), max(x_max, x)
        box[2], box[3] = y_min, y_max = min(y_min, y), max(y_max, y)
        rules = self.rules
        if x_max - x_min > rules.stall_length or y_max - y_min > rules.stall_width:
            self._stall_box = [x, x, y, y]
            self._stall_count = 0
            return False
        self._stall_count += 1
        return self._stall_count >= self._stall_steps

    # --- observations ---------------------------------------------------------------------

    def _joint_snapshot(self) -> tuple[JointState, JointState]:
        """Both teams' joints, copied once per step and shared by both observations."""
        if self._snapshot_step != self.step_count:
            physics = self.physics
            # One copy whose eight rows are the JointStates' fields, team by team: slide,
            # spin, slide velocity, spin velocity.
            (home_slide, home_spin, home_slide_v, home_spin_v,
             away_slide, away_spin, away_slide_v, away_spin_v) = np.concatenate(
                (physics.joint_position, physics.joint_velocity), axis=1).reshape(8, ROD_COUNT)
            self._snapshot = (JointState(home_slide, home_spin, home_slide_v, home_spin_v),
                              JointState(away_slide, away_spin, away_slide_v, away_spin_v))
            self._snapshot_step = self.step_count
        return self._snapshot

    def joint_state(self, team: Team) -> JointState:
        """A team's joints at the current step (do not modify: shared between observers)."""
        return self._joint_snapshot()[team]

    def observe(self, team: Team) -> Observation:
        """The observation a team's policy gets before the next step."""
        x, y, vx, vy = ball_to_team_frame(self.table, team, *self.physics.ball_state())
        joints = self._joint_snapshot()
        opponent = 1 - team
        step, score = self.step_count, self.score
        return Observation(
            team, step, step * self.dt, np.array((x, y)), np.array((vx, vy)), True,
            joints[team], joints[opponent], self.targets[team], score[team], score[opponent],
            self.phase,
        )
