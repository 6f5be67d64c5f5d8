"""PPO from scratch (foosball_learning.ppo): GAE on a hand-computed rollout (a truncated
episode bootstrapped from its final observation, a goal not bootstrapped), the config's
checks, and a tiny run through `foosball train`: the checkpoint the `dqn` agent plays on the
same inputs as the environment gives, the log's evaluation columns, a resume after Ctrl-C."""

from __future__ import annotations

import csv
import os
import signal

import numpy as np
import pytest
import torch
from conftest import REPO_ROOT

import foosball_learning.ppo as ppo
from foosball_agents.learned import InterceptInputs
from foosball_agents.networks import load_checkpoint
from foosball_agents.registry import make_agent
from foosball_bringup.cli import main
from foosball_core.config import ConfigError, load_config
from foosball_core.table import Team, load_table
from foosball_learning.envs import EnvConfig, FoosballEnv
from foosball_learning.ppo import PPOConfig, gae, ppo_losses
from foosball_sim.match import run_match

pytestmark = pytest.mark.usefixtures('one_torch_thread')

TABLE = load_table()
SMOKE = REPO_ROOT / 'config' / 'train' / 'ppo_smoke.yaml'


def read_rows(run_dir) -> list[dict[str, str]]:
    with open(run_dir / 'log.csv', newline='') as stream:
        return list(csv.DictReader(stream))


# --- the maths ----------------------------------------------------------------------------


def test_gae_bootstraps_truncation_from_final_obs_and_not_a_goal():
    gamma, lam = 0.5, 0.5
    # Three decisions on three tables: table 0 plays on; table 1 is truncated at t=1 (final
    # observation worth 10); table 2 concedes at t=0 (terminated).
    rewards = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]])
    values = np.array([[0.5, 1.0, 2.0], [1.0, 1.0, 4.0], [2.0, 1.0, 0.0]])
    terminated = np.zeros((3, 3), dtype=bool)
    truncated = np.zeros((3, 3), dtype=bool)
    terminated[0, 2] = True
    truncated[1, 1] = True
    final_values = np.zeros((3, 3))
    final_values[1, 1] = 10.0
    final_values[0, 2] = 99.0  # a goal's final observation must not be read
    next_values = np.array([4.0, 2.0, 0.0])
    advantages, returns = gae(rewards, values, terminated, truncated, final_values,
                              next_values, gamma, lam)
    # By hand, delta_t = r_t + gamma * V(next) - V(s_t), A_t = delta_t + gamma lam A_{t+1}:
    # table 0: deltas 1, 0, 2 (V after the rollout 4)  -> A = 1.125, 0.5, 2
    # table 1: delta_2 = 0 + 0.5 * 2 - 1 = 0; delta_1 = 1 + 0.5 * 10 - 1 = 5 (the final
    #          observation, and no flow from the next episode); delta_0 = 0 + 0.5 - 1 = -0.5
    #          -> A = -0.5 + 0.25 * 5 = 0.75, 5, 0
    # table 2: delta_0 = -1 - 2 = -3 (no bootstrap from the next episode's V = 4);
    #          delta_1 = 0 + 0.5 * 0 - 4 = -4; delta_2 = 0  -> A = -3, -4, 0
    expected = np.array([[1.125, 0.75, -3.0], [0.5, 5.0, -4.0], [2.0, 0.0, 0.0]])
    np.testing.assert_allclose(advantages, expected)
    np.testing.assert_allclose(returns, expected + values)


def test_clipped_surrogate_and_value_loss():
    old = torch.zeros(2)
    new = torch.log(torch.tensor([1.5, 0.5]))  # ratios 1.5 and 0.5
    advantages = torch.tensor([1.0, -1.0])
    values, returns = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 0.0])
    policy, value, _, clip_fraction = ppo_losses(new, old, advantages, values, values * 0,
                                                 returns, 0.2, clip_value_loss=False)
    # max(-A rho, -A clip(rho)): -1.2 (clipped at 1.2) and 0.8 (clip(0.5) = 0.8) -> mean -0.2
    assert policy.item() == pytest.approx(-0.2)
    assert value.item() == pytest.approx(0.25)
    assert clip_fraction.item() == 1.0


def test_training_opponents_handicap_falls_linearly_to_none():
    config = PPOConfig(total_steps=1000, handicap_start=36, handicap_fraction=0.5)
    assert [config.handicap(step) for step in (0, 250, 499, 500, 900)] == [36, 18, 0, 0, 0]
    assert PPOConfig(total_steps=1000).handicap(0) == 0


