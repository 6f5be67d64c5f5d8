"""The rod networks' architecture (NetworkConfig), their torch-free checkpoint and numpy
inference: everything a table computer needs to play a trained network, without torch.

The networks themselves (thesis Figure 4.1) are torch modules in foosball_agents.networks,
which training uses and which writes `.pt` checkpoints. A table's agents load an exported
checkpoint instead, one `.npz` file numpy reads (networks.export_checkpoint writes it from a
`.pt`; `python -m foosball_learning.export` from the command line):

    header      0-d unicode array: JSON {format: EXPORT_FORMAT, network: NetworkConfig,
                action_counts: [4 ints], metadata: the .pt's metadata}
    rods.R....  every array of the networks' torch state_dict, under its own name and dtype

`InferencePolicy` folds batch norm and the dueling sum (eq. 4.3) into plain matrices and
answers one state at a time with numpy, several times faster than torch for one state (the
120 Hz loop's case); convolutions (4.1.10) run as numpy cross-correlations.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from foosball_agents.encoding import ACTION_MODES, FRAME_SIZE, OWN_TARGET_INPUTS
from foosball_core.config import ConfigError, config_from_mapping
from foosball_core.table import ROD_COUNT

__all__ = [
    'BATCH_NORM_EPS',
    'CHECKPOINT_FORMAT',
    'EXPORT_FORMAT',
    'LAYOUTS',
    'InferencePolicy',
    'NetworkConfig',
    'NetworkWeights',
    'fold_rod',
    'load_exported',
    'rod_shapes',
    'save_exported',
]

CHECKPOINT_FORMAT = 'foosball-qnetworks/1'  # the torch checkpoint (networks.save_checkpoint)
EXPORT_FORMAT = 'foosball-qnetworks-npz/1'  # its numpy export (save_exported)
OUTPUTS = ('q', 'regression')
SPIN_COUNT = 3  # AVOID, BLOCK, SHOOT: absolute choice = SPIN_COUNT * position + spin
INTERCEPT_INPUTS = 2 * ROD_COUNT  # NetworkConfig.intercepts: IB's slide and spin per rod
BATCH_NORM_EPS = 1e-5  # torch.nn.BatchNorm1d's default, which the networks use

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


# --- the layout of the weights ------------------------------------------------------------


def _stack_shapes(prefix: str, weight_shapes: Sequence[tuple[int, ...]],
                  batch_norm: bool) -> dict[str, tuple[int, ...]]:
    """State-dict shapes of an nn.Sequential of [layer, (BatchNorm1d), ReLU] blocks."""
    shapes: dict[str, tuple[int, ...]] = {}
    step = 3 if batch_norm else 2
    for block, weight_shape in enumerate(weight_shapes):
        layer, width = f'{prefix}.{step * block}', (weight_shape[0],)
        shapes[f'{layer}.weight'], shapes[f'{layer}.bias'] = weight_shape, width
        if batch_norm:
            norm = f'{prefix}.{step * block + 1}'
            for name in ('weight', 'bias', 'running_mean', 'running_var'):
                shapes[f'{norm}.{name}'] = width
            shapes[f'{norm}.num_batches_tracked'] = ()
    return shapes


def rod_shapes(config: NetworkConfig, actions: int) -> dict[str, tuple[int, ...]]:
    """The state_dict of one networks.RodNetwork: parameter name -> shape (what the torch
    module holds, derived from the config alone, so that an export is checked before use)."""
    channels, convolutions = FRAME_SIZE, []
    if config.convolution:
        for kernel, out in zip(config.conv_kernels, config.conv_channels, strict=True):
            convolutions.append((out, channels, kernel))
            channels = out
    width = channels * config.frames if config.convolution else config.input_size
    hidden = []
    for out in config.layers:
        hidden.append((out, width))
        width = out
    shapes = {**_stack_shapes('convolutions', convolutions, config.batch_norm),
              **_stack_shapes('hidden', hidden, config.batch_norm)}
    if config.output == 'regression':
        shapes.update({'slide.weight': (1, width), 'slide.bias': (1,),
                       'spin.weight': (SPIN_COUNT, width), 'spin.bias': (SPIN_COUNT,),
                       'positions': (actions // SPIN_COUNT,)})
    else:
        shapes.update({'advantage.weight': (actions, width), 'advantage.bias': (actions,)})
        if config.dueling:
            shapes.update({'value.weight': (1, width), 'value.bias': (1,)})
    return shapes


@dataclass(frozen=True)
class NetworkWeights:
    """The four rod networks as numpy arrays: what a checkpoint holds, torch or not.

    rods: per rod its state_dict (networks.RodNetwork's parameter names, e.g. 'hidden.0.weight')
    """

    config: NetworkConfig
    action_counts: tuple[int, ...]
    rods: tuple[dict[str, np.ndarray], ...]
    metadata: dict[str, Any] = field(default_factory=dict)

    def check(self, where: str = 'networks') -> NetworkWeights:
        """Itself, if every rod holds exactly the arrays its config needs (ValueError naming
        `where` and the first difference otherwise)."""
        if len(self.action_counts) != ROD_COUNT or len(self.rods) != ROD_COUNT:
            raise ValueError(f'{where}: need {ROD_COUNT} rods, got action counts '
                             f'{list(self.action_counts)} and {len(self.rods)} rods')
        for rod, (arrays, actions) in enumerate(zip(self.rods, self.action_counts,
                                                    strict=True)):
            expected = rod_shapes(self.config, actions)
            if set(arrays) != set(expected):
                raise ValueError(f'{where}: rod {rod} holds {sorted(set(arrays) ^ set(expected))}'
                                 f' not as its config needs')
            for name, shape in expected.items():
                if arrays[name].shape != shape:
                    raise ValueError(f'{where}: rods.{rod}.{name} has shape '
                                     f'{arrays[name].shape}, its config needs {shape}')
        return self


def save_exported(path: str | Path, weights: NetworkWeights) -> Path:
    """Write the weights as one .npz (module docstring), atomically; the metadata must be
    JSON (ValueError otherwise)."""
    path = Path(path)
    if path.suffix != '.npz':
        raise ValueError(f'{path}: an exported checkpoint is a .npz file')
    weights.check(str(path))
    header = {'format': EXPORT_FORMAT, 'network': weights.config.to_dict(),
              'action_counts': list(weights.action_counts), 'metadata': weights.metadata}
    try:
        text = json.dumps(header)
    except TypeError as error:
        raise ValueError(f'{path}: the metadata is not JSON: {error}') from error
    arrays = {f'rods.{rod}.{name}': array for rod, named in enumerate(weights.rods)
              for name, array in named.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + '.partial')
    with open(partial, 'wb') as stream:  # a file object: savez would append '.npz'
        np.savez(stream, header=np.array(text), **arrays)
    partial.replace(path)
    return path


def load_exported(path: str | Path) -> NetworkWeights:
    """The weights of an exported checkpoint (ValueError if the file is not one)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'checkpoint {path} does not exist')
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        header = json.loads(str(arrays.pop('header')))
    except Exception as error:  # zipfile, numpy and json raise many types for a bad file
        raise ValueError(f'{path} is not a readable exported checkpoint: {error}') from error
    if not isinstance(header, dict) or header.get('format') != EXPORT_FORMAT:
        raise ValueError(f'{path} is not a {EXPORT_FORMAT} checkpoint')
    rods: list[dict[str, np.ndarray]] = [{} for _ in range(ROD_COUNT)]
    for key, array in arrays.items():
        _, rod, name = key.split('.', 2)
        if not rod.isdigit() or int(rod) >= ROD_COUNT:
            raise ValueError(f'{path}: unexpected array {key!r}')
        rods[int(rod)][name] = array
    config = NetworkConfig.from_dict(header['network'], f'{path}: network')
    return NetworkWeights(config, tuple(int(n) for n in header['action_counts']),
                          tuple(rods), header.get('metadata', {})).check(str(path))


