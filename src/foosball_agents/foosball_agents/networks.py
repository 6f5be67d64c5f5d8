"""The per-rod Q-networks of thesis chapter 4 (Figure 4.1), their checkpoints and fast inference.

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
trained it, how, for how many steps). `load_checkpoint` rebuilds the networks from it alone.
`InferencePolicy` folds batch norm and the dueling sum into plain matrices and answers with
numpy, which is several times faster than torch for one state (the 120 Hz loop's case).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from foosball_agents.encoding import ACTION_MODES, FRAME_SIZE, OWN_TARGET_INPUTS, ActionCodec
from foosball_core.config import ConfigError, config_from_mapping
from foosball_core.table import ROD_COUNT, Table

__all__ = [
    'CHECKPOINT_FORMAT',
    'LAYOUTS',
    'InferencePolicy',
    'NetworkConfig',
    'QNetworks',
    'RodNetwork',
    'dueling_combine',
    'load_checkpoint',
    'save_checkpoint',
]

CHECKPOINT_FORMAT = 'foosball-qnetworks/1'
OUTPUTS = ('q', 'regression')
SPIN_COUNT = 3  # AVOID, BLOCK, SHOOT: absolute choice = SPIN_COUNT * position + spin
INTERCEPT_INPUTS = 2 * ROD_COUNT  # NetworkConfig.intercepts: IB's slide and spin per rod

# Thesis Table 4.3: the fully connected layouts of the neuron layer experiments, by index.
LAYOUTS: dict[int, tuple[int, ...]] = {
    1: (512,),
    2: (1024,),
    3: (512, 512),
    4: (500, 400, 300, 200, 100),
    5: (512, 512, 512),
    6: (1024, 1024),
    7: (512, 512, 512, 512),
    8: (1024, 1024, 1024),
    9: (1024, 1024, 1024, 1024),
}


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of the four rod networks; defaults are Table 4.2's experiment default
    (layout 4, relative actions), with a single frame and no convolution.

    layers: fully connected widths (Table 4.3), or use `layout` to pick one by index.
    dueling: value and advantage streams combined by eq. 4.3 (else one linear Q head).
    batch_norm: batch norm after every hidden layer (4.1.5 and 4.1.10).
    frames: input frames of FRAME_SIZE values each (4.1.10: 1, 4, 30, 60, 120).
    convolution: the 1-D convolution stack over the frames (4.1.10).
    action_mode: 'relative' (15 choices per rod) or 'absolute' (1 cm positions x 3 spins).
    output: 'q' (the thesis: a Q-value per choice) or 'regression' (absolute actions only:
        a slide target and spin scores, expressed as choice scores).
    own_targets: feed the team's current rod targets (4.1.3 added them for the DQN); False
        zeroes those 8 inputs of every frame, so an imitating network cannot just repeat
        its previous command (the "copycat" failure of behaviour cloning).
    intercepts: append INTERCEPT_INPUTS values to the state: Interpolated Block's slide and
        spin targets per rod (foosball_agents.learned.InterceptInputs): the straight-line,
        wall-reflected interception and the spin zones, which a small network learns
        poorly, so that it learns where to depart from them.
    """

    layers: tuple[int, ...] = LAYOUTS[4]
    dueling: bool = True
    batch_norm: bool = True
    frames: int = 1
    convolution: bool = False
    conv_kernels: tuple[int, ...] = (21, 11, 5, 3)
    conv_channels: tuple[int, ...] = (32, 64, 128, 128)
    action_mode: str = 'relative'
    output: str = 'q'
    own_targets: bool = True
    intercepts: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, 'layers', tuple(int(width) for width in self.layers))
        object.__setattr__(self, 'conv_kernels', tuple(int(k) for k in self.conv_kernels))
        object.__setattr__(self, 'conv_channels', tuple(int(c) for c in self.conv_channels))
        if not self.layers or min(self.layers) < 1:
            raise ValueError(f'layers must be positive widths, not {self.layers!r}')
        if not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f'frames must be an int >= 1, not {self.frames!r}')
        if len(self.conv_kernels) != len(self.conv_channels):
            raise ValueError('conv_kernels and conv_channels must have the same length')
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f'action_mode must be one of {ACTION_MODES}, not '
                             f'{self.action_mode!r}')
        if self.output not in OUTPUTS:
            raise ValueError(f'output must be one of {OUTPUTS}, not {self.output!r}')
        if self.output == 'regression' and self.action_mode != 'absolute':
            raise ValueError("output 'regression' needs action_mode 'absolute'")
        if self.intercepts and self.convolution:
            raise ValueError('intercepts are not supported with convolution')

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], where: str = 'network') -> NetworkConfig:
        """From a YAML/checkpoint mapping; `layout: N` picks Table 4.3's layout N. Bad
        options: ConfigError (a ValueError) naming `where` and the option."""
        if not isinstance(values, Mapping):
            raise ConfigError(f'{where}: expected a mapping, not {values!r}')
        values = dict(values)
        if 'layout' in values:
            layout = values.pop('layout')
            if not isinstance(layout, int) or layout not in LAYOUTS:
                raise ConfigError(f'{where}: layout must be one of {sorted(LAYOUTS)}, not '
                                  f'{layout!r}')
            values.setdefault('layers', LAYOUTS[layout])
        return config_from_mapping(cls, values, where)

    def to_dict(self) -> dict[str, Any]:
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in dataclasses.asdict(self).items()}

    @property
    def input_size(self) -> int:
        return self.frames * FRAME_SIZE + (INTERCEPT_INPUTS if self.intercepts else 0)

    def input_mask(self) -> np.ndarray:
        """(input_size,) float32: 1 for every input the networks see, 0 for masked ones."""
        mask = np.ones((self.frames, FRAME_SIZE), dtype=np.float32)
        if not self.own_targets:
            mask[:, OWN_TARGET_INPUTS] = 0.0
        extra = np.ones(self.input_size - mask.size, dtype=np.float32)
        return np.concatenate([mask.ravel(), extra])


