"""The learning environments (foosball_learning.envs): API conformance, seeding, rewards, the
observation frame and its mirror symmetry, action decoding, frame stacking, and the vector
env's equality with single environments."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test

from foosball_agents.encoding import (
    FRAME_SIZE,
    VELOCITY_SCALE,
    ActionCodec,
    NetworkInput,
    ObservationEncoder,
    decode_action,
    observation_vector,
)
from foosball_agents.handicap import Handicap
from foosball_agents.learned import InterceptInputs
from foosball_agents.registry import make_agent
from foosball_core.table import Team, load_table
from foosball_core.types import Phase, RodTargets
from foosball_learning.envs import (
    EnvConfig,
    FoosballEnv,
    FoosballParallelEnv,
    VectorFoosballEnv,
    make_async_vector_env,
    make_sync_vector_env,
    opponent_seed,
)
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics

TABLE = load_table()
LENGTH, WIDTH = TABLE.field.length, TABLE.field.width
TRAVEL = TABLE.slide_travel
HOLD_BLOCK = np.array([7, 7, 7, 7])  # relative: 3 * stay + BLOCK on every rod
PRESETS = TABLE.spin_presets


def no_warnings(check, *args, **kwargs) -> None:
    """Run an API checker and fail on any warning it raises."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check(*args, **kwargs)
    messages = [str(w.message) for w in caught]
    assert not messages, messages


def raw_step_ball(game: Game) -> tuple[float, float, float, float]:
    """Step only the physics of a game (no rules): where the ball goes in this step."""
    return TablePhysics.step(game.physics)


def distance_reward(ball_x: float, ball_y: float, team: Team) -> float:
    """Eq. 4.5 by hand, in the team frame, negated (a reward to maximise)."""
    if team == Team.AWAY:
        ball_x, ball_y = 1.2 - ball_x, 0.68 - ball_y
    return -math.sqrt((ball_x - 1.2) ** 2 + (ball_y - 0.34) ** 2)


# --- API conformance ----------------------------------------------------------------------


@pytest.mark.parametrize('reward', ['distance', 'goals'])
@pytest.mark.parametrize('mode', ['relative', 'absolute', 'residual'])
def test_check_env_passes(mode, reward):
    no_warnings(check_env, FoosballEnv(EnvConfig(action_mode=mode, reward=reward)),
                skip_render_check=True)


def test_check_env_passes_for_an_away_learner_with_stacked_frames_and_handicap():
    config = EnvConfig(team='away', frames=4, handicap_frames=3, opponent='ib')
    no_warnings(check_env, FoosballEnv(config), skip_render_check=True)


def test_parallel_api_test_passes():
    no_warnings(parallel_api_test, FoosballParallelEnv(), num_cycles=1000)


def test_parallel_api_test_passes_with_absolute_actions_and_short_episodes():
    config = EnvConfig(action_mode='absolute', reward='goals', episode_seconds=0.5, frames=2)
    no_warnings(parallel_api_test, FoosballParallelEnv(config), num_cycles=200)


def test_spaces():
    relative = FoosballEnv()
    assert relative.action_space.nvec.tolist() == [15, 15, 15, 15]
    assert relative.observation_space.shape == (FRAME_SIZE,) == (44,)
    assert relative.observation_space.dtype == np.float32
    absolute = FoosballEnv(EnvConfig(action_mode='absolute', frames=3))
    positions = [2 * math.ceil(t / 0.01 - 1e-9) + 1 for t in TRAVEL]
    assert positions == [67, 43, 19, 27]
    assert absolute.action_space.nvec.tolist() == [3 * p for p in positions]
    assert absolute.observation_space.shape == (3 * 44,)
    parallel = FoosballParallelEnv()
    assert parallel.possible_agents == ['home', 'away']
    for agent in parallel.possible_agents:
        assert parallel.action_space(agent) == relative.action_space
        assert parallel.observation_space(agent) == relative.observation_space


