"""The learned agents' encoding: the thesis' observation frame (4.1.3), frame stacking and
the per-rod discrete actions (4.1.2). A leaf under the agents, so that the environments
(foosball_learning), the learned agent (foosball_agents.learned) and DAgger build network
inputs and read network choices one way. Layout and scales: foosball_learning.envs' module
docstring and docs/learning.md.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from foosball_core.table import ROD_COUNT, Table, load_table
from foosball_core.types import Observation, RodTargets

FRAME_SIZE = 44  # thesis 4.1.3: 2 vectors (ball position, velocity) + 8 rods x 5 scalars
SOURCE_SIZE = 36  # ObservationEncoder's gather source: the 28 inputs and 8 rod x positions
ROD_VALUES = 5  # per rod: translation target, rotation target, angle, rod x, vertical offset
VELOCITY_SCALE = 5.0  # m/s to 1 (99.9 % of ball speeds in SB/IB play are below 5 m/s)
SPIN_SCALE = math.pi / 2  # rad to 1: AVOID -1, BLOCK 0
VELOCITY_BOUND = 2.0  # normalised |velocity| clip (10 m/s)
POSITION_BOUND = 1.1  # normalised |ball x|, |ball y| bound (the ball stays within 1.03)
SLIDE_MOVES = ('fast up', 'slow up', 'stay', 'slow down', 'fast down')
SPIN_CHOICES = ('avoid', 'block', 'shoot')
SLOW_FRACTION = 0.2  # slow slide step / fast slide step
ABSOLUTE_RESOLUTION = 0.01  # m between absolute slide positions (thesis 4.1.2)
ACTION_MODES = ('relative', 'absolute')


# --- observation --------------------------------------------------------------------------


class ObservationEncoder:
    """Builds the 44-value frame of thesis 4.1.3 (layout and scales: module docstring).

    `encode` takes the ball in the team frame and the team-relative joints (as in an
    Observation); `from_observation` reads them from an Observation. Both write into `out`
    (float32, FRAME_SIZE) when given and return it. The environments use the two halves:
    `fill` a source row per table, then `finish` a whole batch of rows at once.
    """

    def __init__(self, table: Table) -> None:
        self.table = table
        length, width = table.field.length, table.field.width
        travel = table.slide_travel
        spin_bound = max(abs(table.limits.spin_min), abs(table.limits.spin_max)) / SPIN_SCALE
        # Gather source: [ball 4 | own joints 8 (slides, spins) | opponent joints 8 |
        # own slide targets 4 | own spin targets 4 | rod x own 4 | rod x opponent 4].
        self._source = np.zeros(SOURCE_SIZE)
        self._source[28:32] = table.rod_x_own
        self._source[32:36] = table.rod_x_opponent
        gather = [0, 1, 2, 3]
        offset = [length / 2, width / 2, 0.0, 0.0]
        scale = [2 / length, 2 / width, 1 / VELOCITY_SCALE, 1 / VELOCITY_SCALE]
        bound = [POSITION_BOUND, POSITION_BOUND, VELOCITY_BOUND, VELOCITY_BOUND]
        for side in range(2):  # own rods, then opponent rods
            joints = 4 + 8 * side
            sign = 1.0 if side == 0 else -1.0  # opponent joints into the learner's frame
            for rod in range(ROD_COUNT):
                slide, spin = joints + rod, joints + ROD_COUNT + rod
                target_slide = 20 + rod if side == 0 else slide
                target_spin = 24 + rod if side == 0 else spin
                gather += [target_slide, target_spin, spin, 28 + 4 * side + rod, slide]
                offset += [0.0, 0.0, 0.0, length / 2, 0.0]
                scale += [sign / travel[rod], sign / SPIN_SCALE, sign / SPIN_SCALE,
                          2 / length, sign / travel[rod]]
                bound += [1.0, spin_bound, spin_bound, 1.0, 1.0]
        self._gather = np.array(gather)
        self._offset = np.array(offset)
        self._scale = np.array(scale)
        self.high = np.array(bound, dtype=np.float32)
        self.low = -self.high

    def encode(self, ball: Sequence[float], own_slide, own_spin, opponent_slide,
               opponent_spin, target_slide, target_spin,
               out: np.ndarray | None = None) -> np.ndarray:
        """One frame from team-frame ball (x, y, vx, vy) and team-relative joints."""
        source = self._source
        source[0:4] = ball
        source[4:8] = own_slide
        source[8:12] = own_spin
        source[12:16] = opponent_slide
        source[16:20] = opponent_spin
        source[20:24] = target_slide
        source[24:28] = target_spin
        return self.finish(source, out)

    def source(self, rows: int | None = None) -> np.ndarray:
        """A gather source for `fill` and `finish`: (SOURCE_SIZE,) or (rows, SOURCE_SIZE),
        with the constant rod x positions filled in."""
        shape = (SOURCE_SIZE,) if rows is None else (rows, SOURCE_SIZE)
        source = np.zeros(shape)
        source[..., 28:36] = self._source[28:36]
        return source

    @staticmethod
    def fill(source: np.ndarray, ball: Sequence[float], own: np.ndarray,
             opponent: np.ndarray, target_slide, target_spin) -> None:
        """Write one frame's inputs into a source row: team-frame ball (x, y, vx, vy), each
        team's joints as one (8,) row, slides then spins (TablePhysics.joint_position's
        layout), and the own targets."""
        source[0:4] = ball
        source[4:12] = own
        source[12:20] = opponent
        source[20:24] = target_slide
        source[24:28] = target_spin

    def finish(self, source: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Frames (..., 44) float32 from filled sources (..., SOURCE_SIZE): one call for a
        whole batch of tables, element for element what `encode` computes."""
        raw = np.take(source, self._gather, axis=-1)
        raw -= self._offset
        if out is None:
            out = np.empty(raw.shape, dtype=np.float32)
        np.multiply(raw, self._scale, out=out)
        np.minimum(out, self.high, out=out)
        np.maximum(out, self.low, out=out)
        return out

    def from_observation(self, observation: Observation, targets: RodTargets | None = None,
                         out: np.ndarray | None = None) -> np.ndarray:
        """The frame of a live Observation (its own targets unless `targets` is given)."""
        targets = observation.targets if targets is None else targets
        return self.encode(
            (*observation.ball_position, *observation.ball_velocity),
            observation.own.slide, observation.own.spin,
            observation.opponent.slide, observation.opponent.spin,
            targets.slide, targets.spin, out)


