"""Rod Q-networks: layouts, checkpoints, folded inference and the 'dqn' agent that plays them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from foosball_agents.encoding import FRAME_SIZE, ActionCodec
from foosball_agents.forward_model import ForwardModel
from foosball_agents.networks import (
    LAYOUTS,
    InferencePolicy,
    NetworkConfig,
    QNetworks,
    load_checkpoint,
    save_checkpoint,
)
from foosball_agents.planners import fitness
from foosball_agents.registry import make_agent
from foosball_core.table import ROD_COUNT, load_table
from foosball_evaluation.fidelity import sample_states
from foosball_sim.match import run_match


@pytest.fixture(scope='module')
def table():
    return load_table()


def _trained_statistics(networks: QNetworks, inputs: int) -> None:
    """Give batch norm non-trivial running statistics, as training would."""
    networks.train()
    with torch.no_grad():
        for _ in range(3):
            networks(torch.randn(64, inputs) * 2 + 0.5)
    networks.eval()


def test_layout_index_picks_table_4_3_and_unknown_options_are_refused():
    assert NetworkConfig.from_dict({'layout': 7}).layers == (512, 512, 512, 512)
    assert NetworkConfig().layers == LAYOUTS[4] == (500, 400, 300, 200, 100)
    with pytest.raises(ValueError, match=r"network: unknown options \['layerz'\]; valid .*layers"):
        NetworkConfig.from_dict({'layerz': [4]})
    with pytest.raises(ValueError, match='layout'):
        NetworkConfig.from_dict({'layout': 12})


@pytest.mark.parametrize('config', [
    NetworkConfig(layers=(32, 16), action_mode='relative'),
    NetworkConfig(layers=(32,), dueling=False, action_mode='absolute'),
    NetworkConfig(layers=(16,), frames=6, convolution=True, conv_channels=(4, 4, 8, 8)),
    NetworkConfig(layers=(16, 8), action_mode='absolute', output='regression'),
    NetworkConfig(layers=(16,), action_mode='absolute', output='regression', frames=2,
                  own_targets=False, intercepts=True),
], ids=['dueling-relative', 'plain-absolute', 'convolution', 'regression', 'masked'])
@pytest.mark.slow
def test_checkpoint_round_trip_and_inference_match_torch(tmp_path, table, config):
    torch.manual_seed(0)
    networks = QNetworks.for_table(config, table)
    assert networks.action_counts == tuple(ActionCodec(table, config.action_mode).nvec)
    _trained_statistics(networks, config.input_size)
    path = save_checkpoint(tmp_path / 'net.pt', networks, {'note': 'test'})
    loaded, metadata = load_checkpoint(path)
    assert metadata == {'note': 'test'} and loaded.config == config
    state = np.random.default_rng(1).normal(size=config.input_size).astype(np.float32)
    with torch.no_grad():
        expected = [q[0].numpy() for q in networks(torch.from_numpy(state)[None])]
    policy = InferencePolicy(loaded)
    for got, want in zip(policy.q_values(state), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    assert policy.choose(state).tolist() == [int(np.argmax(q)) for q in expected]


def test_a_damaged_or_foreign_file_is_refused_with_its_name(tmp_path):
    damaged = tmp_path / 'damaged.pt'
    damaged.write_bytes(b'not a checkpoint')
    with pytest.raises(ValueError, match=r'damaged\.pt'):
        load_checkpoint(damaged)
    foreign = tmp_path / 'foreign.pt'
    torch.save({'weights': torch.zeros(2)}, foreign)
    with pytest.raises(ValueError, match='foosball-qnetworks'):
        load_checkpoint(foreign)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / 'missing.pt')


def test_dqn_agent_plays_a_checkpoint_within_the_rod_limits(tmp_path, table):
    torch.manual_seed(3)
    config = NetworkConfig(layers=(32, 32), frames=2, action_mode='relative')
    networks = QNetworks.for_table(config, table)
    _trained_statistics(networks, config.input_size)
    path = save_checkpoint(tmp_path / 'agent.pt', networks)
    agent = make_agent('dqn', table, {'checkpoint': str(path)})
    for observation in sample_states(table, 20, seed=2):
        targets = agent.act(observation)
        assert targets.slide.shape == targets.spin.shape == (ROD_COUNT,)
        assert np.all(np.abs(targets.slide) <= table.slide_travel + 1e-12)
        assert set(targets.spin.tolist()) <= set(table.spin_presets.as_array().tolist())
    assert agent.inputs.vector.shape == (2 * FRAME_SIZE,)
    record = run_match(agent, make_agent('sb', table), seed=4, table=table, time_limit=1.0)
    assert record.steps == round(1.0 * table.physics.rate)


def test_dqn_agent_names_a_missing_checkpoint(table):
    with pytest.raises(FileNotFoundError, match=r'nowhere\.pt'):
        make_agent('dqn', table, {'checkpoint': 'nowhere.pt'})


def test_regression_scores_pick_the_position_nearest_the_slide(table):
    """Whatever the spin scores, the greedy position is the one nearest the regressed slide,
    and the greedy spin the best-scored preset."""
    config = NetworkConfig(layers=(8,), action_mode='absolute', output='regression')
    rod = QNetworks.for_table(config, table).rods[1]
    positions = rod.positions.numpy()
    slide = torch.tensor([0.0, 0.31, -0.77, 1.0])
    spin = torch.tensor([[0.0, 1.0, 0.0], [5.0, 0.0, -1.0], [0.0, 0.0, 0.1], [-2.0, 3.0, 9.0]])
    choices = rod.regression_scores(slide, spin).argmax(dim=1).numpy()
    nearest = [int(np.abs(positions - value).argmin()) for value in slide.tolist()]
    assert (choices // 3).tolist() == nearest
    assert (choices % 3).tolist() == [1, 0, 2, 2]


def test_masked_own_targets_do_not_change_the_choice(table):
    """With own_targets off, the team's current targets are invisible to the networks."""
    torch.manual_seed(2)
    config = NetworkConfig(layers=(16,), action_mode='absolute', output='regression',
                           own_targets=False)
    networks = QNetworks.for_table(config, table)
    _trained_statistics(networks, config.input_size)
    policy = InferencePolicy(networks)
    state = np.random.default_rng(3).normal(size=config.input_size).astype(np.float32)
    changed = state.copy()
    changed[[4, 5, 9, 10, 14, 15, 19, 20]] += 0.7  # the 4 rods' slide and spin targets
    for got, want in zip(policy.q_values(changed), policy.q_values(state), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    changed[0] += 0.7  # the ball's x is seen
    assert any(not np.allclose(a, b) for a, b in zip(policy.q_values(changed),
                                                     policy.q_values(state), strict=True))


def test_the_committed_learned_agent_loads_and_plays(table):
    """models/learned.pt, the `dqn` agent's default, is a loadable checkpoint of the learned
    agent's architecture that plays legal targets."""
    agent = make_agent('dqn', table)
    assert agent.metadata['algorithm'] == 'dagger'
    assert agent.network_config.intercepts and not agent.network_config.own_targets
    record = run_match(agent, make_agent('sb', table), seed=1, table=table, time_limit=2.0)
    assert record.steps == round(2.0 * table.physics.rate)


def test_the_learned_agent_departs_from_its_network_only_for_a_checked_gain(table):
    """'learned' plays the `dqn` agent's targets except on rods where one of its candidates
    (the network's slide with another spin, IB's slide with any) gains min_gain on the
    forward model; recomputed here candidate by candidate."""
    network, checked = make_agent('dqn', table), make_agent('learned', table)
    blocker, model = make_agent('ib', table), ForwardModel(table)
    config, presets = checked.config, table.spin_presets.as_array()
    steps = round(config.look_ahead * table.physics.rate)

    def score(observation, slide, spin):
        result = model.rollout(observation, np.concatenate([slide, spin])[None, None], steps)
        return fitness(table, result.ball, result.goals_for, result.goals_against,
                       config.goal_weight)[0]

    departures = 0
    for observation in sample_states(table, 40, seed=7):
        base, chosen = network.act(observation), checked.act(observation)
        ib_slide = blocker.act(observation).slide
        baseline = score(observation, base.slide, base.spin)
        for rod in range(ROD_COUNT):
            gains = {}
            for slide in (base.slide[rod], ib_slide[rod]):
                for spin in presets:
                    if (slide, spin) != (base.slide[rod], base.spin[rod]):
                        changed_slide, changed_spin = base.slide.copy(), base.spin.copy()
                        changed_slide[rod], changed_spin[rod] = slide, spin
                        gains[slide, spin] = baseline - score(observation, changed_slide,
                                                              changed_spin)
            picked = (chosen.slide[rod], chosen.spin[rod])
            if picked == (base.slide[rod], base.spin[rod]):
                assert max(gains.values()) <= config.min_gain + 1e-12
            else:
                departures += 1
                assert gains[picked] == max(gains.values()) > config.min_gain
    assert departures > 0  # the check does act on these states


def test_the_learned_agent_with_an_unreachable_gain_plays_its_network(table):
    network = make_agent('dqn', table)
    checked = make_agent('learned', table, {'min_gain': 1e9})
    for observation in sample_states(table, 20, seed=8):
        base, chosen = network.act(observation), checked.act(observation)
        np.testing.assert_array_equal(chosen.slide, base.slide)
        np.testing.assert_array_equal(chosen.spin, base.spin)


def test_a_residual_checkpoint_offsets_interpolated_blocks_slide(tmp_path, table):
    """The `dqn` agent decodes a 'residual' checkpoint's choices against IB's targets, as
    the environments do."""
    torch.manual_seed(5)
    config = NetworkConfig(layers=(16,), action_mode='residual', intercepts=True)
    networks = QNetworks.for_table(config, table)
    _trained_statistics(networks, config.input_size)
    agent = make_agent('dqn', table, {'checkpoint': str(save_checkpoint(tmp_path / 'r.pt',
                                                                        networks))})
    codec, blocker = ActionCodec(table, 'residual'), make_agent('ib', table)
    for observation in sample_states(table, 10, seed=9):  # one frame: the same input twice
        choices = agent.policy.choose(agent.inputs(observation))
        expected = codec.decode(choices, blocker.act(observation).slide)
        targets = agent.act(observation)
        np.testing.assert_array_equal(targets.slide, expected[0])
        np.testing.assert_array_equal(targets.spin, expected[1])


def test_the_committed_ppo_checkpoint_is_a_residual_policy_that_plays(table):
    """models/ppo_residual.pt (docs/learning.md, PPO from scratch) loads as a residual-action
    PPO actor the `dqn` agent plays."""
    agent = make_agent('dqn', table, {'checkpoint': 'models/ppo_residual.pt'})
    assert agent.metadata['algorithm'] == 'ppo'
    assert agent.network_config.action_mode == 'residual'
    record = run_match(agent, make_agent('sb', table), seed=2, table=table, time_limit=2.0)
    assert record.steps == round(2.0 * table.physics.rate)
