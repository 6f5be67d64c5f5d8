"""Training throughput of the thesis DQN (`foosball bench train`), on the calling core.

Measured, each on the code path training uses:
- single env: one FoosballEnv, the networks choosing every step one state at a time
  (networks.InferencePolicy, as an agent plays), epsilon-greedy;
- vector: dqn.Learner.play_step on num_envs tables, one batched network call per step for
  every table, the transitions stored in the replay buffer;
- gradient steps: dqn.Learner.gradient_step on minibatches of batch_size from that buffer;
- evaluation: in-process games of the checkpoint against SB.

From these, the wall time of a whole run is projected (not measured): warm-up and training
steps at the vector rate, sessions * train_steps_per_session gradient steps at the gradient
rate, where sessions = total_steps / (games_per_session * environment steps per game), the
steps per game taken from the vector run (an untrained policy's games, at the mid-training
schedule's epsilon; a trained policy's games may be longer or shorter), and the evaluations.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from foosball_agents.networks import InferencePolicy, save_checkpoint
from foosball_core.table import Table, load_table
from foosball_learning.batched_inference import BatchedInference
from foosball_learning.dqn import DQNConfig, Learner, schedule
from foosball_learning.envs import EnvConfig, FoosballEnv


@dataclass(frozen=True)
class Throughput:
    """Measured rates of one configuration and the projected run time."""

    label: str
    streams: int
    single_steps_per_second: float
    vector_steps_per_second: float
    gradient_steps_per_second: float
    steps_per_game: float  # learner environment steps per finished game (vector run)
    evaluation_seconds: float  # one periodic evaluation (eval_games per opponent)
    warmup_steps: int
    total_steps: int
    sessions: float
    gradient_steps: float
    evaluations: int

    @property
    def collection_hours(self) -> float:
        return (self.warmup_steps + self.total_steps) / self.vector_steps_per_second / 3600

    @property
    def training_hours(self) -> float:
        return self.gradient_steps / self.gradient_steps_per_second / 3600

    @property
    def evaluation_hours(self) -> float:
        return self.evaluations * self.evaluation_seconds / 3600

    @property
    def projected_hours(self) -> float:
        return self.collection_hours + self.training_hours + self.evaluation_hours


def measure(config: DQNConfig, label: str, collect_steps: int = 8000, gradient_steps: int = 20,
            single_steps: int = 2000, eval_seconds: float = 10.0,
            table: Table | None = None, seed: int = 0) -> Throughput:
    """Time each part of a run of `config` (module docstring); wall-clock seconds."""
    table = table or load_table()
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    learner = Learner(config, table, rng)
    plan = schedule(config, config.total_steps // 2)  # the schedule most steps play at
    network = config.network

    # Single env: one state at a time through the folded networks.
    env = FoosballEnv(EnvConfig(opponent='sb', action_mode=network.action_mode,
                                reward=config.reward, frames=network.frames,
                                episode_seconds=config.episode_seconds), table)
    policy = InferencePolicy(learner.networks)
    observation, _ = env.reset(seed=seed)
    nvec = env.action_space.nvec
    started = time.perf_counter()
    for _ in range(single_steps):
        choice = policy.choose(observation)
        explore = rng.random(len(nvec)) < plan.epsilon
        choice = np.where(explore, rng.integers(0, nvec), choice)
        observation, _, terminated, truncated, _ = env.step(choice)
        if terminated or truncated:
            observation, _ = env.reset()
    single = single_steps / (time.perf_counter() - started)
    learner.networks.train()

    # Vector: the training collection path, transitions into the replay buffer.
    learner.start_games()
    batched = BatchedInference(learner.networks)
    streams = learner.tables.streams
    vector_steps = max(1, collect_steps // streams)
    games = 0
    started = time.perf_counter()
    for _ in range(vector_steps):
        result, _ = learner.play_step(plan, batched)
        games += result.games_ended
    vector = vector_steps * streams / (time.perf_counter() - started)
    steps_per_game = vector_steps * streams / max(1, games)

    # Gradient steps on minibatches from what was collected.
    learner.gradient_step(plan)  # first call: allocations, not timed
    started = time.perf_counter()
    for _ in range(gradient_steps):
        learner.gradient_step(plan)
    gradient = gradient_steps / (time.perf_counter() - started)

    # One evaluation game of eval_seconds against SB, scaled to a periodic evaluation.
    from foosball_learning.training import evaluate_checkpoint

    with tempfile.TemporaryDirectory() as scratch:
        path = save_checkpoint(Path(scratch) / 'bench.pt', learner.networks)
        started = time.perf_counter()
        evaluate_checkpoint(path, ('sb',), games=1, game_seconds=eval_seconds, seed=seed)
        per_game_second = (time.perf_counter() - started) / eval_seconds
    evaluation = (per_game_second * config.eval_seconds * config.eval_games
                  * len(config.eval_opponents))

    sessions = config.total_steps / (config.games_per_session * steps_per_game)
    evaluations = (config.total_steps // config.eval_interval + 1 if config.eval_interval
                   else 1) if config.eval_games else 0
    return Throughput(
        label=label, streams=streams, single_steps_per_second=single,
        vector_steps_per_second=vector, gradient_steps_per_second=gradient,
        steps_per_game=steps_per_game, evaluation_seconds=evaluation,
        warmup_steps=config.warmup_size, total_steps=config.total_steps, sessions=sessions,
        gradient_steps=sessions * config.train_steps_per_session, evaluations=evaluations)


def variants(config: DQNConfig, convolution: bool = True) -> list[tuple[str, DQNConfig]]:
    """The configurations `foosball bench train` reports: the given one (default: the
    DQNConfig defaults), it against SB only, and (convolution) the 120-frame convolution
    network of thesis_dqn.yaml."""
    network = config.network
    label = (f'{network.frames} frame{"s" if network.frames > 1 else ""}, '
             f'{"-".join(map(str, network.layers))}'
             f'{", conv" if network.convolution else ""}, opponent {config.opponent}')
    result = [(label, config)]
    if config.opponent != 'sb':
        result.append((label.replace(f'opponent {config.opponent}', 'opponent sb'),
                       dataclasses.replace(config, opponent='sb')))
    if convolution and not network.convolution:
        conv = dataclasses.replace(config, network=dataclasses.replace(
            network, frames=120, convolution=True))
        result.append((f'120 frames, conv, {"-".join(map(str, network.layers))}, opponent '
                       f'{config.opponent}', conv))
    return result


def report(results: list[Throughput]) -> str:
    """The benchmark's table and projections as text."""
    lines = [f'{"configuration":<54}{"streams":>8}{"single env/s":>14}{"vector env/s":>14}'
             f'{"grad steps/s":>14}{"steps/game":>12}']
    for result in results:
        lines.append(f'{result.label:<54}{result.streams:>8}'
                     f'{result.single_steps_per_second:>14,.0f}'
                     f'{result.vector_steps_per_second:>14,.0f}'
                     f'{result.gradient_steps_per_second:>14.2f}'
                     f'{result.steps_per_game:>12,.0f}')
    lines.append('')
    lines.append('projected wall time of the whole run (from the measured shorter runs above):')
    for result in results:
        lines.append(
            f'  {result.label}: {result.warmup_steps:,} warm-up + {result.total_steps:,} steps '
            f'-> {result.sessions:,.0f} sessions, {result.gradient_steps:,.0f} gradient steps, '
            f'{result.evaluations} evaluations: collection {result.collection_hours:.2f} h + '
            f'training {result.training_hours:.2f} h + evaluation '
            f'{result.evaluation_hours:.2f} h = {result.projected_hours:.2f} h')
    return '\n'.join(lines)
