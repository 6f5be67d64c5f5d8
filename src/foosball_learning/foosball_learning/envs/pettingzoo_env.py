"""FoosballParallelEnv: both teams learn (self-play), through PettingZoo's parallel API."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from foosball_agents.encoding import ActionCodec, ObservationEncoder, default_table
from foosball_core.table import Table, Team
from foosball_learning.envs.config import EnvConfig, next_seed
from foosball_learning.envs.match import Match, observation_box
from foosball_learning.envs.rendering import (
    RENDER_MODES,
    RENDER_WIDTH,
    check_render_mode,
    draw_frame,
)
from foosball_sim.drawing import MatchDrawing
from foosball_sim.game import Game


class FoosballParallelEnv(ParallelEnv):
    """Self-play: agents 'home' and 'away', each with FoosballEnv's spaces in its own team
    frame and its own reward; a goal terminates both, the time limit truncates both.

    Uses the table options of EnvConfig (action_mode, reward, frames, episode_seconds,
    action_repeat); team, opponent, opponent_params and handicap_frames do not apply. reset
    options are accepted and not used. An agent left out of step's actions keeps its targets.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'name': 'foosball_v0', 'render_modes': list(RENDER_MODES), 'render_fps': 120,
        'is_parallelizable': True}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None,
                 render_mode: str | None = None) -> None:
        self.config = config or EnvConfig()
        self.table = table if table is not None else default_table()
        self.render_mode = check_render_mode(render_mode)
        self._drawing = None
        self.encoder = ObservationEncoder(self.table)
        self.codec = ActionCodec(self.table, self.config.action_mode)
        self.possible_agents = [team.label for team in Team]
        self.agents: list[str] = []
        self._teams = {team.label: team for team in Team}
        self._observation_spaces = {
            agent: observation_box(self.encoder, self.config)
            for agent in self.possible_agents}
        self._action_spaces = {agent: spaces.MultiDiscrete(self.codec.nvec)
                               for agent in self.possible_agents}
        self._match = Match(self.table, self.config, tuple(Team), self.encoder, self.codec)
        self._np_random: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self._action_spaces[agent]

    @property
    def game(self) -> Game:
        return self._match.game

    def _observations(self) -> dict[str, np.ndarray]:
        return {agent: self._match.observation(self._teams[agent]) for agent in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        self._match.reset(seed if seed is not None else next_seed(self._np_random))
        self.agents = self.possible_agents[:]
        info = self._match.info()
        return self._observations(), {agent: dict(info) for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError('step() after the episode ended: call reset()')
        match, teams = self._match, self._teams
        for agent in self.agents:
            match.apply(teams[agent], actions.get(agent))
        terminated, truncated = match.advance()
        rewards = {agent: match.reward(teams[agent]) for agent in self.agents}
        for _ in range(self.config.action_repeat - 1):  # held for action_repeat frames
            if terminated or truncated:
                break
            for agent in self.agents:
                match.apply(teams[agent], actions.get(agent))
            terminated, truncated = match.advance()
            for agent in self.agents:
                rewards[agent] += match.reward(teams[agent])
        observations = self._observations()
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        info = match.info()
        infos = {agent: dict(info) for agent in self.agents}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        """render_mode 'rgb_array': the table as `foosball video` draws it (H x W x 3 RGB)."""
        if self.render_mode is None:
            return None
        self._drawing = self._drawing or MatchDrawing(self.table, RENDER_WIDTH)
        return draw_frame(self._drawing, self.game, 'home', 'away')

    def close(self) -> None:
        self._drawing = None