def test_config_validation():
    for bad in (dict(team='left'), dict(opponent='dqn9'), dict(action_mode='polar'),
                dict(reward='speed'), dict(frames=0), dict(handicap_frames=-1),
                dict(episode_seconds=0)):
        with pytest.raises(ValueError):
            EnvConfig(**bad)
    assert EnvConfig().episode_seconds == 30.0  # thesis Table 4.1: max episode length 30 s
    assert EnvConfig().opponent == 'sb' and EnvConfig(team='away').learner == Team.AWAY
    with pytest.raises(ValueError, match='unknown reset options'):
        FoosballEnv().reset(seed=0, options={'handicap': 3})


# --- seeding ------------------------------------------------------------------------------


def rollout(env, seed: int, actions) -> tuple[list, list]:
    observation, _ = env.reset(seed=seed)
    observations, rewards = [observation], []
    for action in actions:
        observation, reward, terminated, truncated, _ = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            observations.append(env.reset()[0])
    return observations, rewards


def random_actions(space, count: int, seed: int = 0) -> list:
    space.seed(seed)
    return [space.sample() for _ in range(count)]


def test_same_seed_and_actions_give_the_same_trajectory():
    config = EnvConfig(episode_seconds=1.0)  # several episodes, seedless resets included
    actions = random_actions(FoosballEnv(config).action_space, 400)
    first = rollout(FoosballEnv(config), 7, actions)
    second = rollout(FoosballEnv(config), 7, actions)
    assert len(first[0]) == len(second[0]) > len(actions) + 1
    for a, b in zip(first[0], second[0], strict=True):
        assert a.tobytes() == b.tobytes()
    assert first[1] == second[1]


def test_different_seeds_differ():
    env = FoosballEnv()
    first, _ = env.reset(seed=1)
    second, _ = env.reset(seed=2)
    assert not np.array_equal(first, second)  # the kickoff direction
    actions = random_actions(env.action_space, 50)
    assert rollout(env, 1, actions)[1] != rollout(env, 2, actions)[1]


def test_reset_after_play_equals_a_fresh_env():
    actions = random_actions(FoosballEnv().action_space, 200)
    played = FoosballEnv()
    rollout(played, 3, actions)  # history that must not leak into the next episode
    assert rollout(played, 11, actions)[1] == rollout(FoosballEnv(), 11, actions)[1]


def test_game_and_opponent_are_seeded_from_the_reset_seed():
    env = FoosballEnv(EnvConfig(opponent='rs'))
    env.reset(seed=42)
    assert env.game.seed == 42
    assert env.opponent.rng.bit_generator.state == np.random.default_rng(
        opponent_seed(42)).bit_generator.state
    assert opponent_seed(42) != 42 and opponent_seed(42) == opponent_seed(42)
    env.reset()  # no seed: drawn from the env's own generator, not 42 again
    assert env.game.seed != 42


# --- episodes and rewards -----------------------------------------------------------------


def place_ball(env, x: float, y: float, vx: float, vy: float) -> None:
    env.game.physics.set_ball(x, y, vx, vy)


# (learner, ball x, ball vx, goal scored by): a ball 1 cm from a goal line at 4 m/s crosses
# it within one step.
GOAL_CASES = [
    (Team.HOME, 1.19, 4.0, Team.HOME),
    (Team.HOME, 0.01, -4.0, Team.AWAY),
    (Team.AWAY, 0.01, -4.0, Team.AWAY),
    (Team.AWAY, 1.19, 4.0, Team.HOME),
]


