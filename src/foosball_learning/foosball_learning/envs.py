"""Learning environments for the DQN of thesis chapter 4 (section 4.1): Gymnasium, PettingZoo
and a batched vector form over the simulator's Game.

- FoosballEnv: one team learns, the other is a project agent (registry name, default SB),
  optionally handicapped (thesis 4.1.12). Gymnasium API.
- FoosballParallelEnv: both teams learn ('home', 'away'): self-play. PettingZoo parallel API.
- VectorFoosballEnv: N tables stepped per call on batched numpy arrays, with same-step
  autoreset; it equals N FoosballEnv stepped alike, minus their per-call overhead.

Per rod one discrete choice (gymnasium.spaces.MultiDiscrete with four entries), so the four
per-rod DQNs of the thesis (Figure 4.1) each own one entry:

- 'relative' actions (thesis 4.1.2, Figure 4.2): 15 per rod, `3 * move + spin`, move in
  (fast up, slow up, stay, slow down, fast down), spin in (AVOID, BLOCK, SHOOT). "Up" is a
  positive slide (the team's left). The slide target moves from the current target by
  ActionCodec.fast_step = slide speed / rate (16.7 mm: what the rod travels in one step
  at full speed) or slow_step = a fifth of that (3.3 mm), clamped to the rod's travel.
- 'absolute' actions: `3 * position + spin`, the slide target k * 1 cm for k = -K ... K
  (K = ceil(travel / 1 cm), the outermost clamped to the travel), so the count differs by
  rod: 67, 43, 19 and 27 positions, times 3 spins.
- 'residual' actions: `3 * offset + spin`, 15 per rod like 'relative', but the slide target
  is Interpolated Block's (thesis Algorithm 2, for the state the learner sees) offset by
  (+1, +1/2, 0, -1/2, -1) foot widths, clamped to the travel: the policy starts from IB's
  intercept geometry and learns its departures and its spins (residual RL).

Observation: FRAME_SIZE = 44 values per frame (thesis 4.1.3), float32, in the learner's team
frame (it attacks +x), `frames` frames stacked oldest first. One frame:

    [0:4]    ball x, y, vx, vy
    [4:24]   own rods, goalkeeper ... attack: 5 values each
    [24:44]  opponent rods, its goalkeeper ... attack: 5 values each
    per rod: translation target, rotation target, angle, rod x, vertical offset (slide)

The opponent's targets are not observable (not on the real table either), so its rod's
"targets" are its current slide and spin. Opponent rods are expressed in the learner's
frame: vertical offset = the rod's y offset in the learner's frame (minus the opponent's own
slide), angle positive with the feet towards the learner's attack direction (minus the
opponent's own spin). Scales, to roughly [-1, 1]: x -> (x - L/2) / (L/2), y -> (y - W/2) /
(W/2), velocities / VELOCITY_SCALE (5 m/s), slides and slide targets / the rod's travel,
spins / (pi / 2) (AVOID -1, BLOCK 0, SHOOT 0.32). Own targets are clamped to what the rods
can reach; the vector is clipped to the declared Box (a ball faster than 10 m/s).

Rewards, from the learner's view, once per step (docs/learning.md):
- 'distance': -sqrt((b.x - 1.2)^2 + (b.y - 0.34)^2) (eq. 4.5, negated: the thesis minimises
  the distance, Gymnasium maximises the reward), b the ball where the physics left it in this
  step, before the rules restart a scored or stalled ball at the centre;
- 'goals': +1 for a goal scored in this step, -1 for one received, else 0 (eq. 4.6).

Episodes (thesis 4.1: "from when the ball is placed in the middle until a goal is scored or
the game ends due to the time limit"): a goal terminates, `episode_seconds` (Table 4.1: 30 s)
truncates; a stall reset is no episode end. Every reset starts a fresh Game seeded with the
reset seed (without a seed: a draw from self.np_random); the opponent's seed derives from it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from foosball_agents.encoding import (
    ACTION_MODES,
    FRAME_SIZE,
    ActionCodec,
    NetworkInput,
    ObservationEncoder,
    default_table,
)
from foosball_agents.handicap import Handicap
from foosball_agents.reference import InterpolatedBlock
from foosball_agents.registry import AGENT_NAMES, make_agent
from foosball_core.table import ROD_COUNT, Table, Team, ball_to_team_frame
from foosball_core.types import Observation, Policy, RodTargets
from foosball_sim.drawing import MatchDrawing, score_caption
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics

__all__ = [
    'EnvConfig',
    'FoosballEnv',
    'FoosballParallelEnv',
    'VectorFoosballEnv',
    'VectorSelfPlayEnv',
    'make_async_vector_env',
    'make_sync_vector_env',
    'opponent_seed',
]

REWARDS = ('shaped', 'distance', 'goals')
# 'shaped': potential -SHAPING_SCALE * (ball's distance to the opponent's goal) / field length.
# Below 1 / (the farthest distance / length), so that no shaping outweighs a goal.
SHAPING_SCALE = 0.5
NO_SCORER = -1  # info['scorer'] when nobody scored in the step
_SEED_LIMIT = 2**31 - 1
_OPPONENT_SEED_KEY = 0x0990  # mixed with the game seed for the opponent's seed


@dataclass(frozen=True)
class EnvConfig:
    """Options of the learning environments (frozen; the defaults follow thesis Table 4.1/4.2).

    team: the learner's side, 'home' or 'away' (it sees its own team frame either way).
    opponent, opponent_params: a registry agent (foosball_agents.registry) and its parameters
        (None: config/agents/<name>.yaml defaults). Not used by FoosballParallelEnv.
    handicap_frames: the opponent sees observations this many steps old (thesis 4.1.12).
    action_mode: 'relative' (15 per rod), 'absolute' (1 cm slide positions x 3 spins) or
        'residual' (15 per rod: Interpolated Block's slide target offset by 0, +-1/2 or +-1
        foot width, x 3 spins; IB's geometry as the starting point of a policy).
    reward: 'shaped' (the default: +1 for a goal scored, -1 for one conceded, plus the
        potential-based shaping phi(next) - phi(state), phi = -0.5 x the ball's distance to
        the opponent's goal / field length, phi = 0 once a goal ends the episode), 'distance'
        (thesis eq. 4.5, negated: every step's reward is negative, so it pays to end an
        episode early, conceding too) or 'goals' (eq. 4.6, +-1 on goals only). The shaping
        sums to phi(last) - phi(first) whatever the episode's length (Ng et al. 1999: it
        leaves the best policy unchanged), and as |phi| < 1 conceding is always worse than
        defending to the time limit, and scoring better.
    frames: frames stacked into one observation (thesis 4.1.10: 1, 4, 30, 60, 120).
    episode_seconds: truncation time (thesis Table 4.1: max episode length 30 s).
    """

    team: str = 'home'
    opponent: str = 'sb'
    opponent_params: Mapping[str, Any] | None = None
    handicap_frames: int = 0
    action_mode: str = 'relative'
    reward: str = 'shaped'
    frames: int = 1
    episode_seconds: float = 30.0

    def __post_init__(self) -> None:
        if self.team not in ('home', 'away'):
            raise ValueError(f"team must be 'home' or 'away', not {self.team!r}")
        if self.opponent not in AGENT_NAMES:
            raise ValueError(f'unknown opponent {self.opponent!r}; valid agents: '
                             f'{", ".join(AGENT_NAMES)}')
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f'action_mode must be one of {ACTION_MODES}, not '
                             f'{self.action_mode!r}')
        if self.reward not in REWARDS:
            raise ValueError(f'reward must be one of {REWARDS}, not {self.reward!r}')
        if not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f'frames must be an int >= 1, not {self.frames!r}')
        if not isinstance(self.handicap_frames, int) or self.handicap_frames < 0:
            raise ValueError(f'handicap_frames must be an int >= 0, not {self.handicap_frames!r}')
        if not self.episode_seconds > 0:
            raise ValueError(f'episode_seconds must be > 0, not {self.episode_seconds!r}')

    @property
    def learner(self) -> Team:
        return Team.HOME if self.team == 'home' else Team.AWAY


def opponent_seed(game_seed: int) -> int:
    """The opponent policy's seed for a game seed (distinct from it, fixed by it)."""
    return int(np.random.SeedSequence((int(game_seed), _OPPONENT_SEED_KEY)).generate_state(1)[0])


# --- one table ----------------------------------------------------------------------------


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


class _Match:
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


RENDER_MODES = ('rgb_array',)
RENDER_WIDTH = 640  # pixels of a rendered frame (16:9)


def _check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f'render_mode must be None or one of {RENDER_MODES}, not '
                         f'{render_mode!r}')
    return render_mode


