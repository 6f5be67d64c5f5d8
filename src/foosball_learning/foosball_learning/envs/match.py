"""One table's episode, shared by every environment (Match): a fresh Game per episode, the
learners' network inputs and rewards, the decoded actions and the opponent policy; and the
observation space those inputs fill."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from foosball_agents.encoding import (
    FRAME_SIZE,
    SPIN_SCALE,
    ActionCodec,
    NetworkInput,
    ObservationEncoder,
)
from foosball_agents.handicap import Handicap
from foosball_agents.learned import INTERCEPT_BOUND, InterceptInputs
from foosball_agents.reference import InterpolatedBlock
from foosball_agents.registry import make_agent
from foosball_core.table import ROD_COUNT, Table, Team, ball_to_team_frame
from foosball_core.types import Policy, RodTargets
from foosball_learning.envs.config import SHAPING_SCALE, EnvConfig, opponent_seed
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics

NO_SCORER = -1  # info['scorer'] when nobody scored in the step


class _BallRecorder:
    """Stands in for a TablePhysics' step method and keeps the ball state it returned: the
    ball where the physics left it, before Game's rules move a scored ball to the centre."""

    __slots__ = ('_step', 'state')

    def __init__(self, physics: TablePhysics) -> None:
        self._step = physics.step
        self.state = physics.ball_state()
        physics.step = self

    def __call__(self) -> tuple[float, float, float, float]:
        self.state = state = self._step()
        return state