def test_config_refuses_held_out_evaluation_seeds_and_a_non_logit_actor():
    with pytest.raises(ConfigError, match='held-out'):
        PPOConfig.from_mapping({'algorithm': 'ppo', 'eval_seed': 899_995})
    with pytest.raises(ConfigError, match='logits'):
        PPOConfig.from_mapping({'algorithm': 'ppo', 'network': {'dueling': True}})
    with pytest.raises(ConfigError, match='algorithm'):
        PPOConfig.from_mapping({'algorithm': 'dqn'})


# --- training end to end --------------------------------------------------------------------


@pytest.mark.slow
def test_smoke_run_gives_a_checkpoint_the_dqn_agent_plays_on_the_env_inputs(tmp_path):
    run_dir = tmp_path / 'smoke'
    assert main(['train', str(SMOKE), '--run-dir', str(run_dir), '--no-progress']) == 0
    config = PPOConfig.from_mapping(load_config(SMOKE))
    rows = read_rows(run_dir)
    steps = [int(row['step']) for row in rows]
    assert steps == [config.frames_per_update * (index + 1) for index in range(len(rows))]
    assert steps[-1] == config.total_steps
    for column in ('sb_win_rate', 'sb_loss_rate', 'sb_goals_for', 'sb_goals_against',
                   'sb_ags', 'sb_dominance'):
        assert column in rows[0]
    evaluated = [row for row in rows if row['sb_win_rate']]
    assert len(evaluated) == 2 and evaluated[-1] is rows[-1]  # every 512 frames
    assert all(0.0 <= float(row['sb_win_rate']) <= 1.0 for row in evaluated)
    assert (run_dir / 'plots' / 'evaluation.png').stat().st_size > 0

    final = run_dir / 'checkpoints' / 'final.pt'
    networks, metadata = load_checkpoint(final)
    assert metadata['algorithm'] == 'ppo' and metadata['step'] == steps[-1]
    assert networks.config == config.network
    agent = make_agent('dqn', TABLE, {'checkpoint': str(final)})
    record = run_match(agent, make_agent('sb', TABLE), seed=4, table=TABLE, time_limit=1.0)
    assert record.steps == 120
    # The agent builds from a live Observation the input the actor trained on (the
    # environment's stacked frames, then IB's targets), and its folded greedy choice is the
    # actor's argmax.
    assert config.network.intercepts and config.network.frames == 2
    env = FoosballEnv(EnvConfig(frames=config.network.frames, episode_seconds=1.0), TABLE)
    intercepts = InterceptInputs(TABLE)
    observation, _ = env.reset(seed=7)
    env.action_space.seed(7)  # unseeded samples could score a goal and end the episode
    for _ in range(60):
        live = env.game.observe(Team.HOME)
        trained_on = np.concatenate([observation, intercepts(live)])
        inputs = agent.inputs(live)
        np.testing.assert_array_equal(inputs, trained_on)
        greedy = networks.greedy(torch.from_numpy(trained_on)[None])[0].numpy()
        np.testing.assert_array_equal(agent.policy.choose(inputs), greedy)
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not (terminated or truncated)  # one episode: the stacks stay comparable
    # A finished run resumed does nothing; the CLI dispatches 'ppo'.
    assert main(['train', str(SMOKE), '--run-dir', str(run_dir), '--resume',
                 '--no-progress']) == 0
    assert len(read_rows(run_dir)) == len(rows)


def test_interrupted_run_resumes_from_the_saved_step(tmp_path, monkeypatch):
    run_dir = tmp_path / 'resumed'
    args = ['train', str(SMOKE), '--run-dir', str(run_dir), '--no-progress',
            '--set', 'eval_games=0']
    calls = {'count': 0}
    original = ppo.gae

    def interrupting(*args, **kwargs):
        calls['count'] += 1
        if calls['count'] == 2:  # Ctrl-C during the second update: seen in the third rollout
            os.kill(os.getpid(), signal.SIGINT)
        return original(*args, **kwargs)

    monkeypatch.setattr(ppo, 'gae', interrupting)
    assert main(args) == 130
    monkeypatch.setattr(ppo, 'gae', original)
    before = read_rows(run_dir)
    config = PPOConfig.from_mapping(load_config(SMOKE))
    per_update = config.frames_per_update
    assert [int(row['step']) for row in before] == [per_update, 2 * per_update]
    saved = torch.load(run_dir / 'state.pt', weights_only=True)['progress']
    assert saved['step'] == 2 * per_update and saved['updates'] == 2  # the third rollout dropped

    assert main([*args, '--resume']) == 0
    rows = read_rows(run_dir)
    assert rows[:2] == before
    assert [int(row['step']) for row in rows] == [
        per_update * (index + 1) for index in range(config.total_steps // per_update)]
    assert [int(row['updates']) for row in rows] == list(range(1, len(rows) + 1))