def _draw(drawing: MatchDrawing, game: Game, home: str, away: str) -> np.ndarray:
    caption = score_caption(home, away, game.score, game.elapsed, game.rules.time_limit)
    return np.ascontiguousarray(drawing.draw(game.physics, caption)[:, :, ::-1])


def _observation_space(encoder: ObservationEncoder, frames: int) -> spaces.Box:
    return spaces.Box(np.tile(encoder.low, frames), np.tile(encoder.high, frames),
                      dtype=np.float32)


def _check_options(options: dict | None) -> int | None:
    """The handicap_frames reset option (the only one), validated."""
    if not options:
        return None
    unknown = sorted(set(options) - {'handicap_frames'})
    if unknown:
        raise ValueError(f'unknown reset options {unknown}; valid: handicap_frames')
    frames = options['handicap_frames']
    if not isinstance(frames, int) or frames < 0:
        raise ValueError(f'handicap_frames must be an int >= 0, not {frames!r}')
    return frames


def _table_seeds(seed: int | Sequence[int] | None, count: int) -> list[int | None]:
    """Per-table reset seeds of a vector env: none, seed + i for one int, or one each."""
    if seed is None:
        return [None] * count
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(count)]
    seeds = list(seed)
    if len(seeds) != count:
        raise ValueError(f'{len(seeds)} seeds for {count} tables')
    return seeds


