"""A league (issue 27): PPO self-play against a growing pool, with prioritised fictitious
self-play (PFSP, Vinyals et al. 2019) choosing the opponents, in the style of CleanRL: one
frozen config of every option (LeagueConfig), the pool's maths as small pure functions
(`pfsp_probabilities`, `moving_win_rate`), and one training function, `train`, that reads
top to bottom:

    foosball train config/train/league.yaml            (docs/learning.md, "The league")

start the actor from `init_checkpoint` (a PPO actor such as models/ppo_residual.pt) or fresh
repeat until total_steps:
    play `rollout_steps` decisions on `num_envs` tables; at every episode start a table's
        opponent is drawn from the pool with PFSP's probabilities, and every finished
        episode moves the learner's win rate against that member
    GAE and `update_epochs` passes of clipped-surrogate updates: ppo.py's functions
    every `snapshot_interval` frames, a frozen copy of the actor joins the pool
        (`dqn:checkpoint=<run>/snapshots/step_<N>.pt`; past `max_snapshots` the oldest leaves)
    log a row; when due evaluate the greedy `dqn` play of the actor against every member,
        save checkpoints and state.pt, and start fresh games on every table

The pool: the registry agents `pool` names and the snapshots. Member i's weight is
(1 - p_i)^pfsp_power, p_i the learner's moving win rate against it (a win 1, a draw, which a
30 s episode without a goal is, 1/2, a loss 0; p = 1/2 before its first game); the weights
are normalised and mixed with the uniform share pfsp_floor, so every member keeps at least
pfsp_floor / pool size of the draws.

Resuming: state.pt holds the networks, Adam, the generators, the step counts and the pool
(members, snapshot paths, win rates, games). Every time state.pt is written at a save point
the tables start fresh games (their running episodes are cut there, bootstrapped from the
critic as at any rollout's end), so a run resumed from a save point continues exactly as the
uninterrupted run: same log rows, same weights. A stop (Ctrl-C, SIGTERM) saves the state
where it is, as PPO's does, and its resume starts new games from there.

Logs: log.csv has PPO's columns, the evaluation of the registry members (`<m>_win_rate` ...)
and per registry member `<m>_share` (the share of the session's episodes started against it)
and `<m>_moving_win_rate`, the snapshots summed up as `snapshots_*`; pool.csv has a row per
session and member (snapshots by name), evaluation.csv a row per evaluation and member, and
plots/league.png draws both (`plot_league`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from foosball_agents.learned import InterceptInputs, resolve_checkpoint
from foosball_agents.networks import NetworkConfig, QNetworks, load_checkpoint, save_checkpoint
from foosball_agents.registry import AGENT_NAMES
from foosball_core.config import ConfigError
from foosball_evaluation.game import HELD_OUT_SEEDS, Entrant, outside_held_out, series
from foosball_learning import ppo
from foosball_learning.envs import REWARDS, EnvConfig, VectorFoosballEnv
from foosball_learning.ppo import (
    Critic,
    EpisodeTally,
    Rollout,
    collect_decision,
    gae,
    make_actor,
    ppo_update,
)
from foosball_learning.training import (
    CSVLogger,
    Evaluation,
    StopSignals,
    progress_bar,
    read_log,
    restore_rng_states,
    rng_states,
)
from foosball_learning.training_run import TrainerConfig, TrainingRun, require

__all__ = ['LeagueConfig', 'Member', 'Pool', 'moving_win_rate', 'pfsp_probabilities',
           'plot_league', 'train']

ALGORITHM = 'league'
STATE_FORMAT = 'foosball-league-state/1'
DEFAULT_POOL = ('sb', 'ib', 'rs', 'ea', 'rhea', 'cs')
SNAPSHOT_PREFIX = 'self_'  # a snapshot's member name: self_<step>
_SEED_LIMIT = 2**31 - 1
OUTCOME_SCORES = {'win': 1.0, 'draw': 0.5, 'loss': 0.0}  # what p_i averages
POOL_COLUMNS = ['step', 'member', 'agent', 'probability', 'share', 'games', 'moving_win_rate']
EVALUATION_COLUMNS = ['step', 'member', 'games', 'win_rate', 'draw_rate', 'loss_rate',
                      'goals_for', 'goals_against']


@dataclass(frozen=True)
class LeagueConfig(TrainerConfig):
    """Every option of a league run (YAML: `algorithm: league` plus these keys);
    docs/learning.md, "The league", describes each one. PPO's options as in PPOConfig."""

    algorithm: ClassVar[str] = ALGORITHM
    seed: int = 0
    network: NetworkConfig = field(default_factory=ppo._actor_network)  # the actor
    critic_layers: tuple[int, ...] = (256, 256)
    init_checkpoint: str | None = None  # the actor's first weights (None: from scratch)
    # the league
    pool: tuple[str, ...] = DEFAULT_POOL  # registry agents, each a member for good
    snapshot_interval: int = 1_000_000  # frames between frozen copies (0: none)
    max_snapshots: int = 5  # past it the oldest snapshot leaves the pool
    pfsp_power: float = 2.0  # weight (1 - p)^power
    pfsp_floor: float = 0.1  # share of draws spread evenly over the pool
    win_rate_rate: float = 0.05  # a finished episode moves p by max(this, 1 / games)
    # the games
    reward: str = 'shaped'
    episode_seconds: float = 30.0
    num_envs: int = 16
    action_repeat: int = 1  # frames each decision is held for
    # PPO
    total_steps: int = 10_000_000  # learner frames over all tables
    rollout_steps: int = 256
    learning_rate: float = 3e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    update_epochs: int = 4
    minibatches: int = 4
    clip_coef: float = 0.2
    clip_value_loss: bool = False
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantages: bool = True
    target_kl: float | None = None
    critic_warmup: int = 0  # frames at the start in which only the critic learns
    # running it
    threads: int = 1
    eval_interval: int = 1_000_000  # frames between evaluations (0: only at the end)
    eval_games: int = 10  # per member, sides swapped (0: no evaluation)
    eval_seconds: float = 60.0
    eval_seed: int = 20_000
    eval_workers: int = 1
    eval_snapshots: bool = True  # evaluate against the snapshots too, not only `pool`
    save_interval: int = 1_000_000  # frames between checkpoints and state.pt (0: at the end)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'critic_layers', tuple(int(w) for w in self.critic_layers))
        object.__setattr__(self, 'pool', tuple(str(name) for name in self.pool))
        unknown = sorted(set(self.pool) - set(AGENT_NAMES))
        require(not unknown, f'unknown pool agents {unknown}; agents: {", ".join(AGENT_NAMES)}')
        require(len(set(self.pool)) == len(self.pool), f'pool names an agent twice: {self.pool}')
        require(bool(self.pool) or self.snapshot_interval > 0,
                'an empty pool needs snapshots (snapshot_interval > 0)')
        require(self.reward in REWARDS, f'reward must be one of {REWARDS}, not {self.reward!r}')
        require(self.network.output == 'q' and not self.network.batch_norm
                and not self.network.dueling,
                "the actor needs network output 'q', batch_norm false and dueling false "
                '(its outputs are logits)')
        require(bool(self.critic_layers) and min(self.critic_layers) >= 1,
                'critic_layers must be positive widths')
        for name in ('num_envs', 'action_repeat', 'total_steps', 'rollout_steps',
                     'update_epochs', 'minibatches', 'threads', 'eval_workers',
                     'max_snapshots'):
            require(getattr(self, name) >= 1, f'{name} must be >= 1')
        for name in ('snapshot_interval', 'critic_warmup'):
            require(getattr(self, name) >= 0, f'{name} must be >= 0')
        require(self.pfsp_power >= 0, 'pfsp_power must be >= 0')
        require(0.0 <= self.pfsp_floor <= 1.0, 'pfsp_floor must lie in [0, 1]')
        require(0.0 < self.win_rate_rate <= 1.0, 'win_rate_rate must lie in (0, 1]')
        require(self.num_envs * self.rollout_steps >= self.minibatches,
                'num_envs * rollout_steps must be >= minibatches')
        require(0.0 <= self.gamma <= 1.0 and 0.0 <= self.gae_lambda <= 1.0,
                'gamma and gae_lambda must lie in [0, 1]')
        require(self.learning_rate > 0 and self.clip_coef > 0 and self.max_grad_norm > 0,
                'learning_rate, clip_coef and max_grad_norm must be > 0')
        require(self.entropy_coef >= 0 and self.value_coef >= 0,
                'entropy_coef and value_coef must be >= 0')
        require(self.target_kl is None or self.target_kl > 0, 'target_kl must be > 0 or null')
        self.check_run_options()
        held_out = range(self.eval_seed, self.eval_seed + self.eval_games)
        require(not (held_out.start < HELD_OUT_SEEDS.stop
                     and HELD_OUT_SEEDS.start < held_out.stop),
                f'eval_seed {self.eval_seed}: its games would play the held-out seeds '
                f'{HELD_OUT_SEEDS.start}-{HELD_OUT_SEEDS.stop - 1}')

    @property
    def eval_opponents(self) -> tuple[str, ...]:
        """The registry members, evaluated into log.csv as PPO's eval_opponents are."""
        return self.pool

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.rollout_steps

    @property
    def frames_per_update(self) -> int:
        return self.batch_size * self.action_repeat


