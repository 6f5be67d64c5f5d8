"""The per-rod Q-networks of thesis chapter 4 (Figure 4.1) as torch modules, and their
checkpoints: what training uses. A table's agents play them without torch, through
foosball_agents.inference (NetworkConfig, the exported .npz checkpoint, numpy inference).

One network per rod, all fed the same state (4.1.3: 44 values per frame, `frames` frames):

    [frames x 44] -> (1-D convolutions over time, 4.1.10) -> fully connected layers
                  -> dueling value and advantage streams (eq. 4.3) -> one Q per choice

The fully connected part follows a Table 4.3 layout (`layers`), each layer Linear -> batch
norm -> ReLU (4.1.5). The thesis' output is one Q per choice (`output: q`). The learned
agent's imitation (foosball_learning.imitation) uses `output: regression` instead: the rod's
slide target as one number plus one score per spin preset, written out as choice scores
whose argmax is the spin with the best score at the slide position nearest the regressed
target (see RodNetwork.regression_scores), so every consumer still takes an argmax.
With `convolution`, the frames become a time series with one channel
per input value and pass four Conv1d -> batch norm -> ReLU layers (kernels 21, 11, 5, 3;
channels 32, 64, 128, 128; 'same' padding, so any frame count works) before the linear part.

A checkpoint is one torch file: the NetworkConfig, the weights and free-form metadata (who
trained it, how, for how many steps). `load_checkpoint` rebuilds the networks from it alone
(or from its export). `export_checkpoint` writes the torch-free .npz the agents load
(inference.save_exported). `InferencePolicy` plays live networks as the agents play an export.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from foosball_agents import inference
from foosball_agents.encoding import FRAME_SIZE, ActionCodec
from foosball_agents.inference import (
    BATCH_NORM_EPS,
    CHECKPOINT_FORMAT,
    LAYOUTS,
    SPIN_COUNT,
    NetworkConfig,
    NetworkWeights,
    fold_rod,
    load_exported,
    save_exported,
)
from foosball_core.table import ROD_COUNT, Table

__all__ = [
    'CHECKPOINT_FORMAT',
    'LAYOUTS',
    'InferencePolicy',
    'NetworkConfig',
    'QNetworks',
    'RodNetwork',
    'dueling_combine',
    'export_checkpoint',
    'fold_rod_network',
    'load_checkpoint',
    'network_weights',
    'networks_from_weights',
    'save_checkpoint',
]


def dueling_combine(value: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
    """Eq. 4.3: Q(s, a) = V(s) + A(s, a) - mean over a' of A(s, a'); value (B, 1)."""
    return value + advantage - advantage.mean(dim=-1, keepdim=True)


def _hidden(width_in: int, width_out: int, batch_norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = [nn.Linear(width_in, width_out)]
    if batch_norm:
        layers.append(nn.BatchNorm1d(width_out, eps=BATCH_NORM_EPS))
    layers.append(nn.ReLU())
    return layers


class RodNetwork(nn.Module):
    """The network of one rod: state (B, frames * 44) -> choice scores (B, actions).

    With output 'regression', `positions` holds the rod's absolute slide positions in units
    of its travel (set from the table by QNetworks.for_table, saved with the weights).
    """

    def __init__(self, config: NetworkConfig, actions: int) -> None:
        super().__init__()
        self.config = config
        convolutions: list[nn.Module] = []
        channels = FRAME_SIZE
        if config.convolution:
            for kernel, out in zip(config.conv_kernels, config.conv_channels, strict=True):
                convolutions.append(nn.Conv1d(channels, out, kernel, padding='same'))
                if config.batch_norm:
                    convolutions.append(nn.BatchNorm1d(out, eps=BATCH_NORM_EPS))
                convolutions.append(nn.ReLU())
                channels = out
        self.convolutions = nn.Sequential(*convolutions)
        self.register_buffer('input_mask', torch.from_numpy(config.input_mask()),
                             persistent=False)  # derived from the config
        width = channels * config.frames if config.convolution else config.input_size
        hidden: list[nn.Module] = []
        for out in config.layers:
            hidden += _hidden(width, out, config.batch_norm)
            width = out
        self.hidden = nn.Sequential(*hidden)
        self.value = None
        if config.output == 'regression':
            if actions % SPIN_COUNT:
                raise ValueError(f'{actions} absolute choices are not positions x spins')
            self.slide = nn.Linear(width, 1)
            self.spin = nn.Linear(width, SPIN_COUNT)
            self.register_buffer('positions', torch.zeros(actions // SPIN_COUNT))
        else:
            self.advantage = nn.Linear(width, actions)
            if config.dueling:
                self.value = nn.Linear(width, 1)

    def features(self, state: torch.Tensor) -> torch.Tensor:
        if not self.config.own_targets:
            state = state * self.input_mask
        if self.config.convolution:
            series = state.view(-1, self.config.frames, FRAME_SIZE).transpose(1, 2)
            state = self.convolutions(series).flatten(1)
        return self.hidden(state)

    def regression(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(slide target in travel units (B,), spin scores (B, 3)) of a regression head."""
        features = self.features(state)
        return self.slide(features)[:, 0], self.spin(features)

    def regression_scores(self, slide: torch.Tensor, spin: torch.Tensor) -> torch.Tensor:
        """Choice scores p * slide - p^2 / 2 + spin score (p a position): for each spin the
        argmax over positions is the position nearest `slide`, and the score is linear in
        the head's outputs (so InferencePolicy folds it into one matrix)."""
        positions = self.positions
        slide_scores = slide[:, None] * positions - 0.5 * positions ** 2  # (B, P)
        return (slide_scores[:, :, None] + spin[:, None, :]).flatten(1)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        if self.config.output == 'regression':
            return self.regression_scores(*self.regression(state))
        features = self.features(state)
        advantage = self.advantage(features)
        if self.value is None:
            return advantage
        return dueling_combine(self.value(features), advantage)


