"""PPO (Schulman et al. 2017) from scratch against a reference agent, in the style of CleanRL:
one frozen config of every option (PPOConfig), the maths as small pure functions (`gae`,
`ppo_losses`), and one training function, `train`, that reads top to bottom:

    foosball train config/train/ppo_sb.yaml            (docs/learning.md, "PPO from scratch")

repeat until total_steps:
    play `rollout_steps` decisions on `num_envs` tables (VectorFoosballEnv against SB,
        same-step autoreset), sampling every rod's choice from the actor's Categorical
    advantages by GAE(lambda): a goal ends an episode without bootstrapping, the time limit
        truncates it and is bootstrapped from the critic's value of infos['final_obs']
    `update_epochs` passes of clipped-surrogate minibatch updates (Adam, one optimizer)
    log a row; evaluate in real games and save checkpoints when due

The actor is a foosball_agents.networks.QNetworks (plain ReLU layers, no dueling, no batch
norm): its per-rod outputs are the logits of the MultiDiscrete action. So a checkpoint of it
(networks.save_checkpoint) is played greedily, argmax per rod, by the registry's `dqn` agent,
which builds the same inputs from a live Observation as the environment does (both use
foosball_agents.encoding; the frame stack restarts at every kickoff). The critic is a
separate small MLP on the environment's observation, kept only in state.pt.

With `network.intercepts` the actor's input is the observation followed by Interpolated
Block's targets per rod (foosball_agents.learned.InterceptInputs, from each table's live
Observation): the input the `dqn` agent builds for such a checkpoint. The critic sees the
observation alone, so that a truncated episode's final observation can be valued.

`action_repeat` k holds each decision for k frames (the rewards summed, `gamma` per decision);
the `dqn` agent decides every frame, which every evaluation measures. `handicap_start` gives
the training opponent a delayed view (thesis 4.1.12), annealed to none; evaluations never.

Counting: `step` is environment frames of the learner, over all tables (k per decision).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from torch import nn

from foosball_agents.learned import InterceptInputs
from foosball_agents.networks import NetworkConfig, QNetworks
from foosball_agents.registry import AGENT_NAMES
from foosball_core.table import Table
from foosball_evaluation.game import HELD_OUT_SEEDS, outside_held_out
from foosball_learning.envs import REWARDS, EnvConfig, VectorFoosballEnv
from foosball_learning.training import (
    Evaluation,
    StopSignals,
    evaluation_columns,
    evaluation_row,
    progress_bar,
    restore_rng_states,
    rng_states,
)
from foosball_learning.training_run import TrainerConfig, TrainingRun, require

__all__ = ['Critic', 'PPOConfig', 'gae', 'make_actor', 'ppo_losses', 'train']

ALGORITHM = 'ppo'
STATE_FORMAT = 'foosball-ppo-state/1'
_SEED_LIMIT = 2**31 - 1
# Evaluation outcomes logged beside evaluation_row's win rate, AGS and dominance.
EXTRA_EVALUATION_METRICS = ('loss_rate', 'goals_for', 'goals_against')


def _actor_network() -> NetworkConfig:
    return NetworkConfig(layers=(256, 256), dueling=False, batch_norm=False)


@dataclass(frozen=True)
class PPOConfig(TrainerConfig):
    """Every option of a PPO run (YAML: `algorithm: ppo` plus these keys); docs/learning.md
    describes each one. Defaults: CleanRL's PPO where it has one."""

    algorithm: ClassVar[str] = ALGORITHM
    seed: int = 0
    network: NetworkConfig = field(default_factory=_actor_network)  # the actor, output 'q'
    critic_layers: tuple[int, ...] = (256, 256)
    # the games
    opponent: str = 'sb'
    reward: str = 'shaped'
    episode_seconds: float = 30.0
    num_envs: int = 16
    action_repeat: int = 1  # frames each decision is held for
    handicap_start: int = 0  # frames of delay of the opponent's view at step 0 (4.1.12) ...
    handicap_fraction: float = 0.0  # ... falling linearly to 0 over this share of training
    # PPO
    total_steps: int = 10_000_000  # learner frames over all tables
    rollout_steps: int = 256  # decisions per table between updates
    learning_rate: float = 3e-4
    anneal_lr: bool = True  # linearly to 0 over total_steps
    gamma: float = 0.99  # per decision
    gae_lambda: float = 0.95
    update_epochs: int = 4
    minibatches: int = 4
    clip_coef: float = 0.2
    clip_value_loss: bool = False
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantages: bool = True
    target_kl: float | None = None  # stop an update's epochs once the KL passes it
    # running it
    threads: int = 1
    eval_interval: int = 1_000_000  # frames between evaluations (0: only at the end)
    eval_games: int = 10  # per opponent, sides swapped (0: no evaluation)
    eval_seconds: float = 60.0
    eval_opponents: tuple[str, ...] = ('sb',)
    eval_seed: int = 20_000  # game k of every evaluation has seed eval_seed + k
    eval_workers: int = 1
    save_interval: int = 1_000_000  # frames between checkpoints and state.pt (0: at the end)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'critic_layers', tuple(int(w) for w in self.critic_layers))
        require(self.opponent in AGENT_NAMES,
                f'unknown opponent {self.opponent!r}; agents: {", ".join(AGENT_NAMES)}')
        require(self.reward in REWARDS, f'reward must be one of {REWARDS}, not {self.reward!r}')
        require(self.network.output == 'q' and not self.network.batch_norm
                and not self.network.dueling,
                "the actor needs network output 'q', batch_norm false and dueling false "
                '(its outputs are logits)')
        require(bool(self.critic_layers) and min(self.critic_layers) >= 1,
                'critic_layers must be positive widths')
        for name in ('num_envs', 'action_repeat', 'total_steps', 'rollout_steps',
                     'update_epochs', 'minibatches', 'threads', 'eval_workers'):
            require(getattr(self, name) >= 1, f'{name} must be >= 1')
        require(self.num_envs * self.rollout_steps >= self.minibatches,
                'num_envs * rollout_steps must be >= minibatches')
        require(0.0 <= self.gamma <= 1.0 and 0.0 <= self.gae_lambda <= 1.0,
                'gamma and gae_lambda must lie in [0, 1]')
        require(self.learning_rate > 0 and self.clip_coef > 0 and self.max_grad_norm > 0,
                'learning_rate, clip_coef and max_grad_norm must be > 0')
        require(self.entropy_coef >= 0 and self.value_coef >= 0,
                'entropy_coef and value_coef must be >= 0')
        require(self.target_kl is None or self.target_kl > 0, 'target_kl must be > 0 or null')
        require(self.handicap_start >= 0, 'handicap_start must be >= 0')
        require(0.0 <= self.handicap_fraction <= 1.0, 'handicap_fraction must lie in [0, 1]')
        self.check_run_options()
        held_out = range(self.eval_seed, self.eval_seed + self.eval_games)
        require(not (held_out.start < HELD_OUT_SEEDS.stop
                     and HELD_OUT_SEEDS.start < held_out.stop),
                f'eval_seed {self.eval_seed}: its games would play the held-out seeds '
                f'{HELD_OUT_SEEDS.start}-{HELD_OUT_SEEDS.stop - 1}')

    def handicap(self, step: int) -> int:
        """The opponent's handicap (frames) for games starting at `step`."""
        if not self.handicap_start or not self.handicap_fraction:
            return 0
        left = 1.0 - step / (self.handicap_fraction * self.total_steps)
        return max(0, round(self.handicap_start * left))

    @property
    def batch_size(self) -> int:
        """Decisions per update."""
        return self.num_envs * self.rollout_steps

    @property
    def frames_per_update(self) -> int:
        return self.batch_size * self.action_repeat