def _next_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, _SEED_LIMIT))


# --- Gymnasium: one learner -----------------------------------------------------------------


class FoosballEnv(gymnasium.Env):
    """One team learns against a project agent (thesis 4.1.11: SB by default).

    reset(seed=s) starts a fresh Game seeded with s (no seed: one drawn from self.np_random)
    and a fresh opponent seeded with opponent_seed(game seed); reset options:
    {'handicap_frames': n} changes the opponent's handicap from this episode on (thesis
    Algorithm 3 lowers it over training). step(action) applies the learner's targets, lets
    the opponent decide on the same state (synchronous, as foosball_sim.match.run_match),
    steps the game once (1/120 s) and returns the learner's observation, reward, whether a
    goal ended the episode, whether its time ran out, and info: score (home, away), scorer
    (Team value, -1 for none), phase (Phase value) and step (game steps).
    """

    metadata: ClassVar[dict[str, Any]] = {'render_modes': list(RENDER_MODES), 'render_fps': 120}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None,
                 render_mode: str | None = None) -> None:
        super().__init__()
        self.config = config or EnvConfig()
        self.table = table if table is not None else default_table()
        self.render_mode = _check_render_mode(render_mode)
        self._drawing = None
        self.team = self.config.learner
        self.encoder = ObservationEncoder(self.table)
        self.codec = ActionCodec(self.table, self.config.action_mode)
        self.action_space = spaces.MultiDiscrete(self.codec.nvec)
        self.observation_space = _observation_space(self.encoder, self.config.frames)
        self._match = _Match(self.table, self.config, (self.team,), self.encoder, self.codec)
        self._input = self._match.inputs[self.team]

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
        self._match.handicap_frames = _check_options({'handicap_frames': frames})

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        handicap = _check_options(options)
        if handicap is not None:
            self._match.handicap_frames = handicap
        self._match.reset(seed if seed is not None else _next_seed(self.np_random))
        return self._input.vector.copy(), self._match.info()

    def step(self, action):
        match = self._match
        match.apply(self.team, action)
        terminated, truncated = match.advance()
        return (self._input.vector.copy(), match.reward(self.team), terminated, truncated,
                match.info())

    def render(self) -> np.ndarray | None:
        """render_mode 'rgb_array': the table as `foosball video` draws it (H x W x 3 RGB)."""
        if self.render_mode is None:
            return None
        names = {self.team: 'learner', self.team.opponent: self.config.opponent}
        self._drawing = self._drawing or MatchDrawing(self.table, RENDER_WIDTH)
        return _draw(self._drawing, self.game, names[Team.HOME], names[Team.AWAY])


