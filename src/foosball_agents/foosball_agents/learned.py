"""The agent of a trained checkpoint (registry name 'dqn'): four rod networks choose greedily.

It builds the thesis' input (4.1.3, foosball_agents.encoding.ObservationEncoder) from each
Observation, stacks frames as the training environment did, and turns the four choices into
rod targets with the checkpoint's action mode. Any checkpoint of networks.save_checkpoint
plays: the thesis DQN (foosball_learning.dqn) and the project's learned agent alike.

    agent: dqn
    params: {checkpoint: models/learned.pt}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foosball_agents.encoding import SPIN_SCALE, ActionDecoder, FrameStack, ObservationEncoder
from foosball_agents.reference import InterpolatedBlock
from foosball_core.table import Table, config_dir
from foosball_core.types import Observation, RodTargets

DEFAULT_CHECKPOINT = 'models/learned.pt'
INTERCEPT_BOUND = 1.5  # |intercept input| clip, in travels (IB may ask beyond the travel)


class InterceptInputs:
    """NetworkConfig.intercepts' extra inputs: Interpolated Block's targets (thesis
    Algorithm 2), per rod its slide target over the rod's travel (clipped to
    +-INTERCEPT_BOUND), then per rod its spin target over pi / 2 (as the frame's spins)."""

    def __init__(self, table: Table) -> None:

        self.blocker = InterpolatedBlock(table)
        self.scale = np.concatenate([1.0 / table.slide_travel,
                                     np.full(len(table.slide_travel), 1.0 / SPIN_SCALE)])
        self._targets = np.empty(len(self.scale))

    def __call__(self, observation: Observation) -> np.ndarray:
        targets = self.blocker.act(observation)
        rods = len(targets.slide)
        self._targets[:rods], self._targets[rods:] = targets.slide, targets.spin
        inputs = (self._targets * self.scale).astype(np.float32)
        np.clip(inputs[:rods], -INTERCEPT_BOUND, INTERCEPT_BOUND, out=inputs[:rods])
        return inputs


@dataclass(frozen=True)
class DQNAgentConfig:
    """checkpoint: a networks checkpoint; a relative path is looked up in the working
    directory, then in the project root (the folder holding config/)."""

    checkpoint: str = DEFAULT_CHECKPOINT


def resolve_checkpoint(checkpoint: str | Path) -> Path:
    """The checkpoint file a configured path names (FileNotFoundError naming both places)."""
    path = Path(checkpoint).expanduser()
    if path.is_absolute() or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f'checkpoint {path} does not exist')
        return path
    in_project = config_dir().parent / path
    if in_project.is_file():
        return in_project
    raise FileNotFoundError(f'checkpoint {checkpoint!r} found neither in {Path.cwd()} nor in '
                            f'{config_dir().parent}')


class DQNAgent:
    """Greedy play of trained rod networks (the frame stack restarts after every goal)."""

    def __init__(self, table: Table, config: DQNAgentConfig | None = None,
                 seed: int = 0) -> None:
        # Imported here: torch is heavy, and envs imports the registry that imports us.
        from foosball_agents.networks import InferencePolicy, load_checkpoint

        self.config = config or DQNAgentConfig()
        self.path = resolve_checkpoint(self.config.checkpoint)
        networks, self.metadata = load_checkpoint(self.path)
        self.network_config = networks.config
        self.policy = InferencePolicy(networks)
        self.encoder = ObservationEncoder(table)
        self.decoder = ActionDecoder(table, networks.config.action_mode)
        if tuple(self.decoder.nvec.tolist()) != networks.action_counts:
            raise ValueError(f'{self.path}: its action counts {list(networks.action_counts)} '
                             f'do not fit this table ({self.decoder.nvec.tolist()})')
        self.frames = FrameStack(networks.config.frames)
        self.intercepts = InterceptInputs(table) if networks.config.intercepts else None
        self._frame = np.empty(self.encoder.high.shape, dtype=np.float32)
        self._last: tuple[int, int, int] | None = None  # step, own score, opponent score

    def act(self, observation: Observation) -> RodTargets:
        frame = self.encoder.from_observation(observation, out=self._frame)
        moment = (observation.step, observation.own_score, observation.opponent_score)
        last = self._last
        if last is None or moment[0] <= last[0] or moment[1:] != last[1:]:
            state = self.frames.reset(frame)  # a new game or a kickoff after a goal
        else:
            state = self.frames.push(frame)
        self._last = moment
        if self.intercepts is not None:
            state = np.concatenate([state, self.intercepts(observation)])
        choices = self.policy.choose(state)
        slide, spin = self.decoder.decode(choices, np.asarray(observation.targets.slide,
                                                              dtype=float))
        return RodTargets(slide, spin)