@pytest.mark.parametrize(('learner', 'ball_x', 'ball_vx', 'scorer'), GOAL_CASES)
def test_rewards_on_a_goal_step(learner, ball_x, ball_vx, scorer):
    config = EnvConfig(team=learner.label, reward='distance')
    env, clone = FoosballEnv(config), FoosballEnv(config)
    for each in (env, clone):
        each.reset(seed=5)
        place_ball(each, ball_x, 0.34, ball_vx, 0.0)
    # By hand on the clone: the opponent (SB) answers the same state, the learner holds,
    # and the physics carries the ball past the line.
    opponent = learner.opponent
    clone.game.set_targets(opponent, make_agent('sb', TABLE).act(clone.game.observe(opponent)))
    x, y, _, _ = raw_step_ball(clone.game)
    assert x > LENGTH + TABLE.ball.radius or x < -TABLE.ball.radius

    observation, reward, terminated, truncated, info = env.step(HOLD_BLOCK)
    assert terminated and not truncated
    assert info['scorer'] == int(scorer) and info['phase'] == Phase.GOAL
    assert info['score'][scorer] == 1 and info['score'][scorer.opponent] == 0
    assert reward == pytest.approx(distance_reward(x, y, learner), rel=1e-12)
    if scorer == learner:  # the ball is in the goal: just past the line, in the mouth
        assert -0.06 < reward < -TABLE.ball.radius
    else:
        assert reward < -1.2
    np.testing.assert_allclose(observation[:2], 0.0, atol=1e-12)  # the next kickoff

    goals = FoosballEnv(EnvConfig(team=learner.label, reward='goals'))
    goals.reset(seed=5)
    place_ball(goals, ball_x, 0.34, ball_vx, 0.0)
    _, reward, terminated, _, _ = goals.step(HOLD_BLOCK)
    assert terminated and reward == (1.0 if scorer == learner else -1.0)


@pytest.mark.parametrize('learner', [Team.HOME, Team.AWAY])
def test_rewards_on_non_goal_steps(learner):
    env = FoosballEnv(EnvConfig(team=learner.label, reward='distance'))
    goals = FoosballEnv(EnvConfig(team=learner.label, reward='goals'))
    env.reset(seed=9)
    goals.reset(seed=9)
    checked = 0
    for action in random_actions(env.action_space, 200, seed=1):
        _, reward, terminated, truncated, info = env.step(action)
        _, goal_reward, goal_terminated, *_ = goals.step(action)
        assert goal_terminated == terminated == (info['scorer'] != -1)
        if terminated or truncated:  # a goal: its own test; carry on from a new kickoff
            env.reset(seed=checked)
            goals.reset(seed=checked)
            continue
        assert goal_reward == 0.0
        if info['phase'] == Phase.PLAYING:  # not a stall reset: the ball stayed put
            x, y, _, _ = env.game.physics.ball_state()
            assert reward == pytest.approx(distance_reward(x, y, learner), rel=1e-12)
            checked += 1
    assert checked >= 150


def test_episode_truncates_at_episode_seconds():
    env = FoosballEnv(EnvConfig(episode_seconds=0.5))
    env.reset(seed=0)
    for step in range(1, 61):
        _, _, terminated, truncated, info = env.step(HOLD_BLOCK)
        assert not terminated, 'this seed scores no goal in 0.5 s'
        assert truncated == (step == 60)
    assert info['step'] == 60 and env.game.elapsed == pytest.approx(0.5)


def test_default_episode_is_30_seconds():
    env = FoosballEnv()
    env.reset(seed=0)
    assert env._match.max_steps == 30 * 120


def test_opponent_handicap():
    env = FoosballEnv(EnvConfig(handicap_frames=36))
    env.reset(seed=0)
    assert isinstance(env.opponent, Handicap) and env.opponent.frames == 36
    env.reset(seed=0, options={'handicap_frames': 7})
    assert env.opponent.frames == 7
    env.set_handicap(0)
    env.reset(seed=0)
    assert not isinstance(env.opponent, Handicap)


def test_parallel_rewards_per_team():
    hold = {'home': HOLD_BLOCK, 'away': HOLD_BLOCK}
    env, distance, clone = (FoosballParallelEnv(EnvConfig(reward=reward))
                            for reward in ('goals', 'distance', 'distance'))
    for each in (env, distance, clone):
        each.reset(seed=4)
        place_ball(each, 1.19, 0.34, 4.0, 0.0)
    _, rewards, terminations, truncations, infos = env.step(hold)
    assert rewards == {'home': 1.0, 'away': -1.0}
    assert terminations == {'home': True, 'away': True}
    assert truncations == {'home': False, 'away': False}
    assert infos['home']['scorer'] == infos['away']['scorer'] == Team.HOME
    assert env.agents == []
    x, y, _, _ = raw_step_ball(clone.game)  # both hold: nothing else to apply
    _, rewards, *_ = distance.step(hold)
    assert rewards['home'] == pytest.approx(distance_reward(x, y, Team.HOME), rel=1e-12)
    assert rewards['away'] == pytest.approx(distance_reward(x, y, Team.AWAY), rel=1e-12)
    assert rewards['home'] > -0.06 and rewards['away'] < -1.2


