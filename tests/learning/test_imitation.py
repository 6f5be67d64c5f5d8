"""DAgger: expert labels in the networks' action space, and a short run end to end."""

from __future__ import annotations

import copy
import csv

import numpy as np
import pytest
import torch

from foosball_agents.encoding import ActionCodec, ObservationEncoder
from foosball_agents.learned import InterceptInputs
from foosball_agents.networks import NetworkConfig, QNetworks, load_checkpoint
from foosball_agents.registry import make_agent
from foosball_core.table import ROD_COUNT, load_table
from foosball_evaluation.fidelity import sample_states
from foosball_learning.imitation import DAggerConfig, Mirror, fit, train
from foosball_sim.match import run_match


@pytest.fixture(scope='module')
def table():
    return load_table()


@pytest.mark.parametrize('mode', ['absolute', 'relative'])
def test_action_codec_labels_decode_to_the_same_targets(table, mode):
    codec = ActionCodec(table, mode)
    rng = np.random.default_rng(0)
    for _ in range(50):
        current = rng.uniform(-0.5, 0.5, ROD_COUNT) * table.slide_travel
        choices = np.array([rng.integers(count) for count in codec.nvec])
        slide, spin = codec.decode(choices, current)
        again = codec.encode(slide, spin, current)
        # The same targets again (a clamped relative move may equal another choice's).
        assert np.allclose(codec.decode(again, current)[0], slide)
        assert np.array_equal(codec.decode(again, current)[1], spin)


def test_action_codec_rounds_a_target_to_the_nearest_centimetre(table):
    codec = ActionCodec(table, 'absolute')
    spins = table.spin_presets
    choices = codec.encode(np.array([0.0134, -0.0251, 0.0, 0.0]),
                           np.array([spins.shoot, spins.avoid, spins.block, 0.1]),
                           np.zeros(ROD_COUNT))
    slide, spin = codec.decode(choices, np.zeros(ROD_COUNT))
    np.testing.assert_allclose(slide, [0.01, -0.03, 0.0, 0.0])
    assert spin.tolist() == [spins.shoot, spins.avoid, spins.block, spins.block]


def test_config_refuses_unknown_options_and_agents():
    with pytest.raises(ValueError, match='unknown options'):
        DAggerConfig.from_dict({'algorithm': 'dagger', 'itrations': 3})
    with pytest.raises(ValueError, match='unknown agent'):
        DAggerConfig.from_dict({'expert': 'alphafoos'})
    with pytest.raises(ValueError, match='min_gain'):  # refused before any game is played
        DAggerConfig.from_dict({'expert': 'sb', 'expert_params': {'min_gain': 0.1}})


@pytest.mark.slow
def test_fit_learns_choices_that_follow_the_state(table):
    """Cross-entropy on the Q outputs: labels that are a function of the state are learnt."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    config = NetworkConfig(layers=(32,), action_mode='absolute', output='q')
    networks = QNetworks.for_table(config, table)
    data = _labelled_states(rng, config.input_size)
    data['choices'] = np.stack([np.where(data['states'][:, rod] > 0, 3 * rod + 1, 2)
                                for rod in range(ROD_COUNT)], axis=1).astype(np.int64)
    optimizer = torch.optim.Adam(networks.parameters(), lr=3e-3)
    first = fit(networks, optimizer, {key: value[:200] for key, value in data.items()},
                DAggerConfig(network=config, epochs=1, batch_size=128, mirror=False), rng)
    fitted = fit(networks, optimizer, data,
                 DAggerConfig(network=config, epochs=15, batch_size=128, mirror=False), rng)
    assert fitted['loss'] < first['loss']
    predicted = networks.greedy(torch.from_numpy(data['states'][:500])).numpy()
    assert (predicted == data['choices'][:500]).mean() > 0.9


@pytest.mark.slow
def test_fit_regresses_slides_and_classifies_spins(table):
    """The regression output learns a slide that follows the state and the spin presets;
    its greedy choice is then the position nearest the target with the labelled spin."""
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    config = NetworkConfig(layers=(64,), action_mode='absolute', output='regression')
    networks = QNetworks.for_table(config, table)
    data = _labelled_states(rng, config.input_size)
    data['slides'] = np.tanh(data['states'][:, :ROD_COUNT]).astype(np.float32)
    data['spins'] = (data['states'][:, ROD_COUNT:2 * ROD_COUNT] > 0).astype(np.int64) * 2
    fitted = fit(networks, torch.optim.Adam(networks.parameters(), lr=3e-3), data,
                 DAggerConfig(network=config, epochs=20, batch_size=128, mirror=False), rng)
    assert fitted['accuracy'] > 0.8 and fitted['slide_error'] < 0.25  # means over all epochs
    decoder = ActionCodec(table, 'absolute')
    chosen = networks.greedy(torch.from_numpy(data['states'][:300])).numpy()
    slide_hits, spin_hits = 0, 0
    for row, choices in enumerate(chosen):
        slide, spin = decoder.decode(choices, np.zeros(ROD_COUNT))
        slide_hits += np.sum(np.abs(slide / decoder.travel - data['slides'][row]) < 0.2)
        spin_hits += np.sum(spin == table.spin_presets.as_array()[data['spins'][row]])
    assert slide_hits > 0.8 * chosen.size and spin_hits > 0.8 * chosen.size


def _labelled_states(rng, size: int, count: int = 2000) -> dict[str, np.ndarray]:
    """Random states with placeholder labels of every kind fit reads."""
    return {'states': rng.normal(size=(count, size)).astype(np.float32),
            'choices': np.zeros((count, ROD_COUNT), dtype=np.int64),
            'slides': np.zeros((count, ROD_COUNT), dtype=np.float32),
            'spins': np.zeros((count, ROD_COUNT), dtype=np.int64)}


@pytest.mark.slow
def test_a_short_run_trains_resumes_and_leaves_a_playable_checkpoint(tmp_path, table):
    options = {
        'algorithm': 'dagger', 'seed': 1, 'expert': 'sb', 'opponents': ['sb'],
        'network': {'layers': [16], 'action_mode': 'absolute'},
        'iterations': 2, 'games_per_iteration': 2, 'game_seconds': 1.0,
        'expert_share': [1.0, 0.0], 'epochs': 2, 'batch_size': 64,
        'eval_games': 1, 'eval_seconds': 1.0, 'workers': 1, 'torch_threads': 1,
    }
    run_dir = tmp_path / 'run'
    train(options, run_dir, progress=False)
    with pytest.raises(FileExistsError, match='resume'):
        train(options, run_dir, progress=False)
    # An interruption before the second iteration's data was saved: resume redoes only it.
    first = (run_dir / 'data' / 'iteration_000.npz').read_bytes()
    (run_dir / 'data' / 'iteration_001.npz').unlink()
    latest = train(options, run_dir, resume=True, progress=False)
    assert (run_dir / 'data' / 'iteration_000.npz').read_bytes() == first
    with open(run_dir / 'log.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert [row['iteration'] for row in rows] == ['0', '1']
    steps = 2 * round(1.0 * table.physics.rate)
    assert [int(row['step']) for row in rows] == [steps, 2 * steps]
    assert float(rows[1]['expert_share']) == 0.0 and rows[0]['sb_win_rate'] != ''
    assert (run_dir / 'plots' / 'loss.png').is_file()
    assert sorted(path.name for path in (run_dir / 'data').iterdir()) == [
        'iteration_000.npz', 'iteration_001.npz']
    _, metadata = load_checkpoint(latest)
    assert metadata['algorithm'] == 'dagger' and metadata['iteration'] == 1
    agent = make_agent('dqn', table, {'checkpoint': str(latest)})
    record = run_match(agent, make_agent('sb', table), seed=2, table=table, time_limit=0.5)
    assert record.steps == round(0.5 * table.physics.rate)


def _mirror_observation(observation, width: float):
    """The observation of the same situation mirrored across the table's long axis."""
    mirrored = copy.deepcopy(observation)
    mirrored.ball_position[1] = width - observation.ball_position[1]
    mirrored.ball_velocity[1] = -observation.ball_velocity[1]
    for joints in (mirrored.own, mirrored.opponent):
        joints.slide[:] = -joints.slide
        joints.slide_velocity[:] = -joints.slide_velocity
    mirrored.targets.slide[:] = -observation.targets.slide
    return mirrored