def dueling_combine(value: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
    """Eq. 4.3: Q(s, a) = V(s) + A(s, a) - mean over a' of A(s, a'); value (B, 1)."""
    return value + advantage - advantage.mean(dim=-1, keepdim=True)


def _hidden(width_in: int, width_out: int, batch_norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = [nn.Linear(width_in, width_out)]
    if batch_norm:
        layers.append(nn.BatchNorm1d(width_out))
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
                    convolutions.append(nn.BatchNorm1d(out))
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
    """(networks in eval mode, metadata) from a checkpoint file; ValueError if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'checkpoint {path} does not exist')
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


# --- inference ----------------------------------------------------------------------------


def _folded_linear(linear: nn.Linear, norm: nn.BatchNorm1d | None) -> tuple[np.ndarray, ...]:
    """(W, b) of Linear followed by an eval-mode BatchNorm1d, as one affine map."""
    weight = linear.weight.detach().double().numpy()
    bias = linear.bias.detach().double().numpy()
    if norm is not None:
        scale = (norm.weight.detach().double() /
                 torch.sqrt(norm.running_var.double() + norm.eps)).numpy()
        shift = norm.bias.detach().double().numpy() - norm.running_mean.double().numpy() * scale
        weight, bias = weight * scale[:, None], bias * scale + shift
    return weight, bias


def fold_rod_network(rod: RodNetwork) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rod network without convolutions as affine maps with ReLU between them."""
    modules = list(rod.hidden)
    affine = []
    for index, module in enumerate(modules):
        if isinstance(module, nn.Linear):
            following = modules[index + 1] if index + 1 < len(modules) else None
            norm = following if isinstance(following, nn.BatchNorm1d) else None
            affine.append(_folded_linear(module, norm))
    first_weight, first_bias = affine[0]  # masked inputs: zero columns
    affine[0] = (first_weight * rod.input_mask.double().numpy(), first_bias)
    if rod.config.output == 'regression':  # regression_scores is linear in the head
        slide_weight, slide_bias = _folded_linear(rod.slide, None)
        spin_weight, spin_bias = _folded_linear(rod.spin, None)
        positions = rod.positions.double().numpy()
        constant = np.repeat(-0.5 * positions ** 2, SPIN_COUNT)
        by_position = np.repeat(positions, SPIN_COUNT)[:, None]
        weight = by_position * slide_weight + np.tile(spin_weight, (len(positions), 1))
        bias = (by_position[:, 0] * slide_bias[0] + np.tile(spin_bias, len(positions))
                + constant)
        affine.append((weight, bias))
        return [(w.astype(np.float32), b.astype(np.float32)) for w, b in affine]
    weight, bias = _folded_linear(rod.advantage, None)
    if rod.value is not None:  # eq. 4.3 is linear in the last features: fold it in
        value_weight, value_bias = _folded_linear(rod.value, None)
        weight = weight - weight.mean(axis=0) + value_weight
        bias = bias - bias.mean() + value_bias
    affine.append((weight, bias))
    return [(w.astype(np.float32), b.astype(np.float32)) for w, b in affine]


class InferencePolicy:
    """Greedy choices of trained networks for one state at a time, as fast as possible.

    Fully connected networks run as folded numpy matrices (batch norm and eq. 4.3 folded
    in); networks with convolutions run in torch's inference mode on one thread.
    """

    def __init__(self, networks: QNetworks) -> None:
        networks.eval()
        self.networks = networks
        self.config = networks.config
        self._affine = None if self.config.convolution else [
            fold_rod_network(rod) for rod in networks.rods]

    def q_values(self, state: np.ndarray) -> list[np.ndarray]:
        """The Q-values of every rod for one flat float32 state."""
        if self._affine is None:
            with torch.inference_mode():
                tensor = torch.from_numpy(np.asarray(state, dtype=np.float32))[None]
                return [q[0].numpy() for q in self.networks(tensor)]
        values = []
        for layers in self._affine:
            activation = state
            for weight, bias in layers[:-1]:
                activation = weight @ activation
                activation += bias
                np.maximum(activation, 0.0, out=activation)
            weight, bias = layers[-1]
            values.append(weight @ activation + bias)
        return values

    def choose(self, state: np.ndarray) -> np.ndarray:
        """(4,) int64 greedy choices for one state."""
        return np.array([int(np.argmax(q)) for q in self.q_values(state)], dtype=np.int64)