# --- the pool -----------------------------------------------------------------------------


def pfsp_probabilities(win_rates: Sequence[float], power: float, floor: float) -> np.ndarray:
    """PFSP's sampling probabilities: (1 - p_i)^power normalised (uniform if every weight is
    0), mixed with the uniform distribution at weight `floor`."""
    weights = (1.0 - np.clip(np.asarray(win_rates, dtype=np.float64), 0.0, 1.0)) ** power
    count = len(weights)
    uniform = np.full(count, 1.0 / count)
    total = weights.sum()
    hard = weights / total if total > 0 else uniform
    return (1.0 - floor) * hard + floor * uniform


def moving_win_rate(previous: float, games: int, score: float, rate: float) -> float:
    """p after its `games`-th game scored `score` (1, 1/2, 0): the mean of the first 1 / rate
    games, an exponential moving average at `rate` after them."""
    step = max(rate, 1.0 / games)
    return previous + step * (score - previous)


@dataclass
class Member:
    """One opponent of the pool: its name (the registry agent's, or self_<step>), the agent
    and parameters it is played with, and the learner's record against it."""

    name: str
    agent: str
    params: dict[str, Any] | None = None
    games: int = 0
    win_rate: float = 0.5  # p: moving score, 1/2 before any game

    @property
    def spec(self) -> str:
        """As `foosball match` names it: `sb`, `dqn:checkpoint=PATH`."""
        if not self.params:
            return self.agent
        return self.agent + ':' + ','.join(f'{k}={v}' for k, v in sorted(self.params.items()))

    @property
    def is_snapshot(self) -> bool:
        return self.name.startswith(SNAPSHOT_PREFIX)