def test_mirror_matches_the_inputs_of_the_mirrored_situation(table):
    """Mirror's sign flips equal encoding the mirrored situation, intercepts included, and
    the mirrored expert choice is the choice for the mirrored situation."""
    config = NetworkConfig(layers=(8,), action_mode='absolute', output='regression',
                           intercepts=True)
    encoder, intercepts = ObservationEncoder(table), InterceptInputs(table)
    labels = ActionCodec(table, 'absolute')
    mirror = Mirror(config, labels.nvec.tolist())
    blocker = make_agent('ib', table)
    for observation in sample_states(table, 25, seed=8):
        observation.targets.slide[:] = observation.own.slide  # a consistent command
        flipped = _mirror_observation(observation, table.field.width)
        state, flipped_state = (
            np.concatenate([encoder.from_observation(o), intercepts(o)])
            for o in (observation, flipped))
        targets = blocker.act(observation)
        batch = {'states': torch.from_numpy(state[None]),
                 'slides': torch.from_numpy(targets.slide[None] / table.slide_travel),
                 'spins': torch.from_numpy(labels.spin_index(targets.spin)[None]),
                 'choices': torch.from_numpy(labels.encode(targets.slide, targets.spin,
                                                           observation.own.slide)[None])}
        both = mirror(batch)
        np.testing.assert_allclose(both['states'][1].numpy(), flipped_state, atol=1e-6)
        flipped_targets = blocker.act(flipped)
        np.testing.assert_allclose(both['slides'][1].numpy(),
                                   flipped_targets.slide / table.slide_travel, atol=1e-9)
        assert both['choices'][1].tolist() == labels.encode(
            flipped_targets.slide, flipped_targets.spin, flipped.own.slide).tolist()


@pytest.mark.slow
@pytest.mark.parametrize('name', ['learned.yaml', 'learned_ea.yaml'])
def test_the_learned_agent_config_trains_through_foosball_train(tmp_path, name):
    """config/train/learned.yaml (and learned_ea.yaml, its second round) is valid, and
    `foosball train` dispatches it to DAgger (shrunk with --set to one short iteration, SB as
    the teacher)."""
    from foosball_bringup.cli import main
    from foosball_core.table import config_dir

    run_dir = tmp_path / 'learned'
    assert main(['train', str(config_dir() / 'train' / name), '--run-dir',
                 str(run_dir), '--no-progress', '--set', 'iterations=1', 'expert=sb',
                 'expert_params={}',
                 'games_per_iteration=1', 'game_seconds=0.5', 'eval_games=0', 'workers=1',
                 'epochs=1']) == 0
    _, metadata = load_checkpoint(run_dir / 'checkpoints' / 'latest.pt')
    assert metadata['algorithm'] == 'dagger'
    assert metadata['config']['network']['intercepts'] is True