@functools.cache
def default_table() -> Table:
    return load_table()


@functools.lru_cache(maxsize=8)
def _encoder_for(table: Table) -> ObservationEncoder:
    return ObservationEncoder(table)


def observation_vector(observation: Observation, targets: RodTargets | None = None, *,
                       table: Table | None = None) -> np.ndarray:
    """The 44-value float32 frame for a live Observation, as the environments build it.

    `targets` are the team's current rod targets (default: observation.targets, which the
    simulator and agent_node fill with what the team last commanded). For a stream of
    observations keep one ObservationEncoder (and a FrameStack for multi-frame input).
    """
    encoder = _encoder_for(table if table is not None else default_table())
    return encoder.from_observation(observation, targets)


class FrameStack:
    """The last `frames` frames, oldest first, as one flat float32 vector.

    `reset(frame)` fills every slot with the first frame of an episode; `push(frame)` drops
    the oldest. `vector` is the live buffer (copy it to keep it).
    """

    def __init__(self, frames: int, size: int = FRAME_SIZE) -> None:
        if frames < 1:
            raise ValueError(f'frames must be >= 1, got {frames}')
        self.frames, self.size = frames, size
        self.vector = np.zeros(frames * size, dtype=np.float32)

    def reset(self, frame: np.ndarray) -> np.ndarray:
        self.vector.reshape(self.frames, self.size)[:] = frame
        return self.vector

    def push(self, frame: np.ndarray) -> np.ndarray:
        vector, size = self.vector, self.size
        if self.frames > 1:
            vector[:-size] = vector[size:]
        vector[-size:] = frame
        return vector


