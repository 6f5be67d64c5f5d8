"""The environments as outside RL tools take them: registered ids made by name and passed
through Gymnasium's and PettingZoo's checkers, rendering, the vector env under Gymnasium's
vector wrappers (NEXT_STEP autoreset) and SuperSuit's conversion."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics
from pettingzoo.test import parallel_api_test

import foosball_learning  # noqa: F401  (registers Foosball-v0)
from foosball_core.table import ROD_COUNT
from foosball_learning import foosball_v0
from foosball_learning.envs import EnvConfig, FoosballEnv, VectorFoosballEnv
from foosball_learning.registration import FOOSBALL_V0_DEFAULTS, THESIS_OPTIONS


def test_foosball_v0_is_registered_and_passes_the_checker():
    env = gymnasium.make('Foosball-v0', opponent='ib', frames=2, episode_seconds=0.5)
    assert env.spec.id == 'Foosball-v0' and env.unwrapped.config.opponent == 'ib'
    assert env.observation_space.shape == (2 * 44 + 2 * ROD_COUNT,)  # 2 frames, IB's targets
    check_env(env.unwrapped)
    env.close()
    # Made by module path, without importing the package first (a fresh interpreter's way).
    also = gymnasium.make('foosball_learning:Foosball-v0')
    assert isinstance(also.unwrapped, FoosballEnv)
    with pytest.raises(ValueError, match='unknown opponent'):
        gymnasium.make('Foosball-v0', opponent='nobody')


def test_made_by_id_equals_the_class():
    made = gymnasium.make('Foosball-v0', episode_seconds=0.3)
    direct = FoosballEnv(EnvConfig(episode_seconds=0.3, **FOOSBALL_V0_DEFAULTS))
    check_environments_match(made.unwrapped, direct, num_steps=60, seed=4,
                             skip_render=True)


def test_the_default_is_what_ppo_learns_from_and_the_thesis_is_a_kwarg_away():
    """Foosball-v0's defaults: residual actions, shaped reward, 8 frames a decision, IB's
    targets in the observation; the thesis' every-frame relative actions on the state alone by
    keyword; both pass Gymnasium's and SB3's checkers."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    made = gymnasium.make('Foosball-v0')
    default = made.unwrapped.config
    assert (default.action_mode, default.reward, default.action_repeat, default.intercepts) == (
        'residual', 'shaped', 8, True)
    assert made.observation_space.shape == (
        gymnasium.make('Foosball-v0', intercepts=False).observation_space.shape[0]
        + 2 * ROD_COUNT,)
    assert dataclasses.replace(default, **THESIS_OPTIONS) == EnvConfig()
    thesis = gymnasium.make('Foosball-v0', **THESIS_OPTIONS)
    assert thesis.unwrapped.config == EnvConfig()
    for env in (gymnasium.make('Foosball-v0', episode_seconds=0.5), thesis):
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)


def test_action_repeat_holds_the_action_and_sums_the_rewards():
    """A step of action_repeat k is k steps of the every-frame env with the same action,
    rewards summed, cut short where an episode ends (goals end some: 'goals' reward)."""
    config = EnvConfig(action_mode='residual', reward='goals', episode_seconds=0.5)
    held = FoosballEnv(dataclasses.replace(config, action_repeat=5))
    frames = FoosballEnv(config)
    rng = np.random.default_rng(3)
    for seed in (11, 12):
        observation, _ = held.reset(seed=seed)
        np.testing.assert_array_equal(observation, frames.reset(seed=seed)[0])
        ended = False
        while not ended:
            action = rng.integers(0, 15, size=4)
            observation, reward, terminated, truncated, info = held.step(action)
            total = 0.0
            for _ in range(5):
                expected, frame_reward, frame_term, frame_trunc, frame_info = frames.step(action)
                total += frame_reward
                if frame_term or frame_trunc:
                    break
            np.testing.assert_array_equal(observation, expected)
            assert (reward, terminated, truncated) == (total, frame_term, frame_trunc)
            assert info['step'] == frame_info['step']
            ended = terminated or truncated
    assert info['step'] == 60  # 0.5 s, truncated within a decision of 5 frames


@pytest.mark.parametrize(('mode', 'intercepts'), [(AutoresetMode.NEXT_STEP, False),
                                                 (AutoresetMode.SAME_STEP, False),
                                                 (AutoresetMode.NEXT_STEP, True)])
def test_vector_env_with_action_repeat_equals_gymnasiums_sync_vector_env(mode, intercepts):
    config = EnvConfig(episode_seconds=0.3, frames=2, action_repeat=4, reward='goals',
                       action_mode='residual', intercepts=intercepts)
    ours = VectorFoosballEnv(3, config, autoreset_mode=mode)
    theirs = SyncVectorEnv([lambda: FoosballEnv(config) for _ in range(3)],
                           autoreset_mode=mode)
    assert data_equivalence(ours.reset(seed=7), theirs.reset(seed=7))
    ours.action_space.seed(5)
    ends = 0
    for _ in range(40):
        actions = ours.action_space.sample()
        mine = ours.step(actions)
        assert data_equivalence(mine, theirs.step(actions), exact=True)
        ends += int((mine[2] | mine[3]).sum())
    assert ends >= 6