# --- PettingZoo: both teams learn -----------------------------------------------------------


class FoosballParallelEnv(ParallelEnv):
    """Self-play: agents 'home' and 'away', each with FoosballEnv's spaces in its own team
    frame and its own reward; a goal terminates both, the time limit truncates both.

    Uses the table options of EnvConfig (action_mode, reward, frames, episode_seconds);
    team, opponent, opponent_params and handicap_frames do not apply. reset options are
    accepted and not used. An agent left out of step's actions keeps its targets.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'name': 'foosball_v0', 'render_modes': list(RENDER_MODES), 'render_fps': 120,
        'is_parallelizable': True}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None,
                 render_mode: str | None = None) -> None:
        self.config = config or EnvConfig()
        self.table = table if table is not None else default_table()
        self.render_mode = _check_render_mode(render_mode)
        self._drawing = None
        self.encoder = ObservationEncoder(self.table)
        self.codec = ActionCodec(self.table, self.config.action_mode)
        self.possible_agents = [team.label for team in Team]
        self.agents: list[str] = []
        self._teams = {team.label: team for team in Team}
        self._observation_spaces = {
            agent: _observation_space(self.encoder, self.config.frames)
            for agent in self.possible_agents}
        self._action_spaces = {agent: spaces.MultiDiscrete(self.codec.nvec)
                               for agent in self.possible_agents}
        self._match = _Match(self.table, self.config, tuple(Team), self.encoder, self.codec)
        self._np_random: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self._action_spaces[agent]

    @property
    def game(self) -> Game:
        return self._match.game

    def _observations(self) -> dict[str, np.ndarray]:
        inputs = self._match.inputs
        return {agent: inputs[self._teams[agent]].vector.copy() for agent in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        self._match.reset(seed if seed is not None else _next_seed(self._np_random))
        self.agents = self.possible_agents[:]
        info = self._match.info()
        return self._observations(), {agent: dict(info) for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError('step() after the episode ended: call reset()')
        match = self._match
        for agent in self.agents:
            match.apply(self._teams[agent], actions.get(agent))
        terminated, truncated = match.advance()
        observations = self._observations()
        rewards = {agent: match.reward(self._teams[agent]) for agent in self.agents}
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
        return _draw(self._drawing, self.game, 'home', 'away')

    def close(self) -> None:
        self._drawing = None


# --- vectorised ---------------------------------------------------------------------------


def make_sync_vector_env(num_envs: int, config: EnvConfig | None = None,
                         table: Table | None = None) -> gymnasium.vector.SyncVectorEnv:
    """Gymnasium's SyncVectorEnv of FoosballEnv with same-step autoreset (the behaviour of
    VectorFoosballEnv, at a higher cost per step)."""
    config = config or EnvConfig()
    return gymnasium.vector.SyncVectorEnv(
        [functools.partial(FoosballEnv, config, table) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode.SAME_STEP)


def make_async_vector_env(num_envs: int, config: EnvConfig | None = None,
                          table: Table | None = None) -> gymnasium.vector.AsyncVectorEnv:
    """Gymnasium's AsyncVectorEnv of FoosballEnv (one process per table, same-step
    autoreset): the way to use several cores; same results as make_sync_vector_env."""
    config = config or EnvConfig()
    return gymnasium.vector.AsyncVectorEnv(
        [functools.partial(FoosballEnv, config, table) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode.SAME_STEP)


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
        self.single_observation_space = _observation_space(self.encoder, self.config.frames)
        self._matches = [_Match(self.table, self.config, self.learners, self.encoder,
                                self.codec) for _ in range(num_envs)]
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._size = FRAME_SIZE * self.config.frames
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
        match.reset(seed if seed is not None else _next_seed(self._rngs[index]))
        first = len(self.learners) * index
        for offset, team in enumerate(self.learners):
            observations[first + offset] = match.inputs[team].vector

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
        if self.config.frames == 1:
            observations = frames  # (a one-frame stack is only read after reset)
        else:
            observations = np.empty((self.num_streams, self._size), dtype=np.float32)
            for row, team in enumerate(self.teams):
                inputs = matches[row // len(learners)].inputs[team]
                if stepped is None or stepped[row // len(learners)]:
                    observations[row] = inputs.push(frames[row])
                else:
                    observations[row] = inputs.vector
        return (observations, np.array(rewards), np.array(terminations, dtype=np.bool_),
                np.array(ended, dtype=np.bool_))


class VectorFoosballEnv(_VectorTables, gymnasium.vector.VectorEnv):
    """N tables, each a FoosballEnv's episode logic, stepped in one loop on batched arrays.

    reset(seed=s) seeds table i with s + i (a list gives one seed per table; None draws from
    each table's generator); step(actions) takes (N, 4) integer choices and returns
    observations (N, 44 * frames) float32, rewards (N,) float64, terminations and
    truncations (N,) bool, and infos as Gymnasium's vector envs batch them (score (N, 2),
    scorer, phase, step (N,), each with its `_key` mask).

    Autoreset (`autoreset_mode`, also in metadata): SAME_STEP (the default, what the project's
    trainers use): a table whose episode ended is reset within the same step (drawing its next
    seed from its own generator) and returns the new episode's first observation; the last
    observation of the ended episode is in infos['final_obs'][i] and its info in
    infos['final_info'], present only in a step where an episode ended. Results equal
    make_sync_vector_env(N, config) and N FoosballEnv reset with the same seeds, bit for bit.
    NEXT_STEP (Gymnasium's default, which its vector wrappers such as NormalizeObservation
    and RecordEpisodeStatistics require): the step that ends an episode returns its last
    observation; the table's next step ignores its action and returns the new episode's first
    observation with reward 0, not terminated, not truncated.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'render_modes': [], 'render_fps': 120, 'autoreset_mode': AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, config: EnvConfig | None = None,
                 table: Table | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP) -> None:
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

    def set_handicap(self, frames: int) -> None:
        """Every table's opponent handicap from its next episode on."""
        frames = _check_options({'handicap_frames': frames})
        for match in self._matches:
            match.handicap_frames = frames

    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict | None = None):
        seeds = _table_seeds(seed, self.num_envs)
        handicap = _check_options(options)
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
        observations, rewards, terminations, ended = self._step_tables(actions)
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
        observations, rewards, terminations, ended = self._step_tables(actions, ~resetting)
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
        return self._reset_tables(_table_seeds(seed, self.num_envs)), self._infos()

    def _infos(self) -> dict[str, Any]:
        matches = self._matches
        return {
            'score': np.array([match.game.score for match in matches], dtype=np.int64),
            'scorer': np.array([match.scorer for match in matches], dtype=np.int64),
            'step': np.array([match.game.step_count for match in matches], dtype=np.int64),
        }

    def step(self, actions):
        observations, rewards, terminations, ended = self._step_tables(actions)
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