# --- actions ------------------------------------------------------------------------------


class ActionDecoder:
    """Maps one discrete choice per rod to rod targets (layout: module docstring).

    `nvec` is the choice count per rod (the MultiDiscrete space's nvec). `decode` takes an
    (..., 4) integer array and the current slide targets of the same leading shape and
    returns new (slide, spin) target arrays; it checks the choices are in range.
    """

    def __init__(self, table: Table, mode: str = 'relative') -> None:
        if mode not in ACTION_MODES:
            raise ValueError(f'action mode must be one of {ACTION_MODES}, not {mode!r}')
        self.table, self.mode = table, mode
        self.travel = table.slide_travel.copy()
        presets = table.spin_presets.as_array()  # avoid, block, shoot
        self.fast_step = table.limits.slide_speed * table.physics.dt
        self.slow_step = SLOW_FRACTION * self.fast_step
        if mode == 'relative':
            moves = np.array([self.fast_step, self.slow_step, 0.0, -self.slow_step,
                              -self.fast_step])
            slides = [moves] * ROD_COUNT
        else:
            slides = []
            for travel in self.travel:
                half = math.ceil(travel / ABSOLUTE_RESOLUTION - 1e-9)
                positions = np.arange(-half, half + 1) * ABSOLUTE_RESOLUTION
                slides.append(np.clip(positions, -travel, travel))
        counts = [len(values) * len(SPIN_CHOICES) for values in slides]
        self.nvec = np.array(counts, dtype=np.int64)
        width = max(counts)
        self._slide = np.zeros((ROD_COUNT, width))
        self._spin = np.zeros((ROD_COUNT, width))
        for rod, values in enumerate(slides):
            self._slide[rod, :counts[rod]] = np.repeat(values, len(SPIN_CHOICES))
            self._spin[rod, :counts[rod]] = np.tile(presets, len(values))
        self._rods = np.arange(ROD_COUNT)
        self._limit = self.nvec.astype(np.uint64)
        self._counts = tuple(counts)
        self._relative = mode == 'relative'

    def slide_values(self, rod: int) -> np.ndarray:
        """The slide step (relative) or position (absolute) of each choice of a rod."""
        return self._slide[rod, :self.nvec[rod]].copy()

    def decode(self, action, current_slide: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(slide targets, spin targets) for choices `action`, shape (..., 4)."""
        action = np.asarray(action)
        if action.ndim == 1:  # the common case, checked in Python (faster for 4 values)
            valid = len(action) == ROD_COUNT and all(
                0 <= choice < count for choice, count in zip(action.tolist(), self._counts,
                                                             strict=True))
        else:
            valid = action.shape[-1:] == (ROD_COUNT,) and bool(
                (action.astype(np.uint64) < self._limit).all())
        if not valid:
            raise ValueError(f'action {action!r} outside MultiDiscrete({self.nvec.tolist()})')
        slide = self._slide[self._rods, action]
        if self._relative:
            slide += current_slide
            np.minimum(slide, self.travel, out=slide)
            np.maximum(slide, -self.travel, out=slide)
        return slide, self._spin[self._rods, action]


@functools.lru_cache(maxsize=8)
def _decoder_for(table: Table, mode: str) -> ActionDecoder:
    return ActionDecoder(table, mode)


def decode_action(action, current_targets: RodTargets, mode: str = 'relative', *,
                  table: Table | None = None) -> RodTargets:
    """The rod targets one MultiDiscrete action asks for, given the current targets.

    Relative moves start from current_targets.slide (clamped to the travel); absolute ones
    ignore it. The spin is always one of the presets (AVOID, BLOCK, SHOOT).
    """
    decoder = _decoder_for(table if table is not None else default_table(), mode)
    slide, spin = decoder.decode(action, np.asarray(current_targets.slide, dtype=float))
    return RodTargets(slide, spin)
