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
  ActionDecoder.fast_step = slide speed / rate (16.7 mm: what the rod travels in one step
  at full speed) or slow_step = a fifth of that (3.3 mm), clamped to the rod's travel.
- 'absolute' actions: `3 * position + spin`, the slide target k * 1 cm for k = -K ... K
  (K = ceil(travel / 1 cm), the outermost clamped to the travel), so the count differs by
  rod: 67, 43, 19 and 27 positions, times 3 spins.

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

from foosball_agents.handicap import Handicap
from foosball_agents.registry import AGENT_NAMES, make_agent
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics
from foosball_sim.table import ROD_COUNT, Table, Team, ball_to_team_frame, load_table
from foosball_sim.types import Observation, Policy, RodTargets

__all__ = [
    'ABSOLUTE_RESOLUTION',
    'FRAME_SIZE',
    'SLIDE_MOVES',
    'SPIN_CHOICES',
    'VELOCITY_SCALE',
    'ActionDecoder',
    'EnvConfig',
    'FoosballEnv',
    'FoosballParallelEnv',
    'FrameStack',
    'ObservationEncoder',
    'VectorFoosballEnv',
    'VectorSelfPlayEnv',
    'decode_action',
    'make_async_vector_env',
    'make_sync_vector_env',
    'observation_vector',
    'opponent_seed',
]

