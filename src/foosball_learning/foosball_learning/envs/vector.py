"""N tables stepped per call: Gymnasium's vector wrappers of FoosballEnv
(make_sync_vector_env, make_async_vector_env) and the project's batched forms, which step
every table in one loop on batched arrays (VectorFoosballEnv: one learner per table;
VectorSelfPlayEnv: both teams learn)."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from foosball_agents.encoding import ActionCodec, ObservationEncoder, default_table
from foosball_core.table import ROD_COUNT, Table, Team
from foosball_core.types import Observation, RodTargets
from foosball_learning.envs.config import (
    EnvConfig,
    check_reset_options,
    next_seed,
    table_seeds,
)
from foosball_learning.envs.gymnasium_env import FoosballEnv
from foosball_learning.envs.match import Match, observation_box


def make_sync_vector_env(num_envs: int, config: EnvConfig | None = None,
                         table: Table | None = None,
                         autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP
                         ) -> gymnasium.vector.SyncVectorEnv:
    """Gymnasium's SyncVectorEnv of FoosballEnv, autoreset as VectorFoosballEnv's (NEXT_STEP
    by default): the behaviour of VectorFoosballEnv, at a higher cost per step."""
    config = config or EnvConfig()
    return gymnasium.vector.SyncVectorEnv(
        [functools.partial(FoosballEnv, config, table) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode(autoreset_mode))


def make_async_vector_env(num_envs: int, config: EnvConfig | None = None,
                          table: Table | None = None,
                          autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP
                          ) -> gymnasium.vector.AsyncVectorEnv:
    """Gymnasium's AsyncVectorEnv of FoosballEnv (one process per table): the way to use
    several cores; same results as make_sync_vector_env with the same autoreset_mode."""
    config = config or EnvConfig()
    return gymnasium.vector.AsyncVectorEnv(
        [functools.partial(FoosballEnv, config, table) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode(autoreset_mode))


class _VectorTables:
    """N tables stepped in one loop on batched arrays, one stream per table and learner: what
    VectorFoosballEnv (one learner per table) and VectorSelfPlayEnv (both teams learn) share.

    Stream `len(learners) * i + k` is table i's learner learners[k]; `observe(stream)` is
    the live Observation of a stream's side (for an expert deciding in its place).
    """

    def __init__(self, num_envs: int, config: EnvConfig | None, table: Table | None,
                 self_play: bool) -> None:
        if num_envs < 1:
            raise ValueError(f'num_envs must be >= 1, got {num_envs}')
        self.num_envs = num_envs
        self.config = config or EnvConfig()
        self.table = table if table is not None else default_table()
        self.learners = tuple(Team) if self_play else (self.config.learner,)
        self.num_streams = num_envs * len(self.learners)
        self.teams = [team for _ in range(num_envs) for team in self.learners]  # per stream
        self.encoder = ObservationEncoder(self.table)
        self.codec = ActionCodec(self.table, self.config.action_mode)
        self.single_action_space = spaces.MultiDiscrete(self.codec.nvec)
        self.single_observation_space = observation_box(self.encoder, self.config)
        self._matches = [Match(self.table, self.config, self.learners, self.encoder,
                                self.codec) for _ in range(num_envs)]
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._size = self.single_observation_space.shape[0]
        self._sources = self.encoder.source(self.num_streams)  # one frame's inputs per stream

    def observe(self, stream: int) -> Observation:
        """The Observation a policy playing a stream's side would get now."""
        match = self._matches[stream // len(self.learners)]
        return match.game.observe(self.teams[stream])

    def _reset_one(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        """A fresh episode on table `index`; its streams' first observations."""
        if seed is not None or self._rngs[index] is None:
            self._rngs[index], _ = seeding.np_random(seed)
        match = self._matches[index]
        match.reset(seed if seed is not None else next_seed(self._rngs[index]))
        first = len(self.learners) * index
        for offset, team in enumerate(self.learners):
            observations[first + offset] = match.observation(team)

    def _reset_tables(self, seeds: list[int | None]) -> np.ndarray:
        """Fresh episodes on every table, one seed each; the first observations."""
        observations = np.empty((self.num_streams, self._size), dtype=np.float32)
        for index, table_seed in enumerate(seeds):
            self._reset_one(index, table_seed, observations)
        return observations

    def _step_tables(self, actions, stepped: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step every table (or those `stepped`, (N,) bool) once with (streams, 4) choices;
        (observations, rewards, terminations, ended) per stream, ended tables not reset yet.
        A table not stepped keeps its state: reward 0, not ended, its current observation."""
        actions = np.asarray(actions)
        if actions.shape != (self.num_streams, ROD_COUNT):
            raise ValueError(f'actions must have shape ({self.num_streams}, {ROD_COUNT}), '
                             f'not {actions.shape}')
        learners, matches, sources = self.learners, self._matches, self._sources
        # Decode every stream's action in one call, step the tables, encode in one call.
        current = np.array([match.reference_slide(team)
                            for match in matches for team in learners])
        slides, spins = self.codec.decode(actions, current)
        rewards, terminations, ended = [], [], []
        row = 0
        for index, match in enumerate(matches):
            if stepped is not None and not stepped[index]:
                for team in learners:
                    rewards.append(0.0)
                    terminations.append(False)
                    ended.append(False)
                    match.fill_source(team, sources[row])
                    row += 1
                continue
            for offset, team in enumerate(learners):
                match.game.set_targets(team, RodTargets(slides[row + offset],
                                                        spins[row + offset]))
            terminated, truncated = match.advance(encode=False)
            for team in learners:
                rewards.append(match.reward(team))
                terminations.append(terminated)
                ended.append(terminated or truncated)
                match.fill_source(team, sources[row])
                row += 1
        frames = self.encoder.finish(sources)
        if self.config.frames == 1 and not self.config.intercepts:
            observations = frames  # (a one-frame stack is only read after reset)
        else:
            observations = np.empty((self.num_streams, self._size), dtype=np.float32)
            for row, team in enumerate(self.teams):
                match = matches[row // len(learners)]
                if stepped is None or stepped[row // len(learners)]:
                    match.inputs[team].push(frames[row])
                observations[row] = match.observation(team)
        return (observations, np.array(rewards), np.array(terminations, dtype=np.bool_),
                np.array(ended, dtype=np.bool_))

    def _step_decision(self, actions, stepped: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """_step_tables held for config.action_repeat frames (FoosballEnv.step's repeat): the
        rewards summed, a table whose episode ends stepped no further in this decision."""
        result = self._step_tables(actions, stepped)
        if self.config.action_repeat == 1:
            return result
        observations, rewards, terminations, ended = result
        streams = len(self.learners)
        live = np.ones(self.num_envs, dtype=np.bool_) if stepped is None else stepped.copy()
        for _ in range(self.config.action_repeat - 1):
            live &= ~ended[::streams]
            if not live.any():
                break
            observations, step_rewards, step_terminations, step_ended = self._step_tables(
                actions, live)
            rewards += step_rewards
            terminations |= step_terminations
            ended |= step_ended
        return observations, rewards, terminations, ended


# A table index -> the registry agent and parameters its next episode's opponent plays.
OpponentChooser = Callable[[int], tuple[str, Mapping[str, Any] | None]]


class VectorFoosballEnv(_VectorTables, gymnasium.vector.VectorEnv):
    """N tables, each a FoosballEnv's episode logic, stepped in one loop on batched arrays.

    reset(seed=s) seeds table i with s + i (a list gives one seed per table; None draws from
    each table's generator); step(actions) takes (N, 4) integer choices and returns
    observations (N, 44 * frames) float32, rewards (N,) float64, terminations and
    truncations (N,) bool, and infos as Gymnasium's vector envs batch them (score (N, 2),
    scorer, phase, step (N,), each with its `_key` mask).

    Autoreset (`autoreset_mode`, also in metadata['autoreset_mode']): NEXT_STEP (the default:
    Gymnasium's, which its vector wrappers such as NormalizeObservation and
    RecordEpisodeStatistics require): the step that ends an episode returns its last
    observation; the table's next step ignores its action and returns the new episode's first
    observation (its seed drawn from the table's own generator) with reward 0, not
    terminated, not truncated. SAME_STEP (what the project's trainers ask for): a table whose
    episode ended is reset within the same step and returns the new episode's first
    observation; the last observation of the ended episode is in infos['final_obs'][i] and
    its info in infos['final_info'], present only in a step where an episode ended. Either
    way results equal make_sync_vector_env(N, config, autoreset_mode=...) and N FoosballEnv
    reset with the same seeds, bit for bit.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'render_modes': [], 'render_fps': 120, 'autoreset_mode': AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, config: EnvConfig | None = None,
                 table: Table | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ValueError(f'VectorFoosballEnv does not render (render_mode {render_mode!r})')
        super().__init__(num_envs, config, table, self_play=False)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
            raise ValueError(f'autoreset_mode must be SAME_STEP or NEXT_STEP, not '
                             f'{self.autoreset_mode}')
        self.metadata = {**self.metadata, 'autoreset_mode': self.autoreset_mode}
        self._pending_reset = np.zeros(num_envs, dtype=np.bool_)  # NEXT_STEP: ended last step
        self.team = self.config.learner
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._choose_opponent: OpponentChooser | None = None

    def choose_opponents(self, chooser: OpponentChooser | None) -> None:
        """Per-table opponents (the league): at every episode start of table i, from the
        next on, its opponent is the registry agent chooser(i) names, (agent, params or None);
        None: config.opponent on every table, as without a chooser."""
        self._choose_opponent = chooser

    def _reset_one(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        match = self._matches[index]
        if self._choose_opponent is not None:
            agent, params = self._choose_opponent(index)
            match.config = dataclasses.replace(self.config, opponent=agent,
                                               opponent_params=params)
        else:
            match.config = self.config
        super()._reset_one(index, seed, observations)

    def set_handicap(self, frames: int) -> None:
        """Every table's opponent handicap from its next episode on."""
        frames = check_reset_options({'handicap_frames': frames})
        for match in self._matches:
            match.handicap_frames = frames

    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict | None = None):
        seeds = table_seeds(seed, self.num_envs)
        handicap = check_reset_options(options)
        if handicap is not None:
            self.set_handicap(handicap)
        self._pending_reset[:] = False
        return self._reset_tables(seeds), self._infos()

    def _infos(self) -> dict[str, Any]:
        matches = self._matches
        mask = np.ones(self.num_envs, dtype=np.bool_)
        return {
            'score': np.array([match.game.score for match in matches], dtype=np.int64),
            '_score': mask,
            'scorer': np.array([match.scorer for match in matches], dtype=np.int64),
            '_scorer': mask.copy(),
            'phase': np.array([match.game.phase for match in matches], dtype=np.int64),
            '_phase': mask.copy(),
            'step': np.array([match.game.step_count for match in matches], dtype=np.int64),
            '_step': mask.copy(),
        }

    def step(self, actions):
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            return self._step_next_reset(actions)
        observations, rewards, terminations, ended = self._step_decision(actions)
        final: dict[str, Any] = {}
        for index in np.flatnonzero(ended).tolist():
            final = self._add_info(final, {'final_obs': observations[index].copy(),
                                           'final_info': self._matches[index].info()}, index)
            self._reset_one(index, None, observations)
        infos = self._infos()
        infos.update(final)
        return observations, rewards, terminations, ended & ~terminations, infos

    def _step_next_reset(self, actions):
        """NEXT_STEP: tables that ended last step are reset instead of stepped."""
        resetting = self._pending_reset.copy()
        first = np.empty((self.num_streams, self._size), dtype=np.float32)
        for index in np.flatnonzero(resetting).tolist():
            self._reset_one(index, None, first)
        observations, rewards, terminations, ended = self._step_decision(actions, ~resetting)
        observations[resetting] = first[resetting]
        self._pending_reset = ended
        return observations, rewards, terminations, ended & ~terminations, self._infos()

    def close_extras(self, **kwargs: Any) -> None:
        self._matches = []


class VectorSelfPlayEnv(_VectorTables):
    """N self-play tables (FoosballParallelEnv's episodes) stepped in one loop: 2N streams,
    table i's home learner at row 2 i and its away learner at row 2 i + 1.

    For batched self-play training (the thesis' opponent mode Self, 4.1.11): one network call
    answers every stream. reset(seed=s) seeds table i with s + i (a list: one seed per table);
    step(actions) takes (2N, 4) choices and returns observations (2N, 44 * frames), rewards,
    terminations and truncations (2N,), and infos with 'score', 'scorer' and 'step' per table
    (N,). Autoreset is same-step as in VectorFoosballEnv: a table whose episode ended returns
    its new episode's first observations, the ended ones in infos['final_obs'] (object array
    over the 2N streams, masked by infos['_final_obs']). Table i equals a FoosballParallelEnv
    reset with seed s + i and stepped alike, bit for bit.
    """

    def __init__(self, num_envs: int, config: EnvConfig | None = None,
                 table: Table | None = None) -> None:
        super().__init__(num_envs, config, table, self_play=True)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        return self._reset_tables(table_seeds(seed, self.num_envs)), self._infos()

    def _infos(self) -> dict[str, Any]:
        matches = self._matches
        return {
            'score': np.array([match.game.score for match in matches], dtype=np.int64),
            'scorer': np.array([match.scorer for match in matches], dtype=np.int64),
            'step': np.array([match.game.step_count for match in matches], dtype=np.int64),
        }

    def step(self, actions):
        observations, rewards, terminations, ended = self._step_decision(actions)
        infos = {}
        if ended.any():
            final = np.full(self.num_streams, None, dtype=object)
            for row in np.flatnonzero(ended):
                final[row] = observations[row].copy()
            for index in np.flatnonzero(ended[::len(self.learners)]).tolist():
                self._reset_one(index, None, observations)
            infos = {'final_obs': final, '_final_obs': ended}
        infos.update(self._infos())
        return observations, rewards, terminations, ended & ~terminations, infos
