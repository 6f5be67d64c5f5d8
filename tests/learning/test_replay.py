"""Experience replay (foosball_learning.replay): the sum tree, prioritized sampling in
proportion to priority (eq. 4.4), priority updates, importance-sampling weights, per-rod
priorities, and frame stacks assembled by index across episode boundaries."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from foosball_learning.envs import EnvConfig, VectorFoosballEnv
from foosball_learning.replay import PrioritizedReplayBuffer, ReplayBuffer, SumTree

FRAME = 44


def filled(buffer: ReplayBuffer, rows: int, ends: dict[int, list[int]] | None = None,
           goals: dict[int, list[int]] | None = None) -> list[np.ndarray]:
    """Add `rows` rows; stream s at row t has frame value 1000 s + t and next frame
    1000 s + t + 0.5; `ends` (row -> streams truncated there), `goals` (terminated)."""
    streams = buffer.streams
    frames = []
    for t in range(rows):
        frame = np.array([[1000 * s + t] * FRAME for s in range(streams)], dtype=np.float32)
        truncated = np.isin(np.arange(streams), (ends or {}).get(t, []))
        terminated = np.isin(np.arange(streams), (goals or {}).get(t, []))
        buffer.add(frame, np.full((streams, 4), t % 7), np.full(streams, float(t)),
                   frame + 0.5, terminated, truncated)
        frames.append(frame)
    return frames


def test_sum_tree_sums_and_finds_by_prefix():
    tree = SumTree(5)
    tree.update(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 0.0]))
    assert tree.root == 10.0
    found = tree.find(np.array([0.0, 0.99, 1.0, 2.9, 3.0, 5.99, 6.0, 9.99]))
    assert found.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    tree.update(np.array([1, 1]), np.array([5.0, 0.5]))  # a repeated index: the last wins
    assert tree.root == 8.5 and tree.leaves(1) == 0.5
    minimum = SumTree(5, np.minimum, np.inf)
    minimum.update(np.arange(3), np.array([4.0, 0.25, 2.0]))
    assert minimum.root == 0.25


def test_sum_tree_never_returns_an_empty_leaf():
    tree = SumTree(8)
    tree.update(np.array([2, 5]), np.array([1.0, 1.0]))
    found = tree.find(np.array([0.0, 0.5, 1.0, 1.9999999, 2.0]))  # 2.0 is past the end
    assert set(found.tolist()) <= {2, 5}


def prioritized(slots: int, alpha: float = 1.0, seed: int = 0) -> PrioritizedReplayBuffer:
    buffer = PrioritizedReplayBuffer(slots, 1, 1, np.random.default_rng(seed), alpha=alpha,
                                     epsilon=0.0)
    filled(buffer, slots)
    return buffer


def frequencies(buffer: PrioritizedReplayBuffer, rod: int, draws: int) -> np.ndarray:
    counts = np.zeros(buffer.capacity)
    for _ in range(draws // 512):
        np.add.at(counts, buffer.sample(rod, 512).indices, 1)
    return counts / counts.sum()


def test_prioritized_replay_samples_in_proportion_to_priority():
    buffer = prioritized(6, alpha=1.0)
    priorities = np.array([1.0, 2.0, 3.0, 4.0, 6.0, 8.0])
    buffer.update_priorities(0, np.arange(6), priorities)  # |TD error| + 0
    expected = priorities / priorities.sum()  # eq. 4.4 with alpha 1
    np.testing.assert_allclose(buffer.probabilities(0, np.arange(6)), expected)
    np.testing.assert_allclose(frequencies(buffer, 0, 200_000), expected, atol=0.005)


def test_alpha_shapes_the_distribution():
    buffer = prioritized(4, alpha=0.5)
    buffer.update_priorities(2, np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]))
    expected = np.array([1.0, 2.0, 3.0, 4.0]) / 10.0  # p^0.5 normalised
    np.testing.assert_allclose(frequencies(buffer, 2, 100_000), expected, atol=0.006)


def test_update_priorities_changes_sampling_and_new_transitions_get_the_max():
    buffer = prioritized(8, alpha=1.0)
    # Fresh transitions all hold the initial max priority: uniform.
    np.testing.assert_allclose(frequencies(buffer, 0, 50_000), np.full(8, 1 / 8), atol=0.01)
    buffer.update_priorities(0, np.arange(8), np.full(8, 0.1))
    buffer.update_priorities(0, np.array([3]), np.array([9.3]))  # 9.3 / (9.3 + 0.7)
    assert frequencies(buffer, 0, 50_000)[3] == pytest.approx(0.93, abs=0.01)
    buffer.update_priorities(0, np.array([3]), np.array([0.1]))
    assert frequencies(buffer, 0, 50_000)[3] == pytest.approx(1 / 8, abs=0.01)
    # The ring wraps onto slot 0: the new transition gets the largest priority seen (9.3).
    filled(buffer, 1)
    assert buffer.probabilities(0, np.array([0]))[0] == pytest.approx(9.3 / (9.3 + 0.7))


def test_each_rod_has_its_own_priorities():
    buffer = prioritized(4, alpha=1.0)
    buffer.update_priorities(1, np.arange(4), np.array([1.0, 1.0, 1.0, 97.0]))
    assert frequencies(buffer, 1, 20_000)[3] == pytest.approx(0.97, abs=0.01)
    for rod in (0, 2, 3):
        np.testing.assert_allclose(buffer.probabilities(rod, np.arange(4)), 0.25)


def test_importance_sampling_weights():
    buffer = prioritized(4, alpha=1.0)
    buffer.update_priorities(0, np.arange(4), np.array([1.0, 2.0, 4.0, 8.0]))
    batch = buffer.sample(0, 4000, beta=0.5)
    # w_i = (N P(i))^-beta / max_j w_j; the largest weight is the smallest priority's, so
    # w_i = (p_min / p_i)^beta = p_i^-0.5 here.
    expected = {0: 1.0, 1: 2 ** -0.5, 2: 0.5, 3: 8 ** -0.5}
    for slot, weight in zip(batch.indices.tolist(), batch.weights.tolist(), strict=True):
        assert weight == pytest.approx(expected[slot], rel=1e-6)
    assert set(batch.indices.tolist()) == {0, 1, 2, 3}
    assert np.all(buffer.sample(0, 64, beta=0.0).weights == 1.0)  # beta 0: no correction
    uniform = ReplayBuffer(8, 2, 1, np.random.default_rng(0))
    filled(uniform, 3)
    batch = uniform.sample(0, 100)
    assert np.all(batch.weights == 1.0) and batch.indices.max() < len(uniform) == 6


def test_frame_stacks_by_index_repeat_the_first_frame_of_an_episode():
    buffer = ReplayBuffer(40, 2, 3, np.random.default_rng(0))
    # Stream 0: an episode of rows 0-3 (truncated at 3), then rows 4-9. Stream 1: a goal at 1.
    filled(buffer, 10, ends={3: [0]}, goals={1: [1]})
    column = {0: lambda t: 1000 * 0 + t, 1: lambda t: 1000 + t}

    def slot(row, stream):
        return row * 2 + stream

    states, next_states = buffer.states(np.array([slot(0, 0), slot(1, 0), slot(3, 0),
                                                  slot(4, 0), slot(6, 0), slot(2, 1)]))
    stacks = states.reshape(6, 3, FRAME)[:, :, 0]
    assert stacks.tolist() == [[0, 0, 0], [0, 0, 1], [1, 2, 3], [4, 4, 4], [4, 5, 6],
                               [column[1](2)] * 3]
    following = next_states.reshape(6, 3, FRAME)[:, :, 0]
    # The next state: the stack shifted by one with the slot's next frame appended, also at
    # an episode's last step (its next frame is the final observation's).
    assert following.tolist() == [[0, 0, 0.5], [0, 1, 1.5], [2, 3, 3.5], [4, 4, 4.5],
                                  [5, 6, 6.5], [1002, 1002, 1002.5]]
    batch = buffer.batch(np.array([slot(1, 1), slot(3, 0)]), rod=2)
    assert batch.terminated.tolist() == [1.0, 0.0]  # a goal; a truncation bootstraps
    assert batch.rewards.tolist() == [1.0, 3.0] and batch.actions.tolist() == [1, 3]


def test_frame_stacks_stop_at_the_oldest_row_held_after_the_ring_wraps():
    buffer = ReplayBuffer(5, 1, 4, np.random.default_rng(0))  # 5 rows, one stream
    filled(buffer, 7)  # rows 0-6 of one long episode; rows 0 and 1 are overwritten
    assert buffer.full and buffer.row == 2  # the oldest row held is t = 2 (ring row 2)
    states, _ = buffer.states(np.array([2, 3, 1]))  # t = 2, 3 and 6 (ring row 1)
    assert states.reshape(3, 4, FRAME)[:, :, 0].tolist() == [
        [2, 2, 2, 2], [2, 2, 2, 3], [3, 4, 5, 6]]


def test_stacks_by_index_equal_the_environments_frame_stacks():
    config = EnvConfig(frames=4, episode_seconds=0.1)  # 12-step episodes: many boundaries
    env = VectorFoosballEnv(3, config, autoreset_mode=AutoresetMode.SAME_STEP)
    buffer = ReplayBuffer(3 * 60, 3, 4, np.random.default_rng(0))
    observations, _ = env.reset(seed=5)
    env.action_space.seed(1)
    expected_states, expected_next = [], []
    for _ in range(40):
        actions = env.action_space.sample()
        following, rewards, terminated, truncated, infos = env.step(actions)
        next_states = following.copy()
        for stream in np.flatnonzero(terminated | truncated):
            next_states[stream] = infos['final_obs'][stream]
        buffer.add(observations[:, -FRAME:], actions, rewards, next_states[:, -FRAME:],
                   terminated, truncated)
        expected_states.append(observations.copy())
        expected_next.append(next_states)
        observations = following
    states, next_states = buffer.states(np.arange(len(buffer)))
    np.testing.assert_array_equal(states, np.concatenate(expected_states))
    np.testing.assert_array_equal(next_states, np.concatenate(expected_next))


def test_state_dict_round_trip_gives_the_same_samples():
    buffer = PrioritizedReplayBuffer(30, 3, 2, np.random.default_rng(3))
    filled(buffer, 12, ends={4: [1]})
    buffer.update_priorities(1, np.array([0, 5, 7]), np.array([3.0, 0.2, 1.0]))
    copy = PrioritizedReplayBuffer(30, 3, 2, np.random.default_rng(3))
    copy.load_state_dict({key: np.array(value) if isinstance(value, np.ndarray) else value
                          for key, value in buffer.state_dict().items()})
    first, second = buffer.sample(1, 16), copy.sample(1, 16)
    np.testing.assert_array_equal(first.indices, second.indices)
    np.testing.assert_array_equal(first.states, second.states)
    np.testing.assert_array_equal(first.weights, second.weights)
    with pytest.raises(ValueError, match='saved replay buffer has rows=10'):
        PrioritizedReplayBuffer(30, 5, 2, np.random.default_rng(0)).load_state_dict(
            buffer.state_dict())
