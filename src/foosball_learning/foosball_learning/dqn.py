"""The thesis' DQN (chapter 4, section 4.1) and its training algorithm (Algorithm 3), in the
style of CleanRL: one frozen config of every option (DQNConfig), small pure functions for
the maths, the moving parts in one Learner (networks, optimizer, tables, replay buffer) and
one training function, `train`, that reads top to bottom as Algorithm 3 does.

    foosball train config/train/thesis_dqn.yaml            (docs/learning.md)

What it is (section 4.1): four Dueling Double DQNs, one per rod (Figure 4.1), fed the same
44-value state per frame (4.1.3), 1 to 120 frames, the 1-D convolution stack for many
frames (4.1.10); relative (15 per rod) or absolute (1 cm) actions (4.1.2); prioritized
replay with importance-sampling weights (eq. 4.4) and per-rod priorities (4.1.14); the
double-Q target (eq. 4.2) and the dueling heads (eq. 4.3, foosball_agents.networks); MSE
loss, Adam. Options of Table 4.2: the layer layout (Table 4.3), absolute actions,
bootstrapping from SB, frames, opponent mode (self, sb, half), reward (distance eq. 4.5,
goals eq. 4.6) and solo training of one rod with SB on the other three.

Training (Algorithm 3): the replay buffer is filled first (`learning_starts`, by default its
whole size, as the thesis does), then sessions repeat until `total_steps`: play
`games_per_session` games on `num_envs` tables at once, then `train_steps_per_session`
gradient steps. Over the first `decay_fraction` (10 %) of training a linear decay runs from
1 to 0; it sets epsilon = clip(decay, 0.1, 0.9), the SB opponent's handicap
handicaps[max(0, int(decay * 4))] of [0, 3, 7, 36, 69] frames, and with bootstrapping the
probability that SB's decision replaces the greedy one (bootstrap_start * decay).

Counting: `step` is Algorithm 3's `cur`, environment steps of the learner collected in the
training phase (in self-play both sides are the learner: two per game step). The warm-up
that fills the buffer plays at the schedule of step 0 and is counted apart
(`warmup_steps`), as `cur` stays 0 in Algorithm 3 until the first training session: the
thesis run plays 1M warm-up steps and then 2M.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from torch.nn import functional

from foosball_agents.encoding import FRAME_SIZE, ActionCodec
from foosball_agents.networks import NetworkConfig, QNetworks
from foosball_agents.registry import make_agent
from foosball_core.table import ROD_COUNT, Table
from foosball_learning.batched_inference import BatchedInference
from foosball_learning.envs import REWARDS, EnvConfig, VectorFoosballEnv, VectorSelfPlayEnv
from foosball_learning.replay import PrioritizedReplayBuffer, ReplayBatch, ReplayBuffer
from foosball_learning.training import (
    StopSignals,
    evaluation_columns,
    evaluation_row,
    progress_bar,
    restore_rng_states,
    rng_states,
)
from foosball_learning.training_run import TrainerConfig, TrainingRun, require

__all__ = [
    'DQNConfig',
    'Learner',
    'Schedule',
    'Tables',
    'double_q_targets',
    'q_targets',
    'schedule',
    'td_loss',
    'train',
]

ALGORITHM = 'dqn'
STATE_FORMAT = 'foosball-dqn-state/1'
OPPONENT_MODES = ('self', 'sb', 'half')  # Table 4.2's Opponent Mode: Self, SB, Half
LOSSES = ('mse', 'huber')
EXPERT = 'sb'  # the agent bootstrapping and solo training take decisions from


@dataclass(frozen=True)
class DQNConfig(TrainerConfig):
    """Every option of the thesis DQN. Defaults: Table 4.1's values and Table 4.2's
    experiment defaults, except the network, which defaults to networks.NetworkConfig()
    (Table 4.3 layout 4 and relative actions as in Table 4.2, but one frame and no
    convolution, the cheap end of the frames experiment; config/train/thesis_dqn.yaml
    sets Table 4.2's 120 frames with convolution). docs/learning.md describes each one.
    """

    algorithm: ClassVar[str] = ALGORITHM
    # Table 4.1
    learning_rate: float = 1e-4
    epsilon_start: float = 0.9
    epsilon_end: float = 0.1
    gamma: float = 0.99
    buffer_size: int = 1_000_000
    total_steps: int = 2_000_000  # training-phase environment steps (module docstring)
    batch_size: int = 512
    target_update_interval: int = 512  # gradient steps between target network copies
    episode_seconds: float = 30.0
    train_steps_per_session: int = 256
    games_per_session: int = 16
    # Table 4.2 (the experiments) and Table 4.3 (network.layout)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    bootstrap: bool = False
    opponent: str = 'self'
    reward: str = 'distance'
    solo: bool = False
    # Algorithm 3's schedule
    handicaps: tuple[int, ...] = (0, 3, 7, 36, 69)
    decay_fraction: float = 0.1
    learning_starts: int | None = None  # transitions before training; None: buffer_size
    bootstrap_start: float = 1.0
    solo_switch_steps: int = 250_000
    # prioritized replay (eq. 4.4)
    prioritized: bool = True
    priority_alpha: float = 0.6
    priority_beta_start: float = 0.4
    priority_beta_end: float = 1.0
    priority_epsilon: float = 1e-6
    # the update
    double_q: bool = True
    loss: str = 'mse'
    max_grad_norm: float | None = None
    # running it
    num_envs: int = 16
    seed: int = 0
    threads: int = 1
    eval_interval: int = 200_000
    eval_games: int = 8
    eval_seconds: float = 60.0
    eval_opponents: tuple[str, ...] = ('sb', 'ib')
    eval_workers: int = 1
    save_interval: int = 200_000

    def __post_init__(self) -> None:
        require(self.opponent in OPPONENT_MODES,
                f'opponent must be one of {OPPONENT_MODES}, not {self.opponent!r}')
        require(self.reward in REWARDS, f'reward must be one of {REWARDS}, not {self.reward!r}')
        require(self.loss in LOSSES, f'loss must be one of {LOSSES}, not {self.loss!r}')
        require(0.0 <= self.epsilon_end <= self.epsilon_start <= 1.0,
                'need 0 <= epsilon_end <= epsilon_start <= 1')
        require(0.0 <= self.gamma <= 1.0, f'gamma must lie in [0, 1], not {self.gamma}')
        require(self.learning_rate > 0, 'learning_rate must be > 0')
        for name in ('total_steps', 'buffer_size', 'target_update_interval', 'num_envs',
                     'games_per_session', 'train_steps_per_session', 'solo_switch_steps',
                     'threads'):
            require(getattr(self, name) >= 1, f'{name} must be >= 1')
        require(self.batch_size >= 2, 'batch_size must be >= 2 (batch norm needs two)')
        require(self.opponent != 'half' or self.num_envs >= 2,
                "opponent 'half' needs num_envs >= 2")
        require(self.learning_starts is None or 1 <= self.learning_starts <= self.buffer_size,
                'learning_starts must lie in [1, buffer_size] (or be null: buffer_size)')
        require(bool(self.handicaps) and min(self.handicaps) >= 0,
                'handicaps must be frame counts >= 0')
        require(0.0 < self.decay_fraction <= 1.0, 'decay_fraction must lie in (0, 1]')
        require(0.0 <= self.bootstrap_start <= 1.0, 'bootstrap_start must lie in [0, 1]')
        require(self.priority_alpha >= 0, 'priority_alpha must be >= 0')
        require(0.0 <= self.priority_beta_start <= 1.0 and 0.0 <= self.priority_beta_end <= 1.0,
                'priority betas must lie in [0, 1]')
        require(self.max_grad_norm is None or self.max_grad_norm > 0,
                'max_grad_norm must be > 0 (or null: no clipping)')
        self.check_run_options()

    @property
    def warmup_size(self) -> int:
        return self.buffer_size if self.learning_starts is None else self.learning_starts


# --- the maths ----------------------------------------------------------------------------


def double_q_targets(rewards: torch.Tensor, terminated: torch.Tensor,
                     next_q_online: torch.Tensor, next_q_target: torch.Tensor,
                     gamma: float) -> torch.Tensor:
    """Eq. 4.2: Y = R + gamma Q(S', argmax_a Q(S', a; theta); theta^-), no bootstrapping
    after a goal. The online network picks the next action, the target network values it.
    rewards, terminated (1.0 / 0.0): (B,); next Q-values: (B, actions)."""
    best = next_q_online.argmax(dim=1, keepdim=True)
    return rewards + gamma * (1.0 - terminated) * next_q_target.gather(1, best).squeeze(1)


def q_targets(rewards: torch.Tensor, terminated: torch.Tensor, next_q_target: torch.Tensor,
              gamma: float) -> torch.Tensor:
    """The plain DQN target (double_q off): Y = R + gamma max_a Q(S', a; theta^-), the
    target network [15] both picking and valuing the action."""
    return rewards + gamma * (1.0 - terminated) * next_q_target.max(dim=1).values


def td_loss(q: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor,
            kind: str = 'mse') -> torch.Tensor:
    """The importance-weighted TD loss: mean of w (Q - Y)^2 (the thesis' MSE) or of w times
    the Huber loss."""
    if kind == 'mse':
        return (weights * (q - targets).square()).mean()
    return (weights * functional.smooth_l1_loss(q, targets, reduction='none')).mean()


@dataclass(frozen=True)
class Schedule:
    """What Algorithm 3's decay sets for one session."""

    decay: float  # 1 at the start, 0 after decay_fraction of training, then negative
    epsilon: float  # probability of a random choice, per rod
    handicap: int  # frames of delay of the SB opponent (thesis 4.1.12)
    bootstrap: float  # probability that SB's decision replaces the greedy one
    beta: float  # importance-sampling exponent, annealed over the whole run
    learning_rod: int | None  # solo: the rod that learns (the others play SB); else None


def schedule(config: DQNConfig, step: int) -> Schedule:
    """Algorithm 3 lines 6-8 at training step `step` (module docstring), plus the IS beta
    (linear from beta_start to beta_end over total_steps) and solo's rod turn (the rods
    take turns of solo_switch_steps, goalkeeper first)."""
    decay = 1.0 - step / (config.decay_fraction * config.total_steps)
    handicaps = config.handicaps
    progress = min(1.0, step / config.total_steps)
    return Schedule(
        decay=decay,
        epsilon=min(config.epsilon_start, max(config.epsilon_end, decay)),
        handicap=handicaps[max(0, int(decay * (len(handicaps) - 1)))],
        bootstrap=config.bootstrap_start * min(1.0, max(0.0, decay)) if config.bootstrap
        else 0.0,
        beta=config.priority_beta_start
        + (config.priority_beta_end - config.priority_beta_start) * progress,
        learning_rod=(step // config.solo_switch_steps) % ROD_COUNT if config.solo else None)


# --- the tables the learner plays ------------------------------------------------------------


@dataclass
class StepResult:
    """One vector step of every stream (a learner's side of one table)."""

    observations: np.ndarray  # (S, F * 44): the next states (new episodes' first where ended)
    next_frames: np.ndarray  # (S, 44): newest frame of each transition's next state
    rewards: np.ndarray  # (S,)
    terminated: np.ndarray  # (S,) bool: a goal ended the episode
    truncated: np.ndarray  # (S,) bool: the time limit ended it
    games_ended: int  # tables whose game ended in this step


class Tables:
    """The games of one run as S streams: opponent 'sb' plays num_envs tables against SB
    (VectorFoosballEnv, the learner at home), 'self' num_envs self-play tables
    (VectorSelfPlayEnv, two streams each), 'half' half of the tables of each kind."""

    def __init__(self, config: DQNConfig, table: Table) -> None:
        network = config.network
        env_config = EnvConfig(team='home', opponent=EXPERT, action_mode=network.action_mode,
                               reward=config.reward, frames=network.frames,
                               episode_seconds=config.episode_seconds)
        count = config.num_envs
        sb_tables = {'sb': count, 'self': 0, 'half': (count + 1) // 2}[config.opponent]
        self_tables = count - sb_tables
        self.sb = (VectorFoosballEnv(sb_tables, env_config, table,
                                     autoreset_mode=AutoresetMode.SAME_STEP)
                   if sb_tables else None)  # same-step: the transitions read final_obs
        self.self_play = (VectorSelfPlayEnv(self_tables, env_config, table) if self_tables
                          else None)
        self.table, self.config = table, env_config
        # SB's decisions enter the learner's action space as the nearest choices.
        self.codec = ActionCodec(table, network.action_mode)
        self.nvec = self.codec.nvec
        # Per stream: (env, its stream), to ask SB for its decision (bootstrapping, solo).
        self.sides = [(env, stream) for env in (self.sb, self.self_play) if env is not None
                      for stream in range(env.num_streams)]
        self.streams = len(self.sides)
        self.tables = count
        self.expert = make_agent(EXPERT, table)  # SB is stateless: one serves every stream

    def set_handicap(self, frames: int) -> None:
        """The SB opponents' handicap from their next game on."""
        if self.sb is not None:
            self.sb.set_handicap(frames)

    def reset(self, seed: int) -> np.ndarray:
        """Fresh games on every table (table i seeded with seed + i); the first states."""
        parts = []
        if self.sb is not None:
            parts.append(self.sb.reset(seed=seed)[0])
        if self.self_play is not None:
            parts.append(self.self_play.reset(seed=seed + self.tables)[0])
        return np.concatenate(parts)

    def expert_choices(self, streams: np.ndarray) -> np.ndarray:
        """(len(streams), 4) SB's decisions for the given streams, as choices."""
        slides, spins, current = [], [], []
        for stream in streams:
            env, env_stream = self.sides[stream]
            observation = env.observe(env_stream)
            targets = self.expert.act(observation)
            slides.append(targets.slide)
            spins.append(targets.spin)
            current.append(observation.targets.slide)
        return self.codec.encode(np.array(slides), np.array(spins), np.array(current))

    def step(self, actions: np.ndarray) -> StepResult:
        """Step every table with (S, 4) choices; ended games restart at once (same-step
        autoreset), their final observations giving the transitions' next frames."""
        parts, games_ended = [], 0
        split = self.sb.num_streams if self.sb is not None else 0
        for env, part in ((self.sb, actions[:split]), (self.self_play, actions[split:])):
            if env is None:
                continue
            observations, rewards, terminated, truncated, infos = env.step(part)
            next_frames = observations[:, -FRAME_SIZE:].copy()
            ended = terminated | truncated
            for stream in np.flatnonzero(ended):
                next_frames[stream] = infos['final_obs'][stream][-FRAME_SIZE:]
            games_ended += int(ended.sum()) // (2 if env is self.self_play else 1)
            parts.append((observations, next_frames, rewards, terminated, truncated))
        if len(parts) == 1:
            return StepResult(*parts[0], games_ended=games_ended)
        return StepResult(*(np.concatenate(arrays) for arrays in zip(*parts, strict=True)),
                          games_ended=games_ended)


# --- the learner ---------------------------------------------------------------------------


class Learner:
    """The moving parts of one run: the rod networks and their target copies, Adam, the
    tables the learner plays, the replay buffer and the run's random generator."""

    def __init__(self, config: DQNConfig, table: Table, rng: np.random.Generator) -> None:
        self.config, self.table, self.rng = config, table, rng
        self.networks = QNetworks.for_table(config.network, table)
        self.target = copy.deepcopy(self.networks).eval()
        self.optimizer = torch.optim.Adam(self.networks.parameters(), lr=config.learning_rate)
        self.tables = Tables(config, table)
        streams, frames = self.tables.streams, config.network.frames
        if config.prioritized:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                config.buffer_size, streams, frames, rng, config.priority_alpha,
                config.priority_epsilon)
        else:
            self.buffer = ReplayBuffer(config.buffer_size, streams, frames, rng)
        self.observations = np.zeros((streams, config.network.input_size), dtype=np.float32)
        self.returns = np.zeros(streams)  # of the episodes in progress
        self.lengths = np.zeros(streams, dtype=np.int64)

    def start_games(self) -> None:
        """Fresh games on every table, seeded from the run's generator."""
        self.observations = self.tables.reset(
            int(self.rng.integers(0, 2**31 - 1 - self.tables.tables)))
        self.buffer.start_episodes()
        self.returns[:], self.lengths[:] = 0.0, 0

    def choose(self, plan: Schedule, policy: BatchedInference) -> np.ndarray:
        """(S, 4) choices: greedy, with bootstrapping SB's instead at the schedule's
        probability (per stream), then a random choice per rod with probability epsilon;
        in solo training SB's on every rod but the learning one."""
        tables, rng = self.tables, self.rng
        streams = tables.streams
        choices = policy.greedy(self.observations)
        if plan.bootstrap > 0.0:
            expert = np.flatnonzero(rng.random(streams) < plan.bootstrap)
            if len(expert):
                choices[expert] = tables.expert_choices(expert)
        explore = rng.random((streams, ROD_COUNT)) < plan.epsilon
        choices = np.where(explore, rng.integers(0, tables.nvec, (streams, ROD_COUNT)),
                           choices)
        if plan.learning_rod is not None:
            others = np.arange(ROD_COUNT) != plan.learning_rod
            choices[:, others] = tables.expert_choices(np.arange(streams))[:, others]
        return choices

    def play_step(self, plan: Schedule, policy: BatchedInference
                  ) -> tuple[StepResult, list[tuple[float, int]]]:
        """One step on every table, stored as transitions; returns the step and the (return,
        steps) of the episodes it ended."""
        choices = self.choose(plan, policy)
        result = self.tables.step(choices)
        self.buffer.add(self.observations[:, -FRAME_SIZE:], choices, result.rewards,
                        result.next_frames, result.terminated, result.truncated)
        self.returns += result.rewards
        self.lengths += 1
        ended = []
        for stream in np.flatnonzero(result.terminated | result.truncated):
            ended.append((float(self.returns[stream]), int(self.lengths[stream])))
            self.returns[stream], self.lengths[stream] = 0.0, 0
        self.observations = result.observations
        return result, ended

    def gradient_step(self, plan: Schedule) -> dict[int, RodStats]:
        """One minibatch per learning rod from its own priorities, one update (eq. 4.2, the
        weighted loss, Adam), the new priorities; per rod its RodStats."""
        rods = range(ROD_COUNT) if plan.learning_rod is None else (plan.learning_rod,)
        batches = {rod: self.buffer.sample(rod, self.config.batch_size, plan.beta)
                   for rod in rods}
        stats, errors = update(self.networks, self.target, self.optimizer, batches,
                               self.config)
        for rod, batch in batches.items():
            self.buffer.update_priorities(rod, batch.indices, errors[rod])
        return stats

    def sync_target(self) -> None:
        self.target.load_state_dict(self.networks.state_dict())

    def state_dict(self) -> dict[str, Any]:
        return {'networks': self.networks.state_dict(), 'target': self.target.state_dict(),
                'optimizer': self.optimizer.state_dict(), 'rng': rng_states(self.rng),
                'replay': self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.networks.load_state_dict(state['networks'])
        self.target.load_state_dict(state['target'])
        self.optimizer.load_state_dict(state['optimizer'])
        self.buffer.load_state_dict(state['replay'])
        restore_rng_states(self.rng, state['rng'])


@dataclass(frozen=True)
class RodStats:
    """One rod's minibatch in a gradient step. `loss` is what is minimised: weighted by
    prioritized replay's importance weights (eq. 4.4), whose mean is far below 1 early on, so
    it shrinks partly because the weights do; `td_mse`, the plain mean of (Q - Y)^2, is how
    well the networks fit their targets."""

    loss: float  # importance-weighted TD loss
    td_mse: float  # unweighted mean squared TD error
    mean_q: float  # mean Q(s, a) of the batch


def update(networks: QNetworks, target: QNetworks, optimizer: torch.optim.Optimizer,
           batches: dict[int, ReplayBatch], config: DQNConfig
           ) -> tuple[dict[int, RodStats], dict[int, np.ndarray]]:
    """One gradient step of the rods that have a batch. Returns per rod its RodStats and the
    TD errors for the new priorities. The online networks value the next states in
    eval mode (batch norm's running statistics, as they act); the target network always."""
    networks.train()
    total = None
    stats, errors = {}, {}
    for rod, batch in batches.items():
        online, frozen = networks.rods[rod], target.rods[rod]
        states = torch.from_numpy(batch.states)
        next_states = torch.from_numpy(batch.next_states)
        rewards = torch.from_numpy(batch.rewards)
        terminated = torch.from_numpy(batch.terminated)
        with torch.no_grad():
            next_q_target = frozen(next_states)
            if config.double_q:
                online.eval()
                next_q_online = online(next_states)
                online.train()
                targets = double_q_targets(rewards, terminated, next_q_online, next_q_target,
                                           config.gamma)
            else:
                targets = q_targets(rewards, terminated, next_q_target, config.gamma)
        q = online(states).gather(1, torch.from_numpy(batch.actions)[:, None]).squeeze(1)
        loss = td_loss(q, targets, torch.from_numpy(batch.weights), config.loss)
        total = loss if total is None else total + loss
        errors[rod] = (q.detach() - targets).numpy()
        stats[rod] = RodStats(float(loss.detach()), float(np.mean(errors[rod] ** 2)),
                              float(q.detach().mean()))
    optimizer.zero_grad()
    total.backward()
    if config.max_grad_norm is not None:
        torch.nn.utils.clip_grad_norm_(networks.parameters(), config.max_grad_norm)
    optimizer.step()
    return stats, errors


# --- the run ------------------------------------------------------------------------------


@dataclass
class Progress:
    """Where a run stands; saved in state.pt, so a resume continues mid-session."""

    step: int = 0  # Algorithm 3's cur: training-phase environment steps
    warmup_steps: int = 0
    gradient_steps: int = 0
    sessions: int = 0  # completed sessions
    wall_seconds: float = 0.0  # over every part of a resumed run
    next_eval: int = 0
    next_save: int = 0
    # The session in progress: its schedule's step, its games, its gradient steps, sums.
    session_step: int = 0
    session_games: int = 0
    session_updates: int = 0
    session_loss: list[float] = field(default_factory=lambda: [0.0] * ROD_COUNT)
    session_q: float = 0.0
    session_td: float = 0.0  # sum of the unweighted mean squared TD errors
    session_returns: list[float] = field(default_factory=list)
    session_lengths: list[int] = field(default_factory=list)

    def counts(self) -> str:
        """What a resume says besides the step."""
        return f'warm-up {self.warmup_steps:,}, {self.gradient_steps:,} gradient steps'

    def start_session(self) -> None:
        self.session_step = self.step
        self.session_games = self.session_updates = 0
        self.session_loss = [0.0] * ROD_COUNT
        self.session_q = 0.0
        self.session_td = 0.0
        self.session_returns, self.session_lengths = [], []


def log_columns(config: DQNConfig, table: Table) -> list[str]:
    rods = [f'loss_{rod.name}' for rod in table.rods]
    return ['step', 'warmup_steps', 'gradient_steps', 'wall_seconds', 'loss', *rods, 'td_mse',
            'mean_q',
            'episode_return', 'episode_seconds', 'epsilon', 'handicap', 'bootstrap', 'beta',
            'learning_rod', *evaluation_columns(config.eval_opponents)]


def train(config_mapping: dict[str, Any], run_dir: str | Path, resume: bool = False,
          progress: bool = True, address: str | None = None) -> Path:
    """Train the thesis DQN (Algorithm 3) as `config_mapping` says, into `run_dir`
    (training.RunDirectory); returns the final checkpoint. resume continues the run
    directory's state.pt. SIGINT or SIGTERM saves the state at the next step and raises
    KeyboardInterrupt; a resume then continues from exactly there. address: the evaluation
    games on that Ray cluster ('local': a local Ray) instead of `eval_workers` processes."""
    config = DQNConfig.from_mapping(config_mapping)
    run = TrainingRun(config, run_dir, resume, STATE_FORMAT, evaluation_seed=config.seed,
                      evaluation_cells=evaluation_row, address=address)
    table = run.table
    learner = Learner(config, table, run.rng)
    buffer = learner.buffer
    warmup_size = min(config.warmup_size, buffer.capacity)
    # state.pt: networks, target, optimizer, RNG states, the buffer and these counters.
    state = run.restore(Progress, log_columns(config, table), load=learner.load_state_dict,
                        dump=learner.state_dict, describe=Progress.counts)
    if not run.begin():
        return run.directory.latest
    # Fresh games on every table; a resume does not continue the games it interrupted (their
    # transitions so far are in the buffer) but new ones, seeded from the restored RNG.
    learner.start_games()
    streams = learner.tables.streams

    def play_step(plan: Schedule, policy: BatchedInference) -> StepResult:
        result, ended = learner.play_step(plan, policy)
        for episode_return, length in ended:
            state.session_returns.append(episode_return)
            state.session_lengths.append(length)
        return result

    def finish_session(plan: Schedule) -> float:
        """Log the session, evaluate and save when due; returns the session's loss."""
        updates = max(1, state.session_updates)
        learning = [rod for rod in range(ROD_COUNT)
                    if plan.learning_rod is None or rod == plan.learning_rod]
        rod_losses = [state.session_loss[rod] / updates if rod in learning else None
                      for rod in range(ROD_COUNT)]
        row = {
            'step': state.step, 'warmup_steps': state.warmup_steps,
            'gradient_steps': state.gradient_steps,
            'wall_seconds': run.elapsed(),
            'loss': float(np.mean([rod_losses[rod] for rod in learning])),
            'td_mse': state.session_td / updates,
            'mean_q': state.session_q / updates,
            'episode_return': (float(np.mean(state.session_returns))
                               if state.session_returns else None),
            'episode_seconds': (float(np.mean(state.session_lengths)) * table.physics.dt
                                if state.session_lengths else None),
            'epsilon': plan.epsilon, 'handicap': plan.handicap, 'bootstrap': plan.bootstrap,
            'beta': plan.beta, 'learning_rod': plan.learning_rod,
        }
        row.update({f'loss_{rod.name}': value
                    for rod, value in zip(table.rods, rod_losses, strict=True)})
        state.sessions += 1
        state.start_session()  # what state.pt stores: a resume starts the next session
        run.end_session(row, learner.networks, {'gradient_steps': state.gradient_steps})
        return row['loss']

    with StopSignals() as stop:
        try:
            # Warm-up (Algorithm 3 lines 11-14): fill the buffer at step 0's schedule.
            if len(buffer) < warmup_size:
                plan = schedule(config, 0)
                learner.tables.set_handicap(plan.handicap)
                policy = BatchedInference(learner.networks)
                with progress_bar(warmup_size, len(buffer), progress, 'step',
                                  'warm-up') as bar:
                    while len(buffer) < warmup_size:
                        play_step(plan, policy)
                        state.warmup_steps += streams
                        bar.update(streams)
                        if stop.requested:
                            raise _StopRequestedError
                state.start_session()
            # Sessions (lines 5-19): games_per_session games, then train_steps gradient steps.
            with progress_bar(config.total_steps, state.step, progress, 'step',
                              'training') as bar:
                while state.step < config.total_steps:
                    plan = schedule(config, state.session_step)
                    learner.tables.set_handicap(plan.handicap)
                    if state.session_updates == 0:
                        policy = BatchedInference(learner.networks)
                        while state.session_games < config.games_per_session:
                            result = play_step(plan, policy)
                            state.session_games += result.games_ended
                            state.step += streams
                            bar.update(streams)
                            if stop.requested:
                                raise _StopRequestedError
                    while state.session_updates < config.train_steps_per_session:
                        stats = learner.gradient_step(plan)
                        for rod, rod_stats in stats.items():
                            state.session_loss[rod] += rod_stats.loss
                        state.session_q += float(np.mean([r.mean_q for r in stats.values()]))
                        state.session_td += float(np.mean([r.td_mse for r in stats.values()]))
                        state.session_updates += 1
                        state.gradient_steps += 1
                        if state.gradient_steps % config.target_update_interval == 0:
                            learner.sync_target()
                        if stop.requested:
                            raise _StopRequestedError
                    loss = finish_session(plan)
                    bar.set_postfix(loss=f'{loss:.3g}', eps=f'{plan.epsilon:.2f}')
        except _StopRequestedError:
            # Checked between steps, where the state is whole (a second Ctrl-C interrupts at
            # once and saves nothing: the last saved state stays).
            run.stop()
    return run.directory.latest


class _StopRequestedError(Exception):
    """SIGINT or SIGTERM arrived (training.StopSignals): save the state and stop."""