FRAME_SIZE = 44  # thesis 4.1.3: 2 vectors (ball position, velocity) + 8 rods x 5 scalars
SOURCE_SIZE = 36  # ObservationEncoder's gather source: the 28 inputs and 8 rod x positions
ROD_VALUES = 5  # per rod: translation target, rotation target, angle, rod x, vertical offset
VELOCITY_SCALE = 5.0  # m/s to 1 (99.9 % of ball speeds in SB/IB play are below 5 m/s)
SPIN_SCALE = math.pi / 2  # rad to 1: AVOID -1, BLOCK 0
VELOCITY_BOUND = 2.0  # normalised |velocity| clip (10 m/s)
POSITION_BOUND = 1.1  # normalised |ball x|, |ball y| bound (the ball stays within 1.03)
SLIDE_MOVES = ('fast up', 'slow up', 'stay', 'slow down', 'fast down')
SPIN_CHOICES = ('avoid', 'block', 'shoot')
SLOW_FRACTION = 0.2  # slow slide step / fast slide step
ABSOLUTE_RESOLUTION = 0.01  # m between absolute slide positions (thesis 4.1.2)
ACTION_MODES = ('relative', 'absolute')
REWARDS = ('distance', 'goals')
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
    action_mode: 'relative' (15 per rod) or 'absolute' (1 cm slide positions x 3 spins).
    reward: 'distance' (eq. 4.5, negated) or 'goals' (eq. 4.6).
    frames: frames stacked into one observation (thesis 4.1.10: 1, 4, 30, 60, 120).
    episode_seconds: truncation time (thesis Table 4.1: max episode length 30 s).
    """

    team: str = 'home'
    opponent: str = 'sb'
    opponent_params: Mapping[str, Any] | None = None
    handicap_frames: int = 0
    action_mode: str = 'relative'
    reward: str = 'distance'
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


# --- observation --------------------------------------------------------------------------


class ObservationEncoder:
    """Builds the 44-value frame of thesis 4.1.3 (layout and scales: module docstring).

    `encode` takes the ball in the team frame and the team-relative joints (as in an
    Observation); `from_observation` reads them from an Observation. Both write into `out`
    (float32, FRAME_SIZE) when given and return it. The environments use the two halves:
    `fill` a source row per table, then `finish` a whole batch of rows at once.
    """

    def __init__(self, table: Table) -> None:
        self.table = table
        length, width = table.field.length, table.field.width
        travel = table.slide_travel
        spin_bound = max(abs(table.limits.spin_min), abs(table.limits.spin_max)) / SPIN_SCALE
        # Gather source: [ball 4 | own joints 8 (slides, spins) | opponent joints 8 |
        # own slide targets 4 | own spin targets 4 | rod x own 4 | rod x opponent 4].
        self._source = np.zeros(SOURCE_SIZE)
        self._source[28:32] = table.rod_x_own
        self._source[32:36] = table.rod_x_opponent
        gather = [0, 1, 2, 3]
        offset = [length / 2, width / 2, 0.0, 0.0]
        scale = [2 / length, 2 / width, 1 / VELOCITY_SCALE, 1 / VELOCITY_SCALE]
        bound = [POSITION_BOUND, POSITION_BOUND, VELOCITY_BOUND, VELOCITY_BOUND]
        for side in range(2):  # own rods, then opponent rods
            joints = 4 + 8 * side
            sign = 1.0 if side == 0 else -1.0  # opponent joints into the learner's frame
            for rod in range(ROD_COUNT):
                slide, spin = joints + rod, joints + ROD_COUNT + rod
                target_slide = 20 + rod if side == 0 else slide
                target_spin = 24 + rod if side == 0 else spin
                gather += [target_slide, target_spin, spin, 28 + 4 * side + rod, slide]
                offset += [0.0, 0.0, 0.0, length / 2, 0.0]
                scale += [sign / travel[rod], sign / SPIN_SCALE, sign / SPIN_SCALE,
                          2 / length, sign / travel[rod]]
                bound += [1.0, spin_bound, spin_bound, 1.0, 1.0]
        self._gather = np.array(gather)
        self._offset = np.array(offset)
        self._scale = np.array(scale)
        self.high = np.array(bound, dtype=np.float32)
        self.low = -self.high

    def encode(self, ball: Sequence[float], own_slide, own_spin, opponent_slide,
               opponent_spin, target_slide, target_spin,
               out: np.ndarray | None = None) -> np.ndarray:
        """One frame from team-frame ball (x, y, vx, vy) and team-relative joints."""
        source = self._source
        source[0:4] = ball
        source[4:8] = own_slide
        source[8:12] = own_spin
        source[12:16] = opponent_slide
        source[16:20] = opponent_spin
        source[20:24] = target_slide
        source[24:28] = target_spin
        return self.finish(source, out)

    def source(self, rows: int | None = None) -> np.ndarray:
        """A gather source for `fill` and `finish`: (SOURCE_SIZE,) or (rows, SOURCE_SIZE),
        with the constant rod x positions filled in."""
        shape = (SOURCE_SIZE,) if rows is None else (rows, SOURCE_SIZE)
        source = np.zeros(shape)
        source[..., 28:36] = self._source[28:36]
        return source

    @staticmethod
    def fill(source: np.ndarray, ball: Sequence[float], own: np.ndarray,
             opponent: np.ndarray, target_slide, target_spin) -> None:
        """Write one frame's inputs into a source row: team-frame ball (x, y, vx, vy), each
        team's joints as one (8,) row, slides then spins (TablePhysics.joint_position's
        layout), and the own targets."""
        source[0:4] = ball
        source[4:12] = own
        source[12:20] = opponent
        source[20:24] = target_slide
        source[24:28] = target_spin

    def finish(self, source: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Frames (..., 44) float32 from filled sources (..., SOURCE_SIZE): one call for a
        whole batch of tables, element for element what `encode` computes."""
        raw = np.take(source, self._gather, axis=-1)
        raw -= self._offset
        if out is None:
            out = np.empty(raw.shape, dtype=np.float32)
        np.multiply(raw, self._scale, out=out)
        np.minimum(out, self.high, out=out)
        np.maximum(out, self.low, out=out)
        return out

    def from_observation(self, observation: Observation, targets: RodTargets | None = None,
                         out: np.ndarray | None = None) -> np.ndarray:
        """The frame of a live Observation (its own targets unless `targets` is given)."""
        targets = observation.targets if targets is None else targets
        return self.encode(
            (*observation.ball_position, *observation.ball_velocity),
            observation.own.slide, observation.own.spin,
            observation.opponent.slide, observation.opponent.spin,
            targets.slide, targets.spin, out)


@functools.cache
def _default_table() -> Table:
    return load_table()


@functools.lru_cache(maxsize=8)
def _encoder_for(table: Table) -> ObservationEncoder:
    return ObservationEncoder(table)


def observation_vector(observation: Observation, targets: RodTargets | None = None, *,
                       table: Table | None = None) -> np.ndarray:
    """The 44-value float32 frame for a live Observation, as the environments build it.

    `targets` are the team's current rod targets (default: observation.targets, which the
    simulator and agent_node fill with what the team last commanded). For a stream of
    observations keep one ObservationEncoder (and a FrameStack for multi-frame input).
    """
    encoder = _encoder_for(table if table is not None else _default_table())
    return encoder.from_observation(observation, targets)


