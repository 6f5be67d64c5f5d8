"""The environments as outside RL tools take them: registered ids made by name and passed
through Gymnasium's and PettingZoo's checkers, rendering, the vector env under Gymnasium's
vector wrappers (NEXT_STEP autoreset) and SuperSuit's conversion."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics
from pettingzoo.test import parallel_api_test

import foosball_learning  # noqa: F401  (registers Foosball-v0)
from foosball_learning import foosball_v0
from foosball_learning.envs import EnvConfig, FoosballEnv, VectorFoosballEnv


def test_foosball_v0_is_registered_and_passes_the_checker():
    env = gymnasium.make('Foosball-v0', opponent='ib', frames=2, episode_seconds=0.5)
    assert env.spec.id == 'Foosball-v0' and env.unwrapped.config.opponent == 'ib'
    assert env.observation_space.shape == (2 * 44,)
    check_env(env.unwrapped)
    env.close()
    # Made by module path, without importing the package first (a fresh interpreter's way).
    also = gymnasium.make('foosball_learning:Foosball-v0')
    assert isinstance(also.unwrapped, FoosballEnv)
    with pytest.raises(ValueError, match='unknown opponent'):
        gymnasium.make('Foosball-v0', opponent='nobody')


def test_made_by_id_equals_the_class():
    made = gymnasium.make('Foosball-v0', episode_seconds=0.3)
    direct = FoosballEnv(EnvConfig(episode_seconds=0.3))
    check_environments_match(made.unwrapped, direct, num_steps=60, seed=4,
                             skip_render=True)


@pytest.mark.parametrize('maker', ['gymnasium', 'pettingzoo'])
def test_render_rgb_array_draws_the_table(maker):
    if maker == 'gymnasium':
        env = gymnasium.make('Foosball-v0', render_mode='rgb_array')
        env.reset(seed=1)
        first = env.render()
        for _ in range(30):
            env.step(env.action_space.sample())
    else:
        env = foosball_v0.parallel_env(render_mode='rgb_array')
        env.reset(seed=1)
        first = env.render()
        for _ in range(30):
            env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    later = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape[1] == 640 and not np.array_equal(first, later)  # the ball moved
    assert 'rgb_array' in env.metadata['render_modes'] and env.render_mode == 'rgb_array'
    quiet = FoosballEnv()
    quiet.reset(seed=0)
    assert quiet.render_mode is None and quiet.render() is None
    with pytest.raises(ValueError, match='render_mode'):
        FoosballEnv(render_mode='human')


def test_pettingzoo_foosball_v0_passes_the_api_tests():
    parallel_api_test(foosball_v0.parallel_env(episode_seconds=0.3), num_cycles=200)
    aec = foosball_v0.env(episode_seconds=0.2)
    aec.reset(seed=0)
    assert set(aec.agents) == {'home', 'away'}


def test_next_step_autoreset_equals_gymnasiums_own_vector_env():
    config = EnvConfig(episode_seconds=0.2, frames=2)  # 24-step episodes: many resets
    ours = VectorFoosballEnv(3, config, autoreset_mode=AutoresetMode.NEXT_STEP)
    theirs = SyncVectorEnv([lambda: FoosballEnv(config) for _ in range(3)],
                           autoreset_mode=AutoresetMode.NEXT_STEP)
    assert ours.metadata['autoreset_mode'] == AutoresetMode.NEXT_STEP
    observations, _ = ours.reset(seed=[3, 4, 5])
    expected, _ = theirs.reset(seed=[3, 4, 5])
    np.testing.assert_array_equal(observations, expected)
    ours.action_space.seed(2)
    resets = 0
    for _ in range(120):
        actions = ours.action_space.sample()
        mine, theirs_step = ours.step(actions), theirs.step(actions)
        for got, want in zip(mine[:4], theirs_step[:4], strict=True):
            np.testing.assert_array_equal(got, want)
        resets += int((mine[2] | mine[3]).sum())
    assert resets >= 6


def test_gymnasiums_vector_wrappers_accept_the_vector_env():
    env = VectorFoosballEnv(2, EnvConfig(episode_seconds=0.2),
                            autoreset_mode=AutoresetMode.NEXT_STEP)
    env = RecordEpisodeStatistics(NormalizeObservation(env))
    env.reset(seed=0)
    episodes = 0
    for _ in range(80):
        _, _, _terminated, _truncated, infos = env.step(env.action_space.sample())
        if 'episode' in infos:
            episodes += int(infos['_episode'].sum())
            assert (infos['episode']['l'][infos['_episode']] > 0).all()
    assert episodes >= 2
    with pytest.raises(ValueError, match='autoreset_mode'):
        VectorFoosballEnv(2, autoreset_mode=AutoresetMode.DISABLED)


def test_supersuit_converts_the_parallel_env_to_a_vector_env():
    import supersuit

    vector = supersuit.pettingzoo_env_to_vec_env_v1(foosball_v0.parallel_env(
        episode_seconds=0.2))
    observations, _ = vector.reset(seed=0)
    assert observations.shape == (2, 44)
    for _ in range(40):
        actions = np.stack([vector.action_space.sample() for _ in range(vector.num_envs)])
        observations, rewards, _terminations, _truncations, _ = vector.step(actions)
    assert observations.shape == (2, 44) and rewards.shape == (2,)


@pytest.mark.slow
def test_stable_baselines3_checks_and_trains_on_the_env():
    """SB3's own env checker, then a short PPO run end to end (a few thousand steps on the
    vector env through SB3's VecEnv), and the trained policy plays an episode."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    from stable_baselines3.common.env_util import make_vec_env

    sb3_check_env(FoosballEnv(EnvConfig(episode_seconds=0.5)), warn=True)
    vector = make_vec_env(lambda: gymnasium.make('Foosball-v0', episode_seconds=1.0),
                          n_envs=2, seed=0)
    model = PPO('MlpPolicy', vector, n_steps=256, batch_size=128, n_epochs=2, seed=0,
                device='cpu', verbose=0)
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    env = FoosballEnv(EnvConfig(episode_seconds=1.0))
    observation, _ = env.reset(seed=100)
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        action, _ = model.predict(observation, deterministic=True)
        assert env.action_space.contains(action)
        observation, _, terminated, truncated, _ = env.step(action)
        steps += 1
    assert 0 < steps <= 120