class Pool:
    """The league's opponents and the learner's win rates against them (module docstring)."""

    def __init__(self, members: Sequence[Member], power: float, floor: float,
                 rate: float) -> None:
        self.members = list(members)
        self.power, self.floor, self.rate = power, floor, rate

    @classmethod
    def of_agents(cls, agents: Sequence[str], config: LeagueConfig) -> Pool:
        return cls([Member(name, name) for name in agents], config.pfsp_power,
                   config.pfsp_floor, config.win_rate_rate)

    def names(self) -> list[str]:
        return [member.name for member in self.members]

    def member(self, name: str) -> Member | None:
        return next((member for member in self.members if member.name == name), None)

    def probabilities(self) -> np.ndarray:
        return pfsp_probabilities([m.win_rate for m in self.members], self.power, self.floor)

    def draw(self, rng: np.random.Generator) -> Member:
        """A member drawn by PFSP's probabilities."""
        return self.members[int(rng.choice(len(self.members), p=self.probabilities()))]

    def record(self, name: str, outcome: str) -> None:
        """A finished episode against `name` ('win', 'draw' or 'loss'); a member that left
        the pool meanwhile is not recorded."""
        member = self.member(name)
        if member is not None:
            member.games += 1
            member.win_rate = moving_win_rate(member.win_rate, member.games,
                                              OUTCOME_SCORES[outcome], self.rate)

    def add_snapshot(self, step: int, checkpoint: Path, max_snapshots: int) -> list[str]:
        """A frozen learner (`dqn:checkpoint=...`) joins as self_<step>; returns the names of
        the oldest snapshots that left to keep at most max_snapshots."""
        self.members.append(Member(f'{SNAPSHOT_PREFIX}{step}', 'dqn',
                                   {'checkpoint': str(checkpoint)}))
        snapshots = [member for member in self.members if member.is_snapshot]
        dropped = snapshots[:max(0, len(snapshots) - max_snapshots)]
        self.members = [member for member in self.members if member not in dropped]
        return [member.name for member in dropped]

    def state(self) -> list[dict[str, Any]]:
        """For state.pt."""
        return [{'name': m.name, 'agent': m.agent, 'params': dict(m.params or {}),
                 'games': m.games, 'win_rate': m.win_rate} for m in self.members]

    def restore(self, saved: Sequence[Mapping[str, Any]]) -> None:
        self.members = [Member(s['name'], s['agent'], dict(s['params']) or None,
                               int(s['games']), float(s['win_rate'])) for s in saved]