class FrameStack:
    """The last `frames` frames, oldest first, as one flat float32 vector.

    `reset(frame)` fills every slot with the first frame of an episode; `push(frame)` drops
    the oldest. `vector` is the live buffer (copy it to keep it).
    """

    def __init__(self, frames: int, size: int = FRAME_SIZE) -> None:
        if frames < 1:
            raise ValueError(f'frames must be >= 1, got {frames}')
        self.frames, self.size = frames, size
        self.vector = np.zeros(frames * size, dtype=np.float32)

    def reset(self, frame: np.ndarray) -> np.ndarray:
        self.vector.reshape(self.frames, self.size)[:] = frame
        return self.vector

    def push(self, frame: np.ndarray) -> np.ndarray:
        vector, size = self.vector, self.size
        if self.frames > 1:
            vector[:-size] = vector[size:]
        vector[-size:] = frame
        return vector


# --- actions ------------------------------------------------------------------------------


class ActionDecoder:
    """Maps one discrete choice per rod to rod targets (layout: module docstring).

    `nvec` is the choice count per rod (the MultiDiscrete space's nvec). `decode` takes an
    (..., 4) integer array and the current slide targets of the same leading shape and
    returns new (slide, spin) target arrays; it checks the choices are in range.
    """

    def __init__(self, table: Table, mode: str = 'relative') -> None:
        if mode not in ACTION_MODES:
            raise ValueError(f'action mode must be one of {ACTION_MODES}, not {mode!r}')
        self.table, self.mode = table, mode
        self.travel = table.slide_travel.copy()
        presets = table.spin_presets.as_array()  # avoid, block, shoot
        self.fast_step = table.limits.slide_speed * table.physics.dt
        self.slow_step = SLOW_FRACTION * self.fast_step
        if mode == 'relative':
            moves = np.array([self.fast_step, self.slow_step, 0.0, -self.slow_step,
                              -self.fast_step])
            slides = [moves] * ROD_COUNT
        else:
            slides = []
            for travel in self.travel:
                half = math.ceil(travel / ABSOLUTE_RESOLUTION - 1e-9)
                positions = np.arange(-half, half + 1) * ABSOLUTE_RESOLUTION
                slides.append(np.clip(positions, -travel, travel))
        counts = [len(values) * len(SPIN_CHOICES) for values in slides]
        self.nvec = np.array(counts, dtype=np.int64)
        width = max(counts)
        self._slide = np.zeros((ROD_COUNT, width))
        self._spin = np.zeros((ROD_COUNT, width))
        for rod, values in enumerate(slides):
            self._slide[rod, :counts[rod]] = np.repeat(values, len(SPIN_CHOICES))
            self._spin[rod, :counts[rod]] = np.tile(presets, len(values))
        self._rods = np.arange(ROD_COUNT)
        self._limit = self.nvec.astype(np.uint64)
        self._counts = tuple(counts)
        self._relative = mode == 'relative'

    def slide_values(self, rod: int) -> np.ndarray:
        """The slide step (relative) or position (absolute) of each choice of a rod."""
        return self._slide[rod, :self.nvec[rod]].copy()

    def decode(self, action, current_slide: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(slide targets, spin targets) for choices `action`, shape (..., 4)."""
        action = np.asarray(action)
        if action.ndim == 1:  # the common case, checked in Python (faster for 4 values)
            valid = len(action) == ROD_COUNT and all(
                0 <= choice < count for choice, count in zip(action.tolist(), self._counts,
                                                             strict=True))
        else:
            valid = action.shape[-1:] == (ROD_COUNT,) and bool(
                (action.astype(np.uint64) < self._limit).all())
        if not valid:
            raise ValueError(f'action {action!r} outside MultiDiscrete({self.nvec.tolist()})')
        slide = self._slide[self._rods, action]
        if self._relative:
            slide += current_slide
            np.minimum(slide, self.travel, out=slide)
            np.maximum(slide, -self.travel, out=slide)
        return slide, self._spin[self._rods, action]


@functools.lru_cache(maxsize=8)
def _decoder_for(table: Table, mode: str) -> ActionDecoder:
    return ActionDecoder(table, mode)


def decode_action(action, current_targets: RodTargets, mode: str = 'relative', *,
                  table: Table | None = None) -> RodTargets:
    """The rod targets one MultiDiscrete action asks for, given the current targets.

    Relative moves start from current_targets.slide (clamped to the travel); absolute ones
    ignore it. The spin is always one of the presets (AVOID, BLOCK, SHOOT).
    """
    decoder = _decoder_for(table if table is not None else _default_table(), mode)
    slide, spin = decoder.decode(action, np.asarray(current_targets.slide, dtype=float))
    return RodTargets(slide, spin)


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
    """One table: a fresh Game per episode, its learners' frame stacks and targets, and the
    opponent policy (when one team is not learning). Shared by all three environments."""

    def __init__(self, table: Table, config: EnvConfig, learners: tuple[Team, ...],
                 encoder: ObservationEncoder, decoder: ActionDecoder) -> None:
        self.table, self.config, self.learners = table, config, learners
        self.encoder, self.decoder = encoder, decoder
        self.opponent_team = learners[0].opponent if len(learners) == 1 else None
        self.handicap_frames = config.handicap_frames
        self.max_steps = max(1, round(config.episode_seconds * table.physics.rate))
        self.stacks = {team: FrameStack(config.frames) for team in Team}
        self._frame = np.zeros(FRAME_SIZE, dtype=np.float32)
        self._source = encoder.source()
        self._goal = (table.field.length, table.field.width / 2)
        self._distance = config.reward == 'distance'
        self.opponent: Policy | None = None
        self.game: Game | None = None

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
            self.stacks[team].reset(self._encode(team))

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
        current = self.game.targets[team]
        slide, spin = self.decoder.decode(action, current.slide)
        self.game.set_targets(team, RodTargets(slide, spin))

    def advance(self, encode: bool = True) -> tuple[bool, bool]:
        """The opponent acts, the game steps; returns (terminated, truncated) and updates
        every learner's frame stack (encode=False: the caller encodes and pushes)."""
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
        if encode:
            for team in self.learners:
                self.stacks[team].push(self._encode(team))
        return terminated, truncated

    def reward(self, team: Team) -> float:
        """This step's reward from a team's view (eq. 4.5 negated, or eq. 4.6)."""
        if self._distance:
            x, y = self.ball.state[0], self.ball.state[1]
            if team == Team.AWAY:
                x, y = self.table.field.length - x, self.table.field.width - y
            dx, dy = x - self._goal[0], y - self._goal[1]
            return -math.sqrt(dx * dx + dy * dy)
        if self.scorer == NO_SCORER:
            return 0.0
        return 1.0 if self.scorer == team else -1.0

    def info(self) -> dict[str, Any]:
        game = self.game
        return {'score': np.array(game.score, dtype=np.int64), 'scorer': self.scorer,
                'phase': int(game.phase), 'step': game.step_count}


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

    metadata: ClassVar[dict[str, Any]] = {'render_modes': [], 'render_fps': 120}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None) -> None:
        super().__init__()
        self.config = config or EnvConfig()
        self.table = table if table is not None else _default_table()
        self.team = self.config.learner
        self.encoder = ObservationEncoder(self.table)
        self.decoder = ActionDecoder(self.table, self.config.action_mode)
        self.action_space = spaces.MultiDiscrete(self.decoder.nvec)
        self.observation_space = _observation_space(self.encoder, self.config.frames)
        self._match = _Match(self.table, self.config, (self.team,), self.encoder, self.decoder)
        self._stack = self._match.stacks[self.team]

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
        return self._stack.vector.copy(), self._match.info()

    def step(self, action):
        match = self._match
        match.apply(self.team, action)
        terminated, truncated = match.advance()
        return (self._stack.vector.copy(), match.reward(self.team), terminated, truncated,
                match.info())