# --- inference ----------------------------------------------------------------------------

Affine = tuple[np.ndarray, np.ndarray]


def _folded(arrays: Mapping[str, np.ndarray], layer: str, norm: str | None) -> Affine:
    """(W, b) in float64 of a Linear or Conv1d followed by an eval-mode BatchNorm1d, as one
    map: W * scale per output, b * scale + shift."""
    weight = arrays[f'{layer}.weight'].astype(np.float64)
    bias = arrays[f'{layer}.bias'].astype(np.float64)
    if norm is not None:
        scale = (arrays[f'{norm}.weight'].astype(np.float64)
                 / np.sqrt(arrays[f'{norm}.running_var'].astype(np.float64) + BATCH_NORM_EPS))
        shift = (arrays[f'{norm}.bias'].astype(np.float64)
                 - arrays[f'{norm}.running_mean'].astype(np.float64) * scale)
        scale_out = scale.reshape(-1, *(1,) * (weight.ndim - 1))
        weight, bias = weight * scale_out, bias * scale + shift
    return weight, bias


def _folded_stack(arrays: Mapping[str, np.ndarray], prefix: str, blocks: int,
                  batch_norm: bool) -> list[Affine]:
    step = 3 if batch_norm else 2
    return [_folded(arrays, f'{prefix}.{step * block}',
                    f'{prefix}.{step * block + 1}' if batch_norm else None)
            for block in range(blocks)]


def _as_float32(affine: list[Affine]) -> list[Affine]:
    return [(w.astype(np.float32), b.astype(np.float32)) for w, b in affine]


