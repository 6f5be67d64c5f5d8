"""SB3 PPO on the default `Foosball-v0`, then 20 games against Simple Block on held-out seeds.

Issue 27's target: 1 M steps on one core, then >= 80 % wins in 20 held-out games against SB.
The environment is `gymnasium.make('Foosball-v0')` with nothing changed (residual actions,
shaped reward, a decision every 8 frames, Interpolated Block's targets in the observation:
foosball_learning.registration), on `--envs` tables (SB3's DummyVecEnv), and PPO is SB3's
(CPU, one torch thread) with `--recipe project`, the default: the hyperparameters of the
project's own PPO that learns (config/train/ppo_residual.yaml: 16 tables x 64 decisions a
batch, 4 epochs of 4 minibatches, learning rate 5e-4 annealed to 0, gamma 0.98, entropy
0.005, a ReLU critic of 256 and 256), with an actor of 512 and 512 (ACTOR_LAYERS: SB3's one
network for the four rods, where the project's PPO has a 256 x 256 network per rod), or
`--recipe sb3`, SB3's defaults (one table). The games are
`foosball match`'s: 120 s or 10 goals, SB as the registry makes it, sides swapped (the PPO
policy plays away in the odd games), game seeds FIRST_SEED ... FIRST_SEED + 19 = 900200 ...
900219 (held out: foosball_evaluation.game.HELD_OUT_SEEDS; no training touches them). In
the games the policy decides every 8 frames as in training, restarting its count at each
kickoff, and its residual slides follow Interpolated Block every frame, as the env decodes.

    taskset -c 1 python benchmarks/ppo_default_env.py --steps 1000000 --first-seed 900400
    taskset -c 1 python benchmarks/ppo_default_env.py --steps 50000 --save /tmp/ppo_v0.zip
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np
import torch

import foosball_learning  # noqa: F401  (registers Foosball-v0)
from foosball_agents.encoding import ActionCodec, observation_vector, starts_episode
from foosball_agents.learned import InterceptInputs
from foosball_agents.reference import InterpolatedBlock
from foosball_agents.registry import make_agent
from foosball_core.config import load_yaml_mapping
from foosball_core.share import config_dir
from foosball_core.table import Team, load_table
from foosball_core.types import Observation, RodTargets
from foosball_evaluation.game import HELD_OUT_SEEDS, agent_seed
from foosball_learning.envs import FoosballEnv
from foosball_sim.match import run_match

FIRST_SEED = 900_200  # issue 27's held-out seeds start here
RECIPES = ('project', 'sb3')
ACTOR_LAYERS = [512, 512]  # the project recipe's policy network (--actor-layers)
GAME_SECONDS = 120.0
GOAL_LIMIT = 10


class Sb3Policy:
    """A trained SB3 model as a project Policy, deciding as the env it learnt in does."""

    def __init__(self, model, env: FoosballEnv, decide_every: int) -> None:
        self.model, self.table = model, env.table
        self.intercepts = InterceptInputs(env.table) if env.config.intercepts else None
        self.repeat = decide_every
        self.codec = ActionCodec(env.table, env.config.action_mode)
        self.blocker = InterpolatedBlock(env.table) if self.codec.needs_blocker else None
        self._action: np.ndarray | None = None
        self._moment = None
        self._frames = 0

    def act(self, observation: Observation) -> RodTargets:
        moment = (observation.step, observation.own_score, observation.opponent_score)
        if starts_episode(self._moment, moment):
            self._frames = 0  # a kickoff: the env's episodes start here
        self._moment = moment
        if self._frames % self.repeat == 0:
            vector = observation_vector(observation, table=self.table)
            if self.intercepts is not None:
                vector = np.concatenate([vector, self.intercepts(observation)])
            self._action, _ = self.model.predict(vector, deterministic=True)
        self._frames += 1
        current = (self.blocker.act(observation).slide if self.blocker is not None
                   else observation.targets.slide)
        slide, spin = self.codec.decode(self._action, np.asarray(current, dtype=float))
        return RodTargets(slide, spin)


def project_recipe(envs: int, epochs: int, actor_layers: list[int] | None) -> dict:
    """SB3 PPO's keyword arguments for config/train/ppo_residual.yaml's hyperparameters (the
    batch is `n_steps` per table times the tables; 4 minibatches of it), the policy network's
    hidden layers `actor_layers` (default ACTOR_LAYERS)."""
    config = load_yaml_mapping(config_dir() / 'train' / 'ppo_residual.yaml')
    start = config['learning_rate']
    return {
        'n_steps': config['rollout_steps'],
        'batch_size': config['rollout_steps'] * envs // config['minibatches'],
        'n_epochs': epochs if epochs else config['update_epochs'],
        'learning_rate': lambda remaining: start * remaining,  # annealed linearly to 0
        'gamma': config['gamma'], 'gae_lambda': config['gae_lambda'],
        'clip_range': config['clip_coef'], 'ent_coef': config['entropy_coef'],
        'vf_coef': config['value_coef'], 'max_grad_norm': config['max_grad_norm'],
        'policy_kwargs': {'net_arch': {'pi': actor_layers or ACTOR_LAYERS,
                                       'vf': config['critic_layers']},
                          'activation_fn': torch.nn.ReLU},
    }


def play_games(model, env: FoosballEnv, opponent: str, games: int, first_seed: int,
               decide_every: int) -> list[tuple]:
    """(seed, PPO side, PPO goals, opponent goals) per game against the registry agent
    `opponent` (its config/agents defaults), sides swapped."""
    table = load_table()
    results = []
    for index in range(games):
        seed = first_seed + index
        ppo_team = Team.AWAY if index % 2 else Team.HOME
        ppo = Sb3Policy(model, env, decide_every)
        other = make_agent(opponent, table, None, agent_seed(seed, ppo_team.opponent))
        home, away = (ppo, other) if ppo_team == Team.HOME else (other, ppo)
        record = run_match(home, away, seed, table, GAME_SECONDS, GOAL_LIMIT)
        score = record.score
        results.append((seed, ppo_team.label, score[ppo_team], score[ppo_team.opponent]))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=1_000_000,
                        help='PPO environment steps (decisions of 8 frames each)')
    parser.add_argument('--seed', type=int, default=0, help='PPO and training env seed')
    parser.add_argument('--recipe', choices=RECIPES, default='project',
                        help="hyperparameters: the project PPO's (default) or SB3's defaults")
    parser.add_argument('--envs', type=int,
                        help='training tables (default: 16 with the project recipe, 1 with sb3)')
    parser.add_argument('--epochs', type=int,
                        help="PPO epochs per batch (default: the recipe's)")
    parser.add_argument('--actor-layers', type=int, nargs='+', metavar='WIDTH',
                        help="the policy network's hidden layers with --recipe project "
                             f"(default: {' '.join(map(str, ACTOR_LAYERS))}; the project's PPO "
                             "has a 256 256 network per rod, SB3's MlpPolicy one for all four)")
    parser.add_argument('--games', type=int, default=20, help='games against the opponent')
    parser.add_argument('--opponent', default='sb',
                        help="the registry agent the games are against (default sb, the "
                             "target's; training is always against the env's opponent, SB)")
    parser.add_argument('--first-seed', type=int, default=FIRST_SEED,
                        help='seed of the first game (held-out seeds: 900000-900999)')
    parser.add_argument('--no-intercepts', action='store_true',
                        help="the observation without IB's targets (Foosball-v0's default "
                             "before 2026-12-24: intercepts=False)")
    parser.add_argument('--decide-every', type=int,
                        help="frames between the policy's decisions in the games (default: the "
                             "env's action_repeat, as in training; 1: every frame, as the "
                             "project's PPO is played)")
    parser.add_argument('--selection', action='store_true',
                        help='allow game seeds outside the held-out range (for choosing '
                             'between variants; never for a reported figure)')
    parser.add_argument('--save', help='save the trained model here (.zip)')
    parser.add_argument('--load', help='skip training: play this saved model')
    args = parser.parse_args()
    last_seed = args.first_seed + args.games - 1
    if not args.selection and not all(seed in HELD_OUT_SEEDS
                                      for seed in (args.first_seed, last_seed)):
        parser.error('the games must be on held-out seeds (900000-900999)')

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    env_options = {'intercepts': False} if args.no_intercepts else {}
    env = gymnasium.make('Foosball-v0', **env_options)
    config = env.unwrapped.config
    print(f'Foosball-v0 {env_options or "(defaults)"}: action_mode={config.action_mode} '
          f'reward={config.reward} action_repeat={config.action_repeat} '
          f'intercepts={config.intercepts} opponent={config.opponent}')
    envs = args.envs or (16 if args.recipe == 'project' else 1)
    if args.actor_layers and args.recipe != 'project':
        parser.error('--actor-layers is for --recipe project')
    if args.recipe == 'project':
        hyperparameters = project_recipe(envs, args.epochs, args.actor_layers)
    else:
        hyperparameters = {'n_epochs': args.epochs} if args.epochs else {}
    if args.load:
        model = PPO.load(args.load, device='cpu')
        print(f'loaded {args.load}')
    else:
        shown = {k: v for k, v in hyperparameters.items() if k != 'learning_rate'}
        print(f'SB3 PPO, recipe {args.recipe}, {envs} tables: {shown}')
        training = make_vec_env('Foosball-v0', n_envs=envs, seed=args.seed,
                                env_kwargs=env_options)
        model = PPO('MlpPolicy', training, seed=args.seed, device='cpu', verbose=0,
                    **hyperparameters)
        started, cpu_started = time.perf_counter(), time.process_time()
        model.learn(total_timesteps=args.steps)
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
        steps = model.num_timesteps
        print(f'trained {steps} steps ({steps * config.action_repeat} frames) in {wall:.0f} s '
              f'wall, {cpu:.0f} s CPU: {steps / wall:.0f} steps/s wall, {steps / cpu:.0f} '
              f'steps/s CPU; 1 M steps at this rate: {1e6 / (steps / wall) / 60:.0f} min wall')
        if args.save:
            model.save(args.save)
    started = time.perf_counter()
    decide_every = args.decide_every or config.action_repeat
    results = play_games(model, env.unwrapped, args.opponent, args.games, args.first_seed,
                         decide_every)
    wins = draws = 0
    for seed, side, goals, against in results:
        outcome = 'W' if goals > against else ('D' if goals == against else 'L')
        wins += outcome == 'W'
        draws += outcome == 'D'
        print(f'game seed {seed}  PPO {side:4}  {goals}:{against}  {outcome}')
    losses = len(results) - wins - draws
    kind = 'held out' if args.first_seed in HELD_OUT_SEEDS else 'selection, not held out'
    print(f'against {args.opponent.upper()}, seeds {args.first_seed}-{last_seed} ({kind}), '
          f'deciding every {decide_every} frames, sides swapped, {GAME_SECONDS:.0f} s games: '
          f'W-D-L {wins}-{draws}-{losses}, win rate {100 * wins / len(results):.0f} % '
          f'({time.perf_counter() - started:.0f} s)')


if __name__ == '__main__':
    main()