def test_make_vec_uses_the_vector_entry_point():
    """gymnasium.make_vec('Foosball-v0') is VectorFoosballEnv with the same defaults, NEXT_STEP
    autoreset, equal bit for bit to Gymnasium's SyncVectorEnv of gymnasium.make."""
    tables = gymnasium.make_vec('Foosball-v0', num_envs=4, vectorization_mode='vector_entry_point',
                                episode_seconds=0.3)
    assert isinstance(tables, VectorFoosballEnv) and tables.num_envs == 4
    assert tables.config == EnvConfig(episode_seconds=0.3, **FOOSBALL_V0_DEFAULTS)
    assert tables.metadata['autoreset_mode'] == AutoresetMode.NEXT_STEP
    also = gymnasium.make_vec('Foosball-v0', num_envs=2)  # the entry point is the default mode
    assert isinstance(also, VectorFoosballEnv)
    same_step = gymnasium.make_vec('Foosball-v0', num_envs=2, autoreset_mode='SameStep')
    assert same_step.autoreset_mode == AutoresetMode.SAME_STEP
    theirs = gymnasium.make_vec('Foosball-v0', num_envs=4, vectorization_mode='sync',
                                episode_seconds=0.3)
    assert data_equivalence(tables.reset(seed=1)[0], theirs.reset(seed=1)[0])
    tables.action_space.seed(2)
    for _ in range(30):
        actions = tables.action_space.sample()
        for got, want in zip(tables.step(actions)[:4], theirs.step(actions)[:4], strict=True):
            np.testing.assert_array_equal(got, want)


def test_the_step_after_an_end_resets_with_reward_zero_and_ignores_the_action():
    """NEXT_STEP, the default: the ending step returns the episode's last observation; the
    next one returns the new episode's first, reward 0, not ended, whatever the action."""
    config = EnvConfig(episode_seconds=0.1)  # 12-step episodes
    first, second = VectorFoosballEnv(2, config), VectorFoosballEnv(2, config)
    assert first.autoreset_mode == AutoresetMode.NEXT_STEP
    first.reset(seed=30)
    second.reset(seed=30)
    single = FoosballEnv(config)
    single.reset(seed=30)
    actions = np.full((2, 4), 7)
    for _ in range(12):
        observations, rewards, terminations, truncations, _ = first.step(actions)
        second.step(actions)
        last, reward, terminated, truncated, _ = single.step(actions[0])
        assert rewards[0] == reward
        if terminated or truncated:
            break
    assert terminations[0] | truncations[0]
    np.testing.assert_array_equal(observations[0], last)  # the last one, not the reset's
    after_first = first.step(np.zeros((2, 4), dtype=np.int64))
    after_second = second.step(np.full((2, 4), 14))
    for after in (after_first, after_second):
        observations, rewards, terminations, truncations, _ = after
        assert rewards[0] == 0.0 and not terminations[0] and not truncations[0]
    np.testing.assert_array_equal(after_first[0][0], after_second[0][0])
    assert not np.array_equal(after_first[0][0], last)  # a new episode


def test_normalize_observation_accepts_the_default_vector_env():
    env = NormalizeObservation(VectorFoosballEnv(4))
    observations, _ = env.reset(seed=0)
    observations, *_ = env.step(env.action_space.sample())
    assert observations.shape == (4, 44)


@pytest.mark.parametrize('maker', ['gymnasium', 'pettingzoo'])
def test_render_rgb_array_draws_the_table(maker):
    if maker == 'gymnasium':
        env = gymnasium.make('Foosball-v0', render_mode='rgb_array')
        env.reset(seed=1)
        env.action_space.seed(1)
        first = env.render()
        for _ in range(30):
            env.step(env.action_space.sample())
    else:
        env = foosball_v0.parallel_env(render_mode='rgb_array')
        env.reset(seed=1)
        for agent in env.agents:
            env.action_space(agent).seed(1)
        first = env.render()
        for _ in range(30):  # a random action may end the point early: stop there
            if not env.agents:
                break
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


def test_supersuits_recipe_to_sb3_ppo_learns_on_the_parallel_env():
    """SuperSuit's documented recipe: pettingzoo_env_to_vec_env_v1, concat_vec_envs_v1(...,
    base_class='stable_baselines3'), PPO; both teams share the policy. PPO must get no
    `seed` (SB3 2.9 calls env.seed, which SuperSuit 3.11's ConcatVecEnv lacks)."""
    import supersuit
    from stable_baselines3 import PPO

    tables = supersuit.pettingzoo_env_to_vec_env_v1(foosball_v0.parallel_env(
        episode_seconds=0.5, action_repeat=8))
    tables = supersuit.concat_vec_envs_v1(tables, 2, num_cpus=0, base_class='stable_baselines3')
    assert tables.num_envs == 4  # 2 tables x 2 teams
    model = PPO('MlpPolicy', tables, n_steps=32, batch_size=64, n_epochs=1, device='cpu')
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    with pytest.raises(AttributeError, match='seed'):  # the incompatibility, should it go
        PPO('MlpPolicy', tables, n_steps=32, batch_size=64, seed=0, device='cpu')
    tables.close()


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
    model = PPO('MlpPolicy', vector, n_steps=128, batch_size=128, n_epochs=2, seed=0,
                device='cpu', verbose=0)
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    env = gymnasium.make('Foosball-v0', episode_seconds=1.0)
    observation, _ = env.reset(seed=100)
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        action, _ = model.predict(observation, deterministic=True)
        assert env.action_space.contains(action)
        observation, _, terminated, truncated, _ = env.step(action)
        steps += 1
    assert 0 < steps <= 15  # 1 s: 120 frames, 8 a step