# --- observation --------------------------------------------------------------------------


def set_state(game: Game, ball, joints: dict, targets: dict) -> None:
    game.physics.set_ball(*ball)
    for team in Team:
        slide, spin = joints[team]
        game.physics.set_joints(team, slide, spin)
        game.set_targets(team, RodTargets(*targets[team]))


def random_state(rng):
    ball = (rng.uniform(0.02, 1.18), rng.uniform(0.02, 0.66), rng.normal(0, 2), rng.normal(0, 2))
    joints = {team: (rng.uniform(-TRAVEL, TRAVEL), rng.uniform(-1.6, 1.6)) for team in Team}
    targets = {team: (rng.uniform(-TRAVEL, TRAVEL), rng.choice(PRESETS.as_array(), 4))
               for team in Team}
    return ball, joints, targets


def test_mirror_away_learner_sees_what_home_sees_in_the_mirrored_state():
    rng = np.random.default_rng(0)
    for _ in range(20):
        ball, joints, targets = random_state(rng)
        x, y, vx, vy = ball
        original, mirrored = Game(TABLE, 0), Game(TABLE, 0)
        set_state(original, ball, joints, targets)
        swapped = {Team.HOME: joints[Team.AWAY], Team.AWAY: joints[Team.HOME]}
        swapped_targets = {Team.HOME: targets[Team.AWAY], Team.AWAY: targets[Team.HOME]}
        set_state(mirrored, (LENGTH - x, WIDTH - y, -vx, -vy), swapped, swapped_targets)
        home_view = observation_vector(original.observe(Team.HOME))
        away_view = observation_vector(mirrored.observe(Team.AWAY))
        np.testing.assert_array_equal(home_view, away_view)
        assert not np.array_equal(home_view, observation_vector(mirrored.observe(Team.HOME)))


def test_frame_layout_and_scales_at_kickoff():
    env = FoosballEnv()
    observation, _ = env.reset(seed=3)
    ball_vx = env.game.physics.ball_state()[2]
    assert observation[0] == observation[1] == 0.0  # the centre
    assert math.hypot(observation[2], observation[3]) == pytest.approx(
        TABLE.rules.kickoff_speed / VELOCITY_SCALE, rel=1e-6)
    assert observation[2] == pytest.approx(ball_vx / VELOCITY_SCALE, rel=1e-6)
    rods = observation[4:].reshape(8, 5)
    own_x = (TABLE.rod_x_own - 0.6) / 0.6
    opponent_x = (TABLE.rod_x_opponent - 0.6) / 0.6
    np.testing.assert_allclose(rods[:, 3], np.concatenate([own_x, opponent_x]), rtol=1e-6)
    np.testing.assert_array_equal(np.delete(rods, 3, axis=1), 0.0)  # centred, BLOCK


def test_opponent_rods_are_in_the_learner_frame():
    """The opponent's vertical offset is its rod's y offset in the learner's frame and its
    angle is positive with the feet towards the learner's attack direction."""
    for learner in Team:
        game = Game(TABLE, 0)
        opponent = learner.opponent
        slide = np.array([0.2, -0.1, 0.05, 0.1])
        spin = np.full(4, PRESETS.shoot)
        game.physics.set_joints(opponent, slide, spin)
        rods = observation_vector(game.observe(learner))[4:].reshape(8, 5)[4:]
        for rod in range(4):
            feet = game.physics.foot_positions(opponent, rod)
            centre_x, centre_y = feet[:, 0].mean(), feet[:, 1].mean()
            # The footprint centre in the learner's frame.
            fx, fy = ((centre_x, centre_y) if learner == Team.HOME
                      else (LENGTH - centre_x, WIDTH - centre_y))
            rod_x = rods[rod, 3] * 0.6 + 0.6
            assert rods[rod, 4] * TRAVEL[rod] == pytest.approx(fy - WIDTH / 2, abs=1e-6)
            assert rods[rod, 0] == rods[rod, 4]  # its "target" is its position
            assert np.sign(rods[rod, 2]) == np.sign(fx - rod_x) == -1  # towards us
            assert rods[rod, 2] == rods[rod, 1] == pytest.approx(-0.5 / (math.pi / 2))


