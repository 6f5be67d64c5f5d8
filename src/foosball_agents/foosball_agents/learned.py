"""The agent of a trained checkpoint (registry name 'dqn'): four rod networks choose greedily.

It builds the thesis' input (4.1.3) from each Observation with foosball_agents.encoding's
NetworkInput (frames stacked and restarted as in training, IB's targets appended for
NetworkConfig.intercepts: `network_input`), and turns the four choices into rod targets with
the checkpoint's action mode (ActionCodec). Any checkpoint of networks.save_checkpoint
plays: the thesis DQN (foosball_learning.dqn) and the project's learned agent alike.

    agent: dqn
    params: {checkpoint: models/learned.pt}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foosball_agents.encoding import SPIN_SCALE, ActionCodec, NetworkInput, ObservationEncoder
from foosball_agents.reference import InterpolatedBlock
from foosball_core.table import Table, config_dir
from foosball_core.types import Observation, RodTargets

if TYPE_CHECKING:
    from foosball_agents.networks import NetworkConfig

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


def network_input(table: Table, config: NetworkConfig) -> NetworkInput:
    """The input builder of a network config: its frames, and IB's targets with intercepts
    (the learned agent and DAgger build their states with it)."""
    extra = InterceptInputs(table) if config.intercepts else None
    return NetworkInput(ObservationEncoder(table), config.frames, extra)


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
    """Greedy play of trained rod networks (the frame stack restarts at a new game and after
    every goal: encoding's reset rule)."""

    def __init__(self, table: Table, config: DQNAgentConfig | None = None,
                 seed: int = 0) -> None:
        # Imported here: torch is heavy, and envs imports the registry that imports us.
        from foosball_agents.networks import InferencePolicy, load_checkpoint

        self.config = config or DQNAgentConfig()
        self.path = resolve_checkpoint(self.config.checkpoint)
        networks, self.metadata = load_checkpoint(self.path)
        self.network_config = networks.config
        self.policy = InferencePolicy(networks)
        self.codec = ActionCodec(table, networks.config.action_mode)
        if tuple(self.codec.nvec.tolist()) != networks.action_counts:
            raise ValueError(f'{self.path}: its action counts {list(networks.action_counts)} '
                             f'do not fit this table ({self.codec.nvec.tolist()})')
        self.inputs = network_input(table, networks.config)

    def act(self, observation: Observation) -> RodTargets:
        choices = self.policy.choose(self.inputs(observation))
        slide, spin = self.codec.decode(choices, np.asarray(observation.targets.slide,
                                                            dtype=float))
        return RodTargets(slide, spin)