# --- PettingZoo: both teams learn -----------------------------------------------------------


class FoosballParallelEnv(ParallelEnv):
    """Self-play: agents 'home' and 'away', each with FoosballEnv's spaces in its own team
    frame and its own reward; a goal terminates both, the time limit truncates both.

    Uses the table options of EnvConfig (action_mode, reward, frames, episode_seconds);
    team, opponent, opponent_params and handicap_frames do not apply. reset options are
    accepted and not used. An agent left out of step's actions keeps its targets.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'name': 'foosball_v0', 'render_modes': [], 'render_fps': 120,
        'is_parallelizable': True}

    def __init__(self, config: EnvConfig | None = None, table: Table | None = None) -> None:
        self.config = config or EnvConfig()
        self.table = table if table is not None else _default_table()
        self.encoder = ObservationEncoder(self.table)
        self.decoder = ActionDecoder(self.table, self.config.action_mode)
        self.possible_agents = [team.label for team in Team]
        self.agents: list[str] = []
        self._teams = {team.label: team for team in Team}
        self._observation_spaces = {
            agent: _observation_space(self.encoder, self.config.frames)
            for agent in self.possible_agents}
        self._action_spaces = {agent: spaces.MultiDiscrete(self.decoder.nvec)
                               for agent in self.possible_agents}
        self._match = _Match(self.table, self.config, tuple(Team), self.encoder, self.decoder)
        self._np_random: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self._action_spaces[agent]

    @property
    def game(self) -> Game:
        return self._match.game

    def _observations(self) -> dict[str, np.ndarray]:
        stacks = self._match.stacks
        return {agent: stacks[self._teams[agent]].vector.copy() for agent in self.agents}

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


class VectorFoosballEnv(gymnasium.vector.VectorEnv):
    """N tables, each a FoosballEnv's episode logic, stepped in one loop on batched arrays.

    reset(seed=s) seeds table i with s + i (a list gives one seed per table; None draws from
    each table's generator); step(actions) takes (N, 4) integer choices and returns
    observations (N, 44 * frames) float32, rewards (N,) float64, terminations and
    truncations (N,) bool, and infos as Gymnasium's vector envs batch them (score (N, 2),
    scorer, phase, step (N,), each with its `_key` mask).

    Autoreset is same-step (metadata['autoreset_mode']): a table whose episode ended is reset
    within the same step (drawing its next seed from its own generator) and returns the new
    episode's first observation; the last observation of the ended episode is in
    infos['final_obs'][i] and its info in infos['final_info'], present only in a step where
    an episode ended. Results equal make_sync_vector_env(N, config) and N FoosballEnv reset
    with the same seeds, bit for bit.
    """

    metadata: ClassVar[dict[str, Any]] = {
        'render_modes': [], 'render_fps': 120, 'autoreset_mode': AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, config: EnvConfig | None = None,
                 table: Table | None = None) -> None:
        if num_envs < 1:
            raise ValueError(f'num_envs must be >= 1, got {num_envs}')
        self.num_envs = num_envs
        self.config = config or EnvConfig()
        self.table = table if table is not None else _default_table()
        self.team = self.config.learner
        self.encoder = ObservationEncoder(self.table)
        self.decoder = ActionDecoder(self.table, self.config.action_mode)
        self.single_action_space = spaces.MultiDiscrete(self.decoder.nvec)
        self.single_observation_space = _observation_space(self.encoder, self.config.frames)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.matches = [_Match(self.table, self.config, (self.team,), self.encoder,
                               self.decoder) for _ in range(num_envs)]
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._size = FRAME_SIZE * self.config.frames
        self._sources = self.encoder.source(num_envs)  # one frame's inputs per table

    def set_handicap(self, frames: int) -> None:
        """Every table's opponent handicap from its next episode on."""
        frames = _check_options({'handicap_frames': frames})
        for match in self.matches:
            match.handicap_frames = frames

    def _reset_one(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        if seed is not None or self._rngs[index] is None:
            self._rngs[index], _ = seeding.np_random(seed)
        match = self.matches[index]
        match.reset(seed if seed is not None else _next_seed(self._rngs[index]))
        observations[index] = match.stacks[self.team].vector

    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict | None = None):
        seeds = _table_seeds(seed, self.num_envs)
        handicap = _check_options(options)
        if handicap is not None:
            self.set_handicap(handicap)
        observations = np.empty((self.num_envs, self._size), dtype=np.float32)
        for index, table_seed in enumerate(seeds):
            self._reset_one(index, table_seed, observations)
        return observations, self._infos()

    def _infos(self) -> dict[str, Any]:
        matches = self.matches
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
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, ROD_COUNT):
            raise ValueError(f'actions must have shape ({self.num_envs}, {ROD_COUNT}), '
                             f'not {actions.shape}')
        team, matches, sources = self.team, self.matches, self._sources
        # Decode every table's action in one call, step the tables, encode in one call.
        current = np.array([match.game.targets[team].slide for match in matches])
        slides, spins = self.decoder.decode(actions, current)
        rewards, terminations, truncations = [], [], []
        for index, match in enumerate(matches):
            match.game.set_targets(team, RodTargets(slides[index], spins[index]))
            terminated, truncated = match.advance(encode=False)
            rewards.append(match.reward(team))
            terminations.append(terminated)
            truncations.append(truncated)
            match.fill_source(team, sources[index])
        frames = self.encoder.finish(sources)
        if self.config.frames == 1:
            observations = frames  # (a table's one-frame stack is only read after reset)
        else:
            observations = np.empty((self.num_envs, self._size), dtype=np.float32)
            for index, match in enumerate(matches):
                observations[index] = match.stacks[team].push(frames[index])
        final: dict[str, Any] = {}
        for index in range(self.num_envs):
            if terminations[index] or truncations[index]:
                final = self._add_info(final, {'final_obs': observations[index].copy(),
                                               'final_info': matches[index].info()}, index)
                self._reset_one(index, None, observations)
        infos = self._infos()
        infos.update(final)
        return (observations, np.array(rewards), np.array(terminations, dtype=np.bool_),
                np.array(truncations, dtype=np.bool_), infos)

    def close_extras(self, **kwargs: Any) -> None:
        self.matches = []