@pytest.mark.parametrize('team', ['home', 'away'])
def test_env_observation_is_observation_vector_of_the_live_observation(team):
    env = FoosballEnv(EnvConfig(team=team))
    env.reset(seed=2)
    for action in random_actions(env.action_space, 60):
        observation, *_ = env.step(action)
        live = env.game.observe(env.team)
        np.testing.assert_array_equal(observation, observation_vector(live))
        np.testing.assert_array_equal(observation,
                                      observation_vector(live, live.targets, table=TABLE))


def test_own_targets_are_clamped_to_the_travel():
    game = Game(TABLE, 0)
    game.set_targets(Team.HOME, RodTargets(np.array([1.0, -1.0, 0.5, 0.0]), np.zeros(4)))
    rods = observation_vector(game.observe(Team.HOME))[4:].reshape(8, 5)
    np.testing.assert_array_equal(rods[:4, 0], [1.0, -1.0, 1.0, 0.0])


def test_multi_frame_stacking():
    env = FoosballEnv(EnvConfig(frames=3, team='away'))
    observation, _ = env.reset(seed=6)
    assert observation.shape == (3 * 44,)
    first = observation_vector(env.game.observe(Team.AWAY))
    np.testing.assert_array_equal(observation.reshape(3, 44), np.tile(first, (3, 1)))
    frames = [first]
    for step, action in enumerate(random_actions(env.action_space, 5)):
        observation, *_ = env.step(action)
        frames.append(observation_vector(env.game.observe(Team.AWAY)))
        expected = [frames[max(0, step + 1 - k)] for k in (2, 1, 0)]  # oldest first
        np.testing.assert_array_equal(observation.reshape(3, 44), np.stack(expected))
    assert not np.array_equal(frames[-1], frames[-2])


def test_network_input_restarts_at_a_new_game_and_after_a_goal():
    """The learned agent's and DAgger's input of live observations is the env's observation,
    across a reset too (the step goes back: a new game); a changed score restarts it."""
    env = FoosballEnv(EnvConfig(frames=3))
    encoder = ObservationEncoder(TABLE)
    inputs = NetworkInput(encoder, 3)
    for seed in (0, 1):
        observation, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(inputs(env.game.observe(Team.HOME)), observation)
        for action in random_actions(env.action_space, 4):
            observation, *_ = env.step(action)
            np.testing.assert_array_equal(inputs(env.game.observe(Team.HOME)), observation)
    live = env.game.observe(Team.HOME)
    scored = dataclasses.replace(live, step=live.step + 1, own_score=live.own_score + 1)
    np.testing.assert_array_equal(inputs(scored).reshape(3, FRAME_SIZE),
                                  np.tile(encoder.from_observation(scored), (3, 1)))


# --- actions ------------------------------------------------------------------------------


