"""The torch-free checkpoint (.npz, foosball_agents.inference): the committed exports decide
exactly as their torch checkpoints, exports round-trip, bad files are refused, and every
registered agent builds and decides with torch, pymunk, Ray and Gymnasium unimportable."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT

from foosball_agents.inference import (
    EXPORT_FORMAT,
    InferencePolicy,
    NetworkConfig,
    NetworkWeights,
    load_exported,
    rod_shapes,
    save_exported,
)
from foosball_agents.registry import AGENT_NAMES, load_agent_params, make_agent
from foosball_core.table import load_table

MODELS = REPO_ROOT / 'models'
# models/<name>.pt and its export models/<name>.npz
COMMITTED = ['learned', 'guided_student', 'ppo_residual']
# What the table computer does not install (design brief: agents never load them).
TABLE_ABSENT = ('torch', 'pymunk', 'ray', 'gymnasium', 'pettingzoo')

CONFIGS = [
    NetworkConfig(layers=(32, 16), action_mode='relative'),
    NetworkConfig(layers=(32,), dueling=False, batch_norm=False, action_mode='absolute'),
    NetworkConfig(layers=(16,), frames=6, convolution=True, conv_channels=(4, 4, 8, 8),
                  own_targets=False),
    NetworkConfig(layers=(16, 8), action_mode='absolute', output='regression'),
    NetworkConfig(layers=(16,), action_mode='absolute', output='regression', frames=2,
                  own_targets=False, intercepts=True),
    NetworkConfig(layers=(16,), action_mode='residual', intercepts=True),
]
CONFIG_IDS = ['dueling', 'plain', 'convolution', 'regression', 'masked', 'residual']


@pytest.fixture(scope='module')
def table():
    return load_table()


def states(config: NetworkConfig, count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=config.input_size).astype(np.float32) for _ in range(count)]


def trained_networks(config: NetworkConfig, table, seed: int = 0):
    """Torch networks with non-trivial batch norm statistics, as training leaves them."""
    torch = pytest.importorskip('torch')
    from foosball_agents.networks import QNetworks

    torch.manual_seed(seed)
    networks = QNetworks.for_table(config, table)
    networks.train()
    with torch.no_grad():
        for _ in range(3):
            networks(torch.randn(64, config.input_size) * 2 + 0.5)
    networks.eval()
    return networks


# --- the committed exports ------------------------------------------------------------------


@pytest.mark.parametrize('name', COMMITTED)
def test_the_committed_export_holds_its_checkpoints_weights_and_metadata(name):
    """models/<name>.npz is the export of models/<name>.pt as committed (re-export after
    changing a .pt: python -m foosball_learning.export models/<name>.pt)."""
    pytest.importorskip('torch')
    from foosball_agents.networks import load_checkpoint, network_weights

    networks, metadata = load_checkpoint(MODELS / f'{name}.pt')
    expected = network_weights(networks, metadata)
    exported = load_exported(MODELS / f'{name}.npz')
    assert exported.config == expected.config
    assert exported.action_counts == expected.action_counts
    assert exported.metadata == json.loads(json.dumps(metadata))
    for got, want in zip(exported.rods, expected.rods, strict=True):
        assert got.keys() == want.keys()
        for key, array in want.items():
            assert got[key].dtype == array.dtype and np.array_equal(got[key], array), key


@pytest.mark.parametrize('name', COMMITTED)
def test_the_committed_export_decides_bit_identically_to_its_checkpoint(table, name):
    """Same Q-values to the bit (the same folded float32 matrices), so the same choices."""
    pytest.importorskip('torch')
    from foosball_agents import networks

    from_torch = networks.InferencePolicy(*networks.load_checkpoint(MODELS / f'{name}.pt'))
    from_export = InferencePolicy(load_exported(MODELS / f'{name}.npz'))
    for state in states(from_export.config, 300, seed=11):
        for got, want in zip(from_export.q_values(state), from_torch.q_values(state),
                             strict=True):
            assert np.array_equal(got, want)


def test_dqn_and_learned_play_the_same_targets_from_the_export_and_the_checkpoint(table):
    pytest.importorskip('torch')
    from foosball_evaluation.fidelity import sample_states

    observations = sample_states(table, 30, seed=5)
    for agent in ('dqn', 'learned'):
        default = make_agent(agent, table, load_agent_params(agent))
        assert default.path.name == 'learned.npz'
        torch_agent = make_agent(agent, table, {'checkpoint': 'models/learned.pt'})
        for observation in observations:
            got, want = default.act(observation), torch_agent.act(observation)
            np.testing.assert_array_equal(got.slide, want.slide)
            np.testing.assert_array_equal(got.spin, want.spin)


# --- export and load ------------------------------------------------------------------------


@pytest.mark.parametrize('config', CONFIGS, ids=CONFIG_IDS)
def test_an_export_round_trips_and_decides_as_the_torch_networks(tmp_path, table, config):
    """Fully connected: bit-identical to networks.InferencePolicy. Convolutions (torch there,
    numpy here): the networks' own Q-values within 1e-5, the same choices on these states."""
    torch = pytest.importorskip('torch')
    from foosball_agents import networks as torch_networks

    networks = trained_networks(config, table)
    checkpoint = torch_networks.save_checkpoint(tmp_path / 'net.pt', networks,
                                                {'note': 'test', 'step': 3})
    path = torch_networks.export_checkpoint(checkpoint)
    assert path == tmp_path / 'net.npz'
    weights = load_exported(path)
    assert weights.config == config and weights.metadata == {'note': 'test', 'step': 3}
    policy, reference = InferencePolicy(weights), torch_networks.InferencePolicy(networks)
    for state in states(config, 20, seed=2):
        with torch.no_grad():
            expected = [q[0].numpy() for q in networks(torch.from_numpy(state)[None])]
        values = policy.q_values(state)
        if config.convolution:
            for got, want in zip(values, expected, strict=True):
                np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        else:
            for got, want in zip(values, reference.q_values(state), strict=True):
                assert np.array_equal(got, want)
        assert policy.choose(state).tolist() == [int(np.argmax(q)) for q in expected]
    reloaded, metadata = torch_networks.load_checkpoint(path)  # an export loads into torch
    assert metadata == weights.metadata
    for got, want in zip(reloaded.state_dict().values(), networks.state_dict().values(),
                         strict=True):
        assert torch.equal(got, want)


