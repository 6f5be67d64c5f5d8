"""Experience replay for the thesis DQN (4.1.14): uniform and prioritized (eq. 4.4, [20]).

Storage. Transitions arrive one row per vector step, one column per stream (a learner's
side of one table), so the previous step of a stream is the row above. Each slot keeps
only single 44-value frames, the newest frame of the state and of the next state, the four
rods' choices, the reward, whether a goal ended the episode, and the slot's step within its
episode. Stacks of F frames are assembled by index when sampled, the first frame of an
episode repeated as encoding.FrameStack.reset does: a million 120-frame states would take
21 GB, a million single frames 0.35 GB. The next state is the state shifted by one frame
with the stored next frame appended (FrameStack.push), which also holds for the last step
of an episode, whose next frame is the final observation of the ended episode.

Priorities. Each of the four rod networks has its own priorities over the shared slots (the
thesis: "each of the four networks has its own replay buffer ... taken from the same
games"). Rod r samples slot i with

    P(i) = p_i^alpha / sum_k p_k^alpha                                      (eq. 4.4)

from a sum tree; a new transition gets the largest priority seen so far, a sampled one
|TD error| + epsilon. Importance-sampling weights w_i = (N P(i))^-beta / max_j w_j correct
the bias, normalised by the largest weight in the whole buffer (the smallest priority,
kept in a min tree), so that they only ever scale an update down.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from foosball_agents.encoding import FRAME_SIZE
from foosball_core.table import ROD_COUNT

__all__ = ['PrioritizedReplayBuffer', 'ReplayBatch', 'ReplayBuffer', 'SumTree']


class SumTree:
    """A complete binary tree over `capacity` leaves whose inner nodes hold the sum (or, with
    `operation=np.minimum`, the minimum) of their children; vectorised updates and prefix
    searches of whole batches."""

    def __init__(self, capacity: int, operation=np.add, empty: float = 0.0) -> None:
        if capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {capacity}')
        self.capacity = capacity
        self.depth = max(1, int(np.ceil(np.log2(capacity))))
        self.size = 1 << self.depth  # leaves: tree[size:size + capacity]
        self.operation, self.empty = operation, empty
        self.tree = np.full(2 * self.size, empty, dtype=np.float64)

    @property
    def root(self) -> float:
        """The sum (minimum) over all leaves."""
        return float(self.tree[1])

    def leaves(self, indices: np.ndarray | slice = slice(None)) -> np.ndarray:
        return self.tree[self.size:self.size + self.capacity][indices]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves (the last value wins for a repeated index) and refresh their ancestors."""
        nodes = np.asarray(indices, dtype=np.int64) + self.size
        self.tree[nodes] = values
        tree, operation = self.tree, self.operation
        for _ in range(self.depth):
            nodes = np.unique(nodes >> 1)
            tree[nodes] = operation(tree[2 * nodes], tree[2 * nodes + 1])

    def find(self, values: np.ndarray) -> np.ndarray:
        """Sum trees only: for each value in [0, root), the leaf whose prefix-sum interval
        holds it (a leaf of value 0 is never returned while the tree has positive ones)."""
        tree = self.tree
        values = np.asarray(values, dtype=np.float64).copy()
        nodes = np.ones(len(values), dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * nodes
            left_sum = tree[left]
            right = (values >= left_sum) & (tree[left + 1] > 0.0)
            values -= np.where(right, left_sum, 0.0)
            nodes = left + right
        return np.minimum(nodes - self.size, self.capacity - 1)


@dataclass
class ReplayBatch:
    """One rod's minibatch: flat stacked states (B, F * 44), that rod's choices, rewards,
    next states, whether a goal ended the episode (no bootstrapping), and IS weights."""

    indices: np.ndarray  # (B,) int64 slots, for update_priorities
    states: np.ndarray  # (B, F * 44) float32
    actions: np.ndarray  # (B,) int64
    rewards: np.ndarray  # (B,) float32
    next_states: np.ndarray  # (B, F * 44) float32
    terminated: np.ndarray  # (B,) float32, 1.0 where a goal ended the episode
    weights: np.ndarray  # (B,) float32 importance-sampling weights (all 1 when uniform)


class ReplayBuffer:
    """Uniform experience replay over a ring of rows x streams slots (module docstring).

    capacity is rounded down to a whole number of rows. `add` takes one vector step of all
    streams; a stream's episode ends with a terminated or truncated step, and its next row
    starts a new episode. `start_episodes()` marks every stream as starting afresh (the
    environments were reset, e.g. after a resume).
    """

    prioritized = False

    def __init__(self, capacity: int, streams: int, frames: int, rng: np.random.Generator,
                 rods: int = ROD_COUNT, frame_size: int = FRAME_SIZE) -> None:
        if streams < 1 or frames < 1:
            raise ValueError('streams and frames must be >= 1')
        self.rows = capacity // streams
        if self.rows < 2:
            raise ValueError(f'capacity {capacity} holds fewer than two rows of {streams} '
                             'streams')
        self.streams, self.frames, self.rods = streams, frames, rods
        self.capacity = self.rows * streams
        self.rng = rng
        shape = (self.rows, streams)
        self.frame = np.zeros((*shape, frame_size), dtype=np.float32)
        self.next_frame = np.zeros((*shape, frame_size), dtype=np.float32)
        self.action = np.zeros((*shape, rods), dtype=np.int16)
        self.reward = np.zeros(shape, dtype=np.float32)
        self.terminated = np.zeros(shape, dtype=np.bool_)
        self.episode_step = np.zeros(shape, dtype=np.int32)
        self.row = 0  # the next row written
        self.filled_rows = 0
        self._episode_step = np.zeros(streams, dtype=np.int32)  # per stream, the next row's

    def __len__(self) -> int:
        """Transitions held."""
        return self.filled_rows * self.streams

    @property
    def full(self) -> bool:
        return self.filled_rows == self.rows

    def start_episodes(self) -> None:
        self._episode_step[:] = 0

    def add(self, frames: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_frames: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
        """One row: per stream the state's newest frame, the choices (4,), the reward, the
        next state's newest frame (the final observation's where the episode ended), and
        whether a goal (terminated) or the time limit (truncated) ended the episode."""
        row = self.row
        self.frame[row] = frames
        self.next_frame[row] = next_frames
        self.action[row] = actions
        self.reward[row] = rewards
        self.terminated[row] = terminated
        self.episode_step[row] = self._episode_step
        ended = np.logical_or(terminated, truncated)
        self._episode_step += 1
        self._episode_step[ended] = 0
        self._added(np.arange(row * self.streams, (row + 1) * self.streams))
        self.row = (row + 1) % self.rows
        self.filled_rows = min(self.filled_rows + 1, self.rows)

    def _added(self, slots: np.ndarray) -> None:
        """Hook for the slots just written."""

    def stack_rows(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows (B, F) oldest first, columns (B,)) of the frames making each slot's state.

        Frames reach back within the slot's episode only, repeating its first frame, and not
        past the oldest row still held (a state whose episode began before the ring's wrap
        point repeats that row's frame instead)."""
        rows, columns = np.divmod(np.asarray(slots, dtype=np.int64), self.streams)
        back = self.episode_step[rows, columns].astype(np.int64)
        if self.full:
            oldest = self.row  # the row written next is the oldest
            np.minimum(back, (rows - oldest) % self.rows, out=back)
        offsets = np.minimum(np.arange(self.frames - 1, -1, -1)[None, :], back[:, None])
        return (rows[:, None] - offsets) % self.rows, columns

    def states(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states, next states), each (B, F * 44) float32, of the given slots."""
        rows, columns = divmod(np.asarray(slots, dtype=np.int64), self.streams)
        if self.frames == 1:
            return self.frame[rows, columns], self.next_frame[rows, columns]
        stack_rows, columns = self.stack_rows(slots)
        stacked = self.frame[stack_rows, columns[:, None]]  # (B, F, 44)
        following = np.concatenate(
            [stacked[:, 1:], self.next_frame[rows, columns][:, None]], axis=1)
        count = len(stacked)
        return stacked.reshape(count, -1), following.reshape(count, -1)

    def batch(self, slots: np.ndarray, rod: int, weights: np.ndarray | None = None
              ) -> ReplayBatch:
        """The minibatch of rod `rod` made of the given slots."""
        slots = np.asarray(slots, dtype=np.int64)
        rows, columns = divmod(slots, self.streams)
        states, next_states = self.states(slots)
        return ReplayBatch(
            indices=slots,
            states=states,
            actions=self.action[rows, columns, rod].astype(np.int64),
            rewards=self.reward[rows, columns],
            next_states=next_states,
            terminated=self.terminated[rows, columns].astype(np.float32),
            weights=(np.ones(len(slots), dtype=np.float32) if weights is None
                     else weights.astype(np.float32)))

    def sample(self, rod: int, batch_size: int, beta: float = 1.0) -> ReplayBatch:
        """A uniform minibatch for rod `rod` (beta is unused)."""
        if not len(self):
            raise ValueError('sample() from an empty replay buffer')
        # Rows fill from 0 up before the ring wraps, so the held slots are 0 ... len - 1.
        return self.batch(self.rng.integers(0, len(self), batch_size), rod)

    def update_priorities(self, rod: int, slots: np.ndarray, td_errors: np.ndarray) -> None:
        """Uniform replay keeps no priorities."""

    # --- resume -------------------------------------------------------------------------

    _ARRAYS = ('frame', 'next_frame', 'action', 'reward', 'terminated', 'episode_step',
               '_episode_step')

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the buffer (arrays by reference; the RNG is the
        owner's to save)."""
        state: dict[str, Any] = {name: getattr(self, name) for name in self._ARRAYS}
        state.update(rows=self.rows, streams=self.streams, frames=self.frames,
                     row=self.row, filled_rows=self.filled_rows)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ('rows', 'streams', 'frames'):
            if state[key] != getattr(self, key):
                raise ValueError(f'saved replay buffer has {key}={state[key]}, this one '
                                 f'{getattr(self, key)}')
        for name in self._ARRAYS:
            getattr(self, name)[...] = np.asarray(state[name])
        self.row, self.filled_rows = int(state['row']), int(state['filled_rows'])


class PrioritizedReplayBuffer(ReplayBuffer):
    """Prioritized experience replay (eq. 4.4) with per-rod priorities over shared storage.

    alpha: how strongly priorities shape sampling (0: uniform). epsilon: added to |TD error|
    so that no transition becomes unsampleable.
    """

    prioritized = True

    def __init__(self, capacity: int, streams: int, frames: int, rng: np.random.Generator,
                 alpha: float = 0.6, epsilon: float = 1e-6, rods: int = ROD_COUNT,
                 frame_size: int = FRAME_SIZE) -> None:
        super().__init__(capacity, streams, frames, rng, rods, frame_size)
        if alpha < 0:
            raise ValueError(f'alpha must be >= 0, got {alpha}')
        self.alpha, self.epsilon = alpha, epsilon
        self.sums = [SumTree(self.capacity) for _ in range(rods)]
        self.minimums = [SumTree(self.capacity, np.minimum, np.inf) for _ in range(rods)]
        self.max_priority = np.ones(rods)  # of p (before ** alpha), per rod
        self._pending: list[np.ndarray] = []  # slots added since the trees were updated

    def _added(self, slots: np.ndarray) -> None:
        # The trees are only read when sampling, so new slots wait and enter them in one
        # batch (the max priority cannot change before then: only sampled slots change it).
        self._pending.append(slots)

    def _flush(self) -> None:
        if not self._pending:
            return
        slots = np.unique(np.concatenate(self._pending))
        self._pending = []
        for rod in range(self.rods):
            value = np.full(len(slots), self.max_priority[rod] ** self.alpha)
            self.sums[rod].update(slots, value)
            self.minimums[rod].update(slots, value)

    def probabilities(self, rod: int, slots: np.ndarray) -> np.ndarray:
        """P(i) of eq. 4.4 for rod `rod`."""
        self._flush()
        return self.sums[rod].leaves(np.asarray(slots)) / self.sums[rod].root

    def sample(self, rod: int, batch_size: int, beta: float = 0.4) -> ReplayBatch:
        """A minibatch for rod `rod` drawn with P(i) (one draw per equal slice of the total
        priority, as [20] does), with IS weights (N P(i))^-beta / max w."""
        if not len(self):
            raise ValueError('sample() from an empty replay buffer')
        self._flush()
        tree = self.sums[rod]
        total = tree.root
        values = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        slots = tree.find(np.minimum(values, np.nextafter(total, 0.0)))
        count = len(self)
        probabilities = tree.leaves(slots) / total
        smallest = self.minimums[rod].root / total
        weights = (count * probabilities) ** -beta / (count * smallest) ** -beta
        return self.batch(slots, rod, weights)

    def update_priorities(self, rod: int, slots: np.ndarray, td_errors: np.ndarray) -> None:
        """p = |TD error| + epsilon for the sampled slots of rod `rod`."""
        self._flush()
        priorities = np.abs(np.asarray(td_errors, dtype=np.float64)) + self.epsilon
        self.max_priority[rod] = max(self.max_priority[rod], float(priorities.max()))
        value = priorities ** self.alpha
        self.sums[rod].update(slots, value)
        self.minimums[rod].update(slots, value)

    def state_dict(self) -> dict[str, Any]:
        self._flush()
        state = super().state_dict()
        state['sums'] = [tree.tree for tree in self.sums]
        state['minimums'] = [tree.tree for tree in self.minimums]
        state['max_priority'] = self.max_priority
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for trees, saved in ((self.sums, state['sums']), (self.minimums, state['minimums'])):
            for tree, values in zip(trees, saved, strict=True):
                tree.tree[...] = np.asarray(values)
        self.max_priority[...] = np.asarray(state['max_priority'])
        self._pending = []