# --- the maths ----------------------------------------------------------------------------


def gae(rewards: np.ndarray, values: np.ndarray, terminated: np.ndarray,
        truncated: np.ndarray, final_values: np.ndarray, next_values: np.ndarray,
        gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """(advantages, returns), both (T, N), by GAE(lambda) over a rollout of T steps on N tables.

    rewards, values (V(s_t)), terminated, truncated: (T, N) per step; final_values: (T, N),
    V(final observation) where step t was truncated (read nowhere else); next_values: (N,),
    V of the observation after the last step. A terminated step (a goal) is not bootstrapped;
    a truncated one is, from its final observation; neither lets advantages flow across the
    episode boundary into the next episode's steps.
    """
    steps = len(rewards)
    advantages = np.zeros_like(values, dtype=np.float64)
    running = np.zeros(values.shape[1], dtype=np.float64)
    for t in reversed(range(steps)):
        ended = terminated[t] | truncated[t]
        following = next_values if t == steps - 1 else values[t + 1]
        bootstrap = np.where(truncated[t], final_values[t], np.where(ended, 0.0, following))
        delta = rewards[t] + gamma * bootstrap - values[t]
        running = delta + gamma * lam * np.where(ended, 0.0, running)
        advantages[t] = running
    return advantages, advantages + values


def ppo_losses(new_log_prob: torch.Tensor, old_log_prob: torch.Tensor,
               advantages: torch.Tensor, new_values: torch.Tensor, old_values: torch.Tensor,
               returns: torch.Tensor, clip_coef: float, clip_value_loss: bool
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(policy loss, value loss, approximate KL, clip fraction) of a minibatch: the clipped
    surrogate -E[min(rho A, clip(rho, 1 -+ eps) A)] and 0.5 E[(V - R)^2] (clipped around
    the old values with clip_value_loss); KL as CleanRL's (rho - 1) - log rho."""
    log_ratio = new_log_prob - old_log_prob
    ratio = log_ratio.exp()
    policy_loss = torch.max(-advantages * ratio,
                            -advantages * ratio.clamp(1 - clip_coef, 1 + clip_coef)).mean()
    if clip_value_loss:
        clipped = old_values + (new_values - old_values).clamp(-clip_coef, clip_coef)
        value_loss = 0.5 * torch.max((new_values - returns) ** 2,
                                     (clipped - returns) ** 2).mean()
    else:
        value_loss = 0.5 * ((new_values - returns) ** 2).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clip_fraction = ((ratio - 1.0).abs() > clip_coef).float().mean()
    return policy_loss, value_loss, approx_kl, clip_fraction


def _orthogonal(layer: nn.Linear, gain: float) -> None:
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)


class Critic(nn.Module):
    """V(s): an MLP of ReLU layers on the environment's observation (not the actor's
    intercepts, so that a truncated episode's final observation can be valued)."""

    def __init__(self, inputs: int, layers: tuple[int, ...]) -> None:
        super().__init__()
        modules: list[nn.Module] = []
        width = inputs
        for out in layers:
            modules += [nn.Linear(width, out), nn.ReLU()]
            width = out
        modules.append(nn.Linear(width, 1))
        self.body = nn.Sequential(*modules)
        for module in self.body:
            if isinstance(module, nn.Linear):
                _orthogonal(module, 1.0 if module is modules[-1] else np.sqrt(2))

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.body(state)[:, 0]


def make_actor(config: NetworkConfig, table: Table) -> QNetworks:
    """The rod networks as a policy: orthogonal initialisation (CleanRL), the logits' layer
    scaled by 0.01 so that the first policy is near uniform."""
    actor = QNetworks.for_table(config, table)
    for rod in actor.rods:
        for module in rod.hidden:
            if isinstance(module, nn.Linear):
                _orthogonal(module, np.sqrt(2))
        _orthogonal(rod.advantage, 0.01)
    return actor


def log_prob_entropy(logits: list[torch.Tensor], actions: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """(log pi(a | s), entropy) of the MultiDiscrete policy, summed over the rods' Categoricals;
    actions (B, 4)."""
    log_prob = torch.zeros(actions.shape[0])
    entropy = torch.zeros(actions.shape[0])
    for rod, rod_logits in enumerate(logits):
        log_p = torch.log_softmax(rod_logits, dim=-1)
        log_prob = log_prob + log_p.gather(1, actions[:, rod:rod + 1])[:, 0]
        entropy = entropy - (log_p.exp() * log_p).sum(dim=-1)
    return log_prob, entropy


def sample_actions(logits: list[torch.Tensor]) -> torch.Tensor:
    """(B, 4) choices drawn from each rod's Categorical (Gumbel-max, torch's generator)."""
    choices = []
    for rod_logits in logits:
        noise = -torch.log(-torch.log(torch.rand_like(rod_logits).clamp_(1e-12, 1.0)))
        choices.append((rod_logits + noise).argmax(dim=-1))
    return torch.stack(choices, dim=-1)


# --- the run ------------------------------------------------------------------------------


UPDATE_COLUMNS = ('loss', 'loss_policy', 'loss_value', 'entropy', 'approx_kl', 'clip_fraction')


def ppo_update(config: PPOConfig, actor: QNetworks, critic: Critic,
               optimizer: torch.optim.Optimizer, rollout: Rollout, advantages: np.ndarray,
               targets: np.ndarray, rng: np.random.Generator, observation_size: int,
               actor_learns: bool = True) -> dict[str, float]:
    """PPO's learning step on one rollout: `update_epochs` passes of shuffled minibatches of
    the clipped surrogate, value and entropy losses (stopped early past target_kl); returns
    the mean of each loss term (UPDATE_COLUMNS). actor_learns False: the value loss alone
    (a critic warming up beside a trained actor). config: any config with PPO's options."""
    parameters = [*actor.parameters(), *critic.parameters()]
    flat = config.batch_size
    b_states = torch.from_numpy(rollout.states.reshape(flat, -1))
    b_actions = torch.from_numpy(rollout.actions.reshape(flat, 4))
    b_log_probs = torch.from_numpy(rollout.log_probs.reshape(flat))
    b_values = torch.from_numpy(rollout.values.reshape(flat))
    b_advantages = torch.from_numpy(advantages.reshape(flat).astype(np.float32))
    b_returns = torch.from_numpy(targets.reshape(flat).astype(np.float32))
    minibatch = flat // config.minibatches
    sums = dict.fromkeys(UPDATE_COLUMNS, 0.0)
    count = 0
    for _ in range(config.update_epochs):
        order = torch.from_numpy(rng.permutation(flat))
        for start in range(0, minibatch * config.minibatches, minibatch):
            index = order[start:start + minibatch]
            new_log_prob, entropy = log_prob_entropy(actor(b_states[index]), b_actions[index])
            batch_advantages = b_advantages[index]
            if config.normalize_advantages:
                batch_advantages = ((batch_advantages - batch_advantages.mean())
                                    / (batch_advantages.std() + 1e-8))
            policy_loss, value_loss, approx_kl, clip_fraction = ppo_losses(
                new_log_prob, b_log_probs[index], batch_advantages,
                critic(b_states[index, :observation_size]), b_values[index], b_returns[index],
                config.clip_coef, config.clip_value_loss)
            entropy_mean = entropy.mean()
            if actor_learns:
                loss = (policy_loss - config.entropy_coef * entropy_mean
                        + config.value_coef * value_loss)
            else:
                loss = config.value_coef * value_loss
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(parameters, config.max_grad_norm)
            optimizer.step()
            for key, value in zip(UPDATE_COLUMNS, (loss, policy_loss, value_loss, entropy_mean,
                                                   approx_kl, clip_fraction), strict=True):
                sums[key] += float(value.detach())
            count += 1
        if config.target_kl is not None and float(approx_kl) > config.target_kl:
            break
    return {key: value / count for key, value in sums.items()}


@dataclass
class Progress:
    """Where a run stands; saved in state.pt (a resume starts fresh games from here)."""

    step: int = 0  # learner frames
    updates: int = 0
    wall_seconds: float = 0.0
    next_eval: int = 0
    next_save: int = 0

    def counts(self) -> str:
        """What a resume says besides the step."""
        return f'{self.updates} updates'


def log_columns(config: PPOConfig) -> list[str]:
    extra = [f'{opponent}_{metric}' for opponent in config.eval_opponents
             for metric in EXTRA_EVALUATION_METRICS]
    return ['step', 'updates', 'wall_seconds', 'learning_rate', 'loss', 'loss_policy',
            'loss_value', 'entropy', 'approx_kl', 'clip_fraction', 'explained_variance',
            'episodes', 'episode_return', 'episode_seconds', 'goals_for', 'goals_against',
            *evaluation_columns(config.eval_opponents), *extra]


def _evaluation_cells(evaluations: dict[str, Evaluation]) -> dict[str, float]:
    row = evaluation_row(evaluations)
    for opponent, result in evaluations.items():
        for metric in EXTRA_EVALUATION_METRICS:
            row[f'{opponent}_{metric}'] = getattr(result, metric)
    return row


class Rollout:
    """One update's data: per decision t and table i its state, choices, log-probability,
    value, summed reward, termination, truncation and, where truncated, V(final obs)."""

    def __init__(self, steps: int, tables: int, inputs: int) -> None:
        self.states = np.zeros((steps, tables, inputs), dtype=np.float32)
        self.actions = np.zeros((steps, tables, 4), dtype=np.int64)
        self.log_probs = np.zeros((steps, tables), dtype=np.float32)
        self.values = np.zeros((steps, tables), dtype=np.float32)
        self.rewards = np.zeros((steps, tables), dtype=np.float64)
        self.terminated = np.zeros((steps, tables), dtype=np.bool_)
        self.truncated = np.zeros((steps, tables), dtype=np.bool_)
        self.final_values = np.zeros((steps, tables), dtype=np.float32)


class EpisodeTally:
    """Each table's running episode return and length in frames, and the returns and lengths
    of the episodes that ended since `clear()` (a row's 'episodes' columns)."""

    def __init__(self, tables: int) -> None:
        self.running_return = np.zeros(tables)
        self.running_frames = np.zeros(tables, dtype=np.int64)
        self.returns: list[float] = []
        self.lengths: list[int] = []

    def clear(self) -> None:
        self.returns, self.lengths = [], []

    def restart(self) -> None:
        """Every table starts a new episode (fresh games)."""
        self.running_return[:] = 0.0
        self.running_frames[:] = 0

    def add(self, rewards: np.ndarray, frames: int, ended: np.ndarray) -> None:
        """One decision of `frames` frames on every table; `ended` tables' episodes end."""
        self.running_return += rewards
        self.running_frames += frames
        for index in np.flatnonzero(ended):
            self.returns.append(self.running_return[index])
            self.lengths.append(self.running_frames[index])
            self.running_return[index], self.running_frames[index] = 0.0, 0

    def cells(self, frame_seconds: float) -> dict[str, Any]:
        """The row's 'episodes', 'episode_return' and 'episode_seconds'."""
        return {'episodes': len(self.returns),
                'episode_return': float(np.mean(self.returns)) if self.returns else None,
                'episode_seconds': (float(np.mean(self.lengths)) * frame_seconds
                                    if self.lengths else None)}


def collect_decision(t: int, rollout: Rollout, actor: nn.Module, critic: nn.Module,
                     inputs: np.ndarray, observations: np.ndarray,
                     play: Callable[[np.ndarray], tuple[np.ndarray, ...]],
                     episodes: EpisodeTally, frames: int) -> np.ndarray:
    """Decision t of a rollout on every table: choices sampled from the actor's logits for
    `inputs`, played (`play(choices)`: next observations, summed rewards, terminated,
    truncated, the ended tables' final observations), stored with their log-probabilities
    and the critic's values of `observations` (and of a truncated episode's final one);
    returns the next observations."""
    with torch.no_grad():
        logits = actor(torch.from_numpy(inputs))
        actions = sample_actions(logits)
        log_prob, _ = log_prob_entropy(logits, actions)
        value = critic(torch.from_numpy(observations))
    choices = actions.numpy()
    next_observations, rewards, terminated, truncated, final_obs = play(choices)
    rollout.states[t] = inputs
    rollout.actions[t] = choices
    rollout.log_probs[t] = log_prob.numpy()
    rollout.values[t] = value.numpy()
    rollout.rewards[t] = rewards
    rollout.terminated[t] = terminated
    rollout.truncated[t] = truncated
    rollout.final_values[t] = 0.0
    if truncated.any():
        with torch.no_grad():
            rollout.final_values[t, truncated] = critic(
                torch.from_numpy(final_obs[truncated])).numpy()
    episodes.add(rewards, frames, terminated | truncated)
    return next_observations


def train(config_mapping: dict[str, Any], run_dir: str | Path, resume: bool = False,
          progress: bool = True, address: str | None = None) -> Path:
    """Train PPO as `config_mapping` says, into `run_dir` (training.RunDirectory); returns the
    final checkpoint, checkpoints/final.pt (also latest.pt). resume continues state.pt (new
    games, seeded from the restored generator). SIGINT or SIGTERM saves the state after the
    current decision and raises KeyboardInterrupt. address: evaluation games on that Ray
    cluster ('local': a local Ray) instead of `eval_workers` processes."""
    config = PPOConfig.from_mapping(config_mapping)
    run = TrainingRun(config, run_dir, resume, STATE_FORMAT, evaluation_seed=config.eval_seed,
                      evaluation_cells=_evaluation_cells, address=address)
    table, rng = run.table, run.rng
    env_config = EnvConfig(team='home', opponent=config.opponent,
                           action_mode=config.network.action_mode, reward=config.reward,
                           frames=config.network.frames, episode_seconds=config.episode_seconds)
    envs = VectorFoosballEnv(config.num_envs, env_config, table,
                             autoreset_mode=AutoresetMode.SAME_STEP)  # play() reads final_obs
    observation_size = envs.single_observation_space.shape[0]  # the critic's input
    intercepts = InterceptInputs(table) if config.network.intercepts else None

    def actor_inputs(observations: np.ndarray) -> np.ndarray:
        """The actor's inputs: the observations, with intercepts IB's targets appended."""
        if intercepts is None:
            return observations
        extra = np.stack([intercepts(envs.observe(index)) for index in range(envs.num_envs)])
        return np.concatenate([observations, extra], axis=1)
    learner = env_config.learner
    actor = make_actor(config.network, table)
    critic = Critic(observation_size, config.critic_layers)
    parameters = [*actor.parameters(), *critic.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=config.learning_rate, eps=1e-5)

    def load(saved: dict[str, Any]) -> None:
        """A resume: the networks, Adam and the generators as state.pt saved them."""
        actor.load_state_dict(saved['actor'])
        critic.load_state_dict(saved['critic'])
        optimizer.load_state_dict(saved['optimizer'])
        restore_rng_states(rng, saved['rng'])

    def dump() -> dict[str, Any]:
        """What state.pt stores besides the progress (the critic only there)."""
        return {'actor': actor.state_dict(), 'critic': critic.state_dict(),
                'optimizer': optimizer.state_dict(), 'rng': rng_states(rng)}

    state = run.restore(Progress, log_columns(config), load, dump, describe=Progress.counts)
    final = run.directory.checkpoints / 'final.pt'
    if not run.begin():
        return final
    observations, _ = envs.reset(seed=outside_held_out(int(rng.integers(_SEED_LIMIT))))
    rollout = Rollout(config.rollout_steps, config.num_envs, config.network.input_size)
    episodes = EpisodeTally(config.num_envs)
    stats = {'goals_for': 0, 'goals_against': 0}  # the rollout's training games

    def play(actions: np.ndarray) -> tuple[np.ndarray, ...]:
        """One decision held for action_repeat frames: (next observations, summed rewards,
        terminated, truncated, final observations of the ended tables). A table whose episode
        ends within the repeat plays the rest of it in its new episode, unrecorded."""
        rewards = np.zeros(config.num_envs)
        terminated = np.zeros(config.num_envs, dtype=np.bool_)
        truncated = np.zeros(config.num_envs, dtype=np.bool_)
        final_obs = np.zeros_like(observations)
        for _ in range(config.action_repeat):
            nxt, reward, term, trunc, infos = envs.step(actions)
            live = ~(terminated | truncated)
            rewards += np.where(live, reward, 0.0)
            ended = live & (term | trunc)
            for index in np.flatnonzero(ended):
                final_obs[index] = infos['final_obs'][index]
                if term[index]:
                    stats['goals_for' if infos['final_info']['scorer'][index] == learner
                          else 'goals_against'] += 1
            terminated |= live & term
            truncated |= live & trunc
        return nxt, rewards, terminated, truncated, final_obs

    with StopSignals() as stop, progress_bar(config.total_steps, state.step, progress, 'step',
                                             'ppo') as bar:
        while state.step < config.total_steps:
            if config.anneal_lr:
                fraction = 1.0 - state.step / config.total_steps
                optimizer.param_groups[0]['lr'] = fraction * config.learning_rate
            envs.set_handicap(config.handicap(state.step))  # from each table's next game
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
                if stop.requested:  # the rollout so far is dropped: resume replays it
                    state.step = rollout_start
                    run.stop()
            with torch.no_grad():
                next_values = critic(torch.from_numpy(observations)).numpy()
            advantages, targets = gae(rollout.rewards, rollout.values, rollout.terminated,
                                      rollout.truncated, rollout.final_values, next_values,
                                      config.gamma, config.gae_lambda)
            # Learn: update_epochs passes of shuffled minibatches.
            means = ppo_update(config, actor, critic, optimizer, rollout, advantages, targets,
                               rng, observation_size)
            state.updates += 1
            variance = float(np.var(targets))
            row: dict[str, Any] = {
                'step': state.step, 'updates': state.updates,
                'learning_rate': optimizer.param_groups[0]['lr'],
                **means,
                'explained_variance': (1.0 - float(np.var(targets - rollout.values)) / variance
                                       if variance > 0 else None),
                **episodes.cells(table.physics.dt),
                **stats,
            }
            # Checkpoints, evaluation and state.pt when due; the row's wall_seconds taken as
            # it is logged, after the evaluation.
            results = run.end_session(row, actor, {'updates': state.updates}, final)
            if results is not None:
                bar.write(_evaluation_line(state.step, results))
            bar.set_postfix(goals=f'{stats["goals_for"]}:{stats["goals_against"]}')
    return final


def _evaluation_line(step: int, results: dict[str, Evaluation]) -> str:
    parts = [f'vs {name.upper()} {r.win_rate:.0%} won, {r.loss_rate:.0%} lost, goals '
             f'{r.goals_for:.2f}:{r.goals_against:.2f}' for name, r in results.items()]
    return f'step {step:,}: ' + '; '.join(parts)