class Match:
    """One table: a fresh Game per episode, its learners' network inputs and targets, and the
    opponent policy (when one team is not learning). Shared by all the environments.

    Each episode is one Game, from reset to a goal or the time limit, so every learner's
    input is started at reset and pushed after every step (encoding's reset rule)."""

    def __init__(self, table: Table, config: EnvConfig, learners: tuple[Team, ...],
                 encoder: ObservationEncoder, codec: ActionCodec) -> None:
        self.table, self.config, self.learners = table, config, learners
        self.encoder, self.codec = encoder, codec
        self.opponent_team = learners[0].opponent if len(learners) == 1 else None
        self.handicap_frames = config.handicap_frames
        self.max_steps = max(1, round(config.episode_seconds * table.physics.rate))
        self.inputs = {team: NetworkInput(encoder, config.frames) for team in Team}
        self._frame = np.zeros(FRAME_SIZE, dtype=np.float32)
        self._source = encoder.source()
        self._goal = (table.field.length, table.field.width / 2)
        self._distance = config.reward == 'distance'
        self._shaped = config.reward == 'shaped'
        self._potential = dict.fromkeys(Team, 0.0)  # 'shaped': phi of the current state
        self._shaping = dict.fromkeys(Team, 0.0)  # 'shaped': the last step's phi' - phi
        self.opponent: Policy | None = None
        self.game: Game | None = None
        self._blocker = InterpolatedBlock(table) if codec.needs_blocker else None
        self._intercepts = InterceptInputs(table) if config.intercepts else None

    def observation(self, team: Team) -> np.ndarray:
        """A learner's observation now (a copy): its frame stack, with EnvConfig.intercepts
        Interpolated Block's targets for the state it sees after it."""
        stack = self.inputs[team].vector
        if self._intercepts is None:
            return stack.copy()
        return np.concatenate([stack, self._intercepts(self.game.observe(team))])

    def reference_slide(self, team: Team) -> np.ndarray:
        """Where a team's slide choices start (ActionCodec.decode): its current targets, or
        Interpolated Block's targets for the state the team sees now ('residual')."""
        if self._blocker is None:
            return self.game.targets[team].slide
        return self._blocker.act(self.game.observe(team)).slide

    def reset(self, game_seed: int) -> None:
        table, config = self.table, self.config
        self.game = game = Game.with_limits(table, game_seed, time_limit=config.episode_seconds)
        self.physics = game.physics
        self.ball = _BallRecorder(game.physics)
        self.steps = 0
        self.scorer = NO_SCORER
        if self.opponent_team is not None:
            policy = make_agent(config.opponent, table, config.opponent_params,
                                seed=opponent_seed(game_seed))
            self.opponent = (Handicap(policy, self.handicap_frames)
                             if self.handicap_frames else policy)
        for team in self.learners:
            self.inputs[team].start(self._encode(team))
        if self._shaped:
            self._potential = {team: self._phi(team) for team in Team}
            self._shaping = dict.fromkeys(Team, 0.0)

    def _goal_distance(self, team: Team) -> float:
        """The ball's distance to the goal `team` attacks (the recorded ball: before a scored
        ball is put back)."""
        x, y = self.ball.state[0], self.ball.state[1]
        if team == Team.AWAY:
            x, y = self.table.field.length - x, self.table.field.width - y
        dx, dy = x - self._goal[0], y - self._goal[1]
        return math.sqrt(dx * dx + dy * dy)

    def _phi(self, team: Team) -> float:
        return -SHAPING_SCALE * self._goal_distance(team) / self.table.field.length

    def fill_source(self, team: Team, source: np.ndarray) -> None:
        """Write a team's frame inputs into an ObservationEncoder source row."""
        joints = self.physics.joint_position
        targets = self.game.targets[team]
        ball = ball_to_team_frame(self.table, team, *self.physics.ball_state())
        self.encoder.fill(source, ball, joints[team], joints[1 - team], targets.slide,
                          targets.spin)

    def _encode(self, team: Team) -> np.ndarray:
        self.fill_source(team, self._source)
        return self.encoder.finish(self._source, self._frame)

    def apply(self, team: Team, action) -> None:
        """Set a learner's targets from its action (None: keep the current targets)."""
        if action is None:
            return
        slide, spin = self.codec.decode(action, self.reference_slide(team))
        self.game.set_targets(team, RodTargets(slide, spin))

    def advance(self, encode: bool = True) -> tuple[bool, bool]:
        """The opponent acts, the game steps; returns (terminated, truncated) and updates
        every learner's input (encode=False: the caller encodes and pushes)."""
        game = self.game
        if self.opponent is not None:
            opponent = self.opponent_team
            game.set_targets(opponent, self.opponent.act(game.observe(opponent)))
        result = game.step()
        self.steps += 1
        scorer = result.scorer
        self.scorer = NO_SCORER if scorer is None else int(scorer)
        terminated = scorer is not None
        truncated = not terminated and (self.steps >= self.max_steps or game.finished)
        if self._shaped:
            for team in self.learners:  # a goal is terminal: phi 0
                potential = 0.0 if terminated else self._phi(team)
                self._shaping[team] = potential - self._potential[team]
                self._potential[team] = potential
        if encode:
            for team in self.learners:
                self.inputs[team].push(self._encode(team))
        return terminated, truncated

    def reward(self, team: Team) -> float:
        """The last step's reward from a team's view (EnvConfig.reward)."""
        if self._distance:
            return -self._goal_distance(team)
        goal = 0.0 if self.scorer == NO_SCORER else (1.0 if self.scorer == team else -1.0)
        if not self._shaped:
            return goal
        return goal + self._shaping[team]

    def info(self) -> dict[str, Any]:
        game = self.game
        return {'score': np.array(game.score, dtype=np.int64), 'scorer': self.scorer,
                'phase': int(game.phase), 'step': game.step_count}


def observation_box(encoder: ObservationEncoder, config: EnvConfig) -> spaces.Box:
    """The frame stack's bounds, then the intercepts' (EnvConfig.intercepts)."""
    low, high = np.tile(encoder.low, config.frames), np.tile(encoder.high, config.frames)
    if config.intercepts:
        slide = np.full(ROD_COUNT, INTERCEPT_BOUND)
        spin = np.full(ROD_COUNT, max(abs(encoder.table.limits.spin_min),
                                      abs(encoder.table.limits.spin_max)) / SPIN_SCALE)
        low = np.concatenate([low, -slide, -spin])
        high = np.concatenate([high, slide, spin])
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