# --- the run ------------------------------------------------------------------------------


@dataclass
class Progress:
    """Where a run stands; saved in state.pt."""

    step: int = 0  # learner frames
    updates: int = 0
    wall_seconds: float = 0.0
    next_eval: int = 0
    next_save: int = 0
    next_snapshot: int = 0  # 0: not set yet (a new run sets snapshot_interval)

    def counts(self) -> str:
        return f'{self.updates} updates'


def log_columns(config: LeagueConfig) -> list[str]:
    """PPO's columns (the pool as its evaluation opponents), then the pool's."""
    pool = [f'{name}_{metric}' for name in (*config.pool, 'snapshots')
            for metric in ('share', 'moving_win_rate')]
    return [*ppo.log_columns(config), 'pool_size', *pool]


def load_initial_actor(actor: QNetworks, checkpoint: str, config: NetworkConfig) -> None:
    """The actor's weights from a checkpoint of the same network config (a relative path from
    here or the installed share, as the `dqn` agent finds it), else ConfigError naming the
    options that differ."""
    try:
        networks, _ = load_checkpoint(resolve_checkpoint(checkpoint))
    except (FileNotFoundError, ValueError) as error:
        raise ConfigError(f'init_checkpoint: {error}') from error
    if networks.config != config:
        theirs, ours = networks.config.to_dict(), config.to_dict()
        differ = [f'{key} ({theirs[key]!r} in the checkpoint, {ours[key]!r} here)'
                  for key in ours if theirs.get(key) != ours[key]]
        raise ConfigError(f'init_checkpoint {checkpoint}: its network differs from the '
                          f'config\'s network in {", ".join(differ)}; set `network` as the '
                          'checkpoint has it')
    actor.load_state_dict(networks.state_dict())


def evaluate_members(checkpoint: Path, members: Sequence[Member], games: int, seconds: float,
                     seed: int, goal_limit: int, workers: int = 1,
                     address: str | None = None) -> dict[str, Evaluation]:
    """The greedy `dqn` play of a checkpoint against members (snapshots too) in the games of
    training.evaluate_checkpoint (seeds seed + g, sides swapped), by
    foosball_evaluation.execution.run_games: processes, or the Ray cluster at `address`
    (their checkpoints shipped as `foosball tournament --backend ray` ships them)."""
    from foosball_evaluation.execution import run_games

    learner = Entrant('dqn', {'checkpoint': str(checkpoint)}, 'learner')
    per_member = {member.name: series(learner, Entrant(member.agent, dict(member.params or {}),
                                                       member.name),
                                      games, seed, True, seconds, goal_limit)
                  for member in members}
    specs = [spec for member_specs in per_member.values() for spec in member_specs]
    backend = 'ray' if address is not None else ('process' if workers > 1 else 'serial')
    rows = dict(zip([spec.key for spec in specs],
                    run_games(specs, None, backend, workers, address, progress=False),
                    strict=True))
    results = {}
    for name, member_specs in per_member.items():
        views = [rows[spec.key][('home' if spec.home is learner else 'away') + '_metrics']
                 for spec in member_specs]
        outcomes = [view['result'] for view in views]
        results[name] = Evaluation(
            opponent=name, games=len(views), win_rate=outcomes.count('win') / len(views),
            draw_rate=outcomes.count('draw') / len(views),
            loss_rate=outcomes.count('loss') / len(views),
            goals_for=float(np.mean([view['goals_for'] for view in views])),
            goals_against=float(np.mean([view['goals_against'] for view in views])),
            average_goal_speed=float(np.mean([view['average_goal_speed'] for view in views])),
            dominance=float(np.mean([view['dominance'] for view in views])))
    return results


