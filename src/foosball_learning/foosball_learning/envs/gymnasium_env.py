"""FoosballEnv: one team learns against a project agent, through Gymnasium's API."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from foosball_agents.encoding import ActionCodec, ObservationEncoder, default_table
from foosball_core.table import Table, Team
from foosball_core.types import Policy
from foosball_learning.envs.config import EnvConfig, check_reset_options, next_seed
from foosball_learning.envs.match import Match, observation_box
from foosball_learning.envs.rendering import (
    RENDER_MODES,
    RENDER_WIDTH,
    check_render_mode,
    draw_frame,
)
from foosball_sim.drawing import MatchDrawing
from foosball_sim.game import Game


class FoosballEnv(gymnasium.Env):
    """One team learns against a project agent (thesis 4.1.11: SB by default).

    reset(seed=s) starts a fresh Game seeded with s (no seed: one drawn from self.np_random)
    and a fresh opponent seeded with opponent_seed(game seed); reset options:
    {'handicap_frames': n} changes the opponent's handicap from this episode on (thesis
    Algorithm 3 lowers it over training). step(action) applies the learner's targets, lets
    the opponent decide on the same state (synchronous, as foosball_sim.match.run_match),
    steps the game once (1/120 s; config.action_repeat times, the rewards summed, unless the
    episode ends first) and returns the learner's observation, reward, whether a
    goal ended the episode, whether its time ran out, and info: score (home, away), scorer
    (Team value, -1 for none), phase (Phase value) and step (game steps).
    """

    metadata: ClassVar[dict[str, Any]] = {'render_modes': list(RENDER_MODES), 'render_fps': 120}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None,
                 render_mode: str | None = None) -> None:
        super().__init__()
        self.config = config or EnvConfig()
        self.table = table if table is not None else default_table()
        self.render_mode = check_render_mode(render_mode)
        self._drawing = None
        self.team = self.config.learner
        self.encoder = ObservationEncoder(self.table)
        self.codec = ActionCodec(self.table, self.config.action_mode)
        self.action_space = spaces.MultiDiscrete(self.codec.nvec)
        self.observation_space = observation_box(self.encoder, self.config)
        self._match = Match(self.table, self.config, (self.team,), self.encoder, self.codec)

    @property
    def game(self) -> Game:
        """The current episode's Game (after reset)."""
        return self._match.game

    @property
    def opponent(self) -> Policy:
        """The current episode's opponent policy (after reset)."""
        return self._match.opponent

    def set_handicap(self, frames: int) -> None:
        """The opponent's handicap from the next reset on."""
        self._match.handicap_frames = check_reset_options({'handicap_frames': frames})

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        handicap = check_reset_options(options)
        if handicap is not None:
            self._match.handicap_frames = handicap
        self._match.reset(seed if seed is not None else next_seed(self.np_random))
        return self._match.observation(self.team), self._match.info()

    def step(self, action):
        match, team = self._match, self.team
        match.apply(team, action)
        terminated, truncated = match.advance()
        reward = match.reward(team)
        for _ in range(self.config.action_repeat - 1):  # held for action_repeat frames
            if terminated or truncated:
                break
            match.apply(team, action)
            terminated, truncated = match.advance()
            reward += match.reward(team)
        return match.observation(team), reward, terminated, truncated, match.info()

    def render(self) -> np.ndarray | None:
        """render_mode 'rgb_array': the table as `foosball video` draws it (H x W x 3 RGB)."""
        if self.render_mode is None:
            return None
        names = {self.team: 'learner', self.team.opponent: self.config.opponent}
        self._drawing = self._drawing or MatchDrawing(self.table, RENDER_WIDTH)
        return draw_frame(self._drawing, self.game, names[Team.HOME], names[Team.AWAY])