class VectorSelfPlayEnv:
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
        if num_envs < 1:
            raise ValueError(f'num_envs must be >= 1, got {num_envs}')
        self.num_envs = num_envs
        self.num_streams = 2 * num_envs
        self.config = config or EnvConfig()
        self.table = table if table is not None else _default_table()
        self.encoder = ObservationEncoder(self.table)
        self.decoder = ActionDecoder(self.table, self.config.action_mode)
        self.single_action_space = spaces.MultiDiscrete(self.decoder.nvec)
        self.single_observation_space = _observation_space(self.encoder, self.config.frames)
        self.matches = [_Match(self.table, self.config, tuple(Team), self.encoder,
                               self.decoder) for _ in range(num_envs)]
        self.teams = [team for _ in range(num_envs) for team in Team]  # per stream
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._size = FRAME_SIZE * self.config.frames
        self._sources = self.encoder.source(self.num_streams)

    def _reset_one(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        if seed is not None or self._rngs[index] is None:
            self._rngs[index], _ = seeding.np_random(seed)
        match = self.matches[index]
        match.reset(seed if seed is not None else _next_seed(self._rngs[index]))
        for team in Team:
            observations[2 * index + team] = match.stacks[team].vector

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        seeds = _table_seeds(seed, self.num_envs)
        observations = np.empty((self.num_streams, self._size), dtype=np.float32)
        for index, table_seed in enumerate(seeds):
            self._reset_one(index, table_seed, observations)
        return observations, self._infos()

    def _infos(self) -> dict[str, Any]:
        matches = self.matches
        return {
            'score': np.array([match.game.score for match in matches], dtype=np.int64),
            'scorer': np.array([match.scorer for match in matches], dtype=np.int64),
            'step': np.array([match.game.step_count for match in matches], dtype=np.int64),
        }

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_streams, ROD_COUNT):
            raise ValueError(f'actions must have shape ({self.num_streams}, {ROD_COUNT}), '
                             f'not {actions.shape}')
        matches, sources, teams = self.matches, self._sources, self.teams
        current = np.array([match.game.targets[team].slide
                            for match in matches for team in Team])
        slides, spins = self.decoder.decode(actions, current)
        rewards = np.empty(self.num_streams)
        ended = np.zeros(self.num_streams, dtype=np.bool_)
        terminations = np.zeros(self.num_streams, dtype=np.bool_)
        for index, match in enumerate(matches):
            for team in Team:
                row = 2 * index + team
                match.game.set_targets(team, RodTargets(slides[row], spins[row]))
            terminated, truncated = match.advance(encode=False)
            for team in Team:
                row = 2 * index + team
                rewards[row] = match.reward(team)
                terminations[row] = terminated
                ended[row] = terminated or truncated
                match.fill_source(team, sources[row])
        frames = self.encoder.finish(sources)
        if self.config.frames == 1:
            observations = frames
        else:
            observations = np.empty((self.num_streams, self._size), dtype=np.float32)
            for row, team in enumerate(teams):
                observations[row] = matches[row // 2].stacks[team].push(frames[row])
        infos = {}
        if ended.any():
            final = np.full(self.num_streams, None, dtype=object)
            for row in np.flatnonzero(ended):
                final[row] = observations[row].copy()
            for index in np.flatnonzero(ended[::2]):
                self._reset_one(int(index), None, observations)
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