def test_relative_actions_step_stay_and_clamp():
    fast = TABLE.limits.slide_speed / TABLE.physics.rate
    start = RodTargets(np.array([0.0, TRAVEL[1] - 0.005, -TRAVEL[2] + 0.002, 0.05]),
                       np.zeros(4))
    # goalkeeper fast up + AVOID, defense fast up (clamped) + BLOCK, midfield slow down
    # (clamped) + SHOOT, attack stay + SHOOT
    targets = decode_action([0, 1, 11, 8], start)
    np.testing.assert_allclose(targets.slide,
                               [fast, TRAVEL[1], -TRAVEL[2], 0.05], rtol=1e-12)
    np.testing.assert_array_equal(targets.spin,
                                  [PRESETS.avoid, PRESETS.block, PRESETS.shoot, PRESETS.shoot])
    slow = decode_action([3, 9, 12, 6], start)  # slow up, slow down, fast down, stay
    np.testing.assert_allclose(
        slow.slide, [fast / 5, TRAVEL[1] - 0.005 - fast / 5, -TRAVEL[2], 0.05], rtol=1e-12)
    for move in range(5):
        for spin in range(3):
            decoded = decode_action([3 * move + spin] * 4, start)
            assert decoded.spin[0] == PRESETS.as_array()[spin]
            assert (np.abs(decoded.slide) <= TRAVEL).all()
    far = RodTargets(np.array([5.0, -5.0, 5.0, -5.0]), np.zeros(4))  # e.g. SB's requests
    np.testing.assert_array_equal(decode_action(HOLD_BLOCK, far).slide, TRAVEL * [1, -1, 1, -1])