def train(config_mapping: dict[str, Any], run_dir: str | Path, resume: bool = False,
          progress: bool = True, address: str | None = None) -> Path:
    """Train the league as `config_mapping` says, into `run_dir`; returns checkpoints/final.pt.
    resume continues state.pt (module docstring: exact from a save point). address: the
    evaluation games on that Ray cluster ('local': a local Ray); training games run here."""
    config = LeagueConfig.from_mapping(config_mapping)
    run = TrainingRun(config, run_dir, resume, STATE_FORMAT, evaluation_seed=config.eval_seed,
                      evaluation_cells=ppo._evaluation_cells, address=address)
    table, rng = run.table, run.rng
    env_config = EnvConfig(team='home', action_mode=config.network.action_mode,
                           reward=config.reward, frames=config.network.frames,
                           episode_seconds=config.episode_seconds)
    envs = VectorFoosballEnv(config.num_envs, env_config, table,
                             autoreset_mode=AutoresetMode.SAME_STEP)
    observation_size = envs.single_observation_space.shape[0]
    intercepts = InterceptInputs(table) if config.network.intercepts else None

    def actor_inputs(observations: np.ndarray) -> np.ndarray:
        if intercepts is None:
            return observations
        extra = np.stack([intercepts(envs.observe(index)) for index in range(envs.num_envs)])
        return np.concatenate([observations, extra], axis=1)

    learner = env_config.learner
    actor = make_actor(config.network, table)
    if config.init_checkpoint is not None:
        load_initial_actor(actor, config.init_checkpoint, config.network)
    critic = Critic(observation_size, config.critic_layers)
    parameters = [*actor.parameters(), *critic.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=config.learning_rate, eps=1e-5)
    pool = Pool.of_agents(config.pool, config)
    snapshots_dir = (run.directory.path / 'snapshots').resolve()

    def load(saved: dict[str, Any]) -> None:
        actor.load_state_dict(saved['actor'])
        critic.load_state_dict(saved['critic'])
        optimizer.load_state_dict(saved['optimizer'])
        pool.restore(saved['pool'])
        restore_rng_states(rng, saved['rng'])

    def dump() -> dict[str, Any]:
        return {'actor': actor.state_dict(), 'critic': critic.state_dict(),
                'optimizer': optimizer.state_dict(), 'pool': pool.state(),
                'rng': rng_states(rng)}

    state = run.restore(Progress, log_columns(config), load, dump, describe=Progress.counts)
    if state.next_snapshot == 0:
        state.next_snapshot = config.snapshot_interval
    pool_log = CSVLogger(run.directory.path / 'pool.csv', POOL_COLUMNS)
    evaluation_log = CSVLogger(run.directory.path / 'evaluation.csv', EVALUATION_COLUMNS)
    for logger in (pool_log, evaluation_log):
        logger.truncate_after(state.step)
    final = run.directory.checkpoints / 'final.pt'
    if not run.begin():
        return final

    # Each table's opponent: drawn from the pool at every episode start (in the env's reset).
    playing = [''] * config.num_envs  # the member each table's episode is against
    started: dict[str, int] = {}  # episodes started per member in this session

    def choose(index: int) -> tuple[str, dict[str, Any] | None]:
        member = pool.draw(rng)
        playing[index] = member.name
        started[member.name] = started.get(member.name, 0) + 1
        return member.agent, member.params

    envs.choose_opponents(choose)

    def fresh_games() -> np.ndarray:
        """New episodes on every table (a run's start and after every save point)."""
        observations, _ = envs.reset(seed=outside_held_out(int(rng.integers(_SEED_LIMIT))))
        return observations

    observations = fresh_games()
    rollout = Rollout(config.rollout_steps, config.num_envs, config.network.input_size)
    episodes = EpisodeTally(config.num_envs)
    stats = {'goals_for': 0, 'goals_against': 0}

    def play(actions: np.ndarray) -> tuple[np.ndarray, ...]:
        """One decision held for action_repeat frames (ppo.train's play); every finished
        episode recorded against the member it was played with."""
        rewards = np.zeros(config.num_envs)
        terminated = np.zeros(config.num_envs, dtype=np.bool_)
        truncated = np.zeros(config.num_envs, dtype=np.bool_)
        final_obs = np.zeros_like(observations)
        for _ in range(config.action_repeat):
            opponents = list(playing)  # the step's resets draw the next ones
            nxt, reward, term, trunc, infos = envs.step(actions)
            live = ~(terminated | truncated)
            rewards += np.where(live, reward, 0.0)
            for index in np.flatnonzero(term | trunc):
                outcome = 'draw'
                if term[index]:
                    won = infos['final_info']['scorer'][index] == learner
                    outcome = 'win' if won else 'loss'
                pool.record(opponents[index], outcome)
                if live[index]:
                    final_obs[index] = infos['final_obs'][index]
                    if term[index]:
                        stats['goals_for' if outcome == 'win' else 'goals_against'] += 1
            terminated |= live & term
            truncated |= live & trunc
        return nxt, rewards, terminated, truncated, final_obs

    with StopSignals() as stop, progress_bar(config.total_steps, state.step, progress, 'step',
                                             'league') as bar:
        while state.step < config.total_steps:
            if config.anneal_lr:
                fraction = 1.0 - state.step / config.total_steps
                optimizer.param_groups[0]['lr'] = fraction * config.learning_rate
            stats.update(goals_for=0, goals_against=0)
            episodes.clear()
            rollout_start = state.step
            # Collect: rollout_steps decisions on every table.
            for t in range(config.rollout_steps):
                observations = collect_decision(
                    t, rollout, actor, critic, actor_inputs(observations), observations, play,
                    episodes, config.action_repeat)
                state.step += config.num_envs * config.action_repeat
                bar.update(config.num_envs * config.action_repeat)
                if stop.requested:  # the rollout so far is dropped: resume replays its frames
                    state.step = rollout_start
                    run.stop()
            with torch.no_grad():
                next_values = critic(torch.from_numpy(observations)).numpy()
            advantages, targets = gae(rollout.rewards, rollout.values, rollout.terminated,
                                      rollout.truncated, rollout.final_values, next_values,
                                      config.gamma, config.gae_lambda)
            # Learn: update_epochs passes of shuffled minibatches (the critic alone while
            # critic_warmup lasts: a trained actor is not pushed by a critic that knows
            # nothing yet).
            means = ppo_update(config, actor, critic, optimizer, rollout, advantages, targets,
                               rng, observation_size,
                               actor_learns=rollout_start >= config.critic_warmup)
            state.updates += 1
            # The pool: a snapshot when due, then the session's shares and win rates.
            if config.snapshot_interval and state.step >= state.next_snapshot:
                path = snapshots_dir / f'step_{state.step}.pt'
                save_checkpoint(path, actor, {'algorithm': ALGORITHM, 'step': state.step})
                for name in pool.add_snapshot(state.step, path, config.max_snapshots):
                    bar.write(f'step {state.step:,}: snapshot {name} left the pool')
                while state.next_snapshot <= state.step:
                    state.next_snapshot += config.snapshot_interval
            variance = float(np.var(targets))
            row: dict[str, Any] = {
                'step': state.step, 'updates': state.updates,
                'learning_rate': optimizer.param_groups[0]['lr'],
                **means,
                'explained_variance': (1.0 - float(np.var(targets - rollout.values)) / variance
                                       if variance > 0 else None),
                **episodes.cells(table.physics.dt),
                **stats, **_pool_cells(pool, started),
            }
            probabilities = pool.probabilities()
            total_started = max(1, sum(started.values()))
            for member, probability in zip(pool.members, probabilities, strict=True):
                pool_log.log({'step': state.step, 'member': member.name, 'agent': member.spec,
                              'probability': probability,
                              'share': started.get(member.name, 0) / total_started,
                              'games': member.games, 'moving_win_rate': member.win_rate})
            started.clear()
            # Evaluation against the snapshots before the session's end (which evaluates the
            # registry members into the row); then checkpoints and state.pt when due.
            finished = state.step >= config.total_steps
            evaluating = config.eval_games > 0 and (finished or state.step >= state.next_eval)
            snapshot_results = {}
            if evaluating and config.eval_snapshots:
                snapshots = [member for member in pool.members if member.is_snapshot]
                if snapshots:
                    with tempfile.TemporaryDirectory(prefix='foosball-league-') as scratch:
                        current = save_checkpoint(Path(scratch) / 'actor.pt', actor)
                        snapshot_results = evaluate_members(
                            current, snapshots, config.eval_games, config.eval_seconds,
                            config.eval_seed, table.rules.goal_limit, config.eval_workers,
                            address)
            due_before = (state.next_eval, state.next_save)
            results = run.end_session(row, actor, {'updates': state.updates}, final)
            for name, result in {**(results or {}), **snapshot_results}.items():
                evaluation_log.log({'step': state.step, 'member': name,
                                    **{key: getattr(result, key)
                                       for key in EVALUATION_COLUMNS[2:]}})
            if results is not None:
                bar.write(ppo._evaluation_line(state.step, {**results, **snapshot_results}))
            if (state.next_eval, state.next_save) != due_before and not finished:
                plot_league(run.directory.path)
                observations = fresh_games()  # state.pt was written: a resume starts here
                episodes.restart()
            bar.set_postfix(goals=f'{stats["goals_for"]}:{stats["goals_against"]}')
    plot_league(run.directory.path)
    return final