class QNetworks(nn.Module):
    """The four rod networks of one player (Figure 4.1); forward gives one Q tensor per rod."""

    def __init__(self, config: NetworkConfig, action_counts: Sequence[int]) -> None:
        super().__init__()
        if len(action_counts) != ROD_COUNT:
            raise ValueError(f'need {ROD_COUNT} action counts, got {list(action_counts)}')
        self.config = config
        self.action_counts = tuple(int(count) for count in action_counts)
        self.rods = nn.ModuleList(RodNetwork(config, count) for count in self.action_counts)

    @classmethod
    def for_table(cls, config: NetworkConfig, table: Table) -> QNetworks:
        codec = ActionCodec(table, config.action_mode)
        networks = cls(config, codec.nvec.tolist())
        if config.output == 'regression':
            for rod, network in enumerate(networks.rods):
                positions = codec.slide_values(rod)[::SPIN_COUNT] / codec.travel[rod]
                network.positions.copy_(torch.as_tensor(positions))
        return networks

    def forward(self, state: torch.Tensor) -> list[torch.Tensor]:
        return [rod(state) for rod in self.rods]

    @torch.no_grad()
    def greedy(self, state: torch.Tensor) -> torch.Tensor:
        """(B, 4) int64: the argmax choice of every rod."""
        return torch.stack([q.argmax(dim=-1) for q in self(state)], dim=-1)


def save_checkpoint(path: str | Path, networks: QNetworks,
                    metadata: dict[str, Any] | None = None) -> Path:
    """Write the networks (config, weights, metadata) to `path`, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        'format': CHECKPOINT_FORMAT,
        'network': networks.config.to_dict(),
        'action_counts': list(networks.action_counts),
        'state_dict': networks.state_dict(),
        'metadata': dict(metadata or {}),
    }
    partial = path.with_name(path.name + '.partial')
    torch.save(payload, partial)
    partial.replace(path)
    return path


def load_checkpoint(path: str | Path) -> tuple[QNetworks, dict[str, Any]]:
    """(networks in eval mode, metadata) from a checkpoint file, a torch one or its .npz
    export; ValueError if it is neither."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'checkpoint {path} does not exist')
    if path.suffix == '.npz':
        weights = load_exported(path)
        return networks_from_weights(weights), weights.metadata
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as error:  # torch raises many types for a damaged file
        raise ValueError(f'{path} is not a readable checkpoint: {error}') from error
    if not isinstance(payload, dict) or payload.get('format') != CHECKPOINT_FORMAT:
        raise ValueError(f'{path} is not a {CHECKPOINT_FORMAT} checkpoint')
    networks = QNetworks(NetworkConfig.from_dict(payload['network']), payload['action_counts'])
    networks.load_state_dict(payload['state_dict'])
    networks.eval()
    return networks, payload.get('metadata', {})


# --- the torch-free form ------------------------------------------------------------------


def _numpy_state(module: nn.Module) -> dict[str, np.ndarray]:
    """The module's state_dict as numpy copies (a snapshot: training goes on changing it)."""
    return {name: tensor.detach().cpu().numpy().copy()
            for name, tensor in module.state_dict().items()}


def network_weights(networks: QNetworks,
                    metadata: dict[str, Any] | None = None) -> NetworkWeights:
    """The networks' arrays, as an export holds them."""
    return NetworkWeights(networks.config, networks.action_counts,
                          tuple(_numpy_state(rod) for rod in networks.rods),
                          dict(metadata or {})).check()


def networks_from_weights(weights: NetworkWeights) -> QNetworks:
    """Torch networks in eval mode holding the weights (an export loaded for training)."""
    networks = QNetworks(weights.config, weights.action_counts)
    for rod, arrays in zip(networks.rods, weights.rods, strict=True):
        rod.load_state_dict({name: torch.from_numpy(np.array(array))
                             for name, array in arrays.items()})
    networks.eval()
    return networks


def export_checkpoint(source: str | Path, target: str | Path | None = None) -> Path:
    """Write the torch-free .npz of a checkpoint (default: beside it, suffix .npz), which the
    agents load with torch absent; the same weights and metadata (metadata must be JSON)."""
    source = Path(source)
    networks, metadata = load_checkpoint(source)
    target = source.with_suffix('.npz') if target is None else Path(target)
    return save_exported(target, network_weights(networks, metadata))


def fold_rod_network(rod: RodNetwork) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rod network without convolutions as affine maps with ReLU between them
    (inference.fold_rod of its current weights)."""
    return fold_rod(rod.config, _numpy_state(rod))


class InferencePolicy(inference.InferencePolicy):
    """inference.InferencePolicy of live torch networks (their weights now): fully connected
    networks as folded numpy matrices; networks with convolutions in torch's inference mode
    on one thread, as the networks compute them."""

    def __init__(self, networks: QNetworks, metadata: dict[str, Any] | None = None) -> None:
        networks.eval()
        self.networks = networks
        super().__init__(network_weights(networks, metadata))

    def q_values(self, state: np.ndarray) -> list[np.ndarray]:
        """The Q-values of every rod for one flat float32 state."""
        if not self.config.convolution:
            return super().q_values(state)
        with torch.inference_mode():
            tensor = torch.from_numpy(np.asarray(state, dtype=np.float32))[None]
            return [q[0].numpy() for q in self.networks(tensor)]