def test_residual_actions_offset_interpolated_blocks_slide():
    """'residual': choice 3 * offset + spin puts the slide at IB's target for the state the
    learner sees, offset by (+1, +1/2, 0, -1/2, -1) foot widths and clamped to the travel;
    the env decodes against IB's targets, not the current ones."""
    width = TABLE.player.width
    blocker = make_agent('ib', TABLE)
    env = FoosballEnv(EnvConfig(action_mode='residual', opponent='ib'))
    env.reset(seed=8)
    for step in range(60):
        offsets = np.array([step % 5, (step + 1) % 5, (step + 2) % 5, (step + 3) % 5])
        spins = np.array([step % 3, (step + 1) % 3, (step + 2) % 3, step % 3])
        match = env.unwrapped._match
        wanted = blocker.act(match.game.observe(Team.HOME))
        env.step(3 * offsets + spins)
        targets = match.game.targets[Team.HOME]
        expected = np.clip(wanted.slide + np.array([1, 0.5, 0, -0.5, -1])[offsets] * width,
                           -TRAVEL, TRAVEL)
        np.testing.assert_allclose(targets.slide, expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(targets.spin, PRESETS.as_array()[spins])
    far = RodTargets(np.array([5.0, -5.0, 5.0, -5.0]), np.zeros(4))  # IB may ask beyond
    np.testing.assert_array_equal(decode_action([6, 6, 6, 6], far, 'residual').slide,
                                  TRAVEL * [1, -1, 1, -1])
    codec = ActionCodec(TABLE, 'residual')
    assert codec.needs_blocker and not ActionCodec(TABLE, 'relative').needs_blocker
    half_up = codec.encode(np.full(4, width / 2), np.zeros(4), np.zeros(4))
    np.testing.assert_array_equal(half_up, [3 * 1 + 1] * 4)  # +1/2 foot, BLOCK


def test_absolute_actions_cover_the_travel_at_one_centimetre():
    decoder = ActionCodec(TABLE, 'absolute')
    anything = RodTargets(np.full(4, 0.1), np.zeros(4))
    for rod in range(4):
        positions = decoder.slide_values(rod)[::3]
        assert positions[0] == -TRAVEL[rod] and positions[-1] == TRAVEL[rod]
        assert 0.0 in positions
        np.testing.assert_allclose(np.diff(positions)[1:-1], 0.01, rtol=1e-9)
        assert (np.diff(positions) <= 0.01 + 1e-12).all()
        count = decoder.nvec[rod]
        for choice in (0, count // 2, count - 1):
            action = np.zeros(4, dtype=np.int64)
            action[rod] = choice
            targets = decode_action(action, anything, 'absolute')
            assert targets.slide[rod] == positions[choice // 3]
            assert targets.spin[rod] == PRESETS.as_array()[choice % 3]
    centre = decode_action(decoder.nvec // 2, anything, 'absolute')  # 3 * odd choices
    np.testing.assert_array_equal(centre.slide, 0.0)
    np.testing.assert_array_equal(centre.spin, PRESETS.block)


def test_out_of_range_actions_are_rejected():
    hold = RodTargets.hold()
    for bad in ([15, 0, 0, 0], [-1, 0, 0, 0], [0, 0, 0]):
        with pytest.raises(ValueError):
            decode_action(bad, hold)
    with pytest.raises(ValueError):
        decode_action([0, 0, 57, 0], hold, 'absolute')  # midfield has 57 choices
    decode_action([200, 128, 56, 80], hold, 'absolute')
    env = FoosballEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([0, 0, 0, 15]))


# --- vector env ---------------------------------------------------------------------------


@pytest.mark.parametrize('intercepts', [False, True])
def test_vector_env_equals_single_envs(intercepts):
    # 30-step episodes: autoresets
    config = EnvConfig(episode_seconds=0.25, frames=2, intercepts=intercepts)
    count, seed, steps = 3, 20, 100
    vector = VectorFoosballEnv(count, config, autoreset_mode=AutoresetMode.SAME_STEP)
    singles = [FoosballEnv(config) for _ in range(count)]
    assert vector.single_observation_space == singles[0].observation_space
    observations, infos = vector.reset(seed=seed)
    for index, env in enumerate(singles):
        single, info = env.reset(seed=seed + index)
        np.testing.assert_array_equal(observations[index], single)
        assert infos['step'][index] == info['step'] == 0
    vector.action_space.seed(0)
    ended = 0
    for _ in range(steps):
        actions = vector.action_space.sample()
        observations, rewards, terminations, truncations, infos = vector.step(actions)
        for index, env in enumerate(singles):
            single, reward, terminated, truncated, info = env.step(actions[index])
            assert rewards[index] == reward
            assert (terminations[index], truncations[index]) == (terminated, truncated)
            if terminated or truncated:
                ended += 1
                assert infos['_final_obs'][index]
                np.testing.assert_array_equal(infos['final_obs'][index], single)
                assert infos['final_info']['step'][index] == info['step']
                single, info = env.reset()
            elif 'final_obs' in infos:
                assert not infos['_final_obs'][index]
            np.testing.assert_array_equal(observations[index], single)
            np.testing.assert_array_equal(infos['score'][index], info['score'])
    assert ended >= 2 * count


@pytest.mark.parametrize('mode', [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_equals_gymnasiums_sync_vector_env(mode):
    config = EnvConfig(episode_seconds=0.2, reward='goals', action_mode='absolute')
    ours = VectorFoosballEnv(4, config, autoreset_mode=mode)
    theirs = make_sync_vector_env(4, config, autoreset_mode=mode)
    assert data_equivalence(ours.reset(seed=[5, 6, 7, 8]), theirs.reset(seed=[5, 6, 7, 8]))
    ours.action_space.seed(1)
    for _ in range(80):
        actions = ours.action_space.sample()
        assert data_equivalence(ours.step(actions), theirs.step(actions), exact=True)
    assert ours.metadata['autoreset_mode'] == theirs.metadata['autoreset_mode']


def test_vector_env_rejects_bad_batches():
    vector = VectorFoosballEnv(2)
    vector.reset(seed=0)
    with pytest.raises(ValueError):
        vector.step(np.zeros((3, 4), dtype=np.int64))
    with pytest.raises(ValueError):
        vector.reset(seed=[1, 2, 3])


def test_async_vector_env_equals_the_sync_one():
    config = EnvConfig(episode_seconds=0.2)
    processes, loop = make_async_vector_env(2, config), make_sync_vector_env(2, config)
    try:
        assert data_equivalence(processes.reset(seed=3), loop.reset(seed=3))
        processes.action_space.seed(0)
        for _ in range(50):
            actions = processes.action_space.sample()
            assert data_equivalence(processes.step(actions), loop.step(actions), exact=True)
    finally:
        processes.close()


# --- the default reward teaches the game ---------------------------------------------------

HOLD_AVOID = np.array([6, 6, 6, 6])  # relative: 3 * stay + AVOID on every rod


def episode_return(reward: str, ball: tuple[float, float, float, float] | None,
                   action: np.ndarray, seconds: float = 1.0) -> tuple[float, dict, bool]:
    """The learner's (home) return from seed 3's kickoff, the ball put at `ball` first, the
    learner holding `action`, against a late (handicapped) SB; (return, last info, goal)."""
    env = FoosballEnv(EnvConfig(reward=reward, episode_seconds=seconds, handicap_frames=60))
    env.reset(seed=3)
    if ball is not None:
        env.game.physics.set_ball(*ball)
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        _, reward_value, terminated, truncated, info = env.step(action)
        total += reward_value
    return total, info, terminated


def test_the_default_reward_ranks_conceding_below_defending_below_scoring():
    width = TABLE.field.width
    aside = width / 2 + 0.06  # in the goal mouth, past the goalkeepers standing at the centre
    concede = (0.12, aside, -3.0, 0.0)
    score = (TABLE.field.length - 0.12, aside, 3.0, 0.0)
    returns = {}
    for reward in ('shaped', 'distance'):
        conceded, info, goal = episode_return(reward, concede, HOLD_AVOID)
        assert goal and info['scorer'] == Team.AWAY
        defended, info, goal = episode_return(reward, (0.3, width / 2, 0.0, 0.0), HOLD_BLOCK)
        assert not goal and info['step'] == 120  # the time limit, no goal
        scored, info, goal = episode_return(reward, score, HOLD_AVOID)
        assert goal and info['scorer'] == Team.HOME
        returns[reward] = (conceded, defended, scored)
    conceded, defended, scored = returns['shaped']
    assert conceded < defended < scored, returns['shaped']
    # What the default was before: the thesis' distance pays for conceding at once.
    conceded, defended, _ = returns['distance']
    assert conceded > defended, returns['distance']


@pytest.mark.parametrize('seconds', [0.25, 2.0])
def test_the_shaping_sums_to_the_potential_difference_whatever_the_length(seconds):
    """Random play: return - goal rewards == phi(last) - phi(kickoff), phi(goal) = 0."""
    from foosball_learning.envs import SHAPING_SCALE

    env = FoosballEnv(EnvConfig(episode_seconds=seconds))
    length = TABLE.field.length
    goal_x, goal_y = length, TABLE.field.width / 2

    def phi() -> float:
        x, y, _, _ = env.game.physics.ball_state()
        return -SHAPING_SCALE * math.hypot(x - goal_x, y - goal_y) / length

    episodes = 0
    for seed, action in enumerate(random_actions(env.action_space, 6, seed=5)):
        env.reset(seed=seed)
        start, total, goals = phi(), 0.0, 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            _, reward, terminated, truncated, info = env.step(action)
            total += reward
        if terminated:
            goals = 1.0 if info['scorer'] == Team.HOME else -1.0
        end = 0.0 if terminated else phi()
        assert total - goals == pytest.approx(end - start, abs=1e-9)
        assert abs(total - goals) < 1.0  # no shaping outweighs a goal
        episodes += 1
    assert episodes == 6


@pytest.mark.parametrize('team', ['home', 'away'])
def test_intercepts_are_interpolated_blocks_targets_after_the_frames(team):
    """EnvConfig.intercepts: the observation is the frame stack, then IB's targets for the
    state the learner sees (InterceptInputs), inside the observation space."""
    env = FoosballEnv(EnvConfig(team=team, frames=2, intercepts=True, action_repeat=3,
                                action_mode='residual', episode_seconds=1.0))
    plain = FoosballEnv(EnvConfig(team=team, frames=2, action_repeat=3,
                                  action_mode='residual', episode_seconds=1.0))
    intercepts = InterceptInputs(env.table)
    assert env.observation_space.shape == (2 * 44 + 8,)
    observation, _ = env.reset(seed=3)
    expected, _ = plain.reset(seed=3)
    env.action_space.seed(1)
    for _ in range(20):
        np.testing.assert_array_equal(observation[:88], expected)
        np.testing.assert_array_equal(observation[88:],
                                      intercepts(env.game.observe(env.team)))
        assert env.observation_space.contains(observation)
        action = env.action_space.sample()
        observation, _, terminated, truncated, _ = env.step(action)
        expected, *_ = plain.step(action)
        if terminated or truncated:
            break
    assert np.abs(observation[88:]).max() > 0  # not an empty slot