def _pool_cells(pool: Pool, started: Mapping[str, int]) -> dict[str, Any]:
    """log.csv's pool cells: per registry member its share of the session's episode starts
    and its moving win rate; the snapshots' summed share and mean win rate."""
    total = max(1, sum(started.values()))
    cells: dict[str, Any] = {'pool_size': len(pool.members)}
    snapshots = [member for member in pool.members if member.is_snapshot]
    for member in pool.members:
        if not member.is_snapshot:
            cells[f'{member.name}_share'] = started.get(member.name, 0) / total
            cells[f'{member.name}_moving_win_rate'] = member.win_rate
    snapshot_starts = sum(count for name, count in started.items()
                          if name.startswith(SNAPSHOT_PREFIX))
    cells['snapshots_share'] = snapshot_starts / total
    cells['snapshots_moving_win_rate'] = (float(np.mean([m.win_rate for m in snapshots]))
                                          if snapshots else None)
    return cells


# --- the learning curve -------------------------------------------------------------------


def plot_league(run_dir: str | Path) -> Path | None:
    """plots/league.png from a run's evaluation.csv and pool.csv: the evaluation win rate
    against every member, the moving training win rate and the share of the draws, over
    frames (snapshots drawn thin). None without rows."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    evaluations, pool_rows = read_log(run_dir / 'evaluation.csv'), read_log(run_dir / 'pool.csv')
    if not evaluations and not pool_rows:
        return None
    figure, axes = plt.subplots(1, 3, figsize=(14, 4))
    panels = ((evaluations, 'win_rate', 'evaluation win rate (greedy, sides swapped)'),
              (pool_rows, 'moving_win_rate', 'training win rate (moving, draw = 1/2)'),
              (pool_rows, 'share', 'share of the episodes'))
    for axis, (rows, column, title) in zip(axes, panels, strict=True):
        members = list(dict.fromkeys(row['member'] for row in rows))
        for name in members:
            pairs = [(float(row['step']), float(row[column])) for row in rows
                     if row['member'] == name and row[column] != '']
            steps, values = np.array(pairs).T
            snapshot = name.startswith(SNAPSHOT_PREFIX)
            axis.plot(steps, values, linewidth=0.8 if snapshot else 1.8,
                      marker='o' if column == 'win_rate' else None, markersize=3,
                      label=None if snapshot else f'vs {name.upper()}',
                      alpha=0.6 if snapshot else 1.0)
        axis.set_xlabel('learner frames')
        axis.set_title(title)
        axis.set_ylim(-0.02, 1.02)
        axis.grid(alpha=0.3)
        if members:
            axis.legend(fontsize=8)
    figure.tight_layout()
    path = run_dir / 'plots' / 'league.png'
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