@pytest.mark.parametrize('config', CONFIGS, ids=CONFIG_IDS)
def test_rod_shapes_are_the_torch_modules_state(table, config):
    networks = trained_networks(config, table)
    for rod, actions in zip(networks.rods, networks.action_counts, strict=True):
        assert {name: tuple(t.shape) for name, t in rod.state_dict().items()} == \
            rod_shapes(config, actions)


def test_the_export_command_writes_beside_the_checkpoint_or_where_told(tmp_path, table,
                                                                       capsys):
    pytest.importorskip('torch')
    from foosball_agents.networks import save_checkpoint
    from foosball_learning.export import main

    networks = trained_networks(CONFIGS[0], table)
    first = save_checkpoint(tmp_path / 'a.pt', networks)
    second = save_checkpoint(tmp_path / 'b.pt', networks)
    assert main([str(first), str(second)]) == 0
    assert (tmp_path / 'a.npz').is_file() and (tmp_path / 'b.npz').is_file()
    assert main([str(first), '-o', str(tmp_path / 'out' / 'c.npz')]) == 0
    assert load_exported(tmp_path / 'out' / 'c.npz').config == CONFIGS[0]
    assert main([str(first), str(second), '-o', str(tmp_path / 'c.npz')]) == 1
    assert main([str(tmp_path / 'missing.pt')]) == 1
    assert 'missing.pt' in capsys.readouterr().err


def test_damaged_foreign_or_mismatched_exports_are_refused_with_their_name(tmp_path):
    damaged = tmp_path / 'damaged.npz'
    damaged.write_bytes(b'not a checkpoint')
    with pytest.raises(ValueError, match=r'damaged\.npz'):
        load_exported(damaged)
    foreign = tmp_path / 'foreign.npz'
    np.savez(foreign, header=np.array(json.dumps({'format': 'other'})))
    with pytest.raises(ValueError, match=EXPORT_FORMAT):
        load_exported(foreign)
    with pytest.raises(FileNotFoundError):
        load_exported(tmp_path / 'missing.npz')
    weights = load_exported(MODELS / 'ppo_residual.npz')
    rods = [dict(rod) for rod in weights.rods]
    rods[2]['hidden.0.weight'] = rods[2]['hidden.0.weight'][:, :-1]
    with pytest.raises(ValueError, match=r'rods\.2\.hidden\.0\.weight has shape'):
        save_exported(tmp_path / 'bad.npz', NetworkWeights(
            weights.config, weights.action_counts, tuple(rods), weights.metadata))
    with pytest.raises(ValueError, match='not JSON'):
        save_exported(tmp_path / 'bad.npz', NetworkWeights(
            weights.config, weights.action_counts, weights.rods, {'when': object()}))
    assert not list(tmp_path.glob('bad.npz*'))


# --- the table computer: no torch -----------------------------------------------------------

TORCH_FREE_SCRIPT = '''
import importlib.abc, sys

ABSENT = {absent!r}


class Absent(importlib.abc.MetaPathFinder):
    """Makes the table computer's missing packages unimportable."""

    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ABSENT:
            raise ImportError(f'{{name}} is not installed on the table computer')
        return None


sys.meta_path.insert(0, Absent())
try:
    import torch  # noqa: F401
except ImportError:
    pass
else:
    raise AssertionError('the block let torch in')

import numpy as np
from foosball_agents.registry import AGENT_NAMES, load_agent_params, make_agent
from foosball_core.table import Team, load_table
from foosball_core.types import JointState, Observation, RodTargets

table = load_table()
for name in AGENT_NAMES:
    agent = make_agent(name, table, load_agent_params(name), seed=1)
    for ball, velocity in (((0.6, 0.34), (0.0, 0.0)), ((0.3, 0.2), (-1.5, 0.4))):
        observation = Observation(Team.HOME, 0, 0.0, np.array(ball), np.array(velocity), True,
                                  JointState.zeros(), JointState.zeros(), RodTargets.hold(),
                                  0, 0)
        targets = agent.act(observation)
        assert np.all(np.isfinite(targets.slide)) and np.all(np.isfinite(targets.spin)), name
    print('decided', name, getattr(agent, 'path', ''))
loaded = sorted(m for m in sys.modules
                if m.split('.')[0] in ABSENT or m == 'foosball_agents.networks')
assert not loaded, loaded
'''


@pytest.mark.slow
def test_every_registered_agent_builds_and_decides_without_torch():
    """In a fresh interpreter where torch, pymunk, Ray, Gymnasium and PettingZoo raise
    ImportError, every agent of the registry is built from its config/agents YAML and
    decides; none of those packages, nor the torch networks module, is loaded."""
    result = subprocess.run([sys.executable, '-c', TORCH_FREE_SCRIPT.format(absent=TABLE_ABSENT)],
                            capture_output=True, text=True, timeout=300, cwd=Path.cwd())
    assert result.returncode == 0, result.stderr
    decided = [line.split()[1] for line in result.stdout.splitlines()
               if line.startswith('decided')]
    assert decided == list(AGENT_NAMES)
    assert 'learned.npz' in result.stdout  # dqn and learned played the export