def fold_rod(config: NetworkConfig, arrays: Mapping[str, np.ndarray]) -> list[Affine]:
    """One rod's fully connected part as float32 affine maps with ReLU between them: batch
    norm folded into each layer, eq. 4.3 (or the regression scores) into the last one, the
    masked inputs as zero columns of the first (that last only without convolutions)."""
    affine = _folded_stack(arrays, 'hidden', len(config.layers), config.batch_norm)
    if not config.convolution:
        first_weight, first_bias = affine[0]  # masked inputs: zero columns
        affine[0] = (first_weight * config.input_mask().astype(np.float64), first_bias)
    if config.output == 'regression':  # networks.RodNetwork.regression_scores is linear
        slide_weight, slide_bias = _folded(arrays, 'slide', None)
        spin_weight, spin_bias = _folded(arrays, 'spin', None)
        positions = arrays['positions'].astype(np.float64)
        constant = np.repeat(-0.5 * positions ** 2, SPIN_COUNT)
        by_position = np.repeat(positions, SPIN_COUNT)[:, None]
        weight = by_position * slide_weight + np.tile(spin_weight, (len(positions), 1))
        bias = (by_position[:, 0] * slide_bias[0] + np.tile(spin_bias, len(positions))
                + constant)
        affine.append((weight, bias))
        return _as_float32(affine)
    weight, bias = _folded(arrays, 'advantage', None)
    if config.dueling:  # eq. 4.3 is linear in the last features: fold it in
        value_weight, value_bias = _folded(arrays, 'value', None)
        weight = weight - weight.mean(axis=0) + value_weight
        bias = bias - bias.mean() + value_bias
    affine.append((weight, bias))
    return _as_float32(affine)


def fold_rod_convolutions(config: NetworkConfig,
                          arrays: Mapping[str, np.ndarray]) -> list[Affine]:
    """One rod's convolutions as float32 (kernel (out, in, k), bias) pairs, batch norm
    folded in; empty without convolutions."""
    if not config.convolution:
        return []
    return _as_float32(_folded_stack(arrays, 'convolutions', len(config.conv_kernels),
                                     config.batch_norm))


def _convolve_same(series: np.ndarray, kernel: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """torch's Conv1d(padding='same') of one (in, T) series: (out, T), left pad (k - 1) // 2."""
    size = kernel.shape[2]
    left = (size - 1) // 2
    padded = np.pad(series, ((0, 0), (left, size - 1 - left)))
    windows = np.lib.stride_tricks.sliding_window_view(padded, size, axis=1)  # (in, T, k)
    return np.einsum('oik,itk->ot', kernel, windows, optimize=True) + bias[:, None]


def _relu_layer(layer: Affine, activation: np.ndarray) -> np.ndarray:
    """max(W a + b, 0), computed in the product's own buffer."""
    weight, bias = layer
    output = weight @ activation
    output += bias
    np.maximum(output, 0.0, out=output)
    return output


def _head(layers: list[Affine], activation: np.ndarray) -> np.ndarray:
    """A rod's remaining layers: ReLU layers, then the last affine map (its Q-values)."""
    for layer in layers[:-1]:
        activation = _relu_layer(layer, activation)
    weight, bias = layers[-1]
    return weight @ activation + bias


class InferencePolicy:
    """Greedy choices of trained networks for one state at a time, as fast as possible:
    folded numpy matrices (batch norm and eq. 4.3 folded in), no torch."""

    def __init__(self, weights: NetworkWeights) -> None:
        self.weights = weights
        self.config = weights.config
        self.action_counts = weights.action_counts
        self.metadata = weights.metadata
        self._affine = [fold_rod(self.config, rod) for rod in weights.rods]
        self._convolutions = [fold_rod_convolutions(self.config, rod) for rod in weights.rods]
        self._mask = self.config.input_mask()
        # Without convolutions every rod's first layer reads the same state: one product for
        # all four (each output row the same dot product as alone, so the same to the bit).
        self._first: Affine | None = None
        self._first_slices: list[slice] = []  # each rod's rows of the stacked first layer
        if not self.config.convolution and all(len(layers) > 1 for layers in self._affine):
            self._first = (np.vstack([layers[0][0] for layers in self._affine]),
                           np.concatenate([layers[0][1] for layers in self._affine]))
            starts = np.cumsum([0] + [len(layers[0][1]) for layers in self._affine])
            self._first_slices = [slice(start, end) for start, end in pairwise(starts)]
            self._after_first = [layers[1:] for layers in self._affine]

    def _convolved(self, state: np.ndarray, convolutions: list[Affine]) -> np.ndarray:
        """The convolutions' output, flattened as torch's flatten(1): the fully connected
        part's input."""
        series = (state * self._mask).reshape(self.config.frames, FRAME_SIZE).T
        for kernel, bias in convolutions:
            series = np.maximum(_convolve_same(series, kernel, bias), 0.0)
        return series.astype(np.float32).ravel()

    def q_values(self, state: np.ndarray) -> list[np.ndarray]:
        """The Q-values of every rod for one flat float32 state."""
        if self._first is not None:  # the 120 Hz loop's case: the first layers stacked
            first = _relu_layer(self._first, state)
            return [_head(layers, first[rod_slice])
                    for layers, rod_slice in zip(self._after_first, self._first_slices,
                                                 strict=True)]
        return [_head(layers, self._convolved(state, convolutions) if convolutions else state)
                for layers, convolutions in zip(self._affine, self._convolutions, strict=True)]

    def choose(self, state: np.ndarray) -> np.ndarray:
        """(4,) int64 greedy choices for one state."""
        return np.array([int(np.argmax(q)) for q in self.q_values(state)], dtype=np.int64)