def benchmark(num_envs: int = 8, steps: int = 4000, config: EnvConfig | None = None,
              seed: int = 0) -> dict[str, float]:
    """Environment steps per second on the calling core, random actions, all three forms
    playing the same tables (seeds seed ... seed + num_envs - 1) with the same actions:
    'single' one FoosballEnv through the tables one after another, 'sync_vector'
    make_sync_vector_env and 'vector' VectorFoosballEnv with num_envs tables. Timed in
    this process's CPU time (time.process_time), so other load on the machine distorts
    the rates less than wall-clock timing would."""
    import time

    config = config or EnvConfig()
    vector = VectorFoosballEnv(num_envs, config)
    vector.action_space.seed(seed)
    batches = [vector.action_space.sample() for _ in range(max(1, steps // num_envs))]
    total = len(batches) * num_envs
    result = {}
    single = FoosballEnv(config)
    started = time.process_time()
    for index in range(num_envs):
        single.reset(seed=seed + index)
        for batch in batches:
            _, _, terminated, truncated, _ = single.step(batch[index])
            if terminated or truncated:
                single.reset()
    result['single'] = total / (time.process_time() - started)
    for name, env in (('sync_vector', make_sync_vector_env(num_envs, config)),
                      ('vector', vector)):
        env.reset(seed=seed)
        started = time.process_time()
        for batch in batches:
            env.step(batch)
        result[name] = total / (time.process_time() - started)
        env.close()
    return result


if __name__ == '__main__':
    import sys

    tables = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    for name, rate in benchmark(tables).items():
        print(f'{name:12s} {rate:8.0f} env steps/s')
